"""Compiled (numba) kernels of the assumed-modes arm model.

All functions take an :class:`ArmData` named tuple of plain arrays built once by
:class:`flexarm.model.FlexibleArm`.  They are dtype-generic: called with complex
coordinates they return complex results, which is how the Christoffel (Coriolis and
centrifugal) terms and the gravity forces are obtained *exactly* by complex-step
differentiation of the same mass matrix and potential (no truncation error, no
subtraction; h = 1e-30).

Kinematics (docs/model.md §2–4).  Link i has absolute root angle
``ϕ_i = θ_1 + ... + θ_i + Σ_{k<i} φ_k'(l_k)ᵀ δ_k`` (linear in q, gradient ``a_i``).  The
velocity of the point at abscissa x of link i, written in link i's root frame, is
``Σ_a b_a(x) X_a q̇`` with the basis ``b(x) = [1, x, φ_i1(x), ..., φ_im(x)]`` and
2 x N coefficient Jacobians X_a.  The kinetic energy is therefore
``T = ½ q̇ᵀ (Σ_ab G_ab X_aᵀ X_b + M_rot) q̇`` with the per-link Gram matrix
``G = ∫ρ b bᵀ dx + M'_tip b(l) b(l)ᵀ`` (M'_tip: the hub at the next joint, or the
payload) and the constant rotational part ``M_rot = Σ J_hi a_i a_iᵀ + J_p a_p a_pᵀ``.

``first_order`` (De Luca-Siciliano): every X_a is split as X⁰ + X¹ (value at δ = 0 and
its first-order part in δ) and ``M = Σ G (X⁰ᵀX⁰ + X⁰ᵀX¹ + X¹ᵀX⁰) + M_rot``: exactly the
first-order Taylor polynomial in δ of the exact M.  ``full``: X⁰ exact, X¹ = 0.
Gravity: ``U = g Σ_links (G_00 P_y + G_01 sin ϕ + Σ_j G_0,2+j δ_j cos ϕ)``, truncated
to first order in δ in the first-order model.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .._simd import at, at2, cos_sin_put, like, positive_or, put, sqrt_

CS_STEP = 1e-30  # complex-step size: exact derivatives to round-off


class ArmData(NamedTuple):
    """Flat arrays describing an arm; see :meth:`FlexibleArm.data`."""

    n: int  # links
    N: int  # generalised coordinates n + Σ m_i
    first_order: bool
    off: np.ndarray  # (n,) int64, index of δ_i1 in q
    nm: np.ndarray  # (n,) int64, modes of link i
    length: np.ndarray  # (n,) l_i
    e: np.ndarray  # (n, mmax) φ_ij(l_i)
    g: np.ndarray  # (n, mmax) φ_ij'(l_i)
    gram: np.ndarray  # (n, mmax+2, mmax+2) G_i
    m_rot: np.ndarray  # (N, N) constant rotational inertia part of M
    K: np.ndarray  # (N,) diagonal stiffness (0 on joints)
    D: np.ndarray  # (N,) diagonal damping (D1 on joints, D2 on modes)
    gravity: float
    fast: bool  # use the trigonometric-polynomial form of the first-order M (below)
    ang: np.ndarray  # (n_ang, n) angle sums θ_i + ... + θ_j (2 <= i <= j <= n) as rows
    coef: np.ndarray  # (nb (N−n+1), N²): M = Σ_bk f_b(θ) δ̃_k C_bk, rows b-major
    nz_ij: np.ndarray  # non-zeros of coef: flat index i*N + j (int64) ...
    nz_v: np.ndarray  # ... value ...
    nz_blk: np.ndarray  # ... and start of each coef row in them (length rows + 1)
    lp_r: np.ndarray  # coef rows with non-zeros (int64, ascending) and their lower
    lp_c: np.ndarray  # triangles packed row by row, (len(lp_r), N(N+1)/2): forward_dynamics_fast_ws


@njit(cache=True, nogil=True)
def _jacobians(q, d):
    """Basis Jacobians X⁰, X¹ of every link: arrays (n, mmax+2, 2, N) of q's dtype."""
    n, N = d.n, d.N
    mb = d.gram.shape[1]
    X0 = np.zeros((n, mb, 2, N), dtype=q.dtype)
    X1 = np.zeros((n, mb, 2, N), dtype=q.dtype)
    a = np.zeros(N, dtype=np.float64)  # gradient of ϕ_i (constant)
    J0 = np.zeros((2, N), dtype=q.dtype)  # root velocity Jacobian, value part
    J1 = np.zeros((2, N), dtype=q.dtype)  # first-order part
    Y0 = np.zeros((2, N), dtype=q.dtype)
    Y1 = np.zeros((2, N), dtype=q.dtype)
    for i in range(n):
        a[i] = 1.0
        o, m = d.off[i], d.nm[i]
        # rows in link i's frame
        X0[i, 0] = J0
        X1[i, 0] = J1
        for k in range(N):
            X0[i, 1, 1, k] = a[k]
        for j in range(m):
            X0[i, 2 + j, 1, o + j] = 1.0
            for k in range(N):
                if d.first_order:
                    X1[i, 2 + j, 0, k] = -q[o + j] * a[k]
                else:
                    X0[i, 2 + j, 0, k] = -q[o + j] * a[k]
        if i == n - 1:
            break
        # tip: Y = J + T_i, T_i = [-eᵀδ; l] aᵀ + [0; 1] êᵀ, then rotate into frame i+1
        ed = q.dtype.type(0.0)
        gd = q.dtype.type(0.0)
        for j in range(m):
            ed += d.e[i, j] * q[o + j]
            gd += d.g[i, j] * q[o + j]
        for k in range(N):
            Y0[0, k] = J0[0, k]
            Y0[1, k] = J0[1, k] + d.length[i] * a[k]
            Y1[0, k] = J1[0, k]
            Y1[1, k] = J1[1, k]
        for j in range(m):
            Y0[1, o + j] += d.e[i, j]
        if d.first_order:
            for k in range(N):
                Y1[0, k] += -ed * a[k]
            # R(-θ_{i+1}) [Y1 - S (gᵀδ) Y0],  S Y = [-Y_1; Y_0]
            th = q[i + 1]
            c, s = np.cos(th), np.sin(th)
            for k in range(N):
                z0 = Y1[0, k] + gd * Y0[1, k]
                z1 = Y1[1, k] - gd * Y0[0, k]
                J1[0, k] = c * z0 + s * z1
                J1[1, k] = -s * z0 + c * z1
                J0[0, k] = c * Y0[0, k] + s * Y0[1, k]
                J0[1, k] = -s * Y0[0, k] + c * Y0[1, k]
        else:
            for k in range(N):
                Y0[0, k] += -ed * a[k]
            psi = q[i + 1] + gd
            c, s = np.cos(psi), np.sin(psi)
            for k in range(N):
                J0[0, k] = c * Y0[0, k] + s * Y0[1, k]
                J0[1, k] = -s * Y0[0, k] + c * Y0[1, k]
        for j in range(m):
            a[o + j] = d.g[i, j]
    return X0, X1


