"""Cheap arm construction (issue 6): the fast build gives the data of the original algorithm.

The reference below is the original construction, kept here deliberately slow and plain:
a fresh ``leggauss(240)`` per link, the point-by-point frequency-root scan, one mode at a
time for the shapes, and the fast-form fit from one compiled call per sample and one
least-squares solve per δ-coefficient.  Only the compiled generic mass matrix (the model's
definition) and the closed-form boundary-matrix null vector are shared with the code under
test.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference.arms import general_params
from scipy.optimize import brentq

import flexarm
from flexarm.model import _kernels as kn
from flexarm.model import modes as md_mod

# ---------------------------------------------------------------- reference (original)


def _ref_roots(n_roots, mu, j):
    """The original scan: one scalar evaluation per point, brentq on each sign change."""
    f = md_mod.frequency_function
    roots = []
    lo = 1e-6
    f_lo = f(lo, mu, j)
    while len(roots) < n_roots:
        hi = lo + min(0.01, 0.01 * lo) if lo < 1.0 else lo + 0.01
        f_hi = f(hi, mu, j)
        if f_lo == 0.0:
            roots.append(lo)
        elif f_lo * f_hi < 0.0:
            roots.append(brentq(f, lo, hi, args=(mu, j), xtol=1e-15, rtol=1e-15))
        lo, f_lo = hi, f_hi
        assert lo <= 200.0
    return np.array(roots[:n_roots])


def _ref_shapes(beta, coef, length, x, derivative=0):
    x = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.empty((beta.size, x.size))
    for k in range(beta.size):
        bt = beta[k]
        a, b, p = coef[k]
        lam = bt * length
        bx = bt * x
        grow = 2.0 * np.exp(bx - lam) / (1.0 + np.exp(-2.0 * lam))
        decay = np.exp(-bx)
        s, c = np.sin(bx), np.cos(bx)
        trig = [a * s + b * c, a * c - b * s, -a * s - b * c, -a * c + b * s][derivative % 4]
        sign_decay = 1.0 if derivative % 2 == 0 else -1.0
        hyper = -(p * grow + sign_decay * (b - a) * decay) / 2.0
        out[k] = bt**derivative * (trig + hyper)
    return out


def _ref_link(length, rho, EI, m_tip, j_tip, m):
    """Dictionary of the original LinkModes quantities of one link."""
    lam = _ref_roots(m, m_tip / (rho * length), j_tip / (rho * length**3))
    beta = lam / length
    omega = beta**2 * np.sqrt(EI / rho)
    coef = np.array(
        [md_mod._scaled_coefficients(b, length, rho, m_tip, j_tip) for b in beta]
    ).reshape(m, 3)
    xg, wg = np.polynomial.legendre.leggauss(240)
    x, w = 0.5 * length * (xg + 1.0), 0.5 * length * wg
    if m:
        phi = _ref_shapes(beta, coef, length, x)
        tv = _ref_shapes(beta, coef, length, length)[:, 0]
        ts = _ref_shapes(beta, coef, length, length, 1)[:, 0]
        gen_mass = rho * (phi**2) @ w + m_tip * tv**2 + j_tip * ts**2
        scale = np.sqrt(rho * length / gen_mass) * np.sign(phi @ w)
        coef = coef * scale[:, None]
    phi = _ref_shapes(beta, coef, length, x)
    return dict(
        beta=beta,
        omega=omega,
        coef=coef,
        tip_value=_ref_shapes(beta, coef, length, length)[:, 0],
        tip_slope=_ref_shapes(beta, coef, length, length, 1)[:, 0],
        v=rho * phi @ w,
        w=rho * phi @ (w * x),
        Z=rho * (phi * w) @ phi.T,
    )


def _ref_data(params, template):
    """The original ``FlexibleArm._build_data`` + ``_fit_fast`` (first-order inertia)."""
    n = params.n_links
    nm = params.n_modes
    N = n + sum(nm)
    off = np.cumsum([n, *nm[:-1]])
    mmax = max(nm)
    e, g = np.zeros((n, mmax)), np.zeros((n, mmax))
    gram = np.zeros((n, mmax + 2, mmax + 2))
    K, D, m_rot, a = np.zeros(N), np.zeros(N), np.zeros((N, N)), np.zeros(N)
    for i, (link, (m_tip_i, j_tip_i)) in enumerate(
        zip(params.links, md_mod.tip_loads(params), strict=True)
    ):
        m, o, l = link.n_modes, int(off[i]), link.length
        md = _ref_link(l, link.rho, link.EI, m_tip_i, j_tip_i, m)
        e[i, :m], g[i, :m] = md["tip_value"], md["tip_slope"]
        m_tip = params.links[i + 1].hub_mass if i + 1 < n else params.payload_mass
        b_tip = np.concatenate([[1.0, l], md["tip_value"]])
        G = np.zeros((m + 2, m + 2))
        G[0, 0] = link.mass
        G[0, 1] = G[1, 0] = link.rho * l**2 / 2.0
        G[1, 1] = link.rho * l**3 / 3.0
        G[0, 2:] = G[2:, 0] = md["v"]
        G[1, 2:] = G[2:, 1] = md["w"]
        G[2:, 2:] = md["Z"]
        G += m_tip * np.outer(b_tip, b_tip)
        gram[i, : m + 2, : m + 2] = G
        K[o : o + m] = link.mass * md["omega"] ** 2
        D[o : o + m] = 2.0 * link.damping_ratio * link.mass * md["omega"]
        D[i] = link.joint_damping
        a[i] = 1.0
        m_rot += link.hub_inertia * np.outer(a, a)
        if i == n - 1:
            ap = a.copy()
            ap[o : o + m] = md["tip_slope"]
            m_rot += params.payload_inertia * np.outer(ap, ap)
        a[o : o + m] = md["tip_slope"]
    generic = template._replace(e=e, g=g, gram=gram, m_rot=m_rot, K=K, D=D, fast=False)
    # the fit, one compiled call per sample and one solve per coefficient
    nd, nb = N - n, 1 + 2 * template.ang.shape[0]
    rng = np.random.default_rng(20261214)
    P = 3 * nb + 4
    thetas = rng.uniform(-np.pi, np.pi, size=(P, n))
    thetas[:, 0] = 0.0
    s = thetas @ template.ang.T
    Phi = np.ones((P, nb))
    Phi[:, 1::2], Phi[:, 2::2] = np.cos(s), np.sin(s)
    coef = np.zeros((nb, nd + 1, N, N))
    base = np.array(
        [kn.mass_matrix_generic(np.concatenate([th, np.zeros(nd)]), generic) for th in thetas]
    )
    coef[:, 0] = np.linalg.lstsq(Phi, base.reshape(P, -1), rcond=None)[0].reshape(nb, N, N)
    for k in range(nd):
        dk = np.zeros(nd)
        dk[k] = 1.0
        Mk = np.array([kn.mass_matrix_generic(np.concatenate([th, dk]), generic) for th in thetas])
        coef[:, k + 1] = np.linalg.lstsq(Phi, (Mk - base).reshape(P, -1), rcond=None)[0].reshape(
            nb, N, N
        )
    coef[np.abs(coef) < 1e-15 * np.abs(coef).max()] = 0.0
    return generic._replace(fast=True, coef=coef.reshape(nb * (nd + 1), N * N))


def _paper():
    return flexarm.paper_arm(n_modes=2, damping_ratio=0.02)


def _arm_3x3():
    return flexarm.ArmParams.uniform(
        3,
        length=0.5,
        mass=0.5,
        flexural_rigidity=10.0,
        hub_mass=[0.0, 1.0, 1.0],
        hub_inertia=0.1,
        n_modes=3,
        damping_ratio=0.02,
        payload_mass=0.1,
        payload_inertia=0.0005,
    )


BUILD_CASES = {
    "paper 2x2": _paper,
    "3x3": _arm_3x3,
    "general 2x[3,1] damped": lambda: general_params(2, [3, 1], damped=True),
    "general 3x2": lambda: general_params(3, 2),
    "paper 2x6 (MAX_MODES)": lambda: flexarm.paper_arm(n_modes=6),
}

# ------------------------------------------------------------------------------ tests


@pytest.mark.parametrize("case", BUILD_CASES)
def test_arm_data_equals_original_construction(case):
    params = BUILD_CASES[case]()
    arm = flexarm.FlexibleArm(params)
    ref = _ref_data(params, arm.data)
    for name in ("gram", "e", "g", "K", "D", "m_rot", "coef"):
        new, old = getattr(arm.data, name), getattr(ref, name)
        assert new.shape == old.shape, name
        scale = float(np.abs(old).max(initial=0.0))
        # a few units in the last place of the largest entry (bitwise on the machine
        # where the quadrature table was generated)
        np.testing.assert_allclose(new, old, rtol=0.0, atol=4e-16 * scale, err_msg=name)
    # the sparse views of coef used by the compiled kernels are views of the same values
    flat = arm.data.coef
    rows = np.flatnonzero(arm.data.nz_blk[1:] > arm.data.nz_blk[:-1])
    np.testing.assert_array_equal(arm.data.lp_r, rows)
    il, jl = np.tril_indices(arm.N)
    np.testing.assert_array_equal(arm.data.lp_c, flat[rows][:, il * arm.N + jl])


def test_quadrature_table_is_leggauss():
    x, w = md_mod._gauss_legendre()
    xg, wg = np.polynomial.legendre.leggauss(md_mod._N_QUAD)
    np.testing.assert_allclose(x, xg, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(w, wg, rtol=1e-14, atol=0.0)
    assert not x.flags.writeable and not w.flags.writeable


def test_scan_grid_is_the_point_by_point_sequence():
    pts = [1e-6]
    lo = 1e-6
    while lo <= 200.0:
        lo = lo + min(0.01, 0.01 * lo) if lo < 1.0 else lo + 0.01
        pts.append(lo)
    np.testing.assert_array_equal(md_mod._scan_grid(), np.array(pts))


def test_frequency_roots_equal_point_by_point_scan(rng):
    cases = [(0.0, 0.0), (2.4, 0.5), (0.2, 1e-3), (10.0, 3.0), (1e3, 1e2), (0.0, 5.0)]
    cases += [tuple(10.0 ** rng.uniform(-3.0, 2.0, 2)) for _ in range(12)]
    for mu, j in cases:
        for n in (1, 3, 6):
            np.testing.assert_array_equal(
                md_mod.frequency_roots(n, mu, j), _ref_roots(n, mu, j), err_msg=f"{mu}, {j}"
            )


def test_shapes_all_modes_equal_one_at_a_time(rng):
    md = flexarm.FlexibleArm(general_params(2, 5)).modes[0]
    x = rng.uniform(0.0, md.length, 37)
    for der in range(5):
        np.testing.assert_array_equal(
            md.shapes(x, der), _ref_shapes(md.beta, md.coef, md.length, x, der)
        )
