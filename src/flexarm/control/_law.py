"""The compiled backstepping law of the paper (one implementation, registered as a law).

Composite learning, error learning, the disturbance observer and plain backstepping are one
law with options (docs/model.md, "Controllers"):

    e1 = y − y_r,  x2d = −k1 e1 + ẏ_r,  e2 = ẏ − x2d,  ẋ2d = −k1(ẏ − ẏ_r) + ÿ_r   (14)–(19)
    u_ex = B⁻¹(−ω̂ᵀϑ − k2 e2 − e1 − D̂ + ẋ2d)                                        (22), (39)
    u_in = k_δ δ + k_δ̇ δ̇                                                           (13)

with the NN term present for composite/error learning and D̂ = Ẑ + k_d2 e2 for the
disturbance observer.  The joint PD baseline and LQR are laws of their own
(:mod:`flexarm.control._pd`, :mod:`flexarm.control.lqr`).
Adaptive states advance once per sample, by forward Euler (default) or by the exact
solution of their linear part with the other inputs held ("exact").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import status as st
from ..model import _kernels as kn
from ._registry import LawSpec, register_law

GAIN_IO = 0  # B = H11 + C H21 (eq. 8)
GAIN_RIGID = 1  # B = M11⁻¹
ADAPT_EULER = 0
ADAPT_EXACT = 1
NNIN_Y = 0
NNIN_E = 1


class BacksteppingData(NamedTuple):
    """Data of the backstepping law (eqs. 12-42); see :class:`~flexarm.control.BuiltinController`."""

    n: int
    C: np.ndarray  # (n, N−n)
    k1: np.ndarray
    k2: np.ndarray
    input_gain: int
    use_nn: bool
    beta: float
    gamma: float
    gamma_z: float
    xi: float
    centers: np.ndarray  # (P, 2n)
    grid_levels: np.ndarray  # (2n, L) when the centres are the grid of these levels, else (0, 0)
    nn_scale: np.ndarray  # (2n,)
    inv_b2: float
    nn_input: int
    use_dob: bool
    use_model: bool  # "model": A of eq. (7) computed exactly from the model (oracle)
    kd2: np.ndarray
    dob_phi: np.ndarray  # expm(−k_d2 Ts) for the exact rule
    k_delta: np.ndarray
    k_delta_dot: np.ndarray
    uin_continuous: bool
    adapt: int
    torque_limit: float
    Ts: float


def spec(cd: BacksteppingData, name: str) -> LawSpec:
    """State [x̂2 (n) | ω̂ (P n, row-major) | Ẑ (n)]; diagnostics as in :func:`update`."""
    n, P = cd.n, cd.centers.shape[0]
    active = ()
    if cd.use_nn:
        active += ("x2_hat", "omega_hat")
    if cd.use_dob:
        active += ("z_hat",)
    return LawSpec(
        name=name,
        state_layout=(("x2_hat", n), ("omega_hat", P * n), ("z_hat", n)),
        diag_layout=(
            ("u_ex", n),
            ("u_in", n),
            ("nn_estimate", n),
            ("observer_estimate", n),
            ("omega_norm", n),
            ("B", n * n),
        ),
        truth_layout=(("true_unknown", n),),
        active_state=active,
    )


@njit(cache=True, nogil=True)
def mv(A, x, off=0):
    """A @ x[off:off + A.shape[1]] without a BLAS call (the matrices here are tiny)."""
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        acc = 0.0
        for j in range(c):
            acc += A[i, j] * x[off + j]
        out[i] = acc
    return out


@njit(cache=True, nogil=True)
def saturate(u_ex, u_in, lim):
    """Clip u = u_ex + u_in to |u_i| <= lim, attributing the cut to u_ex; (u_ex, u)."""
    n = u_ex.shape[0]
    ue = u_ex.copy()
    u = np.empty(n)
    for i in range(n):
        tot = ue[i] + u_in[i]
        if tot > lim:
            tot = lim
            ue[i] = lim - u_in[i]
        elif tot < -lim:
            tot = -lim
            ue[i] = -lim - u_in[i]
        u[i] = tot
    return ue, u


@njit(cache=True, nogil=True)
def inverse_small(A):
    """A⁻¹ by Gauss-Jordan elimination with partial pivoting on A (overwritten); (A⁻¹, ok)."""
    n = A.shape[0]
    inv = np.eye(n)
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(A[i, j]))
    if not (scale > 0.0 and np.isfinite(scale)):
        return inv, False
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if abs(A[p, c]) <= 1e-13 * scale:
            return inv, False
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
                inv[c, j], inv[p, j] = inv[p, j], inv[c, j]
        d = 1.0 / A[c, c]
        for j in range(n):
            A[c, j] *= d
            inv[c, j] *= d
        for r in range(n):
            if r != c:
                f = A[r, c]
                if f != 0.0:
                    for j in range(n):
                        A[r, j] -= f * A[c, j]
                        inv[r, j] -= f * inv[c, j]
    return inv, True


@njit(cache=True, nogil=True)
def outputs(C, q, qd, n):
    """y = θ + Cδ and ẏ (eq. 5)."""
    y = q[:n] + mv(C, q, n)
    yd = qd[:n] + mv(C, qd, n)
    return y, yd


@njit(cache=True, nogil=True)
def internal_torque(k_delta, k_delta_dot, q, qd, n):
    """u_in = k_δ δ + k_δ̇ δ̇ (eq. 13)."""
    return mv(k_delta, q, n) + mv(k_delta_dot, qd, n)


@njit(cache=True, nogil=True)
def input_gain(mode, C, ad, q):
    """B used by the law: H11 + C H21 (eq. 8) or M11⁻¹; returns (B, ok)."""
    n = C.shape[0]
    B = np.empty((n, n))
    ok = True
    if mode == GAIN_IO:
        M = kn.mass_matrix(q, ad)
        N = M.shape[0]
        # first n columns of H = M⁻¹ (M is SPD: Cholesky solves)
        Hc = np.empty((N, n))
        e = np.zeros(N)
        for j in range(n):
            e[:] = 0.0
            e[j] = 1.0
            col, okc = kn.cholesky_solve(M, e)
            ok = ok and okc
            Hc[:, j] = col
        for i in range(n):
            for j in range(n):
                acc = Hc[i, j]
                for k in range(N - n):
                    acc += C[i, k] * Hc[n + k, j]
                B[i, j] = acc
    else:
        B, ok = inverse_small(kn.joint_block(q, ad))
    if ok:
        ok = np.all(np.isfinite(B))
    return B, ok


@njit(cache=True, nogil=True)
def init_state(cd, q, qd):
    """x̂2(0) = ẏ(0), ω̂(0) = 0, Ẑ(0) = 0."""
    n = cd.n
    s = np.zeros(2 * n + cd.centers.shape[0] * n)
    _y, yd = outputs(cd.C, q, qd, n)
    s[:n] = yd
    return s


# --- the hot path --------------------------------------------------------------------------
# The helpers below do exactly the floating-point operations of mv, outputs, inverse_small,
# saturate, kn.joint_block and kn.cholesky_solve, in the same order, but into caller-owned
# buffers (or on scalars for n = 2): one update makes a handful of allocations instead of
# about forty.  Results are bitwise those of the plain helpers above.


@njit(cache=True, nogil=True, inline="always")
def _dot_row(A, i, x, xo):
    """Σ_j A[i, j] x[xo + j], accumulated from 0.0 like :func:`mv`."""
    acc = 0.0
    for j in range(A.shape[1]):
        acc += A[i, j] * x[xo + j]
    return acc


@njit(cache=True, nogil=True, inline="always")
def _inv2(a00, a01, a10, a11):
    """:func:`inverse_small` of a 2 x 2 matrix on scalars (the same operations, in order)."""
    i00, i01, i10, i11 = 1.0, 0.0, 0.0, 1.0
    scale = 0.0
    scale = max(scale, abs(a00))
    scale = max(scale, abs(a01))
    scale = max(scale, abs(a10))
    scale = max(scale, abs(a11))
    if not (scale > 0.0 and np.isfinite(scale)):
        return i00, i01, i10, i11, False
    # column 0
    if abs(a10) > abs(a00):
        if abs(a10) <= 1e-13 * scale:
            return i00, i01, i10, i11, False
        a00, a10 = a10, a00
        a01, a11 = a11, a01
        i00, i10 = i10, i00
        i01, i11 = i11, i01
    elif abs(a00) <= 1e-13 * scale:
        return i00, i01, i10, i11, False
    d = 1.0 / a00
    a00 *= d
    i00 *= d
    a01 *= d
    i01 *= d
    f = a10
    if f != 0.0:
        a10 -= f * a00
        i10 -= f * i00
        a11 -= f * a01
        i11 -= f * i01
    # column 1
    if abs(a11) <= 1e-13 * scale:
        return i00, i01, i10, i11, False
    d = 1.0 / a11
    a10 *= d
    i10 *= d
    a11 *= d
    i11 *= d
    f = a01
    if f != 0.0:
        a00 -= f * a10
        i00 -= f * i10
        a01 -= f * a11
        i01 -= f * i11
    return i00, i01, i10, i11, True


@njit(cache=True, nogil=True, inline="always")
def _joint_block_into(q, ad, out, o):
    """M11(q) row-major into out[o : o + n²]: :func:`kn.joint_block` of the fast form.

    Same sum over the coefficient blocks in the same order; the blocks that are entirely
    zero (``nz_blk``) are skipped, which leaves every partial sum bitwise unchanged (they
    add ±0 to sums that start at +0).  The angle weights are made on the fly.
    """
    n, N = ad.n, ad.N
    C = ad.coef
    ang = ad.ang
    nz_blk = ad.nz_blk
    na = ang.shape[0]
    nb = 1 + 2 * na
    nk = C.shape[0] // nb
    for ij in range(n * n):
        out[o + ij] = 0.0
    for b in range(nb):
        fb = 1.0
        if b > 0:
            a = (b - 1) // 2
            sa = 0.0
            for m in range(n):
                sa += ang[a, m] * q[m]
            fb = np.cos(sa) if b % 2 == 1 else np.sin(sa)
        for k in range(nk):
            r = b * nk + k
            if nz_blk[r] == nz_blk[r + 1]:
                continue
            w = fb if k == 0 else fb * q[n + k - 1]
            for i in range(n):
                for j in range(n):
                    out[o + i * n + j] += w * C[r, i * N + j]


@njit(cache=True, nogil=True, inline="always")
def _gain_into(mode, C, ad, q, out, o):
    """B of :func:`input_gain` row-major into out[o : o + n²]; returns ok."""
    n = C.shape[0]
    ok = True
    if mode == GAIN_IO:
        M = kn.mass_matrix(q, ad)
        N = M.shape[0]
        # kn.cholesky_solve's factor (made once: it is the same for every column)
        L = kn.pack_lower(M)
        if kn.chol_factor_packed(N, L) == 0.0:
            return False
        Hc = np.empty((N, n))  # first n columns of H = M⁻¹
        y = np.empty(N)
        for c in range(n):
            for i in range(N):
                y[i] = 1.0 if i == c else 0.0
            kn.chol_solve_factored(N, L, y)
            for i in range(N):
                Hc[i, c] = y[i]
        for i in range(n):
            for j in range(n):
                acc = Hc[i, j]
                for k in range(N - n):
                    acc += C[i, k] * Hc[n + k, j]
                out[o + i * n + j] = acc
    elif n == 2:
        if ad.fast:
            _joint_block_into(q, ad, out, o)
            m00, m01, m10, m11 = out[o], out[o + 1], out[o + 2], out[o + 3]
        else:
            Mb = kn.joint_block(q, ad)
            m00, m01, m10, m11 = Mb[0, 0], Mb[0, 1], Mb[1, 0], Mb[1, 1]
        b00, b01, b10, b11, ok = _inv2(m00, m01, m10, m11)
        out[o], out[o + 1], out[o + 2], out[o + 3] = b00, b01, b10, b11
    else:
        B, ok = inverse_small(kn.joint_block(q, ad))
        for i in range(n):
            for j in range(n):
                out[o + i * n + j] = B[i, j]
    if ok:
        for ij in range(n * n):
            if not np.isfinite(out[o + ij]):
                return False
    return ok


@njit(cache=True, nogil=True, inline="always")
def _clip(ue, ui, lim):
    """One component of :func:`saturate`: (u_ex, u)."""
    tot = ue + ui
    if tot > lim:
        tot = lim
        ue = lim - ui
    elif tot < -lim:
        tot = -lim
        ue = -lim - ui
    return ue, tot


@njit(cache=True, nogil=True, inline="always")
def _rbf_into(w, Z, din, centers, levels, inv_b2, TH):
    """ϑ_p = exp(−‖z − c_p‖²/b²) (eq. 20) into w[TH : TH + P], with the scaled input z in
    w[Z : Z + din].

    When the centres are the grid of ``levels`` (din, L) in lexicographic order (the
    last component varies fastest; :func:`flexarm.control.rbf.grid_levels`), the
    Gaussian factorises: ϑ_p = Π_k exp(−(z_k − c_pk)²/b²), so din·L exponentials and
    the products replace P exponentials (the paper's 3⁴ grid: 12 instead of 81).  It
    equals the direct form to round-off (a few units in the last place: the exponential
    of a sum against the product of the exponentials).  The factors are kept after ϑ
    in ``w``, and their partial products (P more) after them.
    """
    P = centers.shape[0]
    L = levels.shape[1]
    if levels.shape[0] == din and L > 0:
        EF = TH + P  # factor e_kl at EF + k L + l
        for k in range(din):
            for l in range(L):
                dz = w[Z + k] - levels[k, l]
                w[EF + k * L + l] = np.exp(-(dz * dz) * inv_b2)
        # ϑ as the prefix products over k: after step k, L^(k+1) entries
        # Π_{k'<=k} e_k'(i_k'), index (i_0 .. i_k) lexicographic, each step reading the
        # previous one's and writing the other of two areas (ϑ's and the one after the
        # factors), so that the last step writes ϑ
        SC = EF + din * L
        dst = TH if (din - 1) % 2 == 0 else SC
        for l in range(L):
            w[dst + l] = w[EF + l]
        size = L
        for k in range(1, din):
            src = dst
            dst = SC if src == TH else TH
            for a in range(size):
                v = w[src + a]
                for l in range(L):
                    w[dst + a * L + l] = v * w[EF + k * L + l]
            size *= L
    else:
        for p in range(P):
            acc = 0.0
            for k in range(din):
                dz = w[Z + k] - centers[p, k]
                acc += dz * dz
            w[TH + p] = np.exp(-acc * inv_b2)


@njit(cache=True, nogil=True)
def update_into(cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag):
    """One sample of the law into the caller's arrays; returns the status.

    ``u``, ``u_ex``, ``u_in`` (n,), ``s_new`` (the state's size, not ``s``) and ``diag``
    (5n + n²) are overwritten: diag = [u_ex | u_in | ω̂ᵀϑ | D̂ | column norms of ω̂ |
    B (row-major)].  status: :mod:`flexarm.status` OK, SINGULAR_B (then u, u_ex and diag
    are zero and s_new is unspecified) or TORQUE_NONFINITE.

    The arithmetic is that of the vector form (in comments), written out element by
    element into one small work buffer.
    """
    n = cd.n
    P = cd.centers.shape[0]
    # the law's arrays as locals, read once (each attribute read of a record costs a
    # reference-count pair in compiled code)
    C, k1, k2, kd2 = cd.C, cd.k1, cd.k2, cd.kd2
    kdel, kdeld = cd.k_delta, cd.k_delta_dot
    centers, scale = cd.centers, cd.nn_scale
    for i in range(diag.shape[0]):
        diag[i] = 0.0
    # the state blocks this configuration does not advance are carried over
    zo = n + P * n
    if not cd.use_nn:
        for i in range(zo):
            s_new[i] = s[i]
    if not cd.use_dob:
        for i in range(zo, zo + n):
            s_new[i] = s[i]
    # work: y | ẏ | e1 | e2 | ẋ2d | v | k_d2 e2 | scratch (ẏ − ẏ_r, g, forcing + ẑ) |
    # z or the forcing (2n) | g (n) | ϑ (P) | the grid's factors (2n L) | the grid's
    # partial products (P)
    nlev = cd.grid_levels.shape[0] * cd.grid_levels.shape[1]
    w = np.empty(11 * n + 2 * P + nlev)
    Y, YD, E1, E2, XD, V, KE, T, Z, G = (
        0,
        n,
        2 * n,
        3 * n,
        4 * n,
        5 * n,
        6 * n,
        7 * n,
        8 * n,
        10 * n,
    )
    TH = 11 * n
    EST, DH, NRM, B = 2 * n, 3 * n, 4 * n, 5 * n  # in diag
    for i in range(n):
        # u_in = k_δ δ + k_δ̇ δ̇ ; y = θ + Cδ ; ẏ = θ̇ + Cδ̇
        u_in[i] = _dot_row(kdel, i, q, n) + _dot_row(kdeld, i, qd, n)
        w[Y + i] = q[i] + _dot_row(C, i, q, n)
        w[YD + i] = qd[i] + _dot_row(C, i, qd, n)
    for i in range(n):
        w[E1 + i] = w[Y + i] - yr[i]
        w[T + i] = w[YD + i] - ydr[i]
    for i in range(n):
        x2d = -_dot_row(k1, i, w, E1) + ydr[i]  # x2d = −k1 e1 + ẏ_r
        w[E2 + i] = w[YD + i] - x2d
        w[XD + i] = -_dot_row(k1, i, w, T) + yddr[i]  # ẋ2d = −k1(ẏ − ẏ_r) + ÿ_r
    ok = _gain_into(cd.input_gain, C, ad, q, diag, B)
    if not ok:
        return _singular(u, u_ex, diag)
    for i in range(n):  # v = −k2 e2 − e1 + ẋ2d
        w[V + i] = -_dot_row(k2, i, w, E2) - w[E1 + i] + w[XD + i]
    if cd.use_nn:
        for i in range(n):
            w[Z + i] = w[Y + i] if cd.nn_input == NNIN_Y else w[E1 + i]
            w[Z + n + i] = w[YD + i] if cd.nn_input == NNIN_Y else w[E2 + i]
            zn = w[YD + i] - s[i]  # ẏ − x̂2
            w[G + i] = w[E2 + i] + cd.gamma_z * zn  # g = e2 + γ_z zn (eq. 28)
        din = centers.shape[1]
        for k in range(din):  # scale ⊙ z, once for all centres
            w[Z + k] = scale[k] * w[Z + k]
        # ϑ = rbf(z) (eq. 20), then one pass over the centres: the estimate ω̂ᵀϑ, the column
        # norms of ω̂ and the weight update (28) (or its exact rule), with
        # ω̂ = s[n : n + P n] row-major (P, n).  Each sum is accumulated over p in order.
        for j in range(n):
            diag[EST + j] = 0.0
            diag[NRM + j] = 0.0
        inv_b2 = cd.inv_b2
        if cd.adapt == ADAPT_EULER:
            ca, cb, cc = 1.0, cd.Ts * cd.gamma, cd.xi  # wo + tg (ϑ g − ξ wo)
            rule = 0
        elif cd.gamma * cd.xi > 0.0:
            aw = np.exp(-cd.gamma * cd.xi * cd.Ts)
            ca, cb, cc = aw, (1.0 - aw) / cd.xi, 0.0  # aw wo + cw ϑ g
            rule = 1
        else:
            ca, cb, cc = 1.0, cd.Ts * cd.gamma, 0.0  # wo + tg ϑ g
            rule = 2
        _rbf_into(w, Z, din, centers, cd.grid_levels, inv_b2, TH)
        if n == 2:  # the sums in registers (through diag they are a store-load chain)
            g0, g1 = w[G], w[G + 1]
            e0 = 0.0
            e1 = 0.0
            r0 = 0.0
            r1 = 0.0
            for p in range(P):
                th = w[TH + p]
                wo0 = s[n + 2 * p]
                wo1 = s[n + 2 * p + 1]
                e0 += wo0 * th
                e1 += wo1 * th
                r0 += wo0 * wo0
                r1 += wo1 * wo1
                if rule == 0:
                    s_new[n + 2 * p] = wo0 + cb * (th * g0 - cc * wo0)
                    s_new[n + 2 * p + 1] = wo1 + cb * (th * g1 - cc * wo1)
                elif rule == 1:
                    s_new[n + 2 * p] = ca * wo0 + cb * (th * g0)
                    s_new[n + 2 * p + 1] = ca * wo1 + cb * (th * g1)
                else:
                    s_new[n + 2 * p] = wo0 + cb * (th * g0)
                    s_new[n + 2 * p + 1] = wo1 + cb * (th * g1)
            diag[EST] += e0
            diag[EST + 1] += e1
            diag[NRM] += r0
            diag[NRM + 1] += r1
        else:
            for p in range(P):
                th = w[TH + p]
                for j in range(n):
                    wo = s[n + p * n + j]
                    diag[EST + j] += wo * th
                    diag[NRM + j] += wo * wo
                    if rule == 0:
                        s_new[n + p * n + j] = wo + cb * (th * w[G + j] - cc * wo)
                    elif rule == 1:
                        s_new[n + p * n + j] = ca * wo + cb * (th * w[G + j])
                    else:
                        s_new[n + p * n + j] = wo + cb * (th * w[G + j])
        for j in range(n):
            diag[NRM + j] = np.sqrt(diag[NRM + j])
        for i in range(n):
            w[V + i] = w[V + i] - diag[EST + i]
    if cd.use_dob:
        zo = n + P * n
        for i in range(n):  # D̂ = ẑ + k_d2 e2
            w[KE + i] = _dot_row(kd2, i, w, E2)
            diag[DH + i] = s[zo + i] + w[KE + i]
        for i in range(n):
            w[V + i] = w[V + i] - diag[DH + i]
    if cd.use_model:
        r = kn.generalized_rhs(q, qd, np.zeros(n), ad)
        qdd0, _okm = kn.cholesky_solve(kn.mass_matrix(q, ad), r)
        for i in range(n):
            diag[EST + i] = qdd0[i] + _dot_row(C, i, qdd0, n)
        for i in range(n):
            w[V + i] = w[V + i] - diag[EST + i]
    # u_ex = B⁻¹ v, then clipped (the estimators see the torque actually applied)
    if n == 2:
        m00, m01, m10, m11, oks = _inv2(diag[B], diag[B + 1], diag[B + 2], diag[B + 3])
        u_ex[0] = 0.0 + m00 * w[V] + m01 * w[V + 1]
        u_ex[1] = 0.0 + m10 * w[V] + m11 * w[V + 1]
    else:
        Bm = diag[B:].copy().reshape((n, n))
        Binv, oks = inverse_small(Bm)
        for i in range(n):
            u_ex[i] = _dot_row(Binv, i, w, V)
    if not oks:
        return _singular(u, u_ex, diag)
    for i in range(n):
        u_ex[i], _t = _clip(u_ex[i], u_in[i], cd.torque_limit)
    for i in range(n):  # bu = B u_ex, kept in u (overwritten at the end)
        acc = 0.0
        for j in range(n):
            acc += diag[B + i * n + j] * u_ex[j]
        u[i] = acc
    # adaptive laws (25), (28), (41)
    if cd.use_nn:  # x̂2 of the serial-parallel model (25)
        for j in range(n):
            zn = w[YD + j] - s[j]  # ẏ − x̂2
            if cd.adapt == ADAPT_EULER:
                s_new[j] = s[j] + cd.Ts * (diag[EST + j] + u[j] + cd.beta * zn)
            else:
                a = np.exp(-cd.beta * cd.Ts)
                s_new[j] = a * s[j] + (1.0 - a) / cd.beta * (
                    diag[EST + j] + u[j] + cd.beta * w[YD + j]
                )
    if cd.use_dob:
        zo = n + P * n
        for i in range(n):  # forcing = B u_ex + k_d2 e2 − ẋ2d, kept in the scratch Z
            w[Z + i] = u[i] + w[KE + i] - w[XD + i]
        if cd.adapt == ADAPT_EULER:  # ẑ ← ẑ − Ts k_d2 (forcing + ẑ)
            for i in range(n):
                w[T + i] = w[Z + i] + s[zo + i]
            for i in range(n):
                s_new[zo + i] = s[zo + i] - cd.Ts * _dot_row(kd2, i, w, T)
        else:  # ẑ ← Φ ẑ − forcing + Φ forcing
            for i in range(n):
                s_new[zo + i] = (
                    _dot_row(cd.dob_phi, i, s, zo) - w[Z + i] + _dot_row(cd.dob_phi, i, w, Z)
                )
    finite = True
    for i in range(n):
        u_ex[i], u[i] = _clip(u_ex[i], u_in[i], cd.torque_limit)
        finite = finite and np.isfinite(u[i])
        diag[i] = u_ex[i]
        diag[n + i] = u_in[i]
    return st.OK if finite else st.TORQUE_NONFINITE


@njit(cache=True, nogil=True, inline="always")
def _singular(u, u_ex, diag):
    for i in range(u.shape[0]):
        u[i] = 0.0
        u_ex[i] = 0.0
    for i in range(diag.shape[0]):
        diag[i] = 0.0
    return st.SINGULAR_B


@njit(cache=True, nogil=True)
def update(cd, ad, q, qd, yr, ydr, yddr, s):
    """One sample of the law (the pure form of :func:`update_into`).

    Returns (u, u_ex, u_in, new_state, diag, status); with SINGULAR_B the new state is s.
    """
    n = cd.n
    u = np.empty(n)
    u_ex = np.empty(n)
    u_in = np.empty(n)
    s_new = s.copy()
    diag = np.zeros(5 * n + n * n)
    status = update_into(cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag)
    if status == st.SINGULAR_B:
        s_new[:] = s
    return u, u_ex, u_in, s_new, diag, status


@njit(cache=True, nogil=True)
def truth_into(cd, qdd, u_ex, diag, out):
    """The lumped unknown the NN / observer estimates, ÿ − B u_ex, from the plant's q̈,
    into ``out`` (n,)."""
    n = cd.n
    for i in range(n):  # ÿ = q̈[:n] + C q̈[n:], minus (B u_ex) with B row-major in diag
        ydd = qdd[i] + _dot_row(cd.C, i, qdd, n)
        acc = 0.0
        for j in range(n):
            acc += diag[5 * n + i * n + j] * u_ex[j]
        out[i] = ydd - acc


@njit(cache=True, nogil=True)
def truth(cd, qdd, u_ex, diag):
    """:func:`truth_into` as a new array."""
    out = np.empty(cd.n)
    truth_into(cd, qdd, u_ex, diag, out)
    return out


register_law(
    BacksteppingData,
    init=init_state,
    update=update,
    truth=truth,
    update_into=update_into,
    truth_into=truth_into,
)