@njit(cache=True, nogil=True)
def _weights(q, n, ang, coef):
    """Basis f_b(θ) and df_b/ds_b as one array [f | fp]; nb and nk = N − n + 1."""
    na = ang.shape[0]
    nb = 1 + 2 * na
    nk = coef.shape[0] // nb
    f = np.empty(2 * nb, dtype=q.dtype)  # [f | fp]
    f[0] = 1.0
    f[nb] = 0.0
    for a in range(na):
        sa = q.dtype.type(0.0)
        for m in range(n):
            sa += ang[a, m] * q[m]
        c, s = np.cos(sa), np.sin(sa)
        f[1 + 2 * a] = c
        f[2 + 2 * a] = s
        f[nb + 1 + 2 * a] = -s
        f[nb + 2 + 2 * a] = c
    return f, nb, nk


@njit(cache=True, nogil=True)
def _mass_fast(q, n, ang, C, nz_ij, nz_v, nz_blk):
    """M = Σ_b f_b(θ) (C_b0 + Σ_k δ_k C_bk): exact for the first-order model.

    Dense inner loops (they vectorise) over the blocks that have non-zeros.
    """
    N = q.shape[0]
    NN = N * N
    f, nb, nk = _weights(q, n, ang, C)
    M = np.zeros((N, N), dtype=q.dtype)
    Mf = M.reshape(NN)
    for b in range(nb):
        for k in range(nk):
            r = b * nk + k
            if nz_blk[r] == nz_blk[r + 1]:
                continue
            w = f[b] if k == 0 else f[b] * q[n + k - 1]
            for ij in range(NN):
                Mf[ij] += w * C[r, ij]
    return M


@njit(cache=True, nogil=True)
def _mass_bias_fast(q, qd, n, ang, C, nz_ij, nz_v, nz_blk):
    """M and S together in one pass over the coefficient blocks (the simulator's hot path).

    S = Ṁq̇ − ½∇(q̇ᵀMq̇) with Ṁq̇ = Σ_bk d/dt(f_b δ̃_k) C_bk q̇ and ∇ from df_b/ds_b and δ̃_k.
    Blocks without non-zeros (most of them) are skipped; the inner loops are dense.
    """
    N = q.shape[0]
    f, nb, nk = _weights(q, n, ang, C)
    na = ang.shape[0]
    M = np.zeros((N, N))
    Mf = M.reshape(N * N)
    out = np.zeros(2 * N + nb)  # [Ṁq̇ | ∇(q̇ᵀMq̇) | Σ_k δ̃_k w_bk]
    for b in range(nb):
        srate = 0.0
        if b > 0:
            a = (b - 1) // 2
            for m in range(n):
                srate += ang[a, m] * qd[m]
        for k in range(nk):
            r = b * nk + k
            if nz_blk[r] == nz_blk[r + 1]:
                continue
            dk = 1.0 if k == 0 else q[n + k - 1]
            wm = f[b] * dk
            if b == 0 and k == 0:
                for ij in range(N * N):
                    Mf[ij] += C[r, ij]
                continue
            ddk = 0.0 if k == 0 else qd[n + k - 1]
            tot = f[nb + b] * srate * dk + f[b] * ddk
            w = 0.0
            for i in range(N):
                acc = 0.0
                base = i * N
                for j in range(N):
                    c = C[r, base + j]
                    Mf[base + j] += wm * c
                    acc += c * qd[j]
                w += qd[i] * acc
                out[i] += tot * acc
            out[2 * N + b] += dk * w
            if k > 0:
                out[N + n + k - 1] += f[b] * w
    for a in range(na):
        g = f[nb + 1 + 2 * a] * out[2 * N + 1 + 2 * a] + f[nb + 2 + 2 * a] * out[2 * N + 2 + 2 * a]
        for m in range(n):
            out[N + m] += ang[a, m] * g
    S = np.empty(N)
    for i in range(N):
        S[i] = out[i] - 0.5 * out[N + i]
    return M, S


