"""Bad input to `simulate` (guide §3.9 rows 15–23, 28, 33, 36, 43).

Message wording: where flexarm's wording differs from the catalogue's example but carries the
same information, the test matches flexarm's (noted per test).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import flexarm
from flexarm.control import Controller, InternalGains, SinusoidalReference, no_observer
from flexarm.errors import DimensionError, ParameterError
from flexarm.sim import SinusoidalDisturbance, simulate

ALPHA = (0.9, 0.81)


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


@pytest.fixture(scope="module")
def ctrl(arm):
    return no_observer(
        arm,
        sample_period=0.001,
        alpha=ALPHA,
        k1=[2.0, 2.0],
        k2=[2.0, 2.0],
        internal=InternalGains.printed(),
        input_gain="rigid",
    )


class Py(Controller):
    name = "Py"

    def __init__(self, Ts):
        self.sample_period = Ts

    def init_state(self, t0, q, qdot, ref):
        return None

    def update(self, t, state, q, qdot, ref):
        return np.zeros(2), None, {}


# row 15: Ts
@pytest.mark.parametrize("Ts", [0.0, -0.01, np.nan, np.inf])
def test_sample_period_must_be_positive(arm, Ts):
    with pytest.raises(
        ParameterError, match=r"controller\.sample_period must be positive and finite \(s\)"
    ):
        simulate(arm, Py(Ts), t_final=1.0)


def test_sample_period_bool_is_not_a_number(arm):
    with pytest.raises(TypeError, match=r"expected a real number .*got bool"):
        simulate(arm, Py(True), t_final=1.0)


# row 16: dt
def test_dt_larger_than_Ts(arm, ctrl):
    with pytest.raises(ParameterError, match=r"dt must satisfy 0 < dt <= Ts"):
        simulate(arm, ctrl, t_final=0.01, dt=0.002)


@pytest.mark.parametrize("dt", [0.0, -1e-4, np.nan, np.inf])
def test_dt_not_positive(arm, ctrl, dt):
    # catalogue wording: "dt must satisfy 0 < dt <= Ts";
    # flexarm: "simulate.dt must be positive and finite (s)"
    with pytest.raises(ParameterError, match=r"dt must be positive and finite \(s\)"):
        simulate(arm, ctrl, t_final=0.01, dt=dt)


def test_dt_bool(arm, ctrl):
    with pytest.raises(TypeError, match=r"simulate.dt: expected a real number"):
        simulate(arm, ctrl, t_final=0.01, dt=True)


# row 17: Ts / dt
def test_dt_must_divide_Ts(arm, ctrl):
    with pytest.raises(
        ParameterError, match=r"Ts must be an integer multiple of dt \(Ts/dt = 7\.69; "
    ):
        simulate(arm, ctrl, t_final=0.01, dt=0.001 / 7.69)


# row 18: t_final
@pytest.mark.parametrize("T", [0.0, -1.0, np.nan, np.inf])
def test_t_final_must_be_positive(arm, ctrl, T):
    with pytest.raises(ParameterError, match=r"t_final must be positive and finite \(s\)"):
        simulate(arm, ctrl, t_final=T)


def test_t_final_below_Ts(arm, ctrl):
    with pytest.raises(
        ParameterError, match=r"t_final must be >= Ts \(s\), got t_final=0\.0005, Ts=0\.001"
    ):
        simulate(arm, ctrl, t_final=0.0005)


def test_t_final_not_a_multiple_of_Ts(arm, ctrl):
    with pytest.raises(ParameterError, match=r"t_final/Ts must be an integer, got 10\.5"):
        simulate(arm, ctrl, t_final=0.0105)


@pytest.mark.parametrize("T, kind", [(True, "bool"), ("1.0", "str"), (None, "None")])
def test_t_final_type(arm, ctrl, T, kind):
    with pytest.raises(
        TypeError, match=rf"simulate.t_final: expected a real number \(s\), got {kind}"
    ):
        simulate(arm, ctrl, t_final=T)


# rows 19–21: x0
@pytest.mark.parametrize("shape", [(11,), (13,), (2, 6), ()])
def test_x0_shape(arm, ctrl, shape):
    # catalogue: "x0 must have length 16 (= 2·(n + n·m)), got 15"; flexarm names the shape
    x0 = np.zeros(shape)
    with pytest.raises(
        DimensionError, match=re.escape(f"simulate.x0 must have shape (12,), got shape {shape}")
    ):
        simulate(arm, ctrl, t_final=0.01, x0=x0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_x0_finite(arm, ctrl, bad):
    x0 = np.zeros(12)
    x0[5] = bad
    with pytest.raises(ParameterError, match=r"all components of simulate.x0 must be finite"):
        simulate(arm, ctrl, t_final=0.01, x0=x0)


def test_x0_string(arm, ctrl):
    with pytest.raises(TypeError, match=r"simulate.x0: expected an array of numbers"):
        simulate(arm, ctrl, t_final=0.01, x0="0")


def test_degrees_warning(arm, ctrl):
    x0 = np.zeros(12)
    x0[0] = 90.0
    with pytest.warns(
        UserWarning,
        match=r"angles are in radians; got 90 \(did you pass degrees\? 90 deg = 1\.571 rad\)",
    ):
        res = simulate(
            arm,
            ctrl,
            SinusoidalReference(amplitude=(0.0, 0.0), frequency=(0.0, 0.0), offset=(90.0, 0.0)),
            t_final=0.002,
            x0=x0,
        )
    assert res.status == "ok"


# row 22: options
def test_unknown_integrator(arm, ctrl):
    with pytest.raises(
        ParameterError, match=r"unknown simulate.integrator 'rk5'; valid: rk4, solve_ivp"
    ):
        simulate(arm, ctrl, t_final=0.01, integrator="rk5")


def test_unknown_on_divergence(arm, ctrl):
    with pytest.raises(
        ParameterError, match=r"unknown simulate.on_divergence 'warn'; valid: return, raise"
    ):
        simulate(arm, ctrl, t_final=0.01, on_divergence="warn")


def test_option_must_be_a_string(arm, ctrl):
    with pytest.raises(
        TypeError, match=r"simulate.integrator must be a string, one of rk4, solve_ivp"
    ):
        simulate(arm, ctrl, t_final=0.01, integrator=4)


# row 23: adaptive-path tolerances (scipy's checks and wording)
def test_rtol_too_small_warns(arm, ctrl):
    with pytest.warns(UserWarning, match="rtol"):
        simulate(arm, ctrl, t_final=0.001, integrator="solve_ivp", rtol=1e-20)


def test_atol_negative(arm, ctrl):
    with pytest.raises(ValueError, match="atol"):
        simulate(arm, ctrl, t_final=0.001, integrator="solve_ivp", atol=-1.0)


# row 28 (as implemented: the RK4 step against the fastest free mode)
def test_coarse_step_warns(arm):
    c = no_observer(arm, sample_period=0.01, alpha=ALPHA, k1=1.0, k2=1.0)
    with pytest.warns(
        UserWarning, match=r"dt=0\.01 s is too coarse for the fastest mode \(42\.\d Hz"
    ):
        simulate(arm, c, SinusoidalReference.paper(2, amplitude=0.01), t_final=0.01, dt=0.01)


# max_state, reference and disturbance
@pytest.mark.parametrize("val", [0.0, -1.0, np.nan, np.inf])
def test_max_state(arm, ctrl, val):
    with pytest.raises(ParameterError, match=r"simulate.max_state must be positive and finite"):
        simulate(arm, ctrl, t_final=0.01, max_state=val)


def test_reference_with_wrong_number_of_outputs(arm, ctrl):
    with pytest.raises(ParameterError, match="reference has 1 outputs, the arm has 2 links"):
        simulate(arm, ctrl, SinusoidalReference(amplitude=(1.0,), frequency=(1.0,)), t_final=0.01)


def test_disturbance_on_a_missing_joint(arm, ctrl):
    with pytest.raises(
        ParameterError, match=r"SinusoidalDisturbance.joints: joint 3 > n_links = 2"
    ):
        simulate(
            arm, ctrl, t_final=0.01, disturbance=SinusoidalDisturbance(offset=1.0, joints=(3,))
        )


def test_disturbance_values_validated():
    with pytest.raises(
        ParameterError, match=r"SinusoidalDisturbance.offset must be finite \(N·m\), got nan"
    ):
        SinusoidalDisturbance(offset=np.nan)
    with pytest.raises(TypeError, match=r"SinusoidalDisturbance.amplitude: expected a real number"):
        SinusoidalDisturbance(amplitude="0.5")
    with pytest.raises(ValueError, match=r"SinusoidalDisturbance.joints must be an integer >= 1"):
        SinusoidalDisturbance(joints=(0,))


def test_reference_values_validated():
    with pytest.raises(ParameterError, match=r"SinusoidalReference.frequency must be >= 0 \(Hz\)"):
        SinusoidalReference(amplitude=(1.0,), frequency=(-1.0,))
    with pytest.raises(
        ParameterError, match=r"all components of SinusoidalReference.amplitude must be finite"
    ):
        SinusoidalReference(amplitude=(np.nan,), frequency=(1.0,))


# row 33: a callable reference returning the wrong shape or non-finite values
def test_reference_returning_wrong_shape(arm, ctrl):
    with pytest.raises(ValueError, match="reference"):
        simulate(arm, ctrl, lambda t: (np.zeros(2), np.zeros(2)), t_final=0.01)


def test_reference_returning_nan(arm, ctrl):
    with pytest.raises(ValueError, match="reference"):
        simulate(arm, ctrl, lambda t: (np.full(2, np.nan), np.zeros(2), np.zeros(2)), t_final=0.01)


# row 43
def test_unknown_keyword(arm, ctrl):
    with pytest.raises(TypeError, match="unexpected keyword argument 'Ts'"):
        simulate(arm, ctrl, t_final=0.01, Ts=0.001)
