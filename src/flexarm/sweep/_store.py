"""What the sweep engine and the benchmark share: sealed chunk files, the output folder
(its lock, inspection, preparation), stop handling and the executors (local threads or a
Dask cluster).

A chunk's results are written as a sealed JSON file (:func:`_sealed`: the SHA-256 of its
canonical form inside it) as soon as the chunk finishes; :func:`_unseal` verifies one on
resume.  The output folder is held under an exclusive lock (:class:`_OutLock`) while a run
reads or writes it.  The executors run ``fn(payload, chunk, abort)`` for each chunk
``(a, b)`` and yield ``(chunk, result)`` as chunks finish.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import shutil
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .. import _io
from ..errors import FlexarmError, OutputExistsError, ParameterError


class ChunkAborted(BaseException):
    """Raised inside a chunk when the sweep is stopped (not an Exception: nothing that
    isolates a failing sample catches it)."""


def _check_abort(abort) -> None:
    if abort is not None and abort.is_set():
        raise ChunkAborted


def _short(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {tb[-1].filename}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


class SweepIncomplete(FlexarmError):
    """Some chunks could not be run (lost workers, an interrupted cluster): resume later."""


class SweepLocked(FlexarmError):
    """Another ``flexarm sweep`` is writing into the same output folder."""


class DamagedChunkWarning(UserWarning):
    """A chunk file failed its checks on ``--resume``; its samples are run again."""


class SweepStopped(KeyboardInterrupt):
    """A sweep stopped by SIGINT / SIGTERM (or a simulated kill); ``written`` chunks of this
    call are on disk; ``removed`` says the output folder was removed again (nothing had
    been written into it yet)."""

    def __init__(self, message: str = "", signum: int | None = None):
        super().__init__(message)
        self.signum = signum
        self.written = 0
        self.removed = False


def as_stopped(exc: BaseException, stop, written: int, removed: bool) -> BaseException:
    """What a run that ended with ``exc`` raises: a :class:`SweepStopped` (``written``
    chunks of this call on disk, ``removed`` whether the output folder went again) for a
    stop by a signal or a simulated kill, else ``exc`` itself."""
    if not isinstance(exc, KeyboardInterrupt):
        return exc
    stopped = (
        exc
        if isinstance(exc, SweepStopped)
        else SweepStopped(f"stopped by a signal after {written} chunks", stop.signum)
    )
    stopped.written, stopped.removed = written, removed
    return stopped


def drop_damaged(bad: dict, what: str, runs: str) -> None:
    """Warn about each damaged chunk file of ``bad`` (path -> why) with a
    :class:`DamagedChunkWarning` (``what`` resume: ...; its ``runs`` are run again) and
    remove it."""
    import warnings

    for p, why in bad.items():
        warnings.warn(
            f"{what} resume: {p}: {why}; its {runs} are run again",
            DamagedChunkWarning,
            stacklevel=4,
        )
        try:
            p.unlink()
        except OSError as exc:
            raise ParameterError(
                f"{p}: a damaged chunk that cannot be removed ({exc.strerror or exc})"
            ) from None


@contextlib.contextmanager
def damaged_warnings_on_stderr():
    """Print each :class:`DamagedChunkWarning` as one ``flexarm: warning: ...`` line on
    stderr (the command line's form); other warnings as before."""
    import sys
    import warnings

    show = warnings.showwarning

    def show_damaged(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, DamagedChunkWarning):
            print(f"flexarm: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    warnings.showwarning = show_damaged
    try:
        yield
    finally:
        warnings.showwarning = show


def _clean(x):
    """JSON-safe: NaN / inf as null, tuples as lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _sealed(body: dict) -> str:
    """``body`` as JSON with the SHA-256 of its canonical form under "sha256"."""
    body = _clean(body)
    blob = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return json.dumps({**body, "sha256": hashlib.sha256(blob.encode()).hexdigest()})


def _unseal(path: Path, fmt: str) -> dict:
    """The verified body of a sealed JSON file; ValueError(reason) if it fails a check."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot be read ({exc.strerror or exc})") from None
    if not raw.strip():
        raise ValueError("is empty")

    def bare(c):
        raise ValueError(
            f"holds a bare {c}, which flexarm never writes (it writes null): it was changed "
            "after it was written"
        )

    try:
        data = json.loads(raw.decode("utf-8"), parse_constant=bare)
    except UnicodeDecodeError:
        raise ValueError("is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"is not valid JSON (truncated or damaged: {exc.msg} at byte {exc.pos} of {len(raw)})"
        ) from None
    if not isinstance(data, dict):
        raise ValueError("is not a JSON object")
    if data.get("format") != fmt:
        raise ValueError(f"has format {data.get('format')!r}, expected {fmt!r}")
    want = data.pop("sha256", None)
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    if not isinstance(want, str) or hashlib.sha256(blob.encode()).hexdigest() != want:
        raise ValueError(
            "fails its checksum (SHA-256 of its content): it was changed or damaged after "
            "it was written"
        )
    return data


def _chunk_name(a: int, b: int) -> str:
    return f"chunk-{a:07d}-{b:07d}.json"


def _ranges(missing: list[int], size: int) -> list[tuple[int, int]]:
    """Consecutive runs of ``missing`` cut into chunks of at most ``size`` samples."""
    out: list[tuple[int, int]] = []
    for i in missing:
        if out and out[-1][1] == i and out[-1][1] - out[-1][0] < size:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


# -- the output folder: lock, inspection, preparation ---------------------------------------
class _OutLock:
    """An exclusive ``fcntl.flock`` on ``.NAME.sweep-lock`` beside the output folder, held
    while a sweep (or a benchmark: the same lock file) reads or writes it.  A second writer
    gets :class:`SweepLocked` at once (non-blocking) and has touched nothing.  The lock file
    is removed on release; a writer that locked a file removed meanwhile sees another inode
    at the path and tries again.  ``noun`` names the writer in the message."""

    def __init__(self, out: Path, noun: str = "flexarm sweep"):
        self.path = out.parent / f".{out.name}.sweep-lock"
        self.out = out
        self.noun = noun
        self.fd = None

    def __enter__(self):
        import fcntl
        import os

        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(50):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    holder = os.read(fd, 200).decode("utf-8", "replace").strip()
                except OSError:
                    holder = ""
                os.close(fd)
                who = f" (process {holder})" if holder else ""
                raise SweepLocked(
                    f"output folder {self.out} is in use by another {self.noun}{who} "
                    f"(lock {self.path}); wait for it to finish or choose another --out"
                ) from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, str(os.getpid()).encode())
                self.fd = fd
                return self
            os.close(fd)  # the holder removed that file as we opened it: lock the new one
        raise SweepLocked(f"cannot lock {self.path}: it keeps being replaced")  # pragma: no cover

    def __exit__(self, *exc):
        import os

        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self.fd)
            self.fd = None
        return False


