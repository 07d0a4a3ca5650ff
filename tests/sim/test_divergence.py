"""Divergence handling, controller faults, and agreement of the simulator's code paths
(docs/verification.md L4.20, L5.24; docs/reproduction.md, Findings)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import flexarm
from flexarm.control import (
    Controller,
    InternalGains,
    JointPD,
    SinusoidalReference,
    composite_learning,
    error_learning,
    no_observer,
    observer_control,
)
from flexarm.errors import ControllerError, SimulationDiverged, SimulationError
from flexarm.model import ArmParams, LinkParams
from flexarm.sim import SimulationResult, SinusoidalDisturbance, simulate
from flexarm.sim.result import SIGNALS

ALPHA = (0.9, 0.81)


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


@pytest.fixture(scope="module")
def rigid1():
    link = LinkParams(
        length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=0.013, n_modes=0
    )
    return flexarm.FlexibleArm(ArmParams((link,), payload_mass=0.23, payload_inertia=0.002))


def feasible_kw(**kw):
    base = dict(
        sample_period=0.001,
        alpha=ALPHA,
        k1=[2.0, 2.0],
        k2=[2.0, 2.0],
        internal=InternalGains.printed(),
        input_gain="rigid",
    )
    base.update(kw)
    return base


def literal_kw(case):
    k1, k2 = ([6.0, 60.0], [1.0, 30.0]) if case == 1 else ([1.0, 20.0], [4.0, 40.0])
    return dict(sample_period=0.01, alpha=ALPHA, k1=k1, k2=k2, internal=InternalGains.printed())


def assert_all_finite(res: SimulationResult):
    for name in SIGNALS:
        assert np.all(np.isfinite(getattr(res, name))), name
    for key, val in res.diagnostics.items():
        assert np.all(np.isfinite(val)), key
    assert np.all(np.isfinite(res.last_state))


# ------------------------------------------------------------------ divergence
def test_destabilising_gain_diverges(rigid1):
    """kp·Ts²/J ≫ 4: the sampled loop is violently unstable; |x| passes max_state."""
    pd = JointPD(rigid1, sample_period=0.01, kp=1000.0, kd=1.0)
    ref = SinusoidalReference(amplitude=(0.0,), frequency=(0.0,), offset=(0.0,))
    res = simulate(rigid1, pd, ref, t_final=2.0, x0=[0.1, 0.0], max_state=1e3)
    assert res.status == "diverged" and not res.success
    assert res.t_fail is not None and np.isfinite(res.t_fail) and 0 < res.t_fail <= 2.0
    assert res.fail_component in ("theta1", "theta1_dot")
    assert f"in component {res.fail_component}" in res.message
    assert f"diverged at t={res.t_fail:.6g} s" in res.message
    assert "max_state" in res.message
    # rows end at the last sample before the failure; everything returned is finite
    assert res.time[-1] < res.t_fail <= res.time[-1] + 0.01 + 1e-12
    assert_all_finite(res)
    assert np.abs(res.last_state).max() <= 1e3
    with pytest.raises(SimulationDiverged, match=r"diverged at t=.* in component theta1"):
        simulate(rigid1, pd, ref, t_final=2.0, x0=[0.1, 0.0], max_state=1e3, on_divergence="raise")
    # SimulationDiverged is a SimulationError (RuntimeError)
    assert issubclass(SimulationDiverged, SimulationError) and issubclass(
        SimulationDiverged, RuntimeError
    )


@pytest.mark.parametrize("case", [1, 2])
def test_literal_paper_configuration_diverges(arm, case, figures):
    """Spec §4: the printed gains with B = H11 + C H21, u_in and Ts = 10 ms do not close."""
    ref = SinusoidalReference.paper(2)
    if case == 1:
        ctrls = [composite_learning(arm, **literal_kw(1)), error_learning(arm, **literal_kw(1))]
        dist = None
    else:
        ctrls = [
            observer_control(arm, k_d2=[5.0, 5.0], **literal_kw(2)),
            no_observer(arm, **literal_kw(2)),
        ]
        dist = SinusoidalDisturbance.paper()
    for ctrl in ctrls:
        res = simulate(arm, ctrl, ref, t_final=1.0, dt=0.001, disturbance=dist)
        figures.record(f"t_fail literal case {case} {ctrl.name} (zeta=0.02)", res.t_fail)
        assert res.status == "diverged"
        assert 0.05 < res.t_fail < 0.5
        assert res.fail_component is not None and res.fail_component in res.message
        assert_all_finite(res)
        with pytest.raises(SimulationDiverged):
            simulate(arm, ctrl, ref, t_final=1.0, dt=0.001, disturbance=dist, on_divergence="raise")


def test_ok_result_never_holds_nan():
    n = 3
    good = dict(
        time=np.arange(n) * 0.1,
        q=np.zeros((n, 1)),
        qdot=np.zeros((n, 1)),
        y=np.zeros((n, 1)),
        y_ref=np.zeros((n, 1)),
        ydot_ref=np.zeros((n, 1)),
        u=np.zeros((n, 1)),
        u_ex=np.zeros((n, 1)),
        u_in=np.zeros((n, 1)),
        f_d=np.zeros((n, 1)),
    )
    SimulationResult(**good)
    bad = dict(good, u=np.array([[0.0], [np.nan], [0.0]]))
    with pytest.raises(ValueError, match="non-finite u with status 'ok'"):
        SimulationResult(**bad)
    with pytest.raises(ValueError, match="status must be 'ok' or 'diverged'"):
        SimulationResult(**good, status="fine")


def test_last_state_of_an_ok_run_is_the_final_state(rigid1):
    pd = JointPD(rigid1, sample_period=0.01, kp=3.0, kd=0.4)
    ref = SinusoidalReference(amplitude=(0.3,), frequency=(0.7,))
    res = simulate(rigid1, pd, ref, t_final=0.5)
    assert res.status == "ok"
    np.testing.assert_array_equal(res.last_state, np.concatenate([res.q[-1], res.qdot[-1]]))


# ------------------------------------------------------------ controller faults
class Faulty(Controller):
    sample_period = 0.01
    name = "FaultyPD"

    def __init__(self, bad_at=3, value=np.nan, shape=None):
        self.bad_at, self.value, self.shape = bad_at, value, shape

    def init_state(self, t0, q, qdot, ref):
        return 0

    def update(self, t, state, q, qdot, ref):
        u = np.array([0.1])
        if state == self.bad_at:
            u = np.full(self.shape or (1,), self.value)
        return u, state + 1, {}


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_controller_returning_non_finite_diverges(rigid1, value):
    """A non-finite torque is a divergence on the Python path, as on the compiled one."""
    res = simulate(rigid1, Faulty(value=value), t_final=0.1)
    assert res.status == "diverged"
    assert res.t_fail == pytest.approx(0.03, abs=1e-12)
    assert res.fail_component == "u"
    assert re.search(r"FaultyPD returned a non-finite torque", res.message)
    assert np.all(np.isfinite(res.u)) and res.u.shape[0] == 4  # rows 0..3, the bad one unlogged


def test_compiled_law_non_finite_torque_diverges_alike(rigid1):
    """The compiled path reaches the same branch: a PD gain whose torque overflows to inf."""
    pd = JointPD(rigid1, sample_period=0.01, kp=1e308, kd=1.0)
    ref = SinusoidalReference(amplitude=(0.0,), frequency=(0.0,), offset=(3.0,))
    x0 = np.zeros(2)
    for compiled in (True, False):
        res = simulate(rigid1, pd, ref, t_final=0.1, x0=x0, compiled=compiled)
        assert res.status == "diverged"
        assert res.t_fail == 0.0
        assert res.fail_component == "u"
        assert "joint_pd returned a non-finite torque" in res.message


def test_controller_returning_wrong_shape_raises(rigid1):
    with pytest.raises(
        ControllerError,
        match=r"FaultyPD returned a torque of shape \(2,\) at t=0\.03 s, expected \(1,\)",
    ):
        simulate(rigid1, Faulty(value=0.0, shape=(2,)), t_final=0.1)


def test_unnamed_controller_subclass_is_named_by_its_class(rigid1):
    class NaNPD(Controller):
        sample_period = 0.01

        def init_state(self, t0, q, qdot, ref):
            return 0

        def update(self, t, state, q, qdot, ref):
            return np.array([np.nan if state == 2 else 0.0]), state + 1, {}

    res = simulate(rigid1, NaNPD(), t_final=0.1)
    assert "NaNPD returned a non-finite torque" in res.message and res.t_fail == pytest.approx(0.02)


def test_duck_typed_controller_is_named_by_its_class(rigid1):
    class DuckPD:
        sample_period = 0.01

        def init_state(self, t0, q, qdot, ref):
            return 0

        def update(self, t, state, q, qdot, ref):
            return np.array([np.nan if state == 2 else 0.0]), state + 1, None

    res = simulate(rigid1, DuckPD(), t_final=0.1)
    assert "DuckPD returned a non-finite torque" in res.message and res.t_fail == pytest.approx(
        0.02
    )


def test_simulation_error_from_a_python_controller_is_not_relabelled(rigid1):
    class Boom(Controller):
        sample_period = 0.01
        name = "Boom"

        def init_state(self, t0, q, qdot, ref):
            return 0

        def update(self, t, state, q, qdot, ref):
            if state == 3:
                raise SimulationError("Boom: my own fault")
            return np.zeros(1), state + 1, {}

    with pytest.raises(SimulationError, match="my own fault"):
        simulate(rigid1, Boom(), t_final=0.1)


def test_progress_bar_option(rigid1):
    res = simulate(rigid1, Faulty(bad_at=-1), t_final=0.05, progress=True)
    assert res.status == "ok" and len(res) == 6


def test_non_controller_rejected(rigid1):
    with pytest.raises(TypeError, match="controller needs sample_period, init_state and update"):
        simulate(rigid1, object(), t_final=0.1)
    with pytest.raises(TypeError, match="arm must be a FlexibleArm"):
        simulate("arm", Faulty(), t_final=0.1)


# ------------------------------------------------------------ path agreement
def _builtins(arm):
    kw = feasible_kw()
    return {
        "composite": composite_learning(arm, **kw),
        "error": error_learning(arm, **kw),
        "observer": observer_control(arm, k_d2=[5.0, 5.0], **kw),
        "observer-exact-cont-uin": observer_control(
            arm, k_d2=[5.0, 5.0], **feasible_kw(adaptation="exact", u_in="continuous")
        ),
        "no_observer": no_observer(arm, **kw),
        "saturated": no_observer(arm, **feasible_kw(torque_limit=2.0)),
        "joint_pd": JointPD(
            arm, sample_period=0.001, kp=5.0, kd=1.0, internal=InternalGains.printed()
        ),
    }


@pytest.mark.parametrize(
    "name",
    [
        "composite",
        "error",
        "observer",
        "observer-exact-cont-uin",
        "no_observer",
        "saturated",
        "joint_pd",
    ],
)
def test_compiled_and_python_paths_identical(arm, name):
    ctrl = _builtins(arm)[name]
    ref = SinusoidalReference.paper(2, amplitude=0.1)
    kw = dict(t_final=0.1, dt=0.0005, disturbance=SinusoidalDisturbance.paper())
    a = simulate(arm, ctrl, ref, compiled=True, **kw)
    b = simulate(arm, ctrl, ref, compiled=False, **kw)
    assert a.status == b.status == "ok"
    assert np.array_equal(a.time, b.time)
    # the same compiled functions, but inlined into different callers: LLVM may contract
    # multiply-adds differently, so agreement is to round-off, not bitwise
    for sig in SIGNALS:
        x, y = getattr(a, sig), getattr(b, sig)
        assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(x).max()), sig
    for key in set(a.diagnostics) & set(b.diagnostics):
        x, y = a.diagnostics[key], b.diagnostics[key]
        assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(x).max()), key


@pytest.mark.parametrize("case", [1, 2])
def test_compiled_and_python_paths_identical_when_diverging(arm, case):
    ctrl = (
        composite_learning(arm, **literal_kw(1))
        if case == 1
        else observer_control(arm, k_d2=[5.0, 5.0], **literal_kw(2))
    )
    dist = SinusoidalDisturbance.paper() if case == 2 else None
    a = simulate(arm, ctrl, t_final=0.5, dt=0.001, disturbance=dist)
    b = simulate(arm, ctrl, t_final=0.5, dt=0.001, disturbance=dist, compiled=False)
    assert a.status == b.status == "diverged"
    assert a.t_fail == b.t_fail and a.message == b.message and a.fail_component == b.fail_component
    # round-off level differences (multiply-add contraction differs between the inlined
    # contexts) grow with the unstable loop, so compare to a tolerance, not bitwise
    for sig in SIGNALS:
        x, y = getattr(a, sig), getattr(b, sig)
        assert np.abs(x - y).max() <= 1e-8 * max(1.0, np.abs(x).max()), sig
    assert np.allclose(a.last_state, b.last_state, rtol=1e-8, atol=1e-10)


def test_compiled_and_python_paths_same_diagnostics_keys(arm):
    ctrl = _builtins(arm)["joint_pd"]
    a = simulate(arm, ctrl, t_final=0.01, dt=0.0005)
    b = simulate(arm, ctrl, t_final=0.01, dt=0.0005, compiled=False)
    assert sorted(a.diagnostics) == sorted(b.diagnostics)


def test_rerun_is_bit_identical(arm):
    ctrl = _builtins(arm)["composite"]
    ref = SinusoidalReference.paper(2, amplitude=0.1)
    a = simulate(arm, ctrl, ref, t_final=0.1)
    b = simulate(arm, ctrl, ref, t_final=0.1)
    for sig in SIGNALS:
        assert np.array_equal(getattr(a, sig), getattr(b, sig))
    for key in a.diagnostics:
        assert np.array_equal(a.diagnostics[key], b.diagnostics[key])


def test_solve_ivp_agrees_with_rk4(arm, figures):
    """Feasible case-2 loop, 50 samples at Ts = 1 ms: RK4 converges to the adaptive DOP853
    reference (rtol 1e-11) at 4th order; at dt = Ts/8 the state differs by ≤ 1e-7
    (measured ≈ 1.2e-8, dominated by the 34–42 Hz modes' velocities)."""
    ctrl = observer_control(arm, k_d2=[5.0, 5.0], **feasible_kw())
    ref = SinusoidalReference.paper(2, amplitude=0.1)
    kw = dict(t_final=0.05, disturbance=SinusoidalDisturbance.paper())
    ivp = simulate(arm, ctrl, ref, integrator="solve_ivp", rtol=1e-11, atol=1e-13, **kw)
    assert ivp.status == "ok" and ivp.metadata["integrator"].startswith("solve_ivp(DOP853")
    X = np.hstack([ivp.q, ivp.qdot])
    errs = {}
    for nsub in (4, 8):
        r = simulate(arm, ctrl, ref, dt=0.001 / nsub, **kw)
        errs[nsub] = float(np.abs(np.hstack([r.q, r.qdot]) - X).max())
        if nsub == 8:
            y_err = float(np.abs(r.y - ivp.y).max())
            u_err = float(np.abs(r.u - ivp.u).max())
    order = np.log2(errs[4] / errs[8])
    figures.record("rk4 (dt=Ts/8) vs solve_ivp: max state difference", errs[8])
    figures.record("rk4 (dt=Ts/8) vs solve_ivp: max y difference (rad)", y_err)
    figures.record("rk4 vs solve_ivp observed order (Ts/4 -> Ts/8)", order)
    assert errs[8] <= 1e-7
    assert y_err <= 1e-9
    assert u_err <= 1e-6
    assert 3.7 <= order <= 4.3
