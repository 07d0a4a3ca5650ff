"""Per-call cost of each compiled control law and of one closed-loop sample.

Run ``python benchmarks/bench_law.py [--calls 20000] [--repeats 5] [--runs 3]``.

* Law updates (µs per call): ``law_update`` of composite learning, error learning
  (feasible-case1), the disturbance observer and plain backstepping (feasible-case2), a
  joint PD and an LQR law (paper arm, 2 x 2 modes), each called ``--calls`` times inside
  a compiled loop at a fixed mid-run state (the state after 0.5 s of the feasible-case1
  composite run), so that neither Python nor numba dispatch is in the figure.
* Plant: one right-hand-side evaluation (q̈ under a held torque and the disturbance), the
  unit the RK4 step costs four of: the loop's own ``_loop._stage_fast`` on buffers made
  once (where the checkout has it), and ``_loop._rhs``, the allocating helper of the
  Python paths.
* Closed loop: the 10-s feasible-case1 runs of both controllers through
  ``flexarm.sim.simulate`` (10 000 samples at Ts = dt = 1 ms, one RK4 step per sample):
  wall time of the whole call, µs per sample, and runs per second.

Wall-clock medians, and the minimum of the thread's CPU time (``time.thread_time``: on a
shared machine it leaves out the time the process waits for a core, so it is the steadier
figure), of ``--repeats`` (law and plant) or ``--runs`` (closed loop) measurements; the
law loop perturbs θ1 by < 1e-8 rad each call so that nothing is hoisted out of it; warm-up
calls first so that numba compilation is left out (on a shared machine, compare
figures from the same run).
"""

from __future__ import annotations

