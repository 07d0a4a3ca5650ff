"""Sobol sensitivity of a sweep's metrics to its drawn parameters (``[sensitivity]``).

A sweep file with ::

    [sensitivity]
    method = "sobol"
    samples = 64          # N base samples, a power of two

runs, instead of independent draws, the Saltelli design over its d drawn parameters (each
link of a per-link list of distributions is a parameter of its own): N * (d + 2) samples,
the rows of A (samples 0 .. N-1), of B (N .. 2N-1) and of AB_k, A with column k taken from
B (2N + kN .. 2N + (k+1)N - 1).  A and B are the two halves of one scrambled Sobol' sequence
of 2d dimensions (``scipy.stats.qmc.Sobol``, seeded from the sweep's seed), mapped through
each parameter's inverse CDF, as ``scipy.stats.sobol_indices`` draws them itself.  The
samples run as ordinary sweep samples (chunks, resume, checksums and Dask unchanged), and
the first-order and total indices of every metric column of samples.csv and run come from
``scipy.stats.sobol_indices`` (Saltelli 2010 estimator), with 95 % BCa bootstrap intervals
from its ``bootstrap()``.
"""

from __future__ import annotations

import csv
import io
import math
import zlib

import numpy as np

from ..sim.metrics import SWEPT_SCALARS, SWEPT_VECTORS
from .design import parameter_name, parameters, unit_design
from .spec import SweepSpec

__all__ = ["COLUMNS", "analyse", "parameter_name", "parameters", "report_lines", "unit_design"]
COLUMNS = ("metric", "run", "parameter", "S1", "S1_low", "S1_high", "ST", "ST_low", "ST_high")
#: bootstrap resamples for the 95 % intervals (scipy's default)
N_RESAMPLES = 999
CONFIDENCE = 0.95


def metric_columns(ds) -> list[tuple[str, np.ndarray]]:
    """(name, values (sample, run)) of every metric column of samples.csv."""
    out = []
    for m in SWEPT_VECTORS:
        vals = ds[m].values
        out += [(f"{m}_{o + 1}", vals[:, :, o]) for o in range(vals.shape[2])]
    out += [(m, ds[m].values) for m in SWEPT_SCALARS]
    return out


def _interval(boot, value: float) -> tuple[float, float]:
    ci = boot.confidence_interval
    lo, hi = float(ci.low), float(ci.high)
    dist = np.asarray(boot.bootstrap_distribution)
    if not (math.isfinite(lo) and math.isfinite(hi)) and np.ptp(dist) == 0:
        # every resample gives the same index (e.g. exactly 0 for a key the metric does not
        # depend on): BCa is undefined there, the interval is that one value
        lo = hi = float(dist[0]) if dist.size else value
    return lo, hi


def analyse(spec: SweepSpec, ds) -> dict:
    """Rows of sensitivity.csv and the (metric, run) pairs left out, with their reasons."""
    n = spec.sensitivity.base_samples
    params = parameters(spec)
    names = [parameter_name(k, j) for k, j, _ in params]
    status = ds["status"].values
    runs = [str(r) for r in ds["run"].values]
    rows, skipped = [], []
    for metric, vals in metric_columns(ds):
        for r, run in enumerate(runs):
            bad = status[:, r] != "ok"
            y = vals[:, r]
            if bad.any():
                kinds = {}
                for st in status[bad, r]:
                    kinds[st] = kinds.get(st, 0) + 1
                what = ", ".join(f"{v} {k}" for k, v in sorted(kinds.items()))
                skipped.append(
                    (
                        metric,
                        run,
                        f"{int(bad.sum())} of {len(y)} samples did not finish ok "
                        f"({what}): the estimator needs every sample of the design",
                    )
                )
                continue
            if not np.isfinite(y).all():  # pragma: no cover - ok runs have finite metrics
                skipped.append((metric, run, "a metric of an ok sample is not finite"))
                continue
            if np.var(y[: 2 * n]) == 0:
                skipped.append(
                    (
                        metric,
                        run,
                        f"the metric does not vary over the design (constant "
                        f"{y[0]:.6g}): its variance is 0 and the indices are undefined",
                    )
                )
                continue
            for row in sobol_rows(y, n, names, f"{spec.seed}/{metric}/{run}"):
                rows.append({"metric": metric, "run": run, **row})
    return {"rows": rows, "skipped": skipped, "parameters": names, "base_samples": n}


