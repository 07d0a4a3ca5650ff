"""The bad-input catalogue (issue 9; guide §3.9), one row per case.

Every row is an input a user could plausibly give and the answer flexarm owes them: a
named error (type and a ``match=`` on the message: parameter, unit, constraint, value), a
warning where the input is legal but suspicious, or (for the simulator) a divergence
report whose reason is the real one.  Groups: model, controllers, simulator, scenarios,
CLI, result files.  The simulator rows (tolerances of the adaptive path, divergence
reasons told apart, Python controllers returning junk) are those the ClosedLoop rewrite
answers; the rows carry its wording.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import re
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm.cli import main
from flexarm.control import (
    Controller,
    InternalGains,
    JointPD,
    NNParams,
    RBFNetwork,
    SinusoidalReference,
    composite_learning,
    no_observer,
    observer_control,
    place_internal_poles,
)
from flexarm.errors import (
    ControllerError,
    DimensionError,
    OutputExistsError,
    ParameterError,
    ResultFileError,
)
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario
from flexarm.model import ArmParams, FlexibleArm, LinkParams
from flexarm.sim import SimulationResult, simulate


@dataclasses.dataclass(frozen=True)
class Row:
    """One catalogue entry: ``call()`` must raise ``expect`` (an exception type) or warn
    ``expect`` (a Warning subclass), with a message matching ``match``."""

    id: str
    call: Callable[[], object]
    expect: type
    match: str
    marks: tuple = ()

    def param(self):
        return pytest.param(self, id=self.id, marks=self.marks)


def run_row(row: Row) -> None:
    if issubclass(row.expect, Warning):
        with pytest.warns(row.expect, match=row.match):
            row.call()
    else:
        with pytest.raises(row.expect, match=row.match):
            row.call()


# ---------------------------------------------------------------------------- helpers
LINK = dict(length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=0.05)


def link(**over):
    return LinkParams(**{**LINK, **over})


def uniform(**over):
    kw = dict(length=0.5, mass=0.5, flexural_rigidity=10.0, hub_inertia=0.1, hub_mass=[0.0, 1.0])
    kw.update(over)
    return ArmParams.uniform(2, **kw)


@functools.cache
def arm():
    return FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def ctrl_kw(**over):
    kw = dict(sample_period=0.001, alpha=[0.9, 0.81], k1=[2.0, 2.0], k2=[2.0, 2.0])
    kw.update(over)
    return kw


def backstepping(**over):
    return no_observer(arm(), **ctrl_kw(**over))


def composite(**over):
    return composite_learning(arm(), **ctrl_kw(**over))


@functools.cache
def ctrl():
    return no_observer(arm(), **ctrl_kw(internal=InternalGains.printed(), input_gain="rigid"))


def sim(**over):
    kw = dict(t_final=0.002)
    kw.update(over)
    c = kw.pop("controller", ctrl())
    ref = kw.pop("reference", SinusoidalReference.paper(2, amplitude=0.1))
    return simulate(arm(), c, ref, **kw)


def ivp(**over):
    return sim(integrator="solve_ivp", **over)


class PyCtrl(Controller):
    """A Python controller returning whatever ``out`` says."""

    name = "PyCtrl"

    def __init__(self, out, Ts=0.001):
        self.sample_period = Ts
        self.out = out

    def init_state(self, t0, q, qdot, ref):
        return None

    def update(self, t, state, q, qdot, ref):
        return self.out(t)


def diverged_reason(res: SimulationResult) -> str:
    """The result's message, as an exception, so the rows can match on it."""
    if res.status == "ok":
        raise AssertionError("run reported ok")
    raise RuntimeError(res.message)


def diverges(**over) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degrees warnings of the deliberately absurd inputs
        over = {k: v() if callable(v) and k == "reference" else v for k, v in over.items()}
        res = sim(**over)
    diverged_reason(res)


