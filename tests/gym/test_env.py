"""flexarm.gym single environment: API, seeding, options, reward, divergence, bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import flexarm  # noqa: E402
import flexarm.gym as fg  # noqa: E402
from flexarm.errors import DimensionError, ParameterError  # noqa: E402
from flexarm.sim import SinusoidalDisturbance  # noqa: E402

FAST = dict(t_final=0.2)  # 20 steps of 10 ms


def rollout(env, actions, seed, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def same(a, b):
    """Bitwise equality of nested rollouts."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            same(a[k], b[k])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b)
    else:
        assert a == b and type(a) is type(b)


@pytest.mark.parametrize("env_id", fg.ENV_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes(env_id, render_mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode=render_mode)
    check_env(env.unwrapped)  # any warning fails the test (filterwarnings = error)
    assert env.unwrapped.spec.id == env_id


def test_import_flexarm_does_not_import_gymnasium():
    code = "import sys, flexarm, flexarm.sim, flexarm.experiments.runner; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_spaces_and_observation_layout():
    env = fg.FlexibleArmEnv(task="tracking")
    n, N = 2, 6
    assert env.action_space.shape == (n,) and env.action_space.dtype == np.float32
    assert env.observation_space.shape == (8 * n + 2 * (N - n),)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    # θ(0) = y_r(0) = -0.1 rad (the simulator's default initial state), at rest
    np.testing.assert_array_equal(info["q"], [-0.1, -0.1, 0, 0, 0, 0])
    np.testing.assert_allclose(obs[:2], np.sin(-0.1), rtol=1e-7)
    np.testing.assert_allclose(obs[2:4], np.cos(-0.1), rtol=1e-7)
    np.testing.assert_array_equal(obs[14:18], [0.0] * 4)  # tracking error and its rate
    np.testing.assert_allclose(obs[18:20], -0.1 / np.pi, rtol=1e-6)  # reference / π
    np.testing.assert_array_equal(obs[20:22], [0.0, 0.0])  # reference rate (cos at 0)
    np.testing.assert_array_equal(obs[22:24], [0.0, 0.0])  # previous action
    np.testing.assert_allclose(info["tip_positions"], env.arm.tip_positions(info["q"]), rtol=1e-15)


def test_same_seed_same_actions_same_episode_bitwise():
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.5, 1.5, (20, 2))
    kw = dict(
        FAST,
        randomize={"payload_mass": [0.05, 0.3], "flexural_rigidity": [8, 12]},
        initial_noise=0.05,
    )
    a = rollout(fg.FlexibleArmEnv(**kw), actions, seed=11)
    b = rollout(fg.FlexibleArmEnv(**kw), actions, seed=11)
    same(a, b)
    c = rollout(fg.FlexibleArmEnv(**kw), actions, seed=12)
    assert not np.array_equal(a[-1][0], c[-1][0])
    # the global NumPy generator plays no part
    np.random.seed(0)  # noqa: NPY002
    d = rollout(fg.FlexibleArmEnv(**kw), actions, seed=11)
    same(a, d)


def test_regulation_target_drawn_from_the_env_generator():
    env = fg.FlexibleArmEnv(task="regulation", target_range=0.5)
    targets = []
    for s in (1, 1, 2):
        obs, _ = env.reset(seed=s)
        targets.append(obs[18:20] * np.pi)  # the reference
    np.testing.assert_array_equal(targets[0], targets[1])
    assert not np.array_equal(targets[0], targets[2])
    assert np.all(np.abs(np.array(targets)) <= 0.5)
    obs, _ = env.reset(options={"target": [0.3, -0.2]})
    np.testing.assert_allclose(obs[18:20] * np.pi, [0.3, -0.2], rtol=1e-6)


def test_params_option_is_exact_and_changes_the_physics():
    env = fg.FlexibleArmEnv(task="tracking", **FAST)
    actions = np.tile([0.6, -0.4], (20, 1))
    base = rollout(env, actions, seed=0)
    assert env.params.payload_mass == 0.1
    heavy = rollout(env, actions, seed=0, options={"params": {"payload_mass": 0.2}})
    assert env.params.payload_mass == 0.2
    assert env.arm.params.payload_mass == 0.2
    assert not np.array_equal(base[-1][4]["q"], heavy[-1][4]["q"])
    # per-link field: a scalar sets every link, a list one per link
    env.reset(options={"params": {"flexural_rigidity": 9.0, "hub_inertia": [0.2, 0.05]}})
    assert [lk.flexural_rigidity for lk in env.params.links] == [9.0, 9.0]
    assert [lk.hub_inertia for lk in env.params.links] == [0.2, 0.05]
    # the next reset without options is back to the base arm
    env.reset()
    assert env.params == fg.FlexibleArmEnv(task="tracking").task.base_params
    # length keeps the link mass; mass replaces the linear density
    env.reset(options={"params": {"length": 0.4, "mass": [0.6, 0.5]}})
    l1, l2 = env.params.links
    assert (l1.length, l1.mass, l1.linear_density) == (0.4, 0.6, 0.6 / 0.4)
    assert (l2.length, l2.mass) == (0.4, 0.5)


