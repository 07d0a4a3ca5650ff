"""Bad input to the controllers (guide §3.9 rows 11, 15, 24–26, 29, 31–32, 43)."""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm.control import (
    BuiltinController,
    InternalGains,
    JointPD,
    NNParams,
    RBFNetwork,
    composite_learning,
    no_observer,
    observer_control,
    place_internal_poles,
)
from flexarm.errors import DimensionError, ParameterError

ALPHA = [0.9, 0.81]


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def kw(**over):
    base = dict(sample_period=0.001, alpha=ALPHA, k1=[2.0, 2.0], k2=[2.0, 2.0])
    base.update(over)
    return base


# row 15
@pytest.mark.parametrize("Ts", [0.0, -0.01, np.nan, np.inf])
def test_sample_period(arm, Ts):
    with pytest.raises(
        ParameterError,
        match=r"BuiltinController.sample_period must be positive and finite \(s\), got",
    ):
        no_observer(arm, **kw(sample_period=Ts))


# row 25
@pytest.mark.parametrize("alpha", [[1.0, 0.81], [-1.0, 0.5], [0.9, 1.5], [0.9, -7.0]])
def test_alpha_outside_open_interval(arm, alpha):
    with pytest.raises(
        ParameterError,
        match=r"alpha must satisfy -1 < alpha < 1 for every entry .*got "
        + str(alpha).replace("[", r"\[").replace("]", r"\]"),
    ):
        composite_learning(arm, **kw(alpha=alpha))


def test_alpha_nan_and_shape(arm):
    with pytest.raises(
        ParameterError, match=r"all components of BuiltinController.alpha must be finite"
    ):
        no_observer(arm, **kw(alpha=[np.nan, 0.5]))
    with pytest.raises(
        DimensionError, match=r"BuiltinController.alpha must have shape \(2,\), got shape \(3,\)"
    ):
        no_observer(arm, **kw(alpha=[0.1, 0.2, 0.3]))


# row 26
@pytest.mark.parametrize("name", ["k1", "k2"])
@pytest.mark.parametrize(
    "gain, msg",
    [
        ([-1.0, 2.0], r"must be symmetric positive definite \(1/s\) \(min eigenvalue -1\)"),
        (0.0, r"must be symmetric positive definite \(1/s\) \(min eigenvalue 0\)"),
        (
            [[1.0, 2.0], [2.0, 1.0]],
            r"must be symmetric positive definite \(1/s\) \(min eigenvalue -1\)",
        ),
        ([[1.0, 0.5], [0.0, 1.0]], r"must be symmetric positive definite, got"),
        ([np.nan, 1.0], r"all entries of BuiltinController\.k\d must be finite"),
        ([1.0, 2.0, 3.0], r"diagonal must have 2 entries, got 3"),
        (np.eye(3), r"must be 2x2, got shape \(3, 3\)"),
    ],
)
def test_gains_not_spd(arm, name, gain, msg):
    with pytest.raises(
        ValueError, match=rf"BuiltinController.{name} " + msg if "all entries" not in msg else msg
    ):
        no_observer(arm, **kw(**{name: gain}))


@pytest.mark.parametrize(
    "k_d2, msg",
    [
        (
            [-5.0, 5.0],
            r"BuiltinController.k_d2 must be symmetric positive definite \(1/s\) \(min "
            r"eigenvalue -5\)",
        ),
        (
            0.0,
            r"BuiltinController.k_d2 must be symmetric positive definite \(1/s\) \(min "
            r"eigenvalue 0\)",
        ),
        ([[5.0, 6.0], [6.0, 5.0]], r"k_d2 must be symmetric positive definite .*min eigenvalue -1"),
    ],
)
def test_observer_gain(arm, k_d2, msg):
    with pytest.raises(ParameterError, match=msg):
        observer_control(arm, k_d2=k_d2, **kw())


def test_observer_needs_its_gain(arm):
    with pytest.raises(ParameterError, match=r"compensation='observer' needs k_d2 \(1/s\)"):
        BuiltinController(arm, compensation="observer", **kw())


