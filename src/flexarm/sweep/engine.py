"""Run a sweep: samples in chunks, locally on threads or on a Dask cluster, resumable.

Every (sample, run) ends with a status: ``ok``, ``diverged`` (with ``t_fail``),
``invalid`` (the scenario or the arm rejected the sample's parameters; the message is
kept) or ``error`` (anything else; the message is kept).  A failing sample never stops
the sweep.  Each chunk's results are written atomically as soon as it finishes, so after a
kill ``resume=True`` runs only the samples that no chunk file holds; since every sample is
a pure function of (spec, index), the final results equal an uninterrupted sweep's.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import threading
import time
from pathlib import Path

import numpy as np

from .. import __version__
from .._io import write_text
from ..errors import ParameterError
from ..experiments.runner import arm_params, build, closed_loop
from ..sim import metrics as _reg
from ..status import SWEEP_STATUSES, Status
from . import _store
from ._store import (  # noqa: F401 - shared with the benchmark; re-exported here as before
    ChunkAborted,
    DamagedChunkWarning,
    FolderKind,
    SweepIncomplete,
    SweepLocked,
    SweepStopped,
    _async_raise,
    _check_abort,
    _chunk_name,
    _clean,
    _Dask,
    _Local,
    _OutLock,
    _ranges,
    _sealed,
    _short,
    _stale_temp,
    _Stop,
    _unseal,
    _wait_some,
)
from .spec import SweepSpec, load_sweep, value_text

#: a sample record's statuses: a run's (ok, diverged), then the sweep's own (invalid: its
#: parameters were refused; error: it raised) -- flexarm.status.SWEEP_STATUSES
STATUSES = tuple(s.value for s in SWEEP_STATUSES)
#: the per-output metrics each record holds, then the one-number ones (the registry's
#: ``in_sweeps`` metrics, flexarm.sim.metrics)
METRICS = _reg.SWEPT_VECTORS
SCALARS = _reg.SWEPT_SCALARS


# -- one sample ----------------------------------------------------------------------
def _failed(spec: SweepSpec, i: int, status: str, message: str, n: int) -> list[dict]:
    nan = [math.nan] * n
    return [
        {
            "sample": i,
            "run": run,
            "status": status,
            "t_fail": None,
            "message": message,
            **{k: nan for k in METRICS},
            **{k: math.nan for k in SCALARS},
        }
        for run in spec.runs
    ]


#: Building arms and controllers is Python and LAPACK work (the eigenvalue calls are
#: multithreaded themselves); several threads building at once only contend (measured:
#: 2 threads building took 1.7x the serial time on the 2-core machine).  Chunks therefore
#: build one at a time while the other threads' compiled loops run (nogil).
_BUILD_LOCK = threading.Lock()
_ARMS: dict = {}
_ARMS_LOCK = threading.Lock()
_ARMS_MAX = 16


def _arm(cfg: dict):
    """The sample's FlexibleArm, reused while samples share the arm (design maps).

    A FlexibleArm is immutable once built, so sharing it between loops and threads gives
    the results of a fresh build.
    """
    from ..model import FlexibleArm

    key = (arm_params(cfg), cfg["arm"]["inertia"])
    with _ARMS_LOCK:
        arm = _ARMS.get(key)
    if arm is None:
        arm = FlexibleArm(key[0], inertia=key[1])
        with _ARMS_LOCK:
            if len(_ARMS) >= _ARMS_MAX:
                _ARMS.pop(next(iter(_ARMS)))
            _ARMS[key] = arm
    return arm


def _build_sample(spec: SweepSpec, i: int):
    """(setup, None) or (None, (status, message)) for sample ``i``."""
    try:
        cfg = spec.sample_cfg(i)
        return build(cfg, arm=_arm(cfg)), None
    except (ParameterError, TypeError, ValueError) as exc:
        return None, ("invalid", f"{type(exc).__name__}: {exc}")
    except Exception as exc:
        return None, ("error", f"{type(exc).__name__}: {exc}")


#: Simulations per call of the batch core: a lockstep group's width, so that a stop request
#: (SIGINT / SIGTERM) is honoured within one group of runs.  Results are bitwise the same
#: for any split (simulate_batch equals the loops run one by one).
GROUP = 8


def _batch_summaries(jobs: list[tuple], workers: int, abort=None) -> list[dict]:
    """Run ``jobs`` = [(setup, run, window)] on the batch core; one summary dict each.

    The only place that touches the simulator: ``flexarm.simulate_batch(keep="summary")``,
    calls of at most GROUP loops of one (t_final, window), in input order.
    """
    from ..sim import simulate_batch

    out: list[dict | None] = [None] * len(jobs)
    groups: dict[tuple, list[int]] = {}
    for k, (setup, _run, window) in enumerate(jobs):
        key = (setup.cfg["sim"]["t_final"], tuple(window))
        if key not in groups or len(groups[key][-1]) >= GROUP:
            groups.setdefault(key, []).append([])
        groups[key][-1].append(k)
    pieces = [(key, idx) for key, parts in groups.items() for idx in parts]
    for (t_final, window), idx in pieces:
        _check_abort(abort)
        loops = []
        for k in idx:
            setup, run, _ = jobs[k]
            loops.append(closed_loop(setup, run))
        res = simulate_batch(loops, t_final, workers=workers, keep="summary", window=window)
        for k, r in zip(idx, res, strict=True):
            out[k] = {
                "status": r.status,
                "t_fail": r.t_fail,
                "message": r.message,
                **{m: np.asarray(getattr(r, m), float).tolist() for m in METRICS},
                **{m: float(getattr(r, m)) for m in SCALARS},
            }
    return out  # type: ignore[return-value]


def _window_problem(spec: SweepSpec, cfg: dict) -> str | None:
    """Why the metrics window is undefined for this sample's run (None when it is fine)."""
    s = cfg["sim"]
    T, Ts = s["t_final"], s["sample_period"]
    t0, t1 = spec.window_for(T)
    if t1 > T * (1 + 1e-12):
        return (
            f"metrics.window [{t0}, {t1}] s ends after the run (sim.t_final = {T} s): "
            "its metrics would be undefined"
        )
    if math.ceil(t0 / Ts - 1e-9) * Ts > t1 * (1 + 1e-12):
        return f"metrics.window [{t0}, {t1}] s holds no controller sample (Ts = {Ts} s)"
    return None


