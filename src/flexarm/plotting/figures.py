"""The paper's figures 4–11 from :class:`~flexarm.sim.result.SimulationResult` objects.

Figures are plain :class:`matplotlib.figure.Figure` objects on an Agg canvas: no pyplot,
no GUI, no global figure registry, and the rcParams are only changed inside
:func:`~flexarm.plotting.style.style_context`.  This module takes results and never
simulates.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._io import atomic_path
from .style import COLORS, DPI, FIGSIZE, method_style, style_context

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..sim.result import SimulationResult

__all__ = [
    "CASES",
    "METHOD_LABELS",
    "case_figures",
    "close_figure",
    "format_time",
    "new_figure",
    "save_figures",
]


@dataclass(frozen=True)
class CaseSpec:
    """Which results a case compares and how its figures are named."""

    methods: tuple[tuple[str, str], ...]  # (results key, legend label), in plotting order
    tracking: tuple[str, ...]  # names of the tracking figures of links 1, 2, ...
    inputs: str
    extra: str  # "fig7_nn_weights" (case 1) or "fig11_disturbance" (case 2)


CASES: dict[int, CaseSpec] = {
    1: CaseSpec(
        methods=(
            ("composite", "Composite Learning"),
            ("error", "Error Learning"),
            ("lqr", "LQR (linearised model)"),
        ),
        tracking=("fig4_link1", "fig5_link2"),
        inputs="fig6_inputs",
        extra="fig7_nn_weights",
    ),
    2: CaseSpec(
        methods=(
            ("observer", "With observer"),
            ("no_observer", "Without observer"),
            ("lqr", "LQR (linearised model)"),
        ),
        tracking=("fig8_link1", "fig9_link2"),
        inputs="fig10_inputs",
        extra="fig11_disturbance",
    ),
}

#: Legend label of every known results key.
METHOD_LABELS: dict[str, str] = {k: lab for spec in CASES.values() for k, lab in spec.methods}

TIME_LABEL = "Time (s)"
# a diverged curve whose range exceeds the others' by this factor is clipped from view
_CLIP_FACTOR = 5.0


# --------------------------------------------------------------------------- series
@dataclass
class _Series:
    key: str
    label: str
    res: Any  # SimulationResult
    k: int  # rows to plot: [0, k)
    style: dict[str, Any]
    diverged: bool
    t_fail: float | None

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.res.time, dtype=float)[: self.k]

    def rows(self, arr) -> np.ndarray:
        return np.asarray(arr, dtype=float)[: self.k]

    def diag(self, name: str) -> np.ndarray | None:
        d = getattr(self.res, "diagnostics", None) or {}
        if name not in d:
            return None
        return np.asarray(d[name], dtype=float)[: self.k]

    @property
    def failure_note(self) -> str:
        if self.diverged and self.t_fail is not None:
            return f"diverged at t = {format_time(self.t_fail)} s"
        return "diverged" if self.diverged else ""

    @property
    def legend(self) -> str:
        return f"{self.label} ({self.failure_note})" if self.diverged else self.label


def format_time(t: float) -> str:
    """A time in s for a label: 3 decimals, trailing zeros dropped (0.148, 5.99, 6)."""
    return f"{t:.3f}".rstrip("0").rstrip(".")


_REQUIRED = ("time", "y", "y_ref", "u")


def _check_result(key: str, res) -> tuple[int, int]:
    """(K, n) of a result, after checking the arrays the figures use."""
    missing = [a for a in (*_REQUIRED, "status") if not hasattr(res, a)]
    if missing:
        raise TypeError(
            f"case_figures: results[{key!r}] must be a SimulationResult, got "
            f"{type(res).__name__} (missing {', '.join(missing)})"
        )
    time = np.asarray(res.time)
    if time.ndim != 1:
        raise ValueError(f"case_figures: results[{key!r}].time must be 1-D, got shape {time.shape}")
    K = time.shape[0]
    y = np.asarray(res.y)
    if y.ndim != 2 or y.shape[0] != K:
        raise ValueError(
            f"case_figures: results[{key!r}].y must have shape ({K}, n), got {y.shape}"
        )
    n = y.shape[1]
    for name in ("y_ref", "u"):
        a = np.asarray(getattr(res, name))
        if a.shape != (K, n):
            raise ValueError(
                f"case_figures: results[{key!r}].{name} must have shape ({K}, {n}), got {a.shape}"
            )
    return K, n


def _rows_to_plot(res, K: int) -> tuple[int, bool, float | None]:
    """Number of rows to draw, whether the run diverged, and its failure time."""
    diverged = getattr(res, "status", "ok") != "ok"
    if not diverged:
        return K, False, None
    time = np.asarray(res.time, dtype=float)
    t_fail = getattr(res, "t_fail", None)
    if t_fail is not None and math.isfinite(float(t_fail)):
        t_fail = float(t_fail)
        k = int(np.searchsorted(time, t_fail + 1e-9 * max(1.0, abs(t_fail)), side="right"))
        return k, True, t_fail
    # no failure time recorded: stop at the last finite output sample
    finite = np.all(np.isfinite(np.asarray(res.y, dtype=float)), axis=1)
    k = int(np.flatnonzero(finite)[-1]) + 1 if finite.any() else 0
    return k, True, (float(time[k - 1]) if k else None)


def _series(results: Mapping[str, Any], spec: CaseSpec, case: int) -> tuple[list[_Series], int]:
    if not isinstance(results, Mapping):
        raise TypeError(
            "case_figures: results must be a dict of SimulationResult, got "
            f"{type(results).__name__}"
        )
    known = [k for k, _ in spec.methods]
    unknown = [k for k in results if k not in known]
    if unknown:
        raise ValueError(
            f"case_figures: case {case} compares {known}; unexpected results key(s) {unknown}"
        )
    present = [(k, lab) for k, lab in spec.methods if k in results]
    if not present:
        raise ValueError(f"case_figures: case {case} needs results for at least one of {known}")
    out: list[_Series] = []
    n_seen: int | None = None
    for idx, (key, label) in enumerate(spec.methods):
        if key not in results:
            continue
        res = results[key]
        K, n = _check_result(key, res)
        if n_seen is not None and n != n_seen:
            raise ValueError(
                f"case_figures: results have different numbers of links ({n_seen} and {n})"
            )
        n_seen = n
        k, div, tf = _rows_to_plot(res, K)
        out.append(_Series(key, label, res, k, method_style(idx), div, tf))
    assert n_seen is not None
    return out, n_seen


def _reference(series: list[_Series]) -> tuple[np.ndarray, np.ndarray]:
    """Time and y_ref of the longest run (preferring one that did not diverge)."""
    best = max(series, key=lambda s: (not s.diverged, len(s.res.time)))
    return np.asarray(best.res.time, dtype=float), np.asarray(best.res.y_ref, dtype=float)


def _time_span(series: list[_Series], t_ref: np.ndarray) -> tuple[float, float] | None:
    """x range: every run's samples and failure time (a failure between samples is shown)."""
    ts = [t_ref, *(np.asarray(s.res.time, dtype=float) for s in series)]
    ts += [np.array([s.t_fail]) for s in series if s.t_fail is not None]
    ts = [t[np.isfinite(t)] for t in ts]
    ts = [t for t in ts if t.size]
    if not ts:
        return None
    lo, hi = min(t.min() for t in ts), max(t.max() for t in ts)
    if hi <= lo:
        return None
    if any(s.diverged for s in series):  # keep a failure marker off the right spine
        hi = hi + 0.015 * (hi - lo)
    return float(lo), float(hi)


