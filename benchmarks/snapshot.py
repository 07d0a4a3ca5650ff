"""A snapshot of flexarm's outputs, to check that a change to the core is bitwise neutral.

Run ``python benchmarks/snapshot.py write OUT.pkl [--t-final 2]`` on two checkouts (for
example with ``PYTHONPATH=<checkout>/src``), then ``python benchmarks/snapshot.py compare
A.pkl B.pkl``: it lists every signal that differs, with its largest difference, and exits
1 if any does.

What it records: every built-in scenario (each run's signals, ``--t-final`` seconds) and
its linear analysis at three θ2 points; a feasible-case1 scenario with actuator, sensor,
friction and disturbance effects, alone and as a batch of ten seeds; a lockstep batch of
twelve feasible-case1 loops (payload 0.05 to 0.3 kg); 200 steps of the Gym environment and
of the native vector environment (8 sub-environments; needs the ``gym`` extra); the replay
metrics of six shipped rig runs.
"""

from __future__ import annotations

import argparse
import pickle
import sys

import numpy as np

EFFECTS = {
    "actuator.torque_limit": 1.5,
    "actuator.noise_std": 0.05,
    "actuator.delay": 0.002,
    "sensor.angle_noise_std": 1e-4,
    "friction.coulomb": 0.05,
    "torque_disturbance.noise_std": 0.02,
    "seed": 3,
}


def _arrays(r) -> dict:
    d = {}
    for k, v in vars(r).items():
        if isinstance(v, np.ndarray):
            d[k] = v.copy()
        elif k == "diagnostics":
            d.update({f"diag.{kk}": np.asarray(vv).copy() for kk, vv in v.items()})
        elif k in ("status", "t_fail", "message", "fail_component"):
            d[k] = str(v)
    return d


def write(path: str, tf: float) -> int:
    from flexarm.experiments.analysis import analyze_setup
    from flexarm.experiments.runner import build, closed_loop, run_setup
    from flexarm.experiments.scenario import builtin_names, load_scenario
    from flexarm.sim.batch import simulate_batch

    out: dict = {}
    for name in builtin_names():
        setup = build(load_scenario(name, {"sim.t_final": tf}))
        for run, r in run_setup(setup).items():
            out[f"scenario/{name}/{run}"] = _arrays(r)
        out[f"analysis/{name}"] = repr(analyze_setup(setup, np.linspace(-np.pi, np.pi, 3)))
    eff = dict(EFFECTS, **{"sim.t_final": tf})
    for run, r in run_setup(build(load_scenario("feasible-case1", eff))).items():
        out[f"effects/{run}"] = _arrays(r)
    loops = []
    for i in range(10):
        s = build(load_scenario("feasible-case1", dict(eff, seed=i)))
        loops.extend(closed_loop(s, run) for run in s.controllers)
    for i, r in enumerate(simulate_batch(loops, tf, workers=1)):
        out[f"effects-batch/{i}"] = _arrays(r)
    loops = []
    for m in np.linspace(0.05, 0.3, 12):
        s = build(
            load_scenario("feasible-case1", {"sim.t_final": tf, "arm.payload_mass": float(m)})
        )
        loops.extend(closed_loop(s, run) for run in s.controllers)
    for i, r in enumerate(simulate_batch(loops, tf, workers=1)):
        out[f"lockstep/{i}"] = _arrays(r)
    try:
        from flexarm.gym import FlexibleArmEnv, FlexibleArmVectorEnv
    except ImportError:
        print("gym extra not installed: no Gym episodes in the snapshot", file=sys.stderr)
    else:
        rng = np.random.default_rng(0)
        env = FlexibleArmEnv()
        obs, _ = env.reset(seed=1)
        rows = [obs]
        for _ in range(200):
            obs, rew, term, trunc, _info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            rows.append(np.r_[obs, rew])
            if term or trunc:
                break
        out["gym/single"] = np.concatenate(rows)
        venv = FlexibleArmVectorEnv(num_envs=8)
        obs, _ = venv.reset(seed=2)
        rows = [obs.ravel()]
        for _ in range(200):
            obs, rew, *_ = venv.step(rng.uniform(-1, 1, venv.action_space.shape))
            rows.append(np.r_[obs.ravel(), rew])
        out["gym/vector"] = np.concatenate(rows)
    from flexarm.rig.data import list_runs, load_run
    from flexarm.rig.params import default_params
    from flexarm.rig.replay import compare, simulate_run

    for p in list_runs()[:6]:
        run = load_run(p)
        out[f"rig/{p.name}"] = repr(compare(run, simulate_run(run, default_params(run.n_stages))))
    with open(path, "wb") as f:
        pickle.dump(out, f)
    print(f"{len(out)} entries written to {path}")
    return 0


def _diff(x, y) -> str | None:
    if isinstance(x, np.ndarray):
        if x.shape != y.shape:
            return f"shape {x.shape} vs {y.shape}"
        if np.array_equal(x, y, equal_nan=True):
            return None
        return f"max |difference| {np.nanmax(np.abs(x - y)):.3g}"
    return None if x == y else f"{str(x)[:80]!r} vs {str(y)[:80]!r}"


def compare_files(a_path: str, b_path: str) -> int:
    with open(a_path, "rb") as f:
        a = pickle.load(f)
    with open(b_path, "rb") as f:
        b = pickle.load(f)
    bad = [f"only in one: {k}" for k in sorted(set(a) ^ set(b))]
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        if isinstance(x, dict):
            for kk in sorted(set(x) | set(y)):
                if kk not in x or kk not in y:
                    bad.append(f"{k}: {kk} only in one")
                elif (d := _diff(x[kk], y[kk])) is not None:
                    bad.append(f"{k}: {kk}: {d}")
        elif (d := _diff(x, y)) is not None:
            bad.append(f"{k}: {d}")
    for line in bad:
        print(line)
    print(f"{len(a)} entries compared, {len(bad)} differences")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("out")
    w.add_argument("--t-final", type=float, default=2.0)
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args()
    if args.cmd == "write":
        return write(args.out, args.t_final)
    return compare_files(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
