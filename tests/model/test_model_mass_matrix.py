"""L1.1 and L1.2: M(q) symmetric positive definite; invariance under base rotation; gravity.

Random states: θ ~ U(−π, π), every link's deflection at most 10 % of its length and its
slope at most 0.2 rad (reference.arms.random_state); the general arms of reference.arms
(never all-one values).  The first-order M is a truncated Taylor polynomial, so it can lose
definiteness where the neglected terms are not small: with the deflection bound alone (higher
modes then reach tip slopes of ~1 rad) it does, for 3 links; the full M never does.
"""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference.arms import (
    GRAVITY,
    assert_not_degenerate,
    coordinate_lengths,
    coordinate_steps,
    general_arm,
    random_state,
)

CONFIGS = [(n, m) for n in (1, 2, 3) for m in (1, 2, 3)]
INERTIA = ("first_order", "full")
N_STATES = 1000


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), CONFIGS)
def test_mass_matrix_symmetric_positive_definite(n, m, inertia, rng, figures):
    arm = general_arm(n, m, inertia)
    assert_not_degenerate(arm.params)
    # bounds at rest (δ = 0) over θ, to which the deflected states are compared
    rest = []
    for _ in range(64):
        q = np.zeros(arm.N)
        q[:n] = rng.uniform(-np.pi, np.pi, n)
        rest.append(np.linalg.eigvalsh(arm.mass_matrix(q)))
    rest = np.array(rest)
    lo_rest, hi_rest = rest[:, 0].min(), rest[:, -1].max()

    lam_min, lam_max, cond_max, asym = np.inf, 0.0, 0.0, 0.0
    for _ in range(N_STATES):
        q, _ = random_state(arm, rng)
        M = arm.mass_matrix(q)
        asym = max(asym, np.abs(M - M.T).max() / np.abs(M).max())
        np.linalg.cholesky(M)  # raises LinAlgError if not positive definite
        lam = np.linalg.eigvalsh(M)
        lam_min = min(lam_min, lam[0])
        lam_max = max(lam_max, lam[-1])
        cond_max = max(cond_max, lam[-1] / lam[0])
    msg = (
        f"n={n} m={m} {inertia}: lambda_min={lam_min:.4g}, lambda_max={lam_max:.4g}, "
        f"max cond={cond_max:.4g} over {N_STATES} states (rest: [{lo_rest:.4g}, {hi_rest:.4g}])"
    )
    figures.record(
        f"M bounds n={n} m={m} {inertia} [lam_min, lam_max, cond_max]", [lam_min, lam_max, cond_max]
    )
    assert asym <= tol.M_SYMMETRY, msg
    assert lam_min > 0.0, msg
    assert lam_min >= lo_rest / tol.M_EIG_BOUND_FACTOR, msg
    assert lam_max <= hi_rest * tol.M_EIG_BOUND_FACTOR, msg


@pytest.mark.parametrize(("n", "m"), [(2, 3), (3, 2), (3, 3)])
def test_full_mass_matrix_positive_definite_at_large_slopes(n, m, rng):
    """The exact kinetic energy is positive definite for any δ: deflection bound only."""
    arm = general_arm(n, m, "full")
    for _ in range(N_STATES):
        q, _ = random_state(arm, rng, max_slope=None)
        np.linalg.cholesky(arm.mass_matrix(q))


@pytest.mark.parametrize(("n", "m"), [(1, 3), (2, 2), (3, 2), (3, 3)])
def test_first_order_mass_matrix_is_taylor_polynomial_of_full(n, m, rng, figures):
    """M_fo(θ, δ) = M(θ, 0) + d/dε M(θ, εδ)|₀ and U_fo likewise, with M, U those of "full"
    (d/dε by FD6; the full model is analytic in ε).  This relates the two inertia options
    directly (the sympy check derives each separately), reaches n = 3 with m = 3, and shows
    that where M_fo is indefinite (slopes of ~1 rad) it is the truncation, not a bug."""
    from reference.numdiff import central6

    fo = general_arm(n, m, "first_order", gravity=GRAVITY)
    full = general_arm(n, m, "full", gravity=GRAVITY)
    indefinite = 0
    n_states = N_STATES
    for _ in range(n_states):
        q, _ = random_state(fo, rng, max_slope=None)
        rest = q.copy()
        rest[n:] = 0.0
        d = q - rest
        taylor = full.mass_matrix(rest) + central6(
            lambda t, r=rest, d=d: full.mass_matrix(r + t * d), 1e-2
        )
        M = fo.mass_matrix(q)
        assert np.abs(M - taylor).max() <= tol.FD6 * np.abs(M).max()
        u_taylor = _gravity_potential(full, rest) + central6(
            lambda t, r=rest, d=d: _gravity_potential(full, r + t * d), 1e-2
        )
        assert abs(_gravity_potential(fo, q) - u_taylor) <= tol.FD6 * _u_scale(fo)
        indefinite += np.linalg.eigvalsh(M)[0] <= 0.0
    figures.record(
        f"first-order M indefinite, states with 10% deflection and no slope bound, n={n} m={m}",
        f"{indefinite}/{n_states}",
    )


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), [(1, 2), (2, 2), (3, 1), (2, 3)])
def test_mass_and_bias_independent_of_base_angle(n, m, inertia, rng):
    """A base rotation (θ_1 → θ_1 + φ) changes neither M nor S (nor T)."""
    arm = general_arm(n, m, inertia)
    for _ in range(50):
        q, qd = random_state(arm, rng)
        q2 = q.copy()
        q2[0] += rng.uniform(-np.pi, np.pi)
        M1, M2 = arm.mass_matrix(q), arm.mass_matrix(q2)
        S1, S2 = arm.bias_forces(q, qd), arm.bias_forces(q2, qd)
        assert np.abs(M1 - M2).max() <= tol.BASE_ROTATION * np.abs(M1).max()
        s_scale = np.abs(M1).max() * np.abs(qd).max() ** 2
        assert np.abs(S1 - S2).max() <= tol.BASE_ROTATION * s_scale
        assert arm.kinetic_energy(q, qd) == pytest.approx(
            arm.kinetic_energy(q2, qd), rel=tol.BASE_ROTATION
        )


