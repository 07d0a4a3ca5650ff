"""The native vector environment: one compiled call, bitwise the single environments."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import flexarm.gym as fg  # noqa: E402
from flexarm.errors import DimensionError, ParameterError  # noqa: E402

# short episodes, a small max_state (some sub-environments diverge), randomised parameters
KW = dict(
    task="regulation",
    t_final=0.1,
    torque_limit=8.0,
    max_state=4.0,
    error_limit=1.5,
    initial_noise=0.1,
    randomize={"payload_mass": [0.05, 0.3], "flexural_rigidity": [8, 12]},
)


def _compare(vo, so, path="info"):
    if isinstance(so, dict):
        assert set(vo) == set(so), path
        for k in so:
            _compare(vo[k], so[k], f"{path}[{k!r}]")
    elif isinstance(so, tuple):
        assert len(vo) == len(so), path
        for j, (x, y) in enumerate(zip(vo, so, strict=True)):
            _compare(x, y, f"{path}[{j}]")
    else:
        so = np.asarray(so)
        vo = np.asarray(vo)
        assert vo.shape == so.shape, path
        assert np.array_equal(vo, so), path


def test_make_vec_gives_the_native_vector_env():
    env = gym.make_vec(
        "flexarm/FlexibleArmTracking-v0", num_envs=5, vectorization_mode="vector_entry_point"
    )
    assert isinstance(env.unwrapped, fg.FlexibleArmVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (5, 24) and env.action_space.shape == (5, 2)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


@pytest.mark.parametrize("workers", [1, 2])
def test_vector_is_bitwise_the_sync_vector_env(workers):
    B, steps = 4, 25  # episodes of 10 steps: autoresets after truncations and divergences
    native = fg.FlexibleArmVectorEnv(B, workers=workers, **KW)
    sync = SyncVectorEnv([lambda: fg.FlexibleArmEnv(**KW) for _ in range(B)])
    assert sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    vo, vi = native.reset(seed=42)
    so, si = sync.reset(seed=42)
    _compare(vo, so, "obs")
    _compare(vi, si)
    rng = np.random.default_rng(0)
    n_term = n_trunc = 0
    for k in range(steps):
        a = rng.uniform(-1.2, 1.2, (B, 2)).astype(np.float32)
        a[: B // 2] *= 0.1  # gentle on half of them: those reach the episode length
        v = native.step(a)
        s = sync.step(a)
        for name, x, y in zip(
            ("obs", "reward", "terminated", "truncated"), v[:4], s[:4], strict=True
        ):
            assert x.dtype == y.dtype, name
            assert np.array_equal(x, y), f"{name} at step {k}"
        _compare(v[4], s[4], f"info at step {k}")
        n_term += int(v[2].sum())
        n_trunc += int(v[3].sum())
    assert n_term > 0 and n_trunc > 0  # both kinds of episode end were exercised
    # every sub-environment drew its own parameters, the same as its single twin
    assert native.params == [e.unwrapped.params for e in sync.envs]
    assert len({p.payload_mass for p in native.params}) == B


def test_reset_options_and_reset_mask():
    B = 3
    env = fg.FlexibleArmVectorEnv(B, task="tracking")
    env.reset(seed=0, options={"params": {"payload_mass": 0.2}})
    assert [p.payload_mass for p in env.params] == [0.2] * B
    mask = np.array([False, True, False])
    env.reset(options={"params": {"payload_mass": 0.3}, "reset_mask": mask})
    assert [p.payload_mass for p in env.params] == [0.2, 0.3, 0.2]
    with pytest.raises(ParameterError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(B, dtype=bool)})
    with pytest.raises(ParameterError, match="num_envs=3"):
        env.reset(seed=[1, 2])


def test_vector_bad_input():
    with pytest.raises(ParameterError, match="torque_limit must be positive"):
        fg.FlexibleArmVectorEnv(2, torque_limit=0.0)
    env = fg.FlexibleArmVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 2)))
    env.reset(seed=0)
    # the batched action space is Box(-1, 1, (num_envs, n)): exactly that shape, real numbers
    assert env.action_space.shape == (2, 2)
    for bad in (np.zeros((3, 2)), np.zeros(4), np.zeros((1, 2, 2)), np.zeros((2, 2, 1))):
        with pytest.raises(DimensionError, match=r"must have shape \(2, 2\) .*got shape"):
            env.step(bad)
    with pytest.raises(ParameterError, match=r"action must be finite"):
        env.step(np.array([[0.0, np.inf], [0.0, 0.0]]))
    for bad in (np.full((2, 2), "0.1"), np.zeros((2, 2), complex), np.zeros((2, 2), bool)):
        with pytest.raises(TypeError, match=r"FlexibleArmVectorEnv\.step: action must be an array"):
            env.step(bad)
    with pytest.raises(TypeError, match=r"expected real numbers .*got strings"):
        env.step([["0.1", "0"], ["0", "0"]])
    assert (env._K == 0).all()  # nothing was stepped
    for ok in (np.zeros((2, 2), np.float32), np.zeros((2, 2), np.int32), [[0, 0], [0.5, 1]]):
        env.step(ok)


def test_per_environment_parameters_survive_autoreset_and_match_single_envs():
    B = 3
    kw = dict(task="tracking", t_final=0.05, torque_limit=3.0)
    env_params = [{"payload_mass": m, "flexural_rigidity": [8.0, 12.0]} for m in (0.05, 0.1, 0.3)]
    native = fg.FlexibleArmVectorEnv(B, env_params=env_params, **kw)
    sync = SyncVectorEnv([lambda p=p: fg.FlexibleArmEnv(params=p, **kw) for p in env_params])
    _compare(native.reset(seed=7), sync.reset(seed=7), "reset")
    rng = np.random.default_rng(1)
    for k in range(12):  # two autoresets per sub-environment
        a = rng.uniform(-1, 1, (B, 2))
        _compare(native.step(a), sync.step(a), f"step {k}")
    assert [p.payload_mass for p in native.params] == [0.05, 0.1, 0.3]
    assert [lk.flexural_rigidity for lk in native.params[2].links] == [8.0, 12.0]
    with pytest.raises(ParameterError, match="env_params must be a list of num_envs=3"):
        fg.FlexibleArmVectorEnv(B, env_params=env_params[:2], **kw)
    with pytest.raises(ParameterError, match="unknown parameter 'payload'"):
        fg.FlexibleArmVectorEnv(1, env_params=[{"payload": 1.0}], **kw)
