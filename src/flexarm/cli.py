"""The ``flexarm`` command line: parses arguments and dispatches, nothing else.

Exit codes: 0 success; 2 usage error (unknown command, scenario or key, bad value, an
existing non-empty output folder without ``--overwrite``); 1 failure (a run that should
close diverged, an unwritable output, ...); 130 interrupted (SIGINT, Ctrl-C) and 143
terminated (SIGTERM): an interrupted run leaves no output folder and no temporary files.

Signals are handled from the first statement of :func:`main` on (``import flexarm`` is
light, so that comes before numba and scipy load), in every phase of every command:
start-up, compile, simulation, writing.  A command asked to stop never exits 0, even when
Python swallowed the signal's KeyboardInterrupt (see :class:`_Signals`); ``flexarm sweep``
stops with 1 and its resume hint (docs/sweeps.md).
"""

from __future__ import annotations

import _thread
import argparse
import atexit
import contextlib
import os
import select
import signal
import sys
import threading
import time
from pathlib import Path

from . import _io
from .errors import FlexarmError, SimulationError
from .status import SWEEP_STATUSES

EPILOG = "Scenarios are built-in names (see `flexarm list`) or paths of TOML files."


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's usage errors: exit 2, no traceback
        self.print_usage(sys.stderr)
        sys.stderr.write(f"flexarm: error: {message}\n")
        raise SystemExit(2)


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for p in pairs or []:
        if "=" not in p:
            raise _UsageError(f"--set expects key=value, got {p!r}")
        k, v = p.split("=", 1)
        out[k.strip()] = v.strip()
    return out


class _UsageError(Exception):
    pass


