"""The one compiled time loop: zero-order hold at Ts, fixed-step RK4 inside each sample.

Timing semantics: t_k = k·Ts from the integer k; the measurement at t_k is taken before
u_k is computed; u_k is held on [t_k, t_{k+1}); the plant is integrated by ``nsub``
RK4 steps of h = Ts/nsub that land exactly on t_{k+1}; a run of T = K·Ts makes K + 1
controller updates (the last, at t = T, is logged but never applied).

The loop is generic over the control law: :func:`flexarm.control._registry.law_update`
is resolved at compile time from the type of the law's data ``cd`` (one specialisation per
law).  Status codes are those of :mod:`flexarm.status`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import status as st
from ..control._registry import is_cacheable, law_init, law_truth, law_update
from ..control.reference import ref_eval, ref_eval_into
from ..model import _kernels as kn
from .disturbance import dist_eval

OK = st.OK


@njit(cache=True, nogil=True, inline="always")
def _rhs(ad, dd, x, t, u_hold, kdel, kdeld, cont):
    """ẋ = [q̇; q̈] with the held torque, the disturbance and (optionally) continuous u_in."""
    N = ad.N
    n = ad.n
    q = x[:N]
    qd = x[N:]
    fd = dd.offset + dd.amplitude * np.sin(dd.omega * t + dd.phase)  # dist_eval, inline
    out = np.empty(2 * N)
    fast = ad.fast and ad.gravity == 0.0
    # one allocation for the torque and the kernel's workspace (disjoint slices)
    buf = np.empty(n + (kn.fd_workspace_size(N, ad.ang.shape[0]) if fast else 0))
    tau = buf[:n]
    for i in range(n):
        tau[i] = u_hold[i] + dd.mask[i] * fd
    if cont:
        for i in range(n):
            acc = 0.0
            for j in range(N - n):
                acc += kdel[i, j] * q[n + j] + kdeld[i, j] * qd[n + j]
            tau[i] += acc
    if fast:  # allocation-free kernel, q̈ written into out[N:]
        ok = kn.forward_dynamics_fast_ws(
            q, qd, tau, n, ad.ang, ad.lp_r, ad.lp_c, ad.K, ad.D, buf[n:], out[N:]
        )
    else:
        qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
        out[N:] = qdd
    out[:N] = qd
    return out, ok


@njit(cache=True, nogil=True)
def _stage_status(xs):
    """Why a stage's forward dynamics failed: its state overflowed, or M is not PD there."""
    for i in range(xs.shape[0]):
        if not np.isfinite(xs[i]):
            return st.STAGE_NONFINITE
    return st.MASS_NOT_PD


@njit(cache=True, nogil=True)
def rk4_rest(ad, dd, x, t, h, u_hold, kdel, kdeld, cont, k1, ok1):
    """One classical RK4 step of length h from (t, x), given its first stage k1 = f(t, x).

    Returns (x_next, status): OK, or the status of the first failing stage.
    """
    m = x.shape[0]
    if not ok1:
        return x.copy(), _stage_status(x)
    xs = np.empty(m)
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k1[i]
    k2, ok2 = _rhs(ad, dd, xs, t + 0.5 * h, u_hold, kdel, kdeld, cont)
    if not ok2:
        return xs, _stage_status(xs)
    # the stage sum k1 + 2 k2 + 2 k3 is accumulated in k2's array (ours: _rhs returns a
    # new one), in the same order as in a separate buffer
    acc = k2
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k2[i]
        acc[i] = k1[i] + 2.0 * k2[i]
    k3, ok3 = _rhs(ad, dd, xs, t + 0.5 * h, u_hold, kdel, kdeld, cont)
    if not ok3:
        return xs, _stage_status(xs)
    for i in range(m):
        xs[i] = x[i] + h * k3[i]
        acc[i] += 2.0 * k3[i]
    k4, ok4 = _rhs(ad, dd, xs, t + h, u_hold, kdel, kdeld, cont)
    if not ok4:
        return xs, _stage_status(xs)
    for i in range(m):
        xs[i] = x[i] + (h / 6.0) * (acc[i] + k4[i])
    return xs, OK