# ------------------------------------------------------------------------------ model
MODEL = [
    Row(
        "length=0",
        lambda: link(length=0.0),
        ParameterError,
        r"LinkParams\.length must be positive and finite \(m\), got 0\.0",
    ),
    Row(
        "length=-1",
        lambda: link(length=-1.0),
        ParameterError,
        r"length must be positive and finite \(m\), got -1\.0",
    ),
    Row(
        "length=nan",
        lambda: link(length=math.nan),
        ParameterError,
        r"length must be positive and finite \(m\), got nan",
    ),
    Row(
        "length=inf",
        lambda: link(length=math.inf),
        ParameterError,
        r"length must be positive and finite \(m\), got inf",
    ),
    Row(
        "length=str",
        lambda: link(length="0.5"),
        TypeError,
        r"LinkParams\.length: expected a real number \(m\), got str '0\.5'",
    ),
    Row(
        "length=None",
        lambda: link(length=None),
        TypeError,
        r"LinkParams\.length: expected a real number \(m\), got None",
    ),
    Row(
        "length=complex",
        lambda: link(length=0.5 + 0j),
        TypeError,
        r"LinkParams\.length: expected a real number \(m\), got complex",
    ),
    Row(
        "length=bool",
        lambda: link(length=True),
        TypeError,
        r"LinkParams\.length: expected a real number \(m\), got bool",
    ),
    Row(
        "length=list",
        lambda: link(length=[0.5]),
        TypeError,
        r"LinkParams\.length: expected a real number \(m\), got list",
    ),
    Row(
        "EI=0",
        lambda: link(flexural_rigidity=0.0),
        ParameterError,
        r"LinkParams\.EI must be positive and finite \(N·m²\), got 0\.0",
    ),
    Row(
        "EI=nan",
        lambda: link(flexural_rigidity=math.nan),
        ParameterError,
        r"EI must be positive and finite \(N·m²\), got nan",
    ),
    Row(
        "EI=str",
        lambda: link(flexural_rigidity="10"),
        TypeError,
        r"LinkParams\.EI: expected a real number \(N·m²\), got str",
    ),
    Row(
        "EI=complex",
        lambda: link(flexural_rigidity=np.complex128(3.1)),
        TypeError,
        r"EI: expected a real number \(N·m²\), got complex",
    ),
    Row(
        "mass=0",
        lambda: LinkParams(length=0.5, mass=0.0, flexural_rigidity=1.0),
        ParameterError,
        r"LinkParams\.mass must be positive and finite \(kg\)",
    ),
    Row(
        "mass-and-rho-missing",
        lambda: LinkParams(length=0.5, flexural_rigidity=1.0),
        ParameterError,
        r"give exactly one of mass \(kg\) or linear_density \(kg/m\)",
    ),
    Row(
        "mass-rho-disagree",
        lambda: LinkParams(length=0.5, mass=1.0, linear_density=1.0, flexural_rigidity=1.0),
        ParameterError,
        r"mass \(1\.0 kg\) and linear_density\*length \(0\.5 kg\) disagree",
    ),
    Row(
        "rho=-1",
        lambda: link(linear_density=-1.0),
        ParameterError,
        r"LinkParams\.rho must be positive and finite \(kg/m\), got -1\.0",
    ),
    Row(
        "hub_mass=-1",
        lambda: link(hub_mass=-1.0),
        ParameterError,
        r"hub_mass must be >= 0 and finite \(kg\), got -1\.0",
    ),
    Row(
        "hub_inertia=nan",
        lambda: link(hub_inertia=math.nan),
        ParameterError,
        r"hub_inertia must be >= 0 and finite \(kg·m²\), got nan",
    ),
    Row(
        "n_modes=-1",
        lambda: link(n_modes=-1),
        ParameterError,
        r"n_modes must be an integer in \[0, 6\], got -1",
    ),
    Row(
        "n_modes=7",
        lambda: link(n_modes=7),
        ParameterError,
        r"n_modes must be an integer in \[0, 6\], got 7",
    ),
    Row(
        "n_modes=2.0",
        lambda: link(n_modes=2.0),
        TypeError,
        r"n_modes must be an integer in \[0, 6\], got float 2\.0",
    ),
    Row(
        "n_modes=True",
        lambda: link(n_modes=True),
        TypeError,
        r"n_modes must be an integer in \[0, 6\], got bool True",
    ),
    Row(
        "damping_ratio<0",
        lambda: link(damping_ratio=-0.1),
        ParameterError,
        r"damping_ratio must be >= 0 and finite \(dimensionless\) \(negative damping injects energy\)",
    ),
    Row(
        "joint_damping<0",
        lambda: link(joint_damping=-1.0),
        ParameterError,
        r"joint_damping must be >= 0 and finite \(N·m·s/rad\) \(negative damping injects energy\)",
    ),
    Row(
        "links=()",
        lambda: ArmParams(()),
        ParameterError,
        r"ArmParams\.n_links must be an integer >= 1, got 0",
    ),
    Row(
        "links=str",
        lambda: ArmParams("abc"),
        TypeError,
        r"ArmParams\.links must be a sequence of LinkParams",
    ),
    Row(
        "links=[1]",
        lambda: ArmParams([1]),
        TypeError,
        r"ArmParams\.links\[0\] must be a LinkParams, got int",
    ),
    Row(
        "payload_mass<0",
        lambda: ArmParams((link(),), payload_mass=-1.0),
        ParameterError,
        r"ArmParams\.payload_mass must be >= 0 and finite \(kg\)",
    ),
    Row(
        "payload_inertia=nan",
        lambda: ArmParams((link(),), payload_inertia=math.nan),
        ParameterError,
        r"ArmParams\.payload_inertia must be >= 0 and finite \(kg·m²\)",
    ),
    Row(
        "gravity<0",
        lambda: ArmParams((link(),), gravity=-9.81),
        ParameterError,
        r"ArmParams\.gravity must be >= 0 and finite \(m/s²\) .*got -9\.81",
    ),
    Row(
        "gravity=nan",
        lambda: ArmParams((link(),), gravity=math.nan),
        ParameterError,
        r"ArmParams\.gravity must be >= 0 and finite \(m/s²\)",
    ),
    Row(
        "gravity=str",
        lambda: ArmParams((link(),), gravity="9.81"),
        TypeError,
        r"ArmParams\.gravity: expected a real number \(m/s²\), got str",
    ),
    Row(
        "gravity=1e6",
        lambda: ArmParams((link(),), gravity=1e6),
        UserWarning,
        r"ArmParams\.gravity = 1e\+06 m/s² is 1\.02e\+05 g",
    ),
    Row(
        "paper_arm(gravity=-1)",
        lambda: flexarm.paper_arm(gravity=-1.0),
        ParameterError,
        r"gravity must be >= 0",
    ),
    Row(
        "uniform length=str",
        lambda: uniform(length="0.5"),
        TypeError,
        r"ArmParams\.length: expected a number or a list of 2 numbers \(one per link\), got str '0\.5'",
    ),
    Row(
        "uniform length short",
        lambda: uniform(length=[0.5]),
        ParameterError,
        r"ArmParams\.length: expected 2 entries \(one per link\), got 1",
    ),
    Row(
        "uniform length long",
        lambda: uniform(length=[0.5, 0.5, 0.5]),
        ParameterError,
        r"expected 2 entries \(one per link\), got 3",
    ),
    Row(
        "uniform EI=None",
        lambda: uniform(flexural_rigidity=None),
        TypeError,
        r"LinkParams\[1\]\.EI: expected a real number \(N·m²\), got None",
    ),
    Row(
        "uniform mass=complex",
        lambda: uniform(mass=0.5j),
        TypeError,
        r"LinkParams\[1\]\.mass: expected a real number \(kg\), got complex",
    ),
    Row(
        "uniform mass=object",
        lambda: uniform(mass=object()),
        TypeError,
        r"ArmParams\.mass: expected a number or a list of 2 numbers \(one per link\), got object",
    ),
    Row(
        "uniform n_modes entry str",
        lambda: uniform(n_modes=[2, "2"]),
        TypeError,
        r"LinkParams\[2\]\.n_modes must be an integer",
    ),
    Row(
        "uniform hub_inertia entry nan",
        lambda: uniform(hub_inertia=[0.1, math.nan]),
        ParameterError,
        r"LinkParams\[2\]\.hub_inertia must be >= 0 and finite",
    ),
    Row(
        "uniform n_links=0",
        lambda: ArmParams.uniform(0, length=0.5, mass=0.5, flexural_rigidity=1.0),
        ParameterError,
        r"ArmParams\.n_links must be an integer >= 1, got 0",
    ),
    Row(
        "uniform n_links=True",
        lambda: ArmParams.uniform(True, length=0.5, mass=0.5, flexural_rigidity=1.0),
        TypeError,
        r"ArmParams\.n_links must be an integer >= 1, got bool",
    ),
    Row(
        "FlexibleArm(str)",
        lambda: FlexibleArm("paper"),
        TypeError,
        r"FlexibleArm: params must be an ArmParams, got str",
    ),
    Row(
        "FlexibleArm inertia typo",
        lambda: FlexibleArm(flexarm.paper_arm(), inertia="ful"),
        ParameterError,
        r"unknown FlexibleArm\.inertia 'ful'; valid: first_order, full",
    ),
    Row(
        "nearly massless link 2",
        lambda: FlexibleArm(uniform(mass=[0.5, 1e-9], payload_mass=0.1)),
        UserWarning,
        r"condition number 1\.55e\+09 .*link 2 \(mass 1e-09 kg.* nearly massless.*fastest free mode 6\.941e\+05 Hz",
    ),
    Row(
        "nearly massless link 1",
        lambda: FlexibleArm(uniform(mass=[1e-9, 0.5], payload_mass=0.1)),
        UserWarning,
        r"condition number .*link 1 \(mass 1e-09 kg.*nearly massless.*fastest free mode [\d.e+]+ Hz",
    ),
    Row(
        "natural_frequencies joints typo",
        lambda: arm().natural_frequencies(joints="lock"),
        ParameterError,
        r"unknown FlexibleArm\.joints 'lock'; valid: locked, free",
    ),
    Row(
        "mass_matrix q shape",
        lambda: arm().mass_matrix(np.zeros(5)),
        DimensionError,
        r"FlexibleArm\.q must have shape \(6,\), got shape \(5,\)",
    ),
    Row(
        "mass_matrix q str",
        lambda: arm().mass_matrix("0"),
        TypeError,
        r"FlexibleArm\.q: expected an array of numbers \(rad, m\), got str",
    ),
    Row(
        "mass_matrix q None",
        lambda: arm().mass_matrix(None),
        TypeError,
        r"FlexibleArm\.q: expected an array of numbers \(rad, m\), got None",
    ),
    Row(
        "mass_matrix q complex",
        lambda: arm().mass_matrix(np.zeros(6) + 0j),
        TypeError,
        r"FlexibleArm\.q: expected real numbers \(rad, m\), got complex",
    ),
]