import argparse
import statistics
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="per-call cost of the compiled laws")
    ap.add_argument("--calls", type=int, default=20000, help="law calls per measurement")
    ap.add_argument("--repeats", type=int, default=5, help="measurements per law (median)")
    ap.add_argument("--runs", type=int, default=3, help="10-s closed-loop runs (median)")
    args = ap.parse_args(argv)
    calls = max(1, args.calls)
    repeats = max(1, args.repeats)

    import numpy as np
    from numba import njit

    import flexarm
    from flexarm.control import JointPD, lqr_control
    from flexarm.control._registry import law_update
    from flexarm.experiments.runner import build
    from flexarm.experiments.scenario import load_scenario
    from flexarm.model import _kernels as kn
    from flexarm.sim import _loop, simulate

    @njit(nogil=True)
    def law_loop(cd, ad, q, qd, yr, ydr, yddr, s, count):
        acc = 0.0
        q0 = q[0]
        for i in range(count):
            q[0] = q0 + 1e-9 * (i % 7)  # not loop-invariant: nothing is hoisted out
            u, u_ex, u_in, s_new, diag, status = law_update(cd, ad, q, qd, yr, ydr, yddr, s)
            acc += u[0] + u_ex[0] + u_in[0] + diag[0] + status
            if s_new.shape[0] > 0:
                acc += s_new[0]
        q[0] = q0
        return acc

    @njit(nogil=True)
    def rhs_loop(ad, dd, x, u, kdel, count):
        acc = 0.0
        for _ in range(count):
            k, ok = _loop._rhs(ad, dd, x, 0.0, u, kdel, kdel, False)
            acc += k[-1] + ok
        return acc

    stage = getattr(_loop, "_stage_fast", None)  # the loop's plant step (newer checkouts)
    if stage is not None:
        import inspect

        tupled = len(inspect.signature(stage.py_func).parameters) == 14
        from flexarm._nbutil import raw  # the loop passes views without a reference count

        @njit(nogil=True)
        def stage_loop(ad, dd, x, u, kdel, count):
            N = ad.N
            ws_own = np.zeros(kn.fd_workspace_size(N, ad.ang.shape[0]))
            M, A, P, G, F, Fp, W, R = kn.fd_split(raw(ws_own), N, ad.ang.shape[0])
            ang, lp_r, lp_c, K, D = raw(ad.ang), raw(ad.lp_r), raw(ad.lp_c), raw(ad.K), raw(ad.D)
            mask, kd0 = raw(dd.mask), raw(kdel)
            off, amp, om, ph = dd.offset, dd.amplitude, dd.omega, dd.phase
            own = np.empty((4, N))
            own[0] = x[:N]
            own[1] = x[N:]
            bufs = raw(own)
            xq, xd, kq, kd = bufs[0], bufs[1], bufs[2], bufs[3]
            tau_own = np.empty(ad.n)
            tau, ur = raw(tau_own), raw(u)
            acc = 0.0
            for _ in range(count):
                if tupled:  # the arrays grouped in tuples (this checkout)
                    ok = stage((ang, lp_r, lp_c, K, D), (M, A, P, G, F, Fp, W, R),
                               (off, amp, om, ph), mask, tau, kd0, kd0, False, 0.0, ur, xq, xd,
                               kq, kd)  # fmt: skip
                else:  # one argument per array (earlier checkouts)
                    ok = stage(ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, off, amp, om, ph,
                               mask, tau, kd0, kd0, False, 0.0, ur, xq, xd, kq, kd)  # fmt: skip
                acc += kd[N - 1] + ok
            return acc + ws_own[0] + own[0, 0] + tau_own[0]

    def per_call(fn, *a):
        fn(*a, 10)  # compile / warm up
        ts, cs = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.thread_time()
            fn(*a, calls)
            cs.append((time.thread_time() - c0) / calls * 1e6)
            ts.append((time.perf_counter() - t0) / calls * 1e6)
        return statistics.median(ts), min(cs)

    cfg1 = load_scenario("feasible-case1")
    s1 = build(cfg1)
    cfg2 = load_scenario("feasible-case2")
    s2 = build(cfg2)
    arm = s1.arm
    dt = cfg1["sim"]["dt"]
    # a mid-run state: the composite run after 0.5 s
    r = simulate(
        arm,
        s1.controllers["composite"],
        s1.reference,
        t_final=0.5,
        dt=dt,
        disturbance=s1.disturbance,
    )
    x = np.concatenate([r.q[-1], r.qdot[-1]])
    N = arm.N
    q, qd = x[:N].copy(), x[N:].copy()
    t = 0.5
    yr, ydr, yddr = (np.asarray(a, dtype=float) for a in s1.reference(t))

    pd = JointPD(arm, sample_period=0.001, kp=[20.0, 10.0], kd=[3.0, 2.0])
    lqr = lqr_control(arm, 0.001, Q=np.ones(2 * N), R=np.ones(arm.n))
    laws = [
        ("composite (feasible-case1)", s1.controllers["composite"]),
        ("error (feasible-case1)", s1.controllers["error"]),
        ("observer (feasible-case2)", s2.controllers["observer"]),
        ("no_observer (feasible-case2)", s2.controllers["no_observer"]),
        ("joint PD", pd),
        ("LQR", lqr),
    ]
    print(f"flexarm {flexarm.__version__}, arm N = {N}, n = {arm.n}")
    print(f"  {'law update':<34}{'µs/call':>10}{'CPU min':>9}")
    for label, c in laws:
        s = np.asarray(c.init_state(0.0, q, qd, None), dtype=float)
        us, lo = per_call(law_loop, c.data, arm.data, q, qd, yr, ydr, yddr, s)
        print(f"  {label:<34}{us:10.2f}{lo:9.2f}")
    from flexarm.sim.disturbance import SinusoidalDisturbance

    dd = (s1.disturbance or SinusoidalDisturbance.none()).data(arm.n)
    kdel = np.zeros((arm.n, N - arm.n))
    if stage is not None:
        us, lo = per_call(stage_loop, arm.data, dd, x, np.zeros(arm.n), kdel)
        print(f"  {'plant RHS _loop._stage_fast (1 of 4)':<34}{us:10.2f}{lo:9.2f}")
    us, lo = per_call(rhs_loop, arm.data, dd, x, np.zeros(arm.n), kdel)
    print(f"  {'plant RHS _loop._rhs (Python paths)':<34}{us:10.2f}{lo:9.2f}")

    T = cfg1["sim"]["t_final"]
    print(f"\n  feasible-case1, T = {T:g} s, dt = {dt:g} s")
    hdr = f"{'wall (s)':>10}{'µs/sample':>11}{'runs/s':>8}{'CPU min (s)':>13}{'runs/s':>8}"
    print(f"  {'closed loop (simulate)':<34}{hdr}")
    for nm, c in s1.controllers.items():
        K = round(T / c.sample_period)

        def run(c=c):
            return simulate(arm, c, s1.reference, t_final=T, dt=dt, disturbance=s1.disturbance)

        run()
        ts, cs = [], []
        for _ in range(max(1, args.runs)):
            t0, c0 = time.perf_counter(), time.thread_time()
            res = run()
            cs.append(time.thread_time() - c0)
            ts.append(time.perf_counter() - t0)
        w, c = statistics.median(ts), min(cs)
        label = f"{nm} ({res.status})"
        print(f"  {label:<34}{w:10.4f}{w / K * 1e6:11.2f}{1 / w:8.1f}{c:13.4f}{1 / c:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