# row 32
def test_forward_euler_observer_unstable(arm):
    with pytest.raises(
        ParameterError, match=r"k_d2\*Ts = 2\.4 >= 2: discrete \(forward-Euler\) observer unstable"
    ):
        observer_control(arm, k_d2=[5.0, 2400.0], **kw())
    observer_control(arm, k_d2=[5.0, 1999.0], **kw())  # just below the bound is accepted


@pytest.mark.parametrize(
    "which, gain, msg",
    [
        (
            "kp",
            -1.0,
            r"JointPD.kp must be symmetric positive definite \(N·m/rad\) \(min eigenvalue -1\)",
        ),
        (
            "kd",
            [[1.0, 2.0], [2.0, 1.0]],
            r"JointPD.kd must be symmetric positive definite \(N·m·s/rad\) \(min eigenvalue -1\)",
        ),
        ("kp", [0.0, 1.0], r"JointPD.kp must be symmetric positive definite .*min eigenvalue 0"),
    ],
)
def test_joint_pd_gains(arm, which, gain, msg):
    g = {"kp": 1.0, "kd": 1.0, which: gain}
    with pytest.raises(ParameterError, match=msg):
        JointPD(arm, sample_period=0.001, **g)


# row 24
@pytest.mark.parametrize("lim", [0.0, -1.0, np.nan, -np.inf])
def test_torque_limit(arm, lim):
    with pytest.raises(
        ParameterError, match=r"BuiltinController.torque_limit must be positive and finite \(N·m\)"
    ):
        no_observer(arm, **kw(torque_limit=lim))


def test_torque_limit_on_joint_pd(arm):
    with pytest.raises(ParameterError, match="torque_limit must be positive"):
        JointPD(arm, sample_period=0.001, kp=1.0, kd=1.0, torque_limit=0.0)


# option strings
@pytest.mark.parametrize(
    "option, value, valid",
    [
        ("input_gain", "exact", "io, rigid"),
        ("u_in", "cont", "sampled, continuous"),
        ("adaptation", "rk4", "euler, exact"),
        ("compensation", "nnn", "nn, observer, none, model"),
    ],
)
def test_unknown_option(arm, option, value, valid):
    with pytest.raises(
        ParameterError, match=rf"unknown BuiltinController.{option} '{value}'; valid: {valid}"
    ):
        BuiltinController(arm, **kw(**{option: value}))


def test_option_not_a_string(arm):
    with pytest.raises(
        TypeError, match=r"BuiltinController.input_gain must be a string, one of io, rigid"
    ):
        no_observer(arm, **kw(input_gain=1))


def test_model_oracle_needs_io_gain(arm):
    with pytest.raises(
        ParameterError, match=r"compensation='model' \(A known exactly\) needs input_gain='io'"
    ):
        BuiltinController(arm, compensation="model", **kw(input_gain="rigid"))


# row 11 and the bool rule
@pytest.mark.parametrize(
    "field, value",
    [
        ("sample_period", True),
        ("sample_period", "0.01"),
        ("torque_limit", True),
        ("k1", True),
        ("k2", "2"),
    ],
)
def test_bool_or_string_where_a_number_is_expected(arm, field, value):
    with pytest.raises(TypeError, match=rf"BuiltinController\.{field}: expected a (real )?number"):
        no_observer(arm, **kw(**{field: value}))


@pytest.mark.parametrize("field", ["beta", "gamma", "gamma_z", "xi"])
def test_nn_params_bool(field):
    with pytest.raises(
        TypeError, match=rf"NNParams.{field}: expected a real number .* got bool True"
    ):
        NNParams(**{field: True})


@pytest.mark.parametrize(
    "field, value", [("alpha", [False, False]), ("k1", [True, True]), ("k2", np.True_)]
)
def test_bools_inside_arrays_rejected(arm, field, value):
    with pytest.raises(TypeError):
        no_observer(arm, **kw(**{field: value}))


# row 29: RBF network and NN parameters
@pytest.mark.parametrize("width", [0.0, -1.0, np.nan, np.inf])
def test_rbf_width(width):
    with pytest.raises(
        ParameterError, match=r"RBFNetwork.width must be positive and finite \(scaled units\)"
    ):
        RBFNetwork(n=2, width=width)