# --------------------------------------------------------------------------- helpers
def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=None, sharex: bool = True):
    """A pyplot-free Figure on an Agg canvas with constrained layout, and its axes array."""
    fig = Figure(figsize=figsize or FIGSIZE, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def _finite(arrs: Iterable[np.ndarray]) -> np.ndarray:
    parts = [np.asarray(a, dtype=float).ravel() for a in arrs]
    parts = [p[np.isfinite(p)] for p in parts]
    return np.concatenate(parts) if parts else np.zeros(0)


def _axis_note(ax: Axes, text: str) -> None:
    """A small italic note in the lower right corner of an axis."""
    ax.text(
        0.99,
        0.03,
        text,
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize="small",
        color="0.3",
        style="italic",
    )


def _robust_ylim(ax: Axes, regular: list[np.ndarray], diverged: list[np.ndarray]) -> None:
    """Keep a diverged curve that blows up from squashing the others: clip it from view."""
    base = _finite(regular)
    div = _finite(diverged)
    if base.size == 0 or div.size == 0:
        return
    lo, hi = float(base.min()), float(base.max())
    span = hi - lo
    if span <= 0:
        span = max(abs(hi), 1e-12)
    if div.min() < lo - _CLIP_FACTOR * span or div.max() > hi + _CLIP_FACTOR * span:
        ax.set_ylim(lo - 0.6 * span, hi + 0.6 * span)
        _axis_note(ax, "diverged curve clipped")


def _mark_divergence(axes: Iterable[Axes], series: list[_Series]) -> None:
    for s in series:
        if s.diverged and s.t_fail is not None:
            for ax in axes:
                ax.axvline(
                    s.t_fail, color=s.style["color"], linestyle="--", linewidth=1.0, alpha=0.8
                )


def _finish(fig: Figure, axes, caption: str, title: str, span) -> None:
    """x range, time label, one figure legend below the axes (labels of every axis), title."""
    for ax in np.ravel(axes):
        if span is not None:
            ax.set_xlim(*span)
    np.ravel(axes)[-1].set_xlabel(TIME_LABEL)
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        # as many columns as fit the figure's width (about 100 characters at this size)
        ncol = len(handles)
        while ncol > 1 and sum(len(_plain(lab)) + 8 for lab in labels[:ncol]) > 100:
            ncol -= 1
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, frameon=False)
    fig.suptitle(f"{title} — {caption}" if title else caption)