@njit(cache=True, nogil=True)
def joint_block(q, d):
    """M11(q), the n x n joint block of M (cheaper than the whole M in the fast form)."""
    n = d.n
    if not d.fast:
        return mass_matrix_generic(q, d)[:n, :n].copy()
    N = d.N
    C = d.coef
    f, nb, nk = _weights(q, n, d.ang, C)
    M11 = np.zeros((n, n))
    for b in range(nb):
        for k in range(nk):
            w = f[b] if k == 0 else f[b] * q[n + k - 1]
            r = b * nk + k
            for i in range(n):
                for j in range(n):
                    M11[i, j] += w * C[r, i * N + j]
    return M11


@njit(cache=True, nogil=True)
def mass_matrix(q, d):
    """M(q), shape (N, N), symmetric (eq. 1)."""
    if d.fast:
        return _mass_fast(q, d.n, d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk)
    return mass_matrix_generic(q, d)


@njit(cache=True, nogil=True)
def mass_matrix_generic(q, d):
    """M(q) from the basis Jacobians (any inertia option); the reference for ``_mass_fast``."""
    X0, X1 = _jacobians(q, d)
    N = d.N
    M = np.zeros((N, N), dtype=q.dtype)
    W0 = np.zeros((2, N), dtype=q.dtype)
    W1 = np.zeros((2, N), dtype=q.dtype)
    for i in range(d.n):
        nb = 2 + d.nm[i]
        for ia in range(nb):
            W0[:, :] = 0.0
            W1[:, :] = 0.0
            for ib in range(nb):
                gab = d.gram[i, ia, ib]
                if gab != 0.0:
                    for r in range(2):
                        for k in range(N):
                            W0[r, k] += gab * X0[i, ib, r, k]
                            W1[r, k] += gab * X1[i, ib, r, k]
            for r in range(2):
                for k in range(N):
                    x0 = X0[i, ia, r, k]
                    x1 = X1[i, ia, r, k]
                    if x0 == 0.0 and x1 == 0.0:
                        continue
                    for l in range(N):
                        M[k, l] += x0 * (W0[r, l] + W1[r, l]) + x1 * W0[r, l]
    # symmetrise (the sum is symmetric term by term; this removes round-off asymmetry)
    for k in range(N):
        for l in range(k + 1, N):
            s = 0.5 * (M[k, l] + M[l, k])
            M[k, l] = s
            M[l, k] = s
    for k in range(N):
        for l in range(N):
            M[k, l] += d.m_rot[k, l]
    return M


@njit(cache=True, nogil=True)
def fit_samples(thetas, d):
    """Samples of the generic M for the fit of the fast form (``FlexibleArm._fit_fast``).

    Returns S of shape (N − n + 1, P, N, N): ``S[0, p] = M(θ_p, δ = 0)`` and
    ``S[k + 1, p] = M(θ_p, δ = e_k) − S[0, p]`` for the P rows θ_p of ``thetas``.
    """
    P, n = thetas.shape
    N = d.N
    nd = N - n
    S = np.empty((nd + 1, P, N, N))
    q = np.zeros(N)
    for p in range(P):
        for i in range(n):
            q[i] = thetas[p, i]
        for i in range(nd):
            q[n + i] = 0.0
        S[0, p] = mass_matrix_generic(q, d)
        for k in range(nd):
            q[n + k] = 1.0
            Mk = mass_matrix_generic(q, d)
            q[n + k] = 0.0
            for i in range(N):
                for j in range(N):
                    S[k + 1, p, i, j] = Mk[i, j] - S[0, p, i, j]
    return S


@njit(cache=True, nogil=True)
def fit_error(Q, generic, fast):
    """Largest ``max|M_fast − M| / max|M|`` over the rows of Q (the fit's check)."""
    worst = 0.0
    for p in range(Q.shape[0]):
        ref = mass_matrix_generic(Q[p], generic)
        M = mass_matrix(Q[p], fast)
        err = np.abs(M - ref).max() / np.abs(ref).max()
        if not (err == err):  # NaN: the fit is unusable
            return np.inf
        worst = max(worst, err)
    return worst


