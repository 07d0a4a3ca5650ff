"""Wall time of the 10-s feasible-case2 closed loop: flexarm versus plain numpy + scipy.

Run ``python benchmarks/bench_closed_loop.py`` (``--quick``: 1-s horizon for both).

Configuration (docs/reproduction.md, "feasible" case 2): paper arm, 2 x 2 modes, ζ = 0.02; backstepping
with disturbance observer (eqs. 39–42), B = M11(q)⁻¹, Ts = 1 ms, k1 = k2 = diag(2, 2),
k_d2 = diag(5, 5), α = [0.9, 0.81], printed u_in gains (sampled), y_r = −0.1 cos 2πt,
f_d = 0.5 + 0.5 sin t on both joints, T = 10 s.

* flexarm: ``flexarm.sim.simulate`` (compiled loop, RK4 at dt = Ts = 1 ms).  The arm
  and controller construction, the first call (numba compilation, or loading numba's
  on-disk cache when it is valid) and the warm median of ``--repeats`` (>= 3) calls are
  reported separately.  ``--cold-cache`` points numba at an empty cache directory
  before flexarm is imported, so that the first call includes the full compilation.
  The warm runs are made half before and half after the baseline (``--repeats``
  each side) so that a change of machine load affects both.
* baseline: ``benchmarks/reference_numpy.py`` (numpy model + controller, one
  ``solve_ivp`` per sample interval, RK45 with scipy's default tolerances, or
  ``--method DOP853`` with rtol 1e-8, atol 1e-10).  Run once if it takes > 5 s, else
  the median of 3.

The speed ratio is baseline / flexarm-warm (wall time, ``time.perf_counter``; the
process CPU time, ``time.process_time``, is shown beside it because on a shared machine
the wall time of the short flexarm runs is sensitive to other load); the product's
target is >= 100x.
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import statistics
import sys
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="feasible-case2 closed loop: flexarm vs numpy/scipy")
    ap.add_argument("--quick", action="store_true", help="1-s horizon for both (default 10 s)")
    ap.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="warm flexarm runs before, and again after, the baseline (>= 3; median of all)",
    )
    ap.add_argument(
        "--method",
        choices=("RK45", "DOP853"),
        default="RK45",
        help="solve_ivp method of the baseline (default RK45, default tolerances)",
    )
    ap.add_argument(
        "--cold-cache",
        action="store_true",
        help="use an empty numba cache directory (first call = full compile)",
    )
    args = ap.parse_args(argv)
    if args.cold_cache:
        cache_dir = tempfile.mkdtemp(prefix="flexarm-bench-numba-")
        atexit.register(shutil.rmtree, cache_dir, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = cache_dir
    repeats = max(3, args.repeats)
    t_final = 1.0 if args.quick else 10.0

    import numpy as np
    import reference_numpy as ref

    def timed(fn, *a):
        """(result, wall seconds, CPU seconds of this process)."""
        w0, c0 = time.perf_counter(), time.process_time()
        r = fn(*a)
        return r, time.perf_counter() - w0, time.process_time() - c0

    (arm, ctrl, refc, dist), t_setup, c_setup = timed(ref.flexarm_setup)
    res, t_first, c_first = timed(ref.run_flexarm, arm, ctrl, refc, dist, t_final)

    def warm_runs(count):
        walls, cpus = [], []
        for _ in range(count):
            r, w, c = timed(ref.run_flexarm, arm, ctrl, refc, dist, t_final)
            walls.append(w)
            cpus.append(c)
        return r, walls, cpus

    # warm flexarm runs before and after the baseline, so that a change of machine load
    # during the (long) baseline run affects both sides
    res, warm, warm_cpu = warm_runs(repeats)
    if res.status != "ok":
        print(f"flexarm run did not finish: {res.message}")
        return 1

    model = ref.NumpyArm(arm.data)
    C = ref.output_matrix(arm.data, ref.ALPHA)
    base, base_cpu = [], []
    while True:
        (_, Y, _, _, nfev), w, c = timed(ref.run_scipy_closed_loop, model, C, t_final, args.method)
        base.append(w)
        base_cpu.append(c)
        if base[0] > 5.0 or len(base) >= 3:
            break
    res2, warm2, warm2_cpu = warm_runs(repeats)
    assert np.array_equal(res2.y, res.y), "flexarm runs are not reproducible"
    warm += warm2
    warm_cpu += warm2_cpu
    med = statistics.median
    t_fx, c_fx, t_np, c_np = med(warm), med(warm_cpu), med(base), med(base_cpu)

    dy = np.abs(Y - res.y).max(axis=0)
    ratio = t_np / t_fx
    K = round(t_final / ref.TS)
    print(
        f"feasible-case2, T = {t_final:g} s, Ts = 1 ms ({K} samples), "
        f"numba cache: {'cold (fresh dir)' if args.cold_cache else 'default'}"
    )
    print(f"  {'':52}{'wall (s)':>10}{'CPU (s)':>10}")
    rows = [
        ("flexarm: FlexibleArm + controller construction", t_setup, c_setup, ""),
        ("flexarm: simulate, first call (JIT or cache load)", t_first, c_first, ""),
        (
            f"flexarm: simulate, warm (median of {len(warm)})",
            t_fx,
            c_fx,
            f"   wall: [{', '.join(f'{w:.3f}' for w in warm)}]",
        ),
        (
            f"numpy + solve_ivp({args.method}) per sample ({len(base)} run"
            f"{'s' if len(base) > 1 else ''})",
            t_np,
            c_np,
            f"   {nfev} RHS evals, {nfev / K:.1f}/sample",
        ),
    ]
    for label, w, c, extra in rows:
        print(f"  {label:<52}{w:10.3f}{c:10.3f}{extra}")
    print(
        f"  speed ratio baseline / flexarm (warm): wall {ratio:.1f}x, CPU {c_np / c_fx:.1f}x  -> "
        f"100x target {'REACHED' if ratio >= 100 else 'NOT reached'} (wall)"
    )
    print(
        f"  (wall ratio over the individual warm runs: {t_np / max(warm):.1f}x .. "
        f"{t_np / min(warm):.1f}x)"
    )
    print(f"  max |y_baseline - y_flexarm| = [{dy[0]:.2e}, {dy[1]:.2e}] rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