def test_randomize_option_draws_uniformly_within_the_ranges():
    env = fg.FlexibleArmEnv(task="tracking")
    ranges = {"payload_mass": [0.05, 0.3], "flexural_rigidity": [8, 12]}
    env.reset(seed=3)
    pm, ei = [], []
    for _ in range(40):
        env.reset(options={"randomize": ranges})
        pm.append(env.params.payload_mass)
        ei += [lk.flexural_rigidity for lk in env.params.links]
    assert 0.05 <= min(pm) and max(pm) <= 0.3 and len(set(pm)) == 40
    assert 8 <= min(ei) and max(ei) <= 12 and len(set(ei)) == 80  # one draw per link
    # a uniform on [8, 12] over 80 draws: mean within 4.5 standard errors of 10
    assert abs(np.mean(ei) - 10) < 4.5 * (4 / np.sqrt(12)) / np.sqrt(80)
    # exact params win over ranges of the same name
    env.reset(options={"randomize": ranges, "params": {"payload_mass": 0.25}})
    assert env.params.payload_mass == 0.25
    # constructor ranges apply at every reset
    env2 = fg.FlexibleArmEnv(task="tracking", randomize={"gravity": [1.0, 2.0]})
    env2.reset(seed=0)
    g0 = env2.params.gravity
    env2.reset()
    assert 1 <= g0 <= 2 and 1 <= env2.params.gravity <= 2 and g0 != env2.params.gravity


def test_initial_state_option():
    env = fg.FlexibleArmEnv(task="regulation", target=0.0)
    x0 = np.array([0.2, -0.1, 0.001, 0, 0, 0, 0.5, 0, 0, 0, 0, 0])
    _, info = env.reset(options={"initial_state": x0})
    np.testing.assert_array_equal(info["q"], x0[:6])
    np.testing.assert_array_equal(info["qdot"], x0[6:])


class _Hold:
    """A Python controller for flexarm.simulate that replays the env's torques."""

    name = "hold"

    def __init__(self, Ts, torques):
        self.sample_period = Ts
        self.torques = torques

    def init_state(self, t0, q, qdot, ref):
        return 0

    def update(self, t, k, q, qdot, ref):
        return self.torques[min(k, len(self.torques) - 1)], k + 1, {}


def test_env_trajectory_is_flexarm_simulate_bitwise():
    """The env's ZOH + RK4 sub-steps are the simulator's, to the last bit."""
    dist = SinusoidalDisturbance.paper()
    env = fg.FlexibleArmEnv(task="tracking", t_final=0.3, torque_limit=[2.0, 1.0], disturbance=dist)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.3, 1.3, (30, 2))
    steps = rollout(env, actions, seed=0)
    torques = np.clip(actions, -1, 1) * [2.0, 1.0]
    res = flexarm.simulate(
        env.arm, _Hold(0.01, torques), env.episode.reference, t_final=0.3, disturbance=dist
    )
    assert res.status == "ok"
    q = np.array([s[4]["q"] for s in steps])
    qd = np.array([s[4]["qdot"] for s in steps])
    np.testing.assert_array_equal(q, res.q)
    np.testing.assert_array_equal(qd, res.qdot)
    np.testing.assert_array_equal(res.u[:-1], torques)