# ------------------------------------------------------------------------ controllers
CONTROLLERS = [
    Row(
        "k1=None",
        lambda: backstepping(k1=None),
        TypeError,
        r"BuiltinController\.k1: expected a number, vector or matrix \(1/s\), got None",
    ),
    Row(
        "k1=complex",
        lambda: backstepping(k1=2j),
        TypeError,
        r"BuiltinController\.k1: expected real numbers \(1/s\), got complex",
    ),
    Row(
        "k1=[complex]",
        lambda: backstepping(k1=[2 + 1j, 2.0]),
        TypeError,
        r"BuiltinController\.k1: expected real numbers \(1/s\), got complex",
    ),
    Row(
        "k1=str",
        lambda: backstepping(k1="2"),
        TypeError,
        r"BuiltinController\.k1: expected a number, vector or matrix, got '2'",
    ),
    Row(
        "k1=[1,'a']",
        lambda: backstepping(k1=[1, "a"]),
        TypeError,
        r"BuiltinController\.k1: expected a number, vector or matrix \(1/s\), got strings",
    ),
    Row(
        "k1=[None, 1]",
        lambda: backstepping(k1=[None, 1.0]),
        TypeError,
        r"BuiltinController\.k1: .*got an entry None",
    ),
    Row(
        "k2 negative",
        lambda: backstepping(k2=[-1.0, 2.0]),
        ParameterError,
        r"BuiltinController\.k2 must be symmetric positive definite \(1/s\) \(min eigenvalue -1\)",
    ),
    Row(
        "k2 not symmetric",
        lambda: backstepping(k2=[[1.0, 0.5], [0.0, 1.0]]),
        ParameterError,
        r"BuiltinController\.k2 must be symmetric positive definite, got",
    ),
    Row(
        "k1 ragged",
        lambda: backstepping(k1=[[1.0, 0.0], [1.0]]),
        TypeError,
        r"BuiltinController\.k1: .*got a ragged sequence",
    ),
    Row(
        "alpha=1",
        lambda: backstepping(alpha=[1.0, 0.5]),
        ParameterError,
        r"alpha must satisfy -1 < alpha < 1 for every entry \(dimensionless\), got \[1\.0, 0\.5\]",
    ),
    Row(
        "alpha=None",
        lambda: backstepping(alpha=None),
        TypeError,
        r"BuiltinController\.alpha: expected an array of numbers .*got None",
    ),
    Row(
        "alpha=str",
        lambda: backstepping(alpha="0.9"),
        TypeError,
        r"BuiltinController\.alpha: expected an array of numbers .*got str",
    ),
    Row(
        "Ts=0",
        lambda: backstepping(sample_period=0.0),
        ParameterError,
        r"BuiltinController\.sample_period must be positive and finite \(s\), got 0\.0",
    ),
    Row(
        "Ts=str",
        lambda: backstepping(sample_period="0.01"),
        TypeError,
        r"BuiltinController\.sample_period: expected a real number \(s\), got str",
    ),
    Row(
        "Ts=None",
        lambda: backstepping(sample_period=None),
        TypeError,
        r"BuiltinController\.sample_period: expected a real number \(s\), got None",
    ),
    Row(
        "torque_limit=0",
        lambda: backstepping(torque_limit=0.0),
        ParameterError,
        r"BuiltinController\.torque_limit must be positive and finite \(N·m\), got 0\.0",
    ),
    Row(
        "torque_limit=None",
        lambda: backstepping(torque_limit=None),
        TypeError,
        r"BuiltinController\.torque_limit: expected a real number \(N·m\), got None",
    ),
    Row(
        "torque_limit=complex",
        lambda: backstepping(torque_limit=1j),
        TypeError,
        r"torque_limit: expected a real number \(N·m\), got complex",
    ),
    Row(
        "compensation typo",
        lambda: flexarm.control.BuiltinController(arm(), compensation="nnn", **ctrl_kw()),
        ParameterError,
        r"unknown BuiltinController\.compensation 'nnn'; valid: nn, observer, none, model",
    ),
    Row(
        "input_gain=int",
        lambda: backstepping(input_gain=1),
        TypeError,
        r"BuiltinController\.input_gain must be a string, one of io, rigid",
    ),
    Row(
        "observer without k_d2",
        lambda: flexarm.control.BuiltinController(arm(), compensation="observer", **ctrl_kw()),
        ParameterError,
        r"compensation='observer' needs k_d2 \(1/s\)",
    ),
    Row(
        "k_d2*Ts>=2",
        lambda: observer_control(arm(), k_d2=[300.0, 300.0], **ctrl_kw(sample_period=0.01)),
        ParameterError,
        r"observer gain k_d2\*Ts = 3 >= 2: discrete \(forward-Euler\) observer unstable",
    ),
    Row(
        "beta*Ts>=2",
        lambda: composite(sample_period=0.01, nn=NNParams(beta=250.0)),
        ParameterError,
        r"NNParams\.beta\*Ts = 2\.5 >= 2 \(beta = 250 1/s, Ts = 0\.01 s\): the forward-Euler update of x̂2 is unstable",
    ),
    Row(
        "gamma*xi*Ts>=2",
        lambda: composite(sample_period=0.01, nn=NNParams(gamma=500.0, xi=0.5)),
        ParameterError,
        r"NNParams\.gamma\*xi\*Ts = 2\.5 >= 2: the forward-Euler weight update is unstable",
    ),
    Row(
        "NNParams beta=0",
        lambda: NNParams(beta=0.0),
        ParameterError,
        r"NNParams\.beta must be positive and finite \(1/s\), got 0\.0",
    ),
    Row(
        "NNParams beta=None",
        lambda: NNParams(beta=None),
        TypeError,
        r"NNParams\.beta: expected a real number \(1/s\), got None",
    ),
    Row(
        "NNParams gamma_z<0",
        lambda: NNParams(gamma_z=-1.0),
        ParameterError,
        r"NNParams\.gamma_z must be >= 0 and finite",
    ),
    Row(
        "NNParams network=str",
        lambda: NNParams(network="rbf"),
        TypeError,
        r"NNParams\.network must be an RBFNetwork",
    ),
    Row(
        "nn=dict",
        lambda: flexarm.control.BuiltinController(
            arm(), compensation="nn", nn={"beta": 1}, **ctrl_kw()
        ),
        TypeError,
        r"BuiltinController: nn must be an NNParams, got dict",
    ),
    Row(
        "RBF network for 3 links",
        lambda: composite(nn=NNParams(network=RBFNetwork(n=3, centers=np.zeros((2, 6))))),
        ParameterError,
        r"the RBF network is for 3 links, the arm has 2",
    ),
    Row(
        "RBF width=0",
        lambda: RBFNetwork(width=0.0),
        ParameterError,
        r"RBFNetwork\.width must be positive and finite \(scaled units\), got 0\.0",
    ),
    Row(
        "RBF centers typo",
        lambda: RBFNetwork(centers="grid4"),
        ParameterError,
        r"unknown RBFNetwork\.centers 'grid4'; valid: grid3 or an array",
    ),
    Row(
        "RBF centers dimension",
        lambda: RBFNetwork(centers=np.zeros((3, 3))),
        DimensionError,
        r"RBFNetwork: centers have dimension 3, input has 4",
    ),
    Row(
        "RBF centers strings",
        lambda: RBFNetwork(centers=[["a", "b", "c", "d"]]),
        TypeError,
        r"RBFNetwork\.centers: expected an array \(scaled units\), got strings",
    ),
    Row(
        "RBF input typo",
        lambda: RBFNetwork(input="y"),
        ParameterError,
        r"unknown RBFNetwork\.input 'y'; valid: y_ydot, e1_e2",
    ),
    Row(
        "InternalGains str",
        lambda: InternalGains("printed", "printed"),
        TypeError,
        r"InternalGains\.k_delta: expected a matrix \(N·m per m\), got str",
    ),
    Row(
        "InternalGains shapes",
        lambda: InternalGains(np.zeros((2, 4)), np.zeros((2, 3))),
        DimensionError,
        r"k_delta \(2, 4\) and k_delta_dot \(2, 3\) must be equal 2-D shapes",
    ),
    Row(
        "InternalGains nan",
        lambda: InternalGains(np.full((2, 4), np.nan), np.zeros((2, 4))),
        ParameterError,
        r"InternalGains\.k_delta must be finite",
    ),
    Row(
        "InternalGains for another arm",
        lambda: backstepping(internal=InternalGains(np.zeros((2, 2)), np.zeros((2, 2)))),
        DimensionError,
        r"gains must have shape \(2, 4\) for this arm, got \(2, 2\)",
    ),
    Row(
        "internal=str",
        lambda: backstepping(internal="printed"),
        TypeError,
        r"BuiltinController: internal must be an InternalGains or None, got str",
    ),
    Row(
        "sampled below 2x the 42 Hz mode",
        lambda: backstepping(sample_period=0.05),
        UserWarning,
        r"sampling frequency 20 Hz \(Ts = 0\.05 s\) is below 2x the fastest flexible mode in the loop \(42\.39 Hz",
    ),
    Row(
        "3 modes at 100 Hz",
        lambda: no_observer(
            FlexibleArm(flexarm.paper_arm(n_modes=3)), **ctrl_kw(sample_period=0.01)
        ),
        UserWarning,
        r"sampling frequency 100 Hz .*fastest flexible mode in the loop \(149\.3 Hz",
    ),
    Row(
        "JointPD kp<0",
        lambda: JointPD(arm(), sample_period=0.001, kp=-1.0, kd=1.0),
        ParameterError,
        r"JointPD\.kp must be symmetric positive definite \(N·m/rad\)",
    ),
    Row(
        "JointPD kd=None",
        lambda: JointPD(arm(), sample_period=0.001, kp=1.0, kd=None),
        TypeError,
        r"JointPD\.kd: expected a number, vector or matrix \(N·m·s/rad\), got None",
    ),
    Row(
        "reference amplitude str",
        lambda: SinusoidalReference(amplitude="1.0", frequency=1.0),
        TypeError,
        r"SinusoidalReference\.amplitude: expected an array of numbers \(rad\), got str '1\.0'",
    ),
    Row(
        "reference amplitude strings",
        lambda: SinusoidalReference(amplitude=["a", "b"], frequency=1.0),
        TypeError,
        r"SinusoidalReference\.amplitude: expected an array of numbers \(rad\), got strings",
    ),
    Row(
        "reference amplitude None",
        lambda: SinusoidalReference(amplitude=None, frequency=1.0),
        TypeError,
        r"SinusoidalReference\.amplitude: expected an array of numbers \(rad\), got None",
    ),
    Row(
        "reference amplitude complex",
        lambda: SinusoidalReference(amplitude=[1j, 1.0], frequency=1.0),
        TypeError,
        r"SinusoidalReference\.amplitude: expected real numbers \(rad\), got complex",
    ),
    Row(
        "reference amplitude nan",
        lambda: SinusoidalReference(amplitude=[math.nan, 1.0], frequency=1.0),
        ParameterError,
        r"all components of SinusoidalReference\.amplitude must be finite",
    ),
    Row(
        "reference frequency<0",
        lambda: SinusoidalReference(amplitude=1.0, frequency=-1.0),
        ParameterError,
        r"SinusoidalReference\.frequency must be >= 0 \(Hz\)",
    ),
    Row(
        "reference phase str",
        lambda: SinusoidalReference(amplitude=1.0, frequency=1.0, phase="0"),
        TypeError,
        r"SinusoidalReference\.phase: expected an array of numbers \(rad\), got str",
    ),
    Row(
        "reference offset shape",
        lambda: SinusoidalReference(amplitude=[1.0, 1.0], frequency=1.0, offset=[0.0, 0.0, 0.0]),
        DimensionError,
        r"SinusoidalReference\.offset must have shape \(2,\), got shape \(3,\)",
    ),
    Row(
        "reference amplitude in degrees",
        lambda: SinusoidalReference(amplitude=[90.0, 90.0], frequency=1.0),
        UserWarning,
        r"SinusoidalReference\.amplitude: angles are in radians; got 90 \(did you pass degrees\? 90 deg = 1\.571 rad\)",
    ),
    Row(
        "reference offset in degrees",
        lambda: SinusoidalReference(amplitude=[0.0, 0.0], frequency=0.0, offset=[0.0, 90.0]),
        UserWarning,
        r"SinusoidalReference\.offset: angles are in radians; got 90 \(did you pass degrees\?",
    ),
    Row(
        "place_poles damping>=1",
        lambda: place_internal_poles(arm(), damping_ratio=1.5),
        ParameterError,
        r"place_internal_poles\.damping_ratio must be < 1, got 1\.5",
    ),
]