def _plain(label: str) -> str:
    """Roughly the printed text of a label with mathtext (for sizing the legend)."""
    out = label
    for tok in ("$", "\\mathrm", "\\hat", "\\ddot", "{", "}", "_", "^", "\\"):
        out = out.replace(tok, "")
    return out


def _no_data(ax: Axes, what: str) -> None:
    ax.text(
        0.5,
        0.5,
        f"{what} not recorded",
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
        style="italic",
    )


# --------------------------------------------------------------------------- figures
def _tracking_figure(series, i: int, t_ref, y_ref, span, title: str, link_label: str) -> Figure:
    fig, axes = new_figure(2, 1)
    ax_y, ax_e = axes[:, 0]
    j = i + 1
    # drawn above the outputs, so it stays visible where they track it closely
    ax_y.plot(
        t_ref,
        y_ref[:, i],
        color=COLORS["reference"],
        linestyle="--",
        linewidth=1.1,
        label=f"Reference $y_{{r{j}}}$",
        zorder=3,
    )
    for s in series:
        ax_y.plot(s.t, s.rows(s.res.y)[:, i], label=s.legend, **s.style)
        ax_e.plot(s.t, s.rows(s.res.y)[:, i] - s.rows(s.res.y_ref)[:, i], label=s.legend, **s.style)
    ax_e.axhline(0.0, color="0.5", linewidth=0.6)
    ax_y.set_ylabel(f"$y_{{{j}}}$ (rad)")
    ax_e.set_ylabel(f"$e_{{{j}}} = y_{{{j}}} - y_{{r{j}}}$ (rad)")
    ax_y.set_title(f"Output of {link_label}", loc="left", fontsize="medium")
    ax_e.set_title("Tracking error", loc="left", fontsize="medium")
    reg = [s for s in series if not s.diverged]
    div = [s for s in series if s.diverged]
    _robust_ylim(
        ax_y,
        [y_ref[:, i]] + [s.rows(s.res.y)[:, i] for s in reg],
        [s.rows(s.res.y)[:, i] for s in div],
    )
    _robust_ylim(
        ax_e,
        [s.rows(s.res.y)[:, i] - s.rows(s.res.y_ref)[:, i] for s in reg],
        [s.rows(s.res.y)[:, i] - s.rows(s.res.y_ref)[:, i] for s in div],
    )
    _mark_divergence(axes[:, 0], series)
    _finish(fig, axes, f"Tracking response of {link_label}", title, span)
    return fig


