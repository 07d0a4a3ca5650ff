"""L1.6: the rigid limit (m = 0) against the textbook closed form, and static deflection.

Rigid 2-link arm (written here by hand): uniform rods m_i = ρ_i l_i, hub inertia J_h1 turning
with link 1, hub 2 (m_h2 at joint 2, J_h2 turning with link 2), payload (m_p, J_p) at the tip
turning with link 2; c2 = cos θ_2, a = (m_2/2 + m_p) l_1 l_2:

    M11 = J_h1 + m1 l1²/3 + J_h2 + m_h2 l1² + m2 (l1² + l2²/3) + J_p + m_p (l1² + l2²) + 2a c2
    M12 = J_h2 + m2 l2²/3 + J_p + m_p l2² + a c2
    M22 = J_h2 + m2 l2²/3 + J_p + m_p l2²
    S   = a sin θ_2 [−(2 θ̇1 θ̇2 + θ̇2²), θ̇1²]
    G   = g [(m1/2 + m_h2 + m2 + m_p) l1 cos θ1 + b cos(θ1+θ2),  b cos(θ1+θ2)],  b = (m2/2 + m_p) l2
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import tolerances as tol
from reference.arms import GRAVITY, general_params

import flexarm


def _rigid_two_link(p, q, qd):
    l1, l2 = (lk.length for lk in p.links)
    m1, m2 = (lk.mass for lk in p.links)
    jh1, jh2 = (lk.hub_inertia for lk in p.links)
    mh2 = p.links[1].hub_mass
    mp, jp, g = p.payload_mass, p.payload_inertia, p.gravity
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    a = (m2 / 2 + mp) * l1 * l2
    m22 = jh2 + m2 * l2**2 / 3 + jp + mp * l2**2
    m11 = jh1 + m1 * l1**2 / 3 + mh2 * l1**2 + m2 * l1**2 + mp * l1**2 + m22 + 2 * a * c2
    m12 = m22 + a * c2
    M = np.array([[m11, m12], [m12, m22]])
    S = a * s2 * np.array([-(2 * qd[0] * qd[1] + qd[1] ** 2), qd[0] ** 2])
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    G = g * np.array(
        [(m1 / 2 + mh2 + m2 + mp) * l1 * c1 + (m2 / 2 + mp) * l2 * c12, (m2 / 2 + mp) * l2 * c12]
    )
    return M, S, G


@pytest.mark.parametrize("inertia", ["first_order", "full"])
def test_rigid_two_link_matches_textbook(inertia, rng, figures):
    p = general_params(2, 0, gravity=GRAVITY)
    arm = flexarm.FlexibleArm(p, inertia=inertia)
    assert arm.N == 2
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-3.0, 3.0, 2)
        M, S, G = _rigid_two_link(p, q, qd)
        eM = np.abs(arm.mass_matrix(q) - M).max() / np.abs(M).max()
        eS = np.abs(arm.bias_forces(q, qd) - S).max() / (np.abs(M).max() * np.abs(qd).max() ** 2)
        eG = np.abs(arm.gravity_forces(q) - G).max() / np.abs(G).max()
        worst = max(worst, eM, eS, eG)
        assert eM <= tol.RIGID and eS <= tol.RIGID and eG <= tol.RIGID, (eM, eS, eG)
        # forward dynamics is M⁻¹(u − S − G)
        u = rng.normal(size=2)
        np.testing.assert_allclose(
            arm.forward_dynamics(q, qd, u),
            np.linalg.solve(M, u - S - G),
            rtol=tol.LINALG,
            atol=tol.LINALG,
        )
    figures.worst("rigid 2-link vs textbook (relative, M/S/G)", worst, where=inertia)


@pytest.mark.parametrize("inertia", ["first_order", "full"])
def test_rigid_one_link_matches_textbook(inertia, rng):
    p = general_params(1, 0, gravity=GRAVITY)
    lk = p.links[0]
    arm = flexarm.FlexibleArm(p, inertia=inertia)
    J = (
        lk.hub_inertia
        + lk.mass * lk.length**2 / 3
        + p.payload_inertia
        + p.payload_mass * lk.length**2
    )
    for _ in range(50):
        q, qd = rng.uniform(-np.pi, np.pi, 1), rng.uniform(-3, 3, 1)
        assert arm.mass_matrix(q)[0, 0] == pytest.approx(J, rel=tol.RIGID)
        assert arm.bias_forces(q, qd)[0] == 0.0
        G = GRAVITY * (lk.mass / 2 + p.payload_mass) * lk.length * np.cos(q[0])
        assert arm.gravity_forces(q)[0] == pytest.approx(G, rel=tol.RIGID, abs=tol.RIGID * GRAVITY)
    assert arm.natural_frequencies().size == 0


def _one_link(EI, n_modes, gravity=GRAVITY):
    return general_params(1, n_modes, gravity=gravity, flexural_rigidity=EI)


@pytest.mark.parametrize("theta", [(0.0, 0.0), (0.4, -1.1)])
def test_static_deflection_scales_as_inverse_EI(theta):
    """First-order model: G_δ does not depend on δ, and the modes do not depend on EI
    (only on μ, j), so δ* = −K2⁻¹G_δ(θ) ∝ 1/EI exactly.  Full model: EI·δ* tends to the same
    limit with an error O(1/EI)."""
    ei = np.array([3.1, 31.0, 310.0, 3100.0])
    scaled = {}
    for inertia in ("first_order", "full"):
        rows = []
        for k in ei:
            p = general_params(2, 2, gravity=GRAVITY, flexural_rigidity=[k, k * 2.3 / 3.1])
            arm = flexarm.FlexibleArm(p, inertia=inertia)
            rows.append(k * arm.equilibrium(theta)[2:])
        scaled[inertia] = np.array(rows)
    fo, full = scaled["first_order"], scaled["full"]
    np.testing.assert_allclose(fo, np.broadcast_to(fo[0], fo.shape), rtol=tol.LINALG)
    err = np.abs(full - fo[0]).max(axis=1)
    assert np.all(err[1:] < err[:-1] / 5.0), err  # ≈ 10x per decade of EI
    assert err[-1] <= tol.STATIC_EI_LIMIT * np.abs(fo[0]).max()


@pytest.mark.parametrize("inertia", ["first_order", "full"])
@pytest.mark.parametrize("ei", [3.1, 31.0, 310.0])
@pytest.mark.parametrize("theta", [(0.0, 0.0), (0.4, -1.1)])
def test_equilibrium_converges_without_warnings(theta, ei, inertia):
    """equilibrium() solves K2 δ + G_δ(θ, δ) = 0 (linear in δ for the first-order model); it
    must return the root without a RuntimeWarning (filterwarnings = error in this project).
    Regression: scipy's fsolve with xtol = 1e-13 warned "not making good progress" at
    θ = (0, 0), EI = 31 N·m², first order, after converging to round-off."""
    p = general_params(2, 2, gravity=GRAVITY, flexural_rigidity=[ei, ei * 2.3 / 3.1])
    arm = flexarm.FlexibleArm(p, inertia=inertia)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        q = arm.equilibrium(theta)
    resid = (arm.stiffness_matrix() @ q + arm.gravity_forces(q))[2:]
    assert np.abs(resid).max() <= tol.LINALG * np.abs(arm.gravity_forces(q)).max()
    assert not caught, [str(w.message) for w in caught]


def test_static_gravity_deflection_converges_to_cantilever(figures):
    """1 link at θ = 0 under gravity: exact tip deflection of a clamped beam with self-weight and
    a tip mass, w(l) = −g (ρ l⁴/(8EI) + m_p l³/(3EI)), and slope −g (ρl³/(6EI) + m_p l²/(2EI))."""
    errs = []
    for m in (1, 2, 3, 4, 5):
        p = _one_link(3.1, m)
        arm = flexarm.FlexibleArm(p)
        lk = p.links[0]
        q = arm.equilibrium([0.0])
        tip = arm.tip_positions(q)[0]
        md = arm.modes[0]
        g = p.gravity
        w_exact = -g * (
            lk.rho * lk.length**4 / (8 * lk.EI) + p.payload_mass * lk.length**3 / (3 * lk.EI)
        )
        s_exact = -g * (
            lk.rho * lk.length**3 / (6 * lk.EI) + p.payload_mass * lk.length**2 / (2 * lk.EI)
        )
        errs.append((abs(tip[1] / w_exact - 1), abs(md.tip_slope @ q[1:] / s_exact - 1)))
        assert tip[0] == pytest.approx(lk.length, rel=tol.ROUNDOFF)  # no foreshortening
    errs = np.array(errs)
    figures.record("static gravity tip deflection rel. error, 1 link, m=1..5", errs[:, 0])
    assert errs[3, 0] <= tol.STATIC_GRAVITY_M4, errs
    assert errs[-1, 0] < errs[0, 0] / 100, errs
