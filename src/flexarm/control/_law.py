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
from .rbf import rbf_eval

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


@njit(cache=True, nogil=True)
def update(cd, ad, q, qd, yr, ydr, yddr, s):
    """One sample of the law.  Returns (u, u_ex, u_in, new_state, diag, status).

    status: :mod:`flexarm.status` OK, SINGULAR_B or TORQUE_NONFINITE.
    diag = [u_ex | u_in | ω̂ᵀϑ | D̂ | column norms of ω̂ | B (row-major)].
    """
    n = cd.n
    P = cd.centers.shape[0]
    diag = np.zeros(5 * n + n * n)
    s_new = s.copy()
    u_in = internal_torque(cd.k_delta, cd.k_delta_dot, q, qd, n)
    y, yd = outputs(cd.C, q, qd, n)
    status = st.OK
    e1 = y - yr
    x2d = -mv(cd.k1, e1) + ydr
    e2 = yd - x2d
    x2d_dot = -mv(cd.k1, yd - ydr) + yddr
    B, ok = input_gain(cd.input_gain, cd.C, ad, q)
    if not ok:
        return np.zeros(n), np.zeros(n), u_in, s_new, diag, st.SINGULAR_B
    vv = -mv(cd.k2, e2) - e1 + x2d_dot
    est = np.zeros(n)
    th = np.empty(0)
    if cd.use_nn:
        z = np.empty(2 * n)
        for i in range(n):
            z[i] = y[i] if cd.nn_input == NNIN_Y else e1[i]
            z[n + i] = yd[i] if cd.nn_input == NNIN_Y else e2[i]
        th = rbf_eval(z, cd.nn_scale, cd.centers, cd.inv_b2)
        # est = ω̂ᵀϑ, ω̂ = s[n : n + P n] as a row-major (P, n) matrix
        for j in range(n):
            acc = 0.0
            for p in range(P):
                acc += s[n + p * n + j] * th[p]
            est[j] = acc
        vv = vv - est
    dhat = np.zeros(n)
    if cd.use_dob:
        zh = s[n + P * n :]
        dhat = zh + mv(cd.kd2, e2)
        vv = vv - dhat
    if cd.use_model:
        r = kn.generalized_rhs(q, qd, np.zeros(n), ad)
        qdd0, _okm = kn.cholesky_solve(kn.mass_matrix(q, ad), r)
        est = qdd0[:n] + mv(cd.C, qdd0, n)
        vv = vv - est
    Binv, oks = inverse_small(B.copy())
    u_ex = mv(Binv, vv)
    if not oks:
        return np.zeros(n), np.zeros(n), u_in, s_new, diag, st.SINGULAR_B
    u_ex, _u = saturate(u_ex, u_in, cd.torque_limit)
    bu = mv(B, u_ex)  # the estimators see the torque actually applied
    # adaptive laws (25), (28), (41)
    if cd.use_nn:
        x2h = s[:n]
        zn = yd - x2h
        g = e2 + cd.gamma_z * zn
        # one pass over ω̂ (element by element, the same operations as the matrix form)
        if cd.adapt == ADAPT_EULER:
            x2h_new = x2h + cd.Ts * (est + bu + cd.beta * zn)
            tg = cd.Ts * cd.gamma
            for p in range(P):
                for j in range(n):
                    w = s[n + p * n + j]
                    s_new[n + p * n + j] = w + tg * (th[p] * g[j] - cd.xi * w)
        else:
            a = np.exp(-cd.beta * cd.Ts)
            x2h_new = a * x2h + (1.0 - a) / cd.beta * (est + bu + cd.beta * yd)
            gx = cd.gamma * cd.xi
            if gx > 0.0:
                aw = np.exp(-gx * cd.Ts)
                cw = (1.0 - aw) / cd.xi
                for p in range(P):
                    for j in range(n):
                        w = s[n + p * n + j]
                        s_new[n + p * n + j] = aw * w + cw * (th[p] * g[j])
            else:
                tg = cd.Ts * cd.gamma
                for p in range(P):
                    for j in range(n):
                        s_new[n + p * n + j] = s[n + p * n + j] + tg * (th[p] * g[j])
        s_new[:n] = x2h_new
        for j in range(n):
            acc = 0.0
            for p in range(P):
                w = s[n + p * n + j]
                acc += w * w
            diag[4 * n + j] = np.sqrt(acc)
    if cd.use_dob:
        zh = s[n + P * n :]
        forcing = bu + mv(cd.kd2, e2) - x2d_dot
        if cd.adapt == ADAPT_EULER:
            zh_new = zh - cd.Ts * mv(cd.kd2, forcing + zh)
        else:
            zh_new = mv(cd.dob_phi, zh) - forcing + mv(cd.dob_phi, forcing)
        s_new[n + P * n :] = zh_new
    diag[2 * n : 3 * n] = est
    diag[3 * n : 4 * n] = dhat
    diag[5 * n :] = B.reshape(n * n)
    u_ex, u = saturate(u_ex, u_in, cd.torque_limit)
    if not np.all(np.isfinite(u)):
        status = st.TORQUE_NONFINITE
    diag[:n] = u_ex
    diag[n : 2 * n] = u_in
    return u, u_ex, u_in, s_new, diag, status


@njit(cache=True, nogil=True)
def truth(cd, qdd, u_ex, diag):
    """The lumped unknown the NN / observer estimates, ÿ − B u_ex, from the plant's q̈."""
    n = cd.n
    ydd = qdd[:n] + mv(cd.C, qdd, n)
    Bm = diag[5 * n :].copy().reshape((n, n))
    return ydd - mv(Bm, u_ex)


register_law(BacksteppingData, init=init_state, update=update, truth=truth)