def _per_link_figure(series, n: int, span, title: str, caption: str, getter, ylabel, what: str):
    """One axis per link; ``getter(series) -> (rows, n) array or None``."""
    fig, axes = new_figure(n, 1, figsize=(FIGSIZE[0], max(FIGSIZE[1], 1.9 * n + 1.2)))
    cols = axes[:, 0]
    data = [(s, getter(s)) for s in series]
    for i, ax in enumerate(cols):
        got = False
        for s, arr in data:
            if arr is None or arr.ndim != 2 or arr.shape[1] <= i:
                continue
            ax.plot(s.t[: arr.shape[0]], arr[:, i], label=s.legend, **s.style)
            got = True
        if not got:
            _no_data(ax, what)
        ax.set_ylabel(ylabel(i + 1))
        _robust_ylim(
            ax,
            [a[:, i] for s, a in data if a is not None and not s.diverged and a.shape[1] > i],
            [a[:, i] for s, a in data if a is not None and s.diverged and a.shape[1] > i],
        )
    _mark_divergence(cols, series)
    _finish(fig, axes, caption, title, span)
    return fig


def _clip_initial_transient(ax: Axes, t: np.ndarray, curves: list[np.ndarray]) -> None:
    """Scale the axis to the curves after their first 2 % (the start-up spike of ÿ at t = 0
    would otherwise flatten everything); say so on the axis."""
    if not curves or t.size < 50:
        return
    k0 = max(1, int(0.02 * t.size))
    late = _finite([c[k0:] for c in curves])
    full = _finite(curves)
    if late.size == 0:
        return
    lo, hi = float(late.min()), float(late.max())
    span = max(hi - lo, 1e-9 * max(1.0, abs(hi)))
    if full.min() < lo - 2 * span or full.max() > hi + 2 * span:
        ax.set_ylim(lo - 0.3 * span, hi + 0.3 * span)
        _axis_note(ax, "initial transient clipped")


def _disturbance_figure(series, n: int, span, title: str) -> Figure:
    """Fig. 11: D̂_i of the observer run against the true lumped unknown it estimates."""
    fig, axes = new_figure(n, 1, figsize=(FIGSIZE[0], max(FIGSIZE[1], 1.9 * n + 1.2)))
    cols = axes[:, 0]
    with_obs = [s for s in series if s.key == "observer"]
    src = with_obs[0] if with_obs else series[0]
    est = src.diag("observer_estimate")
    true = src.diag("true_unknown")
    note = f"{src.label.lower()}, {src.failure_note}" if src.diverged else src.label.lower()
    for i, ax in enumerate(cols):
        j = i + 1
        if true is not None and true.shape[1] > i:
            ax.plot(
                src.t[: true.shape[0]],
                true[:, i],
                color=COLORS["truth"],
                linewidth=1.0,
                label="True lumped unknown $\\ddot{y}_i - (B u_{\\mathrm{ex}})_i$",
            )
        if est is not None and est.shape[1] > i:
            ax.plot(
                src.t[: est.shape[0]],
                est[:, i],
                color=COLORS["estimate"],
                linestyle="--",
                linewidth=1.5,
                label=f"Estimate $\\hat{{D}}_i$ ({note})",
            )
        if (true is None or true.shape[1] <= i) and (est is None or est.shape[1] <= i):
            _no_data(ax, "observer_estimate / true_unknown")
        else:
            _clip_initial_transient(
                ax, src.t, [a[:, i] for a in (true, est) if a is not None and a.shape[1] > i]
            )
        ax.set_ylabel(f"$\\hat{{D}}_{{{j}}}$ (rad/s$^2$)")
    if src.diverged and src.t_fail is not None:
        for ax in cols:
            ax.axvline(
                src.t_fail, color=src.style["color"], linestyle="--", linewidth=1.0, alpha=0.8
            )
    _finish(fig, axes, "Disturbance estimation", title, span)
    return fig