def evaluate_samples(spec: SweepSpec, indices, workers: int = 1, abort=None) -> list[dict]:
    """Records of samples ``indices`` (sample-major, then the spec's run order).

    ``abort`` (a ``threading.Event``): when set, the call ends with :class:`ChunkAborted`
    at the next sample build or group of at most GROUP simulations.
    """
    indices = [int(i) for i in indices]
    n = n_outputs(spec)
    built = []
    for i in indices:
        _check_abort(abort)
        with _BUILD_LOCK:  # one build at a time: see _BUILD_LOCK
            setup, fail = _build_sample(spec, i)
        if setup is not None:
            why = _window_problem(spec, setup.cfg)
            if why is not None:  # a drawn t_final shorter than the window
                setup, fail = None, ("invalid", why)
        built.append((setup, fail))
    jobs, owners = [], []
    for i, (setup, _fail) in zip(indices, built, strict=True):
        if setup is None:
            continue
        window = spec.window_for(setup.cfg["sim"]["t_final"])
        for run in spec.runs:
            jobs.append((setup, run, window))
            owners.append((i, run))
    try:
        summaries = _batch_summaries(jobs, workers, abort)
    except Exception:  # the batch as a whole failed: run one by one to isolate the culprit
        summaries = []
        for job in jobs:
            _check_abort(abort)
            try:
                summaries.extend(_batch_summaries([job], 1))
            except Exception as exc:
                summaries.append({"status": "error", "message": _short(exc)})
    by_owner = dict(zip(owners, summaries, strict=True))
    records = []
    for i, (setup, fail) in zip(indices, built, strict=True):
        if setup is None:
            records += _failed(spec, i, fail[0], fail[1], n)
            continue
        for run in spec.runs:
            s = by_owner[(i, run)]
            if s["status"] == "error":
                records += [
                    r for r in _failed(spec, i, "error", s["message"], n) if r["run"] == run
                ]
                continue
            if s["status"] == "ok" and not _finite_metrics(s):
                records += [
                    r
                    for r in _failed(
                        spec,
                        i,
                        "error",
                        "the run finished but its metrics are undefined (not finite) over "
                        f"the window {list(spec.window_for(setup.cfg['sim']['t_final']))} s",
                        n,
                    )
                    if r["run"] == run
                ]
                continue
            records.append(
                {
                    "sample": i,
                    "run": run,
                    "status": Status(s["status"]).value,
                    "t_fail": None if s["t_fail"] is None else float(s["t_fail"]),
                    "message": "" if s["status"] == "ok" else str(s["message"]),
                    **{k: [float(x) for x in s[k]] for k in METRICS},
                    **{k: float(s[k]) for k in SCALARS},
                }
            )
    return records


