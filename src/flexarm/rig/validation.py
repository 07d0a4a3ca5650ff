"""Every number of ``docs/validation.md``: ``python -m flexarm.rig.validation OUT [TOML]``.

Replays every shipped run with the datasheet, the identified (``TOML``, default the shipped
``identified.toml``) and the rig's lumped model, compares the two deflection-sensor models,
replays the two-stage runs closed loop and open loop, and writes ``OUT/validation.md``,
``OUT/validation.json`` and overlay figures under ``OUT/figures``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from .. import _io
from . import controllers as ctl
from .data import data_dir, list_runs, load_run
from .identify import (
    DEFAULT_TRAIN,
    FITS,
    METRICS,
    _fmt,
    default_params,
    load_params,
    values_of,
)
from .plant import natural_frequencies
from .presets import quanser_stage1, quanser_two_stage
from .replay import compare, nrmse, overlay_figure, simulate_lumped, simulate_run, write_json


def lumped_frequency() -> tuple[float, float]:
    """(f Hz, ζ) of the rig's lumped stage-1 model's complex pole pair."""
    A, _ = ctl.lumped_matrices(1)
    ev = np.linalg.eigvals(A)
    ev = ev[np.argmax(ev.imag)]
    return float(abs(ev) / (2 * math.pi)), float(-ev.real / abs(ev))


def main(out: Path, toml: Path | None = None) -> dict:
    t0 = time.perf_counter()
    out = Path(out)
    ident1 = load_params(toml, 1) if toml else default_params(1)
    ident2 = load_params(toml, 2) if toml else default_params(2)
    ds1, ds2 = quanser_stage1(), quanser_two_stage()
    res: dict = {"frequencies": {}, "steps": {}, "sensor": {}, "two_stage": {}}
    fl, zl = lumped_frequency()
    res["frequencies"] = {
        "datasheet_locked_hz": natural_frequencies(ds1).tolist(),
        "datasheet_free_hz": natural_frequencies(ds1, "free").tolist(),
        "identified_locked_hz": natural_frequencies(ident1).tolist(),
        "identified_free_hz": natural_frequencies(ident1, "free").tolist(),
        "lumped_hz": fl,
        "lumped_zeta": zl,
        "identified_values": values_of(ident1),
    }
    for path in list_runs():
        run = load_run(path)
        if run.n_stages != 1:
            continue
        if not run.has_step:
            res["steps"][run.name] = {"skipped": "no step in the record (arm at rest)"}
            continue
        c = {
            "split": "train" if run.name in DEFAULT_TRAIN else "validate",
            "datasheet": compare(run, simulate_run(run, ds1)),
            "identified": compare(run, simulate_run(run, ident1)),
            "lumped": compare(run, simulate_lumped(run)),
        }
        # the hub fit over the step's transient (first 1.5 s) and over the rest (the stall)
        k = round(1.5 / run.sample_period)
        for m, pr in (("datasheet", simulate_run(run, ds1)), ("identified", simulate_run(run, ident1)),
                      ("lumped", simulate_lumped(run))):  # fmt: skip
            c[m]["fit"]["nrmse_hub_first_1.5s"] = nrmse(pr.hub[:k, 0], run.hub[:k, 0])
            c[m]["fit"]["hub_final_error_deg"] = math.degrees(float(pr.hub[-1, 0] - run.hub[-1, 0]))
        tip = compare(run, simulate_run(run, ident1.replace(deflection_sensor="tip")))
        res["sensor"][run.name] = {
            "strain": c["identified"]["fit"]["nrmse_deflection"],
            "tip": tip["fit"]["nrmse_deflection"],
            "max_abs_deflection_measured": c["identified"]["measured"]["max_abs_deflection"],
            "max_abs_deflection_strain": c["identified"]["predicted"]["max_abs_deflection"],
            "max_abs_deflection_tip": tip["predicted"]["max_abs_deflection"],
        }
        res["steps"][run.name] = c
        overlay_figure(
            run,
            [simulate_run(run, ident1), simulate_lumped(run), simulate_run(run, ds1)],
            out / "figures" / f"{run.name}.png",
        )
    for name in ("lqr_full_10deg.mat", "fsf"):
        run = load_run(data_dir() / name)
        closed = simulate_run(run, ident2)
        opened = simulate_run(run, ident2, mode="open")
        lump = simulate_lumped(run)
        res["two_stage"][run.name] = {
            "current_reconstruction_rel_rms": ctl.current_reconstruction(run).tolist(),
            "identified_closed": compare(run, closed),
            "datasheet_closed": compare(run, simulate_run(run, ds2)),
            "identified_open_loop": compare(run, opened),
            "lumped_closed": compare(run, lump),
        }
        overlay_figure(run, [closed, lump, opened], out / "figures" / f"{run.name}.png")
    res["wall_s"] = time.perf_counter() - t0
    write_json(out / "validation.json", res)
    _io.write_text(out / "validation.md", markdown(res))
    return res


def markdown(res: dict) -> str:
    f = res["frequencies"]
    L = ["## Frequencies (stage 1)", "",
         f"- datasheet model: hub clamped {f['datasheet_locked_hz'][0]:.3f} Hz, hub free "
         f"{f['datasheet_free_hz'][0]:.3f} Hz",
         f"- identified model: hub clamped {f['identified_locked_hz'][0]:.3f} Hz, hub free "
         f"{f['identified_free_hz'][0]:.3f} Hz",
         f"- rig's lumped model: {f['lumped_hz']:.3f} Hz (ζ = {f['lumped_zeta']:.2f})", "",
         "## Step runs: resonance (Hz) and fit", "",
         "| run | split | measured | datasheet | identified | lumped | NRMSE hub (ds / id / lumped) "
         "| NRMSE defl. (ds / id / lumped) |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, c in res["steps"].items():
        if "skipped" in c:
            L.append(f"| {name} | — | {c['skipped']} | | | | | |")
            continue
        r = [c[m]["predicted"]["resonance_hz"] for m in ("datasheet", "identified", "lumped")]
        h = " / ".join(
            _fmt(c[m]["fit"]["nrmse_hub_angle"]) for m in ("datasheet", "identified", "lumped")
        )
        d = " / ".join(
            _fmt(c[m]["fit"]["nrmse_deflection"]) for m in ("datasheet", "identified", "lumped")
        )
        L.append(f"| {name} | {c['split']} | {_fmt(c['identified']['measured']['resonance_hz'])} | "
                 f"{_fmt(r[0])} | {_fmt(r[1])} | {_fmt(r[2])} | {h} | {d} |")  # fmt: skip
    L += ["", "## Step runs: metrics, measured vs predicted (identified | lumped)", "",
          "| run | " + " | ".join(METRICS) + " |", "|---|" + "---|" * len(METRICS)]  # fmt: skip
    wins = {k: [0, 0] for k in (*FITS, *METRICS)}
    for name, c in res["steps"].items():
        if "skipped" in c:
            continue
        cells = []
        for k in METRICS:
            m, i, lp = (c["identified"]["measured"][k], c["identified"]["predicted"][k],
                        c["lumped"]["predicted"][k])  # fmt: skip
            cells.append(f"{_fmt(m)} → {_fmt(i)} \\| {_fmt(lp)}")
            if c["split"] == "validate" and None not in (m, i, lp):
                ei, el = abs(i - m), abs(lp - m)
                wins[k][0 if ei < el else 1] += ei != el
        for k in FITS:
            i, lp = c["identified"]["fit"][k], c["lumped"]["fit"][k]
            if c["split"] == "validate" and None not in (i, lp):
                wins[k][0 if i < lp else 1] += i != lp
        L.append(f"| {name} ({c['split']}) | " + " | ".join(cells) + " |")
    L += ["", "## Left-out step runs: identified better than the lumped model in how many", "",
          "| quantity | identified better | lumped better |", "|---|---|---|"]  # fmt: skip
    for k, (a, b) in wins.items():
        L.append(f"| {k} | {a} | {b} |")
    L += ["", "## Hub angle: transient vs stall", "",
          "| run | NRMSE hub, first 1.5 s (ds / id / lumped) | final hub error, deg (ds / id / lumped) |",
          "|---|---|---|"]  # fmt: skip
    for name, c in res["steps"].items():
        if "skipped" in c:
            continue
        a = " / ".join(
            _fmt(c[m]["fit"]["nrmse_hub_first_1.5s"]) for m in ("datasheet", "identified", "lumped")
        )
        b = " / ".join(
            _fmt(c[m]["fit"]["hub_final_error_deg"]) for m in ("datasheet", "identified", "lumped")
        )
        L.append(f"| {name} ({c['split']}) | {a} | {b} |")
    rings = [
        c["identified"]["measured"]["resonance_hz"]
        for c in res["steps"].values()
        if "skipped" not in c
    ]
    rings = [r for r in rings if r is not None]
    if rings:
        fm = float(np.mean(rings))
        fi = f["identified_locked_hz"][0]
        L += ["", f"Measured ringing over all step runs: {fm:.3f} Hz (min {min(rings):.3f}, max "
              f"{max(rings):.3f}); identified model, hub clamped: {fi:.3f} Hz "
              f"({100 * (fi / fm - 1):+.1f} %); datasheet {f['datasheet_locked_hz'][0]:.3f} Hz "
              f"({100 * (f['datasheet_locked_hz'][0] / fm - 1):+.1f} %); lumped {f['lumped_hz']:.3f} Hz "
              f"({100 * (f['lumped_hz'] / fm - 1):+.1f} %)."]  # fmt: skip
    L += ["", "## Deflection sensor model (identified parameters): NRMSE of θ_t", "",
          "| run | strain reading (L/3) w''(0) | true w(L)/L | max abs θ_t measured / strain / tip (deg) |",
          "|---|---|---|---|"]  # fmt: skip
    for name, s in res["sensor"].items():
        mx = " / ".join(
            _fmt(None if s[k] is None else math.degrees(s[k]))
            for k in (
                "max_abs_deflection_measured",
                "max_abs_deflection_strain",
                "max_abs_deflection_tip",
            )
        )
        L.append(f"| {name} | {_fmt(s['strain'])} | {_fmt(s['tip'])} | {mx} |")
    L += ["", "## Two-stage runs (stage 1 identified values, stage 2 datasheet)", "",
          "| run | model | NRMSE hub 1 | defl. 1 | hub 2 | defl. 2 | current 1 | current 2 |",
          "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, c in res["two_stage"].items():
        for m in ("identified_closed", "datasheet_closed", "lumped_closed", "identified_open_loop"):
            fit = c[m]["fit"]
            keys = ("nrmse_hub_angle", "nrmse_deflection", "nrmse_hub_angle_2", "nrmse_deflection_2",
                    "nrmse_current", "nrmse_current_2")  # fmt: skip
            L.append(f"| {name} | {m} | " + " | ".join(_fmt(fit.get(k)) for k in keys) + " |")
        rr = c["current_reconstruction_rel_rms"]
        L.append(f"| {name} | LQR K1, K2 on logged signals vs logged current (rel. RMS) | | | | | "
                 f"{_fmt(rr[0])} | {_fmt(rr[1])} |")  # fmt: skip
    L.append(f"\n(wall time {res['wall_s']:.0f} s)")
    return "\n".join(L) + "\n"


if __name__ == "__main__":  # pragma: no cover
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else None)
