"""Sweep files: a scenario, fixed overrides, a full-factorial grid and random draws.

A sweep file is TOML (see ``docs/sweeps.md``)::

    scenario = "feasible-case1"      # built-in name or path (relative to the sweep file)
    runs = ["composite", "error"]    # optional subset of the scenario's runs
    seed = 7                         # root seed (integer >= 0)
    samples = 64                     # random draws per grid point (1 without [random])
    [set]                            # fixed scenario overrides, like --set
    [grid]                           # full factorial: lists, {linspace=[a,b,n]}, {logspace=[a,b,n]}
    [random]                         # {uniform|normal|lognormal|loguniform = [p1, p2]}, {choice=[...]}
    [metrics]
    window = [2.0, 10.0]             # s; default [min(2 s, T), T]
    [sensitivity]                    # optional: method = "sobol", samples = N (a power of
                                     # two); the draws are then a Saltelli design (sensitivity.py)

Sample ``i`` is grid point ``g = i // samples`` and draw ``s = i % samples``.  The value of
random key ``k`` in draw ``s`` comes from its own generator,
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(s, crc32(k))))``, so a sample
replays alone from (seed, index), every grid point sees the same draws (common random
numbers: a map compares designs on the same plants), and adding a key leaves the other
keys' draws unchanged.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from .._validation import unknown_key_message
from ..errors import ParameterError
from ..experiments.scenario import (
    ARM_FIELDS,
    RUNS,
    builtin_names,
    dump_toml,
    load_scenario,
    resolve_key,
    set_path,
)
from . import design

TOP_KEYS = {
    "scenario": "",
    "title": "",
    "description": "",
    "runs": [],
    "seed": 0,
    "samples": 1,
    "chunk_size": 0,
    "set": {},
    "grid": {},
    "random": {},
    "metrics": {},
    "sensitivity": {},
}
METRIC_KEYS = {"window": []}
DISTRIBUTIONS = {
    "uniform": "[low, high], low < high",
    "normal": "[mean, std], std >= 0",
    "lognormal": "[mu, sigma] of log(x), sigma >= 0",
    "loguniform": "[low, high], 0 < low < high",
    "choice": "[value, ...], non-empty",
}
GRIDS = {"linspace": "[start, stop, n]", "logspace": "[start_exponent, stop_exponent, n]"}

#: The largest sweep a file may ask for (samples = grid points x draws).  Every sample keeps
#: a row of the sample table and a record per run in memory and on disk (about
#: BYTES_PER_SAMPLE + BYTES_PER_RUN per run), and each run costs about SECONDS_PER_STEP per
#: RK4 step (a 10-s feasible-case1 run, 10000 steps, takes about 20 ms: README).
MAX_SAMPLES = 1_000_000
BYTES_PER_SAMPLE = 600
BYTES_PER_RUN = 1500
SECONDS_PER_STEP = 2e-6


def _err(where: str, msg: str) -> ParameterError:
    return ParameterError(f"sweep {where}: {msg}")


def _num(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class Distribution:
    kind: str
    params: tuple

    def draw(self, rng: np.random.Generator):
        p = self.params
        if self.kind == "uniform":
            return float(rng.uniform(p[0], p[1]))
        if self.kind == "normal":
            return float(rng.normal(p[0], p[1]))
        if self.kind == "lognormal":
            return float(rng.lognormal(p[0], p[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(p[0]), math.log(p[1]))))
        return p[int(rng.integers(len(p)))]  # choice

    def describe(self) -> str:
        return f"{self.kind}{list(self.params)}"

    def toml(self, fmt) -> str:
        return f"{{ {self.kind} = {fmt(list(self.params))} }}"


@dataclass(frozen=True)
class PerLink:
    """One independent distribution per link (``[{...}, {...}]``); draws a list."""

    dists: tuple[Distribution, ...]
    kind = "per_link"

    def draw_for(self, seed: int, s: int, key: str) -> list:
        out = []
        for j, d in enumerate(self.dists):
            ss = np.random.SeedSequence(seed, spawn_key=(s, zlib.crc32(f"{key}[{j + 1}]".encode())))
            out.append(d.draw(np.random.default_rng(ss)))
        return out

    def describe(self) -> str:
        return "per link: " + ", ".join(d.describe() for d in self.dists)

    def toml(self, fmt) -> str:
        return "[" + ", ".join(d.toml(fmt) for d in self.dists) + "]"


@dataclass(frozen=True)
class Sensitivity:
    """A ``[sensitivity]`` table: ``method`` and ``base_samples`` (N); the sweep runs the
    Saltelli design of N * (d + 2) samples over its d drawn parameters."""

    method: str
    base_samples: int

    def value(self, spec: SweepSpec, key: str, s: int):
        return design.design_value(spec, key, s)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: what to run and how to expand it into samples."""

    scenario: str
    cfg: dict  # the resolved base scenario (with [set] applied): workers need no files
    runs: tuple[str, ...]
    seed: int
    samples: int
    set: dict
    grid: dict  # dotted key -> tuple of values
    random: dict  # dotted key -> Distribution
    window: tuple[float, float] | None
    chunk_size: int = 0
    title: str = ""
    description: str = ""
    source: str = ""
    #: a [sensitivity] table: the draws are a Saltelli design (see ``sensitivity.py``)
    sensitivity: Sensitivity | None = None

    # -- expansion -------------------------------------------------------------------
    @property
    def n_grid(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @property
    def n_samples(self) -> int:
        return self.n_grid * self.samples

    @property
    def keys(self) -> list[str]:
        return list(self.grid) + list(self.random)

    def grid_point(self, g: int) -> dict:
        out = {}
        for key in reversed(self.grid):  # the last key varies fastest (itertools.product)
            vals = self.grid[key]
            g, j = divmod(g, len(vals))
            out[key] = vals[j]
        return {k: out[k] for k in self.grid}

    def draw(self, s: int) -> dict:
        return {key: self.draw_key(key, s) for key in self.random}

    def draw_key(self, key: str, s: int):
        """The value of random key ``key`` in draw ``s``."""
        dist = self.random[key]
        if self.sensitivity is not None:
            return self.sensitivity.value(self, key, s)
        if isinstance(dist, PerLink):
            return dist.draw_for(self.seed, s, key)
        ss = np.random.SeedSequence(self.seed, spawn_key=(s, zlib.crc32(key.encode())))
        return dist.draw(np.random.default_rng(ss))

    def sample(self, i: int) -> dict:
        """The swept values of sample ``i`` (grid point, then draw), from (seed, i) alone."""
        if not (isinstance(i, int) and 0 <= i < self.n_samples):
            raise ParameterError(
                f"sweep sample index must be an integer in [0, {self.n_samples}), got {i!r}"
            )
        g, s = divmod(i, self.samples)
        return {**self.grid_point(g), **self.draw(s)}

    def table(self) -> list[dict]:
        """Every sample: index, grid point, draw and the swept values (the expanded table)."""
        draws = [self.draw(s) for s in range(self.samples)]
        rows = []
        for g in range(self.n_grid):
            gp = self.grid_point(g)
            for s in range(self.samples):
                rows.append(
                    {"sample": g * self.samples + s, "grid_point": g, "draw": s, **gp, **draws[s]}
                )
        return rows

    def sample_cfg(self, i: int | None = None, values: dict | None = None) -> dict:
        """The scenario dict of sample ``i`` (or of the given swept values)."""
        cfg = copy.deepcopy(self.cfg)
        for key, val in (self.sample(i) if values is None else values).items():
            set_path(cfg, key, val)
        return cfg

    def window_for(self, t_final: float) -> tuple[float, float]:
        if self.window is None:
            return (min(2.0, t_final), t_final)
        return self.window

    # -- rendering -------------------------------------------------------------------
    def to_toml(self) -> str:
        """The resolved sweep file (the base scenario inlined under [scenario_cfg])."""

        def fmt(v):
            return dump_toml({"v": v}).split("=", 1)[1].strip()

        lines = [f"scenario = {fmt(self.scenario)}"]
        if self.title:
            lines.append(f"title = {fmt(self.title)}")
        if self.description:
            lines.append(f"description = {fmt(self.description)}")
        lines += [
            f"runs = {fmt(list(self.runs))}",
            f"seed = {self.seed}",
            f"samples = {self.samples}",
        ]
        if self.chunk_size:
            lines.append(f"chunk_size = {self.chunk_size}")
        lines.append("\n[set]")
        lines += [f'"{k}" = {fmt(v)}' for k, v in self.set.items()]
        lines.append("\n[grid]")
        lines += [f'"{k}" = {fmt(list(v))}' for k, v in self.grid.items()]
        lines.append("\n[random]")
        lines += [f'"{k}" = {d.toml(fmt)}' for k, d in self.random.items()]
        if self.sensitivity is not None:
            lines.append("\n[sensitivity]")
            lines.append(f"method = {fmt(self.sensitivity.method)}")
            lines.append(f"samples = {self.sensitivity.base_samples}")
        lines.append("\n[metrics]")
        if self.window is not None:
            lines.append(f"window = {fmt(list(self.window))}")
        return "\n".join(lines) + "\n"

    def digest(self) -> str:
        """A hash of everything that decides the results (for --resume)."""
        blob = json.dumps(
            [self.to_toml(), dump_toml(self.cfg)], sort_keys=True, default=str
        ).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


# -- parsing -------------------------------------------------------------------------
def _scenario_key(key: str, where: str) -> str:
    try:
        return resolve_key(key)
    except ParameterError as exc:
        raise _err(where, f"{key!r} is not a scenario key: {exc}") from None


def _check_value(cfg: dict, key: str, value, where: str) -> None:
    try:
        set_path(copy.deepcopy(cfg), key, value)
    except (ParameterError, TypeError) as exc:
        raise _err(where, str(exc)) from None


def spec_default(cfg: dict, key: str):
    """The value ``key`` has in ``cfg`` after a probe set (None for unset arm keys)."""
    d = cfg
    for p in key.split("."):
        d = d[p]
    return d if d is not None else []


def _grid_size(key: str, spec, where: str) -> int:
    """The number of values of grid ``key`` (checked before anything is expanded)."""
    if isinstance(spec, list):
        if not spec:
            raise _err(where, f"grid {key}: an empty list of values")
        return len(spec)
    if isinstance(spec, dict):
        if len(spec) != 1 or next(iter(spec)) not in GRIDS:
            raise _err(
                where,
                f"grid {key}: expected a list of values or one of "
                + ", ".join(f"{{{k} = {v}}}" for k, v in GRIDS.items())
                + f", got {spec!r}",
            )
        kind, p = next(iter(spec.items()))
        if not (isinstance(p, list) and len(p) == 3 and _num(p[0]) and _num(p[1])):
            raise _err(where, f"grid {key}: {kind} needs {GRIDS[kind]}, got {p!r}")
        if not (isinstance(p[2], int) and not isinstance(p[2], bool) and p[2] >= 1):
            raise _err(where, f"grid {key}: {kind} n must be an integer >= 1, got {p[2]!r}")
        return p[2]
    raise _err(where, f"grid {key}: expected a list or a table, got {spec!r}")


def _has_nan(v) -> bool:
    if isinstance(v, float):
        return math.isnan(v)
    if isinstance(v, list | tuple):
        return any(_has_nan(x) for x in v)
    return False


def _grid_values(key: str, spec, where: str) -> tuple:
    """The values of grid ``key`` (its size checked by :func:`_grid_size` first)."""
    if isinstance(spec, list):
        for v in spec:
            if _has_nan(v):
                raise _err(where, f"grid {key}: a value is NaN ({v!r}); values must be numbers")
        return tuple(spec)
    kind, p = next(iter(spec.items()))
    fn = np.linspace if kind == "linspace" else np.logspace
    with np.errstate(over="ignore", invalid="ignore"):
        vals = fn(p[0], p[1], p[2])
    if not np.isfinite(vals).all():
        bad = float(vals[~np.isfinite(vals)][0])
        what = f"10^{max(p[0], p[1])!r}" if kind == "logspace" else f"{bad!r}"
        raise _err(
            where,
            f"grid {key}: {kind} {p!r} reaches {what}, which is not a finite float "
            f"(the largest is {np.finfo(float).max:.4g}); every grid value must be finite",
        )
    return tuple(float(x) for x in vals)


def _distribution(key: str, spec, where: str) -> Distribution:
    if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS):
        names = ", ".join(DISTRIBUTIONS)
        if isinstance(spec, dict) and len(spec) == 1:
            from .._validation import nearest

            near = nearest(next(iter(spec)), list(DISTRIBUTIONS))
            hint = f"; did you mean {near!r}?" if near else ""
            raise _err(
                where, f"random {key}: unknown distribution {next(iter(spec))!r}{hint} ({names})"
            )
        raise _err(where, f"random {key}: expected a table {{distribution = [...]}} ({names})")
    kind, p = next(iter(spec.items()))
    want = DISTRIBUTIONS[kind]
    if kind == "choice":
        if not (isinstance(p, list) and p):
            raise _err(where, f"random {key}: choice needs {want}, got {p!r}")
        return Distribution(kind, tuple(p))
    if not (isinstance(p, list) and len(p) == 2 and all(_num(x) for x in p)):
        raise _err(where, f"random {key}: {kind} needs {want} (finite numbers), got {p!r}")
    a, b = float(p[0]), float(p[1])
    if kind in ("uniform", "loguniform") and not a < b:
        raise _err(where, f"random {key}: {kind} needs low < high, got low = {a}, high = {b}")
    if kind == "loguniform" and a <= 0:
        raise _err(where, f"random {key}: loguniform needs 0 < low, got low = {a}")
    if kind in ("normal", "lognormal") and b < 0:
        what = "std" if kind == "normal" else "sigma"
        raise _err(where, f"random {key}: {kind} {what} must be >= 0, got {b}")
    return Distribution(kind, (a, b))


