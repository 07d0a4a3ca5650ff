"""Loops run in lockstep (`flexarm.sim._lanes`, used by `simulate_batch`) against each loop
run alone (`ClosedLoop.run`, the scalar compiled loop): bitwise, signal by signal, for
every way a run ends.

A lockstep group evaluates the plant of up to eight loops as one vector computation; each
lane must be exactly the scalar arithmetic of its own loop, and a lane that stops (its law
fails, its reference is non-finite, M(q) is not positive definite, a stage overflows, the
state leaves max_state) must end exactly as it would alone while the others go on.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from compare import same
from reference.arms import general_params

import flexarm
from flexarm import ClosedLoop, simulate_batch
from flexarm.control import JointPD, TabulatedReference
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario
from flexarm.sim import Reason, SinusoidalDisturbance, _lanes, batch, default_initial_state


def lockstep_equals_alone(make_loops, t_final, kernel=None):
    """Run the loops of ``make_loops()`` as one lockstep group and one by one; compare."""
    loops = make_loops()
    keys = {batch._lane_key(lp) for lp in loops}
    assert len(keys) == 1 and None not in keys, "the loops must form one lockstep group"
    before = {k: len(f.signatures) for k, f in enumerate(_lanes.LANE_KERNELS)}
    grouped = batch._run_lanes(loops, t_final)
    if kernel is not None:  # the kernel the group ran on has been compiled (or cached)
        assert len(_lanes.LANE_KERNELS[kernel].signatures) >= max(1, before[kernel])
    alone = [lp.run(t_final) for lp in make_loops()]
    for a, b in zip(grouped, alone, strict=True):
        same(a, b)
    return alone


@pytest.fixture(scope="module")
def case1():
    return build(load_scenario("feasible-case1", {"sim.t_final": 0.3}))


@pytest.fixture(scope="module")
def case2():
    return build(load_scenario("feasible-case2", {"sim.t_final": 0.3}))


def _vary(arm, i):
    p = arm.params
    links = [
        dataclasses.replace(lk, flexural_rigidity=lk.flexural_rigidity * (1.0 + 0.1 * (i % 3)))
        for lk in p.links
    ]
    return flexarm.FlexibleArm(
        dataclasses.replace(p, payload_mass=0.05 + 0.04 * i, links=tuple(links))
    )


def test_paper_arm_group_with_every_ending(case1):
    """Seven lanes (one padding lane): composite and error learning on arms of different
    payload and stiffness, with and without a sinusoidal disturbance; a gain too high for
    the sample period (M(q) leaves positive definiteness after ~13 ms); a lane stopped by
    max_state; a lane whose M(q) is indefinite from the start; a lane whose stage
    overflows."""

    def make():
        loops = []
        for i in range(3):
            arm = _vary(case1.arm, i)
            name = ("composite", "error")[i % 2]
            c = case1.controllers[name].replace(arm=arm, k1=2.0 + 0.5 * i)
            dist = SinusoidalDisturbance(offset=0.1 * i, amplitude=0.3 * (i == 1), omega=2.0)
            loops.append(ClosedLoop(arm, c, case1.reference, disturbance=dist, dt=0.001))
        c = case1.controllers["composite"]
        hot = c.replace(k1=20.0)  # too high a gain for Ts = 1 ms: diverges at ~13 ms
        loops.append(ClosedLoop(case1.arm, hot, case1.reference, dt=0.001))
        loops.append(ClosedLoop(case1.arm, c, case1.reference, dt=0.001, max_state=1.2))
        x0 = default_initial_state(case1.arm, case1.reference)
        bent = x0.copy()
        bent[2:6] = 40.0  # deflections far outside the model's range: M(q) indefinite
        loops.append(ClosedLoop(case1.arm, c, case1.reference, dt=0.001, x0=bent))
        fast = x0.copy()
        fast[-1] = 1e160  # its square overflows in the first stage
        loops.append(ClosedLoop(case1.arm, c, case1.reference, dt=0.001, x0=fast, max_state=1e300))
        return loops

    alone = lockstep_equals_alone(make, 0.3, kernel=0)
    statuses = [r.status for r in alone]
    assert statuses[:3] == ["ok"] * 3 and statuses[3:] == ["diverged"] * 4
    msgs = " | ".join(r.message for r in alone[3:])
    assert "max_state" in msgs or "beyond" in msgs
    assert Reason.MASS_NOT_PD.message in msgs
    assert len({r.t_fail for r in alone[3:]}) >= 2  # the lanes stop at different times


def test_observer_continuous_u_in_and_tabulated_reference(case2):
    """Disturbance-observer law of case 2 (its truth row logged), u_in applied inside the
    stages, and a tabulated reference, on eight lanes of different damping."""
    Ts = case2.controllers["observer"].sample_period
    t = np.arange(301) * Ts
    tab = TabulatedReference(
        np.stack([-np.cos(2 * np.pi * t)] * 2, axis=1),
        np.stack([2 * np.pi * np.sin(2 * np.pi * t)] * 2, axis=1),
        np.stack([4 * np.pi**2 * np.cos(2 * np.pi * t)] * 2, axis=1),
        sample_period=Ts,
    )

    def make():
        loops = []
        for i in range(8):
            p = case2.arm.params
            arm = flexarm.FlexibleArm(dataclasses.replace(p, payload_mass=0.1 + 0.02 * i))
            name = ("observer", "no_observer")[i % 2]
            c = case2.controllers[name].replace(arm=arm, u_in="continuous")
            ref = tab if i % 3 == 0 else case2.reference
            loops.append(ClosedLoop(arm, c, ref, disturbance=case2.disturbance, dt=0.001))
        return loops

    alone = lockstep_equals_alone(make, 0.3, kernel=0)
    assert all(r.status == "ok" for r in alone)
    assert any(k.startswith("d_true") or "true" in k for k in alone[0].diagnostics)


@pytest.mark.parametrize("nsub", [1, 2])
def test_general_shape_and_sub_steps(nsub):
    """A 2-link arm with one mode per link (N = 4: the general-size lockstep kernel), joint
    PD (a law without update_into), one and two RK4 sub-steps a sample."""

    def make():
        loops = []
        for i in range(5):
            arm = flexarm.FlexibleArm(general_params(2, 1, damped=True, payload_mass=0.1 * i))
            pd = JointPD(arm, sample_period=0.002, kp=5.0 + i, kd=1.0)
            loops.append(ClosedLoop(arm, pd, dt=0.002 / nsub))
        return loops

    alone = lockstep_equals_alone(make, 0.2, kernel=1)
    assert all(r.status == "ok" for r in alone)


def test_plan_groups_every_loop_once(case1):
    """`_plan`: lockstep groups of equal keys, at most eight loops, balanced over the
    workers; loops on the Python path run alone; every loop exactly once."""
    loops = []
    for i in range(19):
        c = case1.controllers[("composite", "error")[i % 2]]
        loops.append(ClosedLoop(case1.arm, c, case1.reference, dt=0.001))
    py = ClosedLoop(case1.arm, case1.controllers["composite"], case1.reference, compiled=False)
    loops.insert(5, py)
    for workers in (1, 2, 3):
        tasks = batch._plan(loops, workers)
        flat = sorted(i for t in tasks for i in t)
        assert flat == list(range(len(loops)))
        assert [5] in tasks
        sizes = [len(t) for t in tasks if t != [5]]
        assert max(sizes) <= _lanes.LANES and max(sizes) - min(sizes) <= 1
        assert len(sizes) % workers == 0 or len(sizes) == 19


def test_batch_with_lockstep_groups_equals_single_runs(case1):
    """simulate_batch over 17 loops (groups of 6 and 5 lanes on 1, 2 and 3 workers), some
    under a constant disturbance torque, is bitwise the loops run alone, in input order."""

    def make():
        out = []
        for i in range(17):
            arm = _vary(case1.arm, i % 5)
            c = case1.controllers[("composite", "error")[i % 2]].replace(arm=arm)
            dist = SinusoidalDisturbance(offset=0.2 * (i % 3))  # constant: no sine at all
            out.append(ClosedLoop(arm, c, case1.reference, disturbance=dist, dt=0.001))
        return out

    alone = [lp.run(0.1) for lp in make()]
    for workers in (1, 2, 3):
        for a, b in zip(simulate_batch(make(), 0.1, workers=workers), alone, strict=True):
            same(a, b)