def _stale_temp(p: Path) -> bool:
    """A temporary file of an atomic write (``.NAME.XXXX.tmp``) that a kill left behind."""
    return p.is_file() and p.name.startswith(".") and p.name.endswith(".tmp")


@dataclass(frozen=True)
class FolderKind:
    """What one kind of resumable output folder holds: ``noun`` ("sweep", "benchmark"),
    what its digest is of (``what``: "spec", "plan"), its sealed manifest (file name and
    format), the files and folders it writes (anything else is the user's)."""

    noun: str
    what: str
    manifest: str
    manifest_format: str
    files: tuple[str, ...]
    dirs: tuple[str, ...] = ("chunks", "figures")


def _foreign(out: Path, kind: FolderKind) -> list[str]:
    """Entries of ``out`` that a run of ``kind`` does not write (the user's files)."""
    bad = []
    for p in sorted(out.iterdir()):
        if _stale_temp(p) or (p.is_file() and p.name in kind.files):
            continue
        if p.is_dir() and p.name in kind.dirs:
            ok = (
                (lambda q: q.name.startswith("chunk-") and q.suffix == ".json")
                if (p.name == "chunks")
                else (lambda q: q.suffix == ".png")
            )
            bad += [
                f"{p.name}/{q.name}"
                for q in sorted(p.iterdir())
                if not (_stale_temp(q) or (q.is_file() and ok(q)))
            ]
            continue
        bad.append(p.name + ("/" if p.is_dir() else ""))
    return bad