def case_figures(
    results: Mapping[str, SimulationResult], case: int, title: str = ""
) -> dict[str, Figure]:
    """The paper's figures for one case, by name.

    Parameters
    ----------
    results
        Case 1: ``{"composite": ..., "error": ...}``; case 2: ``{"observer": ...,
        "no_observer": ...}``.  A missing method is left out of the plots; an unknown key is
        an error.  Runs may have different lengths (a diverged run is shorter: its curves
        end at ``t_fail``, marked by a dashed vertical line and in its legend entry).
    case
        1 or 2.
    title
        Prefix of every figure's title (e.g. the scenario name).

    Returns
    -------
    dict of :class:`matplotlib.figure.Figure`
        Case 1: ``fig4_link1``, ``fig5_link2``, ``fig6_inputs``, ``fig7_nn_weights``;
        case 2: ``fig8_link1``, ``fig9_link2``, ``fig10_inputs``, ``fig11_disturbance``.
        One tracking figure per link: links beyond the second are ``tracking_link3``, ...
        (an arm with one link has no ``fig5``/``fig9``).
    """
    if isinstance(case, bool) or case not in CASES:
        raise ValueError(f"case_figures: case must be 1 or 2, got {case!r}")
    if not isinstance(title, str):
        raise TypeError(f"case_figures: title must be a str, got {type(title).__name__}")
    spec = CASES[case]
    series, n = _series(results, spec, case)
    t_ref, y_ref = _reference(series)
    span = _time_span(series, t_ref)
    figs: dict[str, Figure] = {}
    with style_context():
        for i in range(n):
            name = spec.tracking[i] if i < len(spec.tracking) else f"tracking_link{i + 1}"
            figs[name] = _tracking_figure(series, i, t_ref, y_ref, span, title, f"link {i + 1}")
        figs[spec.inputs] = _per_link_figure(
            series,
            n,
            span,
            title,
            "Control input",
            lambda s: s.rows(s.res.u),
            lambda j: f"$u_{{{j}}}$ (N·m)",
            "u",
        )
        if case == 1:
            figs[spec.extra] = _per_link_figure(
                series,
                n,
                span,
                title,
                "NN weights",
                lambda s: s.diag("omega_norm"),
                lambda j: f"$\\|\\hat{{\\omega}}_{{{j}}}\\|$ (rad/s$^2$)",
                "omega_norm",
            )
        else:
            figs[spec.extra] = _disturbance_figure(series, n, span, title)
    return figs


# --------------------------------------------------------------------------- saving
_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}


def _formats(formats: str | Sequence[str]) -> list[str]:
    if isinstance(formats, str):
        formats = (formats,)
    supported = FigureCanvasAgg.get_supported_filetypes()
    out: list[str] = []
    for f in formats:
        if not isinstance(f, str):
            raise TypeError(f"save_figures: formats must be strings, got {f!r}")
        f = f.lower().lstrip(".")
        if f not in supported:
            raise ValueError(
                f"save_figures: unsupported format {f!r}; choose from {sorted(supported)}"
            )
        if f not in out:
            out.append(f)
    if not out:
        raise ValueError("save_figures: formats is empty")
    return out


def _check_name(name) -> str:
    if (
        not isinstance(name, str)
        or not name
        or name in (".", "..")
        or "/" in name
        or "\\" in name
        or name != name.strip()
        or "\0" in name
    ):
        raise ValueError(f"save_figures: figure name {name!r} is not a plain file name")
    return name


def close_figure(fig: Figure) -> None:
    """Release a figure: pyplot's registry drops it if it is managed there.

    A pyplot-free figure (as made here) holds no global state; it is freed with its last
    reference.
    """
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None and getattr(fig.canvas, "manager", None) is not None:
        pyplot.close(fig)


def save_figures(
    figs: Mapping[str, Figure],
    out_dir: str | os.PathLike,
    formats: str | Sequence[str] = ("png", "pdf"),
    *,
    dpi: float = DPI,
    close: bool = True,
) -> list[Path]:
    """Write every figure as ``out_dir/<name>.<format>`` (atomically) and close it.

    Returns the written paths, figure by figure in the order of ``figs``, and format by
    format within a figure.  Each file is written to a temporary file in ``out_dir`` and
    moved into place with :func:`os.replace`, so a reader never sees a partial file.
    """
    if not isinstance(figs, Mapping):
        raise TypeError(
            f"save_figures: figs must be a dict of name -> Figure, got {type(figs).__name__}"
        )
    fmts = _formats(formats)
    out = Path(out_dir)
    items = [(_check_name(name), fig) for name, fig in figs.items()]
    for name, fig in items:
        if not isinstance(fig, Figure):
            raise TypeError(f"save_figures: figs[{name!r}] is a {type(fig).__name__}, not a Figure")
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, fig in items:
        with style_context():
            for fmt in fmts:
                path = out / f"{name}.{fmt}"
                with atomic_path(path) as tmp:
                    fig.savefig(tmp, format=fmt, dpi=dpi, metadata=_METADATA.get(fmt))
                written.append(path)
        if close:
            close_figure(fig)
    return written