# -------------------------------------------------------------------------- simulator
SIMULATOR = [
    Row(
        "t_final=0",
        lambda: sim(t_final=0.0),
        ParameterError,
        r"simulate\.t_final must be positive and finite \(s\), got 0\.0",
    ),
    Row(
        "t_final<Ts",
        lambda: sim(t_final=0.0005),
        ParameterError,
        r"t_final must be >= Ts \(s\), got t_final=0\.0005, Ts=0\.001",
    ),
    Row(
        "t_final/Ts not integer",
        lambda: sim(t_final=0.0105),
        ParameterError,
        r"t_final/Ts must be an integer, got 10\.5",
    ),
    Row(
        "t_final=str",
        lambda: sim(t_final="1"),
        TypeError,
        r"simulate\.t_final: expected a real number \(s\), got str",
    ),
    Row(
        "dt>Ts",
        lambda: sim(dt=0.002),
        ParameterError,
        r"dt must satisfy 0 < dt <= Ts \(s\), got dt=0\.002, Ts=0\.001",
    ),
    Row(
        "dt=-1",
        lambda: sim(dt=-1.0),
        ParameterError,
        r"simulate\.dt must be positive and finite \(s\)",
    ),
    Row(
        "Ts/dt=7.69",
        lambda: sim(dt=0.001 / 7.69),
        ParameterError,
        r"Ts must be an integer multiple of dt \(Ts/dt = 7\.69; Ts=0\.001 s, dt=0\.00013",
    ),
    Row(
        "Ts/dt=3.0000003",
        lambda: sim(dt=0.001 / 3.0000003),
        ParameterError,
        r"Ts must be an integer multiple of dt \(Ts/dt = 3\.0000003; Ts=0\.001 s",
    ),
    Row(
        "x0 shape",
        lambda: sim(x0=np.zeros(11)),
        DimensionError,
        r"simulate\.x0 must have shape \(12,\), got shape \(11,\)",
    ),
    Row(
        "x0 nan",
        lambda: sim(x0=np.full(12, np.nan)),
        ParameterError,
        r"all components of simulate\.x0 must be finite",
    ),
    Row(
        "x0 None entries",
        lambda: sim(x0=[None] * 12),
        TypeError,
        r"simulate\.x0: .*got an entry None",
    ),
    Row(
        "x0 in degrees",
        lambda: sim(x0=np.r_[90.0, 0.0, np.zeros(10)], t_final=0.001),
        UserWarning,
        r"angles are in radians; got 90 \(did you pass degrees\? 90 deg = 1\.571 rad\)",
    ),
    Row(
        "integrator typo",
        lambda: sim(integrator="rk5"),
        ParameterError,
        r"unknown simulate\.integrator 'rk5'; valid: rk4, solve_ivp",
    ),
    Row(
        "on_divergence typo",
        lambda: sim(on_divergence="warn"),
        ParameterError,
        r"unknown simulate\.on_divergence 'warn'; valid: return, raise",
    ),
    Row(
        "max_state=0",
        lambda: sim(max_state=0.0),
        ParameterError,
        r"simulate\.max_state must be positive and finite",
    ),
    Row(
        "arm=str",
        lambda: simulate("arm", ctrl(), t_final=0.001),
        TypeError,
        r"ClosedLoop: arm must be a FlexibleArm, got str",
    ),
    Row(
        "controller=str",
        lambda: simulate(arm(), "pd", t_final=0.001),
        TypeError,
        r"ClosedLoop: controller needs sample_period, init_state and update",
    ),
    Row("unknown keyword", lambda: sim(Ts=0.001), TypeError, r"unexpected keyword argument 'Ts'"),
    Row(
        "reference with 1 output",
        lambda: sim(reference=SinusoidalReference.paper(1)),
        ParameterError,
        r"reference has 1 outputs, the arm has 2 links",
    ),
    Row(
        "reference wrong shape",
        lambda: sim(reference=lambda t: (np.zeros(3), np.zeros(2), np.zeros(2))),
        ParameterError,
        r"reference returned y_r of shape \(3,\), expected \(2,\)",
    ),
    Row(
        "reference returns nan",
        lambda: sim(reference=lambda t: (np.full(2, np.nan), np.zeros(2), np.zeros(2))),
        ParameterError,
        r"reference: y_r\(0\) must be finite \(rad\), got \[nan nan\]",
    ),
    Row(
        "reference=str",
        lambda: sim(reference="paper"),
        TypeError,
        r"simulate: reference must be a SinusoidalReference, a TabulatedReference or a callable .*got str 'paper'",
    ),
    Row(
        "python torque wrong shape",
        lambda: sim(controller=PyCtrl(lambda t: (np.zeros(3), None, {}))),
        ControllerError,
        r"PyCtrl returned a torque of shape \(3,\) at t=0 s, expected \(2,\)",
    ),
    Row(
        "python torque nan",
        lambda: diverges(controller=PyCtrl(lambda t: (np.full(2, np.nan), None, {}))),
        RuntimeError,
        r"diverged at t=0 s in component u: controller PyCtrl returned a non-finite torque",
    ),
    # -- the simulator core (lead): tolerances of the adaptive path; none may hang
    Row(
        "rtol=nan",
        lambda: ivp(rtol=math.nan),
        ParameterError,
        r"simulate: rtol must be finite with 0 < rtol <= 0\.1, got rtol=nan",
        (pytest.mark.timeout(10),),
    ),
    Row(
        "atol=nan",
        lambda: ivp(atol=math.nan),
        ParameterError,
        r"simulate: atol must be finite with 0 <= atol <= 1, got atol=nan",
        (pytest.mark.timeout(10),),
    ),
    Row(
        "rtol=inf",
        lambda: ivp(rtol=math.inf),
        ParameterError,
        r"simulate: rtol must be finite with 0 < rtol <= 0\.1, got rtol=inf",
        (pytest.mark.timeout(10),),
    ),
    Row(
        "rtol=10",
        lambda: ivp(rtol=10.0),
        ParameterError,
        r"simulate: rtol must be finite with 0 < rtol <= 0\.1, got rtol=10\.0",
    ),
    Row(
        "atol=inf",
        lambda: ivp(atol=math.inf),
        ParameterError,
        r"simulate: atol must be finite with 0 <= atol <= 1, got atol=inf",
    ),
    Row(
        "atol=-1",
        lambda: ivp(atol=-1.0),
        ParameterError,
        r"simulate: atol must be finite with 0 <= atol <= 1, got atol=-1\.0",
    ),
    Row(
        "rtol=str",
        lambda: ivp(rtol="1e-6"),
        TypeError,
        r"simulate\.rtol: expected a real number \(dimensionless\), got str '1e-6'",
    ),
    # -- divergence reasons told apart (lead)
    Row(
        "python controller returns strings",
        lambda: sim(controller=PyCtrl(lambda t: (["a", "b"], None, {}))),
        ControllerError,
        r"PyCtrl returned a torque that is not numbers \(N·m\): \['a', 'b'\] at t=0 s",
    ),
    Row(
        "python controller returns two values",
        lambda: sim(controller=PyCtrl(lambda t: (np.zeros(2), None))),
        ControllerError,
        r"PyCtrl\.update must return \(u, new_state, diagnostics\), got 2 values at t=0 s",
    ),
    Row(
        "python controller returns 1e300",
        lambda: diverges(controller=PyCtrl(lambda t: (np.full(2, 1e300), None, {}))),
        RuntimeError,
        r"diverged at t=0\.001 s in component x: state became non-finite inside an RK4 stage",
    ),
    Row(
        "overflow in an RK4 stage",
        lambda: diverges(x0=np.r_[np.zeros(6), 1e160, np.zeros(5)], max_state=1e300),
        RuntimeError,
        r"diverged at t=0\.001 s in component x: state became non-finite inside an RK4 stage \(overflow\)",
    ),
    Row(
        "infinite reference",
        lambda: diverges(
            x0=np.zeros(12),
            reference=lambda: SinusoidalReference(amplitude=[1e300, 1e300], frequency=[1e10, 1e10]),
        ),
        RuntimeError,
        r"diverged at t=0 s in component y_r: reference returned a non-finite value",
    ),
]