def _inspect_out(out: Path, kind: FolderKind, digest: str, resume: bool, overwrite: bool) -> str:
    """What ``out`` holds and whether this call may use it: "new" (absent or empty),
    "resume" (this run's, to finish) or "replace" (overwrite); raises otherwise.
    Reads only."""
    noun = kind.noun
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"output {out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return "new"
    if overwrite:
        return "replace"
    manifest = out / kind.manifest
    if not manifest.exists():
        shown = ", ".join(_foreign(out, kind)[:5]) or "files"
        raise OutputExistsError(
            f"output folder {out} is not empty and holds no {noun} ({shown}); choose another "
            "--out, or pass --overwrite (overwrite=True) to replace it as a whole"
        )
    try:
        data = _unseal(manifest, kind.manifest_format)
    except ValueError as exc:
        raise OutputExistsError(
            f"{manifest} {exc}, so it cannot be told which {noun} {out} holds; pass "
            "--overwrite (overwrite=True) to start again, or choose another --out"
        ) from None
    if not resume:
        raise OutputExistsError(
            f"{out} already holds a {noun}; pass resume=True (--resume) to finish it or "
            "overwrite=True (--overwrite) to start again"
        )
    if data.get("digest") != digest:
        raise OutputExistsError(
            f"{out} holds a different {noun} (its {kind.what} differs from this one); "
            "use another output folder or overwrite=True (--overwrite)"
        )
    foreign = _foreign(out, kind)
    if foreign:
        raise OutputExistsError(
            f"{out} holds files that a {noun} does not write ({', '.join(foreign[:5])}); "
            "move them away to resume, or choose another --out"
        )
    return "resume"


class _Folder:
    """The output folder of one call: prepared for writing, and taken back (removed, the
    replaced folder put back) if the call fails before its first chunk is written.

    ``head(out)`` writes the files that describe the run (the manifest among them) when
    the folder is prepared."""

    def __init__(self, out: Path, kind: FolderKind, mode: str, head):
        self.out, self.kind, self.mode, self.head = out, kind, mode, head
        self.created = False
        self.aside: Path | None = None
        self.committed = mode == "resume"

    def prepare(self) -> None:
        import os
        import tempfile

        out = self.out
        if self.mode == "replace":
            self.aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.replace(out, self.aside / out.name)
        if not out.exists():
            out.mkdir(parents=True)
            self.created = True
        if self.mode == "resume":
            for d in (out, *(out / k for k in self.kind.dirs)):
                if d.is_dir():
                    for p in d.iterdir():
                        if _stale_temp(p):  # a kill during an atomic write
                            p.unlink()
        self.head(out)
        (out / "chunks").mkdir(exist_ok=True)

    def commit(self) -> None:
        """The first chunk is on disk: the folder is this run's now."""
        if not self.committed:
            self.committed = True
            if self.aside is not None:
                shutil.rmtree(self.aside, ignore_errors=True)
                self.aside = None

    def rollback(self) -> bool:
        """Undo ``prepare`` (nothing of this call's is kept); True if the folder is gone."""
        import os

        if self.committed:
            return False
        if self.created:
            shutil.rmtree(self.out, ignore_errors=True)
        elif self.out.is_dir():  # it was an empty folder: empty it again
            for p in self.out.iterdir():
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        if self.aside is not None:
            os.replace(self.aside / self.out.name, self.out)
            shutil.rmtree(self.aside, ignore_errors=True)
            self.aside = None
        return not self.out.exists()


