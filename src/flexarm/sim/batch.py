"""`simulate_batch`: many closed loops on every core (threads over the nogil compiled loop).

Each loop is run exactly as :meth:`ClosedLoop.run` runs it alone (the same compiled call on
its own buffers), so the results do not depend on the worker count or the order: bitwise.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from .. import _validation as v
from .._simd import LANES
from ..control._registry import is_cacheable
from ..errors import ParameterError
from ..status import Status
from . import _lanes
from . import metrics as _metrics
from .closed_loop import ClosedLoop, check_memory
from .result import SimulationResult

KEEP = ("all", "summary")


@dataclass
class RunSummary:
    """What ``simulate_batch(..., keep="summary")`` keeps of a run: status and metrics.

    Metrics are over the samples t_k in ``window`` (s) that the run reached, as the metric
    registry defines them (:mod:`flexarm.sim.metrics`): ``rms_e`` and ``max_abs_e`` of
    e = y − y_r (rad) per output, ``max_abs_u`` (N m) per joint, ``tip_deflection`` max
    |w_i(l_i)| per link (m) and ``max_tip_deflection`` their maximum; ``metrics`` holds
    them all by name (with any metric added by ``register_metric``, in ``extra``).
    The window lies inside the run and holds a sample (checked), so a run with status
    ``ok`` has finite metrics; a run that diverged before the window gives NaN (its status
    and message say why).
    """

    name: str
    status: Status
    t_fail: float | None
    message: str
    fail_component: str | None
    t_end: float
    window: tuple[float, float]
    rms_e: np.ndarray
    max_abs_e: np.ndarray
    max_abs_u: np.ndarray
    tip_deflection: np.ndarray
    max_tip_deflection: float
    metadata: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "ok"

    @property
    def metrics(self) -> dict[str, Any]:
        """Every registered metric (:mod:`flexarm.sim.metrics`) by name: the built-in
        ones (also attributes) and those added with ``register_metric``."""
        return {**{k: getattr(self, k) for k in _metrics.BUILTIN}, **self.extra}


def check_window(who: str, window, t_final: float, Ts=()) -> tuple[float, float]:
    """``window`` = (t0, t1) s as floats, refused with a named error unless
    0 <= t0 <= t1 <= t_final and it holds a sample instant t_k = k·Ts for each Ts given
    (one per loop)."""
    w = v.vector(who, "window", window, 2, "s")
    t0, t1 = float(w[0]), float(w[1])
    tol = 1e-12 * max(1.0, abs(t_final))
    got = f"got window=[{t0:g}, {t1:g}]"
    if t0 < -tol:
        raise ParameterError(f"{who}: window must satisfy 0 <= t0 <= t1 (s), {got}: t0 < 0")
    if t0 > t1:
        raise ParameterError(f"{who}: window must satisfy 0 <= t0 <= t1 (s), {got}: t0 > t1")
    if t1 > t_final + tol:
        raise ParameterError(
            f"{who}: window must lie inside the run, t1 <= t_final = {t_final:g} s, {got} "
            "(past the run's end: its metrics would be undefined)"
        )
    first: dict[float, int] = {}
    for i, ts in enumerate(Ts):
        first.setdefault(float(ts), i)
    for ts, i in first.items():
        k0 = math.ceil(t0 / ts - 1e-9)
        if k0 * ts > t1 + 1e-9 * ts:
            raise ParameterError(
                f"{who}: window must hold a sample instant t_k = k·Ts of every run, {got} "
                f"holds none of loops[{i}] (Ts = {ts:g} s)"
            )
    return t0, t1


def summarize(res: SimulationResult, window: tuple[float, float] | None = None) -> RunSummary:
    """The :class:`RunSummary` of a result over ``window`` = (t0, t1) s (default (min(2, T), T)).

    The window must lie inside the run (0 <= t0 <= t1 <= T) and, for a run that did not
    diverge, hold a sample: a named error otherwise, never status ``ok`` with NaN metrics."""
    t = res.time
    T = float(res.metadata.get("t_final", t[-1] if t.size else 0.0))
    if window is None:
        t0, t1 = (min(2.0, T), T)
    else:
        t0, t1 = check_window("summarize", window, T)
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if res.status == "ok" and not np.any(sel):
        raise ParameterError(
            f"summarize: window=[{t0:g}, {t1:g}] s holds no sample of the run (t = 0 .. "
            f"{float(t[-1]) if t.size else 0.0:g} s): its metrics would be undefined"
        )
    values = _metrics.evaluate(res, sel)
    return RunSummary(
        name=str(res.metadata.get("run", res.metadata.get("controller_name", ""))),
        status=res.status,
        t_fail=res.t_fail,
        message=res.message,
        fail_component=res.fail_component,
        t_end=float(t[-1]) if t.size else 0.0,
        window=(float(t0), float(t1)),
        **{k: values[k] for k in _metrics.BUILTIN},
        extra={k: x for k, x in values.items() if k not in _metrics.BUILTIN},
        metadata=res.metadata,
    )


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def simulate_batch(
    loops,
    t_final: float,
    *,
    workers: int | None = None,
    keep: str = "all",
    window: tuple[float, float] | None = None,
) -> list:
    """Run every :class:`ClosedLoop` of ``loops`` for ``t_final`` (s), in parallel threads.

    Returns a list in input order: :class:`SimulationResult` (``keep="all"``) or
    :class:`RunSummary` (``keep="summary"``: metrics over ``window``, signals dropped, so
    that 10⁵ runs fit in memory).  Bitwise identical to ``loop.run(t_final)`` one by one,
    whatever ``workers`` (default: every core) or the order.  Loops may differ in arm
    (payload, stiffness, damping, lengths), controller and gains.  Each loop object must
    appear once (it holds its own state).

    Loops that share the arm's shape, the law's type, Ts and the RK4 sub-steps run in
    lockstep groups of up to eight (:mod:`flexarm.sim._lanes`: their plants as one vector
    computation, each lane bitwise its loop alone); the others run one by one.
    """
    loops = list(loops)
    for i, lp in enumerate(loops):
        if not isinstance(lp, ClosedLoop):
            raise TypeError(
                f"simulate_batch: loops[{i}] must be a ClosedLoop, got {type(lp).__name__}"
            )
    if len({id(lp) for lp in loops}) != len(loops):
        raise ParameterError(
            "simulate_batch: a ClosedLoop appears twice in loops (it has one state)"
        )
    v.choice("simulate_batch", "keep", keep, KEEP)
    if workers is None:
        workers = default_workers()
    else:
        workers = v.integer("simulate_batch", "workers", workers, 1, 4096)
    T = v.positive("simulate_batch", "t_final", t_final, "s")
    if window is not None:
        if keep != "summary":
            raise ParameterError(
                f"simulate_batch: window applies to keep='summary' only, got keep={keep!r} "
                "with window; keep='all' returns whole results (take metrics over a window "
                "with flexarm.sim.summarize(result, window))"
            )
        window = check_window("simulate_batch", window, T, [lp.sample_period for lp in loops])

    tasks = _plan(loops, workers)
    _check_batch_memory(loops, tasks, T, workers, keep)

    def one(task: list[int]):
        res = _run_lanes([loops[i] for i in task], t_final, views=keep == "summary")
        return res if keep == "all" else [summarize(r, window) for r in res]

    if workers == 1 or len(tasks) <= 1:
        done = [one(task) for task in tasks]
    else:
        with ThreadPoolExecutor(max_workers=min(workers, len(tasks))) as ex:
            done = list(ex.map(one, tasks))
    out: list = [None] * len(loops)
    for task, res in zip(tasks, done, strict=True):
        for i, r in zip(task, res, strict=True):
            out[i] = r
    return out


def _check_batch_memory(loops, tasks, t_final: float, workers: int, keep: str) -> None:
    """Refuse, before any run, a batch whose logs cannot fit in memory: every result with
    keep="all"; the logs of the tasks that run at once with keep="summary"."""
    if not loops:
        return

    def need(lp: ClosedLoop, lanes: int = 1) -> float:
        rows = math.floor(t_final / lp.sample_period + 0.5) + 1.0
        return rows * lp._row_bytes() * lanes

    per_task = sorted(
        (need(loops[t[0]], LANES) if len(t) > 1 else need(loops[t[0]]) for t in tasks),
        reverse=True,
    )
    at_once = sum(per_task[: max(1, min(workers, len(tasks)))])
    if keep == "all":
        total = at_once + sum(need(lp) for lp in loops)  # the results, and the logs running
        what = f"{len(loops)} runs of t_final={t_final:g} s kept whole (keep='all')"
    else:
        total = at_once
        what = (
            f"the logs of {min(workers, len(tasks))} runs or lockstep groups at once "
            f"(t_final={t_final:g} s)"
        )
    check_memory("simulate_batch", what, total)


# ------------------------------------------------------------------ lockstep lanes
def _lane_key(lp: ClosedLoop):
    """What loops must share to run in lockstep (:mod:`flexarm.sim._lanes`), or None when
    the loop cannot (the Python path, an arm without the fast kernel, or joint friction,
    whose stick band the lanes do not have)."""
    if not lp.compiled or (lp._fx is not None and lp._fx.fric_on):
        return None
    ad = lp.arm.data
    if not (ad.fast and ad.gravity == 0.0):
        return None
    cd = lp.controller.data
    law = lp._law
    return (
        numba.typeof(cd),
        numba.typeof(ad),
        ad.n,
        ad.N,
        ad.ang.tobytes(),
        ad.lp_r.tobytes(),
        float(lp.sample_period),
        int(lp.nsub),
        bool(cd.uin_continuous),
        law.n_diag,
        law.n_truth,
        np.shape(lp._s),
    )


def _plan(loops, workers: int) -> list[list[int]]:
    """Indices of ``loops`` in tasks: lockstep groups of up to LANES loops with equal keys
    (balanced so that every worker gets work), and single loops for the rest."""
    by_key: dict = {}
    tasks: list[list[int]] = []
    for i, lp in enumerate(loops):
        key = _lane_key(lp)
        if key is None:
            tasks.append([i])
        else:
            by_key.setdefault(key, []).append(i)
    for idx in by_key.values():
        count = -(-len(idx) // LANES)  # groups: a multiple of the workers, when there are enough
        count = min(len(idx), -(-count // workers) * workers)
        size, extra = divmod(len(idx), count)
        j = 0
        for g in range(count):
            step = size + (g < extra)
            tasks.append(idx[j : j + step])
            j += step
    return tasks


def _writable(rd):
    """A reference's data with a writable table (one numba type for every lane's)."""
    return rd if rd.table.flags.writeable else rd._replace(table=rd.table.copy())


def _run_lanes(group: list[ClosedLoop], t_final: float, views: bool = False) -> list:
    """``[lp.run(t_final) for lp in group]``, bitwise, as one lockstep run (``views``: results
    on the loops' buffers, without diagnostics, for a summary taken at once)."""
    if len(group) == 1:
        lp = group[0]
        lp._advance(lp._start_run(t_final), final=True)
        return [lp._result(views)]
    G = len(group)
    Ks = [lp._start_run(t_final, buffers=False) for lp in group]  # every loop reset
    K = Ks[0]  # one Ts in a group
    rows = K + 1
    # the logs of all lanes, one array per signal; each loop's buffers are its lane's rows
    widths = group[0]._widths()
    logs = {key: np.zeros((LANES, rows, w)) for key, w in widths.items()}
    for ln, lp in enumerate(group):
        lp._bufs = {key: a[ln] for key, a in logs.items()}
        lp._cap = rows
    lanes = group + [group[0]] * (LANES - G)
    lp0 = group[0]
    ad0 = lp0.arm.data
    N, n, na = ad0.N, ad0.n, ad0.ang.shape[0]
    nl = N * (N + 1) // 2
    nblk = ad0.lp_r.shape[0]
    o = _lanes.slot_offsets(N, n, na)
    B = np.zeros(LANES * _lanes.slot_count(N, n, na, nblk))
    Bv = B.reshape(-1, LANES)  # slot, lane
    dist8 = np.zeros((4, LANES))
    S = np.zeros((LANES, 2, np.size(lp0._s)))
    maxst = np.zeros(LANES)
    nkd = n * (N - n)
    for ln, lp in enumerate(lanes):
        ad, cd, dd = lp.arm.data, lp.controller.data, lp._dd
        Bv[o.XC : o.XC + 2 * N, ln] = lp._x
        Bv[o.KDL : o.KDL + nkd, ln] = np.asarray(cd.k_delta, dtype=float).ravel()
        Bv[o.KDD : o.KDD + nkd, ln] = np.asarray(cd.k_delta_dot, dtype=float).ravel()
        Bv[o.MASK : o.MASK + n, ln] = dd.mask
        Bv[o.KS : o.KS + N, ln] = ad.K
        Bv[o.DS : o.DS + N, ln] = ad.D
        Bv[o.LPC : o.LPC + nblk * nl, ln] = ad.lp_c.ravel()
        Bv[o.FDV, ln] = dd.offset
        dist8[:, ln] = (dd.offset, dd.amplitude, dd.omega, dd.phase)
        S[ln, 0] = lp._s
        maxst[ln] = lp.max_state
    anyamp = bool(np.any(dist8[1, :G] != 0.0))
    # the plant effects, per lane (each loop's own record and state, as it runs alone)
    eds = tuple(lp._effects_data(rows) for lp in lanes)
    ES = np.zeros((LANES, max(1, max(lp._es.shape[0] for lp in lanes))))
    for ln, lp in enumerate(lanes):
        ES[ln, : lp._es.shape[0]] = lp._es
    stv = np.zeros((4, LANES), dtype=np.int64)
    tfv = np.zeros(LANES)
    twin = (
        _lanes.LANE_KERNELS if is_cacheable(lp0.controller.data) else _lanes.LANE_KERNELS_UNCACHED
    )
    kern = twin[0] if (N, n, na) == (6, 2, 1) else twin[1]
    kern(
        G,
        tuple(lp._law_ad for lp in lanes),  # the lanes' laws' arms (the plants are in B)
        tuple(lp.controller.data for lp in lanes),
        tuple(_writable(lp._rd(rows)) for lp in lanes),
        eds,
        B,
        ad0.lp_r,
        ad0.ang,
        dist8,
        anyamp,
        bool(lp0.controller.data.uin_continuous),
        S,
        ES,
        K,
        lp0.nsub,
        lp0.sample_period,
        maxst,
        logs["X"],
        logs["U"],
        logs["TAU"],
        logs["YR"],
        logs["YRD"],
        logs["FD"],
        logs["TRUE"],
        logs["DIAG"],
        stv,
        tfv,
    )
    out = []
    for ln, lp in enumerate(group):
        x = Bv[o.XC : o.XC + 2 * N, ln].copy()
        s = S[ln, stv[3, ln]].copy()
        es = ES[ln, : lp._es.shape[0]].copy()
        lp._apply(0, K, (x, s, stv[0, ln], stv[1, ln], stv[2, ln], tfv[ln], x.copy(), es))
        out.append(lp._result(views))
    return out
