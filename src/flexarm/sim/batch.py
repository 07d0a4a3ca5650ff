"""`simulate_batch`: many closed loops on every core (threads over the nogil compiled loop).

Each loop is run exactly as :meth:`ClosedLoop.run` runs it alone (the same compiled call on
its own buffers), so the results do not depend on the worker count or the order: bitwise.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _validation as v
from ..errors import ParameterError
from .closed_loop import ClosedLoop
from .result import SimulationResult

KEEP = ("all", "summary")


@dataclass
class RunSummary:
    """What ``simulate_batch(..., keep="summary")`` keeps of a run: status and metrics.

    Metrics are over the samples t_k in ``window`` (s) that the run reached: ``rms_e`` and
    ``max_abs_e`` of e = y − y_r (rad) per output, ``max_abs_u`` (N m) per joint,
    ``tip_deflection`` max |w_i(l_i)| per link (m) and ``max_tip_deflection`` their maximum.
    A window the run never reached gives NaN.
    """

    name: str
    status: str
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

    @property
    def success(self) -> bool:
        return self.status == "ok"


def summarize(res: SimulationResult, window: tuple[float, float] | None = None) -> RunSummary:
    """The :class:`RunSummary` of a result over ``window`` = (t0, t1) s (default (min(2, T), T))."""
    t = res.time
    T = float(res.metadata.get("t_final", t[-1] if t.size else 0.0))
    t0, t1 = window if window is not None else (min(2.0, T), T)
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    n = res.n
    e = res.e[sel]
    nan = np.full(n, np.nan)
    rms = np.sqrt(np.mean(e**2, axis=0)) if e.shape[0] else nan
    mx = np.abs(e).max(axis=0) if e.shape[0] else nan
    mu = np.abs(res.u[sel]).max(axis=0) if e.shape[0] else nan
    w = res.tip_deflection
    tips = np.abs(w[sel]).max(axis=0) if (w is not None and e.shape[0]) else np.full(n, np.nan)
    return RunSummary(
        name=str(res.metadata.get("run", res.metadata.get("controller_name", ""))),
        status=res.status,
        t_fail=res.t_fail,
        message=res.message,
        fail_component=res.fail_component,
        t_end=float(t[-1]) if t.size else 0.0,
        window=(float(t0), float(t1)),
        rms_e=rms,
        max_abs_e=mx,
        max_abs_u=mu,
        tip_deflection=tips,
        max_tip_deflection=float(np.nanmax(tips)) if np.any(np.isfinite(tips)) else float("nan"),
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
    if window is not None:
        w = v.vector("simulate_batch", "window", window, 2, "s")
        if not w[0] <= w[1]:
            raise ParameterError(f"simulate_batch: window must have t0 <= t1 (s), got {w.tolist()}")
        window = (float(w[0]), float(w[1]))

    def one(lp: ClosedLoop):
        res = lp.run(t_final)
        return res if keep == "all" else summarize(res, window)

    if workers == 1 or len(loops) <= 1:
        return [one(lp) for lp in loops]
    with ThreadPoolExecutor(max_workers=min(workers, len(loops))) as ex:
        return list(ex.map(one, loops))