def _finite_metrics(s: dict) -> bool:
    vals = [x for k in METRICS for x in s[k]] + [s[k] for k in SCALARS]
    return all(math.isfinite(x) for x in vals)


def timed_chunk(spec: SweepSpec, indices, workers: int = 1, abort=None) -> tuple[list[dict], tuple]:
    """``evaluate_samples`` and (wall s, CPU s of this thread) it took where it ran."""
    t, c = time.perf_counter(), time.thread_time()
    recs = evaluate_samples(spec, indices, workers, abort)
    return recs, (time.perf_counter() - t, time.thread_time() - c)


def n_outputs(spec: SweepSpec) -> int:
    return arm_params(spec.cfg).n_links


def replay_sample(spec, index: int, workers: int = 1) -> list[dict]:
    """Run sample ``index`` of a sweep alone (from (seed, index)); records as in a sweep."""
    return evaluate_samples(load_sweep(spec), [index], workers)


# -- chunks and the manifest on disk ----------------------------------------------------
CHUNK_FORMAT = "flexarm-sweep-chunk-2"  # 2: a SHA-256 of the content, NaN stored as null
MANIFEST_FORMAT = "flexarm-sweep-2"
#: What a sweep folder may hold (anything else is the user's and makes it "not a sweep").
SWEEP_FILES = (
    "manifest.json",
    "sweep.toml",
    "table.csv",
    "samples.csv",
    "sweep.nc",
    "report.md",
    "claim.json",
    "sensitivity.csv",
)
SWEEP_DIRS = ("chunks", "figures")
SWEEP_FOLDER = FolderKind(
    "sweep", "spec", "manifest.json", MANIFEST_FORMAT, SWEEP_FILES, SWEEP_DIRS
)


def _write_chunk(folder: Path, digest: str, a: int, b: int, records: list[dict]) -> None:
    body = {"format": CHUNK_FORMAT, "digest": digest, "start": a, "stop": b, "records": records}
    write_text(folder / _chunk_name(a, b), _sealed(body))


def _number(x, what: str, finite: bool = False) -> float:
    if x is None and not finite:
        return math.nan
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ValueError(f"{what} is {x!r}, not a finite number")
    return float(x)


def _check_records(spec: SweepSpec, a: int, b: int, records, n_out: int) -> list[dict]:
    """The chunk's records, checked against the spec (every sample and run once, known
    statuses, metrics of the right length, an ``ok`` run with finite metrics)."""
    if not isinstance(records, list) or len(records) != (b - a) * len(spec.runs):
        raise ValueError(
            f"holds {len(records) if isinstance(records, list) else 0} records, "
            f"expected {(b - a) * len(spec.runs)}"
        )
    seen, out = set(), []
    for r in records:
        if not isinstance(r, dict):
            raise ValueError("holds a record that is not an object")
        i, run, st = r.get("sample"), r.get("run"), r.get("status")
        where = f"sample {i} run {run!r}"
        if not (isinstance(i, int) and a <= i < b and run in spec.runs) or (i, run) in seen:
            raise ValueError(f"holds an unexpected or repeated record ({where})")
        seen.add((i, run))
        if st not in STATUSES:
            raise ValueError(f"{where}: unknown status {st!r}")
        ok = st == "ok"
        rec = {"sample": i, "run": run, "status": st}
        msg = r.get("message")
        if not isinstance(msg, str):
            raise ValueError(f"{where}: message is not a string")
        rec["t_fail"] = None
        if st == "diverged":
            rec["t_fail"] = _number(r.get("t_fail"), f"{where}: t_fail", finite=True)
        elif r.get("t_fail") is not None:
            raise ValueError(f"{where}: a {st} run with t_fail {r.get('t_fail')!r}")
        rec["message"] = msg
        for k in METRICS:
            v = r.get(k)
            if not (isinstance(v, list) and len(v) == n_out):
                raise ValueError(f"{where}: {k} is not a list of {n_out} numbers")
            rec[k] = [_number(x, f"{where}: {k}", finite=ok) for x in v]
        for k in SCALARS:
            rec[k] = _number(r.get(k), f"{where}: {k}", finite=ok)
        out.append(rec)
    return out


