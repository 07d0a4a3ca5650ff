"""The rig's overlay figure: a recorded run against the models' predictions.

It takes a :class:`flexarm.rig.data.Run` (the measured signals) and
:class:`flexarm.rig.replay.Prediction` objects (the simulated ones, on the run's time grid)
and never simulates; ``flexarm replay``, ``flexarm identify``'s report and
``python -m flexarm.rig.validation`` call it.
"""

from __future__ import annotations

import math
from pathlib import Path

from .._io import atomic_path
from .figures import close_figure, new_figure
from .style import style_context

__all__ = ["overlay_figure", "save_overlay"]

#: line styles of the predictions, in order (the measured signal is black)
PREDICTION_STYLES = ("C0-", "C3--", "C2:")
DPI = 110


def _signal(obj, key: str, j: int, measured: bool):
    """Column j of the signal ``key`` of a run or a prediction, in the figure's units (deg,
    A); None where it has none (a run without a current channel)."""
    deg = 180.0 / math.pi
    if key == "tip":
        return (obj.hub[:, j] + obj.deflection[:, j]) * deg
    if key == "current":
        c = obj.current_cmd if measured else obj.current
        return None if c is None else c[:, j]
    return getattr(obj, key)[:, j] * deg


def overlay_figure(run, preds):
    """The figure: per stage (columns), hub angle, deflection, tip angle (deg) and, where the
    run or a prediction has it, the commanded current (A); measured in black, each
    prediction in its own style, the reference in grey.  Returns a pyplot-free
    :class:`matplotlib.figure.Figure`."""
    import numpy as np

    s = run.n_stages
    rows = [("hub angle θ_h (deg)", "hub"), ("deflection θ_t (deg)", "deflection"),
            ("tip angle θ_h + θ_t (deg)", "tip")]  # fmt: skip
    has_i = run.current_cmd is not None or any(np.any(np.isfinite(p.current)) for p in preds)
    if has_i:
        rows.append(("current command (A)", "current"))
    with style_context():
        fig, axes = new_figure(len(rows), s, figsize=(6.5 * s, 2.2 * len(rows)))
        for j in range(s):
            for r, (label, key) in enumerate(rows):
                ax = axes[r, j]
                m = _signal(run, key, j, True)
                if m is not None:
                    ax.plot(run.time, m, "k-", lw=1.2, label="measured")
                for p, style in zip(preds, PREDICTION_STYLES, strict=False):
                    v = _signal(p, key, j, False)
                    if v is not None:
                        ax.plot(p.time, v, style, lw=1.0, label=p.label)
                if key in ("hub", "tip"):
                    ax.plot(run.time, run.reference[:, j] * (180.0 / math.pi), color="0.6",
                            lw=0.8, label="reference")  # fmt: skip
                ax.set_ylabel(label)
                ax.grid(alpha=0.3)
            axes[0, j].set_title(f"{run.name}: stage {j + 1}")
            axes[-1, j].set_xlabel("time (s)")
        axes[0, 0].legend(fontsize=7, loc="best")
    return fig


def save_overlay(run, preds, path) -> Path:
    """:func:`overlay_figure` written to ``path`` (its suffix the format; atomically)."""
    path = Path(path)
    fig = overlay_figure(run, preds)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=DPI)
    finally:
        close_figure(fig)
    return path
