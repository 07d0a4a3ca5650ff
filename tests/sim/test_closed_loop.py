"""The batch core: ClosedLoop stepping, simulate_batch, tabulated references, LQR, statuses.

Equalities here are bitwise (``np.array_equal``): stepping, batching and tabulating run
the same compiled arithmetic, so anything else is a bug.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from compare import same

import flexarm
from flexarm import ClosedLoop, simulate_batch
from flexarm.control import (
    Controller,
    ExternalTorque,
    JointPD,
    SinusoidalReference,
    TabulatedReference,
    lqr_control,
)
from flexarm.errors import ParameterError, SimulationError, SlowPathWarning
from flexarm.experiments.analysis import sampled_jacobian
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario
from flexarm.sim import Reason, RunSummary, SinusoidalDisturbance
from flexarm.sim import closed_loop as cl


@pytest.fixture(scope="module")
def case1():
    return build(load_scenario("feasible-case1", {"sim.t_final": 0.3}))


@pytest.fixture(scope="module")
def case2():
    return build(load_scenario("feasible-case2", {"sim.t_final": 0.3}))


def _loop(setup, name, **kw):
    return ClosedLoop(
        setup.arm,
        setup.controllers[name],
        setup.reference,
        disturbance=setup.disturbance,
        dt=setup.cfg["sim"]["dt"],
        **kw,
    )


# --------------------------------------------------------------- stepping
@pytest.mark.parametrize("name", ["composite", "error"])
@pytest.mark.parametrize("chunks", [[1] * 300, [7, 13, 280], [299, 1]])
def test_step_equals_run_bitwise(case1, name, chunks):
    ref = _loop(case1, name).run(0.3)
    lp = _loop(case1, name)
    for c in chunks:
        assert lp.step(c) == "ok"
    assert lp.k == 300 and lp.time == pytest.approx(0.3)
    same(lp.result(), ref)
    # result() measures the current sample without applying it: stepping goes on unchanged
    st = lp.state
    assert np.array_equal(np.concatenate([st.q, st.qdot]), ref.last_state)
    assert np.array_equal(st.controller, lp.state.controller)


def test_step_equals_run_python_controller(rigid2):
    class PD(Controller):
        sample_period = 0.01
        name = "pypd"

        def init_state(self, t0, q, qdot, ref):
            return np.zeros(1)

        def update(self, t, state, q, qdot, ref):
            return 3.0 * (ref[0] - q[:2]) - 0.5 * qdot[:2], state + 1.0, {"count": state}

    ref = SinusoidalReference.paper(2, 0.1)
    full = ClosedLoop(rigid2, PD(), ref).run(0.5)
    lp = ClosedLoop(rigid2, PD(), ref)
    for _ in range(50):
        lp.step()
    same(lp.result(), full)
    assert full.diagnostics["count"][-1, 0] == 50.0


def test_reset_restarts_and_can_change_x0(case2):
    lp = _loop(case2, "observer")
    a = lp.run(0.3)
    lp.step(10)
    lp.reset()
    assert lp.k == 0 and lp.time == 0.0 and lp.status == "ok"
    lp.step(300)
    same(lp.result(), a)
    x0 = a.last_state * 0.0
    lp.reset(x0)
    assert np.array_equal(lp.state.q, x0[: case2.arm.N])


def test_external_torque_holds_what_is_set(rigid2):
    ctl = ExternalTorque(rigid2, sample_period=0.01, torque_limit=0.5)
    lp = ClosedLoop(rigid2, ctl, x0=np.zeros(2 * rigid2.N))
    lp.step(3, u=[1.0, -0.2])  # clipped to the limit
    lp.step(2, u=[0.0, 0.0])
    res = lp.result()
    np.testing.assert_array_equal(res.u[:3], [[0.5, -0.2]] * 3)
    np.testing.assert_array_equal(res.u[3:5], [[0.0, 0.0]] * 2)
    # the same torques through the plant-only advance give the same state
    x = np.zeros(2 * rigid2.N)
    from flexarm.sim import _loop

    dd = SinusoidalDisturbance.none().data(2)
    for k, u in enumerate([[0.5, -0.2]] * 3 + [[0.0, 0.0]] * 2):
        x, st, _c, _s, _x = _loop.advance_plant(
            rigid2.data, dd, x, k * 0.01, lp.h, lp.nsub, np.array(u), 1e6
        )
        assert st == Reason.OK
    assert np.array_equal(np.concatenate(lp.state[:2]), x)


# ------------------------------------------------------------- references
def test_tabulated_and_callable_references_run_compiled_bitwise(case1):
    sin = _loop(case1, "composite").run(0.3)
    ref = case1.reference
    Ts = case1.controllers["composite"].sample_period
    tab = TabulatedReference.from_function(ref, Ts, 301)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither leaves the compiled path
        a = ClosedLoop(case1.arm, case1.controllers["composite"], tab, dt=0.001)
        b = ClosedLoop(case1.arm, case1.controllers["composite"], lambda t: ref(t), dt=0.001)
    assert a.compiled and b.compiled
    same(a.run(0.3), sin)
    same(b.run(0.3), sin)
    with pytest.raises(
        ParameterError, match="tabulated reference has 301 rows; this run needs 302"
    ):
        a.run(0.301)


def test_reference_shape_mismatch_is_named(case1):
    tab = TabulatedReference(np.zeros((10, 3)), sample_period=0.001)
    with pytest.raises(ParameterError, match="reference has 3 outputs, the arm has 2 links"):
        ClosedLoop(case1.arm, case1.controllers["composite"], tab)
    tab = TabulatedReference(np.zeros((10, 2)), sample_period=0.002)
    with pytest.raises(ParameterError, match=r"sample_period \(0\.002 s\) must equal"):
        ClosedLoop(case1.arm, case1.controllers["composite"], tab)
    with pytest.raises(ParameterError, match=r"ydot .* must have the shape of y"):
        TabulatedReference(np.zeros((10, 2)), np.zeros((9, 2)), sample_period=0.001)


def test_non_finite_reference_is_a_divergence_on_both_paths(rigid2):
    pd = JointPD(rigid2, sample_period=0.01, kp=5.0, kd=1.0)

    def ref(t):
        v = np.inf if t > 0.045 else 0.0
        return np.array([v, 0.0]), np.zeros(2), np.zeros(2)

    out = [
        flexarm.simulate(rigid2, pd, ref, t_final=0.1, x0=np.zeros(4), compiled=c)
        for c in (True, False)
    ]
    for r in out:
        assert r.status == "diverged" and r.t_fail == pytest.approx(0.05)
        assert r.fail_component == "y_r" and "reference returned a non-finite value" in r.message
    same(out[0], out[1])


def test_solve_ivp_leaves_the_compiled_path_with_one_warning(rigid2):
    pd = JointPD(rigid2, sample_period=0.01, kp=5.0, kd=1.0)
    cl._WARNED.clear()
    with pytest.warns(SlowPathWarning, match="integrator='solve_ivp'"):
        ClosedLoop(rigid2, pd, integrator="solve_ivp")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ClosedLoop(rigid2, pd, integrator="solve_ivp")  # once only


# ---------------------------------------------------------------- batches
def _payload_loops(case, n=6, seed=3):
    rng = np.random.default_rng(seed)
    loops = []
    for i, m in enumerate(rng.uniform(0.05, 0.3, n)):
        params = dataclasses.replace(case.arm.params, payload_mass=float(m))
        arm = flexarm.FlexibleArm(params)
        name = ("composite", "error")[i % 2]
        c = case.controllers[name].replace(arm=arm, k1=2.0 + 0.5 * (i % 3))
        loops.append(ClosedLoop(arm, c, case.reference, dt=0.001))
    return loops


def test_batch_equals_single_runs_bitwise_any_workers_and_order(case1):
    singles = [lp.run(0.3) for lp in _payload_loops(case1)]
    for workers in (1, 2, 3):
        out = simulate_batch(_payload_loops(case1), 0.3, workers=workers)
        for a, b in zip(out, singles, strict=True):
            same(a, b)
    perm = np.random.default_rng(0).permutation(len(singles))
    loops = _payload_loops(case1)
    out = simulate_batch([loops[i] for i in perm], 0.3, workers=2)
    for j, i in enumerate(perm):
        same(out[j], singles[i])


def test_batch_summary_keeps_metrics_only(case1):
    loops = _payload_loops(case1, n=3)
    singles = [lp.run(0.3) for lp in _payload_loops(case1, n=3)]
    out = simulate_batch(loops, 0.3, workers=2, keep="summary", window=(0.1, 0.3))
    for s, r in zip(out, singles, strict=True):
        assert isinstance(s, RunSummary) and s.status == "ok"
        sel = (r.time >= 0.1 - 1e-12) & (r.time <= 0.3 + 1e-12)
        e = r.e[sel]
        assert np.array_equal(s.rms_e, np.sqrt(np.mean(e**2, axis=0)))
        assert np.array_equal(s.max_abs_u, np.abs(r.u[sel]).max(axis=0))
        w1 = r.q[sel, 2:4] @ np.asarray(r.metadata["tip_shape_values"][0])
        assert s.tip_deflection[0] == np.abs(w1).max()
        assert s.max_tip_deflection == np.nanmax(s.tip_deflection)
        assert s.window == (0.1, 0.3)


def test_batch_bad_inputs_are_named(case1):
    lp = _payload_loops(case1, n=1)[0]
    with pytest.raises(ParameterError, match=r"simulate_batch.workers must be an integer in \[1"):
        simulate_batch([lp], 0.3, workers=0)
    with pytest.raises(TypeError, match=r"loops\[1\] must be a ClosedLoop, got str"):
        simulate_batch([lp, "x"], 0.3)
    with pytest.raises(ParameterError, match="appears twice"):
        simulate_batch([lp, lp], 0.3)
    with pytest.raises(ParameterError, match=r"unknown simulate_batch\.keep 'some'"):
        simulate_batch([lp], 0.3, keep="some")
    with pytest.raises(ParameterError, match=r"n_samples must be >= 1, got 0"):
        lp.step(0)
    with pytest.raises(TypeError, match="n_samples must be an integer"):
        lp.step(1.5)


def test_stepping_a_diverged_loop_is_an_error(rigid2):
    pd = JointPD(rigid2, sample_period=0.01, kp=1e308, kd=1.0)
    ref = SinusoidalReference(amplitude=(0.0, 0.0), frequency=(0.0, 0.0), offset=(3.0, 3.0))
    lp = ClosedLoop(rigid2, pd, ref, x0=np.zeros(4))
    assert lp.step(5) == "diverged"
    assert lp.k == 0 and "non-finite torque" in lp.message
    with pytest.raises(SimulationError, match="has diverged"):
        lp.step()


# -------------------------------------------------------------------- LQR
@pytest.fixture(scope="module")
def paper_arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def test_lqr_gain_matches_python_control(paper_arm):
    control = pytest.importorskip("control")
    Q = np.diag([100.0, 100.0, 1e3, 1e3, 1e3, 1e3, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1])
    c = lqr_control(paper_arm, 0.001, Q, 1.0, alpha=[0.5, 0.5])
    K, _S, _E = control.dlqr(c.Ad, c.Bd, Q, np.eye(2))
    np.testing.assert_allclose(c.K, K, rtol=1e-8, atol=1e-10 * np.abs(K).max())
    assert np.abs(c.closed_loop_poles).max() < 1.0


def test_lqr_sampled_map_is_the_designed_loop(paper_arm):
    """The compiled loop linearised numerically (flexarm analyze's map) has the spectrum
    that the design predicts, eig(Ad − Bd K): an end-to-end check of the law.  The design
    uses the exact ZOH map, the loop RK4 sub-steps (8 of 0.25 ms): they agree to ~1e-6."""
    c = lqr_control(paper_arm, 0.002, np.eye(12) * 10.0, 0.1)
    J = sampled_jacobian(paper_arm, c, np.zeros(2), nsub=8)
    ev = np.sort(np.abs(np.linalg.eigvals(J)))
    pred = np.sort(np.abs(c.closed_loop_poles))
    np.testing.assert_allclose(ev, pred, atol=1e-5)
    assert pred.max() < 1.0


def test_lqr_closes_the_loop_on_the_paper_arm(paper_arm):
    c = lqr_control(paper_arm, 0.001, np.diag([1e3] * 2 + [1e2] * 4 + [1.0] * 6), 0.01)
    ref = SinusoidalReference(amplitude=(-0.1, -0.1), frequency=(0.25, 0.25))
    r = flexarm.simulate(paper_arm, c, ref, t_final=8.0)
    assert r.status == "ok"
    late = r.time >= 4.0
    assert np.abs(r.e[late]).max() < 0.05  # rad; a regulator without feedforward lags
    rp = flexarm.simulate(paper_arm, c, ref, t_final=0.2, compiled=False)
    np.testing.assert_array_equal(rp.q, r.q[: rp.q.shape[0]])


def test_lqr_bad_weights_are_named(paper_arm):
    with pytest.raises(ParameterError, match="lqr_control: R must be positive definite"):
        lqr_control(paper_arm, 0.001, 1.0, 0.0)
    with pytest.raises(
        ParameterError, match=r"lqr_control: Q diagonal must have 12 entries, got 3"
    ):
        lqr_control(paper_arm, 0.001, [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(TypeError, match="lqr_control: Q must be a number"):
        lqr_control(paper_arm, 0.001, "big", 1.0)


def test_every_reason_has_a_message():
    assert Reason.OK.message == "ok"
    msgs = {s.message for s in Reason}
    assert len(msgs) == len(Reason)


def _cached_specialisations_naming(name: str) -> list[str]:
    """Signatures that mention ``name`` among the compiled specialisations of every
    disk-cached numba function in flexarm's modules."""
    import importlib
    import pkgutil

    from numba.core.caching import NullCache
    from numba.core.dispatcher import Dispatcher

    found = []
    for info in pkgutil.walk_packages(flexarm.__path__, "flexarm."):
        if info.name.endswith("__main__"):  # runs the CLI when imported
            continue
        try:
            mod = importlib.import_module(info.name)
        except ImportError:  # an optional extra that is not installed
            continue
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher) and not isinstance(obj._cache, NullCache):
                found += [f"{info.name}.{obj.py_func.__name__}{sig}" for sig in obj.signatures
                          if name in str(sig)]  # fmt: skip
    return found


