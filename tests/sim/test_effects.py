"""Plant effects (`flexarm.sim.effects`): actuator and sensor effects against hand
calculations, seeded noise, the lockstep lanes, and named errors for bad values.

Every test here uses the paper arm under a joint PD law at Ts = 1 ms (one compiled
specialisation of the loop, shared with the rest of the suite)."""

from __future__ import annotations

import numpy as np
import pytest
from compare import same

import flexarm
from flexarm import ClosedLoop
from flexarm.control import ExternalTorque, JointPD
from flexarm.errors import ParameterError
from flexarm.sim import SimulationResult, batch
from flexarm.sim.effects import Actuator, Friction, PlantEffects, Sensor

TS = 0.001


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.model.paper_arm())


def _pd(arm, kp=20.0, kd=2.0, **kw):
    return JointPD(arm, sample_period=TS, kp=kp, kd=kd, **kw)


def _run(arm, effects=None, t_final=0.2, ctrl=None, **kw):
    lp = ClosedLoop(arm, ctrl or _pd(arm), dt=TS, effects=effects, **kw)
    return lp.run(t_final)


def _same_all(a, b):
    same(a, b)
    assert np.array_equal(a.tau, b.tau)


def test_off_effects_are_bitwise_no_effects(arm):
    """Effects that are all off (and None) give bitwise the run without the argument; tau = u."""
    base = _run(arm)
    for fx in (PlantEffects(), PlantEffects(Actuator(), Sensor(), seed=3)):
        _same_all(_run(arm, fx), base)
    assert np.array_equal(base.tau, base.u)
    assert "effects" not in base.metadata


def test_torque_limit_saturates(arm):
    """tau = clip(u, ±limit): at the limit exactly while |u| exceeds it, u elsewhere."""
    lim = 0.3
    r = _run(arm, PlantEffects(Actuator(torque_limit=lim)), ctrl=_pd(arm, kp=200.0))
    over = np.abs(r.u) > lim
    assert over.any() and (~over).any()  # the command exceeds the limit part of the time
    assert np.array_equal(r.tau[over], np.sign(r.u[over]) * lim)
    assert np.array_equal(r.tau[~over], r.u[~over])
    # per joint
    r2 = _run(arm, PlantEffects(Actuator(torque_limit=[0.2, 0.05])), ctrl=_pd(arm, kp=200.0))
    assert np.abs(r2.tau[:, 0]).max() == 0.2 and np.abs(r2.tau[:, 1]).max() == 0.05


def test_delay_three_samples(arm):
    """delay 3 ms at Ts = 1 ms: tau[k] = u[k−3] exactly, and 0 for k < 3."""
    r = _run(arm, PlantEffects(Actuator(delay=0.003)))
    assert np.array_equal(r.tau[3:], r.u[:-3])
    assert np.all(r.tau[:3] == 0.0)
    assert not np.array_equal(r.q, _run(arm).q)  # the delay acts on the plant


def test_rate_limit(arm):
    """|tau[k] − tau[k−1]| <= rate_limit·Ts, tau[−1] = 0, and tau follows u at that rate."""
    rate = 50.0  # N·m/s: 0.05 N·m a sample
    r = _run(arm, PlantEffects(Actuator(rate_limit=rate)), ctrl=_pd(arm, kp=200.0))
    d = np.diff(np.vstack([np.zeros((1, 2)), r.tau]), axis=0)
    assert np.all(np.abs(d) <= rate * TS * (1 + 1e-12))
    assert np.any(np.abs(d) >= rate * TS * (1 - 1e-12))  # the limit is reached
    # hand calculation of the limiter over the logged commands
    tau = np.zeros(2)
    for k in range(r.u.shape[0]):
        tau = tau + np.clip(r.u[k] - tau, -rate * TS, rate * TS)
        assert np.allclose(r.tau[k], tau, rtol=0, atol=1e-15)
        tau = r.tau[k]


def test_noise_std_and_seed(arm):
    """noise_std = 0.05: std(tau − u) within 10 % of 0.05; the same seed is bitwise the
    same run, another seed another run."""
    fx = PlantEffects(Actuator(noise_std=0.05), seed=7)
    r1 = _run(arm, fx, t_final=2.0)
    r2 = _run(arm, fx, t_final=2.0)
    _same_all(r1, r2)
    e = r1.tau - r1.u
    assert abs(np.std(e) - 0.05) < 0.005
    assert abs(np.mean(e)) < 0.005
    r3 = _run(arm, PlantEffects(Actuator(noise_std=0.05), seed=8), t_final=2.0)
    assert not np.array_equal(r3.tau - r3.u, e)


