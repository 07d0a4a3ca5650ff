"""Cold compile of the lockstep kernels: the first ``simulate_batch`` group of a law.

Run ``python benchmarks/cold_lockstep.py [--baseline REV]`` from the repository root.

In a subprocess with an empty temporary ``NUMBA_CACHE_DIR`` (numba compiles everything),
for the working tree and, with ``--baseline``, a revision checked out in a temporary ``git
worktree`` (both through ``PYTHONPATH``), one after the other: the CPU time of building
feasible-case1 (the arm's kernels), of the first lockstep group of eight composite-learning
loops (``flexarm.sim.batch._run_lanes``: the lockstep kernel of the backstepping laws, and
everything it calls), then of a group of eight joint-PD loops (a second law type, in the
same process).  CPU time (``time.process_time``) is the steadier figure on a shared
machine; the wall time is printed beside it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from _worktree import ROOT, checkout

PROBE = r"""
import time
c0, t0 = time.process_time(), time.perf_counter()
import flexarm
from flexarm.control import JointPD
from flexarm.experiments.runner import build, closed_loop
from flexarm.experiments.scenario import load_scenario
from flexarm.sim import batch

s = build(load_scenario("feasible-case1"))
marks = [(time.process_time(), time.perf_counter())]
batch._run_lanes([closed_loop(s, "composite") for _ in range(8)], 0.01)
marks.append((time.process_time(), time.perf_counter()))
pd = [flexarm.ClosedLoop(s.arm, JointPD(s.arm, sample_period=0.001, kp=20.0, kd=2.0),
                         s.reference, dt=0.001) for _ in range(8)]
batch._run_lanes(pd, 0.01)
marks.append((time.process_time(), time.perf_counter()))
prev = (c0, t0)
for c, t in marks:
    print(f"{c - prev[0]:.1f} {t - prev[1]:.1f}")
    prev = (c, t)
"""

STEPS = ("build feasible-case1", "first composite group", "then a joint-PD group")


def measure(src: Path) -> list[tuple[float, float]]:
    cache = tempfile.mkdtemp(prefix="flexarm-nb-")
    try:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
        )
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    lines = out.stdout.strip().splitlines()[-3:]
    return [tuple(float(x) for x in line.split()) for line in lines]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--baseline", help="a git revision to time too")
    args = ap.parse_args()
    with contextlib.ExitStack() as stack:
        plan = [("tree", ROOT / "src")]
        if args.baseline:
            plan.insert(
                0, (f"baseline {args.baseline}", stack.enter_context(checkout(args.baseline)))
            )
        for label, src in plan:
            print(f"{label}:", flush=True)
            for step, (cpu, wall) in zip(STEPS, measure(src), strict=True):
                print(f"  {step:24s} {cpu:7.1f} s CPU  {wall:7.1f} s wall", flush=True)


if __name__ == "__main__":
    main()
