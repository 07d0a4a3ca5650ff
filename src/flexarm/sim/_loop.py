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
from .._nbutil import keep as _keep
from .._nbutil import raw as _raw
from .._nbutil import uncounted as _uncounted
from ..control._registry import (
    is_cacheable,
    law_init,
    law_truth_into,
    law_update,
    law_update_into,
)
from ..control.reference import ref_eval, ref_eval_into
from ..model import _kernels as kn
from ._rk4 import rk4_stage_into, rk4_update_into
from .disturbance import dist_eval
from .effects import (
    actuate_into,
    friction_core,
    friction_dynamics,
    friction_workspace_size,
    sense_into,
)

OK = st.OK


# Reference counting (see flexarm._nbutil): the sample loop works on views without a
# reference count of buffers made once per call, and the fast arm's plant step
# (_stage_fast, _interval_fast) takes those views as plain array arguments.


@njit(cache=True, nogil=True)
def _rhs_into(ad, dd, fr, ws, tau, x, t, u_hold, kdel, kdeld, cont, out):
    """ẋ = [q̇; q̈] into ``out`` with the held torque, the disturbance and (optionally)
    continuous u_in; returns ok (M positive definite).  ``ws``: a forward-dynamics
    workspace (:func:`kn.fd_workspace`), ``tau`` (n,) scratch.  ``fr`` = (on, F_c, F_s,
    v_s, τ_s): the Karnopp joint friction (:func:`flexarm.sim.effects.friction_dynamics`)
    when ``on``."""
    N = ad.N
    n = ad.n
    fd = dd.offset + dd.amplitude * np.sin(dd.omega * t + dd.phase)  # dist_eval, inline
    mask = dd.mask
    for i in range(n):
        tau[i] = u_hold[i] + mask[i] * fd
    if cont:
        for i in range(n):
            acc = 0.0
            for j in range(N - n):
                acc += kdel[i, j] * x[n + j] + kdeld[i, j] * x[N + n + j]
            tau[i] += acc
    q = x[:N]
    qd = x[N:]
    if fr[0]:
        qdd, _f, ok = friction_dynamics(q, qd, tau, ad, fr[1], fr[2], fr[3], fr[4])
        for i in range(N):
            out[N + i] = qdd[i]
    elif ad.fast and ad.gravity == 0.0:  # allocation-free kernel, q̈ written into out[N:]
        ok = kn.forward_dynamics_fast_ws(
            q, qd, tau, n, ad.ang, ad.lp_r, ad.lp_c, ad.K, ad.D, ws, out[N:]
        )
    else:
        qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
        for i in range(N):
            out[N + i] = qdd[i]
    for i in range(N):
        out[i] = x[N + i]
    return ok


@njit(cache=True, nogil=True, inline="always")
def _workspace(ad):
    """Scratch of one loop: the kernel workspace, τ, and seven state-sized rows
    (k1, k2, k3, k4, the stage state, the stage sum, the next state)."""
    N = ad.N
    nw = kn.fd_workspace_size(N, ad.ang.shape[0]) + friction_workspace_size(N, ad.n)
    return np.empty(nw), np.empty(ad.n), np.empty((7, 2 * N))


@njit(cache=True, nogil=True, inline="always")
def _no_friction(ad):
    """The ``fr`` argument of :func:`_rhs_into` without friction."""
    z = np.zeros(ad.n)
    return (False, z, z, 1.0, 1.0)


@njit(cache=True, nogil=True)
def _rhs(ad, dd, x, t, u_hold, kdel, kdeld, cont):
    """ẋ = [q̇; q̈] as a new array, and ok (for the Python paths; the loop uses :func:`_rhs_into`)."""
    ws, tau, _rows = _workspace(ad)
    out = np.empty(x.shape[0])
    ok = _rhs_into(ad, dd, _no_friction(ad), ws, tau, x, t, u_hold, kdel, kdeld, cont, out)
    return out, ok