@njit(cache=True, nogil=True)
def momentum(q, v, d):
    """M(q) v without forming M (O(N) per basis row instead of O(N²))."""
    X0, X1 = _jacobians(q, d)
    N = d.N
    mb = d.gram.shape[1]
    dt = X0.dtype
    p = np.zeros(N, dtype=dt)
    V0 = np.zeros((mb, 2), dtype=dt)
    V1 = np.zeros((mb, 2), dtype=dt)
    for i in range(d.n):
        nb = 2 + d.nm[i]
        for ia in range(nb):
            for r in range(2):
                s0 = dt.type(0.0)
                s1 = dt.type(0.0)
                for k in range(N):
                    s0 += X0[i, ia, r, k] * v[k]
                    s1 += X1[i, ia, r, k] * v[k]
                V0[ia, r] = s0
                V1[ia, r] = s1
        for ia in range(nb):
            for r in range(2):
                w0 = dt.type(0.0)
                w1 = dt.type(0.0)
                for ib in range(nb):
                    w0 += d.gram[i, ia, ib] * V0[ib, r]
                    w1 += d.gram[i, ia, ib] * V1[ib, r]
                for k in range(N):
                    p[k] += X0[i, ia, r, k] * (w0 + w1) + X1[i, ia, r, k] * w0
    for k in range(N):
        for l in range(N):
            p[k] += d.m_rot[k, l] * v[l]
    return p


@njit(cache=True, nogil=True)
def two_kinetic(q, w, d):
    """q̇ᵀ M(q) q̇ evaluated at velocity ``w`` from the basis velocities (no Jacobians).

    Cheap (O(n m²)) and analytic in q: its complex-step gradient gives ∂(q̇ᵀMq̇)/∂q.
    """
    dt = q.dtype
    mb = d.gram.shape[1]
    V0 = np.zeros((mb, 2), dtype=dt)
    V1 = np.zeros((mb, 2), dtype=dt)
    r00 = dt.type(0.0)  # root velocity in link frame, value part
    r01 = dt.type(0.0)
    r10 = dt.type(0.0)  # first-order part
    r11 = dt.type(0.0)
    phid = 0.0  # ϕ̇_i (constant-coefficient combination of w)
    out = dt.type(0.0)
    for i in range(d.n):
        o, m = d.off[i], d.nm[i]
        phid += w[i]
        V0[0, 0] = r00
        V0[0, 1] = r01
        V1[0, 0] = r10
        V1[0, 1] = r11
        V0[1, 0] = 0.0
        V0[1, 1] = phid
        V1[1, 0] = 0.0
        V1[1, 1] = 0.0
        for j in range(m):
            V0[2 + j, 1] = w[o + j]
            if d.first_order:
                V0[2 + j, 0] = 0.0
                V1[2 + j, 0] = -phid * q[o + j]
            else:
                V0[2 + j, 0] = -phid * q[o + j]
                V1[2 + j, 0] = 0.0
            V1[2 + j, 1] = 0.0
        nb = 2 + m
        for ia in range(nb):
            for ib in range(nb):
                gab = d.gram[i, ia, ib]
                out += gab * (
                    V0[ia, 0] * (V0[ib, 0] + 2.0 * V1[ib, 0])
                    + V0[ia, 1] * (V0[ib, 1] + 2.0 * V1[ib, 1])
                )
        if i == d.n - 1:
            break
        ed = dt.type(0.0)
        gd = dt.type(0.0)
        edot = 0.0
        gdot = 0.0
        for j in range(m):
            ed += d.e[i, j] * q[o + j]
            gd += d.g[i, j] * q[o + j]
            edot += d.e[i, j] * w[o + j]
            gdot += d.g[i, j] * w[o + j]
        y00 = r00
        y01 = r01 + phid * d.length[i] + edot
        th = q[i + 1]
        if d.first_order:
            y10 = r10 - phid * ed
            y11 = r11
            c, s = np.cos(th), np.sin(th)
            z0 = y10 + gd * y01
            z1 = y11 - gd * y00
            r10 = c * z0 + s * z1
            r11 = -s * z0 + c * z1
            r00 = c * y00 + s * y01
            r01 = -s * y00 + c * y01
        else:
            y00 = y00 - phid * ed
            psi = th + gd
            c, s = np.cos(psi), np.sin(psi)
            r00 = c * y00 + s * y01
            r01 = -s * y00 + c * y01
        phid += gdot
    for k in range(d.N):
        acc = 0.0
        for l in range(d.N):
            acc += d.m_rot[k, l] * w[l]
        out += w[k] * acc
    return out


@njit(cache=True, nogil=True)
def bias_forces(q, qd, d):
    """S(q, q̇) of eq. (1): Christoffel terms ``Ṁq̇ - ½ ∂(q̇ᵀMq̇)/∂q`` of the same M."""
    if d.fast:
        return _mass_bias_fast(q, qd, d.n, d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk)[1]
    return bias_forces_generic(q, qd, d)


@njit(cache=True, nogil=True)
def bias_forces_generic(q, qd, d):
    """S(q, q̇) of eq. (1): Christoffel terms ``Ṁq̇ - ½ ∂(q̇ᵀMq̇)/∂q`` of the same M.

    Both derivatives by complex step (exact to round-off): Ṁq̇ from one evaluation of
    :func:`momentum` at q + ih q̇, the gradient from :func:`two_kinetic`.
    """
    N = d.N
    h = CS_STEP
    qc = np.empty(N, dtype=np.complex128)
    vc = np.empty(N, dtype=np.complex128)
    for k in range(N):
        qc[k] = q[k] + 1j * h * qd[k]
        vc[k] = qd[k]
    pd = momentum(qc, vc, d)
    S = np.empty(N)
    for k in range(N):
        S[k] = pd[k].imag / h
        qc[k] = q[k]
    # M does not depend on θ_1 (rotation of the base): start at k = 1
    for k in range(1, N):
        qc[k] = q[k] + 1j * h
        S[k] -= 0.5 * two_kinetic(qc, qd, d).imag / h
        qc[k] = q[k]
    return S


