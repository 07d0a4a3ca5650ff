"""Clamped-mass assumed modes of each link (docs/model.md §2–4, De Luca & Siciliano 1991).

Each link is an Euler-Bernoulli beam ``EI φ'''' = ρ ω² φ`` clamped at its joint
(φ(0) = φ'(0) = 0) and loaded at its tip by everything beyond it, lumped as a mass
M_tip and a rotary inertia J_tip:

    EI φ''(l) = ω² J_tip φ'(l),      EI φ'''(l) = -ω² M_tip φ(l).

With β⁴ = ρω²/EI the solution is ``φ = a(sin βx - sinh βx) + b(cos βx - cosh βx)``;
the roots βl of the 2x2 boundary determinant are found by bracketing and ``brentq``.
Modes are normalised so that ``∫ρφ_j² dx + M_tip φ_j(l)² + J_tip φ_j'(l)² = m_link``,
hence K2 = diag(m_link ω_j²) exactly, and signed so that ``∫ρφ_j dx > 0``.

Shapes are evaluated in a scaled form (everything divided by cosh βl, the growing
exponential written as e^{β(x-l)}) so that they stay accurate up to βl ≈ 20.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.optimize import brentq

from .params import ArmParams

_N_QUAD = 240  # Gauss-Legendre nodes per link: exact to round-off for beta*l <= 20
_SCAN_END = 200.0  # the root scan gives up beyond λ = 200 (cannot happen for physical loads)


@lru_cache(maxsize=1)
def _gauss_legendre() -> tuple[np.ndarray, np.ndarray]:
    """The ``_N_QUAD``-node Gauss-Legendre rule on [-1, 1] (nodes, weights), read-only.

    Bitwise ``numpy.polynomial.legendre.leggauss(_N_QUAD)``, stored in :mod:`._gauss240`
    and decoded once per process (an eigenvalue problem per link was most of the cost of
    building an arm, and slow under load).
    """
    from ._gauss240 import N_NODES, NODES_HEX, WEIGHTS_HEX

    assert N_NODES == _N_QUAD
    x = np.array([float.fromhex(h) for h in NODES_HEX])
    w = np.array([float.fromhex(h) for h in WEIGHTS_HEX])
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


@lru_cache(maxsize=1)
def _scan_grid() -> np.ndarray:
    """The points λ of the frequency-root scan, up to the first beyond ``_SCAN_END``.

    Step 1 % of λ from 1e-6 up to λ = 1 (heavy tip loads put modes close to 0), then
    0.01; built by the same sequence of floating-point additions as a point-by-point
    scan (``np.add.accumulate`` adds left to right), once per process, read-only.
    """
    pts = [1e-6]
    lo = 1e-6
    while lo < 1.0:
        lo = lo + min(0.01, 0.01 * lo)
        pts.append(lo)
    n_lin = int(np.ceil((_SCAN_END - lo) / 0.01)) + 2
    lin = np.add.accumulate(np.concatenate([[lo], np.full(n_lin, 0.01)]))
    lin = lin[: int(np.searchsorted(lin, _SCAN_END, side="right")) + 1]
    grid = np.concatenate([pts[:-1], lin])
    grid.flags.writeable = False
    return grid


def frequency_function(lam: float, mu: float, j: float) -> float:
    """Clamped-mass frequency equation divided by cosh(λ) (dimensionless).

    ``λ = βl``, ``mu = M_tip/(ρl)``, ``j = J_tip/(ρl³)``.  Zero exactly at the roots of
    1 + cos λ cosh λ + μλ(cos λ sinh λ − sin λ cosh λ) − jλ³(cos λ sinh λ + sin λ cosh λ)
    + μjλ⁴(1 − cos λ cosh λ) (see the docs/verification.md L2 test 8).
    """
    c, s = np.cos(lam), np.sin(lam)
    sech = 1.0 / np.cosh(lam)
    th = np.tanh(lam)
    return (
        sech
        + c
        + mu * lam * (c * th - s)
        - j * lam**3 * (c * th + s)
        + mu * j * lam**4 * (sech - c)
    )


def frequency_roots(n_roots: int, mu: float = 0.0, j: float = 0.0) -> np.ndarray:
    """First ``n_roots`` roots βl of the clamped-mass frequency equation, ascending.

    Scan of :func:`frequency_function` over :func:`_scan_grid` (step 1 % of λ below
    λ = 1, 0.01 above: roots are then at least ~π/2 apart) for sign changes, each bracket
    refined by ``brentq``.  The scan is vectorised; values too close to zero for the
    vectorised and the scalar evaluation to be sure to agree in sign are recomputed with
    the scalar one, so the brackets (hence the roots) are those of a point-by-point scan.
    """
    if n_roots <= 0:
        return np.zeros(0)
    grid = _scan_grid()
    roots: list[float] = []
    start = 0
    # first chunk: tip loads lower the roots below the clamped-free ones, ≈ (k - 1/2)π
    lam_hi = (n_roots + 0.5) * np.pi
    while True:
        stop = min(int(np.searchsorted(grid, lam_hi)) + 1, grid.size)
        lam = grid[start:stop]
        f = frequency_function(lam, mu, j)
        size = 1.0 + mu * lam + j * lam**3 + mu * j * lam**4  # scale of the terms
        for k in np.flatnonzero(~(np.abs(f) > 1e-8 * size)):
            f[k] = frequency_function(float(lam[k]), mu, j)
        for k in np.flatnonzero((f[:-1] == 0.0) | (f[:-1] * f[1:] < 0.0)):
            lo, hi = float(lam[k]), float(lam[k + 1])
            if f[k] == 0.0:
                roots.append(lo)
            else:
                roots.append(
                    brentq(frequency_function, lo, hi, args=(mu, j), xtol=1e-15, rtol=1e-15)
                )
            if len(roots) == n_roots:
                return np.array(roots)
        if stop >= grid.size:  # pragma: no cover - cannot happen for physical loads
            raise RuntimeError("frequency_roots: no convergence")
        start = stop - 1
        lam_hi += 2.0 * np.pi


@dataclass(frozen=True)
class LinkModes:
    """Assumed modes of one link: frequencies, shapes and modal integrals (SI units).

    Attributes
    ----------
    beta : (m,) wavenumbers β_j (1/m)
    omega : (m,) clamped-mass natural frequencies ω_j (rad/s)
    coef : (m, 3) scaled shape coefficients (ã, b̃, P̃) with the normalisation folded in
    """

    length: float
    rho: float
    EI: float
    tip_mass: float
    tip_inertia: float
    beta: np.ndarray
    omega: np.ndarray
    coef: np.ndarray

    @property
    def n_modes(self) -> int:
        return int(self.beta.size)

    @property
    def mass(self) -> float:
        return self.rho * self.length

    def shapes(self, x, derivative: int = 0) -> np.ndarray:
        """φ_j^(derivative)(x) for every mode; returns shape (m, len(x)).  x in metres.

        All modes at once (broadcast over (m, len(x))); elementwise the same operations
        as one mode at a time.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if self.n_modes == 0:
            return np.empty((0, x.size))
        bt = self.beta[:, None]
        a = self.coef[:, 0:1]
        b = self.coef[:, 1:2]
        p = self.coef[:, 2:3]
        q = b - a
        lam = bt * self.length
        bx = bt * x[None, :]
        # (a sinh βx + b cosh βx)/cosh βl = (P e^{βx}/cosh βl + Q e^{-βx})/2, overflow-free
        grow = 2.0 * np.exp(bx - lam) / (1.0 + np.exp(-2.0 * lam))
        decay = np.exp(-bx)
        s, c = np.sin(bx), np.cos(bx)
        d = derivative % 4
        if d == 0:
            trig = a * s + b * c
        elif d == 1:
            trig = a * c - b * s
        elif d == 2:
            trig = -a * s - b * c
        else:
            trig = -a * c + b * s
        sign_decay = 1.0 if derivative % 2 == 0 else -1.0
        hyper = -(p * grow + sign_decay * q * decay) / 2.0
        return bt**derivative * (trig + hyper)

    @cached_property
    def _quad(self) -> tuple[np.ndarray, np.ndarray]:
        xg, wg = _gauss_legendre()
        x = 0.5 * self.length * (xg + 1.0)
        return x, 0.5 * self.length * wg

    @cached_property
    def _phi_nodes_tip(self) -> np.ndarray:
        """φ_j at the quadrature nodes and at the tip x = l, shape (m, _N_QUAD + 1).

        One evaluation for both (the shapes are evaluated point by point, so each column
        is what a separate call would give).
        """
        return self.shapes(np.append(self._quad[0], self.length))

    @cached_property
    def _phi_quad(self) -> np.ndarray:
        """φ_j at the quadrature nodes, shape (m, _N_QUAD), shared by v, w and Z."""
        return np.ascontiguousarray(self._phi_nodes_tip[:, :-1])

    @cached_property
    def tip_value(self) -> np.ndarray:
        """φ_j(l) (dimensionless shape value at the tip), shape (m,)."""
        return self._phi_nodes_tip[:, -1].copy()

    @cached_property
    def tip_slope(self) -> np.ndarray:
        """φ_j'(l) (1/m), shape (m,)."""
        return self.shapes(self.length, 1)[:, 0]

    @cached_property
    def v(self) -> np.ndarray:
        """∫ρφ_j dx (kg), shape (m,)."""
        return self.rho * self._phi_quad @ self._quad[1]

    @cached_property
    def w(self) -> np.ndarray:
        """∫ρ x φ_j dx (kg m), shape (m,)."""
        x, w = self._quad
        return self.rho * self._phi_quad @ (w * x)

    @cached_property
    def Z(self) -> np.ndarray:
        """∫ρ φ_j φ_k dx (kg), shape (m, m)."""
        phi = self._phi_quad
        return self.rho * (phi * self._quad[1]) @ phi.T

    @cached_property
    def bending(self) -> np.ndarray:
        """EI ∫φ_j'' φ_k'' dx (N/m: φ is dimensionless, δ in m), shape (m, m); equals
        diag(m_link ω²) for the exact modes."""
        x, w = self._quad
        d2 = self.shapes(x, 2)
        return self.EI * (d2 * w) @ d2.T

    @property
    def stiffness(self) -> np.ndarray:
        """Diagonal of K2 for this link: m_link ω_j² (N/m)."""
        return self.mass * self.omega**2