@njit(cache=True, nogil=True)
def _interval(
    ad, dd, fr, ws, tau, rows, xc, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state, ok1
):
    """``nsub`` classical RK4 steps of length h from (t0, xc), in place.

    ``rows`` (7, 2N): k1 (holding f(t0, xc) on entry; ``ok1`` whether it succeeded), k2,
    k3, k4, the stage state, the stage sum, the next state.  Returns (status, component,
    steps done).  On success ``xc`` is the state at t0 + nsub h; on failure ``xc`` is the
    last good state (the start of the failing sub-step) and ``rows[6]`` the state where it
    failed (the new state when :func:`check_state` refused it, else ``xc``).
    """
    m = xc.shape[0]
    k1, k2, k3, k4, xs, acc, xn = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6]
    stt = OK
    comp = -1
    steps = 0
    while steps < nsub:
        ts = t0 + steps * h
        if steps > 0:
            ok1 = _rhs_into(ad, dd, fr, ws, tau, xc, ts, u_hold, kdel, kdeld, cont, k1)
        if not ok1:
            stt = _stage_status(xc)
            xn[:] = xc
            break
        tt = rk4_stage_into(1, m, ts, h, xc, k1, k2, k3, xs, acc)
        ok = _rhs_into(ad, dd, fr, ws, tau, xs, tt, u_hold, kdel, kdeld, cont, k2)
        if ok:
            tt = rk4_stage_into(2, m, ts, h, xc, k1, k2, k3, xs, acc)
            ok = _rhs_into(ad, dd, fr, ws, tau, xs, tt, u_hold, kdel, kdeld, cont, k3)
            if ok:
                tt = rk4_stage_into(3, m, ts, h, xc, k1, k2, k3, xs, acc)
                ok = _rhs_into(ad, dd, fr, ws, tau, xs, tt, u_hold, kdel, kdeld, cont, k4)
        if not ok:
            stt = _stage_status(xs)
            xn[:] = xc
            break
        rk4_update_into(m, h, xc, acc, k4, xn)
        stt, comp = check_state(xn, max_state)
        if stt != OK:
            break
        xc[:] = xn
        steps += 1
    return stt, comp, steps


@njit(cache=True, nogil=True, inline="always")
def _dist_value(dist, t):
    """f_d(t) of the disturbance's scalars ``dist`` = (offset, amplitude, ω, phase), as
    :func:`dist_eval`; a zero amplitude skips the sine (off + 0·sin = off, up to the sign
    of a zero offset)."""
    off, amp, om, ph = dist
    return off + amp * np.sin(om * t + ph) if amp != 0.0 else off


