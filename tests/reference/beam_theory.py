"""Euler-Bernoulli reference values, computed independently of flexarm (mpmath, 30 digits).

Clamped at x = 0, tip mass M_t and tip rotary inertia J_t at x = l, dimensionless
μ = M_t/(ρl), j = J_t/(ρl³), λ = βl.  The general solution clamped at 0 is
φ = A(cos βx − cosh βx) + B(sin βx − sinh βx); the tip conditions

    EI φ''(l) = ω² J_t φ'(l),     EI φ'''(l) = −ω² M_t φ(l),     ω² = EI β⁴/ρ

give the 2x2 system below (rows divided by β² and β³); its determinant vanishes at the
roots.  This is the boundary matrix written from scratch, not the guide's closed form, so
the two can check each other.
"""

from __future__ import annotations

import mpmath as mp

mp.mp.dps = 30

#: Limits of the tip-mass equation (classical values, e.g. Blevins, Formulas for natural
#: frequency and mode shape, table 8-1): clamped-free, clamped-pinned (M_t → ∞),
#: clamped-guided (J_t → ∞), clamped-clamped (both → ∞).
CLAMPED_FREE = ("1.87510406871196116645", "4.69409113297417457643", "7.85475743823761256486")
CLAMPED_PINNED_1 = "3.92660231204791877"
CLAMPED_GUIDED_1 = "2.36502037243135"
CLAMPED_CLAMPED_1 = "4.73004074486270402602"


def boundary_matrix(lam, mu, j):
    lam, mu, j = mp.mpf(lam), mp.mpf(mu), mp.mpf(j)
    c, s, ch, sh = mp.cos(lam), mp.sin(lam), mp.cosh(lam), mp.sinh(lam)
    # φ/1, φ'/β, φ''/β², φ'''/β³ at x = l, as rows of coefficients of (A, B)
    p0 = (c - ch, s - sh)
    p1 = (-s - sh, c - ch)
    p2 = (-c - ch, -s - sh)
    p3 = (s - sh, -c - ch)
    row_moment = [p2[k] - j * lam**3 * p1[k] for k in range(2)]
    row_shear = [p3[k] + mu * lam * p0[k] for k in range(2)]
    return mp.matrix([row_moment, row_shear])


def determinant(lam, mu, j):
    """det of the boundary matrix divided by cosh²λ (bounded, same roots)."""
    return mp.det(boundary_matrix(lam, mu, j)) / mp.cosh(lam) ** 2


def root(guess, mu, j):
    """The root λ nearest ``guess`` (secant in mpmath, 30 digits)."""
    return mp.findroot(lambda x: determinant(x, mu, j), mp.mpf(guess))


def roots_near(guesses, mu, j):
    return [float(root(g, mu, j)) for g in guesses]


def determinant_np(lam, mu, j):
    """The same determinant in numpy (vectorised over λ), divided by cosh²λ."""
    import numpy as np

    lam = np.asarray(lam, dtype=float)
    c, s = np.cos(lam), np.sin(lam)
    ch, sh = np.cosh(lam), np.sinh(lam)
    p0 = (c - ch, s - sh)
    p1 = (-s - sh, c - ch)
    p2 = (-c - ch, -s - sh)
    p3 = (s - sh, -c - ch)
    a = [p2[k] - j * lam**3 * p1[k] for k in range(2)]
    b = [p3[k] + mu * lam * p0[k] for k in range(2)]
    return (a[0] * b[1] - a[1] * b[0]) / ch**2


def scan_roots(mu, j, lam_max=16.0, step=1e-3):
    """All roots λ in (0, lam_max] of the determinant, by a fine sign scan and brentq."""
    import numpy as np
    from scipy.optimize import brentq

    grid = np.arange(step, lam_max + step, step)
    f = determinant_np(grid, mu, j)
    out = []
    for k in np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]:
        out.append(
            brentq(determinant_np, grid[k], grid[k + 1], args=(mu, j), xtol=1e-15, rtol=1e-15)
        )
    return np.array(out)