def test_the_documented_law_example_runs_compiled(rigid2, tmp_path, monkeypatch):
    """docs/architecture.md's "How to add a compiled law" block, imported as written."""
    import importlib
    import pathlib
    import re as _re

    text = (pathlib.Path(__file__).parents[2] / "docs" / "architecture.md").read_text("utf-8")
    block = _re.search(r"## How to add a compiled law.*?```python\n(.*?)```", text, _re.S)
    (tmp_path / "doc_law_example.py").write_text(block.group(1), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("doc_law_example")
    ctrl = mod.MyController(rigid2, sample_period=0.01, kp=[5.0, 5.0])
    lp = ClosedLoop(rigid2, ctrl, x0=np.zeros(2 * rigid2.N))
    assert lp.compiled
    res = lp.run(0.2)
    slow = flexarm.simulate(rigid2, ctrl, t_final=0.2, x0=np.zeros(2 * rigid2.N), compiled=False)
    np.testing.assert_array_equal(res.q, slow.q)
    np.testing.assert_array_equal(res.u_ex, res.u)
    # its truth row (no truth_into: the loop copies what truth returns) is the plant's q̈
    qdd = res.diagnostics["joint_acceleration"]
    for k in (0, 7, 19):
        want = rigid2.forward_dynamics(res.q[k], res.qdot[k], res.u[k])[: rigid2.n]
        np.testing.assert_allclose(qdd[k], want, rtol=1e-12, atol=1e-12)
    # in a lockstep group of two (the copy again), bitwise the loop alone
    ctrl2 = mod.MyController(rigid2, sample_period=0.01, kp=[3.0, 4.0])
    loops = [ClosedLoop(rigid2, c, x0=np.zeros(2 * rigid2.N)) for c in (ctrl, ctrl2)]
    from flexarm.sim.batch import _plan

    assert _plan(loops, 1) == [[0, 1]]
    alone = [ClosedLoop(rigid2, c, x0=np.zeros(2 * rigid2.N)).run(0.2) for c in (ctrl, ctrl2)]
    for a, b in zip(simulate_batch(loops, 0.2, workers=1), alone, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(
            a.diagnostics["joint_acceleration"], b.diagnostics["joint_acceleration"]
        )
    # a user's law must not leave its type in flexarm's on-disk cache: no disk-cached
    # function of flexarm has been compiled for it (its index would name MyData) ...
    assert not _cached_specialisations_naming("MyData")
    # ... and a fresh process that cannot import the user's module still loads the cached loop
    import subprocess
    import sys

    code = (
        "import numpy as np, flexarm; from flexarm.control import JointPD; "
        "arm = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=0)); "
        "r = flexarm.simulate(arm, JointPD(arm, sample_period=0.01, kp=5.0, kd=1.0), t_final=0.05); "
        "print(r.status)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


def test_lqr_in_a_scenario_and_its_analysis():
    from flexarm.experiments.analysis import analyze_setup

    out = flexarm.run_scenario("feasible-case2", {"controller.law": "lqr", "sim.t_final": 0.5})
    assert list(out) == ["observer", "no_observer", "lqr"]
    assert out["lqr"].status == "ok"
    setup = build(load_scenario("feasible-case2", {"controller.law": "lqr"}))
    la = analyze_setup(setup, np.array([0.0]))["loops"]["lqr"]
    assert la.rho[0] < 1.0 and np.isnan(la.rho_ideal[0])
    with pytest.raises(
        ParameterError, match=r"controller\.law must be one of paper, lqr, got 'pid'"
    ):
        load_scenario("feasible-case2", {"controller.law": "pid"})


@pytest.mark.parametrize("name", ["composite", "error"])
def test_checkpoint_restore_into_a_fresh_loop_leaves_nothing_out(case1, name):
    """docs/verification.md L4.19: stop at t1, restore the checkpoint (plant, RBF weights,
    composite-learning memory) into a fresh loop, finish: bitwise the uninterrupted run."""
    full = _loop(case1, name).run(0.3)
    a = _loop(case1, name)
    a.step(137)
    cp = a.checkpoint()
    a.step(5)  # moving the original on does not touch the checkpoint
    b = _loop(case1, name).restore(cp)
    assert b.k == 137 and b.time == pytest.approx(0.137)
    b.step(300 - 137)
    r = b.result()
    for sig in ("q", "qdot", "u", "y_ref"):
        assert np.array_equal(getattr(r, sig)[137:], getattr(full, sig)[137:]), sig
    assert np.array_equal(r.diagnostics["omega_norm"][137:], full.diagnostics["omega_norm"][137:])
    with pytest.raises(TypeError, match="expected a Checkpoint"):
        b.restore((1, 2, 3))
