"""The Karnopp joint friction on the fast arm's kernel (``effects.friction_core``, the one
the simulation loop runs) against the dense-model kernel it replaced in the loop
(``effects.friction_dynamics``) and against the stick-band rule by hand.

``friction_core`` gets q̈ from the fast forward-dynamics kernel and each column ∂q̈/∂τ_j =
M⁻¹e_j from the Cholesky factor that kernel leaves behind; ``friction_dynamics`` gets q̈
from the dense model and the column from a second forward dynamics with τ_j + 1.  The two
are the same physics computed two ways: they must agree to round-off in every regime
(slipping, sticking, breaking away, several joints in the band at once).
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

import flexarm
from flexarm.model import _kernels as kn
from flexarm.sim.effects import friction_core, friction_dynamics, friction_workspace_size

VS = 1e-3  # rad/s, the stick band
TAU_S = 4e-3  # s, the band's time constant (four RK4 steps of 1 ms)


@njit(cache=False)
def _core(q, qd, tau, ad, fc, fs, vs, tau_s):
    N = ad.N
    na = ad.ang.shape[0]
    ws = np.full(kn.fd_workspace_size(N, na), np.nan)  # content on entry must not matter
    M, A, P, G, F, Fp, W, R = kn.fd_split(ws, N, na)
    fw = np.full(friction_workspace_size(N, ad.n), np.nan)
    out = np.empty(N)
    ok = friction_core(q, qd, tau, ad.n, ad.ang, ad.lp_r, ad.lp_c, ad.K, ad.D, M, A, P, G, F,
                       Fp, W, R, fc, fs, vs, tau_s, fw, out)  # fmt: skip
    return out, ok


def _arm(n_modes=2):
    return flexarm.FlexibleArm(flexarm.model.paper_arm(n_modes=n_modes, damping_ratio=0.01))


def _state(arm, rng, rates, modal_rate=0.5):
    N = arm.N
    q = 0.3 * rng.standard_normal(N)
    q[arm.n :] *= 0.01  # modal amplitudes of a few mm
    qd = modal_rate * rng.standard_normal(N)
    qd[: arm.n] = rates
    return q, qd


CASES = {
    # joint rates (rad/s), drive torques (N m), Coulomb and stiction levels (N m)
    "both slipping": ([0.4, -0.2], [0.5, -0.3], [0.2, 0.1], [0.3, 0.15]),
    "both sticking": ([2e-4, -5e-4], [0.05, -0.02], [0.5, 0.4], [0.8, 0.6]),
    "one sticks, one slips": ([1e-4, 0.7], [0.1, 0.2], [0.5, 0.2], [0.7, 0.3]),
    "one breaks away": ([1e-4, -2e-4], [0.05, 5.0], [0.5, 0.2], [0.7, 0.3]),
    "both break away": ([1e-4, -2e-4], [6.0, -5.0], [0.5, 0.2], [0.7, 0.3]),
    "no friction on joint 2": ([1e-4, 2e-4], [0.05, 0.3], [0.5, 0.0], [0.7, 0.0]),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("n_modes", [1, 2])
def test_fast_friction_kernel_agrees_with_the_dense_one(case, n_modes):
    rates, tau, fc, fs = (np.array(v, dtype=float) for v in CASES[case])
    arm = _arm(n_modes)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd = _state(arm, rng, rates)
        ref, _f, ok_ref = friction_dynamics(q, qd, tau, arm.data, fc, fs, VS, TAU_S)
        got, ok = _core(q, qd, tau, arm.data, fc, fs, VS, TAU_S)
        assert ok and ok_ref
        scale = np.max(np.abs(ref))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * scale)


def test_sticking_joints_follow_the_band_rule_by_hand():
    """In the band and below the stiction, q̈_j = −q̇_j/τ_s on every sticking joint (the
    velocity sink), whatever the drive torque; the slipping joint feels −F_c sign q̇."""
    arm = _arm()
    rng = np.random.default_rng(3)
    fc = np.array([5.0, 4.0])  # levels far above what the slow state's coupling asks for
    fs = np.array([8.0, 6.0])
    for _ in range(5):
        q, qd = _state(arm, rng, [3e-4, -6e-4], modal_rate=0.01)
        tau = np.array([0.05, -0.03])
        got, ok = _core(q, qd, tau, arm.data, fc, fs, VS, TAU_S)
        assert ok
        np.testing.assert_allclose(got[:2], -qd[:2] / TAU_S, rtol=1e-9)
    # joint 2 slips: its friction is −F_c sign(q̇); joint 1 sticks
    q, qd = _state(arm, rng, [3e-4, 0.5], modal_rate=0.01)
    tau = np.array([0.05, 0.2])
    got, ok = _core(q, qd, tau, arm.data, fc, fs, VS, TAU_S)
    assert ok
    assert got[0] == pytest.approx(-qd[0] / TAU_S, rel=1e-9)
    # the same joint 2 without friction, under τ_2 − F_c: the same q̈ (joint 1 still sticks)
    got2, _ = _core(q, qd, tau - np.array([0.0, fc[1]]), arm.data, fc, np.array([fs[0], 0.0]),
                    VS, TAU_S)  # fmt: skip
    np.testing.assert_allclose(got, got2, rtol=0, atol=1e-12 * np.max(np.abs(got)))


def test_a_joint_breaks_away_above_its_stiction():
    """Held torque above F_s: the joint slips against F_c (in the direction of the
    torque that would hold it), so its q̈ is that of a frictionless joint under τ ∓ F_c."""
    arm = _arm()
    rng = np.random.default_rng(5)
    fc = np.array([50.0, 0.2])  # joint 1 is held by a level far above the coupling
    fs = np.array([70.0, 0.3])
    q, qd = _state(arm, rng, [0.0, 0.0], modal_rate=0.01)
    tau = np.array([0.0, 5.0])  # joint 2 cannot be held
    got, ok = _core(q, qd, tau, arm.data, fc, fs, VS, TAU_S)
    assert ok
    assert got[0] == pytest.approx(0.0, abs=1e-9)  # joint 1 at rest and sticking
    # joint 2 slips with −F_c: the same as no friction on it under τ_2 − F_c
    ref, _ = _core(q, qd, tau - np.array([0.0, fc[1]]), arm.data, fc, np.array([fs[0], 0.0]),
                   VS, TAU_S)  # fmt: skip
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
