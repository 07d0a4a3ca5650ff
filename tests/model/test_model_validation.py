"""L0: bad inputs of the model layer (docs/verification.md §3.9, rows 1-14 and 25).

One test per row; each message must name the parameter, the constraint and the unit.
ValueError for bad values (flexarm's ParameterError/DimensionError subclass it), TypeError
for bad types (strings and bools are not numbers).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from reference.arms import general_params

import flexarm
from flexarm import ArmParams, FlexibleArm, LinkParams
from flexarm.errors import DimensionError
from flexarm.model import MAX_MODES, link_modes

GOOD = dict(
    length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_mass=0.29, hub_inertia=0.037
)
BAD_POSITIVE = [0.0, -0.5, math.nan, math.inf]
BAD_NONNEGATIVE = [-1e-3, math.nan, math.inf]


def link(**over):
    return LinkParams(**{**GOOD, **over})


@pytest.fixture(scope="module")
def arm():
    return FlexibleArm(general_params(2, 2))


# row 1
@pytest.mark.parametrize("bad", BAD_POSITIVE)
def test_row01_length(bad):
    with pytest.raises(ValueError, match=r"length must be positive and finite \(m\), got"):
        link(length=bad)
    with pytest.raises(
        ValueError, match=r"LinkParams\[2\]\.length must be positive and finite \(m\)"
    ):
        ArmParams.uniform(2, length=[0.7, bad], flexural_rigidity=3.1, linear_density=0.42)


# row 2
@pytest.mark.parametrize("bad", BAD_POSITIVE)
def test_row02_linear_density_and_mass(bad):
    with pytest.raises(ValueError, match=r"rho must be positive and finite \(kg/m\), got"):
        link(linear_density=bad)
    with pytest.raises(ValueError, match=r"mass must be positive and finite \(kg\), got"):
        LinkParams(length=0.7, flexural_rigidity=3.1, mass=bad)


def test_row02_mass_and_density_exclusive():
    with pytest.raises(
        ValueError, match=r"give exactly one of mass \(kg\) or linear_density \(kg/m\)"
    ):
        LinkParams(length=0.7, flexural_rigidity=3.1)
    with pytest.raises(
        ValueError, match=r"mass \(0\.5 kg\) and linear_density\*length .* disagree"
    ):
        LinkParams(length=0.7, flexural_rigidity=3.1, mass=0.5, linear_density=0.42)


# row 3
@pytest.mark.parametrize("bad", BAD_POSITIVE)
def test_row03_flexural_rigidity(bad):
    with pytest.raises(ValueError, match=r"EI must be positive and finite \(N·m²\), got"):
        link(flexural_rigidity=bad)


# row 4
@pytest.mark.parametrize("bad", BAD_NONNEGATIVE)
def test_row04_hub_inertia_and_mass(bad):
    with pytest.raises(ValueError, match=r"hub_inertia must be >= 0 and finite \(kg·m²\), got"):
        link(hub_inertia=bad)
    with pytest.raises(ValueError, match=r"hub_mass must be >= 0 and finite \(kg\), got"):
        link(hub_mass=bad)


# row 5
@pytest.mark.parametrize("bad", BAD_NONNEGATIVE)
def test_row05_payload_mass(bad):
    with pytest.raises(
        ValueError, match=r"ArmParams\.payload_mass must be >= 0 and finite \(kg\), got"
    ):
        ArmParams((link(),), payload_mass=bad)


# row 6
@pytest.mark.parametrize("bad", BAD_NONNEGATIVE)
def test_row06_payload_inertia(bad):
    with pytest.raises(
        ValueError, match=r"ArmParams\.payload_inertia must be >= 0 and finite \(kg·m²\)"
    ):
        ArmParams((link(),), payload_inertia=bad)


# rows 1-3, 5, 6, 10 for the public link_modes(length, rho, EI, tip_mass, tip_inertia, n_modes)
LINK_MODES_BAD = [
    (dict(tip_mass=-0.1), ValueError, r"tip_mass must be >= 0 and finite \(kg\)"),
    (dict(tip_mass=math.nan), ValueError, r"tip_mass must be >= 0 and finite \(kg\)"),
    (dict(tip_inertia=-0.001), ValueError, r"tip_inertia must be >= 0 and finite \(kg·m²\)"),
    (dict(length=-0.7), ValueError, r"length must be positive and finite \(m\)"),
    (dict(EI=math.nan), ValueError, r"EI must be positive and finite \(N·m²\)"),
    (dict(n_modes=-1), ValueError, r"n_modes must be an integer in \[0, 6\]"),
]


@pytest.mark.parametrize(
    ("over", "error", "pattern"),
    LINK_MODES_BAD,
    ids=["{}={}".format(*next(iter(c[0].items()))) for c in LINK_MODES_BAD],
)
def test_link_modes_validates_its_arguments(over, error, pattern):
    """link_modes() is public (flexarm.model.__all__) and takes the tip load directly.
    Regression: without validation a tip mass of −0.1 kg silently gave ω_1 = 61 rad/s, a NaN
    one a RuntimeError after a 20000-step scan, length −0.7 m a result, n_modes = −1 no modes."""
    args = {
        **dict(length=0.7, rho=0.42, EI=3.1, tip_mass=0.083, tip_inertia=0.0021, n_modes=2),
        **over,
    }
    with pytest.raises(error, match=pattern):
        link_modes(**args)


# row 7
@pytest.mark.parametrize("bad", BAD_NONNEGATIVE)
def test_row07_damping(bad):
    with pytest.raises(
        ValueError,
        match=r"damping_ratio must be >= 0 and finite \(dimensionless\) "
        r"\(negative damping injects energy\)",
    ):
        link(damping_ratio=bad)
    with pytest.raises(
        ValueError,
        match=r"joint_damping must be >= 0 and finite \(N·m·s/rad\) "
        r"\(negative damping injects energy\)",
    ):
        link(joint_damping=bad)


# row 8
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_row08_gravity(bad):
    with pytest.raises(
        ValueError, match=r"ArmParams\.gravity must be >= 0 and finite \(m/s²\) .*, got"
    ):
        ArmParams((link(),), gravity=bad)
    with pytest.raises(ValueError, match=r"gravity must be >= 0 and finite \(m/s²\)"):
        flexarm.paper_arm(gravity=bad)


# row 9
def test_row09_n_links():
    kw = dict(length=0.7, flexural_rigidity=3.1, linear_density=0.42)
    with pytest.raises(ValueError, match=r"n_links must be an integer >= 1, got 0"):
        ArmParams.uniform(0, **kw)
    with pytest.raises(ValueError, match=r"n_links must be an integer >= 1"):
        ArmParams(())
    for bad in (True, 1.5, "2"):
        with pytest.raises(TypeError, match=r"n_links must be an integer >= 1"):
            ArmParams.uniform(bad, **kw)
    with pytest.raises(TypeError, match=r"ArmParams\.links\[0\] must be a LinkParams"):
        ArmParams((1.0,))


# row 10
@pytest.mark.parametrize(
    ("bad", "error"),
    [
        (-1, ValueError),
        (MAX_MODES + 1, ValueError),
        (2.0, TypeError),
        (True, TypeError),
        ("2", TypeError),
    ],
)
def test_row10_n_modes(bad, error):
    with pytest.raises(error, match=rf"n_modes must be an integer in \[0, {MAX_MODES}\], got"):
        link(n_modes=bad)


# row 11
NUMERIC_FIELDS = [
    ("length", "m", "length"),
    ("flexural_rigidity", "N·m²", "EI"),
    ("linear_density", "kg/m", "rho"),
    ("hub_mass", "kg", "hub_mass"),
    ("hub_inertia", "kg·m²", "hub_inertia"),
    ("damping_ratio", "dimensionless", "damping_ratio"),
    ("joint_damping", "N·m·s/rad", "joint_damping"),
]


@pytest.mark.parametrize(("field", "unit", "name"), NUMERIC_FIELDS)
def test_row11_number_given_as_string_or_bool(field, unit, name):
    with pytest.raises(
        TypeError, match=rf"{name}: expected a real number \({unit}\), got str '0\.5'"
    ):
        link(**{field: "0.5"})
    with pytest.raises(TypeError, match=rf"{name}: expected a real number \({unit}\), got bool"):
        link(**{field: True})


@pytest.mark.parametrize(
    ("field", "unit"), [("payload_mass", "kg"), ("payload_inertia", "kg·m²"), ("gravity", "m/s²")]
)
def test_row11_arm_numbers_given_as_string(field, unit):
    with pytest.raises(
        TypeError, match=rf"ArmParams\.{field}: expected a real number \({unit}\), got str"
    ):
        ArmParams((link(),), **{field: "0.1"})


def test_row11_mass_as_string():
    with pytest.raises(TypeError, match=r"mass: expected a real number \(kg\), got str"):
        LinkParams(length=0.7, flexural_rigidity=3.1, mass="0.5")


def test_numpy_scalars_are_accepted():
    lk = LinkParams(
        length=np.float64(0.7),
        flexural_rigidity=np.float32(3.1),
        linear_density=np.array(0.42),
        n_modes=np.int64(2),
    )
    assert isinstance(lk.length, float) and lk.n_modes == 2


# row 12
def test_row12_per_link_list_of_wrong_length():
    with pytest.raises(
        ValueError, match=r"ArmParams\.length: expected 3 entries \(one per link\), got 2"
    ):
        ArmParams.uniform(3, length=[0.7, 0.45], flexural_rigidity=3.1, linear_density=0.42)
    with pytest.raises(
        ValueError, match=r"ArmParams\.hub_inertia: expected 2 entries \(one per link\), got 3"
    ):
        ArmParams.uniform(
            2, length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=[0.1, 0.1, 0.1]
        )


# row 13
def test_row13_unknown_inertia_option():
    params = general_params(1, 1)
    with pytest.raises(
        ValueError, match=r"unknown FlexibleArm\.inertia 'ful'; valid: first_order, full"
    ):
        FlexibleArm(params, inertia="ful")
    with pytest.raises(
        TypeError, match=r"FlexibleArm\.inertia must be a string, one of first_order, full"
    ):
        FlexibleArm(params, inertia=1)
    with pytest.raises(TypeError, match=r"params must be an ArmParams"):
        FlexibleArm(params.links[0])


def test_row13_unknown_joints_option(arm):
    with pytest.raises(
        ValueError, match=r"unknown FlexibleArm\.joints 'lock'; valid: locked, free"
    ):
        arm.natural_frequencies(joints="lock")


# row 14
def test_row14_link_without_mass_rejected():
    """A flexible link with zero mass (the row's example of a singular M) cannot be built."""
    with pytest.raises(ValueError, match=r"rho must be positive"):
        link(linear_density=0.0, n_modes=2)


def test_row14_singular_mass_matrix_at_rest_rejected(monkeypatch):
    """The constructor probes M at rest and refuses a singular one (forced here by patching
    the kernel, since validated parameters cannot produce it)."""
    from flexarm.model import arm as arm_module

    real = arm_module.kn.mass_matrix

    def singular(q, d):
        M = real(q, d)
        M[0, :] = 0.0
        M[:, 0] = 0.0
        return M

    monkeypatch.setattr(arm_module.kn, "mass_matrix", singular)
    with pytest.raises(ValueError, match=r"mass matrix is singular at rest"):
        FlexibleArm(general_params(2, 1))


def test_replace_revalidates():
    with pytest.raises(ValueError, match=r"length must be positive"):
        dataclasses.replace(link(), length=-1.0)


# row 25
@pytest.mark.parametrize("bad", [[1.0, 0.5], [0.5, -1.0], [1.5, 0.0], [-7.0, 0.2]])
def test_row25_alpha_outside_open_interval(arm, bad):
    pattern = (
        r"FlexibleArm\.alpha must satisfy -1 < alpha < 1 for every entry \(dimensionless\), got"
    )
    with pytest.raises(ValueError, match=pattern):
        arm.output_matrix(bad)
    with pytest.raises(ValueError, match=pattern):
        arm.zero_dynamics(bad)
    with pytest.raises(ValueError, match=pattern):
        arm.io_terms(np.zeros(arm.N), np.zeros(arm.N), bad)


def test_row25_alpha_nan_or_wrong_length(arm):
    with pytest.raises(ValueError, match=r"all components of FlexibleArm\.alpha must be finite"):
        arm.output_matrix([math.nan, 0.5])
    with pytest.raises(
        DimensionError, match=r"FlexibleArm\.alpha must have shape \(2,\), got shape \(3,\)"
    ):
        arm.output_matrix([0.1, 0.2, 0.3])


# state vectors (the model-layer part of rows 19-20)
def test_state_of_wrong_shape(arm):
    N = arm.N
    with pytest.raises(
        DimensionError, match=rf"FlexibleArm\.q must have shape \({N},\), got shape \({N - 1},\)"
    ):
        arm.mass_matrix(np.zeros(N - 1))
    with pytest.raises(DimensionError, match=rf"FlexibleArm\.qdot must have shape \({N},\)"):
        arm.bias_forces(np.zeros(N), np.zeros((N, 1)))
    with pytest.raises(
        DimensionError, match=r"FlexibleArm\.u must have shape \(2,\), got shape \(3,\)"
    ):
        arm.forward_dynamics(np.zeros(N), np.zeros(N), np.zeros(3))
    with pytest.raises(DimensionError, match=r"FlexibleArm\.f_d must have shape \(2,\)"):
        arm.forward_dynamics(np.zeros(N), np.zeros(N), np.zeros(2), np.zeros(1))
    with pytest.raises(DimensionError, match=r"FlexibleArm\.theta must have shape \(2,\)"):
        arm.natural_frequencies(theta=[0.0])
    with pytest.raises(
        TypeError, match=r"FlexibleArm\.q: expected an array of numbers \(rad, m\), got str"
    ):
        arm.mass_matrix("0")


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_state_not_finite(arm, bad):
    q = np.zeros(arm.N)
    q[3] = bad
    with pytest.raises(ValueError, match=r"all components of FlexibleArm\.q must be finite"):
        arm.mass_matrix(q)
    with pytest.raises(ValueError, match=r"all components of FlexibleArm\.qdot must be finite"):
        arm.bias_forces(np.zeros(arm.N), q)
    with pytest.raises(ValueError, match=r"all components of FlexibleArm\.u must be finite"):
        arm.forward_dynamics(np.zeros(arm.N), np.zeros(arm.N), [bad, 0.0])


def test_linearize_off_equilibrium():
    arm = FlexibleArm(general_params(2, 2, gravity=9.81))
    with pytest.raises(
        ValueError, match=r"q0 is not an equilibrium .* use FlexibleArm\.equilibrium"
    ):
        arm.linearize(np.zeros(arm.N))
