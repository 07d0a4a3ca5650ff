"""Train a policy (stable-baselines3 SAC or PPO) on flexarm's tracking task and compare it with the
paper's controllers on the same episode.

Optional dependencies, not installed by any flexarm extra::

    pip install torch==2.13.0 stable-baselines3    # (a CPU build of torch is enough)
    python examples/train_tracking.py --timesteps 100000

The episode is spec §4's feasible case 2: the paper's arm (2 x 2 modes, ζ = 0.02), the
reference y_r = −0.1 cos 2πt on both joints, θ(0) = y_r(0) at rest, the disturbance
f_d = 0.5 + 0.5 sin t N·m on both joints, 5 s.  The agent acts every 10 ms with
|u_i| <= 7 N·m (the observer controller peaks at 6.3 N·m); the paper's controllers
(``flexarm.run_scenario("feasible-case2")``: backstepping with and without the
disturbance observer) run at their own Ts = 1 ms.  Metrics over t in [2, 5] s: RMS of the
joint-angle error θ − y_r, the largest elastic tip deflection and the largest torque.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ENV_KW = dict(
    task="tracking",
    reference={"amplitude": 0.1, "frequency": 1.0},
    disturbance="paper",
    torque_limit=7.0,
    sample_period=0.01,
    t_final=5.0,
    # end the episode when a joint is 1 rad off (10x the reference amplitude): charged 10 per
    # step left, so ending early never pays; without it the agent spends its first episodes
    # learning from arms that spin under the disturbance
    error_limit=1.0,
)
WINDOW = (2.0, 5.0)


def metrics(time_s, q, yr, u, arm) -> dict:
    """RMS joint error (rad), max tip deflection (m), max |u| (N m) over WINDOW."""
    w = (time_s >= WINDOW[0] - 1e-9) & (time_s <= WINDOW[1] + 1e-9)
    if not w.any():  # an episode that ended before the window: all of it
        w[:] = True
    n = arm.n
    e = q[w, :n] - yr[w]
    tips = []
    for i, md in enumerate(arm.modes):
        tips.append(q[w][:, arm.delta_slice(i)] @ md.tip_value)
    return {
        "rms_e_theta": np.sqrt(np.mean(e**2, axis=0)).round(5).tolist(),
        "max_abs_e_theta": np.abs(e).max(axis=0).round(5).tolist(),
        "max_tip_deflection_m": float(np.abs(np.array(tips)).max().round(5)),
        "max_abs_u": np.abs(u[w]).max(axis=0).round(3).tolist(),
    }


def rollout(env, policy):
    """One deterministic episode (seed 0); returns metrics and the return."""
    obs, info = env.reset(seed=0)
    ts, qs, yrs, us, ret = [0.0], [info["q"]], [], [], 0.0
    ep = env.unwrapped.episode
    done = False
    while not done:
        a = policy(obs)
        obs, r, term, trunc, info = env.step(a)
        us.append(np.clip(a, -1, 1) * env.unwrapped.task.torque_limit)
        ts.append(info["time"])
        qs.append(info["q"])
        ret += r
        done = term or trunc
    us.append(us[-1])
    ts = np.array(ts)
    yrs = np.array([ep.reference(t)[0] for t in ts])
    m = metrics(ts, np.array(qs), yrs, np.array(us), ep.arm)
    m["return"] = round(ret, 3)
    m["status"] = info["status"] + (f" at t={info['time']:.2f} s" if term else "")
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    ap.add_argument("--timesteps", type=int, default=100_000)
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per env")
    ap.add_argument(
        "--log-std-init",
        type=float,
        default=-1.5,
        help="initial log std of the Gaussian policy (SB3's default 0 explores with |a| ~ 1)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/gym_train_tracking.json")
    args = ap.parse_args(argv)

    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import flexarm
    import flexarm.gym

    torch.set_num_threads(1)
    env_id = "flexarm/FlexibleArmTracking-v0"
    if args.algo == "ppo":
        venv = make_vec_env(env_id, n_envs=args.n_envs, seed=args.seed, env_kwargs=ENV_KW)
        # returns span orders of magnitude (a spinning joint costs e² ~ 100 rad² a step):
        # PPO learns on rewards scaled by the running std of the discounted return
        venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=0.98)
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=args.n_steps,
            batch_size=256,
            gamma=0.98,
            seed=args.seed,
            policy_kwargs={"log_std_init": args.log_std_init},
            verbose=0,
        )
    else:
        venv = make_vec_env(env_id, n_envs=1, seed=args.seed, env_kwargs=ENV_KW)
        model = SAC(
            "MlpPolicy",
            venv,
            gamma=0.98,
            learning_starts=1000,
            seed=args.seed,
            policy_kwargs={"net_arch": [128, 128]},
            verbose=0,
        )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - t0

    env = gym.make(env_id, **ENV_KW)
    rows = {
        f"{args.algo.upper()} ({args.timesteps} steps, {train_s:.0f} s)": rollout(
            env, lambda o: model.predict(o, deterministic=True)[0]
        ),
        "zero torque": rollout(env, lambda o: np.zeros(2, dtype=np.float32)),
    }
    res = flexarm.run_scenario("feasible-case2", t_final=5.0)
    for name, r in res.items():
        m = metrics(r.time, r.q, r.y_ref, r.u, env.unwrapped.episode.arm)
        m["status"] = r.status
        rows[f"paper: {name} (Ts = 1 ms)"] = m

    print(f"feasible-case2 episode, metrics over t in {WINDOW} s")
    print(
        f"{'':34s} {'RMS θ−y_r (rad)':>18s} {'max tip defl (m)':>17s} {'max |u| (N m)':>15s} {'return':>9s}"
    )
    for name, m in rows.items():
        e = "/".join(f"{x:.4f}" for x in m["rms_e_theta"])
        u = "/".join(f"{x:.2f}" for x in m["max_abs_u"])
        ret = f"{m['return']:9.2f}" if "return" in m else f"{'':9s}"
        print(f"{name:34s} {e:>18s} {m['max_tip_deflection_m']:17.4f} {u:>15s} {ret} {m['status']}")
    out = Path(args.out)
    from flexarm._io import write_text

    write_text(out, json.dumps({"args": vars(args), "env": ENV_KW, "results": rows}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
