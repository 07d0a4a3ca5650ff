"""The benchmark's plan, its chunks of runs and their files (docs/benchmark.md, "Resume").

A :class:`Plan` is everything that defines the runs: the controllers (a user's by the
absolute path, function and SHA-256 of its file), the tasks (as shortened), the tests,
the draws per cell, the seed, Ts, the RK4 step and the flexarm version; its
:meth:`Plan.digest` names it.  The job list is a pure function of the plan: task by task,
draw by draw (``(test, j)``, drawn from ``rng_for(seed, test, j)``), controller by
controller.  A chunk is a range ``[a, b)`` of jobs of one task, run by :func:`run_chunk`
as one :func:`flexarm.simulate_batch` call, in any process (a Dask worker rebuilds what it
needs from the plan: :func:`context`); since every run is a pure function of (plan, job),
the results are bitwise the same whatever the chunks, their order or the process.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..status import RUN_STATUSES
from ..sweep._store import _check_abort, _chunk_name, _ranges, _unseal, drop_damaged
from .controllers import BUILTIN, Entry, load_user_controller, on_plant
from .robustness import TESTS, rng_for
from .tasks import DT, SAMPLE_PERIOD, TASKS, Task

PLAN_FORMAT = "flexarm-benchmark-plan-1"
CHUNK_FORMAT = "flexarm-benchmark-chunk-1"
CHUNK = 48  # runs per chunk: one simulate_batch call (keep="all": signals in memory)
STATUSES = tuple(s.value for s in RUN_STATUSES)  # a run record's statuses


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _short(task: Task, t_final: float | None) -> Task:
    """``task`` shortened to ``t_final`` (s) for quick checks: the window keeps its length
    share (documented as not the benchmark's numbers)."""
    if t_final is None or t_final >= task.t_final:
        return task
    r = t_final / task.t_final
    from dataclasses import replace

    return replace(task, t_final=t_final, window=(task.window[0] * r, t_final))


def task_settings(t: Task) -> dict:
    return dict(
        t_final=t.t_final,
        window=list(t.window),
        main=t.main,
        bound=t.bound,
        unit=t.unit,
        description=t.description,
    )


@dataclass(frozen=True)
class Plan:
    """What defines a benchmark's runs.

    ``controllers``: (name, spec, sha256) in run order: spec None for a built-in, else
    ``NAME=/absolute/FILE.py:FUNCTION`` with the SHA-256 of the file; ``tasks``, ``tests``
    (names, nominal first when added), ``samples`` (draws per cell), ``seed``, ``t_final``
    (s, or None: the tasks' own)."""

    controllers: tuple[tuple[str, str | None, str | None], ...]
    tasks: tuple[str, ...]
    tests: tuple[str, ...]
    samples: int
    seed: int
    t_final: float | None

    def task_objs(self) -> dict[str, Task]:
        return {k: _short(TASKS[k], self.t_final) for k in self.tasks}

    def draw_keys(self) -> list[tuple[str, int]]:
        """(test, j) of every draw, in run order."""
        return [
            (test, j)
            for test in self.tests
            for j in range(1 if TESTS[test].deterministic else self.samples)
        ]

    def jobs(self) -> list[tuple[str, str, str, int]]:
        """(controller, task, test, j) of every run, in run order."""
        names = [c[0] for c in self.controllers]
        return [
            (name, tname, test, j)
            for tname in self.tasks
            for test, j in self.draw_keys()
            for name in names
        ]

    def body(self) -> dict:
        """The plan as JSON (plan.json holds it, sealed)."""
        ctrls = []
        for name, spec, sha in self.controllers:
            if spec is None:
                ctrls.append({"name": name, "source": "built-in"})
            else:
                path, func = spec.split("=", 1)[1].rsplit(":", 1)
                ctrls.append({"name": name, "source": path, "function": func, "sha256": sha})
        return {
            "controllers": ctrls,
            "tasks": {k: task_settings(t) for k, t in self.task_objs().items()},
            "tests": {k: TESTS[k].description for k in self.tests},
            "samples": self.samples,
            "seed": self.seed,
            "t_final": self.t_final,
            "sample_period": SAMPLE_PERIOD,
            "dt": DT,
            "flexarm": __version__,
        }

    def digest(self) -> str:
        blob = json.dumps(self.body(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def manifest(self) -> dict:
        return {
            "format": PLAN_FORMAT,
            "digest": self.digest(),
            "runs": len(self.jobs()),
            **self.body(),
        }


def make_plan(entries: dict[str, Entry], tasks, tests, samples, seed, t_final) -> Plan:
    ctrls = []
    for name, e in entries.items():
        if e.source == "built-in":
            ctrls.append((name, None, None))
        else:
            spec = f"{name}={Path(e.source).resolve()}:{e.function}"
            ctrls.append((name, spec, file_sha256(e.source)))
    return Plan(tuple(ctrls), tuple(tasks), tuple(tests), samples, seed, t_final)


# ----------------------------------------------------------------- a process's context
class Context:
    """What the runs of a plan need in one process: the design arm, the controllers
    designed on it, the (shaped) references, the draws and the plants (built once)."""

    def __init__(self, plan: Plan, entries: dict[str, Entry] | None = None):
        from ..model import FlexibleArm, paper_arm

        self.plan = plan
        self.entries = {}
        for name, spec, sha in plan.controllers:
            if entries is not None:  # the caller's, loaded when the plan was made
                self.entries[name] = entries[name]
                continue
            if spec is None:
                self.entries[name] = BUILTIN[name]
                continue
            e = load_user_controller(spec)
            path = Path(e.source)
            if file_sha256(path) != sha:
                raise RuntimeError(
                    f"controller {name}: {path} changed after the benchmark's plan was made "
                    "(its SHA-256 differs): run the benchmark again"
                )
            self.entries[name] = e
        design = FlexibleArm(paper_arm(n_modes=2, damping_ratio=0.02))
        self.design = design
        self.built = {name: e.factory(design, SAMPLE_PERIOD) for name, e in self.entries.items()}
        self.task_objs = plan.task_objs()
        self.refs = {}
        for tk in self.task_objs.values():
            base = tk.reference(design.n)
            n_rows = round(tk.t_final / SAMPLE_PERIOD) + 1
            for name, e in self.entries.items():
                r = base
                if e.shape is not None:  # tabulated once: a table is on the compiled path
                    r = e.shape(design, self.built[name], base).tabulate(SAMPLE_PERIOD, n_rows)
                self.refs[name, tk.name] = r
        # the draws: the same plant for every controller and task
        self.draws = {
            (test, j): TESTS[test].draw(design.params, rng_for(plan.seed, test, j), plan.seed)
            for test, j in plan.draw_keys()
        }
        self.jobs = plan.jobs()
        self._arms: dict = {}
        self._lock = threading.Lock()

    def plant_of(self, d):
        from ..model import FlexibleArm

        if d.params is None:
            return self.design
        key = repr(d.params)
        with self._lock:
            arm = self._arms.get(key)
        if arm is None:
            arm = FlexibleArm(d.params)
            with self._lock:
                arm = self._arms.setdefault(key, arm)
        return arm


_CONTEXTS: dict[str, Context] = {}
_CONTEXTS_LOCK = threading.Lock()


def context(plan: Plan, entries: dict[str, Entry] | None = None) -> Context:
    """The :class:`Context` of ``plan`` in this process (built on first use, kept; from
    ``entries`` where given, else the controllers are loaded from the plan)."""
    key = plan.digest()
    with _CONTEXTS_LOCK:
        ctx = _CONTEXTS.get(key)
        if ctx is None:
            ctx = Context(plan, entries)
            _CONTEXTS.clear()  # one benchmark at a time per process
            _CONTEXTS[key] = ctx
    return ctx


def forget(plan: Plan) -> None:
    """Drop ``plan``'s context from this process (after its benchmark)."""
    with _CONTEXTS_LOCK:
        _CONTEXTS.pop(plan.digest(), None)


def warm_worker(plan: Plan) -> bool:
    """Build the plan's context on a Dask worker before its chunks arrive."""
    context(plan)
    return True


# --------------------------------------------------------------------------- one chunk
def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f8").tobytes()).decode("ascii")


def _unb64(text: str, shape: tuple[int, ...]) -> np.ndarray:
    raw = base64.b64decode(text.encode("ascii"), validate=True)
    if len(raw) != 8 * math.prod(shape):
        raise ValueError(f"holds {len(raw)} bytes, expected {8 * math.prod(shape)}")
    return np.frombuffer(raw, dtype="<f8").reshape(shape).astype(float)


@dataclass(frozen=True)
class NominalTrace:
    """A nominal run's tip-angle error per link (rad) at the logged instants ``time`` (s)
    (what the figures draw; the chunk files keep it exactly, as float64 base64)."""

    time: np.ndarray
    tip_error: np.ndarray

    def to_json(self) -> dict:
        rows, links = self.tip_error.shape
        return {
            "rows": rows,
            "links": links,
            "time": _b64(self.time),
            "tip_error": _b64(self.tip_error),
        }

    @classmethod
    def from_json(cls, d) -> NominalTrace:
        if not isinstance(d, dict):
            raise ValueError("is not an object")
        rows, links = d.get("rows"), d.get("links")
        if not (isinstance(rows, int) and isinstance(links, int) and rows >= 1 and links >= 1):
            raise ValueError(f"has rows {rows!r}, links {links!r}")
        try:
            return cls(_unb64(d["time"], (rows,)), _unb64(d["tip_error"], (rows, links)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"cannot be decoded ({type(exc).__name__}: {exc})") from None


def _encode(x):
    """A metric for JSON: a non-finite float as its text ("inf", "-inf", "nan")."""
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x


def _decode(x, what: str) -> float:
    if isinstance(x, str) and x in ("inf", "-inf", "nan"):
        return float(x)
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise ValueError(f"{what} is {x!r}, not a number")
    return float(x)


def run_chunk(payload, ab: tuple[int, int], abort=None):
    """Run jobs ``ab`` = [a, b) of ``payload`` = (plan, workers): (records, traces) and
    (wall s, CPU s of this thread).  ``abort`` (a threading.Event) ends it with
    ChunkAborted before the batch starts."""
    from ..sim import ClosedLoop, simulate_batch

    t, c = time.perf_counter(), time.thread_time()
    plan, workers = payload
    ctx = context(plan)
    a, b = ab
    chunk = ctx.jobs[a:b]
    tnames = {jb[1] for jb in chunk}
    if len(tnames) != 1:  # pragma: no cover - a bookkeeping bug
        raise RuntimeError(f"benchmark: chunk {a}..{b - 1} spans tasks {sorted(tnames)}")
    tname = chunk[0][1]
    tk = ctx.task_objs[tname]
    loops, plants = [], []
    for name, _t, test, j in chunk:
        _check_abort(abort)
        d = ctx.draws[test, j]
        plant = ctx.plant_of(d)
        ctrl = on_plant(ctx.built[name], ctx.design, plant)
        loops.append(
            ClosedLoop(
                plant,
                ctrl,
                ctx.refs[name, tname],
                disturbance=tk.disturbance(),
                effects=d.effects_for(tk.window),
                dt=DT,
            )
        )
        plants.append(plant)
    _check_abort(abort)
    results = simulate_batch(loops, tk.t_final, workers=workers, keep="all")
    records, traces = [], {}
    for k, ((name, _t, test, j), res, plant) in enumerate(zip(chunk, results, plants, strict=True)):
        d = ctx.draws[test, j]
        ok = res.status == "ok"
        m = tk.metrics(res, plant) if ok else {}
        main = m.get(tk.main, math.inf)
        success = bool(ok and math.isfinite(main) and main <= tk.bound)
        records.append(
            dict(
                controller=name,
                task=tname,
                test=test,
                draw=j,
                plant=d.label,
                status=res.status.value,
                message="" if ok else str(res.message)[:200],
                main_metric=tk.main,
                value=main,
                success=success,
                **{f"m_{key}": val for key, val in m.items()},
            )
        )
        if test == "nominal":
            n = plant.n
            lengths = np.array([lk.length for lk in plant.params.links])
            tip = res.q[:, :n] + res.tip_deflection / lengths
            traces[a + k] = NominalTrace(np.array(res.time, float), tip - res.y_ref)
    del results, loops
    return (records, traces), (time.perf_counter() - t, time.thread_time() - c)


# ------------------------------------------------------------------------ chunk files
def chunk_body(plan: Plan, a: int, b: int, records: list[dict], traces: dict) -> dict:
    return {
        "format": CHUNK_FORMAT,
        "digest": plan.digest(),
        "start": a,
        "stop": b,
        "records": [{k: _encode(v) for k, v in r.items()} for r in records],
        "traces": {str(i): tr.to_json() for i, tr in traces.items()},
    }


def _check_chunk(plan: Plan, jobs, data: dict, p: Path):
    """The chunk's (a, b, records, traces), checked against the plan's jobs."""
    a, b = data.get("start"), data.get("stop")
    if data.get("digest") != plan.digest():
        raise ValueError("belongs to another benchmark (its plan digest differs)")
    if not (isinstance(a, int) and isinstance(b, int) and p.name == _chunk_name(a, b)):
        raise ValueError(f"its runs ({a!r}..{b!r}) do not match its name")
    if not 0 <= a < b <= len(jobs):
        raise ValueError(f"runs {a}..{b - 1} lie outside the benchmark's {len(jobs)}")
    recs = data.get("records")
    if not isinstance(recs, list) or len(recs) != b - a:
        n = len(recs) if isinstance(recs, list) else 0
        raise ValueError(f"holds {n} records, expected {b - a}")
    out = []
    for i, r in enumerate(recs, start=a):
        if not isinstance(r, dict):
            raise ValueError("holds a record that is not an object")
        key = (r.get("controller"), r.get("task"), r.get("test"), r.get("draw"))
        if key != jobs[i]:
            raise ValueError(f"run {i} is {key!r}, expected {jobs[i]!r}")
        where = f"run {i} {jobs[i]!r}"
        if r.get("status") not in STATUSES:
            raise ValueError(f"{where}: unknown status {r.get('status')!r}")
        if not isinstance(r.get("success"), bool):
            raise ValueError(f"{where}: success is not true or false")
        for k in ("plant", "message", "main_metric"):
            if not isinstance(r.get(k), str):
                raise ValueError(f"{where}: {k} is not a string")
        rec = dict(r)
        for k in rec:
            if k == "value" or k.startswith("m_"):
                rec[k] = _decode(rec[k], f"{where}: {k}")
        if "value" not in rec:
            raise ValueError(f"{where}: no value")
        out.append(rec)
    raw = data.get("traces")
    if not isinstance(raw, dict):
        raise ValueError("holds no traces object")
    want = {str(i) for i in range(a, b) if jobs[i][2] == "nominal"}
    if set(raw) != want:
        raise ValueError(f"holds traces of runs {sorted(raw)}, expected {sorted(want)}")
    traces = {}
    for i, d in raw.items():
        try:
            traces[int(i)] = NominalTrace.from_json(d)
        except ValueError as exc:
            raise ValueError(f"the trace of run {i} {exc}") from None
    return a, b, out, traces


def read_chunks(folder: Path, plan: Plan) -> dict[int, tuple]:
    """Every verified chunk of ``folder``: {a: (a, b, records, traces)}.  A chunk that
    fails a check is reported (DamagedChunkWarning naming the file and why) and removed,
    so its runs are run again."""

    jobs = plan.jobs()
    done: dict[int, tuple] = {}
    owner: dict[int, Path] = {}  # run -> chunk file
    bad: dict[Path, str] = {}
    for p in sorted(folder.glob("chunk-*.json")):
        try:
            a, b, recs, traces = _check_chunk(plan, jobs, _unseal(p, CHUNK_FORMAT), p)
        except ValueError as exc:
            bad[p] = str(exc)
            continue
        clash = [i for i in range(a, b) if i in owner]
        if clash:  # two chunks hold the same run (another chunk size): keep the first
            bad[p] = f"overlaps {owner[clash[0]].name} (run {clash[0]})"
            continue
        for i in range(a, b):
            owner[i] = p
        done[a] = (a, b, recs, traces)
    drop_damaged(bad, "benchmark", "runs")
    return done


def chunks_of(plan: Plan, missing: list[int], size: int) -> list[tuple[int, int]]:
    """The ``missing`` runs cut into chunks of at most ``size`` runs of one task each (a
    fresh run: task by task, ``size`` runs from each task's first)."""
    jobs = plan.jobs()
    by_task: dict[str, list[int]] = {}
    for i in missing:
        by_task.setdefault(jobs[i][1], []).append(i)
    out = []
    for tname in plan.tasks:
        out += _ranges(by_task.get(tname, []), size)
    return out