def parse_sweep(
    data: dict,
    *,
    source: str = "<dict>",
    base_dir: Path | None = None,
    overrides: dict | None = None,
) -> SweepSpec:
    """Validate a parsed sweep file (a dict as TOML gives it) into a :class:`SweepSpec`."""
    where = source
    for key in data:
        if key not in TOP_KEYS:
            raise _err(where, unknown_key_message(key, TOP_KEYS, "sweep file"))
    for key in ("set", "grid", "random", "metrics"):
        if not isinstance(data.get(key, {}), dict):
            raise _err(where, f"[{key}] must be a table, got {data[key]!r}")
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise _err(where, "'scenario' (a built-in name or the path of a .toml file) is required")
    if scenario not in builtin_names() and base_dir is not None:
        p = Path(scenario)
        if not p.is_absolute() and (base_dir / p).is_file():
            scenario = str(base_dir / p)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(where, f"seed must be an integer >= 0, got {seed!r}")
    raw_set = {**data.get("set", {}), **(overrides or {})}
    sets = {_scenario_key(k, where + " [set]"): v for k, v in raw_set.items()}
    try:
        cfg = load_scenario(scenario, sets)
    except ParameterError as exc:
        raise _err(where, str(exc)) from None
    all_runs = RUNS[cfg["case"]]
    if cfg["controller"].get("law") == "lqr":  # the LQR baseline run of the scenario
        all_runs = (*all_runs, "lqr")
    runs = data.get("runs", []) or list(all_runs)
    if not (isinstance(runs, list) and all(isinstance(r, str) for r in runs)):
        raise _err(where, f"runs must be a list of run names, got {runs!r}")
    for r in runs:
        if r not in all_runs:
            raise _err(where, unknown_key_message(r, dict.fromkeys(all_runs), "run"))
    if len(set(runs)) != len(runs):
        raise _err(where, f"runs lists a run twice: {runs!r}")
    sizes: dict[str, int] = {}
    for k, spec in data.get("grid", {}).items():
        key = _scenario_key(k, where + " [grid]")
        if key in sets or key in sizes:
            raise _err(where, f"grid key {key} is also set elsewhere in the file")
        sizes[key] = _grid_size(key, spec, where)
    sensitivity = None
    if "sensitivity" in data:
        method, base, design_samples = design.parse_table(data, where)
        sensitivity = Sensitivity(method, base)
    elif "samples" not in data and data.get("random"):
        raise _err(where, "'samples' (random draws per grid point) is required with [random]")
    samples = data.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples <= 0:
        raise _err(where, f"samples must be an integer >= 1, got {samples!r}")
    if sensitivity is not None:
        samples = design_samples
    _check_size(cfg, runs, sizes, samples, where)
    grid: dict[str, tuple] = {}
    for key, spec in zip(sizes, data.get("grid", {}).values(), strict=True):
        vals = _grid_values(key, spec, where)
        # a linspace / logspace gives floats of one kind: its ends stand for every value
        probe = vals if isinstance(spec, list) else (vals[0], vals[-1])
        for v in probe:
            _check_value(cfg, key, v, where + " [grid]")
        grid[key] = vals
    random: dict[str, Distribution] = {}
    for k, spec in data.get("random", {}).items():
        key = _scenario_key(k, where + " [random]")
        if key in sets or key in grid or key in random:
            raise _err(where, f"random key {key} is also set or gridded elsewhere in the file")
        if isinstance(spec, list):  # one distribution per link, drawn independently
            if not spec:
                raise _err(where, f"random {key}: an empty list of distributions")
            dist = PerLink(
                tuple(_distribution(f"{key}[{j + 1}]", d, where) for j, d in enumerate(spec))
            )
            probe = [d.params[0] for d in dist.dists]
            _check_value(cfg, key, probe, where + " [random]")
            if not isinstance(spec_default(cfg, key), list):
                raise _err(where, f"random {key}: a list of distributions needs a per-link key")
            if key in ARM_FIELDS:
                from ..experiments.runner import arm_params

                n = arm_params(cfg).n_links
                if len(dist.dists) != n:
                    raise _err(
                        where,
                        f"random {key}: {len(dist.dists)} distributions for an arm of {n} links",
                    )
        else:
            dist = _distribution(key, spec, where)
            probes = dist.params if dist.kind == "choice" else (dist.params[0],)
            for v in probes:
                _check_value(cfg, key, v, where + " [random]")
        random[key] = dist
    if samples > 1 and not random:
        raise _err(where, f"samples = {samples} repeats identical runs: add a [random] table")
    chunk = data.get("chunk_size", 0)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 0:
        raise _err(where, f"chunk_size must be an integer >= 0 (0 = automatic), got {chunk!r}")
    metrics = data.get("metrics", {})
    for k in metrics:
        if k not in METRIC_KEYS:
            raise _err(where, unknown_key_message(k, METRIC_KEYS, "[metrics]"))
    window = metrics.get("window")
    if window is not None:
        if not (isinstance(window, list) and len(window) == 2 and all(_num(x) for x in window)):
            raise _err(where, f"metrics.window must be [t0, t1] in s, got {window!r}")
        if not 0.0 <= window[0] < window[1]:
            raise _err(where, f"metrics.window needs 0 <= t0 < t1 (s), got {window!r}")
        window = (float(window[0]), float(window[1]))
    for text in ("title", "description"):
        if not isinstance(data.get(text, ""), str):
            raise _err(where, f"{text} must be a string")
    spec = SweepSpec(
        scenario=str(scenario),
        cfg=cfg,
        runs=tuple(runs),
        seed=seed,
        samples=samples,
        set=sets,
        grid=grid,
        random=random,
        window=window,
        chunk_size=chunk,
        title=data.get("title", ""),
        description=data.get("description", ""),
        source=source,
        sensitivity=sensitivity,
    )
    if sensitivity is not None:
        design.check_spec(spec, where)
    _check_base(spec, where)
    _check_window(spec, where)
    _check_draws(spec, where)
    return spec