@njit(cache=True, nogil=True, inline="always")
def _joint_torque(dist, mask, kdel, kdeld, cont, t, u_hold, xq, xd, tau):
    """τ = u_hold + f_d(t) on the masked joints (+ continuous u_in = k_δ δ + k_δ̇ δ̇ at the
    state [xq; xd] when ``cont``), into ``tau``."""
    n = tau.shape[0]
    N = xq.shape[0]
    fd = _dist_value(dist, t)
    for i in range(n):
        tau[i] = u_hold[i] + mask[i] * fd
    if cont:
        for i in range(n):
            acc = 0.0
            for j in range(N - n):
                acc += kdel[i, j] * xq[n + j] + kdeld[i, j] * xd[n + j]
            tau[i] += acc


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _stage_fast(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, t, u_hold, xq, xd, kq,
                kd):  # fmt: skip
    """:func:`_rhs_into` for a fast arm (``ArmData.fast`` without gravity) on arrays only:
    [kq; kd] = [q̇; q̈] at (t, [xq; xd]).  ``armt`` = (ang, lp_r, lp_c, K, D), ``wst`` the
    kernel workspace split by :func:`kn.fd_split`, ``dist`` the disturbance's scalars,
    ``frt`` = (on, F_c, F_s, v_s, τ_s, scratch) the Karnopp joint friction
    (:func:`flexarm.sim.effects.friction_core`, called instead of the kernel when on); the
    state halves are views made once: it makes no view and allocates nothing.  It is
    compiled into its callers (the loop's first stage of a sample, :func:`advance`); the
    kernel it calls is a leaf function of its own (:func:`kn.fd_core_sized`).  Callers pass
    views without a reference count (flexarm._nbutil.raw), for which a count is a null
    test.  The remaining stages of a sample run in :func:`_interval_fast`."""
    ang, lp_r, lp_c, K, D = armt
    M, A, P, G, F, Fp, W, R = wst
    fric, fc, fs, vs, tau_s, fw = frt
    _joint_torque(dist, mask, kdel, kdeld, cont, t, u_hold, xq, xd, tau)
    if fric:
        ok = friction_core(xq, xd, tau, tau.shape[0], ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp,
                           W, R, fc, fs, vs, tau_s, fw, kd)  # fmt: skip
    else:
        ok = kn.fd_core_sized(xq, xd, tau, tau.shape[0], ang, lp_r, lp_c, K, D, M, A, P, G, F,
                              Fp, W, R, kd)  # fmt: skip
    for i in range(xq.shape[0]):
        kq[i] = xd[i]
    return ok


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _interval_body(N, na, armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h,
                   nsub, u_hold, max_state, ok1):  # fmt: skip
    """:func:`_interval` for a fast arm (``ArmData.fast`` without gravity), with
    N = xc.shape[0] // 2 and na = ang.shape[0] given: the same operations in the same
    order, on arrays only (raw views, made once by the caller).

    The four RK4 stages are one loop around one copy of the kernel's body
    (:func:`kn._fd_body`, compiled in), which selects the stage's input state, time and
    output row.  Compiled into :func:`_interval_2x2` and its siblings with constant
    sizes, it makes no function call at all: 10 % less time a run than calling
    :func:`_stage_fast` four times (each call passes about 20 arrays, 7 words each, and
    numba counts references to them).  Tuples of arrays keep the argument count under
    the 30 that numba's inliner accepts.  ``frt``: the joint friction, as in
    :func:`_stage_fast` (with it each stage calls :func:`flexarm.sim.effects.friction_core`,
    a leaf function of its own).  ``rowst`` = (xc, xs, xn, acc, k1, k2, k3, k4),
    (2N,) each; ``xn`` receives the state where a failure happened.
    """
    ang, lp_r, lp_c, K, D = armt
    M, A, P, G, F, Fp, W, R = wst
    fric, fc, fs, vs, tau_s, fw = frt
    xc, xs, xn, acc, k1, k2, k3, k4 = rowst
    n = tau.shape[0]
    m = 2 * N
    stt = OK
    comp = -1
    steps = 0
    while steps < nsub:
        ts = t0 + steps * h
        failed = False
        first = 1
        if steps > 0:
            first = 0
        elif not ok1:
            stt = _stage_status(xc)
            for i in range(m):
                xn[i] = xc[i]
            break
        for sg in range(first, 4):
            if sg == 0:
                xin = xc
                tt = ts
                kout = k1
            elif sg == 1:  # a constant stage number in each branch (9 % faster a run)
                tt = rk4_stage_into(1, m, ts, h, xc, k1, k2, k3, xs, acc)
                xin = xs
                kout = k2
            elif sg == 2:
                tt = rk4_stage_into(2, m, ts, h, xc, k1, k2, k3, xs, acc)
                xin = xs
                kout = k3
            else:
                tt = rk4_stage_into(3, m, ts, h, xc, k1, k2, k3, xs, acc)
                xin = xs
                kout = k4
            _joint_torque(dist, mask, kdel, kdeld, cont, tt, u_hold, xin[:N], xin[N:], tau)
            if fric:  # the Karnopp joint friction: a kernel of its own (a call)
                ok = friction_core(xin[:N], xin[N:], tau, n, ang, lp_r, lp_c, K, D, M, A, P, G,
                                   F, Fp, W, R, fc, fs, vs, tau_s, fw, kout[N:])  # fmt: skip
            else:
                ok = kn._fd_body(N, na, xin[:N], xin[N:], tau, n, ang, lp_r, lp_c, K, D, M, A,
                                 P, G, F, Fp, W, R, kout[N:])  # fmt: skip
            for i in range(N):
                kout[i] = xin[N + i]
            if not ok:
                stt = _stage_status(xin)
                for i in range(m):
                    xn[i] = xc[i]
                failed = True
                break
        if failed:
            break
        rk4_update_into(m, h, xc, acc, k4, xn)
        stt, comp = check_state(xn, max_state)
        if stt != OK:
            break
        for i in range(m):
            xc[i] = xn[i]
        steps += 1
    return stt, comp, steps