def sobol_rows(y: np.ndarray, n: int, names: list[str], seed_text: str) -> list[dict]:
    """Sobol' indices of one output over a Saltelli design (:func:`unit_design`'s row
    order: A, B, AB_1 .. AB_d, ``n`` rows each), by ``scipy.stats.sobol_indices``, with 95 %
    bootstrap intervals seeded from ``seed_text``: one row (parameter, S1, S1_low, S1_high,
    ST, ST_low, ST_high) per name.  ``y`` must be finite and vary over A and B."""
    import warnings

    from scipy.stats import sobol_indices

    d = len(names)
    func = {
        "f_A": y[:n].reshape(1, n),
        "f_B": y[n : 2 * n].reshape(1, n),
        "f_AB": y[2 * n :].reshape(d, 1, n),
    }
    res = sobol_indices(func=func, n=n)
    # SobolResult.bootstrap takes no rng and draws from numpy's global generator: seed it
    # for reproducible intervals, and put the caller's state back
    state = np.random.get_state()  # noqa: NPY002
    try:
        np.random.seed(zlib.crc32(seed_text.encode()))  # noqa: NPY002
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # degenerate resamples: see _interval
            boot = res.bootstrap(confidence_level=CONFIDENCE, n_resamples=N_RESAMPLES)
    finally:
        np.random.set_state(state)  # noqa: NPY002
    s1 = np.atleast_1d(res.first_order)
    st = np.atleast_1d(res.total_order)
    rows = []
    for k in range(d):
        lo1, hi1 = _interval(_Slice(boot.first_order, k), float(s1[k]))
        lot, hit = _interval(_Slice(boot.total_order, k), float(st[k]))
        rows.append(
            {
                "parameter": names[k],
                "S1": float(s1[k]),
                "S1_low": lo1,
                "S1_high": hi1,
                "ST": float(st[k]),
                "ST_low": lot,
                "ST_high": hit,
            }
        )
    return rows


class _Slice:
    """Parameter ``k`` of a bootstrap result over every parameter."""

    def __init__(self, boot, k: int):
        ci = boot.confidence_interval
        self.confidence_interval = type(
            "CI", (), {"low": np.atleast_1d(ci.low)[k], "high": np.atleast_1d(ci.high)[k]}
        )
        dist = np.asarray(boot.bootstrap_distribution)
        self.bootstrap_distribution = dist.reshape(-1, dist.shape[-1])[k] if dist.ndim > 1 else dist


def sensitivity_csv(result: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for row in result["rows"]:
        w.writerow(
            [
                row[c]
                if isinstance(row[c], str)
                else ("" if not math.isfinite(row[c]) else repr(row[c]))
                for c in COLUMNS
            ]
        )
    return buf.getvalue()


def report_lines(result: dict, fig: str | None) -> list[str]:
    n, names = result["base_samples"], result["parameters"]
    d = len(names)
    lines = [
        "## Sensitivity (Sobol indices)",
        "",
        f"Saltelli design: N = {n} base samples over d = {d} drawn parameter(s) "
        f"({', '.join(f'`{p}`' for p in names)}), N·(d+2) = {n * (d + 2)} samples; "
        "first-order S1 and total ST indices from `scipy.stats.sobol_indices` (Saltelli "
        f"2010), {CONFIDENCE:.0%} BCa bootstrap intervals ({N_RESAMPLES} resamples). "
        "All of them in `sensitivity.csv`.",
        "",
    ]
    rms = [r for r in result["rows"] if r["metric"].startswith("rms_e_")]
    if rms:
        lines += ["| metric | run | parameter | S1 [95 %] | ST [95 %] |", "|---|---|---|---|---|"]
        for r in rms:
            lines.append(
                f"| {r['metric']} | {r['run']} | `{r['parameter']}` | {r['S1']:.3f} "
                f"[{r['S1_low']:.3f}, {r['S1_high']:.3f}] | {r['ST']:.3f} "
                f"[{r['ST_low']:.3f}, {r['ST_high']:.3f}] |"
            )
        lines.append("")
    if result["skipped"]:
        lines += ["Left out of `sensitivity.csv`:", ""]
        lines += [f"- {m}, {run}: {why}" for m, run, why in result["skipped"]]
        lines.append("")
    if fig:
        lines += [f"![Sobol indices](figures/{fig})", ""]
    return lines


def figure(result: dict, folder, save) -> None:
    """Bars of ST (and S1) per parameter for each run's rms_e metrics."""
    import matplotlib.pyplot as plt

    rows = [r for r in result["rows"] if r["metric"].startswith("rms_e_")]
    if not rows:
        return
    panels = sorted({(r["metric"], r["run"]) for r in rows}, key=lambda p: (p[1], p[0]))
    names = result["parameters"]
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(max(4.0, 2.2 + 0.9 * len(names)) * min(len(panels), 4) / 1.2, 4.0),
        squeeze=False,
    )
    x = np.arange(len(names))
    for ax, (metric, run) in zip(axes[0], panels, strict=True):
        sel = {r["parameter"]: r for r in rows if r["metric"] == metric and r["run"] == run}
        for off, idx, label in ((-0.2, "S1", "S1 (first order)"), (0.2, "ST", "ST (total)")):
            v = np.array([sel[p][idx] for p in names])
            lo = np.array([sel[p][f"{idx}_low"] for p in names])
            hi = np.array([sel[p][f"{idx}_high"] for p in names])
            err = np.vstack([np.clip(v - lo, 0, None), np.clip(hi - v, 0, None)])
            ax.bar(x + off, v, width=0.4, yerr=np.nan_to_num(err), capsize=3, label=label)
        ax.set_xticks(x, names, rotation=20, ha="right", fontsize=8)
        ax.set_ylim(min(0.0, ax.get_ylim()[0]), max(1.05, ax.get_ylim()[1]))
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_title(f"{run}: {metric}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].set_ylabel("Sobol index")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    save(fig, "sensitivity.png")
