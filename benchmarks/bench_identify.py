"""``flexarm identify`` with the default split: the working tree against a git revision.

Run ``python benchmarks/bench_identify.py --baseline REV [--pairs 2] [--max-nfev 40]`` from
the repository root.

Two figures per checkout, each from a subprocess that imports flexarm from a ``src`` folder
through ``PYTHONPATH`` (the working tree, and REV checked out in a temporary ``git
worktree``), after a warm-up run that compiles (or loads) its kernels:

* ``residual``: one evaluation of the fit's residual on the four training runs of
  ``flexarm.rig.identify.DEFAULT_TRAIN`` (four closed-loop replays, on a thread pool as
  ``identify`` runs them), at the shipped parameters, the minimum wall time of 5.  This is
  the unit of work of the fit, the same on both checkouts: the fair speed figure.
* ``command``: one ``python -m flexarm identify`` with the default split (``DEFAULT_TRAIN``,
  ``DEFAULT_VALIDATE``) given explicitly, so that a revision from before the default split
  runs the same job: wall time, CPU time (``resource.getrusage`` of the children), and the fit it
  reports.  The fit's path depends on round-off (the residual is rough: encoder steps and
  stick events), so two checkouts whose replays agree to 1e-13 can take different numbers of
  evaluations to different end points; compare the wall time with the evaluations.

The baseline and the tree alternate (baseline first) ``--pairs`` times; compare the figures
of one pair, and the medians.  Issue 16's target: ``flexarm identify`` with the default
split at least 3x faster than the code before the one core (``--baseline a02e3e4``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _worktree import ROOT, checkout

sys.path.insert(0, str(ROOT / "src"))
from flexarm.rig.identify import DEFAULT_TRAIN, DEFAULT_VALIDATE

PROBE = r"""
import json, os, time
from concurrent.futures import ThreadPoolExecutor
from flexarm.rig import identify as idf
from flexarm.rig.data import load_run, resolve
from flexarm.rig.plant import build_plant

runs = [load_run(resolve(x)) for x in idf.DEFAULT_TRAIN]
p = idf.load_params(idf.SHIPPED / "identified.toml")
pool = ThreadPoolExecutor(max_workers=min(len(runs), os.cpu_count() or 1))

def residual():
    pl = build_plant(p)
    return list(pool.map(lambda r: idf._residual(r, p, None, pl), runs))

residual()
best = float("inf")
for _ in range(5):
    t0 = time.perf_counter()
    residual()
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"residual_s": best}))
"""


def _env(src: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(src))


def _residual(src: Path) -> float:
    proc = subprocess.run([sys.executable, "-c", PROBE], env=_env(src), capture_output=True,
                          text=True, check=True)  # fmt: skip
    return json.loads(proc.stdout.strip().splitlines()[-1])["residual_s"]


def _identify(src: Path, args: list[str]) -> tuple[float, float, dict]:
    """One ``flexarm identify`` of the flexarm under ``src``: (wall s, CPU s, report.json)."""
    with tempfile.TemporaryDirectory(prefix="flexarm-bench-identify-") as tmp:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "flexarm", "identify", *args, "--out", str(out)]
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=_env(src), capture_output=True, text=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        return wall, cpu, json.loads((out / "report.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", required=True, help="git revision to compare with")
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--max-nfev", type=int, default=40, help="as flexarm identify's default")
    a = ap.parse_args()
    job = ["--train", *DEFAULT_TRAIN, "--validate", *DEFAULT_VALIDATE]
    job += ["--max-nfev", str(a.max_nfev)]
    warm = ["--train", DEFAULT_TRAIN[0], "--params", "ei_factor", "--max-nfev", "1"]
    tree = ROOT / "src"
    res = {"baseline": [], "tree": []}
    cmd = {"baseline": [], "tree": []}
    with checkout(a.baseline) as base:
        for label, src in (("baseline", base), ("tree", tree)):
            w, _, _ = _identify(src, warm)
            print(f"warm-up {label}: {w:.1f} s", flush=True)
        for p in range(a.pairs):
            for label, src in (("baseline", base), ("tree", tree)):
                r = _residual(src)
                wall, cpu, rep = _identify(src, job)
                res[label].append(r)
                cmd[label].append(wall)
                vals = " ".join(f"{k}={v:.4g}" for k, v in rep["values"].items())
                nfev = rep.get("nfev", "?")
                print(f"pair {p + 1} {label:8s}: residual {1e3 * r:6.1f} ms; identify "
                      f"{wall:6.1f} s wall, {cpu:6.1f} s CPU, converged {rep['converged']}, "
                      f"nfev {nfev}; {vals}", flush=True)  # fmt: skip
    rb, rt = statistics.median(res["baseline"]), statistics.median(res["tree"])
    cb, ct = statistics.median(cmd["baseline"]), statistics.median(cmd["tree"])
    print(f"median residual: baseline {1e3 * rb:.1f} ms, tree {1e3 * rt:.1f} ms: "
          f"{rb / rt:.2f}x faster")  # fmt: skip
    print(f"median identify wall: baseline {cb:.1f} s, tree {ct:.1f} s: {cb / ct:.2f}x "
          f"(different fits: see the evaluations above)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