def test_rbf_centres():
    with pytest.raises(DimensionError, match="RBFNetwork: centers have dimension 3, input has 4"):
        RBFNetwork(n=2, centers=np.zeros((5, 3)))
    with pytest.raises(
        DimensionError, match=r"centers must be an array \(P, 4\) with P >= 1, got \(0, 4\)"
    ):
        RBFNetwork(n=2, centers=np.zeros((0, 4)))
    with pytest.raises(ParameterError, match=r"RBFNetwork.centers must be finite"):
        RBFNetwork(n=1, centers=[[0.0, np.nan]])
    with pytest.raises(
        ParameterError, match=r"unknown RBFNetwork.centers 'grid4'; valid: grid3 or an array"
    ):
        RBFNetwork(n=1, centers="grid4")


def test_rbf_input_and_scale():
    with pytest.raises(ParameterError, match=r"unknown RBFNetwork.input 'y'; valid: y_ydot, e1_e2"):
        RBFNetwork(n=2, input="y")
    with pytest.raises(DimensionError, match=r"RBFNetwork.scale must have shape \(4,\)"):
        RBFNetwork(n=2, scale=(1.0, 1.0))
    with pytest.raises(TypeError, match=r"RBFNetwork.n must be an integer >= 1, got bool"):
        RBFNetwork(n=True)
    with pytest.raises(ParameterError, match=r"RBFNetwork.n must be an integer >= 1, got 0"):
        RBFNetwork(n=0)


@pytest.mark.parametrize(
    "field, value, msg",
    [
        ("gamma", 0.0, r"NNParams.gamma must be positive and finite \(.*\), got 0.0"),
        ("beta", -1.0, r"NNParams.beta must be positive and finite \(1/s\)"),
        ("xi", -0.1, r"NNParams.xi must be >= 0 and finite \(.*\), got -0.1"),
        ("gamma_z", np.nan, r"NNParams.gamma_z must be >= 0 and finite"),
    ],
)
def test_nn_params(field, value, msg):
    with pytest.raises(ParameterError, match=msg):
        NNParams(**{field: value})


def test_nn_network_type_and_size(arm):
    with pytest.raises(TypeError, match=r"NNParams.network must be an RBFNetwork"):
        NNParams(network="grid3")
    with pytest.raises(ParameterError, match="the RBF network is for 1 links, the arm has 2"):
        composite_learning(arm, nn=NNParams(network=RBFNetwork(n=1)), **kw())


# internal gains
def test_internal_gains_shape(arm):
    with pytest.raises(
        DimensionError,
        match=r"InternalGains: gains must have shape \(2, 4\) for this arm, got \(2, 2\)",
    ):
        no_observer(arm, **kw(internal=InternalGains(np.zeros((2, 2)), np.zeros((2, 2)))))
    with pytest.raises(
        DimensionError, match=r"k_delta .* and k_delta_dot .* must be equal 2-D shapes"
    ):
        InternalGains(np.zeros((2, 4)), np.zeros((2, 3)))
    with pytest.raises(ParameterError, match=r"InternalGains.k_delta must be finite"):
        InternalGains(np.full((2, 4), np.nan), np.zeros((2, 4)))


def test_place_internal_poles_input(arm):
    with pytest.raises(ParameterError, match=r"place_internal_poles.damping_ratio must be < 1"):
        place_internal_poles(arm, damping_ratio=1.0)
    msg = r"place_internal_poles.damping_ratio must be positive"
    with pytest.raises(ParameterError, match=msg):
        place_internal_poles(arm, damping_ratio=0.0)
    with pytest.raises(DimensionError, match=r"need 8 poles, got \(3,\)"):
        place_internal_poles(arm, poles=[-1.0, -2.0, -3.0])


# row 43 and types
def test_unknown_keyword_arguments(arm):
    with pytest.raises(TypeError, match="unexpected keyword argument 'Ts'"):
        composite_learning(arm, Ts=0.01, **kw())
    with pytest.raises(TypeError, match="unexpected keyword argument 'k1'"):
        JointPD(arm, sample_period=0.001, kp=1.0, kd=1.0, k1=2.0)


def test_arm_must_be_a_flexible_arm():
    with pytest.raises(TypeError, match="BuiltinController: arm must be a FlexibleArm"):
        no_observer("paper", **kw())
