"""Which model uncertainty hurts each controller most: Sobol' indices of the `model` test's
parameters per (controller, task) (``flexarm benchmark --sensitivity N``; docs/benchmark.md).

The parameters are those the `model` test draws (:mod:`flexarm.benchmark.robustness`): the
payload factor, EI per link and the modal damping ratio per link, uniform on the same
ranges.  The design is the sweep engine's Saltelli design
(:func:`flexarm.sweep.design.unit_design`: ``N`` base samples, ``N (d + 2)`` plants,
the same plants for every controller and task), the estimator ``scipy.stats.sobol_indices``
(:func:`flexarm.sweep.sensitivity.sobol_rows`).

The output of a run is its task's main metric over the task's bound, capped at
:data:`CAP` (a run that fails to finish counts as :data:`CAP`): a finite number for every
plant of the design, so a divergence weighs as a large error instead of leaving the
estimator without a value.  Where that output does not vary over the design (every plant
fails, or the controller is insensitive) the indices are undefined and the row says so.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from ..sweep.design import unit_design
from ..sweep.sensitivity import sobol_rows
from .robustness import DAMPING_RATIO, EI_FACTOR, PAYLOAD_FACTOR, model_params
from .tasks import DT

#: the output of a run: main metric / bound, capped here (a failed run counts as CAP)
CAP = 10.0
COLUMNS = (
    "controller",
    "task",
    "parameter",
    "S1",
    "S1_low",
    "S1_high",
    "ST",
    "ST_low",
    "ST_high",
)
CHUNK = 48  # loops per simulate_batch call (their signals are kept for the metrics)


def parameter_names(n_links: int) -> list[str]:
    return (
        ["payload_factor"]
        + [f"EI_factor_{i + 1}" for i in range(n_links)]
        + [f"damping_ratio_{i + 1}" for i in range(n_links)]
    )


def design_plants(nominal, base_samples: int, seed: int) -> list:
    """The ``base_samples (d + 2)`` plant parameters of the Saltelli design (rows A, B,
    AB_1 .. AB_d of :func:`unit_design`, seeded from ``seed``)."""
    n = len(nominal.links)
    d = 1 + 2 * n
    u = unit_design(zlib.crc32(f"benchmark-sensitivity/{seed}".encode()), base_samples, d)

    def scale(x, rng):
        return rng[0] + x * (rng[1] - rng[0])

    return [
        model_params(
            nominal,
            scale(row[0], PAYLOAD_FACTOR),
            scale(row[1 : 1 + n], EI_FACTOR),
            scale(row[1 + n :], DAMPING_RATIO),
        )
        for row in u
    ]


def run_sensitivity(ctx, base_samples: int, seed: int, workers=None, bar=None) -> dict:
    """Rows of sensitivity.csv (:data:`COLUMNS`) for every (controller, task) of ``ctx`` (a
    :class:`flexarm.benchmark.plan.Context`), the (controller, task, reason) left out, and
    the run count."""
    from ..model import FlexibleArm
    from ..sim import ClosedLoop, simulate_batch
    from .controllers import on_plant

    plants = [FlexibleArm(p) for p in design_plants(ctx.design.params, base_samples, seed)]
    names = parameter_names(ctx.design.n)
    rows, skipped = [], []
    runs = 0
    for tname, tk in ctx.task_objs.items():
        jobs = [(c, i) for c in ctx.entries for i in range(len(plants))]
        y = {c: np.empty(len(plants)) for c in ctx.entries}
        for c0 in range(0, len(jobs), CHUNK):
            chunk = jobs[c0 : c0 + CHUNK]
            loops = [
                ClosedLoop(
                    plants[i],
                    on_plant(ctx.built[c], ctx.design, plants[i]),
                    ctx.refs[c, tname],
                    disturbance=tk.disturbance(),
                    dt=DT,
                )
                for c, i in chunk
            ]
            results = simulate_batch(loops, tk.t_final, workers=workers, keep="all")
            for (c, i), res in zip(chunk, results, strict=True):
                val = CAP
                if res.status == "ok":
                    main = tk.metrics(res, plants[i]).get(tk.main, math.inf)
                    if math.isfinite(main):
                        val = min(main / tk.bound, CAP)
                y[c][i] = val
            runs += len(chunk)
            if bar is not None:
                bar.update(len(chunk))
            del results, loops
        for c, yc in y.items():
            if np.var(yc[: 2 * base_samples]) == 0:
                why = (
                    f"every plant of the design fails (output {CAP:g} throughout)"
                    if yc[0] == CAP
                    else f"the output does not vary over the design (constant {yc[0]:.6g})"
                )
                skipped.append((c, tname, why + ": the indices are undefined"))
                continue
            for row in sobol_rows(yc, base_samples, names, f"benchmark/{seed}/{c}/{tname}"):
                rows.append({"controller": c, "task": tname, **row})
    return {
        "rows": rows,
        "skipped": skipped,
        "parameters": names,
        "base_samples": base_samples,
        "runs": runs,
    }


def worst_parameter(result: dict) -> dict:
    """(controller, task) -> the row of the parameter with the largest total index."""
    best: dict = {}
    for r in result["rows"]:
        key = r["controller"], r["task"]
        if key not in best or r["ST"] > best[key]["ST"]:
            best[key] = r
    return best
