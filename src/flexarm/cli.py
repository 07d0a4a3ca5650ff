"""The ``flexarm`` command line: parses arguments and dispatches, nothing else.

Exit codes: 0 success, 2 usage error (unknown command, scenario or key), 1 failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import FlexarmError, SimulationError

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


def _cmd_list(args) -> int:
    from .experiments.scenario import builtin_names, load_scenario

    for name in builtin_names():
        cfg = load_scenario(name)
        tag = "literal" if cfg.get("literal") else "       "
        print(f"{name:18s} case {cfg['case']}  {tag}  {cfg.get('title', '')}")
    return 0


def _cmd_run(args) -> int:
    from .workflows import run_one

    out = Path(args.out)
    res = run_one(
        args.scenario,
        out,
        _overrides(args.set),
        figures=not args.no_figures,
        analysis=not args.no_analysis,
        gif=args.gif,
    )
    print(res["section"])
    print(f"results written under {out / res['cfg']['name']}")
    return 0


def _cmd_reproduce(args) -> int:
    from .workflows import reproduce

    res = reproduce(Path(args.out), progress=not args.no_progress)
    print(f"report: {res['report']}  ({res['wall_s']:.1f} s)")
    for name, o in res["outcomes"].items():
        print(f"  {name:18s} {o['summary']['verdict']}")
    return 0


def _cmd_analyze(args) -> int:
    import numpy as np

    from .experiments.analysis import analyze_setup, format_analysis
    from .experiments.runner import build
    from .experiments.scenario import load_scenario

    if args.points < 1:
        raise _UsageError(f"--points must be an integer >= 1, got {args.points}")
    cfg = load_scenario(args.scenario, _overrides(args.set))
    setup = build(cfg)
    print(
        format_analysis(analyze_setup(setup, np.linspace(-np.pi, np.pi, args.points)), cfg), end=""
    )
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
    s.set_defaults(func=_cmd_run)
    s = sub.add_parser(
        "reproduce", help="run every built-in scenario; figures, metrics and report.md"
    )
    s.add_argument("--out", default="results", help="output folder (default ./results)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_reproduce)
    s = sub.add_parser(
        "analyze", help="linearised sampled-data analysis of a scenario", epilog=EPILOG
    )
    s.add_argument("scenario")
    s.add_argument("--set", action="append", metavar="KEY=VALUE")
    s.add_argument("--points", type=int, default=13, help="θ2 grid points over [-π, π]")
    s.set_defaults(func=_cmd_analyze)
    from .rig.cli import add_subparsers as add_rig_commands  # replay, identify

    add_rig_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SimulationError as exc:  # a run that could not proceed: a failure, not a usage error
        print(f"flexarm: failed: {exc}", file=sys.stderr)
        return 1
    except (_UsageError, FlexarmError, ValueError, TypeError) as exc:
        # bad scenario names, keys and values are usage errors
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexarm: interrupted", file=sys.stderr)
        return 1
    except Exception as exc:  # a failure: say what, without a traceback wall
        print(f"flexarm: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