# -------------------------------------------------------------------------- scenarios
def scenario_file(text: str | bytes, name: str = "s.toml") -> Path:
    folder = Path(os.environ["FLEXARM_BAD_INPUT_TMP"])
    path = folder / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def scen(text, **over):
    return load_scenario(scenario_file(text), over or None)


def builtin(**over):
    return load_scenario("feasible-case2", over)


SCENARIOS = [
    Row(
        "name ../../x in the file",
        lambda: scen('name = "../../x"\n'),
        ParameterError,
        r"scenario name '\.\./\.\./x' \(.*s\.toml\) is not a safe folder name",
    ),
    Row(
        "name absolute",
        lambda: builtin(name="/tmp/x"),
        ParameterError,
        r"scenario name '/tmp/x' .*no path separator, '\.\.' or absolute path",
    ),
    Row(
        "name with separator",
        lambda: builtin(name="a/b"),
        ParameterError,
        r"scenario name 'a/b' .*is not a safe folder name",
    ),
    Row(
        "name ..",
        lambda: builtin(name=".."),
        ParameterError,
        r"scenario name '\.\.' .*is not a safe folder name",
    ),
    Row(
        "name with a space",
        lambda: builtin(name="my run"),
        ParameterError,
        r"scenario name 'my run' .*letters, digits",
    ),
    Row(
        "name backslash", lambda: builtin(name="a\\b"), ParameterError, r"is not a safe folder name"
    ),
    Row(
        "name hidden",
        lambda: builtin(name=".hidden"),
        ParameterError,
        r"start with a letter or digit",
    ),
    Row(
        "name is a number",
        lambda: scen("name = 5\n"),
        ParameterError,
        r"scenario key name must be a string, got 5",
    ),
    Row(
        "file stem unsafe",
        lambda: load_scenario(scenario_file("case = 1\n", "my run.toml")),
        ParameterError,
        r"scenario name 'my run' \(.*my run\.toml\) is not a safe folder name.*set name =",
    ),
    Row(
        "[simulation] table",
        lambda: scen("[simulation]\nt_final = 1.0\n"),
        ParameterError,
        r"unknown key 'simulation' in scenario; did you mean 'sim'\?",
    ),
    Row(
        "[controler] table",
        lambda: scen("[controler]\nk1 = 1.0\n"),
        ParameterError,
        r"unknown key 'controler' in scenario; did you mean 'controller'\?",
    ),
    Row(
        "[sim.solver] table",
        lambda: scen("[sim.integrater]\nname = 1\n"),
        ParameterError,
        r"unknown key 'integrater' in sim",
    ),
    Row(
        "scalar key typo",
        lambda: scen('titel = "x"\n'),
        ParameterError,
        r"unknown key 'titel' in scenario; did you mean 'title'\?",
    ),
    Row(
        "nested key typo",
        lambda: scen("[controller.nn]\nbta = 1.0\n"),
        ParameterError,
        r"unknown key 'bta' in controller\.nn; did you mean 'beta'\?",
    ),
    Row("sim = 5", lambda: scen("sim = 5\n"), ParameterError, r"scenario key sim must be a table"),
    Row(
        "--set k1=[1,'a']",
        lambda: builtin(**{"controller.k1": "[1,'a']"}),
        ParameterError,
        r"scenario key controller\.k1 must be a list of numbers, got entry 'a' in \[1, 'a'\]",
    ),
    Row(
        "--set k1=[true,1]",
        lambda: builtin(**{"controller.k1": "[true, 1]"}),
        ParameterError,
        r"scenario key controller\.k1 must be a list of numbers, got entry True",
    ),
    Row(
        "--set joints=[1.5]",
        lambda: builtin(**{"disturbance.joints": "[1.5]"}),
        ParameterError,
        r"scenario key disturbance\.joints must be a list of integers, got entry 1\.5",
    ),
    Row(
        "departures of numbers",
        lambda: scen("departures = [1]\n"),
        ParameterError,
        r"scenario key departures must be a list of strings, got entry 1",
    ),
    Row(
        "--set t_final=abc",
        lambda: builtin(**{"sim.t_final": "abc"}),
        ParameterError,
        r"scenario key sim\.t_final: cannot parse 'abc' as a TOML value",
    ),
    Row(
        "--set t_final=[1]",
        lambda: builtin(**{"sim.t_final": "[1]"}),
        ParameterError,
        r"scenario key sim\.t_final must be a number, got \[1\]",
    ),
    Row(
        "--set case=1.5",
        lambda: builtin(case="1.5"),
        ParameterError,
        r"scenario key case must be an integer, got 1\.5",
    ),
    Row(
        "--set literal=1",
        lambda: builtin(literal="1"),
        ParameterError,
        r"scenario key literal must be true or false, got 1",
    ),
    Row(
        "--set input_gain=1",
        lambda: builtin(**{"controller.input_gain": 1}),
        ParameterError,
        r"scenario key controller\.input_gain must be a string, got 1",
    ),
    Row(
        "ambiguous key",
        lambda: builtin(amplitude="0.1"),
        ParameterError,
        r"ambiguous scenario key 'amplitude'; use one of reference\.amplitude, disturbance\.amplitude",
    ),
    Row(
        "unknown --set key",
        lambda: builtin(**{"sim.t_finl": "1"}),
        ParameterError,
        r"unknown scenario key 'sim\.t_finl'; did you mean 'sim\.t_final'\?",
    ),
    Row("case=3", lambda: scen("case = 3\n"), ParameterError, r"case must be 1 or 2, got 3"),
    Row(
        "expect typo",
        lambda: scen('expect = "diverged"\n'),
        ParameterError,
        r"unknown expect 'diverged'; valid: close, diverge",
    ),
    Row(
        "non-UTF-8 file",
        lambda: load_scenario(scenario_file(b'title = "caf\xe9"\n')),
        ParameterError,
        r"scenario file .*s\.toml is not valid UTF-8 text \(byte 12: invalid continuation byte\); TOML files must be UTF-8",
    ),
    Row(
        "missing file",
        lambda: load_scenario(Path(os.environ["FLEXARM_BAD_INPUT_TMP"]) / "nope.toml"),
        ParameterError,
        r"scenario file .*nope\.toml does not exist",
    ),
    Row(
        "folder named .toml",
        lambda: load_scenario(Path(os.environ["FLEXARM_BAD_INPUT_TMP"])),
        ParameterError,
        r"unknown scenario .*or give the path of a \.toml file",
    ),
    Row(
        "invalid TOML",
        lambda: scen("case = = 1\n"),
        ParameterError,
        r"scenario .*s\.toml: invalid TOML",
    ),
    Row(
        "unknown scenario name",
        lambda: load_scenario("paper-cas1"),
        ParameterError,
        r"unknown scenario 'paper-cas1'; did you mean 'paper-case1'\?",
    ),
    Row(
        "unknown arm preset",
        lambda: build(builtin(**{"arm.preset": "ur5"})),
        ParameterError,
        r"unknown arm\.preset 'ur5'; valid: paper, deluca_siciliano",
    ),
    Row(
        "unknown internal mode",
        lambda: build(builtin(**{"controller.internal.mode": "lqr"})),
        ParameterError,
        r"unknown controller\.internal\.mode 'lqr'; valid: printed, pole_placement, none",
    ),
    Row(
        "printed gains on 3 modes",
        lambda: build(builtin(**{"arm.n_modes": 3})),
        ParameterError,
        r"controller\.internal\.mode = 'printed' needs 2 links with 2 modes each",
    ),
    Row(
        "gravity<0 in scenario",
        lambda: build(builtin(**{"arm.gravity": -9.81})),
        ParameterError,
        r"ArmParams\.gravity must be >= 0",
    ),
    Row(
        "reference amplitude 90 in scenario",
        lambda: build(builtin(**{"reference.amplitude": 90})),
        UserWarning,
        r"did you pass degrees\? 90 deg = 1\.571 rad",
    ),
]