@njit(cache=True, nogil=True)
def check_state(x, max_state):
    """(status, component) of a state: non-finite or beyond max_state."""
    worst = -1
    big = 0.0
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return st.STATE_NONFINITE, i
        a = abs(x[i])
        if a > big:
            big = a
            worst = i
    if big > max_state:
        return st.STATE_LARGE, worst
    return OK, -1


@njit(cache=True, nogil=True)
def advance(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state):
    """Integrate one sample interval; returns (x_end, status, component, steps_done, x_last_ok)."""
    k1, ok1 = _rhs(ad, dd, x, t0, u_hold, kdel, kdeld, cont)
    return advance_k1(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state, k1, ok1)


@njit(cache=True, nogil=True)
def advance_plant(ad, dd, x, t0, h, nsub, u_hold, max_state):
    """The plant alone over one hold interval [t0, t0 + nsub h] under the torque ``u_hold``.

    Same numerics as the closed loop (RK4 sub-steps of h); for environments and batch
    stepping.  Returns (x_end, status, component, steps_done, x_last_ok).
    """
    n, N = ad.n, ad.N
    z = np.zeros((n, N - n))
    return advance(ad, dd, x, t0, h, nsub, u_hold, z, z, False, max_state)


@njit(cache=True, nogil=True)
def advance_k1(ad, dd, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state, k1, ok1):
    """:func:`advance` given the first RK4 stage f(t0, x) (reused from the diagnostics)."""
    xc = x.copy()
    for s in range(nsub):
        if s == 0:
            xn, status = rk4_rest(ad, dd, xc, t0, h, u_hold, kdel, kdeld, cont, k1, ok1)
        else:
            k1s, ok1s = _rhs(ad, dd, xc, t0 + s * h, u_hold, kdel, kdeld, cont)
            xn, status = rk4_rest(ad, dd, xc, t0 + s * h, h, u_hold, kdel, kdeld, cont, k1s, ok1s)
        if status != OK:
            return xc, status, -1, s, xc
        status, comp = check_state(xn, max_state)
        if status != OK:
            return xn, status, comp, s, xc
        xc = xn
    return xc, OK, -1, nsub, xc


@njit(cache=True, nogil=True)
def _finite3(a, b, c):
    for i in range(a.shape[0]):
        if not (np.isfinite(a[i]) and np.isfinite(b[i]) and np.isfinite(c[i])):
            return False
    return True


@njit(cache=True, nogil=True)
def init_law(cd, x, N):
    """The law's state at t = 0 from the initial plant state."""
    return law_init(cd, x[:N].copy(), x[N:].copy())


