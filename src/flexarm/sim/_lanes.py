"""Up to eight closed loops in lockstep: the plant of all of them as one vector computation.

:func:`run_lanes_2x2` and :func:`run_lanes_any` (:data:`LANE_KERNELS`) are
:func:`flexarm.sim._loop.run_samples` (a whole run, t = 0 .. K·Ts) for up to
:data:`LANES` loops that share the arm's shape (n, N, the angle sums and the
sparsity of the coefficient blocks), the law's type and sizes, Ts and the RK4 sub-steps;
their parameters (payload, stiffness, damping, lengths, gains, references, disturbances)
may all differ.  Each sample runs the law of each lane in turn (the law's own compiled
scalar code), then the four RK4 stages of all lanes at once: lane l of every vector is
loop l.  The forward dynamics (:func:`flexarm.model._kernels.fd_rows`) and the RK4 tableau
(:mod:`flexarm.sim._rk4`) are the scalar loop's own source, compiled on lane rows
(:mod:`flexarm._simd`): every vector operation is, lane by lane, the scalar operation in
the same order.  So each loop's trajectory is bitwise what it gives alone;
``tests/sim/test_lanes.py`` checks it for every built-in law and every way a run
ends.

Why: the kernel is a chain of dependent operations (the Cholesky factor and solves of
M(q) are a latency chain of square roots and divisions); eight independent chains in one
vector cost little more than one.  A lane that stops (diverges, or its law fails) is
frozen: its state is no longer advanced, and its log ends where a lone run's would.

Memory: the vectors of all lanes live in one float64 array ``B`` of 8-element slots (slot
s is ``B[8 s: 8 s + 8]``, laid out by :func:`_slots`): the state rows, the RK4 stages, the
kernel's scratch, the arm's coefficients (packed by :func:`flexarm.sim.batch`).  One base
array lets the compiler see that the slots do not overlap.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import status as st
from .._nbutil import keep as _keep
from .._nbutil import raw as _raw
from .._nbutil import uncounted as _uncounted
from .._simd import LANES, vload, vpositive_or, vsplat, vstore
from ..control._registry import law_truth_into, law_update_into
from ..control.reference import ref_eval_into
from ..model import _kernels as kn
from ._loop import _dist_value, _finite3, _stage_status, check_state
from ._rk4 import rk4_stage_into, rk4_update_into
from .effects import actuate_into, sense_into

OK = st.OK


@njit(cache=True, nogil=True, inline="always")
def _ld(B, s):
    return vload(B, LANES * s)


@njit(cache=True, nogil=True, inline="always")
def _st(B, s, v):
    vstore(B, LANES * s, v)


class Slots(NamedTuple):
    """Slot offsets in ``B`` (see :func:`_slots`)."""

    XC: int
    XS: int
    XN: int
    ACC: int
    K1: int
    K2: int
    K3: int
    K4: int
    M: int
    A: int
    P: int
    G: int
    F: int
    FP: int
    WB: int
    R: int
    TAU: int
    UH: int
    FDV: int
    KDL: int
    KDD: int
    MASK: int
    KS: int
    DS: int
    SA: int
    OKS: int
    ALIVE: int
    LPC: int


@njit(cache=True, nogil=True, inline="always")
def _slots(N, n, na):
    """The slot offsets of ``B`` for an arm of N coordinates, n links, na angle sums.

    XC, XS, XN, ACC, K1..K4: xc and the seven RK4 rows of :func:`_interval_body` (2N
    each); M, A, P, G, F, FP, WB, R: the kernel's scratch (:func:`kn.fd_split`); TAU, UH: τ
    and the held torque (n); FDV: f_d at the stage's time; KDL, KDD: k_δ, k_δ̇ (n (N − n),
    row-major); MASK (n); KS, DS: the diagonal stiffness and damping (N); SA: angle sums
    (na); OKS: the kernel's ok (1.0/0.0); ALIVE: 1.0 for a running lane; LPC: the packed
    coefficient blocks (blocks × N(N+1)/2), last because their count is not a size of the
    arm.
    """
    nl = N * (N + 1) // 2
    nb = 1 + 2 * na
    m = 2 * N
    nkd = n * (N - n)
    XS = m
    XN = XS + m
    ACC = XN + m
    K1 = ACC + m
    K2 = K1 + m
    K3 = K2 + m
    K4 = K3 + m
    M = K4 + m
    A = M + nl
    P = A + nl
    G = P + nl
    F = G + N
    FP = F + nb
    WB = FP + nb
    R = WB + nb
    TAU = R + na
    UH = TAU + n
    FDV = UH + n
    KDL = FDV + 1
    KDD = KDL + nkd
    MASK = KDD + nkd
    KS = MASK + n
    DS = KS + N
    SA = DS + N
    OKS = SA + na
    ALIVE = OKS + 1
    LPC = ALIVE + 1
    return Slots(0, XS, XN, ACC, K1, K2, K3, K4, M, A, P, G, F, FP, WB, R, TAU, UH, FDV, KDL,
                 KDD, MASK, KS, DS, SA, OKS, ALIVE, LPC)  # fmt: skip


def slot_count(N: int, n: int, na: int, n_blocks: int) -> int:
    """Slots of ``B`` for an arm of N coordinates, n links, na angle sums, n_blocks blocks."""
    return _slots.py_func(N, n, na).LPC + n_blocks * N * (N + 1) // 2


def slot_offsets(N: int, n: int, na: int) -> Slots:
    """The slot offsets of :func:`_slots` (for packing ``B`` in Python)."""
    return _slots.py_func(N, n, na)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fd_lanes(N, n, na, B, lp_r, ang, xq, xd, kd):
    """The forward-dynamics kernel (:func:`kn.fd_rows`, the one source) for every lane: q̈
    into slots kd.. from q (slots xq..), q̇ (xd..) and τ (TAU); the kernel's ok (1.0/0.0)
    into OKS."""
    o = _slots(N, n, na)
    okv = kn.fd_rows(N, n, na, (B, xq), (B, xd), (B, o.TAU), ang, lp_r, (B, o.LPC), (B, o.KS),
                     (B, o.DS), (B, o.M), (B, o.A), (B, o.P), (B, o.G), (B, o.F), (B, o.FP),
                     (B, o.WB), (B, o.R), (B, o.SA), (B, kd))  # fmt: skip
    _st(B, o.OKS, okv)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _stage_lanes(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout):
    """One RK4 stage of every lane: [kout; ] = [q̇; q̈] at (tt, row xin), as
    :func:`flexarm.sim._loop._stage_fast` (τ = u_hold + f_d(tt) on the masked joints, plus
    the continuous u_in when ``cont``)."""
    o = _slots(N, n, na)
    if anyamp:
        ofd = LANES * o.FDV
        for ln in range(LANES):
            B[ofd + ln] = _dist_value((dist8[0, ln], dist8[1, ln], dist8[2, ln], dist8[3, ln]), tt)
    fdv = _ld(B, o.FDV)
    nd = N - n
    for i in range(n):
        tau = _ld(B, o.UH + i) + _ld(B, o.MASK + i) * fdv
        if cont:
            acc = vsplat(0.0)
            for j in range(nd):
                acc += (_ld(B, o.KDL + i * nd + j) * _ld(B, xin + n + j)
                        + _ld(B, o.KDD + i * nd + j) * _ld(B, xin + N + n + j))  # fmt: skip
            tau += acc
        _st(B, o.TAU + i, tau)
    _fd_lanes(N, n, na, B, lp_r, ang, xin, xin + N, kout + N)
    for i in range(N):
        _st(B, kout + i, _ld(B, xin + N + i))


@njit(cache=True, nogil=True, error_model="numpy")
def _stage_lanes_2x2(B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout):
    """:func:`_stage_lanes` for N = 6, n = 2 (the paper arm), as a function of its own."""
    _stage_lanes(6, 2, 1, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout)


@njit(cache=True, nogil=True, error_model="numpy")
def _stage_lanes_sized(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout):
    """:func:`_stage_lanes` for any fast arm (sizes read at run time)."""
    _stage_lanes(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout)


@njit(cache=True, nogil=True, inline="always")
def _stage_call(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout):
    """One RK4 stage of every lane, by a call: the plant's vector code is compiled once per
    arm shape and shared by every law's lockstep kernel, instead of inlined into each (the
    compile times before and after: benchmarks/README.md, ``cold_lockstep.py``).  A call
    costs a few ns against the stage's microsecond."""
    if N == 6 and n == 2 and na == 1:
        _stage_lanes_2x2(B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout)
    else:
        _stage_lanes_sized(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout)


