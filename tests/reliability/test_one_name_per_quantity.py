"""One name per quantity: the sample period is ``sample_period``, the final time ``t_final``,
the RK4 step ``dt``, the torque limit ``torque_limit`` in the API, the TOML, the CLI and Gym;
the old names still work for this release, with a DeprecationWarning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from flexarm.errors import ParameterError


def test_gym_takes_the_one_names_and_the_old_ones_with_a_warning():
    from flexarm.gym._task import Task

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = Task(sample_period=0.02, t_final=0.2, dt=0.001)
    assert (new.sample_period, new.t_final, new.n_steps, new.nsub) == (0.02, 0.2, 10, 20)
    with pytest.warns(DeprecationWarning, match="control_period is deprecated, use sample_period"):
        old = Task(control_period=0.02, t_final=0.2)
    assert old.sample_period == 0.02
    with pytest.warns(DeprecationWarning, match="episode_length is deprecated, use t_final"):
        old = Task(sample_period=0.02, episode_length=0.2)
    assert old.n_steps == 10
    with pytest.warns(DeprecationWarning, match=r"Task\.control_period is deprecated"):
        assert old.control_period == 0.02
    with pytest.warns(DeprecationWarning, match=r"Task\.episode_length is deprecated"):
        assert old.episode_length == 0.2
    with pytest.raises(ParameterError, match=r"give sample_period only .*got both"):
        Task(sample_period=0.02, control_period=0.01)


def test_the_gym_env_and_gymnasium_make_accept_the_one_names():
    import gymnasium

    import flexarm.gym  # noqa: F401 - registers the ids

    env = gymnasium.make("flexarm/FlexibleArm-v0", sample_period=0.02, t_final=0.1)
    env.reset(seed=1)
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        steps += 1
        assert not terminated
    assert steps == 5 and info["time"] == pytest.approx(0.1)
    env.close()


def test_closed_loop_names_its_sample_period(rigid2):
    from flexarm.control import ExternalTorque
    from flexarm.sim import ClosedLoop

    lp = ClosedLoop(rigid2, ExternalTorque(rigid2, sample_period=0.005))
    assert lp.sample_period == 0.005
    with pytest.warns(DeprecationWarning, match=r"ClosedLoop\.Ts is deprecated"):
        assert lp.Ts == 0.005


def test_a_bad_sample_period_names_the_parameter(rigid2):
    from flexarm.control import ExternalTorque

    with pytest.raises(ParameterError, match=r"ExternalTorque\.sample_period must be positive"):
        ExternalTorque(rigid2, sample_period=-1.0)


def test_the_rig_helpers_take_sample_period():
    from flexarm.rig import controllers as ctl
    from flexarm.rig.replay import dominant_frequency

    a = ctl.derivative_filter(0.002)
    with pytest.warns(DeprecationWarning, match="dt is deprecated, use sample_period"):
        b = ctl.derivative_filter(dt=0.002)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(ctl.derivative_filter()[0], a[0])  # default: 2 ms
    c = ctl.open_loop(1, 0.002)
    assert c.sample_period == 0.002
    with pytest.warns(DeprecationWarning, match=r"Controller\.period is deprecated"):
        assert c.period == 0.002
    t = np.arange(2000) * 0.002
    x = np.sin(2 * np.pi * 3.3 * t)
    f = dominant_frequency(x, 0.002)
    assert f == pytest.approx(3.3, abs=0.005)
    with pytest.warns(DeprecationWarning, match="dt is deprecated"):
        assert dominant_frequency(x, dt=0.002) == f
    with pytest.raises(
        ParameterError,
        match=r"dominant_frequency.sample_period must be positive and finite \(s\), got -0.002",
    ):
        dominant_frequency(x, -0.002)
