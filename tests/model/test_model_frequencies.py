"""Natural frequencies: L1.7 constraint interlacing, L2.8 Euler-Bernoulli references, L2.9
static deflection, L2.11 De Luca–Siciliano's published values, and the paper arm's figures.

Interlacing, derived.  At rest K = diag(0, K2) is singular with exactly n zero eigenvalues
(the rigid joint motions, M positive definite), so with joints free the eigenvalues of (K, M)
are λ_1 = … = λ_n = 0 ≤ λ_{n+1} ≤ …; the flexible "free" frequencies are f_k = λ_{n+k}.
Locking the joints imposes n linear constraints θ = const, leaving (K22, M22) with eigenvalues
μ_1 ≤ … ≤ μ_{N−n}.  Rayleigh's constraint (Cauchy interlacing) theorem: λ_i ≤ μ_i ≤ λ_{i+n}.
In terms of the flexible frequencies:

    locked_i ≤ free_i                (i = 1 … N−n, from μ_i ≤ λ_{i+n})
    free_{i−n} ≤ locked_i            (i > n,       from λ_i ≤ μ_i)

For one joint this is the chain locked_1 ≤ free_1 ≤ locked_2 ≤ free_2 ≤ …; for n joints the
free frequencies may skip over up to n locked ones.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import tolerances as tol
from reference import beam_theory as bt
from reference.arms import general_arm, general_params

import flexarm
from flexarm.model import frequency_roots, link_modes

TABLE = {  # docs/verification.md L2.8: (μ, j) -> β_1 l, β_2 l, β_3 l
    (0.0, 0.0): (1.87510, 4.69409, 7.85476),
    (0.5, 0.0): (1.41996, 4.11113, 7.19034),
    (1.0, 0.0): (1.24792, 4.03114, 7.13413),
    (1.0, 0.1): (1.19567, 2.50506, 4.97510),
    (0.2, 0.01): (1.59782, 3.69981, 5.73037),
}


# ----------------------------------------------------------------------------- interlacing
@pytest.mark.parametrize("inertia", ["first_order", "full"])
@pytest.mark.parametrize(("n", "m"), [(n, m) for n in (1, 2, 3) for m in (1, 2, 3)])
def test_locked_and_free_frequencies_interlace(n, m, inertia, rng):
    arm = general_arm(n, m, inertia)
    for _ in range(3):
        theta = rng.uniform(-np.pi, np.pi, n)
        locked = arm.natural_frequencies(theta, joints="locked")
        free = arm.natural_frequencies(theta, joints="free")
        assert locked.size == free.size == arm.N - n
        assert np.all(np.diff(locked) >= 0) and np.all(np.diff(free) >= 0)
        slack = 1.0 + tol.INTERLACING
        assert np.all(locked <= free * slack), (locked, free)
        assert np.all(free[: free.size - n] <= locked[n:] * slack), (locked, free)
        # the same numbers from the public M and K
        q0 = np.concatenate([theta, np.zeros(arm.N - n)])
        M, K = arm.mass_matrix(q0), arm.stiffness_matrix()
        ref_l = np.sqrt(scipy.linalg.eigh(K[n:, n:], M[n:, n:], eigvals_only=True)) / (2 * np.pi)
        w2 = scipy.linalg.eigh(K, M, eigvals_only=True)
        assert np.all(np.abs(w2[:n]) <= tol.LINALG * w2.max())  # n rigid-body modes
        np.testing.assert_allclose(locked, ref_l, rtol=tol.LINALG)
        np.testing.assert_allclose(free, np.sqrt(w2[n:]) / (2 * np.pi), rtol=tol.LINALG)


def test_single_joint_chain_does_not_hold_for_several_joints(rng):
    """Why the test above uses free_{i−n} ≤ locked_i and not the one-joint chain
    free_i ≤ locked_{i+1}: with three joints the latter fails (releasing n constraints can
    move a frequency past n constrained ones)."""
    arm = general_arm(3, 2)
    violated = 0
    for _ in range(5):
        theta = rng.uniform(-np.pi, np.pi, 3)
        locked, free = arm.natural_frequencies(theta), arm.natural_frequencies(theta, "free")
        violated += bool(np.any(free[:-1] > locked[1:]))
    assert violated > 0


def test_frequencies_independent_of_inertia_option_at_rest(rng):
    """M(θ, 0) is the same in both models, so are the frequencies without gravity."""
    for n, m in ((2, 2), (3, 2)):
        a, b = general_arm(n, m, "first_order"), general_arm(n, m, "full")
        theta = rng.uniform(-np.pi, np.pi, n)
        for joints in ("locked", "free"):
            np.testing.assert_allclose(
                a.natural_frequencies(theta, joints),
                b.natural_frequencies(theta, joints),
                rtol=tol.LINALG,
            )


def test_free_tends_to_locked_as_hub_inertia_grows():
    """One link: J_h → ∞ clamps the joint; the free frequencies approach the locked ones
    (which do not depend on J_h) with a relative gap ∝ 1/J_h."""
    gaps = []
    locked_ref = None
    for jh in 0.037 * 10.0 ** np.arange(5):
        arm = flexarm.FlexibleArm(general_params(1, 3, hub_inertia=jh))
        locked, free = (
            arm.natural_frequencies(joints="locked"),
            arm.natural_frequencies(joints="free"),
        )
        if locked_ref is None:
            locked_ref = locked
        np.testing.assert_allclose(locked, locked_ref, rtol=tol.LINALG)
        gaps.append(((free - locked) / locked).max())
    gaps = np.array(gaps)
    assert np.all(gaps > 0)
    ratios = gaps[:-1] / gaps[1:]
    assert np.all(ratios > 5.0), gaps  # ≈ 10 per decade of J_h
    assert gaps[-1] < tol.HUB_LIMIT, gaps


def test_first_joint_locked_as_first_hub_inertia_grows(rng):
    """Two links, J_h1 → ∞ locks joint 1 only: the free frequencies tend to those of (K, M)
    with θ_1 removed (joint 2 still free, its rigid mode dropped)."""
    theta = np.array([0.3, 1.1])
    gaps = []
    for jh in 0.037 * 10.0 ** np.arange(1, 5):
        arm = flexarm.FlexibleArm(general_params(2, 2, hub_inertia=[jh, 0.011]))
        free = arm.natural_frequencies(theta, joints="free")
        q0 = np.concatenate([theta, np.zeros(arm.N - 2)])
        M, K = arm.mass_matrix(q0)[1:, 1:], arm.stiffness_matrix()[1:, 1:]
        part = np.sqrt(np.clip(scipy.linalg.eigh(K, M, eigvals_only=True)[1:], 0, None)) / (
            2 * np.pi
        )
        gaps.append(np.abs(free / part - 1).max())
    gaps = np.array(gaps)
    assert np.all(gaps[:-1] / gaps[1:] > 5.0), gaps
    assert gaps[-1] < tol.HUB_LIMIT, gaps


# ------------------------------------------------------------------- Euler-Bernoulli roots
@pytest.mark.parametrize(("mu", "j"), list(TABLE), ids=[f"mu={a}-j={b}" for a, b in TABLE])
def test_frequency_roots_against_guide_table(mu, j, figures):
    roots = frequency_roots(3, mu, j)
    ref = np.array(TABLE[(mu, j)])
    exact = np.array(bt.roots_near(ref, mu, j))
    figures.worst("frequency_roots vs guide table (abs, 5 decimals)", np.abs(roots - ref).max())
    figures.worst(
        "frequency_roots vs 30-digit roots (relative)", (np.abs(roots - exact) / exact).max()
    )
    assert np.all(np.abs(roots - ref) <= tol.EB_TABLE_ABS), roots - ref
    np.testing.assert_allclose(roots, exact, rtol=tol.EB_ROOT)


def test_frequency_roots_clamped_free_to_many_digits():
    np.testing.assert_allclose(
        frequency_roots(3), [float(x) for x in bt.CLAMPED_FREE], rtol=tol.EB_ROOT
    )


def test_frequency_roots_limits():
    """M_t → ∞: a tip-mass mode λ⁴ ≈ 3/(μ + 33/140) → 0 appears and the next root tends to
    clamped-pinned 3.9266; J_t → ∞: clamped-guided 2.3650; both: clamped-clamped 4.7300 (third
    root, two tip modes below).  The approach is O(1/μ)."""
    limits = (
        (1, 0, float(bt.CLAMPED_PINNED_1)),
        (0, 1, float(bt.CLAMPED_GUIDED_1)),
        (1, 1, float(bt.CLAMPED_CLAMPED_1)),
    )
    for a, b, lim in limits:
        k = a + b  # index of the root that tends to the limit
        err = [abs(frequency_roots(k + 1, a * big, b * big)[k] / lim - 1) for big in (1e4, 1e6)]
        assert err[1] <= tol.EB_LIMIT_1E6, (a, b, err)
        assert 50 < err[0] / err[1] < 200, (a, b, err)
    for mu in (1e3, 1e4):
        lam1 = frequency_roots(1, mu, 0.0)[0]
        assert lam1**4 * (mu + 33 / 140) / 3 == pytest.approx(1.0, abs=tol.EB_TIP_MODE)


def test_frequency_roots_finds_closely_spaced_tip_modes():
    """Very heavy tip loads (μ = j = 1e10) put two tip modes at λ ≈ 0.003 and 0.006, inside the
    first 0.01-wide scan bracket frequency_roots once used; they must not be skipped (the
    first root returned was then the clamped-clamped 4.73).  Non-physical loads, but it was a
    silent wrong answer."""
    ref = bt.scan_roots(1e10, 1e10, lam_max=5.0, step=1e-5)[:3]
    # with μj λ⁴ ~ 1e10 the determinant is evaluated with ~1e-8 relative cancellation, so
    # the roots are only that accurate (for physical loads they are exact to 1e-15)
    np.testing.assert_allclose(frequency_roots(3, 1e10, 1e10), ref, rtol=1e-7)


def test_frequency_roots_against_independent_scan():
    """Every root below βl = 16 on a grid of tip loads, against a fine sign scan of the
    boundary determinant written from scratch (reference.beam_theory)."""
    for mu in (0.0, 0.01, 0.3, 1.0, 5.0, 40.0):
        for j in (0.0, 0.001, 0.05, 0.4, 3.0):
            ref = bt.scan_roots(mu, j)
            np.testing.assert_allclose(
                frequency_roots(ref.size, mu, j), ref, rtol=tol.EB_SCAN, err_msg=f"{mu}, {j}"
            )


def test_link_modes_frequency_formula():
    l, rho, EI, mt, jt = 0.7, 0.42, 3.1, 0.083, 0.0021
    md = link_modes(l, rho, EI, mt, jt, 5)
    lam = frequency_roots(5, mt / (rho * l), jt / (rho * l**3))
    np.testing.assert_allclose(md.beta * l, lam, rtol=tol.ROUNDOFF)
    np.testing.assert_allclose(md.omega, lam**2 * np.sqrt(EI / (rho * l**4)), rtol=tol.ROUNDOFF)


def test_dimensional_scaling_of_link_modes_and_arm():
    """With μ = M_t/(ρl) and j = J_t/(ρl³) fixed: L → 2L gives ω/4, EI → 4EI gives 2ω,
    ρ → 4ρ gives ω/2 (on link_modes and on a 1-link arm's locked frequencies); shapes are
    functions of x/l: φ(l) unchanged, φ'(l) halves with 2L."""
    l, rho, EI, mt, jt = 0.7, 0.42, 3.1, 0.083, 0.0021
    base = link_modes(l, rho, EI, mt, jt, 4)
    cases = {
        "2L": (link_modes(2 * l, rho, EI, 2 * mt, 8 * jt, 4), 0.25),
        "4EI": (link_modes(l, rho, 4 * EI, mt, jt, 4), 2.0),
        "4rho": (link_modes(l, 4 * rho, EI, 4 * mt, 4 * jt, 4), 0.5),
    }
    for name, (md, factor) in cases.items():
        np.testing.assert_allclose(md.omega, factor * base.omega, rtol=tol.SCALING, err_msg=name)
        np.testing.assert_allclose(md.tip_value, base.tip_value, rtol=tol.LINALG, err_msg=name)
    np.testing.assert_allclose(cases["2L"][0].tip_slope, base.tip_slope / 2, rtol=tol.LINALG)

    def arm_f(length, ei, density, pm, pj):
        p = general_params(
            1,
            4,
            length=length,
            flexural_rigidity=ei,
            linear_density=density,
            payload_mass=pm,
            payload_inertia=pj,
        )
        return flexarm.FlexibleArm(p).natural_frequencies()

    f0 = arm_f(l, EI, rho, mt, jt)
    np.testing.assert_allclose(arm_f(2 * l, EI, rho, 2 * mt, 8 * jt), f0 / 4, rtol=tol.LINALG)
    np.testing.assert_allclose(arm_f(l, 4 * EI, rho, mt, jt), 2 * f0, rtol=tol.LINALG)
    np.testing.assert_allclose(arm_f(l, EI, 4 * rho, 4 * mt, 4 * jt), f0 / 2, rtol=tol.LINALG)


@pytest.mark.parametrize(("mu", "j"), list(TABLE), ids=[f"mu={a}-j={b}" for a, b in TABLE])
def test_single_locked_link_frequencies_are_exact(mu, j, figures):
    """A 1-link arm with payload (μρl, jρl³): its assumed modes are the exact clamped-mass
    eigenfunctions, so the locked frequencies are exactly ω_k = (β_k l)² √(EI/(ρl⁴))."""
    l, rho, EI = 0.7, 0.42, 3.1
    p = general_params(1, 3, payload_mass=mu * rho * l, payload_inertia=j * rho * l**3)
    f = flexarm.FlexibleArm(p).natural_frequencies()
    lam = np.array(bt.roots_near(TABLE[(mu, j)], mu, j))
    exact = lam**2 * np.sqrt(EI / (rho * l**4)) / (2 * np.pi)
    err = np.abs(f / exact - 1).max()
    figures.worst("1-link locked frequencies vs Euler-Bernoulli (relative)", err)
    assert err <= tol.EB_EXACT_MODES, err


# ---------------------------------------------------------------------- static deflection
def test_static_tip_force_modal_sum_ratios(figures):
    """Clamped-free modes: δ_tip = Σ φ_j(l)² P / K_j; ratio to PL³/(3EI) = 3 Σ 4/(β_j l)⁴."""
    l, rho, EI = 0.7, 0.42, 3.1
    published = [0.97069, 0.99540, 0.99856, 0.99938]
    ratios = []
    for m in (1, 2, 3, 4):
        md = link_modes(l, rho, EI, 0.0, 0.0, m)
        ratios.append(np.sum(md.tip_value**2 / md.stiffness) / (l**3 / (3 * EI)))
    # the same through an arm: one link, zero payload (the hub does not enter the modes)
    arm = flexarm.FlexibleArm(
        general_params(1, 4, hub_inertia=37.0, payload_mass=0.0, payload_inertia=0.0)
    )
    K2 = np.diag(arm.stiffness_matrix())[1:]
    e = arm.modes[0].tip_value
    ratio_arm = np.sum(e**2 / K2) / (l**3 / (3 * EI))
    ratios = np.array(ratios)
    figures.record("static tip-force modal-sum ratios m=1..4", ratios)
    assert np.all(np.abs(ratios - published) <= tol.STATIC_RATIO_ABS), ratios
    assert np.all(np.diff(ratios) > 0) and ratios[-1] < 1.0
    assert ratio_arm == pytest.approx(ratios[-1], rel=tol.LINALG)
    np.testing.assert_allclose(
        ratios,
        [3 * np.sum(4 / frequency_roots(m) ** 4) for m in (1, 2, 3, 4)],
        rtol=tol.MODAL_INTEGRAL,
    )


def test_static_uniform_load_converges():
    """Uniform load q: δ_tip = Σ φ_j(l) q ∫φ_j / K_j → q l⁴/(8EI) (clamped-free modes)."""
    l, rho, EI = 0.7, 0.42, 3.1
    err = []
    for m in (1, 2, 3, 4, 5):
        md = link_modes(l, rho, EI, 0.0, 0.0, m)
        tip = np.sum(md.tip_value * (md.v / rho) / md.stiffness)
        err.append(abs(tip / (l**4 / (8 * EI)) - 1))
    err = np.array(err)
    assert np.all(np.diff(err) < 0) and err[3] < tol.STATIC_UNIFORM_M4, err


# ------------------------------------------------------------- De Luca–Siciliano, paper arm
def test_deluca_siciliano_published_modes(figures):
    """Spec §1 anchor: per-link clamped-mass frequencies and tip values of ref. [24]."""
    arm = flexarm.FlexibleArm(flexarm.deluca_siciliano_arm())
    f = np.concatenate([md.omega for md in arm.modes]) / (2 * np.pi)
    e = np.concatenate([md.tip_value for md in arm.modes])
    g = np.concatenate([md.tip_slope for md in arm.modes])
    figures.record("De Luca-Siciliano per-link frequencies (Hz)", f)
    np.testing.assert_allclose(f, [0.48, 1.80, 2.18, 15.91], rtol=0, atol=tol.DS_FREQUENCY_HZ)
    np.testing.assert_allclose(e, [0.186, 0.215, 0.883, -0.069], rtol=0, atol=tol.DS_SHAPE)
    np.testing.assert_allclose(g, [0.657, -0.560, 2.641, -10.853], rtol=0, atol=tol.DS_SHAPE)


def test_paper_arm_locked_frequencies(figures):
    """Figures: the first four locked-joint frequencies at θ = (0, 0) and (0, π/2), m = 2, 4.
    Nested Ritz spaces: m = 4 can only lower them.  Spec §4: the first is about 1.14 Hz."""
    out = {}
    for m in (2, 4):
        arm = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=m))
        for name, theta in (("(0,0)", (0.0, 0.0)), ("(0,pi/2)", (0.0, np.pi / 2))):
            f = arm.natural_frequencies(theta)[:4]
            out[(m, name)] = f
            figures.record(f"paper_arm locked f1..f4 (Hz), m={m}, theta={name}", f)
    for name in ("(0,0)", "(0,pi/2)"):
        assert np.all(out[(4, name)] <= out[(2, name)] * (1 + 1e-12))
    assert out[(2, "(0,0)")][0] == pytest.approx(1.14, abs=tol.SPEC_FIRST_MODE_HZ)