# -- stopping ------------------------------------------------------------------------------
class _Stop:
    """SIGINT / SIGTERM during a sweep (main thread only).

    Outside the chunk loop a signal raises :class:`SweepStopped` at once (or, while a Dask
    cluster starts, once it is up).  In the loop it sets ``event``: the chunks in progress
    end at their next group of simulations (:class:`ChunkAborted`, cooperatively) and the
    threads that run them get an asynchronous :class:`ChunkAborted` too, which ends a numba
    compile at its next Python step (LLVM's work on one function cannot be interrupted).
    A compiled loop swallows exceptions that Python signal handlers raise, which is why the
    handler only sets the flag while chunks run."""

    def __init__(self):
        self.event = threading.Event()  # a signal came
        self.abort = threading.Event()  # the chunks in progress must end
        self.signum: int | None = None
        self.mode = "raise"
        self._threads: set[int] = set()
        self._lock = threading.Lock()

    def is_set(self) -> bool:
        return self.event.is_set()

    def check(self) -> None:
        if self.event.is_set():
            raise SweepStopped("stopped by a signal", self.signum)

    def _handler(self, signum, frame):
        again = self.event.is_set()
        self.signum = signum
        self.event.set()
        # the command line's record of a stop (flexarm.cli): a SweepStopped that Python
        # swallows (raised in a weak-reference callback) still keeps the exit from being 0
        record = getattr(getattr(_io, "STOP", None), "record", None)
        if record is not None and getattr(_io.STOP, "active", False):
            record(signum)
        if self.mode == "raise" or (again and self.mode == "watch"):
            raise SweepStopped("stopped by a signal", signum)
        if self.mode == "watch":
            self.abort_threads()

    @contextlib.contextmanager
    def installed(self):
        import signal

        if threading.current_thread() is not threading.main_thread():
            yield
            return
        old = {sig: signal.signal(sig, self._handler) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)

    @contextlib.contextmanager
    def _mode(self, mode):
        old, self.mode = self.mode, mode
        try:
            yield
        finally:
            self.mode = old

    def deferred(self):
        return self._mode("defer")

    def watching(self):
        return self._mode("watch")

    # the threads running chunks (registered while inside a chunk)
    @contextlib.contextmanager
    def running(self):
        ident = threading.get_ident()
        with self._lock:
            self._threads.add(ident)
        try:
            if self.abort.is_set():
                raise ChunkAborted
            yield
        finally:
            with self._lock:
                self._threads.discard(ident)
                _async_raise(ident, None)  # drop an abort that came too late to land

    def abort_threads(self) -> None:
        self.abort.set()
        with self._lock:
            _raise_in(list(self._threads), ChunkAborted)


#: how long :func:`_raise_in` waits for threads being started to get under way (s)
RAISE_PATIENCE = 1.0


def _raise_in(idents, exc) -> bool:
    """``exc`` as an asynchronous exception in each thread of ``idents``, never while a
    thread is being started anywhere in the process.

    In CPython 3.11 a new thread's state carries the ident of the thread that starts it
    until the new thread runs: an asynchronous exception aimed at a chunk's thread in that
    window lands in the new thread (a thread of the chunk's ``simulate_batch`` pool), which
    dies before it says it has started, and the chunk's thread then waits in
    ``Thread.start`` for ever (seen: a benchmark stopped after one chunk hung with its
    worker there, and ``tests/sweep/test_abort_race.py`` shows it in milliseconds without
    this guard).  A thread is in that window only while it is in ``threading._limbo``
    (added under ``threading._active_limbo_lock`` before it is started, removed by the new
    thread once it runs), so the exceptions are raised holding that lock with ``_limbo``
    empty; while it is not, this retries every millisecond, up to :data:`RAISE_PATIENCE`,
    and then raises nothing (the abort event stays set: the chunk ends at its next check).
    Returns whether it raised."""
    lock = getattr(threading, "_active_limbo_lock", None)
    limbo = getattr(threading, "_limbo", None)
    if lock is None or limbo is None:  # pragma: no cover - another Python: no guard
        for ident in idents:
            _async_raise(ident, exc)
        return True
    deadline = time.monotonic() + RAISE_PATIENCE
    while True:
        # with a timeout: a signal handler that runs while its own thread holds the lock
        # (starting a thread) must not deadlock on it
        if lock.acquire(timeout=0.01):
            try:
                if not limbo:
                    for ident in idents:
                        _async_raise(ident, exc)
                    return True
            finally:
                lock.release()
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)