def _scaled_coefficients(beta: float, length: float, rho: float, m_tip: float, j_tip: float):
    """Null vector (a, b) of the boundary matrix divided by β^k cosh(βl), and P = (a+b)/β^k.

    k = 2 for the moment row, 3 for the shear row; P carries no 1/cosh factor because it
    multiplies e^{βx}/cosh(βl) in :meth:`LinkModes.shapes`.
    """
    lam = beta * length
    s, c = np.sin(lam), np.cos(lam)
    sech = 1.0 / np.cosh(lam)
    th = np.tanh(lam)
    em = np.exp(-lam)
    kappa = beta**3 * j_tip / rho  # from the moment condition
    nu = beta * m_tip / rho  # from the shear condition
    # row 1 (moment): null vector a = R1[1], b = -R1[0]
    a1 = -c * sech - 1.0 + kappa * (s * sech + th)
    b1 = s * sech + th + kappa * (c * sech - 1.0)
    p1 = (s - c - em) + kappa * (s + c - em)
    # row 2 (shear force)
    a2 = (s * sech - th) + nu * (c * sech - 1.0)
    b2 = (c * sech + 1.0) - nu * (s * sech - th)
    p2 = (s + c + em) + nu * (c - s - em)
    if abs(a1) + abs(b1) >= abs(a2) + abs(b2):
        return np.array([a1, b1, p1])
    return np.array([a2, b2, p2])