class _Terminated(_io.Interrupted):
    """SIGTERM, raised in the main thread so that the same clean-up as for Ctrl-C runs."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(signum)


_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
_KICK_S = 0.5  # a stop whose KeyboardInterrupt Python swallowed is raised again this often
_STUCK_S = 0.5  # the handler has not run this long after a signal: the main thread is in C


def _exit_code(signum: int | None) -> int:
    return 143 if signum == signal.SIGTERM else 130


class _Signals:
    """SIGINT and SIGTERM for the length of a command (:func:`main`).

    The handler records the signal in ``_io.STOP`` and raises :class:`_io.Interrupted`
    (:class:`_Terminated` for SIGTERM) in the main thread, so that the clean-up of Ctrl-C
    runs for both.  Two things can keep that exception from stopping the command:

    - Python swallows it when the handler runs inside a weak-reference callback or a
      ``__del__`` ("Exception ignored in ..."; frequent while numba compiles, which creates
      and drops many such objects): the record stays, ``_io.fresh_folder`` checks it before
      it renames a folder into place, :func:`main` checks it at the end, and a watcher
      thread raises the interrupt again every ``_KICK_S`` seconds until the command stops;
    - the handler runs only between Python bytecodes, not while the main thread is inside
      one compiled call or an LLVM compile: the watcher, woken by the signal itself
      (``signal.set_wakeup_fd``), then prints one line saying what it waits for.

    Sections that must not be cut (renames, clean-ups: ``_io.shielded``) only record.
    Nothing here is installed outside :func:`main` (library callers keep Python's own
    handling), nor outside the main thread.
    """

    def __init__(self):
        self.installed = False
        self.exiting = False
        self._late = 0  # signals received after the command had finished
        self._handler_fn = self._handler
        self._told = False

    def install(self) -> bool:
        if threading.current_thread() is not threading.main_thread():
            return False
        st = _io.STOP
        st.reset()
        st.active = True
        st.shield += 1  # a signal while this runs is recorded, and raised in _run_main
        try:
            self.old = {s: signal.signal(s, self._handler_fn) for s in _SIGNALS}
            early = sys.modules["flexarm"]._EARLY_SIGNALS
            if early:  # received while the command started (flexarm/__init__.py records them)
                st.record(early[0])
                early.clear()
            self._rfd, self._wfd = os.pipe()
            os.set_blocking(self._wfd, False)
            try:
                self.old_fd = signal.set_wakeup_fd(self._wfd, warn_on_full_buffer=False)
            except ValueError:  # pragma: no cover - not the main thread of the main interpreter
                self.old_fd = None
            self.old_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
            self.main_ident = threading.main_thread().ident
            self.thread = threading.Thread(
                target=self._watch, args=(self._rfd,), name="flexarm-signals", daemon=True
            )
            self.thread.start()
            self.installed = True
            atexit.register(self._at_exit)  # registered before numba's: runs after them
        finally:
            st.shield -= 1
        return True

    def uninstall(self, process: bool) -> None:
        """Restore what :meth:`install` replaced.  When ``main`` is the process's entry
        point (``process``), the handlers stay until the process ends: a signal that
        arrives while Python shuts down makes its exit code 130 / 143 (a second one ends
        it at once)."""
        if not self.installed:
            return
        _io.STOP.acknowledged = True
        if process:
            self.exiting = True
            return
        atexit.unregister(self._at_exit)
        for s, h in self.old.items():
            signal.signal(s, h)
        if self.old_fd is not None:
            signal.set_wakeup_fd(self.old_fd)
        sys.unraisablehook = self.old_hook
        os.close(self._wfd)  # the watcher reads end-of-file and ends
        self.installed = False
        _io.STOP.reset()

    # -- in the main thread ------------------------------------------------------------
    def _handler(self, signum, frame):
        st = _io.STOP
        st.record(signum)
        st.handled = True
        if self.exiting:  # the command has finished; Python is shutting down
            self._late += 1
            if self._late > 1:  # a second one: do not wait for the shutdown
                self._exit_now()
            return  # the exit code becomes 130 / 143 once the shutdown is done (_at_exit)
        if st.acknowledged or st.shield:
            return  # recorded; acted on after the section (or already being acted on)
        if frame is not None and frame.f_code in _DECIDING:
            return  # main is taking the outcome: nothing left to interrupt
        raise (_Terminated if st.signum == signal.SIGTERM else _io.Interrupted)(st.signum)

    def _at_exit(self) -> None:
        if self.exiting and self._late:
            self._exit_now()

    def _exit_now(self) -> None:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(_exit_code(_io.STOP.signum))

    def _unraisable(self, unraisable):
        # the signal's exception swallowed in a callback: the stop is recorded and acted on
        # at the next commit point, so say nothing (no "Exception ignored in" wall)
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _io.STOP.signum is not None:
            return
        self.old_hook(unraisable)

    # -- in the watcher thread -----------------------------------------------------------
    def _watch(self, rfd: int) -> None:
        st = _io.STOP
        woke = None
        last_kick = None
        seen = signal.SIGINT
        try:
            while True:
                timeout = None if woke is None else 0.1
                ready, _, _ = select.select([rfd], [], [], timeout)
                if ready:
                    data = os.read(rfd, 64)
                    if not data:
                        return  # uninstalled
                    for b in data:
                        if b in _NAMES and signal.getsignal(b) == self._handler_fn:
                            woke = woke or time.monotonic()
                            seen = st.signum or b
                    continue
                if st.acknowledged or self.exiting:
                    woke = None
                    continue
                now = time.monotonic()
                if not st.handled:
                    if now - (last_kick or woke) >= _STUCK_S and not self._told:
                        self._told = True
                        name = _NAMES.get(st.signum or seen, "signal")
                        print(
                            f"flexarm: {name} received; stopping after {self._main_is_in()}",
                            file=sys.stderr,
                            flush=True,
                        )
                    continue
                ours = signal.getsignal(st.signum or signal.SIGINT) == self._handler_fn
                if ours and st.shield == 0 and now - (last_kick or woke) >= _KICK_S:
                    # the handler ran, yet the command goes on: its exception was swallowed
                    last_kick = now
                    st.handled = False
                    _thread.interrupt_main(st.signum or signal.SIGINT)
        finally:
            os.close(rfd)

    def _main_is_in(self) -> str:
        frame = sys._current_frames().get(self.main_ident)
        files = []
        while frame is not None and len(files) < 200:
            files.append(frame.f_code.co_filename.replace("\\", "/"))
            frame = frame.f_back
        if any("/numba/" in f or "/llvmlite/" in f for f in files):
            return "the kernel compile in progress (a numba compile cannot be interrupted)"
        return "the compiled call in progress (it cannot be interrupted)"


def _interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (or SIGTERM) behind ``exc``: a signal that arrives while a
    compiled kernel runs surfaces as a SystemError whose context is the interrupt."""
    return _io.cause_of(exc, KeyboardInterrupt, depth=20)