def _async_raise(ident: int, exc) -> None:
    import ctypes

    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(ident), ctypes.py_object(exc) if exc is not None else None
    )


# -- executors -----------------------------------------------------------------------------
class _Local:
    """Chunks on worker threads, each chunk one batch on one thread (nogil kernels); the
    main thread only waits (so that it answers signals at once) and gathers results.

    :meth:`map` runs ``fn(payload, (a, b), abort)`` for each chunk ``(a, b)``."""

    def __init__(self, n_workers: int):
        self.n_workers = n_workers
        self.label = f"local threads ({n_workers})"

    def map(self, fn, payload, chunks, lost, stop, what: str = "samples"):
        import queue

        todo: queue.SimpleQueue = queue.SimpleQueue()
        for c in chunks:
            todo.put(c)
        results: queue.SimpleQueue = queue.SimpleQueue()
        quit_ = threading.Event()

        def work():
            try:
                while not quit_.is_set():
                    try:
                        a, b = todo.get_nowait()
                    except queue.Empty:
                        return
                    try:
                        with stop.running():
                            res = fn(payload, (a, b), stop.abort)
                        results.put(("ok", (a, b), res))
                    except BaseException as exc:
                        # the asynchronous ChunkAborted can land in a Python callback of a
                        # compiled call (numba's _numba_unpickle): it then surfaces as a
                        # SystemError caused by it, which is the stop too, not a failure
                        if stop.abort.is_set() or _io.cause_of(exc, ChunkAborted) is not None:
                            results.put(("aborted", (a, b), None))
                        else:  # handed to the main thread
                            results.put(("error", (a, b), exc))
                        return
            except BaseException:  # a stray abort after the chunk: end
                return

        threads = [
            threading.Thread(target=work, name=f"flexarm-sweep-{k}", daemon=True)
            for k in range(min(self.n_workers, len(chunks)))
        ]
        for t in threads:
            t.start()
        pending = len(chunks)
        try:
            while pending and not stop.is_set():
                try:
                    kind, ab, got = results.get(timeout=0.1)
                except queue.Empty:
                    if not any(t.is_alive() for t in threads) and results.empty():
                        raise RuntimeError("worker threads ended early") from None
                    continue
                pending -= 1
                if kind == "error" and not stop.is_set():  # after a stop: resume reruns it
                    raise got
                if kind == "ok":
                    yield ab, got
        finally:
            quit_.set()
            if pending:  # stopped, or a chunk failed: end the others at once
                stop.abort_threads()
            for t in threads:
                t.join()

    def close(self):
        pass


