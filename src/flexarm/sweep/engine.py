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
import json
import math
import shutil
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .. import __version__
from .._io import write_text
from ..errors import FlexarmError, ParameterError
from ..experiments.runner import arm_params, build
from .spec import SweepSpec, load_sweep, value_text

STATUSES = ("ok", "diverged", "invalid", "error")
METRICS = ("rms_e", "max_abs_e", "max_abs_u")


class SweepIncomplete(FlexarmError):
    """Some chunks could not be run (lost workers, an interrupted cluster): resume later."""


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
            "rms_e": nan,
            "max_abs_e": nan,
            "max_abs_u": nan,
            "max_tip_deflection": math.nan,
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


def _batch_summaries(jobs: list[tuple], workers: int) -> list[dict]:
    """Run ``jobs`` = [(setup, run, window)] on the batch core; one summary dict each.

    The only place that touches the simulator: ``flexarm.simulate_batch(keep="summary")``,
    one call per (t_final, window) group, in input order.
    """
    from ..sim import ClosedLoop, simulate_batch

    out: list[dict | None] = [None] * len(jobs)
    groups: dict[tuple, list[int]] = {}
    for k, (setup, _run, window) in enumerate(jobs):
        groups.setdefault((setup.cfg["sim"]["t_final"], tuple(window)), []).append(k)
    for (t_final, window), idx in groups.items():
        loops = []
        for k in idx:
            setup, run, _ = jobs[k]
            s = setup.cfg["sim"]
            loops.append(
                ClosedLoop(
                    setup.arm,
                    setup.controllers[run],
                    setup.reference,
                    disturbance=setup.disturbance,
                    dt=s["dt"],
                    max_state=s["max_state"],
                    integrator=s["integrator"],
                )
            )
        res = simulate_batch(loops, t_final, workers=workers, keep="summary", window=window)
        for k, r in zip(idx, res, strict=True):
            out[k] = {
                "status": r.status,
                "t_fail": r.t_fail,
                "message": r.message,
                "rms_e": np.asarray(r.rms_e, float).tolist(),
                "max_abs_e": np.asarray(r.max_abs_e, float).tolist(),
                "max_abs_u": np.asarray(r.max_abs_u, float).tolist(),
                "max_tip_deflection": float(r.max_tip_deflection),
            }
    return out  # type: ignore[return-value]


def evaluate_samples(spec: SweepSpec, indices, workers: int = 1) -> list[dict]:
    """Records of samples ``indices`` (sample-major, then the spec's run order)."""
    indices = [int(i) for i in indices]
    n = n_outputs(spec)
    with _BUILD_LOCK:  # one build at a time: see _BUILD_LOCK
        built = [_build_sample(spec, i) for i in indices]
    jobs, owners = [], []
    for i, (setup, _fail) in zip(indices, built, strict=True):
        if setup is None:
            continue
        window = spec.window_for(setup.cfg["sim"]["t_final"])
        for run in spec.runs:
            jobs.append((setup, run, window))
            owners.append((i, run))
    try:
        summaries = _batch_summaries(jobs, workers)
    except Exception:  # the batch as a whole failed: run one by one to isolate the culprit
        summaries = []
        for job in jobs:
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
            records.append(
                {
                    "sample": i,
                    "run": run,
                    "status": "ok" if s["status"] == "ok" else "diverged",
                    "t_fail": None if s["t_fail"] is None else float(s["t_fail"]),
                    "message": "" if s["status"] == "ok" else str(s["message"]),
                    **{k: [float(x) for x in s[k]] for k in METRICS},
                    "max_tip_deflection": float(s["max_tip_deflection"]),
                }
            )
    return records


def timed_chunk(spec: SweepSpec, indices, workers: int = 1) -> tuple[list[dict], tuple]:
    """``evaluate_samples`` and (wall s, CPU s of this thread) it took where it ran."""
    t, c = time.perf_counter(), time.thread_time()
    recs = evaluate_samples(spec, indices, workers)
    return recs, (time.perf_counter() - t, time.thread_time() - c)