def test_reward_components_add_up_and_match_their_definitions():
    w = {"tracking": 2.0, "deflection": 50.0, "torque": 0.1, "smoothness": 0.3, "termination": 7.0}
    env = fg.FlexibleArmEnv(task="tracking", reward_weights=w, **FAST)
    env.reset(seed=0)
    arm = env.arm
    tip = np.concatenate([md.tip_value for md in arm.modes])
    rng = np.random.default_rng(2)
    a_prev = np.zeros(2)
    for _ in range(20):
        a = rng.uniform(-1.5, 1.5, 2)
        _obs, r, term, trunc, info = env.step(a)
        c = info["reward_components"]
        assert list(c) == list(fg.COMPONENTS)
        assert isinstance(r, float) and sum(c.values()) == r
        yr = env.episode.reference(info["time"])[0]
        e = info["q"][:2] - yr
        wtip = np.array([tip[:2] @ info["q"][2:4], tip[2:] @ info["q"][4:6]])
        ac = np.clip(a, -1, 1)
        np.testing.assert_allclose(c["tracking"], -2.0 * np.sum(e**2), rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(c["deflection"], -50.0 * np.sum(wtip**2), rtol=1e-12)
        np.testing.assert_allclose(c["torque"], -0.1 * np.sum(ac**2), rtol=1e-14)
        np.testing.assert_allclose(c["smoothness"], -0.3 * np.sum((ac - a_prev) ** 2), rtol=1e-14)
        assert c["termination"] == 0.0
        a_prev = ac
        if term or trunc:
            break
    assert trunc and not term and info["time"] == pytest.approx(0.2)


def test_divergence_terminates_with_a_finite_observation():
    env = fg.FlexibleArmEnv(task="regulation", target=0.0, torque_limit=50.0, max_state=2.0)
    obs, _ = env.reset(seed=0)
    for k in range(500):  # noqa: B007
        obs, r, term, trunc, info = env.step(np.array([1.0, -1.0]))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert np.isfinite(r)
        if term or trunc:
            break
    assert term and not trunc and k < 499
    assert info["status"] == "diverged"
    assert "max_state" in info["message"] and "t=" in info["message"]
    # charged 10 per step left: 500 steps in the episode, k + 1 done, this one included
    assert info["reward_components"]["termination"] == -10.0 * (500 - k)
    assert sum(info["reward_components"].values()) == r
    assert np.all(np.isfinite(info["q"])) and np.all(np.abs(info["q"]) <= 2.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    _, info = env.reset()
    assert info["status"] == "ok"


def test_render_rgb_array_draws_the_arm():
    env = fg.FlexibleArmEnv(task="regulation", target=1.0, render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (400, 400, 3) and f0.dtype == np.uint8
    for _ in range(30):
        env.step(np.array([1.0, 1.0]))
    f1 = env.render()
    assert f1.shape == f0.shape and np.any(f0 != f1)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(arm="nope"), "unknown arm preset 'nope'.*paper, deluca_siciliano"),
        (dict(torque_limit=0.0), "torque_limit must be positive"),
        (dict(torque_limit=-1.0), "torque_limit must be positive"),
        (dict(torque_limit=[1.0, 2.0, 3.0]), "torque_limit"),
        (dict(t_final=0.0), "t_final must be positive"),
        (dict(t_final=-1.0), "t_final must be positive"),
        (dict(t_final=0.015), "integer multiple of sample_period"),
        (dict(sample_period=0.0), "sample_period must be positive"),
        (dict(sample_period=0.01, dt=0.003), "integer multiple of dt"),
        (dict(randomize={"payload_mass": [0.3, 0.05]}), "payload_mass range has low > high"),
        (
            dict(randomize={"payload_mas": [0.1, 0.2]}),
            "unknown parameter 'payload_mas'.*payload_mass",
        ),
        (dict(randomize={"payload_mass": [0.1]}), r"range \[low, high\]"),
        (dict(reward_weights={"tracking": -1.0}), "tracking must be >= 0"),
        (dict(reward_weights={"speed": 1.0}), "unknown reward weight"),
        (dict(task="swing"), "unknown FlexibleArmEnv.task 'swing'"),
        (dict(task="tracking", target=0.5), "target is for task='regulation'"),
        (dict(max_state=0.0), "max_state must be positive"),
    ],
)
def test_bad_arguments_get_named_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        fg.FlexibleArmEnv(**kwargs)