@njit(cache=True, nogil=True)
def potential_gravity(q, d):
    """Gravitational potential U(q) (J); q may be complex."""
    dt = q.dtype
    if d.gravity == 0.0:
        return dt.type(0.0)
    px0 = dt.type(0.0)
    py0 = dt.type(0.0)
    px1 = dt.type(0.0)
    py1 = dt.type(0.0)
    phi0 = dt.type(0.0)  # Σθ
    dphi = dt.type(0.0)  # Σ gᵀδ of the links before
    U = dt.type(0.0)
    for i in range(d.n):
        o, m = d.off[i], d.nm[i]
        phi0 += q[i]
        G = d.gram[i]
        vd = dt.type(0.0)
        ed = dt.type(0.0)
        gd = dt.type(0.0)
        for j in range(m):
            vd += G[0, 2 + j] * q[o + j]
            ed += d.e[i, j] * q[o + j]
            gd += d.g[i, j] * q[o + j]
        if d.first_order:
            c, s = np.cos(phi0), np.sin(phi0)
            # ∫ y dm to first order: G00 P_y + G01 (sin ϕ0 + cos ϕ0 Δ) + cos ϕ0 Σ G0j δ_j
            U += G[0, 0] * (py0 + py1) + G[0, 1] * (s + c * dphi) + c * vd
            # next root: P += R(ϕ0)[l, 0] + R(ϕ0)[0, eᵀδ] + S R(ϕ0)[l, 0] Δ
            l = d.length[i]
            px0 += c * l
            py0 += s * l
            px1 += -s * ed - s * l * dphi
            py1 += c * ed + c * l * dphi
        else:
            phi = phi0 + dphi
            c, s = np.cos(phi), np.sin(phi)
            U += G[0, 0] * py0 + G[0, 1] * s + c * vd
            l = d.length[i]
            px0 += c * l - s * ed
            py0 += s * l + c * ed
        dphi += gd
    return d.gravity * U


@njit(cache=True, nogil=True)
def gravity_forces(q, d):
    """G(q) = ∂U/∂q, shape (N,) (N m for joints)."""
    N = d.N
    G = np.zeros(N)
    if d.gravity == 0.0:
        return G
    h = CS_STEP
    qc = np.empty(N, dtype=np.complex128)
    for k in range(N):
        for l in range(N):
            qc[l] = q[l]
        qc[k] = q[k] + 1j * h
        G[k] = potential_gravity(qc, d).imag / h
    return G


@njit(cache=True, nogil=True)
def cholesky_solve(M, b):
    """Solve M x = b for symmetric positive definite M (its lower triangle is read);
    returns (x, ok), x all NaN when M is not positive definite.  :func:`chol_solve_packed`
    on a packed copy of M."""
    N = M.shape[0]
    L = pack_lower(M)
    x = np.empty(N)
    for i in range(N):
        x[i] = b[i]
    if chol_solve_packed(N, L, x) == 0.0:
        return np.full(N, np.nan), False
    return x, True


@njit(cache=True, nogil=True)
def generalized_rhs(q, qd, tau_joint, d):
    """Right-hand side ``[u + f_d; 0] - S - D q̇ - K q - G`` of eq. (1), shape (N,)."""
    S = bias_forces(q, qd, d)
    r = np.empty(d.N)
    for k in range(d.N):
        r[k] = -S[k] - d.D[k] * qd[k] - d.K[k] * q[k]
    if d.gravity != 0.0:
        G = gravity_forces(q, d)
        for k in range(d.N):
            r[k] -= G[k]
    for k in range(d.n):
        r[k] += tau_joint[k]
    return r


@njit(cache=True, nogil=True)
def forward_dynamics_fast(q, qd, tau_joint, n, ang, coef, nz_ij, nz_v, nz_blk, K, D):
    """:func:`forward_dynamics` of the fast first-order form without gravity, taking only
    the arrays it needs (the simulator's innermost call)."""
    N = q.shape[0]
    M, S = _mass_bias_fast(q, qd, n, ang, coef, nz_ij, nz_v, nz_blk)
    for k in range(N):  # S becomes the right-hand side, then the solution, in place
        S[k] = -S[k] - D[k] * qd[k] - K[k] * q[k]
    for k in range(n):
        S[k] += tau_joint[k]
    ok = chol_solve_packed(N, pack_lower(M), S) != 0.0
    return S, ok


@njit(cache=True, nogil=True)
def fd_workspace_size(N, n_ang):
    """Length of the float64 workspace ``ws`` of :func:`forward_dynamics_fast_ws`.

    ``N`` generalised coordinates, ``n_ang = ang.shape[0]`` angle sums (n(n−1)/2).
    """
    nl = N * (N + 1) // 2
    nb = 1 + 2 * n_ang
    return 3 * nl + N + 3 * nb + n_ang


@njit(cache=True, nogil=True)
def fd_workspace(d):
    """A workspace for :func:`forward_dynamics_fast_ws` of the arm ``d`` (an ArmData)."""
    return np.zeros(fd_workspace_size(d.N, d.ang.shape[0]))