@njit(cache=True, nogil=True, error_model="numpy")
def _interval_2x2(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h, nsub,
                  u_hold, max_state, ok1):  # fmt: skip
    """:func:`_interval_body` for N = 6, n = 2 (the paper arm: two links, four modes)."""
    return _interval_body(6, 1, armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0,
                          h, nsub, u_hold, max_state, ok1)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _interval_2x1(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h, nsub,
                  u_hold, max_state, ok1):  # fmt: skip
    """:func:`_interval_body` for N = 4, n = 2 (two links, two modes)."""
    return _interval_body(4, 1, armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0,
                          h, nsub, u_hold, max_state, ok1)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _interval_any(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h, nsub,
                  u_hold, max_state, ok1):  # fmt: skip
    """:func:`_interval_body` for any fast arm (sizes read at run time)."""
    return _interval_body(rowst[0].shape[0] // 2, armt[0].shape[0], armt, wst, dist, frt, mask,
                          tau, kdel, kdeld, cont, rowst, t0, h, nsub, u_hold, max_state,
                          ok1)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _interval_fast(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h, nsub,
                   u_hold, max_state, ok1):  # fmt: skip
    """The RK4 sub-steps of one sample interval for a fast arm: (status, component, steps).

    Dispatches on the arm's shape to the constant-size :func:`_interval_body` (the shapes
    of :func:`kn.fd_core_sized`) or the general one; all three are bitwise the same.
    """
    N = rowst[0].shape[0] // 2
    n = tau.shape[0]
    if n == 2 and armt[0].shape[0] == 1 and N == 6:
        return _interval_2x2(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h,
                             nsub, u_hold, max_state, ok1)  # fmt: skip
    if n == 2 and armt[0].shape[0] == 1 and N == 4:
        return _interval_2x1(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h,
                             nsub, u_hold, max_state, ok1)  # fmt: skip
    return _interval_any(armt, wst, dist, frt, mask, tau, kdel, kdeld, cont, rowst, t0, h,
                         nsub, u_hold, max_state, ok1)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _fast_views(ad, dd, ws, rows, xc):
    """What :func:`_stage_fast` and :func:`_interval_fast` take, from raw views of a loop's
    buffers: the plant's arrays (as raw views), the split kernel workspace, the
    disturbance's scalars, the seven state rows and the halves of xc and k1 (the first
    stage's input and output), and the Karnopp friction's scratch."""
    N = ad.N
    ang, lp_r, lp_c, K, D = _raw(ad.ang), _raw(ad.lp_r), _raw(ad.lp_c), _raw(ad.K), _raw(ad.D)
    M, A, P, G, F, Fp, W, R = kn.fd_split(ws, N, ang.shape[0])
    fw = ws[kn.fd_workspace_size(N, ang.shape[0]) :]  # the friction's scratch
    k1, k2, k3, k4 = rows[0], rows[1], rows[2], rows[3]
    xs, acc, xn = rows[4], rows[5], rows[6]
    return (ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, dd.offset, dd.amplitude,
            dd.omega, dd.phase, k1, k2, k3, k4, xs, acc, xn, xc[:N], xc[N:], k1[:N],
            k1[N:], fw)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _stage_status(xs):
    """Why a stage's forward dynamics failed: its state overflowed, or M is not PD there."""
    for i in range(xs.shape[0]):
        if not np.isfinite(xs[i]):
            return st.STAGE_NONFINITE
    return st.MASS_NOT_PD


