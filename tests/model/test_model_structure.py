"""L1.5: structure of K and D, and the clamped-mass modes (normalisation, orthogonality,
boundary conditions, the beam equation), checked with an independent quadrature
(composite Gauss-Legendre, 16 panels x 16 nodes) of ``LinkModes.shapes``."""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference.arms import (
    HUB_INERTIA,
    HUB_MASS,
    LENGTH,
    PAYLOAD_INERTIA,
    PAYLOAD_MASS,
    RHO,
    general_arm,
    general_params,
)
from reference.numdiff import central6
from reference.quadrature import composite_gauss

import flexarm
from flexarm.model import MAX_MODES, link_modes, tip_loads


def _all_link_modes():
    """(label, LinkModes) for every link of a set of arms, up to MAX_MODES modes."""
    out = []
    for n in (1, 2, 3):
        arm = flexarm.FlexibleArm(general_params(n, MAX_MODES))
        out += [(f"general n={n} link {i + 1}", md) for i, md in enumerate(arm.modes)]
    for name, params in (
        ("paper", flexarm.paper_arm(4)),
        ("deluca", flexarm.deluca_siciliano_arm(4)),
    ):
        arm = flexarm.FlexibleArm(params)
        out += [(f"{name} link {i + 1}", md) for i, md in enumerate(arm.modes)]
    out.append(("clamped-free", link_modes(0.7, 0.42, 3.1, 0.0, 0.0, MAX_MODES)))
    return out


LINK_MODES = _all_link_modes()
IDS = [label for label, _ in LINK_MODES]


@pytest.mark.parametrize(("label", "md"), LINK_MODES, ids=IDS)
def test_modes_normalised_and_orthogonal_in_tip_mass_inner_product(label, md):
    """∫ρφ_jφ_k + M_tip φ_j(l)φ_k(l) + J_tip φ_j'(l)φ_k'(l) = m_link δ_jk (docs/model.md §2–4)."""
    x, w = composite_gauss(md.length)
    phi = md.shapes(x)
    e, g = md.shapes(md.length)[:, 0], md.shapes(md.length, 1)[:, 0]
    gram = (
        md.rho * (phi * w) @ phi.T + md.tip_mass * np.outer(e, e) + md.tip_inertia * np.outer(g, g)
    )
    assert np.allclose(
        gram, md.mass * np.eye(md.n_modes), rtol=0, atol=tol.MODAL_INTEGRAL * md.mass
    )
    np.testing.assert_allclose(md.tip_value, e, rtol=tol.ROUNDOFF, atol=tol.ROUNDOFF)
    np.testing.assert_allclose(md.tip_slope, g, rtol=tol.ROUNDOFF, atol=tol.ROUNDOFF / md.length)


@pytest.mark.parametrize(("label", "md"), LINK_MODES, ids=IDS)
def test_bending_stiffness_is_diagonal_m_link_omega_squared(label, md):
    """EI∫φ_j''φ_k'' = diag(m_link ω_j²) = K2 block; the ``bending`` property agrees."""
    x, w = composite_gauss(md.length)
    d2 = md.shapes(x, 2)
    bend = md.EI * (d2 * w) @ d2.T
    K = np.diag(md.stiffness)
    np.testing.assert_allclose(md.stiffness, md.mass * md.omega**2, rtol=tol.ROUNDOFF)
    assert np.abs(bend - K).max() <= tol.MODAL_INTEGRAL * K.max()
    assert np.abs(md.bending - K).max() <= tol.MODAL_INTEGRAL * K.max()


@pytest.mark.parametrize(("label", "md"), LINK_MODES, ids=IDS)
def test_modal_integrals_against_independent_quadrature(label, md):
    x, w = composite_gauss(md.length)
    phi = md.shapes(x)
    np.testing.assert_allclose(md.v, md.rho * phi @ w, rtol=0, atol=tol.MODAL_INTEGRAL * md.mass)
    np.testing.assert_allclose(
        md.w, md.rho * phi @ (w * x), rtol=0, atol=tol.MODAL_INTEGRAL * md.mass * md.length
    )
    np.testing.assert_allclose(
        md.Z, md.rho * (phi * w) @ phi.T, rtol=0, atol=tol.MODAL_INTEGRAL * md.mass
    )
    assert np.all(md.v > 0.0), f"sign convention ∫ρφ > 0 violated: {md.v}"


