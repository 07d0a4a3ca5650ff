"""Throughput of a 400-simulation random sweep of feasible-case1: local threads vs Dask.

Run ``python benchmarks/bench_sweep.py`` (``--samples N``: N samples x 2 runs;
``--t-final T``: horizon in s; ``--workers W``).

The sweep: feasible-case1 (both runs, composite and error learning, 10 s each), payload
drawn uniformly in [0.05, 0.3] kg (a new arm per sample), 200 samples = 400 simulations.
It is run three ways, in one process, one after the other:

1. ``simulate_batch`` on the same loops (built first, timed apart): the batch core alone
   (``flexarm.simulate_batch(keep="summary")`` when it is there, else the sweep's
   fallback, threads over ``flexarm.sim.simulate``);
2. ``run_sweep(workers=W)``: the sweep engine with local threads (samples built and run
   chunk by chunk, chunk files not written);
3. ``run_sweep(scheduler="local")``: a Dask LocalCluster with W worker processes (one
   thread each); the cluster's start-up is reported on its own line.

Figures: wall time, simulations/s, and for the sweeps the share of the workers' time not
spent inside chunks (scheduling, transfers, idle tails):
``1 - busy / (wall * workers)``, where ``busy`` sums the chunks' own run times, and the CPU
time the chunks' threads received per simulation (on a shared machine the CPU share, not
the scheduling, is what varies between runs).  ``--order dask,local`` swaps the sweeps.
BLAS is pinned to one thread (``OPENBLAS_NUM_THREADS=1`` unless set), as Dask does for its
workers.  Targets (issue 7): Dask >= 80 % of the local throughput; local within 10 % of
``simulate_batch`` (building the arms included on both sides).
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--order", default="local,dask", help="order of the two sweeps (e.g. dask,local)"
    )
    args = ap.parse_args(argv)
    # One BLAS thread per worker, as Dask's nanny sets for its worker processes: the arm
    # build's eigenvalue calls would otherwise oversubscribe the cores in the threaded run.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    import flexarm
    from flexarm.sweep import load_sweep, run_sweep
    from flexarm.sweep.engine import _batch_summaries, _build_sample

    spec = load_sweep(
        {
            "scenario": "feasible-case1",
            "seed": 2026,
            "samples": args.samples,
            "set": {"sim.t_final": args.t_final},
            "random": {"arm.payload_mass": {"uniform": [0.05, 0.3]}},
        }
    )
    n_sims = spec.n_samples * len(spec.runs)
    core = "flexarm.simulate_batch" if hasattr(flexarm, "simulate_batch") else "fallback threads"
    print(
        f"sweep: feasible-case1, {spec.n_samples} samples x {len(spec.runs)} runs = "
        f"{n_sims} simulations of {args.t_final:g} s; {args.workers} workers; core: {core}"
    )
    # warm-up: numba kernels loaded from the cache, not timed
    run_sweep({**_raw(spec), "samples": 2, "set": {"sim.t_final": 0.1}}, workers=1)

    t = time.perf_counter()
    built = [_build_sample(spec, i)[0] for i in range(spec.n_samples)]
    t_build = time.perf_counter() - t
    jobs = [(s, run, spec.window_for(args.t_final)) for s in built for run in spec.runs]
    t = time.perf_counter()
    _batch_summaries(jobs, args.workers)
    t_batch = time.perf_counter() - t
    batch_rate = n_sims / (t_build + t_batch)
    print(
        f"1. simulate_batch      : build {t_build:7.2f} s + run {t_batch:7.2f} s = "
        f"{t_build + t_batch:7.2f} s  {batch_rate:7.1f} sims/s "
        f"(run alone {n_sims / t_batch:.1f} sims/s)"
    )

    from flexarm.sweep import engine

    rates = {}
    for mode in args.order.split(","):
        engine._ARMS.clear()  # same work as above: every arm built again
        if mode == "local":
            ds = run_sweep(spec, workers=args.workers)
            rates["local"] = _line("2. run_sweep local    ", ds, n_sims)
        else:
            ds = run_sweep(spec, scheduler="local")
            rates["dask"] = _line("3. run_sweep Dask     ", ds, n_sims)
            print(
                f"   Dask cluster start-up: {ds.attrs['_startup_s']:.2f} s (not in the wall time)"
            )
    local_rate, dask_rate = rates["local"], rates["dask"]
    print(f"local / simulate_batch: {local_rate / batch_rate:6.1%}  (target >= 90 %)")
    print(f"Dask / local          : {dask_rate / local_rate:6.1%}  (target >= 80 %)")
    return 0


def _raw(spec):
    return {
        "scenario": spec.scenario,
        "seed": spec.seed,
        "random": {k: {d.kind: list(d.params)} for k, d in spec.random.items()},
    }


def _line(label, ds, n_sims) -> float:
    wall = ds.attrs["_wall_s"]
    lost = 1 - ds.attrs["_busy_s"] / (wall * ds.attrs["_n_workers"])
    rate = n_sims / wall
    print(
        f"{label}: {wall:7.2f} s  {rate:7.1f} sims/s  {ds.attrs['_n_chunks']} chunks, "
        f"time outside chunks {lost:6.1%}, CPU {ds.attrs['_cpu_s'] / n_sims * 1e3:.0f} ms/sim "
        f"({ds.attrs['_cpu_s'] / ds.attrs['_busy_s']:.0%} of the chunks' wall time)"
    )
    return rate


if __name__ == "__main__":
    raise SystemExit(main())