def _read_chunks(folder: Path, spec: SweepSpec) -> dict[int, list[dict]]:
    """Every verified chunk of ``folder``; a chunk that fails a check is reported
    (DamagedChunkWarning naming the file and why) and removed, so its samples run again."""
    digest, n_out = spec.digest(), n_outputs(spec)
    done: dict[int, list[dict]] = {}
    owner: dict[int, Path] = {}
    bad: dict[Path, str] = {}
    for p in sorted(folder.glob("chunk-*.json")):
        try:
            data = _unseal(p, CHUNK_FORMAT)
            a, b = data.get("start"), data.get("stop")
            if data.get("digest") != digest:
                raise ValueError("belongs to another sweep (its spec digest differs)")
            if not (isinstance(a, int) and isinstance(b, int) and p.name == _chunk_name(a, b)):
                raise ValueError(f"its samples ({a!r}..{b!r}) do not match its name")
            if not 0 <= a < b <= spec.n_samples:
                raise ValueError(f"samples {a}..{b - 1} lie outside the sweep's {spec.n_samples}")
            recs = _check_records(spec, a, b, data.get("records"), n_out)
        except ValueError as exc:
            bad[p] = str(exc)
            continue
        for r in recs:
            i = r["sample"]
            if i in owner and owner[i] != p:
                if done[i] != [x for x in recs if x["sample"] == i]:
                    bad[p] = bad[owner[i]] = f"disagrees with {owner[i].name} on sample {i}"
                continue
            owner[i] = p
            done.setdefault(i, []).append(r)
    _store.drop_damaged(bad, "sweep", "samples")
    for i in [i for i, p in owner.items() if p in bad]:
        done.pop(i, None)
    return done