@njit(cache=True, nogil=True)
def run_samples(
    ad, cd, rd, dd, x, s, k0, nk, final, nsub, max_state, X, U, YR, YRD, FD, TRUE, DIAG
):
    """Closed loop over the samples k0 .. k0 + nk − 1, logging row k of each buffer.

    Each sample: measure at t_k, update the law, log, hold u over [t_k, t_{k+1}) and
    integrate.  With ``final``, sample k0 + nk is also measured, updated and logged but not
    applied (the last row of a run).  Returns (x, s, status, component, k_last, t_fail,
    x_fail): the state after the last applied sample, the law state that goes with it, and
    the row k_last of the last logged sample.  ``step`` and ``run`` are both calls of this
    one function, so stepping and running give bitwise-identical trajectories.
    """
    N = ad.N
    Ts = cd.Ts
    h = Ts / nsub
    status = OK
    comp = -1
    k_end = k0 + nk
    k_last = k_end if final else k_end - 1
    t_fail = np.nan
    x_fail = x.copy()
    # per-sample inputs of the law, refilled in place (the law is pure: it keeps no
    # reference to them and returns new arrays)
    n = ad.n
    q = np.empty(N)
    qd = np.empty(N)
    R = np.empty((3, n))
    yr, ydr, yddr = R[0], R[1], R[2]
    for k in range(k0, k_end + 1):
        if k == k_end and not final:
            break
        t = k * Ts
        for i in range(N):
            q[i] = x[i]
            qd[i] = x[N + i]
        ref_eval_into(rd, k, t, R)
        X[k] = x
        fdv = dd.offset + dd.amplitude * np.sin(dd.omega * t + dd.phase)  # dist_eval
        for i in range(n):
            FD[k, i] = dd.mask[i] * fdv
        if not _finite3(yr, ydr, yddr):
            status = st.REFERENCE_NONFINITE
            k_last = k
            t_fail = t
            x_fail = x.copy()
            break
        YR[k] = yr
        YRD[k] = ydr
        u, u_ex, _u_in, s_new, diag, cst = law_update(cd, ad, q, qd, yr, ydr, yddr, s)
        if cst != OK:
            status = cst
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
        if TRUE.shape[1] > 0 and ok1:
            TRUE[k] = law_truth(cd, k1[N:], u_ex, diag)
        if k == k_end:
            break
        xn, stt, c, steps, x_ok = advance_k1(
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
        if stt != OK:
            status = stt
            comp = c
            k_last = k
            t_fail = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
            x_fail = x_ok
            break
        x = xn
        s = s_new
    if status == OK:
        x_fail = x.copy()  # the last (finite) state of a run that did not fail
    return x, s, status, comp, k_last, t_fail, x_fail


@njit(cache=True, nogil=True)
def one_sample(ad, cd, rd, dd, x, s, t, nsub, max_state):
    """The sampled closed-loop map (x_k, s_k) -> (x_k+1, s_k+1, status); for analysis."""
    N = ad.N
    q = x[:N].copy()
    qd = x[N:].copy()
    yr, ydr, yddr = ref_eval(rd, 0, t)
    u, u_ex, _u_in, s_new, _diag, cst = law_update(cd, ad, q, qd, yr, ydr, yddr, s)
    if cst != OK:
        return x.copy(), s.copy(), cst
    u_hold = u_ex if cd.uin_continuous else u
    xn, stt, _c, _steps, _x_ok = advance(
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
    return xn, s_new, stt


@njit(cache=True, nogil=True)
def closed_loop_field(ad, cd, rd, dd, x, s, t):
    """Continuous-time closed-loop vector field [ẋ; ṡ] (controller laws un-discretised).

    Valid for the forward-Euler rule, where s_k+1 = s_k + Ts ṡ exactly.
    """
    N = ad.N
    q = x[:N].copy()
    qd = x[N:].copy()
    yr, ydr, yddr = ref_eval(rd, 0, t)
    u, _u_ex, _u_in, s_new, _diag, cst = law_update(cd, ad, q, qd, yr, ydr, yddr, s)
    out = np.empty(2 * N + s.shape[0])
    tau = u + dist_eval(dd, t)
    qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
    out[:N] = qd
    out[N : 2 * N] = qdd
    out[2 * N :] = (s_new - s) / cd.Ts
    return out, ok and cst == OK


class _LawKernels(NamedTuple):
    run_samples: object
    init_law: object
    one_sample: object
    closed_loop_field: object


_CACHED = _LawKernels(run_samples, init_law, one_sample, closed_loop_field)
_UNCACHED = _LawKernels(*(njit(nogil=True)(f.py_func) for f in _CACHED))


def kernels_for(cd) -> _LawKernels:
    """The loop functions for a law's data: cached on disk for flexarm's own laws, an
    uncached twin for a user's law (see :func:`flexarm.control._registry.is_cacheable`)."""
    return _CACHED if is_cacheable(cd) else _UNCACHED