def test_sensor_noise_changes_the_run_and_is_seeded(arm):
    fx = PlantEffects(sensor=Sensor(angle_noise_std=1e-3, rate_noise_std=1e-2), seed=1)
    base = _run(arm)
    a, b = _run(arm, fx), _run(arm, fx)
    _same_all(a, b)
    assert not np.array_equal(a.q, base.q)
    c = _run(arm, PlantEffects(sensor=Sensor(angle_noise_std=1e-3, rate_noise_std=1e-2), seed=2))
    assert not np.array_equal(a.q, c.q)
    # the law sees the noisy angle: u_k − kp (y_r − θ_k) − kd(ẏ_r − θ̇_k) with the true
    # state is the law's reaction to the noise, which is not zero
    kp, kd = 20.0, 2.0
    u_true = kp * (a.y_ref - a.q[:, :2]) + kd * (a.ydot_ref - a.qdot[:, :2])
    dev = a.u - u_true
    assert 0.5 * kp * 1e-3 < np.std(dev[:, 0]) < 2 * np.hypot(kp * 1e-3, kd * 1e-2)


def test_sensor_quantization_and_delay(arm):
    """A PD law on quantised angles: u_k = kp (y_r − round(θ/step) step) + kd (ẏ_r − θ̇), and
    a sensor delay of 2 samples: the law sees x_{k−2} (x_0 before t = 0)."""
    step = 2 * np.pi / 4096
    kp, kd = 20.0, 2.0
    r = _run(arm, PlantEffects(sensor=Sensor(quantization=step)), ctrl=_pd(arm, kp=kp, kd=kd))
    theta_q = np.round(r.q[:, :2] / step) * step
    assert not np.array_equal(theta_q, r.q[:, :2])
    want = kp * (r.y_ref - theta_q) + kd * (r.ydot_ref - r.qdot[:, :2])
    assert np.allclose(r.u, want, rtol=0, atol=1e-12)
    rd = _run(arm, PlantEffects(sensor=Sensor(delay=0.002)), ctrl=_pd(arm, kp=kp, kd=kd))
    seen_q = np.vstack([rd.q[:1, :2], rd.q[:1, :2], rd.q[:-2, :2]])
    seen_qd = np.vstack([rd.qdot[:1, :2], rd.qdot[:1, :2], rd.qdot[:-2, :2]])
    want = kp * (rd.y_ref - seen_q) + kd * (rd.ydot_ref - seen_qd)
    assert np.allclose(rd.u, want, rtol=0, atol=1e-12)


def test_step_equals_run_and_checkpoint(arm):
    """Noise and delay lines: K steps (in pieces) and a checkpoint/restore are bitwise run(K)."""
    fx = PlantEffects(
        Actuator(delay=0.002, rate_limit=80.0, noise_std=0.01),
        Sensor(angle_noise_std=1e-4, delay=0.001),
        seed=5,
    )
    ref = ClosedLoop(arm, _pd(arm), dt=TS, effects=fx).run(0.1)
    lp = ClosedLoop(arm, _pd(arm), dt=TS, effects=fx)
    lp.step(13)
    cp = lp.checkpoint()
    lp.step(40)
    lp.step(47)
    _same_all(lp.result(), ref)
    other = ClosedLoop(arm, _pd(arm), dt=TS, effects=fx).restore(cp)
    other.step(87)
    got = other.result()
    assert np.array_equal(got.q[13:], ref.q[13:]) and np.array_equal(got.tau[13:], ref.tau[13:])


def test_python_path_equals_compiled(arm):
    fx = PlantEffects(Actuator(delay=0.001, torque_limit=0.5, noise_std=0.01),
                      Sensor(rate_noise_std=1e-3, quantization=1e-4), seed=2)  # fmt: skip
    a = _run(arm, fx, t_final=0.05)
    b = _run(arm, fx, t_final=0.05, compiled=False)
    assert np.allclose(a.q, b.q, rtol=0, atol=1e-12)
    assert np.allclose(a.tau, b.tau, rtol=0, atol=1e-12)


