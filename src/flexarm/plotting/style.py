"""Plot style: colours, line styles and an rcParams context (never changes global state).

Everything the plotting layer draws is drawn inside :func:`style_context`, a
:func:`matplotlib.rc_context`, so the caller's ``matplotlib.rcParams`` are restored on exit.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

import matplotlib

#: Colours by role.  The first method of a comparison is "primary", the second "secondary".
COLORS: dict[str, str] = {
    "reference": "#000000",
    "primary": "#1f5fbf",  # composite learning / with observer
    "secondary": "#d62728",  # error learning / without observer
    "tertiary": "#2ca02c",
    "quaternary": "#9467bd",
    "truth": "#444444",
    "estimate": "#1f5fbf",
    "trail": "#ff7f0e",
    "base": "#333333",
}

#: Colours cycled through the links of an animated arm.
LINK_COLORS: tuple[str, ...] = ("#1f5fbf", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")

#: Line styles of the methods, in the order of :data:`COLORS` roles.
METHOD_LINESTYLES: tuple[str, ...] = ("-", "-.", ":", (0, (5, 1, 1, 1)))

#: Default figure size (inches) and resolution of the saved raster files.
FIGSIZE: tuple[float, float] = (7.0, 5.0)
DPI: int = 150

#: rcParams applied by :func:`style_context`.
RC: dict[str, Any] = {
    "font.size": 10.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 10.0,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.85,
    "xtick.labelsize": 9.0,
    "ytick.labelsize": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "axes.spines.top": True,
    "axes.spines.right": True,
    "figure.dpi": 100,
    "savefig.dpi": DPI,
    "svg.fonttype": "none",
    "mathtext.fontset": "dejavusans",
}

_ROLES = ("primary", "secondary", "tertiary", "quaternary")


def method_style(index: int) -> dict[str, Any]:
    """Colour and line style of the ``index``-th compared method (0-based)."""
    role = _ROLES[index % len(_ROLES)]
    return {"color": COLORS[role], "linestyle": METHOD_LINESTYLES[index % len(METHOD_LINESTYLES)]}


@contextlib.contextmanager
def style_context(overrides: Mapping[str, Any] | None = None) -> Iterator[None]:
    """Apply :data:`RC` (plus ``overrides``) for the duration of the block only."""
    rc = dict(RC)
    if overrides:
        rc.update(overrides)
    with matplotlib.rc_context(rc=rc):
        yield