def _report_divergences(unexpected: list[str]) -> int:
    if not unexpected:
        return 0
    print(
        f"flexarm: failed: {len(unexpected)} run(s) diverged in a scenario expected to close "
        '(set expect = "diverge" in the scenario if that is the expected outcome):',
        file=sys.stderr,
    )
    for line in unexpected:
        print(f"  {line}", file=sys.stderr)
    return 1


def _cmd_list(args) -> int:
    from .experiments.scenario import builtin_names, load_scenario

    for name in builtin_names():
        cfg = load_scenario(name)
        tag = "literal" if cfg.get("literal") else "       "
        print(f"{name:18s} case {cfg['case']}  {tag}  {cfg.get('title', '')}")
    return 0


def _cmd_run(args) -> int:
    from .workflows import run_one, unexpected_divergences

    if args.gif and args.no_figures:
        raise _UsageError("--gif draws a figure: it cannot be combined with --no-figures")
    out = Path(args.out)
    res = run_one(
        args.scenario,
        out,
        _overrides(args.set),
        figures=not args.no_figures,
        analysis=not args.no_analysis,
        gif=args.gif,
        overwrite=args.overwrite,
    )
    print(res["section"])
    print(f"results written under {out / res['cfg']['name']}")
    return _report_divergences(unexpected_divergences(res["cfg"], res["results"]))


def _cmd_reproduce(args) -> int:
    from .workflows import reproduce

    if args.workers is not None and args.workers < 1:
        raise _UsageError(f"--workers must be an integer >= 1, got {args.workers}")
    res = reproduce(
        Path(args.out),
        progress=not args.no_progress,
        overwrite=args.overwrite,
        studies=args.studies,
        quick=args.quick,
        workers=args.workers,
    )
    print(f"report: {res['report']}  ({res['wall_s']:.1f} s)")
    for name, o in res["outcomes"].items():
        expected = "  (divergence expected)" if o["cfg"].get("expect") == "diverge" else ""
        print(f"  {name:18s} {o['summary']['verdict']}{expected}")
    if res.get("studies"):
        print(f"studies: {res['studies']['report']}")
    if res.get("benchmark"):
        print(f"benchmark: {res['benchmark']['index']}")
    return _report_divergences(res["unexpected"])


def _cmd_analyze(args) -> int:
    import numpy as np

    from .experiments.analysis import (
        DEFAULT_POINTS,
        Progress,
        analyze_setup,
        check_points,
        format_analysis,
    )
    from .experiments.runner import build
    from .experiments.scenario import load_scenario

    if args.points < 1:
        raise _UsageError(f"--points must be an integer >= 1, got {args.points}")
    cfg = load_scenario(args.scenario, _overrides(args.set))
    setup = build(cfg)
    points = check_points(setup, args.points, "flexarm analyze")  # before the grid
    grid = np.linspace(-np.pi, np.pi, points)
    tick = None
    if points > DEFAULT_POINTS:  # more than the default: say how far it is (on stderr)
        tick = Progress(points * len(setup.controllers), sys.stderr).step
    print(format_analysis(analyze_setup(setup, grid, progress=tick), cfg), end="")
    return 0