@pytest.mark.parametrize("inertia", INERTIA)
def test_no_gravity_forces_in_horizontal_plane(inertia, rng):
    arm = general_arm(2, 2, inertia, gravity=0.0)
    K = arm.stiffness_matrix()
    for _ in range(50):
        q, _ = random_state(arm, rng)
        assert np.all(arm.gravity_forces(q) == 0.0)
        assert arm.potential_energy(q) == pytest.approx(0.5 * q @ K @ q, rel=tol.ROUNDOFF, abs=0.0)


def _gravity_potential(arm, q):
    return arm.potential_energy(q) - 0.5 * q @ arm.stiffness_matrix() @ q


def _u_scale(arm):
    p = arm.params
    mass = sum(lk.mass + lk.hub_mass for lk in p.links) + p.payload_mass
    return abs(p.gravity) * mass * sum(lk.length for lk in p.links)


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), [(1, 2), (2, 2), (3, 2)])
def test_rotating_gravity_is_shifting_base_angle(n, m, inertia, rng):
    """U_g = g Σ∫ŷ·p dm and every point is p = R(θ_1) p'(θ_2.., δ), so as a function of θ_1

        U_g(θ_1 + ψ) = cos ψ U_g(θ_1) + sin ψ U_g(θ_1 + π/2):

    U_g(θ_1 + ψ) is the potential of the arm at θ_1 with gravity rotated by −ψ.  The
    first-order truncation is in δ, not θ_1, so it keeps this exactly.  G(q) likewise, and
    θ_1 → θ_1 + π is g → −g, i.e. (U_g and G being linear in g) a sign change.
    """
    arm = general_arm(n, m, inertia, gravity=GRAVITY)
    scale_u = _u_scale(arm)
    for _ in range(50):
        q, _ = random_state(arm, rng)
        psi = rng.uniform(-np.pi, np.pi)
        shifted = [q.copy() for _ in range(3)]
        for s, d in zip(shifted, (psi, np.pi / 2, np.pi), strict=True):
            s[0] += d
        u0, u_psi, u_90, u_180 = (_gravity_potential(arm, x) for x in (q, *shifted))
        assert (
            abs(u_psi - (np.cos(psi) * u0 + np.sin(psi) * u_90)) <= tol.GRAVITY_HARMONIC * scale_u
        )
        assert abs(u_180 + u0) <= tol.GRAVITY_HARMONIC * scale_u
        g0, g_psi, g_90, g_180 = (arm.gravity_forces(x) for x in (q, *shifted))
        scale_g = np.abs(g0).max() + np.abs(g_90).max()
        resid = g_psi - (np.cos(psi) * g0 + np.sin(psi) * g_90)
        assert np.abs(resid).max() <= tol.GRAVITY_HARMONIC * scale_g
        assert np.abs(g_180 + g0).max() <= tol.GRAVITY_HARMONIC * scale_g


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), [(1, 3), (2, 2), (3, 1)])
def test_gravity_forces_are_gradient_of_gravity_potential(n, m, inertia, rng):
    """G = ∂U_g/∂q, with ∂/∂q_k by 6th-order central differences of potential_energy."""
    from reference.numdiff import central6

    arm = general_arm(n, m, inertia, gravity=GRAVITY)
    steps = coordinate_steps(arm)
    for _ in range(20):
        q, _ = random_state(arm, rng)
        G = arm.gravity_forces(q)
        fd = np.array(
            [
                central6(
                    lambda t, k=k, q=q: _gravity_potential(arm, q + t * np.eye(arm.N)[k]), steps[k]
                )
                for k in range(arm.N)
            ]
        )
        scale = _u_scale(arm) / coordinate_lengths(arm)
        assert np.all(np.abs(fd - G) <= tol.FD6 * scale), (fd - G) / scale
