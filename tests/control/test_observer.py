"""Disturbance observer (eqs. 39–42; docs/verification.md L5.23) with hand-made sequences.

Setting in which the estimation error is exactly geometric.  The observer's D̂ = Ẑ + k_d2 e2
with Ẑ advanced once per sample.  Feed it samples of a "plant" ẋ2 = B u_ex + D with the
controller's own B (so B is exact) and a constant D, evolved by

    y_{k+1} = y_k + H ẏ_k,   ẏ_{k+1} = ẏ_k + H (B_k u_ex,k + D),

with a constant reference (ẏ_r = ÿ_r = 0) and diagonal k1, H diagonal.  Then
e2_{k+1} − e2_k = H (B u_ex + D − ẋ2d,k) exactly, and

- forward Euler (H = Ts I):           D̃_{k+1} = (I − Ts k_d2) D̃_k,
- held-input exact rule (H = k_d2⁻¹(I − e^{−k_d2 Ts})): D̃_{k+1} = e^{−k_d2 Ts} D̃_k,

with D̃ = D − D̂ (the same as Z̃ = (D − k_d2 e2) − Ẑ).  B varies from sample to sample
because θ2 moves.  Derivation in the test docstrings; no simulator is involved.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm.control import SinusoidalReference, no_observer, observer_control
from flexarm.sim import SinusoidalDisturbance, simulate

ALPHA = (0.9, 0.81)
#: D̃ is a difference of O(5) numbers (Ẑ and k_d2 e2) that shrinks geometrically; after the
#: ≤ 30 steps used for the ratio its relative round-off stays ≲ 1e-13.
RATIO_TOL = 1e-12


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def observer(arm, k_d2, adaptation="euler", Ts=0.01, input_gain="io"):
    return observer_control(
        arm,
        sample_period=Ts,
        alpha=ALPHA,
        k1=[1.5, 4.0],
        k2=[4.0, 9.0],
        k_d2=k_d2,
        adaptation=adaptation,
        input_gain=input_gain,
    )


def run_sequence(arm, ctrl, D, steps, H=None, ramp=None):
    """Returns D̃_k = D_k − D̂_k, k = 0..steps (D_k = D + ramp·t_k)."""
    n, N = arm.n, arm.N
    Ts = ctrl.sample_period
    H = np.full(n, Ts) if H is None else np.asarray(H)
    yr = np.array([0.3, -0.4])
    ref = (yr, np.zeros(n), np.zeros(n))
    y = np.array([0.1, 0.5])
    yd = np.array([0.2, -0.3])
    q, qd = np.zeros(N), np.zeros(N)  # δ = 0: y = θ, ẏ = θ̇ (any δ would do; C·δ enters y)
    q[:n], qd[:n] = y, yd
    s = ctrl.init_state(0.0, q, qd, ref)
    errs = []
    for k in range(steps + 1):
        t = k * Ts
        Dk = D + (0.0 if ramp is None else ramp * t)
        _u, s, diag = ctrl.update(t, s, q, qd, ref)
        errs.append(Dk - diag["observer_estimate"])
        B = diag["B"]
        ydd = B @ diag["u_ex"] + Dk
        y, yd = y + H * yd, yd + H * ydd
        q[:n], qd[:n] = y, yd
    return np.array(errs)


def test_sequence_plant_uses_the_controllers_exact_B(arm):
    ctrl = observer(arm, [5.0, 12.0])
    q = np.zeros(arm.N)
    q[:2] = [0.1, 0.5]
    _, _, diag = ctrl.update(
        0.0,
        ctrl.init_state(0.0, q, q, None),
        q,
        np.zeros(arm.N),
        (np.zeros(2), np.zeros(2), np.zeros(2)),
    )
    _, B = arm.io_terms(q, np.zeros(arm.N), ALPHA)
    np.testing.assert_allclose(diag["B"], B, rtol=1e-11, atol=1e-12 * np.abs(B).max())


def test_euler_per_sample_ratio(arm, figures):
    """Diagonal k_d2 = diag(5, 12), Ts = 0.01: D̃_{k+1}/D̃_k = 1 − Ts k_i per output, to 1e-12."""
    kd = np.array([5.0, 12.0])
    ctrl = observer(arm, kd)
    D = np.array([0.7, -1.3])
    errs = run_sequence(arm, ctrl, D, steps=30)
    ratio = errs[1:] / errs[:-1]
    want = 1.0 - 0.01 * kd
    dev = float(np.abs(ratio - want).max())
    figures.worst("observer ratio deviation, euler", dev)
    assert dev <= RATIO_TOL, dev
    assert np.all(np.abs(errs[-1]) < np.abs(errs[0]))


def test_euler_full_matrix_gain(arm):
    """A full SPD k_d2: D̃_{k+1} = (I − Ts k_d2) D̃_k as vectors."""
    K = np.array([[6.0, 2.0], [2.0, 9.0]])
    ctrl = observer(arm, K)
    errs = run_sequence(arm, ctrl, np.array([-0.4, 0.9]), steps=30)
    Phi = np.eye(2) - 0.01 * K
    pred = errs[:-1] @ Phi.T
    scale = np.abs(errs[:-1]).max(axis=1)
    assert float((np.abs(errs[1:] - pred).max(axis=1) / scale).max()) <= RATIO_TOL


def test_exact_rule_per_sample_ratio(arm, figures):
    """adaptation='exact': with H = k_d2⁻¹(I − e^{−k_d2 Ts}) the ratio is e^{−k_i Ts}, to 1e-12."""
    kd = np.array([5.0, 40.0])
    Ts = 0.01
    ctrl = observer(arm, kd, adaptation="exact", Ts=Ts)
    H = (1.0 - np.exp(-kd * Ts)) / kd
    errs = run_sequence(arm, ctrl, np.array([0.7, -1.3]), steps=15, H=H)
    ratio = errs[1:] / errs[:-1]
    want = np.exp(-kd * Ts)
    dev = float(np.abs(ratio - want).max())
    figures.worst("observer ratio deviation, exact", dev)
    assert dev <= RATIO_TOL, dev
    # and it is *not* the Euler ratio
    assert np.abs(ratio - (1 - kd * Ts)).min() > 1e-3


def test_exact_rule_allows_large_gain(arm):
    """k_d2·Ts ≥ 2 is rejected only for forward Euler; the exact rule stays stable."""
    kd = np.array([250.0, 5.0])  # k·Ts = 2.5
    with pytest.raises(
        ValueError, match=r"k_d2\*Ts = 2.5 >= 2: discrete \(forward-Euler\) observer unstable"
    ):
        observer(arm, kd)
    ctrl = observer(arm, kd, adaptation="exact")
    H = (1.0 - np.exp(-kd * 0.01)) / kd
    errs = run_sequence(arm, ctrl, np.array([0.7, -1.3]), steps=4, H=H)
    np.testing.assert_allclose(errs[1:, 0] / errs[:-1, 0], np.exp(-2.5), rtol=1e-10)


@pytest.mark.parametrize("kts", [2.0, 2.4])
def test_euler_observer_instability_rejected(arm, kts):
    with pytest.raises(ValueError, match=rf"k_d2\*Ts = {kts:g} >= 2"):
        observer(arm, [kts / 0.01, 5.0])
    with pytest.raises(ValueError, match=r"discrete \(forward-Euler\) observer unstable"):
        observer(arm, np.diag([5.0, kts / 0.01]))


def test_steady_state_and_ramp(arm):
    """Constant D: |D̃| ≤ 1e-8 |D| after 800 samples.  Ramp D = D0 + r t: D̃ → r/k_d2 exactly
    (D̃_{k+1} = (D_{k+1} − D_k) + (1 − Ts k) D̃_k for forward Euler)."""
    kd = np.array([5.0, 12.0])
    ctrl = observer(arm, kd)
    D = np.array([0.7, -1.3])
    errs = run_sequence(arm, ctrl, D, steps=800)
    assert np.all(np.abs(errs[-1]) <= 1e-8 * np.abs(D))
    r = np.array([0.5, -2.0])
    errs = run_sequence(arm, ctrl, D, steps=800, ramp=r)
    np.testing.assert_allclose(errs[-1], r / kd, rtol=1e-9)


def test_no_observer_has_no_estimate(arm):
    ctrl = no_observer(arm, sample_period=0.01, alpha=ALPHA, k1=1.0, k2=1.0, k_d2=[5, 5])
    errs = run_sequence(arm, ctrl, np.array([0.7, -1.3]), steps=5)
    np.testing.assert_array_equal(errs, np.tile([0.7, -1.3], (6, 1)))


# ------------------------------------------------ composed controller, closed loop


def test_closed_loop_rejects_constant_disturbance(rigid2):
    """Rigid 2-link arm (B = M⁻¹ is exact), set point, constant f_d = 0.3 N m on both joints.

    With the observer the tracking error goes to 0; without it the equilibrium error is
    e1 = (I + k2 k1)⁻¹ B(q) f_d (from 0 = B u + B f_d and B u = −k2 k1 e1 − e1 at rest).
    """
    arm = rigid2
    yr = np.array([0.3, -0.4])
    ref = SinusoidalReference(amplitude=(0.0, 0.0), frequency=(0.0, 0.0), offset=tuple(yr))
    fd = SinusoidalDisturbance(offset=0.3, amplitude=0.0)
    kw = dict(sample_period=0.001, alpha=[0.0, 0.0], k1=[2.0, 2.0], k2=[2.0, 2.0])
    obs = simulate(
        arm, observer_control(arm, k_d2=[5.0, 5.0], **kw), ref, t_final=16.0, disturbance=fd
    )
    none = simulate(arm, no_observer(arm, **kw), ref, t_final=16.0, disturbance=fd)
    assert obs.status == none.status == "ok"
    assert np.abs(obs.e[-1]).max() <= 1e-9
    assert np.abs(obs.e[0]).max() == 0.0 and np.abs(obs.e).max() > 1e-3  # it was disturbed
    q = none.q[-1]
    B = np.linalg.inv(arm.mass_matrix(q))
    e_expected = np.linalg.solve(np.eye(2) + 4.0 * np.eye(2), B @ np.array([0.3, 0.3]))
    np.testing.assert_allclose(none.e[-1], e_expected, rtol=1e-6)
    # D̂ converged to the lumped disturbance B f_d
    Bo = np.linalg.inv(arm.mass_matrix(obs.q[-1]))
    np.testing.assert_allclose(obs.diagnostics["observer_estimate"][-1], Bo @ [0.3, 0.3], rtol=1e-7)
