"""Metrics of a run (pure functions of a SimulationResult; docs/model.md §8, §10)."""

from __future__ import annotations

import numpy as np

from ..sim import SimulationResult
from ..sim.metrics import METRICS, evaluate

#: the run-metric keys of earlier releases, kept beside the registry's names (same values)
#: for this release; read the registry's names (deprecated: removed in the next release)
LEGACY_KEYS = {
    "max_e": "max_abs_e",
    "max_e_late": "max_abs_e_late",
    "max_u": "max_abs_u",
    "max_tip_deflection": "tip_deflection",
}


def _listed(x, n: int):
    return [None] * n if x is None else np.asarray(x, float).tolist()


def run_metrics(res: SimulationResult, settle: float = 2.0) -> dict:
    """The registry's metrics (:mod:`flexarm.sim.metrics`) over [0, T] and [settle, T]:
    ``rms_e``, ``max_abs_e`` (rad, per output; ``_late``: after ``settle``), ``max_abs_u``
    (N m, per joint), ``tip_deflection`` (m, per link), and ``max_delta`` (the largest
    |δ| of any modal coordinate, m), the status and ``t_fail``.

    ``e = y − y_r`` at the controller samples.  For a diverged run the windows end at the
    last finite sample and ``t_fail`` says when it failed; a window that the run never
    reached is reported as None.  The keys of earlier releases (:data:`LEGACY_KEYS`:
    ``max_e``, ``max_e_late``, ``max_u``, and ``max_tip_deflection`` per link) are kept,
    with the same values, for this release.
    """
    t = res.time
    n = res.n
    every = np.ones(t.shape, dtype=bool)
    late = t >= settle - 1e-12
    some = bool(t.size)
    whole = evaluate(res, every, ("rms_e", "max_abs_e", "max_abs_u"))
    after = evaluate(res, late, ("rms_e", "max_abs_e")) if late.any() else None
    tips = tip_deflection(res)
    out = {
        "status": res.status.value,
        "t_fail": res.t_fail,
        "t_end": float(t[-1]) if some else 0.0,
        "rms_e": _listed(whole["rms_e"], n),
        "max_abs_e": _listed(whole["max_abs_e"] if some else None, n),
        "rms_e_late": None if after is None else _listed(after["rms_e"], n),
        "max_abs_e_late": None if after is None else _listed(after["max_abs_e"], n),
        "max_abs_u": _listed(whole["max_abs_u"] if some else None, n),
        "max_delta": float(np.abs(res.q[:, n:]).max())
        if res.q.shape[1] > n and res.q.shape[0]
        else 0.0,
        "tip_deflection": tips,
        "settle": settle,
    }
    for old, new in LEGACY_KEYS.items():
        out[old] = out[new]
    return out


def compare(a: dict, b: dict, late: bool = True) -> dict:
    """Ratios of RMS errors (a / b) per output; < 1 means ``a`` tracks better."""
    key = "rms_e_late" if late else "rms_e"
    if a["status"] != "ok" or b["status"] != "ok" or a[key] is None or b[key] is None:
        return {"ratio": None}
    ra = np.asarray(a[key])
    rb = np.asarray(b[key])
    return {"ratio": (ra / rb).tolist()}


def tip_deflection(res: SimulationResult) -> list[float] | None:
    """max_t |w_i(l_i, t)| = |Σ_j φ_ij(l_i) δ_ij| per link (m) over the whole run (the
    registry's ``tip_deflection``); None for a result without the arm's tip data."""
    w = res.tip_deflection
    if w is None or not w.shape[0]:
        return None
    return METRICS["tip_deflection"](res, np.ones(w.shape[0], dtype=bool)).tolist()