@pytest.fixture(autouse=True)
def _scratch(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXARM_BAD_INPUT_TMP", str(tmp_path))
    (tmp_path / "folder.toml").mkdir()


SCENARIOS.append(
    Row(
        "folder with a .toml name",
        lambda: load_scenario(Path(os.environ["FLEXARM_BAD_INPUT_TMP"]) / "folder.toml"),
        ParameterError,
        r"scenario file .*folder\.toml is a folder, not a file",
    )
)


# -------------------------------------------------------------------------------- CLI
@dataclasses.dataclass(frozen=True)
class CliRow:
    """``flexarm ARGV`` (with --out in a fresh folder) exits ``rc`` with stderr matching."""

    id: str
    argv: tuple[str, ...]
    rc: int
    match: str
    prepare: Callable[[Path], None] | None = None

    def param(self):
        return pytest.param(self, id=self.id)


def _stale(out: Path) -> None:
    (out / "feasible-case2").mkdir(parents=True)
    (out / "feasible-case2" / "analysis.txt").write_text("from another run\n", encoding="utf-8")


QUICK = ("--no-figures", "--no-analysis", "--set", "sim.t_final=0.002")
CLI = [
    CliRow(
        "--gif with --no-figures",
        ("run", "feasible-case2", "--gif", "--no-figures"),
        2,
        r"--gif draws a figure: it cannot be combined with --no-figures",
    ),
    CliRow(
        "existing non-empty folder",
        ("run", "feasible-case2", *QUICK),
        2,
        r"output folder .*feasible-case2 exists and is not empty; pass --overwrite",
        _stale,
    ),
    CliRow(
        "reproduce into a non-empty folder",
        ("reproduce", "--no-progress"),
        2,
        r"output folder .* exists and is not empty; pass --overwrite",
        _stale,
    ),
    CliRow(
        "--set name=../../x",
        ("run", "feasible-case2", *QUICK, "--set", "name=../../x"),
        2,
        r"scenario name '\.\./\.\./x' .*is not a safe folder name",
    ),
    CliRow(
        "--set name=/abs",
        ("run", "feasible-case2", *QUICK, "--set", "name=/tmp/abs"),
        2,
        r"scenario name '/tmp/abs'",
    ),
    CliRow(
        "cli --set k1=[1,'a']",
        ("run", "feasible-case2", *QUICK, "--set", "controller.k1=[1,'a']"),
        2,
        r"scenario key controller\.k1 must be a list of numbers, got entry 'a'",
    ),
    CliRow(
        "missing scenario file",
        ("run", "nope.toml", *QUICK),
        2,
        r"scenario file nope\.toml does not exist",
    ),
    CliRow(
        "--set without =",
        ("run", "feasible-case2", "--set", "sim.t_final"),
        2,
        r"--set expects key=value, got 'sim\.t_final'",
    ),
    CliRow("unknown command", ("frobnicate",), 2, r"invalid choice: 'frobnicate'"),
    CliRow(
        "--points 0",
        ("analyze", "feasible-case2", "--points", "0"),
        2,
        r"--points must be an integer >= 1, got 0",
    ),
    CliRow(
        "diverged run expected to close",
        (
            "run",
            "paper-case1",
            "--no-figures",
            "--no-analysis",
            "--set",
            "sim.t_final=0.2",
            "--set",
            "expect=close",
        ),
        1,
        r"1|2 run\(s\) diverged in a scenario expected to close.*\n  paper-case1/composite: diverged at t=0\.1",
    ),
    CliRow(
        "literal scenario diverges as expected",
        ("run", "paper-case1", "--no-figures", "--no-analysis", "--set", "sim.t_final=0.2"),
        0,
        r"^$",
    ),
]


def run_cli(argv, capsys) -> tuple[int, str, str]:
    try:
        rc = main(list(argv))
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


@pytest.mark.parametrize("row", [r.param() for r in CLI])
def test_cli_row(row: CliRow, tmp_path, capsys):
    out = tmp_path / "out"
    if row.prepare:
        row.prepare(out)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    argv = [*row.argv]
    if row.argv[0] == "run":
        argv += ["--out", str(out)]
    elif row.argv[0] == "reproduce":
        argv += ["--out", str(out)]
    rc, _stdout, err = run_cli(argv, capsys)
    assert rc == row.rc, err
    assert re.search(row.match, err), err
    if rc == 2:  # a usage error writes nothing
        assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    leftovers = [p for p in tmp_path.rglob("*") if ".incomplete-" in p.name or p.suffix == ".tmp"]
    assert not leftovers


# ------------------------------------------------------------------------ result files
@functools.cache
def _result() -> SimulationResult:
    res = sim(t_final=0.005, metadata={"seed": 3})
    assert res.status == "ok" and len(res) == 6
    return res


def saved(tmp: Path, name: str = "run") -> Path:
    return _result().save(tmp / f"{name}.csv")


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines(keepends=True)


def truncate_at_line(p: Path) -> None:
    p.write_text("".join(_lines(p)[:-2]), encoding="utf-8")


def truncate_mid_line(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 40])


