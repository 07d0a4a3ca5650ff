"""Metrics of a run (pure functions of a SimulationResult; docs/model.md §8, §10)."""

from __future__ import annotations

import numpy as np

from ..sim import SimulationResult


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a**2, axis=0)) if a.shape[0] else np.full(a.shape[1], np.nan)


def run_metrics(res: SimulationResult, settle: float = 2.0) -> dict:
    """RMS and max |e| per output over [0, T] and [settle, T], max |u|, max |δ|, divergence.

    ``e = y − y_r`` at the controller samples.  For a diverged run the windows end at the
    last finite sample and ``t_fail`` says when it failed; a window that the run never
    reached is reported as None.
    """
    e = res.e
    t = res.time
    n = res.n
    late = t >= settle - 1e-12
    out = {
        "status": res.status,
        "t_fail": res.t_fail,
        "t_end": float(t[-1]) if t.size else 0.0,
        "rms_e": _rms(e).tolist(),
        "max_e": np.abs(e).max(axis=0).tolist() if e.shape[0] else [None] * n,
        "rms_e_late": _rms(e[late]).tolist() if late.any() else None,
        "max_e_late": np.abs(e[late]).max(axis=0).tolist() if late.any() else None,
        "max_u": np.abs(res.u).max(axis=0).tolist() if res.u.shape[0] else [None] * n,
        "max_delta": float(np.abs(res.q[:, n:]).max())
        if res.q.shape[1] > n and res.q.shape[0]
        else 0.0,
        "max_tip_deflection": tip_deflection(res),
        "settle": settle,
    }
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
    """max_t |w_i(l_i, t)| = |Σ_j φ_ij(l_i) δ_ij| per link (m), from the result's metadata."""
    w = res.tip_deflection
    if w is None or not w.shape[0]:
        return None
    return np.abs(w).max(axis=0).tolist()
