"""Independent symbolic assumed-modes model (sympy), for cross-checking flexarm's kernels.

This module must not import flexarm (a guard test checks it): it derives the model from the
kinematics of the spec (§1) with sympy and takes plain numbers at evaluation time.

Kinematics, for links i = 1..n with m modes each and symbols X (abscissa along the link) and
F_j (the value φ_ij(X) of mode j at that abscissa)::

    ϕ_i   = θ_1 + ... + θ_i + Σ_{k<i} Σ_j g_kj δ_kj           (g_kj = φ_kj'(l_k))
    r_1   = 0,  r_{i+1} = r_i + R(ϕ_i) [l_i, Σ_j e_ij δ_ij]    (e_ij = φ_ij(l_i))
    p_i   = r_i + R(ϕ_i) [X, Σ_j F_j δ_ij]

p_i is affine in the basis b = (1, X, F_1..F_m), so its Jacobian is J = Σ_b b J_b and
``∫ρ JᵀJ dx = Σ_bc I_bc J_bᵀ J_c`` with the modal integrals I = ∫ρ b bᵀ dx:
I_11 = ρl, I_1X = ρl²/2, I_XX = ρl³/3, I_1F = v_j = ∫ρφ_j, I_XF = w_j = ∫ρxφ_j,
I_FF = Z_jk = ∫ρφ_jφ_k.  Bodies: hub i (mass at r_i, inertia about ϕ_i), the links,
the payload (mass at r_{n+1}, inertia about ϕ_n + Σ_j g_nj δ_nj).  So, with V_b = J_b q̇,

    2T = q̇ᵀMq̇ = Σ_links Σ_bc I_bc V_b·V_c + Σ_i (m_hi |ṙ_i|² + J_hi ϕ̇_i²) + m_p |ṙ_{n+1}|² + J_p ψ̇²,
    U_g = g (Σ_links ∫ρ y dx + Σ_i m_hi y(r_i) + m_p y(r_{n+1})).

"full" is this exact T; "first_order" is the first-order Taylor polynomial in δ of 2T at fixed
q̇, i.e. of M: ``M(θ, 0) + Σ_k δ_k ∂M/∂δ_k (θ, 0)`` (U_g likewise).  M = ∂²T/∂q̇² and the
Euler-Lagrange Coriolis/centrifugal vector S = Ṁq̇ − ∂T/∂q of the *same* (truncated or exact)
T; all lambdified once per (n, m, inertia) and cached.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

INERTIA_OPTIONS = ("first_order", "full")


@dataclass(frozen=True)
class Numbers:
    """Plain numbers of an arm (SI), one entry per link; modal data per link as arrays."""

    length: tuple[float, ...]
    rho: tuple[float, ...]
    hub_mass: tuple[float, ...]
    hub_inertia: tuple[float, ...]
    payload_mass: float
    payload_inertia: float
    gravity: float
    e: tuple[np.ndarray, ...]  # φ_ij(l_i), (m,)
    g: tuple[np.ndarray, ...]  # φ_ij'(l_i), (m,)
    v: tuple[np.ndarray, ...]  # ∫ρφ_ij, (m,)
    w: tuple[np.ndarray, ...]  # ∫ρxφ_ij, (m,)
    Z: tuple[np.ndarray, ...]  # ∫ρφ_ijφ_ik, (m, m)

    def flat(self, n: int, m: int) -> np.ndarray:
        """Parameter vector in the order of :func:`_parameter_symbols`."""
        out = []
        for i in range(n):
            out += [self.length[i], self.rho[i], self.hub_mass[i], self.hub_inertia[i]]
            out += list(self.e[i][:m]) + list(self.g[i][:m]) + list(self.v[i][:m])
            out += list(self.w[i][:m])
            out += [self.Z[i][j, k] for j in range(m) for k in range(j, m)]
        out += [self.payload_mass, self.payload_inertia, self.gravity]
        return np.array(out, dtype=float)


def _rot(a):
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, -s], [s, c]])


def _parameter_symbols(n: int, m: int):
    links = []
    flat = []
    for i in range(1, n + 1):
        l, rho, mh, jh = sp.symbols(f"l{i} rho{i} mh{i} Jh{i}", real=True)
        e = sp.symbols(f"e{i}_1:{m + 1}", real=True) if m else ()
        g = sp.symbols(f"g{i}_1:{m + 1}", real=True) if m else ()
        v = sp.symbols(f"v{i}_1:{m + 1}", real=True) if m else ()
        w = sp.symbols(f"w{i}_1:{m + 1}", real=True) if m else ()
        Z = sp.zeros(m, m)
        zsyms = []
        for j in range(m):
            for k in range(j, m):
                z = sp.Symbol(f"Z{i}_{j + 1}{k + 1}", real=True)
                Z[j, k] = Z[k, j] = z
                zsyms.append(z)
        links.append(dict(l=l, rho=rho, mh=mh, Jh=jh, e=e, g=g, v=v, w=w, Z=Z))
        flat += [l, rho, mh, jh, *e, *g, *v, *w, *zsyms]
    mp, jp, grav = sp.symbols("mp Jp grav", real=True)
    flat += [mp, jp, grav]
    return links, (mp, jp, grav), flat


def _first_order(expr, deltas):
    """First-order Taylor polynomial of expr in the symbols ``deltas`` about 0."""
    zero = dict.fromkeys(deltas, 0)
    out = expr.subs(zero)
    for d in deltas:
        out += d * sp.diff(expr, d).subs(zero)
    return out


def _kinematics(n: int, m: int):
    """Symbolic bodies of the arm: kinetic-energy terms and the gravity potential.

    Returns (q, flat, vectors, terms, U): ``vectors`` are position-like expressions v(q)
    (2-vectors, or 1-vectors for absolute angles) and ``terms`` triples (weight, a, b)
    meaning 2T ⊃ weight · (dv_a/dt)·(dv_b/dt), i.e. M ⊃ weight · J_aᵀ J_b.
    """
    theta = sp.symbols(f"th1:{n + 1}", real=True)
    delta = [sp.symbols(f"d{i}_1:{m + 1}", real=True) if m else () for i in range(1, n + 1)]
    q = [*theta, *[d for dl in delta for d in dl]]
    links, (mp, jp, grav), flat = _parameter_symbols(n, m)
    X = sp.Symbol("X", real=True)
    F = sp.symbols(f"F1:{m + 1}", real=True) if m else ()
    vectors: list[sp.Matrix] = []
    terms: list[tuple] = []

    def add(vec):
        vectors.append(sp.Matrix(vec))
        return len(vectors) - 1

    U = sp.Integer(0)
    r = sp.Matrix([0, 0])
    phi = sp.Integer(0)
    for i in range(n):
        L = links[i]
        phi = phi + theta[i]  # ϕ_i: Σθ plus the tip slopes of the links before (added below)
        # hub i: mass at r_i, inertia rotating with ϕ_i
        a = add(r)
        terms.append((L["mh"], a, a))
        a = add([phi])
        terms.append((L["Jh"], a, a))
        U += L["mh"] * r[1]
        # link i: p = r + R(ϕ)[X, Σ F_j δ_j], affine in the basis b = (1, X, F_j)
        R = _rot(phi)
        wdef = sum((F[j] * delta[i][j] for j in range(m)), sp.Integer(0))
        p = r + R * sp.Matrix([X, wdef])
        zero = {X: 0, **dict.fromkeys(F, 0)}
        coeffs = [p.subs(zero)] + [sp.diff(p, b) for b in (X, *F)]  # p is affine in X, F
        idx = [add(c) for c in coeffs]
        rho, l = L["rho"], L["l"]
        I = sp.zeros(2 + m, 2 + m)  # ∫ρ b bᵀ dx
        I[0, 0], I[0, 1], I[1, 1] = rho * l, rho * l**2 / 2, rho * l**3 / 3
        I[1, 0] = I[0, 1]
        for j in range(m):
            I[0, 2 + j] = I[2 + j, 0] = L["v"][j]
            I[1, 2 + j] = I[2 + j, 1] = L["w"][j]
            for k in range(m):
                I[2 + j, 2 + k] = L["Z"][j, k]
        for b in range(2 + m):
            for c in range(2 + m):
                terms.append((I[b, c], idx[b], idx[c]))
        # gravity: ∫ρ y dx = Σ_b I_1b (coefficient b of p_y)
        U += sum((I[0, b] * coeffs[b][1] for b in range(2 + m)), sp.Integer(0))
        # next joint and next root angle
        etip = sum((L["e"][j] * delta[i][j] for j in range(m)), sp.Integer(0))
        gtip = sum((L["g"][j] * delta[i][j] for j in range(m)), sp.Integer(0))
        r = r + R * sp.Matrix([l, etip])
        phi = phi + gtip
    # payload: mass at the tip, inertia rotating with the tip slope
    a = add(r)
    terms.append((mp, a, a))
    a = add([phi])
    terms.append((jp, a, a))
    U += mp * r[1]
    return q, flat, vectors, terms, grav * U


@functools.cache
def derive(n: int, m: int, inertia: str):
    """Lambdified symbolic derivatives of the arm's bodies, cached per (n, m, inertia).

    2T = Σ_terms w_t (J_a q̇)·(J_b q̇), so M = Σ w_t J_aᵀJ_b (symmetrised) and, by the product
    rule, ∂M/∂q_k = Σ w_t (H_a[k]ᵀJ_b + J_aᵀH_b[k]) with J = ∂v/∂q and H[k] = ∂J/∂q_k taken
    symbolically from the positions v(q).  The first-order M is the Taylor polynomial
    M(θ,0) + Σ_d δ_d ∂_dM(θ,0); its derivatives need ∂³v/∂θ_k∂δ_d∂q (also symbolic).
    Products are formed numerically (exact identities, no truncation).  U_g and G = ∂U_g/∂q
    are symbolic, U_g truncated at first order in δ for "first_order".
    """
    if inertia not in INERTIA_OPTIONS:
        raise ValueError(f"inertia must be one of {INERTIA_OPTIONS}")
    q, flat, vectors, terms, U = _kinematics(n, m)
    N = len(q)
    deltas = q[n:]
    first = inertia == "first_order" and bool(deltas)
    if first:
        U = _first_order(U, deltas)
    G = [sp.diff(U, qk) for qk in q]

    qv = sp.MatrixSymbol("q", N, 1)
    pv = sp.MatrixSymbol("p", len(flat), 1)
    subs = {**{q[k]: qv[k, 0] for k in range(N)}, **{flat[k]: pv[k, 0] for k in range(len(flat))}}

    def lam(expr):
        return sp.lambdify((qv, pv), sp.sympify(expr).xreplace(subs), modules="numpy", cse=True)

    # per vector: J (d, N), H (N, d, N) and, for the first-order model, the third derivatives
    # ∂³v/∂θ_k∂δ_d∂q_l for k < n, d ≥ n: (n, N - n, d, N)
    derivs = []
    for v in vectors:
        J = v.jacobian(q)
        H = [J.diff(qk) for qk in q]
        out = [J, *H]
        if first:
            out += [H[k].diff(q[d]) for k in range(n) for d in range(n, N)]
        derivs.append(sp.Matrix.vstack(*out))
    f_derivs = lam(sp.Matrix.vstack(*derivs))
    sizes = [v.shape[0] for v in vectors]
    f_weights = lam(sp.Matrix([w for w, _, _ in terms]))
    f_U, f_G = lam(U), lam(sp.Matrix(G))
    pairs = [(a, b) for _, a, b in terms]
    n_blocks = 1 + N + (n * (N - n) if first else 0)

    def unpack(qn, pn):
        flat_d = np.asarray(f_derivs(qn.reshape(N, 1), pn.reshape(-1, 1)), dtype=float).reshape(
            -1, N
        )
        out, row = [], 0
        for d in sizes:
            blk = flat_d[row : row + d * n_blocks].reshape(n_blocks, d, N)
            row += d * n_blocks
            out.append(blk)
        return out

    def mass_and_derivative(qn, pn):
        """(M, dM) at q, dM[k] = ∂M/∂q_k, for the exact or the truncated kinetic energy."""
        qn = np.asarray(qn, float)
        pn = np.asarray(pn, float)
        w = np.asarray(f_weights(qn.reshape(N, 1), pn.reshape(-1, 1)), dtype=float).reshape(-1)
        if not first:
            D = unpack(qn, pn)
            M = sum(wt * D[a][0].T @ D[b][0] for wt, (a, b) in zip(w, pairs, strict=True))
            dM = sum(
                wt
                * (
                    np.einsum("kdi,dj->kij", D[a][1 : 1 + N], D[b][0])
                    + np.einsum("di,kdj->kij", D[a][0], D[b][1 : 1 + N])
                )
                for wt, (a, b) in zip(w, pairs, strict=True)
            )
        else:
            q0 = qn.copy()
            q0[n:] = 0.0
            dl = qn[n:]
            D = unpack(q0, pn)  # everything evaluated at δ = 0
            M = np.zeros((N, N))
            dM = np.zeros((N, N, N))
            for wt, (a, b) in zip(w, pairs, strict=True):
                Ja, Jb = D[a][0], D[b][0]
                Ha, Hb = D[a][1 : 1 + N], D[b][1 : 1 + N]
                Ta = D[a][1 + N :].reshape(n, N - n, *Ja.shape)
                Tb = D[b][1 + N :].reshape(n, N - n, *Jb.shape)
                dMd = np.einsum("kdi,dj->kij", Ha, Jb) + np.einsum(
                    "di,kdj->kij", Ja, Hb
                )  # ∂_kM(θ,0)
                M += wt * (Ja.T @ Jb + np.einsum("k,kij->ij", dl, dMd[n:]))
                dM[n:] += wt * dMd[n:]
                # ∂/∂θ_k of Σ_d δ_d ∂_dM(θ,0): product rule on ∂_d(J_aᵀJ_b)
                dd = (
                    np.einsum("kedi,dj->keij", Ta, Jb)
                    + np.einsum("edi,kdj->keij", Ha[n:], Hb[:n])
                    + np.einsum("kdi,edj->keij", Ha[:n], Hb[n:])
                    + np.einsum("di,kedj->keij", Ja, Tb)
                )
                dM[:n] += wt * (dMd[:n] + np.einsum("e,keij->kij", dl, dd))
        M = 0.5 * (M + M.T)
        dM = 0.5 * (dM + np.transpose(dM, (0, 2, 1)))
        return M, dM

    return {
        "N": N,
        "M_dM": mass_and_derivative,
        "U": lambda qn, pn: float(
            np.asarray(f_U(np.reshape(qn, (N, 1)), np.reshape(pn, (-1, 1))), float)
        ),
        "G": lambda qn, pn: np.asarray(
            f_G(np.reshape(qn, (N, 1)), np.reshape(pn, (-1, 1))), float
        ).reshape(N),
    }


class SympyArm:
    """Numeric front end of :func:`derive` for one arm: M, S, U_g, G at a state."""

    def __init__(self, numbers: Numbers, n: int, m: int, inertia: str):
        self.f = derive(n, m, inertia)
        self.p = numbers.flat(n, m)
        self.N = self.f["N"]

    def mass_matrix(self, q):
        return self.f["M_dM"](q, self.p)[0]

    def bias_forces(self, q, qd):
        """Euler-Lagrange: S_k = Σ_ij (∂_i M_kj − ½ ∂_k M_ij) q̇_i q̇_j."""
        _, dM = self.f["M_dM"](q, self.p)
        qd = np.asarray(qd, float)
        mdot = np.einsum("ikj,i->kj", dM, qd)
        return mdot @ qd - 0.5 * np.einsum("kij,i,j->k", dM, qd, qd)

    def kinetic_energy(self, q, qd):
        qd = np.asarray(qd, float)
        return 0.5 * qd @ self.mass_matrix(q) @ qd

    def gravity_potential(self, q):
        return self.f["U"](q, self.p)

    def gravity_forces(self, q):
        return self.f["G"](q, self.p)
