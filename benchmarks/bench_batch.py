"""Batch throughput of the closed loop: flexarm.simulate_batch against plain numpy + scipy.

Run ``python benchmarks/bench_batch.py`` (``--quick``: 1-s runs and 40 loops; ``--loops N``).

Printed, in one run (wall time, ``time.perf_counter``):

1. the plain-scipy baseline: one feasible-case1 run (composite learning, written out in
   numpy below on the model of ``reference_numpy.py``, ``solve_ivp`` RK45 with scipy's
   default tolerances restarted at every 1-ms sample), checked against flexarm's run;
2. flexarm: one feasible-case1 run (warm), and the ratio baseline / flexarm;
3. flexarm: ``simulate_batch`` over ``--loops`` feasible-case1 closed loops (both runs of
   the scenario, composite and error learning, half each) with payloads drawn uniformly in
   [0.05, 0.3] kg (seeded), 10 s each, with 1 and with 2 workers: runs/s, the speed-up from
   1 to 2 workers and the throughput ratio against the baseline;
4. building the arms of those loops (``FlexibleArm(params)``): median time per arm, as a
   fraction of one run.

The loops are built before the timed batch (their construction is item 4).  Issue targets
on a 2-core machine: >= 100 runs/s with 2 workers (>= 800x the baseline's throughput),
>= 1.7x from 1 to 2 workers, one run >= 300x the baseline.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import statistics
import sys
import time

import numpy as np
import reference_numpy as ref
from scipy.integrate import solve_ivp

K12 = np.diag([2.0, 2.0])  # k1 = k2 = diag(2, 2) (feasible-case1)
BETA, GAMMA, GAMMA_Z, XI, WIDTH = 10.0, 0.5, 10.0, 0.2, 1.0


def run_scipy_case1(model, C, t_final, gamma_z=GAMMA_Z):
    """feasible-case1 composite learning (eqs. 22-28, forward Euler at Ts) in plain numpy."""
    n, N = model.n, model.N
    TS = ref.TS
    K = round(t_final / TS)
    centers = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=2 * n)))
    scale = np.concatenate([np.ones(n), np.full(n, 1.0 / (2.0 * np.pi))])
    x = np.zeros(2 * N)
    x[:n] = ref.reference(0.0)[0]
    x2h = x[N : N + n] + C @ x[N + n :]  # x̂2(0) = ẏ(0)
    W = np.zeros((centers.shape[0], n))
    Y = np.empty((K + 1, n))
    for k in range(K + 1):
        t = k * TS
        q, qd = x[:N], x[N:]
        yr, ydr, yddr = ref.reference(t)
        y = q[:n] + C @ q[n:]
        yd = qd[:n] + C @ qd[n:]
        e1 = y - yr
        e2 = yd - (-K12 @ e1 + ydr)
        x2d_dot = -K12 @ (yd - ydr) + yddr
        M11 = model.mass_matrix(q)[:n, :n]  # B = M11⁻¹
        th = np.exp(-(((scale * np.concatenate([y, yd]) - centers) ** 2).sum(axis=1)) / WIDTH**2)
        est = W.T @ th
        u_ex = M11 @ (-K12 @ e2 - e1 + x2d_dot - est)
        u = u_ex + ref.K_DELTA @ q[n:] + ref.K_DELTA_DOT @ qd[n:]
        Y[k] = y
        if k == K:
            break
        zn = yd - x2h
        x2h = x2h + TS * (est + np.linalg.solve(M11, u_ex) + BETA * zn)
        W = W + TS * GAMMA * (np.outer(th, e2 + gamma_z * zn) - XI * W)

        def rhs(tt, xx, u=u):
            return np.concatenate((xx[N:], model.forward_dynamics(xx[:N], xx[N:], u)))

        x = solve_ivp(rhs, (t, t + TS), x, method="RK45").y[:, -1]
    return Y


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1-s runs, 40 loops")
    ap.add_argument("--loops", type=int, default=None, help="loops in the batch (default 200)")
    ap.add_argument("--repeats", type=int, default=3, help="timed batches per worker count")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args(argv)
    T = 1.0 if args.quick else 10.0
    n_loops = args.loops or (40 if args.quick else 200)

    import flexarm
    from flexarm.experiments.runner import build
    from flexarm.experiments.scenario import load_scenario

    setup = build(load_scenario("feasible-case1", {"sim.t_final": T}))
    arm = setup.arm

    def make_loops(count, seed):
        rng = np.random.default_rng(seed)
        loops, t_build = [], []
        for i, m in enumerate(rng.uniform(0.05, 0.3, count)):
            params = dataclasses.replace(arm.params, payload_mass=float(m))
            tic = time.perf_counter()
            a = flexarm.FlexibleArm(params)
            t_build.append(time.perf_counter() - tic)
            c = setup.controllers[("composite", "error")[i % 2]].replace(arm=a)
            loops.append(flexarm.ClosedLoop(a, c, setup.reference, dt=0.001))
        return loops, t_build

    # 2. one flexarm run, warm
    one = flexarm.ClosedLoop(arm, setup.controllers["composite"], setup.reference, dt=0.001)
    tic = time.perf_counter()
    res = one.run(T)
    t_first = time.perf_counter() - tic
    warm = []
    for _ in range(5):
        tic = time.perf_counter()
        res = one.run(T)
        warm.append(time.perf_counter() - tic)
    t_one = statistics.median(warm)

    # 1. the baseline
    model = ref.NumpyArm(arm.data)
    C = ref.output_matrix(arm.data, ref.ALPHA)
    assert np.allclose(C, setup.controllers["composite"].data.C, rtol=1e-14, atol=0)
    tic = time.perf_counter()
    Y = run_scipy_case1(model, C, T)
    t_base = time.perf_counter() - tic
    dy = np.abs(Y - res.y).max()

    # 3. batches
    _, _ = make_loops(2, 0)
    rates = {}
    for workers in (1, 2):
        times = []
        for r in range(args.repeats):
            loops, t_build = make_loops(n_loops, args.seed + r)
            tic = time.perf_counter()
            out = flexarm.simulate_batch(loops, T, workers=workers, keep="summary")
            times.append(time.perf_counter() - tic)
            bad = [s.message for s in out if s.status != "ok"]
            if bad:
                print(f"  {len(bad)} runs diverged: {bad[0]}")
        rates[workers] = n_loops / statistics.median(times)
    build_med = statistics.median(t_build)

    print(f"feasible-case1, T = {T:g} s, Ts = dt = 1 ms, paper arm 2 x 2 modes")
    print(f"  baseline numpy + solve_ivp RK45, one run        {t_base:10.3f} s")
    print(f"  flexarm one run (first call, incl. JIT/cache)   {t_first:10.4f} s")
    print(f"  flexarm one run (warm, median of 5)             {t_one * 1e3:10.2f} ms")
    print(f"    max |y_numpy - y_flexarm| = {dy:.2e} rad (RK45 tolerances vs RK4 at 1 ms)")
    print(f"  single-run speed ratio baseline / flexarm       {t_base / t_one:10.0f} x")
    print(f"  batch of {n_loops} loops (payload U[0.05, 0.3] kg, composite + error):")
    for w, r in rates.items():
        print(f"    workers={w}: {r:8.1f} runs/s  = {r * t_base:8.0f} x the baseline's throughput")
    print(f"  speed-up 1 -> 2 workers                         {rates[2] / rates[1]:10.2f} x")
    print(
        f"  arm build (FlexibleArm(params), median)         {build_med * 1e3:10.2f} ms "
        f"= {100 * build_med / t_one:.1f} % of one run"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