def delete_row(p: Path) -> None:
    lines = _lines(p)
    p.write_text("".join(lines[:3] + lines[4:]), encoding="utf-8")


def _edit_columns(p: Path, fn) -> None:
    rows = [line.rstrip("\n").split(",") for line in _lines(p)]
    p.write_text("".join(",".join(fn(r)) + "\n" for r in rows), encoding="utf-8")


def remove_column(p: Path) -> None:
    _edit_columns(p, lambda r: r[:3] + r[4:])


def swap_columns(p: Path) -> None:
    _edit_columns(p, lambda r: [r[0], r[2], r[1], *r[3:]])


def swap_columns_keep_header(p: Path) -> None:
    lines = _lines(p)
    body = [line.rstrip("\n").split(",") for line in lines[1:]]
    p.write_text(
        lines[0] + "".join(",".join([r[0], r[2], r[1], *r[3:]]) + "\n" for r in body),
        encoding="utf-8",
    )


def change_a_value(p: Path) -> None:
    lines = _lines(p)
    cells = lines[2].split(",")
    cells[1] = "0.125"
    lines[2] = ",".join(cells)
    p.write_text("".join(lines), encoding="utf-8")


def bad_utf8_csv(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:50] + b"\xff\xfe" + p.read_bytes()[52:])