@njit(cache=True, nogil=True, inline="always")
def _lane(B, row, m, ln):
    """Lane ln of the row of m slots at ``row``, as a strided view of ``B``."""
    return B[LANES * row + ln : LANES * (row + m) : LANES]


@njit(cache=True, nogil=True, inline="always")
def _stop_lane(B, o, stv, tfv, alive, ln, status, comp, k, cur, t_fail):
    """Stop lane ln: its outcome (status, component, last row k, law-state row cur, t_fail)
    into ``stv``/``tfv``, and it is no longer advanced."""
    stv[0, ln] = status
    stv[1, ln] = comp
    stv[2, ln] = k
    stv[3, ln] = cur
    tfv[ln] = t_fail
    alive[ln] = 0
    B[LANES * o.ALIVE + ln] = 0.0


# Not cached on disk (here and in _run_lanes_body): these take the law's data, whose type
# may come from a user's module, and a cache index that names such a type breaks every
# later process that cannot import it (see flexarm.control._registry.is_cacheable).  They
# are compiled into the cached kernels below in any case.
@njit(nogil=True, inline="always")
def _uncounted8(t):
    return (_uncounted(t[0]), _uncounted(t[1]), _uncounted(t[2]), _uncounted(t[3]),
            _uncounted(t[4]), _uncounted(t[5]), _uncounted(t[6]), _uncounted(t[7]))  # fmt: skip


