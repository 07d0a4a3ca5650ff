"""Warm speed of the working tree against a git revision, measured in alternation.

Run ``python benchmarks/bench_trees.py --baseline REV [--pairs 3] [--runs 15]`` from the
repository root.

Two figures, each the CPU time of one subprocess that imports flexarm from a ``src``
folder through ``PYTHONPATH`` (the working tree, and REV checked out in a temporary ``git
worktree``), after a warm-up that compiles (or loads) every kernel it uses:

* ``single``: one 10-s feasible-case1 composite-learning run (``ClosedLoop.run``,
  10 000 samples at Ts = 1 ms), the minimum of ``--runs`` runs of the thread's CPU time
  (``time.thread_time``: it leaves out the time the process waits for a core);
* ``lockstep``: ``simulate_batch`` of 64 feasible-case1 composite loops (payload 0.05 to
  0.3 kg) for 2 s on one worker (eight lockstep groups of eight), runs per second from the
  minimum of 5 batches of the process's CPU time.

The baseline and the tree alternate (baseline first) ``--pairs`` times: on a shared
machine the figures drift by up to 1.5x between phases, so compare the figures of one
pair, and the medians.  The first use of a checkout compiles its kernels (minutes; the
baseline's worktree is new each time).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

from _worktree import ROOT, checkout

PROBE = r"""
import dataclasses, sys, time
import numpy as np
import flexarm
from flexarm.experiments.runner import build, closed_loop
from flexarm.experiments.scenario import load_scenario

runs = int(sys.argv[1])
s = build(load_scenario("feasible-case1"))
closed_loop(s, "composite").run(0.1)
single = []
for _ in range(runs):
    lp = closed_loop(s, "composite")
    t0 = time.thread_time()
    lp.run(10.0)
    single.append(time.thread_time() - t0)


def loops():
    out = []
    for m in np.linspace(0.05, 0.3, 64):
        arm = flexarm.FlexibleArm(dataclasses.replace(s.arm.params, payload_mass=float(m)))
        ctrl = s.controllers["composite"].replace(arm=arm)
        out.append(flexarm.ClosedLoop(arm, ctrl, s.reference, dt=0.001))
    return out


flexarm.simulate_batch(loops()[:8], 0.1, workers=1)
batch = []
for _ in range(5):
    group = loops()
    t0 = time.process_time()
    flexarm.simulate_batch(group, 2.0, workers=1, keep="summary")
    batch.append(time.process_time() - t0)
print(min(single) * 1e3, 64 / min(batch))
"""


def measure(src: Path, runs: int) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(runs)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    single, lockstep = (float(x) for x in out.stdout.split()[-2:])
    return single, lockstep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--baseline", required=True, help="a git revision (e.g. HEAD~3)")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--runs", type=int, default=15, help="single runs per measurement")
    args = ap.parse_args()
    res: dict[str, list[tuple[float, float]]] = {"baseline": [], "tree": []}
    with checkout(args.baseline) as base:
        print("warming up (compiles each checkout's kernels once) ...", flush=True)
        measure(base, 1)
        measure(ROOT / "src", 1)
        print("pair  checkout   single run (ms CPU)  lockstep (runs/s CPU)")
        for k in range(args.pairs):
            for label, src in (("baseline", base), ("tree", ROOT / "src")):
                single, lock = measure(src, args.runs)
                res[label].append((single, lock))
                print(f"{k + 1:>4}  {label:9s}  {single:19.2f}  {lock:21.1f}", flush=True)
    med = {k: [statistics.median(x[i] for x in v) for i in range(2)] for k, v in res.items()}
    print(
        f"medians: single {med['baseline'][0]:.2f} -> {med['tree'][0]:.2f} ms "
        f"(tree/baseline {med['tree'][0] / med['baseline'][0]:.3f}); lockstep "
        f"{med['baseline'][1]:.1f} -> {med['tree'][1]:.1f} runs/s "
        f"(tree/baseline {med['tree'][1] / med['baseline'][1]:.3f})"
    )


if __name__ == "__main__":
    main()
