"""``flexarm replay`` and ``flexarm identify``: the rig commands of the command line.

Signals are handled by ``flexarm.cli.main`` (SIGINT 130, SIGTERM 143); each command writes
its folder through ``_io.fresh_folder``, which never renames it into place after a stop
request, so an interrupted replay or identification leaves no output folder."""

from __future__ import annotations

from pathlib import Path

from .. import _io


def _cmd_replay(args) -> int:
    from .data import load_run, resolve
    from .params import default_params, load_params
    from .replay import replay

    path = resolve(args.file)
    n = load_run(path).n_stages
    params = load_params(args.params, n) if args.params else default_params(n)
    # the folder is written whole or not at all (an existing one needs --overwrite)
    with _io.fresh_folder(Path(args.out), args.overwrite) as tmp:
        _io.phase("simulate")
        res = replay(path, params, tmp, mode="open" if args.open_loop else "closed")
    f, m, p = res["fit"], res["measured"], res["predicted"]

    def g(x, fmt=".3g"):
        return "—" if x is None else format(x, fmt)

    why = f" ({res['message']})" if "message" in res else ""
    print(
        f"{res['run']} ({res['controller']}), params: {res['params']}, status {res['status']}{why}"
    )
    print(f"  NRMSE hub {g(f['nrmse_hub_angle'])}  deflection {g(f['nrmse_deflection'])}")
    for k in ("rise_time", "overshoot", "max_abs_deflection", "steady_state_error", "resonance_hz"):
        print(f"  {k:20s} measured {g(m[k]):>10s}  predicted {g(p[k]):>10s}")
    print(f"metrics and overlay written under {args.out}")
    return 0 if res["status"] == "ok" else 1


def _cmd_identify(args) -> int:
    from .identify import run_identify

    kw = {"max_nfev": args.max_nfev}
    if args.params:
        kw["names"] = tuple(x.strip() for x in args.params.split(",") if x.strip())
    elif args.friction == "lugre":
        from .identify import DEFAULT_PARAMETERS, LUGRE

        kw["names"] = (*DEFAULT_PARAMETERS, *LUGRE)
    train, validate = args.train, args.validate
    if train is None and args.data is None:  # the default split of the shipped runs
        from .identify import DEFAULT_TRAIN, DEFAULT_VALIDATE

        train = list(DEFAULT_TRAIN)
        if validate is None:
            validate = list(DEFAULT_VALIDATE)
        print(f"flexarm identify: the default split: training on {', '.join(train)}; "
              f"validating on {', '.join(validate) or 'none'}", flush=True)  # fmt: skip
    with _io.fresh_folder(Path(args.out), args.overwrite) as tmp:
        _io.phase("simulate")
        res = run_identify(Path(args.data) if args.data else None, train or [], validate or [],
                           tmp, **kw)  # fmt: skip
    ident = res["ident"]
    for k, v in ident.values.items():
        lo, hi = ident.ci95[k]
        print(f"  {k:14s} {v:.4g}  (95 %: {lo:.3g} – {hi:.3g})")
    print(f"identified.toml and report.md written under {args.out} ({ident.wall_s:.0f} s)")
    return 0


def add_subparsers(sub) -> None:
    """Add ``replay`` and ``identify`` to an argparse subparsers object."""
    s = sub.add_parser(
        "replay", help="replay a recorded Quanser 2DSFL run in closed loop: metrics and overlay"
    )
    s.add_argument("file", help="a run file (.mat), an fsf folder, or a shipped run's name")
    s.add_argument(
        "--params",
        help="identified.toml (default: the identified values shipped; values are accepted "
        "within identify.ACCEPTED, and the file lists those outside their physical range)",
    )
    s.add_argument("--out", default="results/replay", help="output folder")
    s.add_argument("--overwrite", action="store_true", help="replace what --out holds")
    s.add_argument("--open-loop", action="store_true",
                   help="drive the model with the logged commanded current instead")  # fmt: skip
    s.set_defaults(func=_cmd_replay)
    s = sub.add_parser("identify", help="identify the rig's parameters from measured runs")
    s.add_argument("--data", help="data folder (default: the data shipped with flexarm)")
    s.add_argument(
        "--train",
        nargs="*",
        default=None,
        metavar="FILE",
        help="training runs (default, with the shipped data: the four of "
        "flexarm.rig.identify.DEFAULT_TRAIN)",
    )
    s.add_argument(
        "--validate",
        nargs="*",
        default=None,
        metavar="FILE",
        help="left-out runs (default, with the default --train: the six of "
        "flexarm.rig.identify.DEFAULT_VALIDATE; else none)",
    )
    s.add_argument("--out", default="results/identify", help="output folder")
    s.add_argument("--overwrite", action="store_true", help="replace what --out holds")
    s.add_argument(
        "--params",
        help="comma-separated parameters to fit (default: the seven of "
        "flexarm.rig.identify.DEFAULT_PARAMETERS)",
    )
    s.add_argument(
        "--friction",
        choices=("karnopp", "lugre"),
        default="karnopp",
        help="hub friction model; lugre fits the default parameters plus the pre-sliding "
        "displacement, bristle damping ratio and Stribeck velocity (flexarm.rig.identify.LUGRE; "
        "ignored with --params, which names them itself)",
    )
    s.add_argument("--max-nfev", type=int, default=40, help="most residual evaluations")
    s.set_defaults(func=_cmd_identify)