def link_modes(
    length: float, rho: float, EI: float, tip_mass: float, tip_inertia: float, n_modes: int
) -> LinkModes:
    """Normalised clamped-mass modes of one link (see module docstring)."""
    from .. import _validation as v
    from .params import MAX_MODES

    who = "link_modes"
    length = v.positive(who, "length", length, "m")
    rho = v.positive(who, "rho", rho, "kg/m")
    EI = v.positive(who, "EI", EI, "N·m²")
    tip_mass = v.nonnegative(who, "tip_mass", tip_mass, "kg")
    tip_inertia = v.nonnegative(who, "tip_inertia", tip_inertia, "kg·m²")
    n_modes = v.integer(who, "n_modes", n_modes, 0, MAX_MODES)
    mu = tip_mass / (rho * length)
    jj = tip_inertia / (rho * length**3)
    lam = frequency_roots(n_modes, mu, jj)
    beta = lam / length
    omega = beta**2 * np.sqrt(EI / rho)
    coef = np.array([_scaled_coefficients(b, length, rho, tip_mass, tip_inertia) for b in beta])
    coef = coef.reshape(n_modes, 3)
    raw = LinkModes(length, rho, EI, tip_mass, tip_inertia, beta, omega, coef)
    if n_modes == 0:
        return raw
    w = raw._quad[1]
    phi = raw._phi_quad
    gen_mass = rho * (phi**2) @ w + tip_mass * raw.tip_value**2 + tip_inertia * raw.tip_slope**2
    scale = np.sqrt(rho * length / gen_mass)
    scale = scale * np.sign(phi @ w)  # ∫ρφ > 0
    return LinkModes(length, rho, EI, tip_mass, tip_inertia, beta, omega, coef * scale[:, None])


def tip_loads(params: ArmParams) -> list[tuple[float, float]]:
    """(M_tip, J_tip) of every link, as docs/model.md §2–4 defines them (straight configuration).

    For link i < n: the hub mass of joint i+1, the links, hubs and payload beyond; J_tip is
    the inertia of everything beyond about joint i+1 (no first-moment term).  For the last
    link: the payload (m_p, J_p).
    """
    links = params.links
    n = len(links)
    loads = []
    for i in range(n):
        if i == n - 1:
            loads.append((params.payload_mass, params.payload_inertia))
            continue
        m_tip = 0.0
        j_tip = 0.0
        d = 0.0  # distance of the current joint from joint i+1
        for k in range(i + 1, n):
            lk = links[k]
            m_tip += lk.hub_mass + lk.mass
            j_tip += lk.hub_inertia + lk.hub_mass * d**2
            # ∫_0^l ρ (d + x)² dx
            j_tip += lk.rho * ((d + lk.length) ** 3 - d**3) / 3.0
            d += lk.length
        m_tip += params.payload_mass
        j_tip += params.payload_inertia + params.payload_mass * d**2
        loads.append((m_tip, j_tip))
    return loads


def arm_modes(params: ArmParams) -> tuple[LinkModes, ...]:
    """The assumed modes of every link of ``params``."""
    out = []
    for link, (m_tip, j_tip) in zip(params.links, tip_loads(params), strict=True):
        out.append(link_modes(link.length, link.rho, link.EI, m_tip, j_tip, link.n_modes))
    return tuple(out)