def _short(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {tb[-1].filename}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def n_outputs(spec: SweepSpec) -> int:
    return arm_params(spec.cfg).n_links


def replay_sample(spec, index: int, workers: int = 1) -> list[dict]:
    """Run sample ``index`` of a sweep alone (from (seed, index)); records as in a sweep."""
    return evaluate_samples(load_sweep(spec), [index], workers)


# -- chunks on disk ------------------------------------------------------------------
def _chunk_name(a: int, b: int) -> str:
    return f"chunk-{a:07d}-{b:07d}.json"


def _write_chunk(folder: Path, digest: str, a: int, b: int, records: list[dict]) -> None:
    text = json.dumps({"digest": digest, "start": a, "stop": b, "records": records})
    write_text(folder / _chunk_name(a, b), text)


def _read_chunks(folder: Path, digest: str) -> dict[int, list[dict]]:
    done: dict[int, list[dict]] = {}
    for p in sorted(folder.glob("chunk-*.json")):
        data = json.loads(p.read_text(encoding="utf-8"))
        if data.get("digest") != digest:
            raise ParameterError(f"{p}: chunk of another sweep (digest differs); use overwrite")
        for r in data["records"]:
            done.setdefault(r["sample"], []).append(r)
    return done


def _ranges(missing: list[int], size: int) -> list[tuple[int, int]]:
    """Consecutive runs of ``missing`` cut into chunks of at most ``size`` samples."""
    out: list[tuple[int, int]] = []
    for i in missing:
        if out and out[-1][1] == i and out[-1][1] - out[-1][0] < size:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


def auto_chunk_size(n_samples: int, n_workers: int, n_runs: int) -> int:
    """Samples per chunk: about 8 chunks per worker, at most 64 runs per chunk.

    Each chunk on Dask costs one task (a few ms of scheduling and transfer); a chunk of
    >= 8 runs of >= 20 ms keeps that under a few per cent, while enough chunks per worker
    keep every worker busy to the end and make resumes fine-grained.
    """
    per = math.ceil(n_samples / max(1, 8 * n_workers))
    cap = max(1, 64 // max(1, n_runs))
    return int(max(1, min(per, cap)))


# -- the sweep -----------------------------------------------------------------------
def _prepare_out(out: Path, spec: SweepSpec, resume: bool, overwrite: bool) -> None:
    manifest = out / "manifest.json"
    if manifest.exists():
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if overwrite:
            for name in ("chunks", "figures"):
                shutil.rmtree(out / name, ignore_errors=True)
            for name in ("samples.csv", "sweep.nc", "report.md", "table.csv", "sweep.toml"):
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        elif not resume:
            raise ParameterError(
                f"{out} already holds a sweep; pass resume=True (--resume) to finish it or "
                "overwrite=True (--overwrite) to start again"
            )
        elif old.get("digest") != spec.digest():
            raise ParameterError(
                f"{out} holds a different sweep (its spec differs from this one); "
                "use another output folder or overwrite=True (--overwrite)"
            )
    elif resume and (out / "chunks").exists():
        raise ParameterError(f"{out}: no manifest.json; cannot resume (use --overwrite)")
    write_text(out / "sweep.toml", spec.to_toml())
    write_text(out / "table.csv", table_csv(spec))
    write_text(
        manifest,
        json.dumps(
            {
                "digest": spec.digest(),
                "n_samples": spec.n_samples,
                "runs": list(spec.runs),
                "flexarm": __version__,
            },
            indent=2,
        ),
    )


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
        None keeps everything in memory (no resume).
    workers : threads for the local run (default: all cores).
    scheduler : None (local threads), ``"local"`` (a 2-worker ``dask.distributed``
        LocalCluster with processes, shut down afterwards) or a Dask scheduler address
        (``tcp://host:port``).
    resume : run only the samples that ``out`` does not already hold.
    """
    import os

    spec = load_sweep(spec, overrides)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk_size is not None and (not isinstance(chunk_size, int) or chunk_size < 1):
        raise ParameterError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if resume and out is None:
        raise ParameterError("resume needs an output folder (out)")
    out = Path(out) if out is not None else None
    n_workers = workers or os.cpu_count() or 1
    if out is not None:
        _prepare_out(out, spec, resume, overwrite)
        chunk_dir = out / "chunks"
        chunk_dir.mkdir(parents=True, exist_ok=True)
        done = _read_chunks(chunk_dir, spec.digest()) if resume else {}
    else:
        chunk_dir, done = None, {}
    missing = [i for i in range(spec.n_samples) if i not in done]
    stop = threading.Event()
    with _stop_on_signals(stop):
        return _run(
            spec,
            out,
            n_workers,
            scheduler,
            chunk_size,
            chunk_dir,
            done,
            missing,
            progress,
            report,
            stop,
            _fail_after_chunks,
        )


def _run(
    spec,
    out,
    n_workers,
    scheduler,
    chunk_size,
    chunk_dir,
    done,
    missing,
    progress,
    report,
    stop,
    _fail_after_chunks,
):
    t_start = time.perf_counter()
    executor = _executor(scheduler, n_workers, spec.cfg)
    t0 = time.perf_counter()
    busy = cpu = 0.0
    try:
        size = (
            chunk_size
            or spec.chunk_size
            or auto_chunk_size(spec.n_samples, executor.n_workers, len(spec.runs))
        )
        chunks = _ranges(missing, size)
        bar = _bar(progress, spec.n_samples, len(done))
        failures = sum(1 for recs in done.values() for r in recs if r["status"] != "ok")
        written = 0
        lost: list[str] = []
        for (a, b), (recs, secs) in executor.map(spec, chunks, lost):
            busy += secs[0]
            cpu += secs[1]
            if chunk_dir is not None:
                _write_chunk(chunk_dir, spec.digest(), a, b, recs)
            for r in recs:
                done.setdefault(r["sample"], []).append(r)
            failures += sum(r["status"] != "ok" for r in recs)
            written += 1
            if bar is not None:
                bar.update(b - a)
                bar.set_postfix(failed=failures, refresh=False)
            if _fail_after_chunks is not None and written >= _fail_after_chunks:
                raise KeyboardInterrupt(f"simulated kill after {written} chunks")
            if stop.is_set():
                raise KeyboardInterrupt(f"stopped by a signal after {written} chunks")
        if bar is not None:
            bar.close()
    finally:
        executor.close()
    wall = time.perf_counter() - t0
    if lost:
        raise SweepIncomplete(
            f"{len(lost)} chunk(s) could not be run ({lost[0]}); rerun with resume=True "
            "(--resume) to run only what is missing"
        )
    absent = [i for i in range(spec.n_samples) if len(done.get(i, ())) != len(spec.runs)]
    if absent:  # pragma: no cover - a bookkeeping bug, never a user error
        raise RuntimeError(f"sweep lost samples {absent[:10]}")
    from .results import to_dataset, write_outputs

    ds = to_dataset(spec, done, wall_s=wall, scheduler=executor.label)
    ds.attrs["_startup_s"] = t0 - t_start
    ds.attrs["_busy_s"] = busy  # seconds spent inside chunks, summed over workers
    ds.attrs["_cpu_s"] = cpu  # CPU seconds of the threads that ran the chunks
    ds.attrs["_n_workers"] = executor.n_workers
    ds.attrs["_n_chunks"] = len(chunks)
    if out is not None:
        write_outputs(out, spec, ds, report=report)
    return ds


@contextlib.contextmanager
def _stop_on_signals(stop: threading.Event):
    """SIGINT / SIGTERM set ``stop`` (the sweep ends after the chunk in progress); a second
    signal interrupts at once.  A Python signal handler cannot raise reliably while a
    compiled loop runs (numba swallows the exception), hence the flag."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}

    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _bar(progress: bool, total: int, initial: int):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="sample", desc="sweep", dynamic_ncols=True)


# -- executors -----------------------------------------------------------------------
class _Local:
    """Chunks on a thread pool, each chunk one batch on one thread (nogil kernels)."""

    def __init__(self, n_workers: int):
        self.n_workers = n_workers
        self.label = f"local threads ({n_workers})"

    def map(self, spec, chunks, lost):
        if self.n_workers == 1:
            for a, b in chunks:
                yield (a, b), timed_chunk(spec, range(a, b), 1)
            return
        from concurrent.futures import as_completed

        with ThreadPoolExecutor(self.n_workers) as pool:
            futs = {pool.submit(timed_chunk, spec, range(a, b), 1): (a, b) for a, b in chunks}
            try:
                for f in as_completed(futs):
                    yield futs[f], f.result()
            finally:
                for f in futs:
                    f.cancel()

    def close(self):
        pass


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


class _Dask:
    """Chunks as tasks of a ``dask.distributed`` client; results gathered as they finish."""

    def __init__(self, scheduler: str, cfg: dict):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover
            raise ParameterError(
                "scheduler needs dask.distributed: pip install 'flexarm[sweep]'"
            ) from exc
        self.cluster = None
        if scheduler == "local":
            self.cluster = LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            )
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler)
        info = self.client.scheduler_info()
        self.n_workers = max(1, sum(w["nthreads"] for w in info["workers"].values()))
        self.label = f"dask {scheduler} ({self.n_workers} threads)"
        self.client.run(_warm_worker, cfg)

    def map(self, spec, chunks, lost):
        from dask.distributed import as_completed

        fspec = self.client.scatter(spec, broadcast=True)
        futs = {}
        for a, b in chunks:
            f = self.client.submit(timed_chunk, fspec, list(range(a, b)), 1, pure=False)
            futs[f] = (a, b)
        try:
            for f in as_completed(futs):
                try:
                    yield futs[f], f.result()
                except Exception as exc:  # a lost worker, a killed task: resume reruns it
                    lost.append(f"samples {futs[f][0]}..{futs[f][1] - 1}: {_short(exc)}")
        finally:
            for f in futs:
                f.cancel()

    def close(self):
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def _executor(scheduler, n_workers, cfg):
    if scheduler is None:
        return _Local(n_workers)
    if not isinstance(scheduler, str) or not scheduler:
        raise ParameterError(f"scheduler must be 'local' or an address, got {scheduler!r}")
    return _Dask(scheduler, cfg)