@njit(cache=True, nogil=True, error_model="numpy")
def forward_dynamics_fast_ws(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, ws, qdd):
    """Allocation-free :func:`forward_dynamics_fast`: writes q̈ into ``qdd``, returns ok.

    Arguments (float64 unless said; 1-D arrays may be views, 2-D ones C-contiguous):

    * ``q``, ``qd`` (N,): generalised coordinates and velocities (rad, m; rad/s, m/s);
    * ``tau_joint`` (>= n,): joint torques u + f_d (N m);
    * ``n`` (int): links; ``ang`` (n_ang, n): :attr:`ArmData.ang`;
    * ``lp_r`` (int64), ``lp_c``: the coefficient blocks with non-zeros and their lower
      triangles packed row by row, :attr:`ArmData.lp_r` and :attr:`ArmData.lp_c`;
    * ``K``, ``D`` (N,): :attr:`ArmData.K`, :attr:`ArmData.D`;
    * ``ws``: scratch space of at least ``fd_workspace_size(N, n_ang)``
      elements (:func:`fd_workspace` allocates one), overwritten; its content on entry
      does not matter: allocate it once per loop and reuse it for every call;
    * ``qdd`` (N,): output q̈ (overwritten; NaN when the result is False).

    Returns False (and NaN in ``qdd``) if M(q) is not positive definite.  Preconditions,
    not checked (a raise or an early return here makes numba keep reference counting of
    every argument, ~15 % of a call; bounds are not checked either): the sizes above;
    ``qdd`` and ``ws`` do not overlap each other or any input (``qdd`` may be a view, e.g.
    the second half of an RK4 stage vector); the arm is ``ArmData.fast`` without gravity.

    Same algorithm as :func:`forward_dynamics_fast`, rearranged: M is built only on its
    lower triangle (bitwise the same values, up to the sign of exact zeros: that is all
    the Cholesky factorisation reads, and the factorisation and solves are the same
    operations in the same order), and S uses the symmetry of the coefficient blocks:
    ``Σ_r tot_r C_r q̇`` is one matrix-vector product after the block loop and
    ``q̇ᵀC_r q̇`` a sum over the lower triangle, so S (hence q̈) agrees with the old
    kernel to round-off, not bitwise.  No heap allocation; ``error_model="numpy"`` (no
    division checks: every divisor is a positive Cholesky pivot).
    """
    M, A, P, G, F, Fp, W, R = fd_split(ws, q.shape[0], ang.shape[0])
    return fd_core(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd)


@njit(cache=True, nogil=True, inline="always")
def fd_split(ws, N, na):
    """The parts of a :func:`forward_dynamics_fast_ws` workspace, as views of ``ws``:
    (M, A, P, G, F, Fp, W, R); see :func:`fd_core`."""
    nl = N * (N + 1) // 2
    nb = 1 + 2 * na
    o = 0
    M = ws[o : o + nl]  # M, packed lower triangle (row i starts at i(i+1)/2)
    o += nl
    A = ws[o : o + nl]  # Σ_r tot_r C_r, packed
    o += nl
    P = ws[o : o + nl]  # q̇_i q̇_j, doubled below the diagonal, packed
    o += nl
    G = ws[o : o + N]  # ∇(q̇ᵀMq̇)
    o += N
    F = ws[o : o + nb]  # basis f_b(θ)
    o += nb
    Fp = ws[o : o + nb]  # df_b/ds
    o += nb
    W = ws[o : o + nb]  # Σ_k δ̃_k q̇ᵀC_bk q̇
    o += nb
    R = ws[o : o + na]  # angle-sum rates
    return M, A, P, G, F, Fp, W, R


@njit(cache=True, nogil=True, error_model="numpy")
def fd_core(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd):
    """:func:`forward_dynamics_fast_ws` on a workspace already split by :func:`fd_split`.

    It makes no array views (a view costs an atomic reference-count pair, and a loop that
    makes them in every call spends a third of its time there): a loop splits its
    workspace once and calls this (or :func:`fd_core_sized`).  Indexing the parts from 0
    lets LLVM drop the negative-index wraparound code, which otherwise turns simple loops
    into scatters.
    """
    return _fd_body(q.shape[0], ang.shape[0], q, qd, tau_joint, n, ang, lp_r, lp_c, K, D,
                    M, A, P, G, F, Fp, W, R, qdd)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fd_core_sized(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd):
    """:func:`fd_core`, with the sizes of two links with four modes in all (N = 6: the paper
    arm, every preset's default) or two (N = 4) as compile-time constants; other arms take
    :func:`fd_core` itself.

    With constant sizes LLVM unrolls the small loops (the Cholesky factor and solves, the
    products): 16–19 % less time a call for the 2 x 2-mode paper arm (0.33 → 0.27 µs).
    The operations and their order are those of :func:`fd_core`, so the results are
    bitwise the same.  :func:`flexarm.sim._loop._interval_fast` specialises the same
    shapes.
    Each size is a function of its own with one body: numba prunes the reference counts
    of a leaf function's array arguments, which it does not do once several bodies share
    one function.
    """
    N = q.shape[0]
    if n == 2 and ang.shape[0] == 1 and N == 6:
        return _fd_core_2x2(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W,
                            R, qdd)  # fmt: skip
    if n == 2 and ang.shape[0] == 1 and N == 4:
        return _fd_core_2x1(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W,
                            R, qdd)  # fmt: skip
    return fd_core(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd)