def test_lanes_equal_alone_with_effects(arm):
    """A lockstep group whose lanes have different effects (and one without) is bitwise
    each loop alone."""

    def make():
        fxs = [
            None,
            PlantEffects(Actuator(torque_limit=0.2)),
            PlantEffects(Actuator(delay=0.003, noise_std=0.02), seed=4),
            PlantEffects(Actuator(rate_limit=30.0), Sensor(delay=0.002)),
            PlantEffects(sensor=Sensor(angle_noise_std=1e-3, quantization=1e-3), seed=9),
        ]
        return [ClosedLoop(arm, _pd(arm, kp=30.0 + i), dt=TS, effects=fx)
                for i, fx in enumerate(fxs)]  # fmt: skip

    loops = make()
    assert len({batch._lane_key(lp) for lp in loops}) == 1
    grouped = batch._run_lanes(loops, 0.2)
    alone = [lp.run(0.2) for lp in make()]
    for g, a in zip(grouped, alone, strict=True):
        _same_all(g, a)
    assert not np.array_equal(alone[1].tau, alone[1].u)
    # and through simulate_batch, whatever the worker count
    for w in (1, 2):
        for g, a in zip(flexarm.simulate_batch(make(), 0.2, workers=w), alone, strict=True):
            _same_all(g, a)