def _cmd_sweep(args) -> int:
    import shlex

    if args.workers is not None and args.workers < 1:
        raise _UsageError(f"--workers must be an integer >= 1, got {args.workers}")
    if args.resume and args.overwrite:
        raise _UsageError(
            "--resume and --overwrite contradict each other (--resume keeps what --out "
            "holds, --overwrite replaces it): pass one"
        )
    out = Path(args.out) if args.out else Path("results") / Path(args.file).stem
    try:  # from here on, SIGINT / SIGTERM end the command with exit 1 and the resume hint
        import numpy as np

        from .sweep import run_sweep  # stops within a group of runs or the compile running
        from .sweep._store import damaged_warnings_on_stderr

        with damaged_warnings_on_stderr():
            ds = run_sweep(
                args.file,
                out=out,
                workers=args.workers,
                scheduler=args.scheduler,
                resume=args.resume,
                overwrite=args.overwrite,
                progress=not args.no_progress,
                chunk_size=args.chunk_size,
                overrides=_overrides(args.set),
            )
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", None)
        what = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(signum, "interrupted")
        if not any((out / "chunks").glob("chunk-*.json")):
            kept = "nothing was kept (no sample had finished)"
        else:
            kept = f"the finished chunks are kept in {out / 'chunks'}"
        sets = "".join(f" --set {shlex.quote(p)}" for p in args.set or [])
        print(
            f"flexarm: sweep stopped ({what}); {kept}; finish with: flexarm sweep "
            f"{shlex.quote(str(args.file))} --out {shlex.quote(str(out))}{sets} --resume",
            file=sys.stderr,
        )
        return 1
    st = ds["status"].values
    print(
        f"{ds.sizes['sample']} samples x {ds.sizes['run']} runs: "
        + ", ".join(f"{(st == s).sum()} {s}" for s in SWEEP_STATUSES)
        + f" ({ds.attrs['_wall_s']:.1f} s)"
    )
    print(f"report: {out / 'report.md'}")
    if st.size and np.isin(st, ("invalid", "error")).all():
        i, j = 0, 0
        msg = str(ds["message"].values[i, j])[:300]
        print(
            f"flexarm: failed: no simulation of the sweep ran: all {st.size} ended invalid or "
            f"error (sample 0, run {ds['run'].values[j]}: {msg}); see {out / 'report.md'}",
            file=sys.stderr,
        )
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="flexarm",
        description="Flexible-link manipulator modelling, simulation and control.",
        epilog=EPILOG,
    )
    p.add_argument(
        "--version", action="version", version=f"flexarm {__import__('flexarm').__version__}"
    )
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True
    s = sub.add_parser("list", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_list)
    s = sub.add_parser("run", help="run one scenario: results, metrics, figures", epilog=EPILOG)
    s.add_argument("scenario")
    s.add_argument("--out", default="results", help="output folder (default ./results)")
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. sim.t_final=2",
    )
    s.add_argument("--no-figures", action="store_true")
    s.add_argument("--no-analysis", action="store_true")
    s.add_argument("--gif", action="store_true", help="also write an animation of the first run")
    s.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing non-empty OUT/NAME folder (default: refuse)",
    )
    s.set_defaults(func=_cmd_run)
    s = sub.add_parser(
        "reproduce", help="run every built-in scenario; figures, metrics and report.md"
    )
    s.add_argument("--out", default="results", help="output folder (default ./results)")
    s.add_argument("--no-progress", action="store_true")
    s.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing non-empty OUT folder (default: refuse)",
    )
    s.add_argument(
        "--studies",
        action="store_true",
        help="also run the built-in sweep studies (claims under uncertainty, design maps) "
        "and the robustness benchmark (OUT/benchmark/index.html)",
    )
    s.add_argument(
        "--quick",
        action="store_true",
        help="with --studies: at most 12 draws per grid point, the quick benchmark",
    )
    s.add_argument(
        "--workers",
        type=int,
        help="processes for the scenarios (default: the usable cores, at most one per law "
        "family; 1: one after the other); with --studies also the threads of the studies "
        "and the benchmark",
    )
    s.set_defaults(func=_cmd_reproduce)
    s = sub.add_parser(
        "sweep",
        help="Monte Carlo / design sweep from a sweep file: samples.csv, sweep.nc, report.md",
        epilog="Sweep files: see docs/sweeps.md; built-in studies: `flexarm reproduce --studies`.",
    )
    s.add_argument("file", help="sweep file (TOML) or a built-in study name")
    s.add_argument("--out", help="output folder (default ./results/<file stem>)")
    s.add_argument("--workers", type=int, help="local threads (default: all cores)")
    s.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on Dask: 'local' (a 2-worker LocalCluster) or a scheduler address tcp://host:port",
    )
    s.add_argument("--resume", action="store_true", help="run only what --out does not hold yet")
    s.add_argument("--overwrite", action="store_true", help="discard what --out holds")
    s.add_argument("--chunk-size", type=int, help="samples per chunk (default: automatic)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed scenario override")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_sweep)
    s = sub.add_parser(
        "analyze", help="linearised sampled-data analysis of a scenario", epilog=EPILOG
    )
    s.add_argument("scenario")
    s.add_argument("--set", action="append", metavar="KEY=VALUE")
    s.add_argument("--points", type=int, default=13, help="θ2 grid points over [-π, π]")
    s.set_defaults(func=_cmd_analyze)
    from .rig.cli import add_subparsers as add_rig_commands  # replay, identify

    add_rig_commands(sub)
    from .benchmark.cli import add_subparsers as add_benchmark_command  # benchmark

    add_benchmark_command(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; ``argv`` None means the process's own arguments (the
    ``flexarm`` entry point), which also keeps the signal handlers until the process ends.

    SIGINT / SIGTERM are handled from the first statement on, before the heavy imports:
    in every phase the command stops with 130 / 143 and leaves no unfinished output, and
    it never exits 0 after one (a signal Python swallowed is found in ``_io.STOP``)."""
    sig = _Signals()
    sig.install()
    try:
        return _run_main(argv)
    finally:
        sig.uninstall(process=argv is None)
        if argv is None:
            _io.phase("exit")  # the process shuts down next


def _run_main(argv):
    args = None
    try:
        _io.phase("startup")  # handlers in place; nothing heavy imported yet
        _io.check_stop()  # a signal while the command started
        parser = build_parser()
        args = parser.parse_args(argv)
        rc = int(args.func(args) or 0)
        return _finished(rc, args)
    except BaseException as exc:
        return _outcome_of(exc, args)


def _finished(rc: int, args) -> int:
    _io.STOP.acknowledged = True
    signum = _io.stop_requested()
    if signum is not None and not (
        rc != 0 and getattr(args, "command", None) in ("sweep", "benchmark")
    ):
        # the signal's KeyboardInterrupt was swallowed and the command finished: its output
        # (if any) is complete, but the command was asked to stop: never exit 0 after that
        name = _NAMES.get(signum, "signal")
        print(
            f"flexarm: {'terminated' if signum == signal.SIGTERM else 'interrupted'} ({name}) "
            "after the command had finished; what it wrote is complete",
            file=sys.stderr,
        )
        return _exit_code(signum)
    return rc


def _outcome_of(exc: BaseException, args) -> int:
    _io.STOP.acknowledged = True
    stop = _interrupt_in(exc)
    signum = _io.stop_requested()
    if stop is None and signum is None:
        return _failure(exc)
    if getattr(stop, "signum", None) in _NAMES:  # ours, or a sweep's SweepStopped
        signum = stop.signum
    elif signum is None:  # a KeyboardInterrupt raised without our handler (in-process)
        signum = signal.SIGINT
    if signum == signal.SIGTERM:
        print("flexarm: terminated (SIGTERM); unfinished output removed", file=sys.stderr)
    else:
        print("flexarm: interrupted (SIGINT); unfinished output removed", file=sys.stderr)
    return _exit_code(signum)


def _failure(exc: BaseException) -> int:
    if not isinstance(exc, Exception):  # SystemExit (argparse, --help) and the like
        raise exc
    if isinstance(exc, SimulationError):  # a run that could not proceed: a failure
        print(f"flexarm: failed: {exc}", file=sys.stderr)
        return 1
    if isinstance(exc, _UsageError | FlexarmError | ValueError | TypeError):
        # bad scenario names, keys and values are usage errors
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    # a failure: say what, without a traceback wall
    print(f"flexarm: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    return 1


# main's own frames: a signal handled while one of them runs only records the signal
_DECIDING = frozenset(f.__code__ for f in (_finished, _outcome_of, _failure, _exit_code))

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