@njit(cache=True, nogil=True, inline="always")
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
    """Integrate one sample interval; returns (x_end, status, component, steps_done, x_last_ok).

    The closed loop's own numerics (:func:`_interval`), for the Python path, analysis and
    the environments: ``x_end`` is the new state, or on failure the state where it failed
    (a refused new state, else the last good one), ``x_last_ok`` the last good state.
    """
    return advance_fr(ad, dd, _no_friction(ad), x, t0, h, nsub, u_hold, kdel, kdeld, cont,
                      max_state)  # fmt: skip


@njit(cache=True, nogil=True)
def advance_fr(ad, dd, fr, x, t0, h, nsub, u_hold, kdel, kdeld, cont, max_state):
    """:func:`advance` with the joint friction ``fr`` of :func:`_rhs_into`."""
    ws_own, tau_own, rows_own = _workspace(ad)
    xc_own = x.copy()
    if ad.fast and ad.gravity == 0.0:  # the loop's own array-only step
        ws, tau, rows, xc = _raw(ws_own), _raw(tau_own), _raw(rows_own), _raw(xc_own)
        mask, kd0, kd1, uh = _raw(dd.mask), _raw(kdel), _raw(kdeld), _raw(u_hold)
        (ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, off, amp, om, ph, k1, k2, k3, k4, xs,
         acc, xn, xcq, xcd, k1q, k1d, fw) = _fast_views(
            ad, dd, ws, rows, xc
        )  # fmt: skip
        frt = (fr[0], _raw(fr[1]), _raw(fr[2]), fr[3], fr[4], fw)
        ok1 = _stage_fast((ang, lp_r, lp_c, K, D), (M, A, P, G, F, Fp, W, R), (off, amp, om, ph),
                          frt, mask, tau, kd0, kd1, cont, t0, uh, xcq, xcd, k1q,
                          k1d)  # fmt: skip
        stt, comp, steps = _interval_fast(
            (ang, lp_r, lp_c, K, D),
            (M, A, P, G, F, Fp, W, R),
            (off, amp, om, ph),
            frt,
            mask,
            tau,
            kd0,
            kd1,
            cont,
            (xc, xs, xn, acc, k1, k2, k3, k4),
            t0,
            h,
            nsub,
            uh,
            max_state,
            ok1,
        )
    else:
        ok1 = _rhs_into(ad, dd, fr, ws_own, tau_own, xc_own, t0, u_hold, kdel, kdeld, cont,
                        rows_own[0])  # fmt: skip
        stt, comp, steps = _interval(ad, dd, fr, ws_own, tau_own, rows_own, xc_own, t0, h, nsub,
                                     u_hold, kdel, kdeld, cont, max_state, ok1)  # fmt: skip
    _keep(ws_own, tau_own, rows_own, xc_own)
    if stt == OK:
        return xc_own, stt, comp, steps, xc_own.copy()
    return rows_own[6].copy(), stt, comp, steps, xc_own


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
    ad, adl, cd, rd, dd, ed, x, s, es, k0, nk, final, nsub, max_state, X, U, TAU, YR, YRD, FD,
    TRUE, DIAG,
):  # fmt: skip
    """Closed loop over the samples k0 .. k0 + nk − 1, logging row k of each buffer.

    ``ad`` is the plant's arm, ``adl`` the arm the law evaluates its model terms on (its
    design arm, of the plant's layout; ``ad`` itself when the law knows the plant).

    Each sample: measure at t_k (through the sensor effects of ``ed``, a
    :class:`flexarm.sim.effects.EffectsData`), update the law, log, hold u over
    [t_k, t_{k+1}) (through the actuator effects: τ, logged in ``TAU``; plus the external
    torque d_k of ``ed.dist``, logged in ``FD`` with f_d) and integrate.
    With ``final``, sample k0 + nk is also measured, updated and logged but not applied
    (the last row of a run).  ``es`` is the effects' state (delay lines, the rate
    limiter's τ_{k−1}, the lag's τ_a) at k0.  Returns (x, s, status, component, k_last, t_fail, x_fail,
    es): the state after the last applied sample, the law state that goes with it, the row
    k_last of the last logged sample and the effects' state after the last applied
    sample.  ``step`` and ``run`` are both calls of this
    one function, so stepping and running give bitwise-identical trajectories.

    Everything the samples need is allocated here, once; per sample only the law's
    returned arrays are new.
    """
    N = ad.N
    n = ad.n
    m = 2 * N
    Ts = cd.Ts
    h = Ts / nsub
    cont = cd.uin_continuous
    # Buffers, made once.  What the sample loop touches is a view without a reference
    # count (_raw) of an owner kept alive to the end of this function.  The law gets such
    # views too (it returns new arrays, docs/architecture.md, and whatever it returns is
    # copied into the loop's rows before the next sample).
    ws_own, tau_own, rows_own = _workspace(ad)
    xc_own = x.copy()
    ws, tau, rows, xc = _raw(ws_own), _raw(tau_own), _raw(rows_own), _raw(xc_own)
    mask, kdel, kdeld = _raw(dd.mask), _raw(cd.k_delta), _raw(cd.k_delta_dot)
    Xr, Ur, YRr, YRDr, FDr, DIAGr = _raw(X), _raw(U), _raw(YR), _raw(YRD), _raw(FD), _raw(DIAG)
    TRUEr, TAUr = _raw(TRUE), _raw(TAU)
    nt = TRUE.shape[1]
    # the plant effects (off: neither branch below is taken, the loop is the one without)
    es_own = es.copy()
    esr = _raw(es_own)
    edr = _uncounted(ed)
    act_on = ed.act_on
    sens_on = ed.sens_on
    dist_on = ed.dist_on
    dist = edr.dist
    # the law and the arm as records of uncounted views (a law returns new arrays)
    cdr, adr = _uncounted(cd), _uncounted(adl)
    # the fast arm's arrays (see _stage_fast)
    fast = ad.fast and ad.gravity == 0.0
    # Karnopp joint friction, its band time τ_s = 4 RK4 steps
    fr = (ed.fric_on, edr.coulomb, edr.stiction, ed.stick_velocity, 4.0 * h)
    (ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, Rr, off, amp, om, ph, k1, k2, k3, k4, xs,
     acc, xn, xcq, xcd, k1q, k1d, fw) = _fast_views(
        ad, dd, ws, rows, xc
    )  # fmt: skip
    frt = (fr[0], fr[1], fr[2], fr[3], fr[4], fw)
    status = OK
    comp = -1
    k_end = k0 + nk
    k_last = k_end if final else k_end - 1
    t_fail = np.nan
    # per-sample inputs of the law, refilled in place (views without a count: each use
    # of a counted array in the law would be an atomic increment and decrement)
    q_own = np.empty(N)
    qd_own = np.empty(N)
    R_own = np.empty((3, n))
    q, qd, R = _raw(q_own), _raw(qd_own), _raw(R_own)
    yr, ydr, yddr = R[0], R[1], R[2]
    u_hold_own = np.empty(n)
    u_hold = _raw(u_hold_own)
    nd = DIAG.shape[1]
    # the law's outputs: u, u_ex, u_in (rows of O), its diagnostics, and its state in two
    # rows of S that swap roles each sample (row cur is the current state)
    ns = s.shape[0]
    O_own = np.zeros((3, n))
    diag_own = np.zeros(nd)
    S_own = np.empty((2, ns))
    for i in range(ns):
        S_own[0, i] = s[i]
    O, diag, S = _raw(O_own), _raw(diag_own), _raw(S_own)
    u, u_ex, u_in = O[0], O[1], O[2]
    cur = 0
    for k in range(k0, k_end + 1):
        if k == k_end and not final:
            break
        t = k * Ts
        for i in range(N):
            q[i] = xc[i]
            qd[i] = xc[N + i]
        if sens_on:
            sense_into(edr, esr, k, k != k_end, xc, q, qd)
        ref_eval_into(rd, k, t, R)
        for i in range(m):
            Xr[k, i] = xc[i]
        fdv = _dist_value((off, amp, om, ph), t)
        for i in range(n):
            FDr[k, i] = mask[i] * fdv
        if dist_on:  # the external torque d_k (TorqueDisturbance), logged with f_d
            for i in range(n):
                FDr[k, i] += dist[k, i]
        if not _finite3(yr, ydr, yddr):
            status = st.REFERENCE_NONFINITE
            k_last = k
            t_fail = t
            break
        for i in range(n):
            YRr[k, i] = yr[i]
            YRDr[k, i] = ydr[i]
        cst = law_update_into(
            cdr, adr, q, qd, yr, ydr, yddr, S[cur], S[1 - cur], u, u_ex, u_in, diag
        )
        if cst != OK:
            status = cst
            k_last = k
            t_fail = t
            break
        for i in range(n):
            Ur[k, i] = u[i]
            u_hold[i] = u_ex[i] if cont else u[i]
        if act_on:  # τ_k in place of u_k (not with a continuous u_in: ClosedLoop refuses it)
            actuate_into(edr, esr, k, k != k_end, u_hold, u_hold)
            for i in range(n):
                TAUr[k, i] = u_hold[i]
        else:
            for i in range(n):
                TAUr[k, i] = u[i]
        if dist_on:  # d_k held over the sample with τ_k (past the logged τ)
            for i in range(n):
                u_hold[i] += dist[k, i]
        for i in range(nd):
            DIAGr[k, i] = diag[i]
        # first RK4 stage f(t_k, x_k): q̈ under the applied torque, reused below
        if fast:
            ok1 = _stage_fast(
                (ang, lp_r, lp_c, K, D),
                (M, A, P, G, F, Fp, W, Rr),
                (off, amp, om, ph),
                frt,
                mask,
                tau,
                kdel,
                kdeld,
                cont,
                t,
                u_hold,
                xcq,
                xcd,
                k1q,
                k1d,
            )
        else:
            ok1 = _rhs_into(
                ad, dd, fr, ws_own, tau_own, xc_own, t, u_hold, kdel, kdeld, cont, rows_own[0]
            )
        if nt > 0 and ok1:
            law_truth_into(cdr, k1[N:], u_ex, diag, TRUEr[k])
        if k == k_end:
            break
        if fast:
            stt, c, steps = _interval_fast(
                (ang, lp_r, lp_c, K, D),
                (M, A, P, G, F, Fp, W, Rr),
                (off, amp, om, ph),
                frt,
                mask,
                tau,
                kdel,
                kdeld,
                cont,
                (xc, xs, xn, acc, k1, k2, k3, k4),
                t,
                h,
                nsub,
                u_hold,
                max_state,
                ok1,
            )
        else:
            stt, c, steps = _interval(
                ad,
                dd,
                fr,
                ws_own,
                tau_own,
                rows_own,
                xc_own,
                t,
                h,
                nsub,
                u_hold,
                kdel,
                kdeld,
                cont,
                max_state,
                ok1,
            )
        if stt != OK:
            status = stt
            comp = c
            k_last = k
            t_fail = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
            break
        cur = 1 - cur
    _keep(ws_own, tau_own, rows_own, u_hold_own, xc_own, O_own, diag_own, S_own, q_own, qd_own,
          R_own, es_own)  # fmt: skip
    s_out = S_own[cur].copy()
    # the state after the last applied sample; on failure the last good state (the start
    # of the failing sub-step, or x_k when the sample itself failed) is x_fail
    return xc_own, s_out, status, comp, k_last, t_fail, xc_own.copy(), es_own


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
