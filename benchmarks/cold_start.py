"""The first ``flexarm reproduce`` of a fresh install: cold wall time, tree against a baseline.

Run ``python benchmarks/cold_start.py [--baseline REV] [--order tree-first|baseline-first]
[--repeat N] [--tree-args ...] [--json FILE]`` from the repository root.

Each measurement is one ``python -m flexarm reproduce --no-progress --out TMP/out`` in a
subprocess with an empty temporary ``NUMBA_CACHE_DIR`` (numba compiles every kernel) and a
fresh output folder: wall time (``time.perf_counter`` around the process), the CPU time of
the process and its children (``resource.getrusage``), the command's own reported wall
time, when its first stderr line (the compile notice) came, its exit code, and the load
average (``os.getloadavg``) just before it started: other jobs on a shared machine change
the figures, so read the load beside them.

The working tree is run from its ``src`` through ``PYTHONPATH`` (whatever is installed);
``--baseline REV`` checks the revision out in a temporary ``git worktree`` and runs it the
same way, right before or after the tree (``--order``), then prints both and the ratio
tree / baseline.  Issue 16 item 7's target: ratio <= 0.45 (and under 60 s on 2 cores).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _worktree import ROOT, checkout

TARGET_RATIO = 0.45


def measure(src: Path, label: str, extra: list[str], keep: Path | None = None) -> dict:
    """One cold ``reproduce`` of the flexarm under ``src`` (a ``src`` folder)."""
    work = Path(tempfile.mkdtemp(prefix=f"flexarm-cold-{label}-"))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(work / "numba-cache"), PYTHONPATH=str(src))
    env.pop("FLEXARM_DEBUG_PHASES", None)
    env.pop("FLEXARM_DEBUG_PAUSE", None)
    where = subprocess.run(
        [sys.executable, "-c", "import flexarm; print(flexarm.__file__)"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout.strip()
    if not Path(where).resolve().is_relative_to(src.resolve()):
        raise SystemExit(f"{label}: flexarm imports from {where}, not from {src}")
    cmd = [sys.executable, "-m", "flexarm", "reproduce", "--no-progress", "--out"]
    cmd += [str(work / "out"), *extra]
    load = os.getloadavg()
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, env=env, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    lines: list[tuple[float, str]] = []

    def read_err():
        for line in proc.stderr:
            lines.append((time.perf_counter() - t0, line.rstrip("\n")))

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    out = proc.stdout.read()
    proc.wait()
    wall = time.perf_counter() - t0
    reader.join()
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    reported = None  # its first line: "report: OUT/report.md  (290.1 s)"
    first = out.splitlines()[0] if out else ""
    if "(" in first and first.rstrip().endswith("s)"):
        reported = float(first.rsplit("(", 1)[1].split()[0])
    res = {
        "label": label,
        "src": str(src),
        "command": " ".join(cmd[1:]),
        "exit": proc.returncode,
        "wall_s": wall,
        "reported_wall_s": reported,
        "cpu_s": (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime),
        "load_before": load,
        "first_stderr_s": lines[0][0] if lines else None,
        "first_stderr": lines[0][1] if lines else None,
        "stderr_tail": [text for _, text in lines[-5:]],
    }
    if keep is not None:
        shutil.copytree(work / "out", keep / label, dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)
    if proc.returncode != 0:
        print(f"{label}: exit {proc.returncode}\n" + "\n".join(res["stderr_tail"]), file=sys.stderr)
    return res


def show(r: dict) -> None:
    load = ", ".join(f"{x:.2f}" for x in r["load_before"])
    print(
        f"{r['label']:>9s}: {r['wall_s']:7.1f} s wall, {r['cpu_s']:7.1f} s CPU "
        f"(reproduce says {r['reported_wall_s']} s; exit {r['exit']}; load before {load})"
    )
    if r["first_stderr"] is not None:
        print(f"{'':>11s}first stderr line after {r['first_stderr_s']:.1f} s: {r['first_stderr']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--baseline", help="a git revision to time too (e.g. e4e6ac6)")
    ap.add_argument("--order", choices=("baseline-first", "tree-first"), default="baseline-first")
    ap.add_argument("--repeat", type=int, default=1, help="pairs of measurements (default 1)")
    ap.add_argument(
        "--tree-args",
        nargs=argparse.REMAINDER,
        default=[],
        help="more arguments for the tree's reproduce (e.g. --workers 1); must come last",
    )
    ap.add_argument("--json", help="write the measurements to this file")
    ap.add_argument("--keep", help="copy each run's output folder under this folder")
    args = ap.parse_args()
    keep = Path(args.keep) if args.keep else None
    runs: list[dict] = []
    with contextlib.ExitStack() as stack:
        base_src = stack.enter_context(checkout(args.baseline)) if args.baseline else None
        for _ in range(args.repeat):
            plan = [("tree", ROOT / "src", args.tree_args)]
            if base_src is not None:
                base = ("baseline", base_src, [])
                plan = [base, *plan] if args.order == "baseline-first" else [*plan, base]
            for label, src, extra in plan:
                r = measure(src, label, extra, keep)
                if label == "baseline":
                    r["revision"] = args.baseline
                show(r)
                runs.append(r)
    tree = [r["wall_s"] for r in runs if r["label"] == "tree"]
    base = [r["wall_s"] for r in runs if r["label"] == "baseline"]
    if tree and base:
        ratio = min(tree) / min(base)
        verdict = "meets" if ratio <= TARGET_RATIO else "misses"
        print(
            f"ratio tree / baseline {args.baseline}: {ratio:.3f} (best of each; "
            f"{verdict} the <= {TARGET_RATIO} target)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