@pytest.mark.parametrize(("label", "md"), LINK_MODES, ids=IDS)
def test_modes_solve_clamped_mass_boundary_value_problem(label, md):
    """φ(0) = φ'(0) = 0; EI φ'''' = ρω²φ; EI φ''(l) = ω² J_tip φ'(l); EI φ'''(l) = −ω² M_tip φ(l);
    and each derivative of ``shapes`` is the FD6 derivative of the one below."""
    l = md.length
    x = np.linspace(0.0, l, 101)
    d = [md.shapes(x, k) for k in range(5)]
    beta = md.beta[:, None]
    amp = np.abs(d[0]).max(axis=1, keepdims=True)
    for k in (0, 1):
        assert np.all(np.abs(md.shapes(0.0, k)) <= tol.ROUNDOFF * (beta**k * amp)), (
            k,
            md.shapes(0.0, k),
        )
    assert np.all(np.abs(d[4] - beta**4 * d[0]) <= tol.MODE_ODE * beta**4 * amp)
    np.testing.assert_allclose(md.omega**2, md.EI * md.beta**4 / md.rho, rtol=tol.ROUNDOFF)
    tip = [md.shapes(l, k)[:, 0] for k in range(4)]
    w2 = md.omega**2
    scale = md.EI * md.beta**3 * amp[:, 0] * (1.0 + md.beta * l)
    assert np.all(np.abs(md.EI * tip[2] - w2 * md.tip_inertia * tip[1]) <= tol.MODE_ODE * scale)
    assert np.all(np.abs(md.EI * tip[3] + w2 * md.tip_mass * tip[0]) <= tol.MODE_ODE * scale)
    xi = np.linspace(0.1 * l, 0.9 * l, 9)
    h = 0.02 / md.beta.max()
    for k in range(4):
        fd = central6(lambda t, k=k: md.shapes(xi + t, k), h)
        assert np.all(np.abs(fd - md.shapes(xi, k + 1)) <= tol.FD6 * beta ** (k + 1) * amp), k


def test_clamped_free_tip_value_is_two():
    """Clamped-free modes normalised to ∫φ² = L (here ∫ρφ² = ρL) have φ(L)² = 4."""
    md = link_modes(0.7, 0.42, 3.1, 0.0, 0.0, MAX_MODES)
    np.testing.assert_allclose(md.tip_value**2, 4.0, rtol=tol.CLAMPED_FREE_TIP)


def test_tip_loads_follow_spec_table():
    """M_tip and J_tip of docs/model.md §2–4: for 2 links J_tip = J_h2 + ρ_2 l_2³/3 + J_p + m_p l_2²."""
    two = general_params(2, 2)
    (m1, j1), (m2, j2) = tip_loads(two)
    l2, rho2 = LENGTH[1], RHO[1]
    assert m1 == pytest.approx(HUB_MASS[1] + rho2 * l2 + PAYLOAD_MASS, rel=tol.ROUNDOFF)
    assert j1 == pytest.approx(
        HUB_INERTIA[1] + rho2 * l2**3 / 3 + PAYLOAD_INERTIA + PAYLOAD_MASS * l2**2, rel=tol.ROUNDOFF
    )
    assert (m2, j2) == (PAYLOAD_MASS, PAYLOAD_INERTIA)
    three = general_params(3, 2)
    loads = tip_loads(three)
    l2, l3, rho3 = LENGTH[1], LENGTH[2], RHO[2]
    # about joint 2: hub 2, link 2 (∫_0^l2 ρ2 x²), hub 3 at l2, link 3 (∫_l2^{l2+l3} ρ3 x²), payload
    m_tip = HUB_MASS[1] + RHO[1] * l2 + HUB_MASS[2] + rho3 * l3 + PAYLOAD_MASS
    j_tip = (
        HUB_INERTIA[1]
        + RHO[1] * l2**3 / 3
        + HUB_INERTIA[2]
        + HUB_MASS[2] * l2**2
        + rho3 * ((l2 + l3) ** 3 - l2**3) / 3
        + PAYLOAD_INERTIA
        + PAYLOAD_MASS * (l2 + l3) ** 2
    )
    assert loads[0] == pytest.approx((m_tip, j_tip), rel=tol.ROUNDOFF)
    assert loads[1] == pytest.approx(
        (
            HUB_MASS[2] + rho3 * l3 + PAYLOAD_MASS,
            HUB_INERTIA[2] + rho3 * l3**3 / 3 + PAYLOAD_INERTIA + PAYLOAD_MASS * l3**2,
        ),
        rel=tol.ROUNDOFF,
    )
    arm = flexarm.FlexibleArm(three)
    for md, (mt, jt), lk in zip(arm.modes, loads, three.links, strict=True):
        ref = link_modes(lk.length, lk.rho, lk.EI, mt, jt, lk.n_modes)
        np.testing.assert_array_equal(md.omega, ref.omega)


@pytest.mark.parametrize(("n", "m"), [(1, 3), (2, 2), (3, 2), ((2, 0), None)], ids=str)
def test_stiffness_and_damping_structure(n, m):
    if m is None:
        n, m = len(n), tuple(n)
    arm = general_arm(n, m, damped=True)
    K, D = arm.stiffness_matrix(), arm.damping_matrix()
    for A in (K, D):
        assert A.shape == (arm.N, arm.N)
        np.testing.assert_array_equal(A, A.T)
        assert np.linalg.eigvalsh(A).min() >= 0.0
    assert np.all(K[: arm.n, :] == 0.0) and np.all(K[:, : arm.n] == 0.0)
    for i, (md, lk) in enumerate(zip(arm.modes, arm.params.links, strict=True)):
        sl = arm.delta_slice(i)
        np.testing.assert_allclose(np.diag(K)[sl], lk.mass * md.omega**2, rtol=tol.ROUNDOFF)
        np.testing.assert_allclose(
            np.diag(D)[sl], 2 * lk.damping_ratio * lk.mass * md.omega, rtol=tol.ROUNDOFF
        )
        assert D[i, i] == lk.joint_damping
    assert np.count_nonzero(K - np.diag(np.diag(K))) == 0
    assert np.count_nonzero(D - np.diag(np.diag(D))) == 0
