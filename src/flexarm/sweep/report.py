"""report.md and figures of a sweep: claim maps, ratio curves, distributions.

The claim judged is the paper's: the first run of the spec (the method, e.g. composite
learning or the observer) tracks better than the second (the baseline).  Per sample and
output the RMS-error ratio method/baseline over the metrics window decides it: the claim
holds when the ratio is < 1 or only the baseline diverged, fails when the ratio is >= 1 or
only the method diverged, and is undecided when neither run finished (both diverged,
invalid or error).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np

from .._io import write_text
from ..status import SWEEP_STATUSES
from .spec import SweepSpec

STATUSES = tuple(s.value for s in SWEEP_STATUSES)

HOLDS, FAILS, UNDECIDED = 1, 0, -1


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval (95 % by default) for a share k / n; (nan, nan) when n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    lo = 0.0 if k == 0 else max(0.0, c - h)  # exact bounds where round-off would blur them
    hi = 1.0 if k == n else min(1.0, c + h)
    return (lo, hi)


def claim(ds) -> dict | None:
    """Ratio (sample, output) and verdict (sample, output) of run 0 vs run 1; None if < 2 runs."""
    runs = [str(r) for r in ds["run"].values]
    if len(runs) < 2:
        return None
    m, b = runs[0], runs[1]
    st = ds["status"]
    ok_m = (st.sel(run=m) == "ok").values[:, None]
    ok_b = (st.sel(run=b) == "ok").values[:, None]
    div_m = (st.sel(run=m) == "diverged").values[:, None]
    div_b = (st.sel(run=b) == "diverged").values[:, None]
    rm = ds["rms_e"].sel(run=m).values
    rb = ds["rms_e"].sel(run=b).values
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(ok_m & ok_b, rm / rb, np.nan)
    verdict = np.full(ratio.shape, UNDECIDED)
    both = ok_m & ok_b
    verdict = np.where(both & (ratio < 1), HOLDS, verdict)
    verdict = np.where(both & (ratio >= 1), FAILS, verdict)
    verdict = np.where(ok_m & div_b, HOLDS, verdict)
    verdict = np.where(div_m & ok_b, FAILS, verdict)
    reason = np.array(
        [
            f"{m} {x}, {b} {y}"
            for x, y in zip(st.sel(run=m).values, st.sel(run=b).values, strict=True)
        ],
        dtype=object,
    )
    return {"method": m, "baseline": b, "ratio": ratio, "verdict": verdict, "reason": reason}


def _undecided_reasons(c: dict, col: np.ndarray) -> dict:
    """Why the claim is undecided in the samples of ``col``: {"composite diverged, error
    invalid": count, ...}; a sample where both runs finished but the ratio is undefined
    (a zero RMS error of the baseline) says so."""
    out: dict[str, int] = {}
    for k in np.flatnonzero(col == UNDECIDED):
        why = str(c["reason"][k])
        if why == f"{c['method']} ok, {c['baseline']} ok":
            why = "both finished but the RMS ratio is undefined (baseline RMS error 0)"
        out[why] = out.get(why, 0) + 1
    return out


def claim_summary(ds) -> dict | None:
    """Shares of samples where the claim holds (per output and on every output), with CIs."""
    c = claim(ds)
    if c is None:
        return None
    v, ratio = c["verdict"], c["ratio"]
    out = {"method": c["method"], "baseline": c["baseline"], "outputs": []}
    cols = [v[:, j] for j in range(v.shape[1])]
    all_v = np.where(
        (v == UNDECIDED).any(axis=1), UNDECIDED, np.where((v == HOLDS).all(axis=1), HOLDS, FAILS)
    )
    for j, col in enumerate([*cols, all_v]):
        dec = col != UNDECIDED
        k, n = int((col == HOLDS).sum()), int(dec.sum())
        if j < len(cols):
            r = ratio[:, j]
        else:  # every output: the worst ratio, where all are known
            r = np.where(np.isfinite(ratio).all(axis=1), ratio.max(axis=1), np.nan)
        r = r[np.isfinite(r)]
        out["outputs"].append(
            {
                "output": str(j + 1) if j < len(cols) else "all",
                "holds": k,
                "decided": n,
                "undecided": int((~dec).sum()),
                "undecided_reasons": _undecided_reasons(c, col),
                "share": k / n if n else math.nan,
                "ci95": wilson(k, n),
                "ratio_median": float(np.median(r)) if r.size else math.nan,
                "ratio_q": [float(x) for x in np.quantile(r, [0.05, 0.25, 0.75, 0.95])]
                if r.size
                else [math.nan] * 4,
            }
        )
    return out


def _status_counts(ds) -> dict:
    out = {}
    for run in ds["run"].values:
        st = ds["status"].sel(run=run).values
        out[str(run)] = {s: int((st == s).sum()) for s in STATUSES}
    return out


def _numeric(vals) -> bool:
    return np.asarray(vals).dtype.kind in "fi"


def _grid_axis(spec: SweepSpec, key: str):
    vals = spec.grid[key]
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        return np.asarray(vals, float), None
    return np.arange(len(vals), dtype=float), [str(v) for v in vals]


def _per_grid_point(spec: SweepSpec, arr: np.ndarray, fn) -> np.ndarray:
    """Aggregate (sample, ...) into (grid point, ...) over the draws with ``fn``.

    A grid point whose draws all failed gives NaN (numpy's all-NaN warning is expected).
    """
    g = arr.reshape(spec.n_grid, spec.samples, *arr.shape[1:])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fn(g)


def _log_ratio_norm(ratio):
    """A colour scale symmetric about ratio 1 (log10 = 0): equal factors, equal colours."""
    from matplotlib.colors import Normalize

    r = ratio[np.isfinite(ratio) & (ratio > 0)]
    m = float(np.abs(np.log10(r)).max()) if r.size else 0.5
    m = max(m, 0.05)
    return Normalize(vmin=-m, vmax=m)


def figures(spec: SweepSpec, ds, folder) -> list[str]:
    """Draw the figures that suit the sweep's shape; return their file names."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .._io import atomic_path

    c = claim(ds)
    names: list[str] = []
    folder.mkdir(parents=True, exist_ok=True)

    def save(fig, name):
        with atomic_path(folder / name) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        names.append(name)

    if ds.attrs.get("_sensitivity") is not None:
        from .sensitivity import figure

        figure(ds.attrs["_sensitivity"], folder, save)
    n_out = ds.sizes["output"]
    gkeys = list(spec.grid)
    if c is not None and len(gkeys) == 2:
        with np.errstate(all="ignore"):
            med = _per_grid_point(spec, c["ratio"], lambda g: np.nanmedian(g, axis=1))
        undecided = _per_grid_point(spec, c["verdict"] == UNDECIDED, lambda g: g.all(axis=1))
        meth_div = _per_grid_point(
            spec,
            (ds["status"].sel(run=c["method"]).values == "diverged")[:, None].repeat(n_out, 1),
            lambda g: g.mean(axis=1),
        )
        base_div = _per_grid_point(
            spec,
            (ds["status"].sel(run=c["baseline"]).values == "diverged")[:, None].repeat(n_out, 1),
            lambda g: g.mean(axis=1),
        )
        x, xl = _grid_axis(spec, gkeys[1])
        y, yl = _grid_axis(spec, gkeys[0])
        shape = (len(y), len(x))
        fig, axes = plt.subplots(1, n_out, figsize=(5.2 * n_out, 4.2), squeeze=False)
        norm = _log_ratio_norm(med)
        for j in range(n_out):
            ax = axes[0, j]
            z = med[:, j].reshape(shape)
            with np.errstate(all="ignore"):
                lz = np.log10(z)
            xs = np.arange(len(x)) if xl else x
            ys = np.arange(len(y)) if yl else y
            im = ax.pcolormesh(
                np.arange(len(x) + 1) - 0.5,
                np.arange(len(y) + 1) - 0.5,
                lz,
                cmap="RdBu_r",
                norm=norm,
                shading="flat",
            )
            if np.isfinite(lz).sum() >= 4 and np.nanmin(lz) < 0 < np.nanmax(lz):
                ax.contour(
                    np.arange(len(x)),
                    np.arange(len(y)),
                    lz,
                    levels=[0.0],
                    colors="k",
                    linewidths=1.5,
                )
            for a in range(shape[0]):
                for b in range(shape[1]):
                    g = a * shape[1] + b
                    mark = ""
                    if undecided[g, j]:
                        mark = "×"
                    elif meth_div[g, j] > 0:
                        mark = "M"
                    elif base_div[g, j] > 0:
                        mark = "B"
                    if mark:
                        ax.text(b, a, mark, ha="center", va="center", fontsize=10, color="k")
            ax.set_xticks(np.arange(len(x)))
            ax.set_xticklabels(xl or [f"{v:.3g}" for v in xs], rotation=45, fontsize=8)
            ax.set_yticks(np.arange(len(y)))
            ax.set_yticklabels(yl or [f"{v:.3g}" for v in ys], fontsize=8)
            ax.set_xlabel(gkeys[1])
            ax.set_ylabel(gkeys[0])
            ax.set_title(
                f"output {j + 1}: log10 RMS ratio {c['method']}/{c['baseline']}", fontsize=9
            )
            fig.colorbar(im, ax=ax, label="log10 ratio (< 0: claim holds)")
        fig.suptitle(
            "claim map (black line: ratio = 1; ×: both failed; M/B: method/baseline diverged)",
            fontsize=9,
        )
        fig.tight_layout()
        save(fig, "claim_map.png")
    if len(gkeys) == 1:
        x, xl = _grid_axis(spec, gkeys[0])
        xs = np.arange(len(x)) if xl else x
        runs = [str(r) for r in ds["run"].values]
        fig, axes = plt.subplots(1, 2 if c is not None else 1, figsize=(10, 4), squeeze=False)
        ax = axes[0, 0]
        for run in runs:
            ok = (ds["status"].sel(run=run).values == "ok")[:, None]
            r = np.where(ok, ds["rms_e"].sel(run=run).values, np.nan)
            with np.errstate(all="ignore"):
                med = _per_grid_point(spec, r, lambda g: np.nanmedian(g, axis=1))
            for j in range(n_out):
                ax.plot(xs, med[:, j], marker="o", label=f"{run}, output {j + 1}")
        ax.set_yscale("log")
        ax.set_xlabel(gkeys[0])
        ax.set_ylabel("RMS error (rad)" + (", median over draws" if spec.samples > 1 else ""))
        _legend(ax)
        if xl:
            ax.set_xticks(xs)
            ax.set_xticklabels(xl, rotation=30, fontsize=8)
        elif _log_spaced(x):
            ax.set_xscale("log")
        if c is not None:
            ax = axes[0, 1]
            with np.errstate(all="ignore"):
                med = _per_grid_point(spec, c["ratio"], lambda g: np.nanmedian(g, axis=1))
            for j in range(n_out):
                ax.plot(xs, med[:, j], marker="o", label=f"output {j + 1}")
            ax.axhline(1.0, color="k", lw=1)
            ax.set_yscale("log")
            ax.set_xlabel(gkeys[0])
            ax.set_ylabel(f"RMS ratio {c['method']}/{c['baseline']}")
            _legend(ax)
            if xl:
                ax.set_xticks(xs)
                ax.set_xticklabels(xl, rotation=30, fontsize=8)
            elif _log_spaced(x):
                ax.set_xscale("log")
        fig.tight_layout()
        save(fig, "ratio_vs_key.png")
    if spec.random:
        fig, axes = plt.subplots(1, 2 if c is not None else 1, figsize=(10, 4), squeeze=False)
        ax = axes[0, 0]
        for run in [str(r) for r in ds["run"].values]:
            ok = ds["status"].sel(run=run).values == "ok"
            for j in range(n_out):
                r = np.sort(ds["rms_e"].sel(run=run).values[ok, j])
                if r.size:
                    ax.step(
                        r,
                        np.arange(1, r.size + 1) / r.size,
                        where="post",
                        label=f"{run}, output {j + 1}",
                    )
        ax.set_xscale("log")
        ax.set_xlabel("RMS error (rad)")
        ax.set_ylabel("share of finished samples (CDF)")
        _legend(ax)
        if c is not None:
            ax = axes[0, 1]
            for j in range(n_out):
                r = np.sort(c["ratio"][:, j][np.isfinite(c["ratio"][:, j])])
                if r.size:
                    ax.step(
                        r, np.arange(1, r.size + 1) / r.size, where="post", label=f"output {j + 1}"
                    )
            ax.axvline(1.0, color="k", lw=1)
            ax.set_xscale("log")
            ax.set_xlabel(f"RMS ratio {c['method']}/{c['baseline']} (< 1: claim holds)")
            ax.set_ylabel("CDF")
            _legend(ax)
        fig.tight_layout()
        save(fig, "distributions.png")
    return names


def _legend(ax) -> None:
    """A legend where something was drawn (a sweep where no run finished draws nothing)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def _log_spaced(x) -> bool:
    x = np.asarray(x, float)
    return x.size >= 3 and (x > 0).all() and x.max() / x.min() > 20


def _fmt(x, d=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{d}g}"


def report_text(spec: SweepSpec, ds, fig_names: list[str], fig_dir: str = "figures") -> str:
    c = claim_summary(ds)
    lines = [f"# Sweep: {spec.title or spec.source}", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [
        f"- scenario `{spec.cfg['name']}`, runs {', '.join(spec.runs)}, seed {spec.seed}",
        f"- {spec.n_grid} grid point(s) × {spec.samples} draw(s) = {spec.n_samples} samples, "
        f"{spec.n_samples * len(spec.runs)} simulations",
        f"- metrics window: {list(spec.window) if spec.window else '[min(2 s, T), T]'}",
    ]
    if not math.isnan(ds.attrs.get("_wall_s", math.nan)):
        lines.append(f"- wall time {ds.attrs['_wall_s']:.1f} s on {ds.attrs.get('_scheduler')}")
    lines.append("")
    if spec.grid:
        lines += ["Grid:", ""]
        lines += [f"- `{k}`: {', '.join(_show(v) for v in vals)}" for k, vals in spec.grid.items()]
        lines.append("")
    if spec.random:
        lines += ["Random draws:", ""]
        lines += [f"- `{k}`: {d.describe()}" for k, d in spec.random.items()]
        lines.append("")
    if spec.set:
        lines += [
            "Fixed overrides: " + ", ".join(f"`{k} = {_show(v)}`" for k, v in spec.set.items()),
            "",
        ]
    st = ds["status"].values
    if st.size and np.isin(st, ("invalid", "error")).all():
        lines += [
            f"**No simulation of this sweep ran**: all {st.size} ended `invalid` or `error` "
            "(their messages are below); there are no metrics and no verdict.",
            "",
        ]
    lines += [
        "## Status of every simulation",
        "",
        "| run | ok | diverged | invalid | error |",
        "|---|---|---|---|---|",
    ]
    for run, cnt in _status_counts(ds).items():
        lines.append(
            f"| {run} | {cnt['ok']} | {cnt['diverged']} | {cnt['invalid']} | {cnt['error']} |"
        )
    lines.append("")
    if c is not None:
        lines += [
            f"## Claim: {c['method']} tracks better than {c['baseline']}",
            "",
            "Share of samples where the RMS error of the method is below the baseline's "
            "(or only the baseline diverged), with a 95 % Wilson interval; the ratio is "
            f"RMS({c['method']}) / RMS({c['baseline']}) over the samples where both finished.",
            "",
            "| output | holds / decided | share | 95 % CI | undecided | median ratio | 5–95 % ratio |",
            "|---|---|---|---|---|---|---|",
        ]
        for o in c["outputs"]:
            lo, hi = o["ci95"]
            q = o["ratio_q"]
            lines.append(
                f"| {o['output']} | {o['holds']} / {o['decided']} | {_fmt(o['share'])} | "
                f"[{_fmt(lo)}, {_fmt(hi)}] | {o['undecided']} | {_fmt(o['ratio_median'])} | "
                f"{_fmt(q[0])} – {_fmt(q[3])} |"
            )
        lines.append("")
        why = c["outputs"][-1]["undecided_reasons"]
        if why:
            lines.append(
                "Undecided samples (no verdict), by the status of the two runs: "
                + "; ".join(f"{k}: {v}" for k, v in why.items())
                + "."
            )
            lines.append("")
        lines.append("(output `all`: the claim holds on every output; its ratio is the largest.)")
        lines.append("")
        if len(spec.grid) >= 1:
            lines += _grid_table(spec, ds)
    bad = _failed_rows(spec, ds)
    if bad:
        lines += [
            "## Samples that did not finish",
            "",
            "| sample | run | status | t_fail (s) | values | message |",
            "|---|---|---|---|---|---|",
        ]
        lines += bad[:40]
        if len(bad) > 40:
            lines.append(f"| … | | | | | {len(bad) - 40} more in samples.csv |")
        lines.append("")
    for name in fig_names:
        lines += [f"![{name}]({fig_dir}/{name})", ""]
    lines += [
        "Data: `samples.csv`, `sweep.nc` (same numbers), `table.csv` (the sample table), "
        "`sweep.toml` (the resolved spec).",
        "",
    ]
    return "\n".join(lines)


def _show(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _grid_table(spec: SweepSpec, ds) -> list[str]:
    c = claim(ds)
    if spec.n_grid > 60:
        return []
    with np.errstate(all="ignore"):
        med = _per_grid_point(spec, c["ratio"], lambda g: np.nanmedian(g, axis=1))
    hold = _per_grid_point(spec, c["verdict"] == HOLDS, lambda g: g.sum(axis=1))
    dec = _per_grid_point(spec, c["verdict"] != UNDECIDED, lambda g: g.sum(axis=1))
    keys = list(spec.grid)
    n = med.shape[1]
    head = (
        "| "
        + " | ".join(f"`{k}`" for k in keys)
        + " | "
        + " | ".join(f"ratio {j + 1}" + (" (median)" if spec.samples > 1 else "") for j in range(n))
    )
    if spec.samples > 1:
        head += " | " + " | ".join(f"holds {j + 1}" for j in range(n))
    lines = [
        "Per grid point:",
        "",
        head + " |",
        "|" + "---|" * (len(keys) + n * (2 if spec.samples > 1 else 1)),
    ]
    for g in range(spec.n_grid):
        gp = spec.grid_point(g)
        row = [_show(gp[k]) for k in keys] + [_fmt(med[g, j]) for j in range(n)]
        if spec.samples > 1:
            row += [f"{hold[g, j]}/{dec[g, j]}" for j in range(n)]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    return lines


def _failed_rows(spec: SweepSpec, ds) -> list[str]:
    rows = []
    st = ds["status"].values
    keys = spec.keys
    for i in range(st.shape[0]):
        for j, run in enumerate(ds["run"].values):
            if st[i, j] == "ok":
                continue
            vals = ", ".join(f"{k}={_show(ds[k].values[i].item())}" for k in keys)
            tf = ds["t_fail"].values[i, j]
            msg = str(ds["message"].values[i, j]).replace("|", "/").replace("\n", " ")[:120]
            rows.append(f"| {i} | {run} | {st[i, j]} | {_fmt(float(tf), 4)} | {vals} | {msg} |")
    return rows


def _json_safe(x):
    """JSON without bare NaN: NaN and inf become null (a share of no decided sample)."""
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def write_report(out, spec: SweepSpec, ds) -> dict:
    names = figures(spec, ds, out / "figures")
    text = report_text(spec, ds, [n for n in names if n != "sensitivity.png"])
    if ds.attrs.get("_sensitivity") is not None:
        from .sensitivity import report_lines

        fig = "sensitivity.png" if "sensitivity.png" in names else None
        text = text.rstrip("\n") + "\n\n" + "\n".join(report_lines(ds.attrs["_sensitivity"], fig))
    write_text(out / "report.md", text)
    summary = claim_summary(ds)
    write_text(
        out / "claim.json",
        json.dumps(
            _json_safe({"claim": summary, "status": _status_counts(ds)}),
            indent=2,
            allow_nan=False,
        ),
    )
    return {"report": out / "report.md", "figures": names, "claim": summary}