@njit(cache=True, nogil=True, error_model="numpy")
def _fd_core_2x2(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd):
    """:func:`fd_core` for N = 6, n = 2 (two links, four modes in all)."""
    return _fd_body(6, 1, q, qd, tau_joint, 2, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R,
                    qdd)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _fd_core_2x1(q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd):
    """:func:`fd_core` for N = 4, n = 2 (two links, two modes in all)."""
    return _fd_body(4, 1, q, qd, tau_joint, 2, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R,
                    qdd)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fd_body(N, na, q, qd, tau_joint, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd):
    """The body of :func:`fd_core`, with N = q.shape[0] and na = ang.shape[0] given:
    :func:`fd_rows` on arrays."""
    return fd_rows(N, n, na, q, qd, tau_joint, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R,
                   R, qdd) != 0.0  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fd_rows(N, n, na, q, qd, tau, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, SA, qdd):
    """The one forward-dynamics kernel of a fast arm (``ArmData.fast`` without gravity),
    written once over a lane width: q̈ into ``qdd`` from q, q̇ and the joint torques τ.

    Every vector argument is a row of :mod:`flexarm._simd`: a 1-D float64 array (one run:
    :func:`fd_core` and the simulation loop) or a lane row ``(B, slot)`` (eight runs in
    lockstep: :func:`flexarm.sim._lanes._fd_lanes`); ``lp_c`` is the 2-D table of packed
    coefficient blocks or a lane row of them.  Scratch (see :func:`fd_split`): M, A, P
    (packed lower triangles), G (N), F, Fp, W (1 + 2 na), R (na); ``SA`` (na) receives the
    angle sums in the lane form (unused for arrays).  Returns 1.0 where M(q) is positive
    definite, else 0.0 (and NaN in every q̈), per lane.

    The algorithm: M(q) and S(q, q̇) from the coefficient blocks (:class:`ArmData` ``lp_r``,
    ``lp_c``; M on its lower triangle only, S through the symmetry of the blocks:
    ``Σ_r tot_r C_r q̇`` is one matrix-vector product after the block loop, ``q̇ᵀC_r q̇`` a
    sum over the packed lower triangle), the right-hand side −S − Dq̇ − Kq + [τ; 0], then
    :func:`chol_solve_packed`.
    """
    nl = N * (N + 1) // 2
    nb = 1 + 2 * na
    nk = N - n + 1
    zero = like(M, 0.0)
    one = like(M, 1.0)
    for i in range(nl):
        put(M, i, zero)
        put(A, i, zero)
    for i in range(N):
        put(G, i, zero)
    for i in range(nb):
        put(W, i, zero)
    put(F, 0, one)
    put(Fp, 0, zero)
    for a in range(na):
        sa = zero
        sr = zero
        for m in range(n):
            sa += ang[a, m] * at(q, m)
            sr += ang[a, m] * at(qd, m)
        cos_sin_put(F, Fp, 1 + 2 * a, SA, a, sa)
        put(R, a, sr)
    p = 0
    for i in range(N):
        qi = at(qd, i)
        for j in range(i):
            x = qi * at(qd, j)
            put(P, p + j, x + x)
        put(P, p + i, qi * qi)
        p += i + 1
    for t in range(lp_r.shape[0]):
        r = lp_r[t]
        if r == 0:  # the constant block: M only
            for p in range(nl):
                put(M, p, at(M, p) + at2(lp_c, t, p, nl))
        else:
            b = r // nk
            k = r - b * nk
            fb = at(F, b)
            dk = one
            ddk = zero
            if k > 0:
                dk = at(q, n + k - 1)
                ddk = at(qd, n + k - 1)
            srate = zero
            if b > 0:
                srate = at(R, (b - 1) // 2)
            wm = fb * dk
            tot = at(Fp, b) * srate * dk + fb * ddk
            for p in range(nl):
                put(M, p, at(M, p) + wm * at2(lp_c, t, p, nl))
            for p in range(nl):
                put(A, p, at(A, p) + tot * at2(lp_c, t, p, nl))
            w = zero  # q̇ᵀC_r q̇, summed in the packed order
            for p in range(nl):
                w += at2(lp_c, t, p, nl) * at(P, p)
            put(W, b, at(W, b) + dk * w)
            if k > 0:
                put(G, n + k - 1, at(G, n + k - 1) + fb * w)
    for a in range(na):
        g = at(Fp, 1 + 2 * a) * at(W, 1 + 2 * a) + at(Fp, 2 + 2 * a) * at(W, 2 + 2 * a)
        for m in range(n):
            put(G, m, at(G, m) + ang[a, m] * g)
    ri = 0
    for i in range(N):  # right-hand side -S - Dq̇ - Kq + [τ; 0], S = Ṁq̇ - ½∇
        acc = zero
        for j in range(i + 1):
            acc += at(A, ri + j) * at(qd, j)
        rj = ri + i + 1
        for j in range(i + 1, N):
            acc += at(A, rj + i) * at(qd, j)
            rj += j + 1
        s = acc - 0.5 * at(G, i)
        v = -s - at(D, i) * at(qd, i) - at(K, i) * at(q, i)
        if i < n:
            v += at(tau, i)
        put(qdd, i, v)
        ri += i + 1
    return chol_solve_packed(N, M, qdd)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def chol_solve_packed(N, M, x):
    """x ← M⁻¹x and M ← its Cholesky factor (:func:`chol_factor_packed`, then
    :func:`chol_solve_factored`); returns 1.0 if M is positive definite, else 0.0 (and NaN
    in every x[i]), per lane."""
    okv = chol_factor_packed(N, M)
    chol_solve_factored(N, M, x)
    return okv


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def chol_factor_packed(N, M):
    """The one Cholesky factorisation of flexarm, written once over a lane width (rows of
    :mod:`flexarm._simd`): M, the lower triangle of an N x N symmetric matrix packed row
    by row (row i starts at i(i+1)/2, :func:`pack_lower`), is overwritten by its factor L
    (M = L Lᵀ).  Returns 1.0 if M is positive definite, else 0.0, per lane; from the first
    non-positive pivot on the factor is NaN, and so is every solve with it."""
    zero = like(M, 0.0)
    okv = like(M, 1.0)
    nan = like(M, np.nan)
    rj = 0
    for j in range(N):
        s = at(M, rj + j)
        for k in range(j):
            mk = at(M, rj + k)
            s -= mk * mk
        okv = positive_or(s, okv, zero)  # not positive definite: NaN from here on
        d = sqrt_(positive_or(s, s, nan))
        put(M, rj + j, d)
        ri = rj + j + 1
        for i in range(j + 1, N):
            t = at(M, ri + j)
            for k in range(j):
                t -= at(M, ri + k) * at(M, rj + k)
            put(M, ri + j, t / d)
            ri += i + 1
        rj += j + 1
    return okv


@njit(cache=True, nogil=True)
def pack_lower(M):
    """The lower triangle of the square matrix M, packed row by row (N(N+1)/2,)."""
    N = M.shape[0]
    L = np.empty(N * (N + 1) // 2)
    p = 0
    for i in range(N):
        for j in range(i + 1):
            L[p + j] = M[i, j]
        p += i + 1
    return L


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def chol_solve_factored(N, L, x):
    """x ← (L Lᵀ)⁻¹ x for the packed factor L of :func:`chol_solve_packed` (the forward
    and the back substitution), on rows of any lane width."""
    ri = 0
    for i in range(N):
        t = at(x, i)
        for k in range(i):
            t -= at(L, ri + k) * at(x, k)
        put(x, i, t / at(L, ri + i))
        ri += i + 1
    for ii in range(N):
        i = N - 1 - ii
        ri = i * (i + 1) // 2
        t = at(x, i)
        rk = ri + i + 1
        for k in range(i + 1, N):
            t -= at(L, rk + i) * at(x, k)
            rk += k + 1
        put(x, i, t / at(L, ri + i))


@njit(cache=True, nogil=True)
def forward_dynamics(q, qd, tau_joint, d):
    """q̈ from eq. (1) for joint torques ``tau_joint`` (= u + f_d); returns (q̈, ok)."""
    N, n = d.N, d.n
    if d.fast:
        M, S = _mass_bias_fast(q, qd, n, d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk)
    else:
        M = mass_matrix_generic(q, d)
        S = bias_forces_generic(q, qd, d)
    r = np.empty(N)
    K, D = d.K, d.D
    for k in range(N):
        r[k] = -S[k] - D[k] * qd[k] - K[k] * q[k]
    for k in range(n):
        r[k] += tau_joint[k]
    if d.gravity != 0.0:
        G = gravity_forces(q, d)
        for k in range(N):
            r[k] -= G[k]
    return cholesky_solve(M, r)


@njit(cache=True, nogil=True)
def kinetic_energy(q, qd, d):
    """T = ½ q̇ᵀ M q̇ (J)."""
    if d.fast:
        p = mass_matrix(q.astype(np.float64), d) @ qd.astype(np.float64)
    else:
        p = momentum(q.astype(np.float64), qd.astype(np.float64), d)
    t = 0.0
    for k in range(d.N):
        t += 0.5 * qd[k] * p[k]
    return t


@njit(cache=True, nogil=True)
def link_frames(q, d):
    """Exact kinematics: root positions (n+1, 2) and absolute root angles (n+1,).

    Entry n is the tip of the last link, its angle including the tip slope.
    """
    n = d.n
    P = np.zeros((n + 1, 2))
    ang = np.zeros(n + 1)
    phi = 0.0
    for i in range(n):
        o, m = d.off[i], d.nm[i]
        phi += q[i]
        ang[i] = phi
        ed = 0.0
        gd = 0.0
        for j in range(m):
            ed += d.e[i, j] * q[o + j]
            gd += d.g[i, j] * q[o + j]
        c, s = np.cos(phi), np.sin(phi)
        P[i + 1, 0] = P[i, 0] + c * d.length[i] - s * ed
        P[i + 1, 1] = P[i, 1] + s * d.length[i] + c * ed
        phi += gd
    ang[n] = phi
    return P, ang
