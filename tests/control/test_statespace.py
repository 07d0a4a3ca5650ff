"""The discrete state-space law (flexarm.control.StateSpaceController) against hand
calculations: its measurement y = [θ, C_y q, y_r], the clip, the gain, the state update,
the hold of a slower controller and the feedforward rows; bad input gets named errors."""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm import ClosedLoop
from flexarm.control import StateSpaceController, TabulatedReference
from flexarm.errors import DimensionError, ParameterError

TS = 0.002


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=1, damping_ratio=0.02))


def _ss(arm, **kw):
    n, N = arm.n, arm.N
    base = dict(
        sample_period=TS,
        Ac=np.zeros((0, 0)),
        Bc=np.zeros((0, 3 * n)),
        Cc=np.zeros((n, 0)),
        Dc=np.zeros((n, 3 * n)),
        Bu=np.zeros((0, n)),
        readings=np.zeros((n, N)),
        gain=1.0,
    )
    base.update(kw)
    return StateSpaceController(arm, **base)


def test_one_sample_by_hand(arm):
    """nz = 1: v = clip(C z + D y + v_ff, ±v_max), z⁺ = A z + B y + B_u v, u = g v."""
    n, N = arm.n, arm.N  # 2 links, 1 mode each: N = 4
    Cy = np.zeros((n, N))
    Cy[0, 2], Cy[1, 3] = 2.0, -3.0
    Dc = np.arange(1.0, 1.0 + 2 * 3 * n).reshape(n, 3 * n) / 10
    Bc = np.arange(3 * n, dtype=float).reshape(1, 3 * n) / 7
    c = _ss(arm, Ac=[[0.5]], Bc=Bc, Cc=[[1.0], [-2.0]], Dc=Dc, Bu=[[0.25, -0.5]],
            readings=Cy, gain=[3.0, 0.5], output_limit=[10.0, 0.05], z0=[0.4],
            feedforward=[[0.1, 0.0]])  # fmt: skip
    q = np.array([0.1, -0.2, 0.01, 0.02])
    yr = np.array([0.3, 0.4])
    y = np.r_[q[:2], 2.0 * q[2], -3.0 * q[3], yr]
    v = np.array([0.1, 0.0]) + np.array([1.0, -2.0]) * 0.4 + Dc @ y
    v = np.clip(v, [-10.0, -0.05], [10.0, 0.05])
    z1 = 0.5 * 0.4 + Bc[0] @ y + 0.25 * v[0] - 0.5 * v[1]
    s0 = c.init_state(0.0, q, np.zeros(N), None)
    u, s1, diag = c.update(0.0, s0, q, np.zeros(N), (yr, np.zeros(n), np.zeros(n)))
    np.testing.assert_allclose(diag["output"], v, rtol=1e-14)
    np.testing.assert_allclose(u, [3.0 * v[0], 0.5 * v[1]], rtol=1e-14)
    np.testing.assert_allclose(s1[0], z1, rtol=1e-14)
    assert abs(v[1]) == 0.05  # the second output is on its clip


def test_hold_updates_every_hold_samples_and_reads_the_feedforward_per_update(arm):
    """hold = 3: the output changes only at loop samples 0, 3, 6, ... and takes the
    feedforward row k // 3 (here the whole output: no feedback)."""
    ff = np.array([[1.0, -1.0], [2.0, -2.0], [3.0, -3.0], [4.0, -4.0]])
    c = _ss(arm, feedforward=ff, hold=3, gain=0.5)
    K = 10
    ref = TabulatedReference(np.zeros((K + 1, arm.n)), sample_period=TS)
    r = ClosedLoop(arm, c, ref, dt=TS / 2).run(K * TS)
    k = np.arange(K + 1)
    expect = np.where(k[:, None] // 3 < 4, ff[np.minimum(k // 3, 3)], 0.0)
    np.testing.assert_array_equal(r.diagnostics["output"], expect)
    np.testing.assert_array_equal(r.u, 0.5 * expect)


def test_proportional_law_is_the_hand_written_controller(arm):
    """D_c = [−k_p, 0, k_p] is u = k_p (y_r − θ): the same closed loop as that law written
    as a plain Python controller, to round-off."""
    from flexarm.control import Controller, SinusoidalReference

    n = arm.n
    kp = 15.0

    class P(Controller):
        sample_period = TS

        def init_state(self, t0, q, qdot, ref):
            return np.zeros(0)

        def update(self, t, state, q, qdot, ref):
            return kp * (ref[0] - q[:n]), state, {}

    Dc = np.hstack([-kp * np.eye(n), np.zeros((n, n)), kp * np.eye(n)])
    ref = SinusoidalReference(amplitude=(0.2, 0.1), frequency=(0.5, 0.5))
    a = ClosedLoop(arm, _ss(arm, Dc=Dc), ref, dt=TS).run(0.4)
    b = ClosedLoop(arm, P(), ref, dt=TS).run(0.4)
    assert a.status == b.status == "ok"
    assert np.abs(a.q[:, :n]).max() > 0.05  # it moves
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "kw, err, match",
    [
        (dict(Dc=np.zeros((2, 5))), DimensionError, r"Dc must have shape \(2, 6\)"),
        (dict(readings=np.zeros((2, 3))), DimensionError, r"readings must have shape \(2, 4\)"),
        (dict(gain=0.0), DimensionError, r"gain \(N·m per unit\) must be finite and > 0"),
        (dict(gain=[1.0, np.nan]), DimensionError, r"gain"),
        (dict(output_limit=-1.0), DimensionError, r"output_limit must be > 0"),
        (dict(hold=0), ParameterError, r"hold"),
        (dict(sample_period=-1.0), ParameterError, r"sample_period"),
        (dict(Dc=np.full((2, 6), np.inf)), DimensionError, r"Dc must be finite"),
        (
            dict(
                Ac=[[0.5]],
                Bc=np.zeros((1, 6)),
                Cc=np.zeros((2, 1)),
                Bu=np.zeros((1, 2)),
                z0=[1.0, 2.0],
            ),
            DimensionError,
            r"z0 must have shape \(1,\)",
        ),
    ],
)
def test_bad_input_is_named(arm, kw, err, match):
    with pytest.raises(err, match=match):
        _ss(arm, **kw)


def test_replace_keeps_the_other_arguments(arm):
    import dataclasses

    c = _ss(arm, Dc=np.ones((2, 6)), gain=2.0, hold=2)
    heavier = flexarm.FlexibleArm(dataclasses.replace(arm.params, payload_mass=0.5))
    d = c.replace(arm=heavier, hold=3)
    assert d.arm is heavier and d.hold == 3 and c.hold == 2
    np.testing.assert_array_equal(d.data.Dc, c.data.Dc)
    np.testing.assert_array_equal(d.data.gain, c.data.gain)