def test_result_file_keeps_tau(arm, tmp_path):
    r = _run(arm, PlantEffects(Actuator(torque_limit=0.2)), t_final=0.05)
    back = SimulationResult.load(r.save(tmp_path / "r.csv"))
    assert np.array_equal(back.tau, r.tau) and not np.array_equal(back.tau, back.u)
    plain = _run(arm, t_final=0.05)
    path = plain.save(tmp_path / "p.csv")
    assert "tau[" not in path.read_text().splitlines()[0]  # the file format is unchanged
    assert np.array_equal(SimulationResult.load(path).tau, plain.u)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Actuator(torque_limit=-1.0), r"Actuator\.torque_limit must be > 0 \(N·m"),
        (lambda: Actuator(torque_limit=float("nan")), r"Actuator\.torque_limit .*NaN"),
        (lambda: Actuator(rate_limit=0.0), r"Actuator\.rate_limit must be > 0 \(N·m/s"),
        (lambda: Actuator(noise_std=-0.1), r"Actuator\.noise_std must be >= 0 .*\(N·m\).*-0\.1"),
        (lambda: Actuator(delay=-0.001), r"Actuator\.delay must be >= 0 .*\(s\).*-0\.001"),
        (lambda: Actuator(delay=float("nan")), r"Actuator\.delay must be >= 0"),
        (lambda: Sensor(angle_noise_std=float("nan")), r"Sensor\.angle_noise_std .*NaN"),
        (lambda: Sensor(quantization=-1e-3), r"Sensor\.quantization must be >= 0 .*\(rad\)"),
        (
            lambda: Sensor(rate_noise_std=float("inf")),
            r"Sensor\.rate_noise_std must be >= 0 and finite",
        ),
        (lambda: PlantEffects(seed=-1), r"PlantEffects\.seed must be an integer >= 0"),
    ],
)
def test_bad_values_named_errors(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


@pytest.mark.parametrize(
    "fx, match",
    [
        (PlantEffects(Actuator(torque_limit=[1.0, 2.0, 3.0])),
         r"Actuator\.torque_limit must be a number or 2 numbers \(one per joint\) \(N·m\)"),
        (PlantEffects(sensor=Sensor(deflection_noise_std=[1e-3] * 3)),
         r"Sensor\.deflection_noise_std must be a number or 4 numbers \(one per modal"),
        (PlantEffects(Actuator(delay=0.0025)),
         r"Actuator\.delay must be a whole number of samples \(s\): delay/Ts = 2\.5"),
        (PlantEffects(sensor=Sensor(delay=0.0015)), r"Sensor\.delay must be a whole number"),
    ],
)  # fmt: skip
def test_bad_values_for_the_arm(arm, fx, match):
    with pytest.raises(ParameterError, match=match):
        ClosedLoop(arm, _pd(arm), dt=TS, effects=fx)


def test_delay_tolerance_and_continuous_u_in(arm):
    ClosedLoop(arm, _pd(arm), dt=TS, effects=PlantEffects(Actuator(delay=0.003 * (1 + 1e-12))))
    with pytest.raises(ParameterError, match=r"u_in='sampled'"):
        ClosedLoop(arm, _pd(arm, u_in="continuous"), dt=TS,
                   effects=PlantEffects(Actuator(torque_limit=1.0)))  # fmt: skip
    with pytest.raises(TypeError, match="effects must be a PlantEffects"):
        ClosedLoop(arm, _pd(arm), dt=TS, effects=Actuator())


def test_noise_table_is_drawn_in_sample_order(arm):
    """Row k of the noise depends on the seed and k only, however the table grows."""
    fx = PlantEffects(Actuator(noise_std=1.0), seed=11)
    a = fx.resolve(arm.n, arm.N, TS)
    b = fx.resolve(arm.n, arm.N, TS)
    for rows in (3, 4, 17, 100):
        a.noise_rows(rows)
    assert np.array_equal(a.noise_rows(100)[:100], b.noise_rows(100)[:100])


# ------------------------------------------------------------------ friction
def _torque(arm, u):
    c = ExternalTorque(arm, sample_period=TS)
    c.set_torque(u)
    return c


def test_coulomb_far_above_the_torque_holds_the_hubs(arm):
    """A Coulomb friction far above the applied torque: the hubs stay where they started
    (the links still vibrate), while without friction they turn."""
    fx = PlantEffects(friction=Friction(coulomb=100.0))
    c = _pd(arm, kp=5.0, kd=1.0)
    r = _run(arm, fx, ctrl=c, t_final=0.3)
    free = _run(arm, ctrl=_pd(arm, kp=5.0, kd=1.0), t_final=0.3)
    assert r.status == "ok" and np.abs(r.u).max() > 1.0  # the law pushes
    assert np.abs(r.q[:, :2] - r.q[0, :2]).max() < 1e-9
    assert np.abs(free.q[:, :2] - free.q[0, :2]).max() > 1e-2


def test_slipping_joint_feels_minus_coulomb(arm):
    """A joint that slips forwards all the run (ω > v_s) feels exactly −F_c: the run with
    u = 2 N·m and F_c = 0.5 N·m is the run without friction under u = 1.5 N·m."""
    x0 = np.zeros(2 * arm.N)
    x0[arm.N] = 1.0  # joint 1 turning at 1 rad/s
    fx = PlantEffects(friction=Friction(coulomb=[0.5, 0.0], stick_velocity=0.01))
    a = ClosedLoop(arm, _torque(arm, [2.0, 0.0]), dt=TS, x0=x0, effects=fx).run(0.2)
    b = ClosedLoop(arm, _torque(arm, [1.5, 0.0]), dt=TS, x0=x0).run(0.2)
    assert a.qdot[:, 0].min() > 0.01
    assert np.allclose(a.q, b.q, rtol=0, atol=1e-10)
    assert np.allclose(a.qdot, b.qdot, rtol=0, atol=1e-9)


def test_stiction_holds_until_breakaway(arm):
    """From rest, 1 N·m on joint 1: held by a stiction of 2 N·m, slips past one of 0.8 N·m."""
    stuck = ClosedLoop(arm, _torque(arm, [1.0, 0.0]), dt=TS, x0=np.zeros(2 * arm.N),
                       effects=PlantEffects(friction=Friction(0.5, 2.0))).run(0.2)  # fmt: skip
    slips = ClosedLoop(arm, _torque(arm, [1.0, 0.0]), dt=TS, x0=np.zeros(2 * arm.N),
                       effects=PlantEffects(friction=Friction(0.5, 0.8))).run(0.2)  # fmt: skip
    assert np.abs(stuck.q[:, 0]).max() < 1e-9
    assert slips.q[-1, 0] > 1e-3


def test_friction_runs_alone_in_a_batch_and_on_the_python_path(arm):
    def make():
        fx = PlantEffects(friction=Friction(coulomb=0.3, stiction=0.5))
        return [ClosedLoop(arm, _pd(arm, kp=20.0 + i), dt=TS, effects=fx if i else None)
                for i in range(3)]  # fmt: skip

    loops = make()
    assert batch._lane_key(loops[1]) is None and batch._lane_key(loops[0]) is not None
    alone = [lp.run(0.1) for lp in make()]
    for g, a in zip(flexarm.simulate_batch(make(), 0.1, workers=2), alone, strict=True):
        _same_all(g, a)
    fx = PlantEffects(friction=Friction(coulomb=0.3, stiction=0.5))
    py = _run(arm, fx, t_final=0.1, ctrl=_pd(arm, kp=21.0), compiled=False)
    assert np.allclose(py.q, alone[1].q, rtol=0, atol=1e-12)
    with pytest.raises(ParameterError, match="integrator='rk4'"):
        ClosedLoop(arm, _pd(arm), dt=TS, effects=fx, integrator="solve_ivp")


def test_friction_run_that_diverges_reports_alike_on_both_paths(arm):
    """A loop with friction that leaves max_state: the compiled and the Python path stop at
    the same sample, time and component (the Python path once lost its failure time here)."""
    fx = PlantEffects(friction=Friction(coulomb=0.3, stiction=0.5))
    runs = [
        ClosedLoop(
            arm,
            _pd(arm, kp=20.0),
            dt=TS,
            effects=fx,
            max_state=0.05,
            x0=np.r_[0.0, 0.0, np.zeros(arm.N - 2), 1.0, np.zeros(arm.N - 1)],
            compiled=c,
        ).run(0.2)
        for c in (True, False)
    ]
    for r in runs:
        assert r.status == "diverged" and r.fail_component is not None
    assert runs[0].t_fail == runs[1].t_fail and runs[0].fail_component == runs[1].fail_component
    assert runs[0].time.size == runs[1].time.size


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Friction(coulomb=-0.1), r"Friction\.coulomb must be >= 0 .*\(N·m\)"),
        (lambda: Friction(stiction=float("nan")), r"Friction\.stiction .*NaN"),
        (lambda: Friction(1.0, stick_velocity=0.0), r"Friction\.stick_velocity must be positive"),
    ],
)
def test_friction_bad_values(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_friction_bad_values_for_the_arm(arm):
    with pytest.raises(ParameterError, match=r"Friction\.stiction must be >= coulomb"):
        Friction(1.0, 0.5)
    with pytest.raises(ParameterError, match=r"Friction\.coulomb must be a number or 2 numbers"):
        ClosedLoop(arm, _pd(arm), dt=TS, effects=PlantEffects(friction=Friction([1.0] * 3)))


# ------------------------------------------------------------------ scenario tables
def test_scenario_tables_and_set(tmp_path):
    """[actuator]/[sensor] in a file and `--set actuator.torque_limit=1.5`-style overrides
    reach the runs, seeded from the scenario's seed; without them the runs have no effects."""
    from flexarm.experiments.runner import build, run_setup
    from flexarm.experiments.scenario import load_scenario

    cfg = load_scenario("feasible-case2", {"sim.t_final": 0.05})
    assert build(cfg).effects is None
    cfg = load_scenario(
        "feasible-case2",
        {"sim.t_final": 0.05, "actuator.torque_limit": "1.5", "sensor.angle_noise_std": "1e-4"},
    )
    fx = build(cfg).effects
    assert fx.actuator.torque_limit == 1.5 and fx.sensor.angle_noise_std == 1e-4
    assert fx.seed == cfg["seed"]
    res = run_setup(build(cfg))
    for r in res.values():
        assert np.abs(r.tau).max() <= 1.5 and r.metadata["effects"] == repr(fx)
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "fx"\ncase = 2\nseed = 3\n[actuator]\ntorque_limit = [1.0, 0.5]\ndelay = 0.02\n'
        "[sensor]\nquantization = 0.001\n[friction]\ncoulomb = [0.1, 0.2]\nstiction = 0.3\n"
    )
    fx = build(load_scenario(path)).effects
    assert fx.actuator.torque_limit == (1.0, 0.5) and fx.actuator.delay == 0.02
    assert fx.sensor.quantization == 0.001 and fx.seed == 3
    assert fx.friction.coulomb == (0.1, 0.2) and fx.friction.stiction == 0.3
    over = load_scenario(path, {"friction.coulomb": "0.05"})
    assert build(over).effects.friction.coulomb == 0.05