def test_gym_make_passes_arguments_and_bad_ones_fail():
    env = gym.make("flexarm/FlexibleArm-v0", arm="deluca_siciliano", n_modes=1, torque_limit=2.0)
    assert env.unwrapped.task.N == 4 and env.observation_space.shape == (8 * 2 + 2 * 2,)
    with pytest.raises(ParameterError, match="unknown arm preset"):
        gym.make("flexarm/FlexibleArmTracking-v0", arm="UR5")


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"params": {"payload_mas": 0.2}}, "unknown parameter 'payload_mas'"),
        ({"params": {"n_modes": 3}}, "n_modes changes the state dimension"),
        ({"params": {"payload_mass": -0.2}}, "payload_mass must be >= 0"),
        ({"params": {"hub_mass": [1.0, 2.0, 3.0]}}, "one per link"),
        ({"randomize": {"flexural_rigidity": [12, 8]}}, "flexural_rigidity range has low > high"),
        ({"randomize": {"stiffness": [1, 2]}}, "unknown parameter 'stiffness'"),
        ({"initial_state": [0.0, 0.0]}, "initial_state"),
        ({"seed": 3}, "unknown option"),
    ],
)
def test_bad_options_get_named_errors(options, match):
    env = fg.FlexibleArmEnv(task="tracking")
    with pytest.raises((ParameterError, DimensionError), match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    "action, error, match",
    [
        (np.array([np.nan, 0.0]), ParameterError, r"action must be finite .*got \[nan, 0\.0\]"),
        (np.zeros(3), DimensionError, r"must have shape \(2,\) .*got shape \(3,\)"),
        (np.zeros((1, 2)), DimensionError, r"must have shape \(2,\) .*got shape \(1, 2\)"),
        (np.zeros((2, 1)), DimensionError, r"must have shape \(2,\) .*got shape \(2, 1\)"),
        (0.5, DimensionError, r"must have shape \(2,\) .*got shape \(\)"),
        (["0.5", "0.1"], TypeError, r"action: expected real numbers .*got strings"),
        (np.array(["0.5", "0.1"]), TypeError, r"real numbers .*got an array of dtype <U3"),
        (np.array([0.5 + 0j, 0.1]), TypeError, r"got an array of dtype complex128"),
        ([0.5j, 0.1], TypeError, r"action: expected real numbers .*got complex"),
        (np.array([True, False]), TypeError, r"got an array of dtype bool"),
        ([True, 0.0], TypeError, r"action: expected numbers .*got booleans"),
        (np.array([0.5, 0.1], dtype=object), TypeError, r"got an array of dtype object"),
        (None, TypeError, r"action: expected real numbers .*got None"),
    ],
    ids=[
        "nan",
        "shape3",
        "shape1x2",
        "shape2x1",
        "scalar",
        "numeric-str-list",
        "str-array",
        "complex-array",
        "complex-list",
        "bool-array",
        "bool-list",
        "object-array",
        "None",
    ],
)
def test_bad_action_is_rejected(action, error, match):
    """Box.contains's shape rule (exact shape, no flattening) and real numbers only."""
    env = fg.FlexibleArmEnv(**FAST)
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step(action)
    assert env.time == 0.0  # nothing was stepped


def test_real_actions_of_any_precision_step_alike():
    """float32, float64, integer arrays and lists of the right shape are accepted; the same
    values give the same step whatever their type (out-of-range values are clipped)."""
    outs = []
    for a in (
        np.array([1.0, -1.0], np.float32),
        np.array([1.0, -1.0]),
        np.array([1, -1], np.int64),
        np.array([1, -1], np.int8),
        [1, -1.0],
        (1.0, -1.0),
    ):
        env = fg.FlexibleArmEnv(**FAST)
        env.reset(seed=3)
        outs.append(env.step(a))
    for o in outs[1:]:
        np.testing.assert_array_equal(o[0], outs[0][0])
        assert o[1] == outs[0][1]
    env = fg.FlexibleArmEnv(**FAST)
    env.reset(seed=3)
    clipped = env.step(np.array([5.0, -3.0]))  # clipped to [1, -1]
    np.testing.assert_array_equal(clipped[0], outs[0][0])


def test_tabulated_reference_gives_the_same_episode_as_the_sinusoid():
    from flexarm.control import SinusoidalReference, TabulatedReference

    sin = SinusoidalReference.paper(2, amplitude=0.1)
    tab = TabulatedReference.from_function(sin, 0.01, 21)
    actions = np.random.default_rng(4).uniform(-1, 1, (20, 2))
    a = rollout(fg.FlexibleArmEnv(task="tracking", reference=sin, **FAST), actions, seed=0)
    b = rollout(fg.FlexibleArmEnv(task="tracking", reference=tab, **FAST), actions, seed=0)
    same(a, b)
    with pytest.raises(ParameterError, match="needs t_final / sample_period"):
        fg.FlexibleArmEnv(task="tracking", reference=tab, t_final=0.3)
    with pytest.raises(ParameterError, match="sampled at the control period"):
        fg.FlexibleArmEnv(task="tracking", reference=tab, sample_period=0.02, **FAST)


def test_readme_gym_lines_run():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = text.split("### As a Gymnasium environment", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert len([line for line in code.splitlines() if line.strip()]) == 5
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["info"]["status"] == "ok" and scope["truncated"] and not scope["terminated"]


def test_error_limit_terminates_with_its_status():
    env = fg.FlexibleArmEnv(task="regulation", target=0.0, error_limit=0.1, **FAST)
    env.reset(seed=0)
    for k in range(20):  # noqa: B007
        _obs, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term or trunc:
            break
    assert term and not trunc
    assert (
        info["status"] == "error_limit" and "joint 1 exceeded error_limit = 0.1" in info["message"]
    )
    assert abs(info["q"][0]) > 0.1 >= abs(env.unwrapped.episode.reference(info["time"])[0][0])
    assert info["reward_components"]["termination"] == -10.0 * (20 - k)
    assert sum(info["reward_components"].values()) == r
    with pytest.raises(ParameterError, match="error_limit must be positive"):
        fg.FlexibleArmEnv(error_limit=0.0)