@njit(nogil=True, error_model="numpy", inline="always")
def _run_lanes_body(N, n, na, G, adt, cdt, rdt, edt, B_own, lp_r_own, ang_own, dist8_own,
                    anyamp, cont, S_own, ES_own, K, nsub, Ts, maxst_own, Xt, Ut, TAUt, YRt, YRDt,
                    FDt, TRUEt, DIAGt, st_own, tf_own):  # fmt: skip
    """The whole run of the G (<= LANES) loops in lockstep; lanes G.. are padding.

    Per lane: ``adt``, ``cdt``, ``rdt``, ``edt`` the arm's, law's, reference's and plant
    effects' data (tuples of LANES); ``ES_own`` (LANES, width) the effects' state (each
    lane's state vector at the start of its row, see :mod:`flexarm.sim.effects`: the
    effects act per lane, on the law's side of the sample, exactly as in the scalar loop);
    ``S_own`` (LANES, 2, ns) the law's state in two rows that swap roles (row 0
    holds s_0); ``maxst_own`` max_state; the logs ``Xt`` .. ``DIAGt`` (LANES, K + 1,
    width).  Shared: the slots ``B_own`` (state x_0, gains, arm coefficients, packed by
    :func:`flexarm.sim.batch._run_lanes`), ``lp_r_own`` and ``ang_own`` (the arm's block
    rows and angle sums), ``dist8_own`` (4, LANES) the disturbances' offset, amplitude, ω,
    phase (``anyamp``: some amplitude is not 0), ``cont`` (u_in inside the stages), K, nsub,
    Ts.  Out: ``st_own`` (4, LANES) status, component, last logged row, law-state row of
    the result; ``tf_own`` t_fail; the final (or last good) state in B's XC slots.
    """
    o = _slots(N, n, na)
    m = 2 * N
    h = Ts / nsub
    B, lp_r, ang, dist8, S = (
        _raw(B_own),
        _raw(lp_r_own),
        _raw(ang_own),
        _raw(dist8_own),
        _raw(S_own),
    )
    maxst, stv, tfv = _raw(maxst_own), _raw(st_own), _raw(tf_own)
    # the logs: (lanes, rows, width) each, row k of lane l is loop l's sample k
    Xr, Ur, YRr, YRDr, FDr, TRr, DGr = (_raw(Xt), _raw(Ut), _raw(YRt), _raw(YRDt), _raw(FDt),
                                        _raw(TRUEt), _raw(DIAGt))  # fmt: skip
    TAUr, ES = _raw(TAUt), _raw(ES_own)
    cdr, adr, rdr = _uncounted8(cdt), _uncounted8(adt), _uncounted8(rdt)
    edr = _uncounted8(edt)
    nd = DIAGt.shape[2]
    nt = TRUEt.shape[2]
    q_own = np.empty((LANES, N))
    qd_own = np.empty((LANES, N))
    R_own = np.empty((LANES, 3, n))
    O_own = np.zeros((LANES, 3, n))
    dg_own = np.zeros((LANES, nd))
    ua_own = np.zeros((LANES, n))
    ua = _raw(ua_own)
    k1d_own = np.empty(N)
    alive_own = np.zeros(LANES, dtype=np.int64)
    q, qd, Rf, O, dg, k1d, alive = (_raw(q_own), _raw(qd_own), _raw(R_own), _raw(O_own),
                                    _raw(dg_own), _raw(k1d_own), _raw(alive_own))  # fmt: skip
    # stv rows: status, component, k_last, cur (the law-state row of the result)
    for ln in range(LANES):
        stv[0, ln] = OK
        stv[1, ln] = -1
        stv[2, ln] = K
        stv[3, ln] = 0
        tfv[ln] = np.nan
        alive[ln] = 1 if ln < G else 0
        B[LANES * o.ALIVE + ln] = 1.0 if ln < G else 0.0
    running = G
    cur = 0
    for k in range(K + 1):
        t = k * Ts
        for ln in range(G):
            if alive[ln] == 0:
                continue
            for i in range(N):
                q[ln, i] = B[LANES * (o.XC + i) + ln]
                qd[ln, i] = B[LANES * (o.XC + N + i) + ln]
            ref_eval_into(rdr[ln], k, t, Rf[ln])
            for i in range(m):
                Xr[ln, k, i] = B[LANES * (o.XC + i) + ln]
            if edr[ln].sens_on:
                sense_into(edr[ln], ES[ln], k, k != K, Xr[ln, k], q[ln], qd[ln])
            fdv = _dist_value((dist8[0, ln], dist8[1, ln], dist8[2, ln], dist8[3, ln]), t)
            for i in range(n):
                FDr[ln, k, i] = B[LANES * (o.MASK + i) + ln] * fdv
            if edr[ln].dist_on:  # the external torque d_k, as in run_samples
                for i in range(n):
                    FDr[ln, k, i] += edr[ln].dist[k, i]
            yr, ydr, yddr = Rf[ln, 0], Rf[ln, 1], Rf[ln, 2]
            cst = OK
            if not _finite3(yr, ydr, yddr):
                cst = st.REFERENCE_NONFINITE
            else:
                for i in range(n):
                    YRr[ln, k, i] = yr[i]
                    YRDr[ln, k, i] = ydr[i]
                cst = law_update_into(cdr[ln], adr[ln], q[ln], qd[ln], yr, ydr, yddr,
                                      S[ln, cur], S[ln, 1 - cur], O[ln, 0], O[ln, 1],
                                      O[ln, 2], dg[ln])  # fmt: skip
            if cst != OK:
                _stop_lane(B, o, stv, tfv, alive, ln, cst, -1, k, cur, t)
                running -= 1
                continue
            for i in range(n):
                Ur[ln, k, i] = O[ln, 0, i]
                B[LANES * (o.UH + i) + ln] = O[ln, 1, i] if cont else O[ln, 0, i]
            if edr[ln].act_on:  # τ in place of u (never with a continuous u_in)
                for i in range(n):
                    ua[ln, i] = O[ln, 0, i]
                actuate_into(edr[ln], ES[ln], k, k != K, ua[ln], ua[ln])
                for i in range(n):
                    B[LANES * (o.UH + i) + ln] = ua[ln, i]
                    TAUr[ln, k, i] = ua[ln, i]
            else:
                for i in range(n):
                    TAUr[ln, k, i] = O[ln, 0, i]
            if edr[ln].dist_on:  # d_k held with τ_k (past the logged τ)
                for i in range(n):
                    B[LANES * (o.UH + i) + ln] += edr[ln].dist[k, i]
            for i in range(nd):
                DGr[ln, k, i] = dg[ln, i]
        if running == 0:
            break
        # first RK4 stage f(t_k, x_k) of every lane
        _stage_call(N, n, na, B, lp_r, ang, dist8, anyamp, cont, t, o.XC, o.K1)
        if nt > 0:
            for ln in range(G):
                if alive[ln] == 0 or B[LANES * o.OKS + ln] == 0.0:
                    continue
                for i in range(N):
                    k1d[i] = B[LANES * (o.K1 + N + i) + ln]
                law_truth_into(cdr[ln], k1d, O[ln, 1], dg[ln], TRr[ln, k])
        if k == K:
            for ln in range(G):
                if alive[ln] != 0:
                    stv[3, ln] = cur
            break
        # the RK4 sub-steps of the interval, all lanes (as _interval_body)
        for ln in range(LANES):  # a first stage that failed stops its lane at step 0
            if alive[ln] != 0 and B[LANES * o.OKS + ln] == 0.0:
                why = _stage_status(_lane(B, o.XC, m, ln))
                _stop_lane(B, o, stv, tfv, alive, ln, why, -1, k, cur, (k * nsub + 1) * (Ts / nsub))
                running -= 1
        for steps in range(nsub):
            if running == 0:
                break
            ts = t + steps * h
            for sg in range(1 if steps == 0 else 0, 4):
                if sg == 0:
                    xin, tt, kout = o.XC, ts, o.K1
                else:  # a constant stage number in each branch, as in _interval_body
                    xc, xs, acc = (B, o.XC), (B, o.XS), (B, o.ACC)
                    k1, k2, k3 = (B, o.K1), (B, o.K2), (B, o.K3)
                    if sg == 1:
                        tt = rk4_stage_into(1, m, ts, h, xc, k1, k2, k3, xs, acc)
                        kout = o.K2
                    elif sg == 2:
                        tt = rk4_stage_into(2, m, ts, h, xc, k1, k2, k3, xs, acc)
                        kout = o.K3
                    else:
                        tt = rk4_stage_into(3, m, ts, h, xc, k1, k2, k3, xs, acc)
                        kout = o.K4
                    xin = o.XS
                _stage_call(N, n, na, B, lp_r, ang, dist8, anyamp, cont, tt, xin, kout)
                for ln in range(LANES):
                    if alive[ln] != 0 and B[LANES * o.OKS + ln] == 0.0:
                        why = _stage_status(_lane(B, xin, m, ln))
                        tf = (k * nsub + steps + 1) * (Ts / nsub)
                        _stop_lane(B, o, stv, tfv, alive, ln, why, -1, k, cur, tf)
                        running -= 1
            rk4_update_into(m, h, (B, o.XC), (B, o.ACC), (B, o.K4), (B, o.XN))
            for ln in range(LANES):
                if alive[ln] == 0:
                    continue
                stt, c = check_state(_lane(B, o.XN, m, ln), maxst[ln])
                if stt != OK:
                    tf = (k * nsub + steps + 1) * (Ts / nsub)
                    _stop_lane(B, o, stv, tfv, alive, ln, stt, c, k, cur, tf)
                    running -= 1
            av = _ld(B, o.ALIVE)
            for i in range(m):  # a stopped lane keeps its last good state
                _st(B, o.XC + i, vpositive_or(av, _ld(B, o.XN + i), _ld(B, o.XC + i)))
        if running == 0:
            break
        cur = 1 - cur
    _keep(q_own, qd_own, R_own, O_own, dg_own, k1d_own, alive_own, ua_own)  # (arguments live)
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def run_lanes_2x2(G, adt, cdt, rdt, edt, B, lp_r, ang, dist8, anyamp, cont, S, ES, K, nsub, Ts,
                  maxst, Xt, Ut, TAUt, YRt, YRDt, FDt, TRUEt, DIAGt, stv, tfv):  # fmt: skip
    """:func:`_run_lanes_body` for N = 6, n = 2 (the paper arm)."""
    return _run_lanes_body(6, 2, 1, G, adt, cdt, rdt, edt, B, lp_r, ang, dist8, anyamp, cont, S,
                           ES, K, nsub, Ts, maxst, Xt, Ut, TAUt, YRt, YRDt, FDt, TRUEt, DIAGt,
                           stv, tfv)  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def run_lanes_any(G, adt, cdt, rdt, edt, B, lp_r, ang, dist8, anyamp, cont, S, ES, K, nsub, Ts,
                  maxst, Xt, Ut, TAUt, YRt, YRDt, FDt, TRUEt, DIAGt, stv, tfv):  # fmt: skip
    """:func:`_run_lanes_body` for any fast arm (sizes read at run time)."""
    return _run_lanes_body(adt[0].N, adt[0].n, ang.shape[0], G, adt, cdt, rdt, edt, B, lp_r,
                           ang, dist8, anyamp, cont, S, ES, K, nsub, Ts, maxst, Xt, Ut, TAUt,
                           YRt, YRDt, FDt, TRUEt, DIAGt, stv, tfv)  # fmt: skip


LANE_KERNELS = (run_lanes_2x2, run_lanes_any)
LANE_KERNELS_UNCACHED = tuple(
    njit(nogil=True, error_model="numpy")(f.py_func) for f in LANE_KERNELS
)