def _human_bytes(b: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if b < 1000 or unit == "PB":
            return f"{b:.3g} {unit}"
        b /= 1000
    return f"{b:.3g} PB"  # pragma: no cover


def _check_size(cfg: dict, runs: list, sizes: dict, samples: int, where: str) -> None:
    """Refuse a sweep larger than MAX_SAMPLES before anything is expanded or allocated."""
    n_grid = math.prod(sizes.values()) if sizes else 1
    n = n_grid * samples
    if n <= MAX_SAMPLES:
        return
    n_runs = len(runs) or 2
    mem = n * (BYTES_PER_SAMPLE + n_runs * BYTES_PER_RUN)
    s = cfg["sim"]
    steps = s["t_final"] / s["dt"] if _num(s["t_final"]) and _num(s["dt"]) and s["dt"] > 0 else 0
    hours = n * n_runs * max(steps, 0) * SECONDS_PER_STEP / 3600
    raise _err(
        where,
        f"{n_grid} grid point(s) x {samples} draw(s) = {n} samples (x {n_runs} runs) exceed "
        f"the limit of {MAX_SAMPLES} samples per sweep: the sample table and the results "
        f"would need about {_human_bytes(mem)} of memory and the runs about {hours:.3g} "
        "core-hours; split it into several sweeps (other seeds) or use fewer samples",
    )


def _check_base(spec: SweepSpec, where: str) -> None:
    """The scenario with the file's [set] values goes through the scenario's own validation
    (the arm, the controllers, the loop's Ts, dt, integrator, max_state and t_final) when the
    file is read: a bad fixed value would make every sample fail."""
    try:
        _validate_cfg(spec.cfg, spec.runs)
    except (ParameterError, TypeError, ValueError) as exc:
        if spec.grid:  # the failure may be the base value of a gridded key: try grid point 0
            try:
                _validate_cfg(spec.sample_cfg(values=spec.grid_point(0)), spec.runs)
                return
            except (ParameterError, TypeError, ValueError):
                pass
        fixed = ", ".join(f"{k} = {v!r}" for k, v in spec.set.items()) or "none"
        raise _err(
            where,
            f"the scenario {spec.scenario!r} with the file's fixed values ([set]: {fixed}) "
            f"is invalid, so every sample would fail: {type(exc).__name__}: {exc}",
        ) from None


def _validate_cfg(cfg: dict, runs) -> None:
    from ..experiments.runner import build, closed_loop

    setup = build(cfg)
    for run in runs:  # the loop as the engine builds it (its plant effects too)
        loop = closed_loop(setup, run)
        loop._start_run(cfg["sim"]["t_final"], buffers=False)  # t_final > 0, >= Ts, k·Ts


def _values_of(spec: SweepSpec, key: str) -> list:
    """Every value ``key`` takes in the sweep, or None where it is drawn at random."""
    if key in spec.random:
        return None
    if key in spec.grid:
        return list(spec.grid[key])
    return [spec_default(spec.cfg, key)]


def _check_window(spec: SweepSpec, where: str) -> None:
    """metrics.window must lie inside every run and hold a controller sample."""
    if spec.window is None:
        return
    t0, t1 = spec.window
    finals = _values_of(spec, "sim.t_final")
    periods = _values_of(spec, "sim.sample_period")
    for T in finals or ():
        if _num(T) and t1 > T * (1 + 1e-12):
            raise _err(
                where,
                f"metrics.window [{t0}, {t1}] s ends after the run (sim.t_final = {T} s): its "
                f"metrics would be undefined; choose t1 <= {T} s",
            )
    for Ts in periods or ():
        if _num(Ts) and Ts > 0 and math.ceil(t0 / Ts - 1e-9) * Ts > t1 * (1 + 1e-12):
            raise _err(
                where,
                f"metrics.window [{t0}, {t1}] s holds no controller sample (Ts = {Ts} s): its "
                "metrics would be undefined; widen it",
            )


def _check_draws(spec: SweepSpec, where: str) -> None:
    """Every random draw of the sweep must be a finite number (e.g. a lognormal overflows)."""
    for key, dist in spec.random.items():
        if isinstance(dist, Distribution) and dist.kind == "choice":
            for v in dist.params:
                if _has_nan(v):
                    raise _err(where, f"random {key}: choice holds NaN ({v!r})")
            continue
        for s in range(spec.samples):
            try:
                v = spec.draw_key(key, s)
            except (OverflowError, ValueError) as exc:  # e.g. uniform over a range > 1.8e308
                raise _err(
                    where, f"random {key}: {dist.describe()} cannot be drawn: {exc}"
                ) from None
            vals = v if isinstance(v, list) else [v]
            if any(isinstance(x, float) and not math.isfinite(x) for x in vals):
                raise _err(
                    where,
                    f"random {key}: {dist.describe()} draws {v!r} in draw {s} (seed "
                    f"{spec.seed}): not a finite number (a lognormal overflows beyond "
                    "exp(709.78)); narrow the distribution",
                )


def builtin_studies() -> list[str]:
    from importlib import resources

    folder = resources.files("flexarm") / "sweep" / "studies"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_sweep(spec: str | Path | dict | SweepSpec, overrides: dict | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from a file path, a built-in study name, a dict or a spec."""
    if isinstance(spec, SweepSpec):
        if overrides:
            raise ParameterError("sweep overrides need a file or a dict, not a SweepSpec")
        return spec
    if isinstance(spec, dict):
        return parse_sweep(spec, overrides=overrides)
    name = str(spec)
    path = Path(name)
    if name in builtin_studies():
        from importlib import resources

        text = (resources.files("flexarm") / "sweep" / "studies" / f"{name}.toml").read_text(
            encoding="utf-8"
        )
        source, base = f"builtin:{name}", None
    elif path.is_file():
        source, base = str(path), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ParameterError(
                f"sweep file {source} is not valid UTF-8 text (byte {exc.start}: {exc.reason}); "
                "TOML files must be UTF-8"
            ) from None
        except OSError as exc:
            raise ParameterError(
                f"sweep file {source} cannot be read: {exc.strerror or exc}"
            ) from None
    else:
        raise ParameterError(
            f"sweep file {name!r} not found (built-in studies: {', '.join(builtin_studies())})"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"sweep {source}: invalid TOML: {exc}") from None
    return parse_sweep(data, source=source, base_dir=base, overrides=overrides)


def value_text(v: Any) -> str | float:
    """A table value for CSV / NetCDF: numbers as floats, strings as they are, anything
    else (lists, booleans) as TOML text."""
    if _num(v):
        return float(v)
    if isinstance(v, str):
        return v
    return dump_toml({"v": v}).split("=", 1)[1].strip()