def auto_chunk_size(n_samples: int, n_workers: int, n_runs: int) -> int:
    """Samples per chunk: about 8 chunks per worker, at most 64 runs per chunk.

    Each chunk on Dask costs one task (a few ms of scheduling and transfer); a chunk of
    >= 8 runs of >= 20 ms keeps that under a few per cent, while enough chunks per worker
    keep every worker busy to the end and make resumes fine-grained.
    """
    per = math.ceil(n_samples / max(1, 8 * n_workers))
    cap = max(1, 64 // max(1, n_runs))
    return int(max(1, min(per, cap)))


def table_csv(spec: SweepSpec) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = spec.keys
    w.writerow(["sample", "grid_point", "draw", *keys])
    for row in spec.table():
        w.writerow(
            [
                row["sample"],
                row["grid_point"],
                row["draw"],
                *(_cell(value_text(row[k])) for k in keys),
            ]
        )
    return buf.getvalue()


def _cell(v) -> str:
    return repr(v) if isinstance(v, float) else str(v)


# -- the output folder: lock, inspection, preparation -------------------------------------
def _manifest_body(spec: SweepSpec) -> dict:
    return {
        "format": MANIFEST_FORMAT,
        "digest": spec.digest(),
        "n_samples": spec.n_samples,
        "runs": list(spec.runs),
        "flexarm": __version__,
    }


def _foreign(out: Path) -> list[str]:
    """Entries of ``out`` that a sweep does not write (the user's files)."""
    return _store._foreign(out, SWEEP_FOLDER)


def _inspect_out(out: Path, spec: SweepSpec, resume: bool, overwrite: bool) -> str:
    """What ``out`` holds and whether this call may use it: "new" (absent or empty),
    "resume" (this sweep, to finish) or "replace" (overwrite); raises otherwise.
    Reads only."""
    return _store._inspect_out(out, SWEEP_FOLDER, spec.digest(), resume, overwrite)


def _Folder(out: Path, spec: SweepSpec, mode: str) -> _store._Folder:
    """The sweep's output folder (:class:`flexarm.sweep._store._Folder`): its head files
    are the sweep file, the sample table and the manifest."""

    def head(out: Path) -> None:
        write_text(out / "sweep.toml", spec.to_toml())
        write_text(out / "table.csv", table_csv(spec))
        write_text(out / "manifest.json", _sealed(_manifest_body(spec)))

    return _store._Folder(out, SWEEP_FOLDER, mode, head)


# -- the sweep -----------------------------------------------------------------------------
def run_sweep(
    spec,
    *,
    out=None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    chunk_size: int | None = None,
    overrides: dict | None = None,
    report: bool = True,
    _fail_after_chunks: int | None = None,
):
    """Run a sweep and return its results as an ``xarray.Dataset``.

    Parameters
    ----------
    spec : path of a sweep file, a built-in study name, a dict or a SweepSpec
    out : folder for the sample table, chunk files, samples.csv, sweep.nc and report.md;
        None keeps everything in memory (no resume).  Treated like ``flexarm run``'s: a
        non-empty folder that is not this sweep's is refused; an exclusive lock is held on
        it while the sweep runs (:class:`SweepLocked` for a second writer).
    workers : threads for the local run (default: all cores).
    scheduler : None (local threads), ``"local"`` (a 2-worker ``dask.distributed``
        LocalCluster with processes, shut down afterwards) or a Dask scheduler address
        (``tcp://host:port``; tasks and results travel through Dask's pickle: the cluster
        must be trusted).
    resume : run only the samples that ``out`` does not already hold (every chunk is
        verified; a damaged one is reported with :class:`DamagedChunkWarning` and rerun).
    overwrite : replace ``out`` as a whole.

    SIGINT / SIGTERM (in the main thread) stop the sweep within one group of at most
    GROUP simulations, or the numba compile in progress; it raises :class:`SweepStopped`.
    """
    import os

    stop = _Stop()
    with stop.installed():
        spec = load_sweep(spec, overrides)
        stop.check()
        if workers is not None and (
            isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
        ):
            raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
        if chunk_size is not None and (
            isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
        ):
            raise ParameterError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
        if resume and out is None:
            raise ParameterError("resume needs an output folder (out)")
        if resume and overwrite:
            raise ParameterError(
                "resume=True (--resume) and overwrite=True (--overwrite) contradict each "
                "other: resume keeps what the folder holds, overwrite discards it; pass one"
            )
        n_workers = workers or os.cpu_count() or 1

        def go(folder):
            return _run(
                spec,
                folder,
                n_workers,
                scheduler,
                chunk_size,
                {},
                progress,
                report,
                stop,
                _fail_after_chunks,
            )

        if out is None:
            return go(None)
        out = Path(out)
        with _OutLock(out):
            mode = _inspect_out(out, spec, resume, overwrite)
            stop.check()
            return go(_Folder(out, spec, mode))


def _run(
    spec, folder, n_workers, scheduler, chunk_size, done, progress, report, stop, _fail_after_chunks
):
    t_start = time.perf_counter()
    with stop.deferred():  # a signal while the cluster starts is acted on once it is up
        executor = _executor(scheduler, n_workers, spec.cfg)
    written = 0
    try:
        stop.check()
        if folder is not None:
            folder.prepare()
            if folder.mode == "resume":
                done = _read_chunks(folder.out / "chunks", spec)
        chunk_dir = folder.out / "chunks" if folder is not None else None
        missing = [i for i in range(spec.n_samples) if i not in done]
        t0 = time.perf_counter()
        busy = cpu = 0.0
        size = (
            chunk_size
            or spec.chunk_size
            or auto_chunk_size(spec.n_samples, executor.n_workers, len(spec.runs))
        )
        chunks = _ranges(missing, size)
        bar = _bar(progress, spec.n_samples, len(done))
        failures = sum(1 for recs in done.values() for r in recs if r["status"] != "ok")
        lost: list[str] = []
        with stop.watching():
            for (a, b), (recs, secs) in executor.map(_sweep_chunk, spec, chunks, lost, stop):
                busy += secs[0]
                cpu += secs[1]
                if chunk_dir is not None:
                    _write_chunk(chunk_dir, spec.digest(), a, b, recs)
                    folder.commit()
                for r in recs:
                    done.setdefault(r["sample"], []).append(r)
                failures += sum(r["status"] != "ok" for r in recs)
                written += 1
                if bar is not None:
                    bar.update(b - a)
                    bar.set_postfix(failed=failures, refresh=False)
                if _fail_after_chunks is not None and written >= _fail_after_chunks:
                    raise SweepStopped(f"simulated kill after {written} chunks")
                stop.check()
            stop.check()
        if bar is not None:
            bar.close()
    except BaseException as exc:
        with stop.deferred():  # a second signal does not cut the clean-up short
            executor.close()
            removed = folder.rollback() if folder is not None else False
        stopped = _store.as_stopped(exc, stop, written, removed)
        if stopped is not exc:
            raise stopped from None
        raise
    executor.close()
    wall = time.perf_counter() - t0
    if lost:
        raise SweepIncomplete(
            f"{len(lost)} chunk(s) could not be run ({lost[0]}); rerun with resume=True "
            "(--resume) to run only what is missing"
        )
    absent = [i for i in range(spec.n_samples) if len(done.get(i, ())) != len(spec.runs)]
    if absent:  # pragma: no cover - a bookkeeping bug, never a user error
        raise RuntimeError(f"sweep: no results for samples {absent[:10]} (a flexarm bug)")
    from .results import to_dataset, write_outputs

    ds = to_dataset(spec, done, wall_s=wall, scheduler=executor.label)
    ds.attrs["_startup_s"] = t0 - t_start
    ds.attrs["_busy_s"] = busy  # seconds spent inside chunks, summed over workers
    ds.attrs["_cpu_s"] = cpu  # CPU seconds of the threads that ran the chunks
    ds.attrs["_n_workers"] = executor.n_workers
    ds.attrs["_n_chunks"] = len(chunks)
    if spec.sensitivity is not None:  # the Sobol indices of a Saltelli design
        from .sensitivity import analyse

        ds.attrs["_sensitivity"] = analyse(spec, ds)
    if folder is not None:
        write_outputs(folder.out, spec, ds, report=report)
        if spec.sensitivity is not None:
            from .._io import write_text
            from .sensitivity import sensitivity_csv

            write_text(folder.out / "sensitivity.csv", sensitivity_csv(ds.attrs["_sensitivity"]))
    return ds


def _bar(progress: bool, total: int, initial: int):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="sample", desc="sweep", dynamic_ncols=True)


# -- executors -----------------------------------------------------------------------------
def _warm_worker(cfg: dict) -> bool:
    """Load the compiled kernels on a Dask worker once, from numba's cache: one 2-sample
    run of the sweep's scenario, so that no chunk pays for it."""
    import copy

    from ..experiments.runner import run_setup
    from ..experiments.scenario import set_path

    cfg = copy.deepcopy(cfg)
    set_path(cfg, "sim.t_final", 2 * cfg["sim"]["sample_period"])
    with contextlib.suppress(Exception):  # a sample that fails will say why in its chunk
        run_setup(build(cfg))
    return True


def _sweep_chunk(spec: SweepSpec, ab: tuple[int, int], abort=None):
    """One chunk of samples ``ab`` = (a, b) on one thread (the executors' task)."""
    return timed_chunk(spec, range(ab[0], ab[1]), 1, abort)


def _executor(scheduler, n_workers, cfg):
    return _store._executor(scheduler, n_workers, (_warm_worker, (cfg,)))