@pytest.mark.parametrize(
    "text, match",
    [
        ("[actuator]\ntorque_limt = 1.0\n", r"torque_limit"),
        ("[sensor]\nangle_noise = 1.0\n", r"angle_noise_std"),
        ("[actuator]\ntorque_limit = -1.0\n", r"\[actuator\].*Actuator\.torque_limit must be > 0"),
        ("[actuator]\nnoise_std = nan\n", r"Actuator\.noise_std .*NaN"),
        ("[actuator]\ndelay = [0.001]\n", r"actuator\.delay must be a number"),
        ("[sensor]\nquantization = [true]\n", r"sensor\.quantization must be a number"),
        ("[friction]\ncoulomb = 1.0\nstiction = 0.5\n", r"Friction\.stiction must be >= coulomb"),
        ("[friction]\ncolomb = 1.0\n", r"coulomb"),
    ],
)
def test_scenario_bad_effect_keys(tmp_path, text, match):
    from flexarm.experiments.runner import build
    from flexarm.experiments.scenario import load_scenario

    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\n' + text)
    with pytest.raises(ParameterError, match=match):
        build(load_scenario(path))


def test_short_keys():
    """`torque_limit` keeps meaning the law's limit; the effects' keys are spelled out where
    two tables share a name."""
    from flexarm.experiments.scenario import resolve_key

    assert resolve_key("torque_limit") == "controller.torque_limit"
    assert resolve_key("actuator.torque_limit") == "actuator.torque_limit"
    assert resolve_key("noise_std") == "actuator.noise_std"
    with pytest.raises(ParameterError, match="ambiguous scenario key 'delay'"):
        resolve_key("delay")
    with pytest.raises(ParameterError, match="did you mean"):
        resolve_key("actuator.torque_limt")