def _json(p: Path) -> Path:
    return p.with_suffix(".json")


def json_of_another_run(p: Path) -> None:
    other = dataclasses.replace(_result(), metadata={"seed": 4})
    other.u = other.u + 1e-3
    other.save(p.parent / "other.csv")
    os.replace(p.parent / "other.json", _json(p))


def invalid_json(p: Path) -> None:
    _json(p).write_text('{"format": "flexarm-result-2", ', encoding="utf-8")


def json_not_object(p: Path) -> None:
    _json(p).write_text("[1, 2]", encoding="utf-8")


def bad_utf8_json(p: Path) -> None:
    _json(p).write_bytes(b'{"format": "\xff"}')


def _edit_meta(p: Path, fn) -> None:
    meta = json.loads(_json(p).read_text(encoding="utf-8"))
    fn(meta)
    _json(p).write_text(json.dumps(meta), encoding="utf-8")


def json_missing_status(p: Path) -> None:
    _edit_meta(p, lambda m: m.pop("status"))


def json_missing_data(p: Path) -> None:
    _edit_meta(p, lambda m: m.pop("data"))


def json_unknown_format(p: Path) -> None:
    _edit_meta(p, lambda m: m.update(format="flexarm-result-9"))


def json_bad_status(p: Path) -> None:
    _edit_meta(p, lambda m: m.update(status="fine"))


def legacy_with_text(p: Path) -> None:
    """A format-1 file (no checksum) with a word among the numbers."""
    _edit_meta(p, lambda m: (m.pop("data"), m.update(format="flexarm-result-1")))
    lines = _lines(p)
    lines[2] = "abc," + lines[2].split(",", 1)[1]
    p.write_text("".join(lines), encoding="utf-8")


def legacy_missing_column(p: Path) -> None:
    _edit_meta(p, lambda m: (m.pop("data"), m.update(format="flexarm-result-1")))
    _edit_columns(p, lambda r: [c for c, h in zip(r, _HEADER, strict=True) if h != "u[2]"])


_HEADER: list[str] = []


def delete_csv(p: Path) -> None:
    p.unlink()


def delete_json(p: Path) -> None:
    _json(p).unlink()


FILE_DAMAGE = [
    (truncate_at_line, r"run\.csv: the data do not match run\.json \(SHA-256"),
    (truncate_mid_line, r"run\.csv: the data do not match run\.json"),
    (delete_row, r"run\.csv: the data do not match run\.json"),
    (remove_column, r"run\.csv: the data do not match run\.json"),
    (swap_columns, r"run\.csv: the data do not match run\.json"),
    (swap_columns_keep_header, r"run\.csv: the data do not match"),
    (change_a_value, r"run\.csv: the data do not match"),
    (bad_utf8_csv, r"run\.csv: the data do not match"),
    (json_of_another_run, r"run\.csv: the data do not match run\.json .*belongs to another run"),
    (invalid_json, r"run\.json: invalid JSON"),
    (json_not_object, r"run\.json: expected a JSON object"),
    (bad_utf8_json, r"run\.json: not UTF-8 text \(byte 12\)"),
    (json_missing_status, r"run\.json: missing keys status"),
    (json_missing_data, r"run\.json: key 'data' \(rows, columns, sha256\) missing"),
    (json_unknown_format, r"run\.json: unknown format 'flexarm-result-9'"),
    (json_bad_status, r"run\.csv: inconsistent with run\.json: SimulationResult\.status must be"),
    (legacy_with_text, r"run\.csv: malformed data"),
    (legacy_missing_column, r"run\.csv: 1 columns for u, expected 2"),
    (delete_csv, r"run\.csv: file not found"),
    (delete_json, r"run\.json: file not found"),
]


@pytest.mark.parametrize("damage, match", FILE_DAMAGE, ids=[f.__name__ for f, _ in FILE_DAMAGE])
def test_damaged_result_file(damage, match, tmp_path):
    path = saved(tmp_path)
    _HEADER[:] = _lines(path)[0].rstrip("\n").split(",")
    SimulationResult.load(path)  # intact: loads
    damage(path)
    with pytest.raises(ResultFileError, match=match) as info:
        SimulationResult.load(path)
    assert str(tmp_path) in str(info.value)  # the message gives the file's path


def test_damaged_netcdf(tmp_path):
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    path = _result().save(tmp_path / "run.nc")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultFileError, match=r"run\.nc: cannot read NetCDF result"):
        SimulationResult.load(path)


# ----------------------------------------------------------------------------- tables
GROUPS = {
    "model": MODEL,
    "controllers": CONTROLLERS,
    "simulator": SIMULATOR,
    "scenarios": SCENARIOS,
}


@pytest.mark.parametrize("row", [r.param() for r in MODEL])
def test_model_row(row):
    run_row(row)


@pytest.mark.parametrize("row", [r.param() for r in CONTROLLERS])
def test_controller_row(row):
    run_row(row)


@pytest.mark.parametrize("row", [r.param() for r in SIMULATOR])
def test_simulator_row(row):
    run_row(row)


@pytest.mark.parametrize("row", [r.param() for r in SCENARIOS])
def test_scenario_row(row):
    run_row(row)


def test_catalogue_size():
    """The closing note of issue 9 quotes these counts; keep every id unique."""
    counts = {g: len(rows) for g, rows in GROUPS.items()}
    counts["cli"] = len(CLI)
    counts["files"] = len(FILE_DAMAGE) + 1
    ids = [r.id for rows in GROUPS.values() for r in rows] + [r.id for r in CLI]
    assert len(ids) == len(set(ids))
    assert sum(counts.values()) >= 100, counts


def test_builtin_scenarios_raise_no_warning():
    """The warnings above must not fire on the shipped configurations."""
    from flexarm.experiments.scenario import builtin_names

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in builtin_names():
            build(load_scenario(name))


def test_output_error_is_a_value_error():
    assert issubclass(OutputExistsError, ValueError) and issubclass(ResultFileError, ValueError)


def test_nonfinite_torque_alike_on_both_paths():
    """A non-finite torque of a built-in law gets the same answer whether the law runs in
    the compiled loop or is called back from Python (before the ClosedLoop rewrite: a
    diverged result on one path, a ControllerError on the other)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "did you pass degrees?": yes, deliberately absurd
        ref = SinusoidalReference(amplitude=[0.0, 0.0], frequency=[0.0, 0.0], offset=[1e308, 0.0])
    x0 = np.zeros(12)
    outcomes = []
    for compiled in (True, False):
        try:
            res = simulate(arm(), ctrl(), ref, t_final=0.002, x0=x0, compiled=compiled)
            outcomes.append(("diverged", res.status, res.message))
        except ControllerError as exc:
            outcomes.append(("raised", type(exc).__name__, str(exc)))
    assert outcomes[0] == outcomes[1]
