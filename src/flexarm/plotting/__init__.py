"""Plotting layer: the paper's figures and arm animations from simulation results.

The only part of flexarm that imports matplotlib.  It takes
:class:`~flexarm.sim.result.SimulationResult` objects and never simulates.  Figures are
pyplot-free :class:`matplotlib.figure.Figure` objects on an Agg canvas (no display needed),
and rcParams are changed only inside :func:`style_context`.
"""

from .animation import animate_arm
from .figures import (
    CASES,
    METHOD_LABELS,
    case_figures,
    close_figure,
    format_time,
    new_figure,
    save_figures,
)
from .style import COLORS, style_context

__all__ = [
    "CASES",
    "COLORS",
    "METHOD_LABELS",
    "animate_arm",
    "case_figures",
    "close_figure",
    "format_time",
    "new_figure",
    "save_figures",
    "style_context",
]
