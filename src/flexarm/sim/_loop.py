"""The one compiled time loop: zero-order hold at Ts, fixed-step RK4 inside each sample.

Timing semantics: t_k = k·Ts from the integer k; the measurement at t_k is taken before
u_k is computed; u_k is held on [t_k, t_{k+1}); the plant is integrated by ``nsub``
RK4 steps of h = Ts/nsub that land exactly on t_{k+1}; there are K + 1 controller
updates for K = T/Ts (the last, at t = T, is logged but never applied).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..control import _law
from ..control.reference import ref_eval
from ..model import _kernels as kn
from .disturbance import dist_eval

OK = 0
ST_MASS = 1  # mass matrix not positive definite
ST_NONFINITE = 2
ST_LARGE = 3
ST_SINGULAR_B = 4
ST_TORQUE = 5


@njit(cache=True, nogil=True, inline="always")
def _rhs(ad, dd, x, t, u_hold, kdel, kdeld, cont):
    """ẋ = [q̇; q̈] with the held torque, the disturbance and (optionally) continuous u_in."""
    N = ad.N
    n = ad.n
    q = x[:N]
    qd = x[N:]
    fd = dd.offset + dd.amplitude * np.sin(dd.omega * t + dd.phase)  # dist_eval, inline
    tau = np.empty(n)
    for i in range(n):
        tau[i] = u_hold[i] + dd.mask[i] * fd
    if cont:
        for i in range(n):
            acc = 0.0
            for j in range(N - n):
                acc += kdel[i, j] * q[n + j] + kdeld[i, j] * qd[n + j]
            tau[i] += acc
    if ad.fast and ad.gravity == 0.0:
        qdd, ok = kn.forward_dynamics_fast(
            q, qd, tau, n, ad.ang, ad.coef, ad.nz_ij, ad.nz_v, ad.nz_blk, ad.K, ad.D
        )
    else:
        qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
    out = np.empty(2 * N)
    out[:N] = qd
    out[N:] = qdd
    return out, ok


@njit(cache=True, nogil=True)
def rk4_rest(ad, dd, x, t, h, u_hold, kdel, kdeld, cont, k1, ok1):
    """One classical RK4 step of length h from (t, x), given its first stage k1 = f(t, x)."""
    m = x.shape[0]
    xs = np.empty(m)
    acc = k1.copy()
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k1[i]
    k2, ok2 = _rhs(ad, dd, xs, t + 0.5 * h, u_hold, kdel, kdeld, cont)
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k2[i]
        acc[i] += 2.0 * k2[i]
    k3, ok3 = _rhs(ad, dd, xs, t + 0.5 * h, u_hold, kdel, kdeld, cont)
    for i in range(m):
        xs[i] = x[i] + h * k3[i]
        acc[i] += 2.0 * k3[i]
    k4, ok4 = _rhs(ad, dd, xs, t + h, u_hold, kdel, kdeld, cont)
    for i in range(m):
        xs[i] = x[i] + (h / 6.0) * (acc[i] + k4[i])
    return xs, ok1 and ok2 and ok3 and ok4


@njit(cache=True, nogil=True)
def rk4_step(ad, dd, x, t, h, u_hold, kdel, kdeld, cont):
    """One classical RK4 step of length h from (t, x) under the held torque."""
    k1, ok1 = _rhs(ad, dd, x, t, u_hold, kdel, kdeld, cont)
    return rk4_rest(ad, dd, x, t, h, u_hold, kdel, kdeld, cont, k1, ok1)


@njit(cache=True, nogil=True)
def check_state(x, max_state):
    """(status, component) of a state: non-finite or beyond max_state."""
    worst = -1
    big = 0.0
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return ST_NONFINITE, i
        a = abs(x[i])
        if a > big:
            big = a
            worst = i
    if big > max_state:
        return ST_LARGE, worst
    return OK, -1


@njit(cache=True, nogil=True)
def advance(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state):
    """Integrate one sample interval; returns (x_end, status, component, steps_done, x_last_ok)."""
    k1, ok1 = _rhs(ad, dd, x, t0, u_hold, kdel, kdeld, cont)
    return advance_k1(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state, k1, ok1)


@njit(cache=True, nogil=True)
def advance_k1(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state, k1, ok1):
    """:func:`advance` given the first RK4 stage f(t0, x) (reused from the diagnostics)."""
    xc = x.copy()
    for s in range(nsub):
        if s == 0:
            xn, ok = rk4_rest(ad, dd, xc, t0, h, u_hold, kdel, kdeld, cont, k1, ok1)
        else:
            xn, ok = rk4_step(ad, dd, xc, t0 + s * h, h, u_hold, kdel, kdeld, cont)
        if not ok:
            return xc, ST_MASS, -1, s, xc
        st, comp = check_state(xn, max_state)
        if st != OK:
            return xn, st, comp, s, xc
        xc = xn
    return xc, OK, -1, nsub, xc


@njit(cache=True, nogil=True)
def run_builtin(ad, cd, rd, dd, x0, K, nsub, max_state):
    """Closed loop with a built-in controller; all outputs preallocated for K + 1 samples."""
    N = ad.N
    n = ad.n
    Ts = cd.Ts
    h = Ts / nsub
    X = np.zeros((K + 1, 2 * N))
    U = np.zeros((K + 1, n))
    YR = np.zeros((K + 1, n))
    YRD = np.zeros((K + 1, n))
    FD = np.zeros((K + 1, n))
    TRUE = np.zeros((K + 1, n))
    DIAG = np.zeros((K + 1, 5 * n + n * n))
    x = x0.copy()
    s = _law.init_state(cd, x[:N], x[N:])
    status = OK
    comp = -1
    k_last = K
    t_fail = np.nan
    x_fail = x0.copy()
    for k in range(K + 1):
        t = k * Ts
        q = x[:N].copy()
        qd = x[N:].copy()
        yr, ydr, yddr = ref_eval(rd, t)
        u, u_ex, _u_in, s_new, diag, cst = _law.update(cd, ad, q, qd, yr, ydr, yddr, s)
        X[k] = x
        YR[k] = yr
        YRD[k] = ydr
        fd = dist_eval(dd, t)
        FD[k] = fd
        if cst != 0:
            status = ST_SINGULAR_B if cst == 1 else ST_TORQUE
            k_last = k
            t_fail = t
            x_fail = x.copy()
            break
        U[k] = u
        DIAG[k] = diag
        if cd.uin_continuous:
            u_hold = u_ex
        else:
            u_hold = u
        # first RK4 stage f(t_k, x_k): q̈ under the applied torque, reused below
        k1, ok1 = _rhs(ad, dd, x, t, u_hold, cd.k_delta, cd.k_delta_dot, cd.uin_continuous)
        # the true lumped unknown the NN / observer estimates: ÿ − B u_ex at t_k
        if cd.kind == _law.KIND_BACKSTEPPING and ok1:
            ydd = k1[N : N + n] + _law.mv(cd.C, k1, N + n)
            Bm = diag[5 * n :].copy().reshape((n, n))
            TRUE[k] = ydd - _law.mv(Bm, u_ex)
        if k == K:
            break
        xn, st, c, steps, x_ok = advance_k1(
            ad,
            dd,
            x,
            t,
            h,
            nsub,
            u_hold,
            cd.k_delta,
            cd.k_delta_dot,
            cd.uin_continuous,
            max_state,
            k1,
            ok1,
        )
        if st != OK:
            status = st
            comp = c
            k_last = k
            t_fail = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
            x_fail = x_ok
            break
        x = xn
        s = s_new
    if status == OK:
        x_fail = x.copy()  # the last (finite) state of a run that did not fail
    return X, U, YR, YRD, FD, TRUE, DIAG, status, comp, k_last, t_fail, x_fail


@njit(cache=True, nogil=True)
def one_sample(ad, cd, rd, dd, x, s, t, nsub, max_state):
    """The sampled closed-loop map (x_k, s_k) -> (x_k+1, s_k+1); status as in run_builtin."""
    N = ad.N
    q = x[:N].copy()
    qd = x[N:].copy()
    yr, ydr, yddr = ref_eval(rd, t)
    u, u_ex, _u_in, s_new, _diag, cst = _law.update(cd, ad, q, qd, yr, ydr, yddr, s)
    if cst != 0:
        return x.copy(), s.copy(), ST_SINGULAR_B
    u_hold = u_ex if cd.uin_continuous else u
    xn, st, _c, _steps, _x_ok = advance(
        ad,
        dd,
        x,
        t,
        cd.Ts / nsub,
        nsub,
        u_hold,
        cd.k_delta,
        cd.k_delta_dot,
        cd.uin_continuous,
        max_state,
    )
    return xn, s_new, st


@njit(cache=True, nogil=True)
def closed_loop_field(ad, cd, rd, dd, x, s, t):
    """Continuous-time closed-loop vector field [ẋ; ṡ] (controller laws un-discretised).

    Valid for the forward-Euler rule, where s_k+1 = s_k + Ts ṡ exactly.
    """
    N = ad.N
    q = x[:N].copy()
    qd = x[N:].copy()
    yr, ydr, yddr = ref_eval(rd, t)
    u, _u_ex, _u_in, s_new, _diag, cst = _law.update(cd, ad, q, qd, yr, ydr, yddr, s)
    out = np.empty(2 * N + s.shape[0])
    tau = u + dist_eval(dd, t)
    qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
    out[:N] = qd
    out[N : 2 * N] = qdd
    out[2 * N :] = (s_new - s) / cd.Ts
    return out, ok and cst == 0