class _Dask:
    """Chunks as tasks of a ``dask.distributed`` client; results gathered as they finish.

    Tasks, the spec and the results travel through Dask's (cloud)pickle: a scheduler
    address must be a cluster you trust (unpickling runs code).  ``warm`` = (function,
    args) runs once on every worker before the chunks (loading the compiled kernels from
    numba's cache, say); :meth:`map` runs ``fn(payload, (a, b), None)`` for each chunk
    ``(a, b)`` as a task, the payload scattered to every worker once."""

    def __init__(self, scheduler: str, warm=None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover
            raise ParameterError(
                "scheduler needs dask.distributed: pip install 'flexarm[sweep]'"
            ) from exc
        self.cluster = None
        self.client = None
        try:
            if scheduler == "local":
                import logging

                # the workers' logs on a stop (cancelled tasks, heartbeats to a scheduler
                # that has shut down) are noise; a task's own failure reaches us anyway, as
                # the exception of its future
                self.cluster = LocalCluster(
                    n_workers=2,
                    threads_per_worker=1,
                    processes=True,
                    # any free port: the default (8787) is taken whenever another
                    # cluster runs on the machine, and the retry then fails
                    dashboard_address="127.0.0.1:0",
                    silence_logs=logging.CRITICAL,
                )
                self.client = Client(self.cluster)
            else:
                self.client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            self.close()
            raise ParameterError(
                f"scheduler {scheduler!r}: cannot connect to a Dask scheduler ({_short(exc)})"
            ) from None
        except BaseException:
            self.close()
            raise
        info = self.client.scheduler_info()
        self.n_workers = max(1, sum(w["nthreads"] for w in info["workers"].values()))
        self.label = f"dask {scheduler} ({self.n_workers} threads)"
        self.warm = warm

    def map(self, fn, payload, chunks, lost, stop, what: str = "samples"):
        from dask.distributed import wait

        # load the compiled kernels on every worker first (from numba's cache), as tasks
        # (not Client.run: that blocks the worker's event loop), waited for with a timeout
        # so that a signal is answered at once
        workers = list(self.client.scheduler_info()["workers"])
        warm_fn, warm_args = self.warm or (_no_warm, ())
        warm = [
            self.client.submit(
                warm_fn, *warm_args, workers=[w], allow_other_workers=False, pure=False
            )
            for w in workers
        ]
        futs = {}
        try:
            while not stop.is_set() and _wait_some(wait, warm):
                pass
            if stop.is_set():
                return
            # one object (a list or tuple would be scattered element by element)
            fpayload = self.client.scatter([payload], broadcast=True)[0]
            for a, b in chunks:
                f = self.client.submit(fn, fpayload, (a, b), None, pure=False)
                futs[f] = (a, b)
            pending = set(futs)
            while pending and not stop.is_set():
                done, pending = _wait_some(wait, pending, split=True)
                for f in done:
                    try:
                        res = f.result()
                    except Exception as exc:  # a lost worker, a killed task: resume reruns it
                        lost.append(f"{what} {futs[f][0]}..{futs[f][1] - 1}: {_short(exc)}")
                        continue
                    yield futs[f], res
                    if stop.is_set():
                        break
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel([*warm, *futs], force=True)

    def close(self):
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=3)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=3)


def _no_warm() -> bool:
    return True


def _wait_some(wait, futs, split: bool = False):
    """Wait up to 0.2 s for one of ``futs``; (done, not done) with ``split``, else whether
    any is still pending."""
    futs = set(futs)
    try:
        done, not_done = wait(futs, timeout=0.2, return_when="FIRST_COMPLETED")
    except TimeoutError:
        done, not_done = set(), futs
    if split:
        return set(done), set(not_done)
    return bool(not_done)


def _executor(scheduler, n_workers, warm=None):
    """Local threads (``scheduler`` None) or a Dask client (``"local"``: a 2-worker
    LocalCluster; else an address ``tcp://host:port``); ``warm`` as for :class:`_Dask`."""
    if scheduler is None:
        return _Local(n_workers)
    if not isinstance(scheduler, str) or not scheduler:
        raise ParameterError(f"scheduler must be 'local' or an address, got {scheduler!r}")
    if scheduler != "local" and "://" not in scheduler:
        raise ParameterError(
            f"scheduler must be 'local' or a Dask scheduler address such as "
            f"tcp://host:8786, got {scheduler!r}"
        )
    return _Dask(scheduler, warm)
