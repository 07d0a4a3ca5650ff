"""Env-steps per second of flexarm's Gymnasium environments, in one run.

Run ``python benchmarks/bench_gym.py`` (needs the ``gym`` extra).  For each control period
(default 10 ms, the environments' default, and 1 ms) it measures, on the tracking task
(``flexarm/FlexibleArmTracking-v0``, paper arm with 2 x 2 modes, RK4 sub-steps of 1 ms):

* the single environment, ``gymnasium.make`` (with its default wrappers), one step at a time;
* ``gymnasium.vector.SyncVectorEnv`` over ``--num-envs`` copies (``make_vec(...,
  vectorization_mode="sync")``);
* the native vector environment with ``--num-envs`` sub-environments
  (``vectorization_mode="vector_entry_point"``; ``--workers`` threads, default 1).

Actions are drawn beforehand (uniform in [-1, 1]); episodes end by truncation and are reset
(autoreset for the vector environments), which the timing includes.  Each figure is the
median of ``--repeats`` timed runs after a warm-up (numba compilation left out); the wall
time (``time.perf_counter``) and the process CPU time (``time.process_time``, less
sensitive to other load on a shared machine) are both reported.  Target: native >= 10x
SyncVectorEnv.  The last line, the plant's RK4 sub-steps alone for the same number of arms
in one compiled loop (no observation, reward or Python), is the floor of any implementation
with the simulator's numerics: native / Sync cannot exceed (Sync's cost) / (that floor).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _time(fn, repeats):
    fn(warm=True)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        n = fn(warm=False)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return n / statistics.median(wall), n / statistics.median(cpu)


def single(env_id, kw, steps):
    import gymnasium as gym

    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, env.action_space.shape[0]))
    acts = acts.astype(np.float32)

    def run(warm):
        m = 20 if warm else steps
        for k in range(m):
            _, _, term, trunc, _ = env.step(acts[k])
            if term or trunc:
                env.reset()
        return m

    return run


def vector(env_id, kw, steps, num_envs, mode, workers):
    import gymnasium as gym

    extra = {"workers": workers} if mode == "vector_entry_point" else {}
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kw, **extra)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, *env.action_space.shape))
    acts = acts.astype(np.float32)

    def run(warm):
        m = 3 if warm else steps
        for k in range(m):
            env.step(acts[k])
        return m * num_envs

    return run


def plant_only(env_id, kw, steps, num_envs):
    """The floor: only the plant's RK4 sub-steps (``advance_plant``), 64 arms in one loop."""
    from numba import njit

    from flexarm.gym import FlexibleArmEnv
    from flexarm.sim import _loop

    @njit(nogil=True)
    def loop(ad, dd, X, Ts, nsub, U, max_state):
        for i in range(X.shape[0]):
            xn, _st, _c, _s, _x = _loop.advance_plant(
                ad, dd, X[i], 0.0, Ts / nsub, nsub, U[i], max_state
            )
            X[i] = xn

    env = FlexibleArmEnv(task="tracking", **kw)
    env.reset(seed=0)
    t = env.task
    X = np.tile(env.state, (num_envs, 1))
    U = np.random.default_rng(0).uniform(-1, 1, (num_envs, t.n)) * t.torque_limit

    def run(warm):
        m = 3 if warm else steps
        for _ in range(m):
            X[:] = env.state
            loop(env.arm.data, env.episode.dd, X, t.sample_period, t.nsub, U, t.max_state)
        return m * num_envs

    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="env-steps/s: single, SyncVectorEnv, native vector")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=100, help="vector steps per timed run")
    ap.add_argument("--single-steps", type=int, default=2000, help="steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1, help="threads of the native vector env")
    ap.add_argument("--control-periods", type=float, nargs="+", default=[0.01, 0.001])
    args = ap.parse_args(argv)

    import os

    import flexarm.gym  # noqa: F401  (registers the environments)

    env_id = "flexarm/FlexibleArmTracking-v0"
    print(
        f"{env_id}, paper arm 2x2 modes, {args.num_envs} sub-environments, CPUs: {os.cpu_count()}"
    )
    ok = True
    for Ts in args.control_periods:
        kw = {"sample_period": Ts, "t_final": 500 * Ts}
        rs, rs_cpu = _time(single(env_id, kw, args.single_steps), args.repeats)
        rv, rv_cpu = _time(vector(env_id, kw, args.steps, args.num_envs, "sync", 1), args.repeats)
        rn, rn_cpu = _time(
            vector(env_id, kw, args.steps, args.num_envs, "vector_entry_point", args.workers),
            args.repeats,
        )
        rp, rp_cpu = _time(plant_only(env_id, kw, args.steps, args.num_envs), args.repeats)
        print(
            f"\ncontrol period {Ts * 1e3:g} ms ({round(Ts / 1e-3)} RK4 steps of 1 ms per env step)"
        )
        print(f"  {'':34s} {'env-steps/s (wall)':>19s} {'(CPU)':>12s}")
        print(f"  {'single env (gymnasium.make)':34s} {rs:19,.0f} {rs_cpu:12,.0f}")
        print(f"  {'SyncVectorEnv x ' + str(args.num_envs):34s} {rv:19,.0f} {rv_cpu:12,.0f}")
        label = f"native vector env x {args.num_envs}, {args.workers} thread(s)"
        print(f"  {label:34s} {rn:19,.0f} {rn_cpu:12,.0f}")
        label = f"plant alone ({args.num_envs} advance_plant calls)"
        print(f"  {label:34s} {rp:19,.0f} {rp_cpu:12,.0f}")
        ratio = rn / rv
        print(
            f"  native / Sync: {ratio:.1f}x wall, {rn_cpu / rv_cpu:.1f}x CPU (target >= 10x: "
            f"{'met' if ratio >= 10 else 'NOT met'})"
        )
        ok = ok and ratio >= 10
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
