"""Scenario keys for every ArmParams / LinkParams field (issue 6, item 5)."""

from __future__ import annotations

import dataclasses

import pytest

from flexarm import deluca_siciliano_arm, paper_arm
from flexarm.errors import ParameterError
from flexarm.experiments.runner import arm_params
from flexarm.experiments.scenario import builtin_names, dump_toml, load_scenario


@pytest.mark.parametrize("name", builtin_names())
def test_unset_arm_keys_keep_the_preset(name):
    cfg = load_scenario(name)
    a = cfg["arm"]
    preset = {"paper": paper_arm, "deluca_siciliano": deluca_siciliano_arm}[a["preset"]]
    want = preset(n_modes=a["n_modes"], damping_ratio=a["damping_ratio"], gravity=a["gravity"])
    assert arm_params(cfg) == want
    assert "payload_mass" not in dump_toml(cfg)  # unset keys are not written


def test_every_field_can_be_set():
    ov = {
        "arm.payload_mass": "0.3",
        "arm.payload_inertia": "0.001",
        "arm.flexural_rigidity": "[10, 8]",  # per link
        "arm.hub_inertia": "0.2",  # a scalar applies to every link
        "arm.hub_mass": "[0.0, 2.0]",
        "arm.joint_damping": "0.01",
        "arm.damping_ratio": "[0.01, 0.03]",
        "arm.n_modes": "[2, 1]",
        "arm.link_mass": "[0.4, 0.6]",
    }
    p = arm_params(load_scenario("feasible-case1", ov))
    assert (p.payload_mass, p.payload_inertia) == (0.3, 0.001)
    assert [lk.flexural_rigidity for lk in p.links] == [10.0, 8.0]
    assert [lk.hub_inertia for lk in p.links] == [0.2, 0.2]
    assert [lk.hub_mass for lk in p.links] == [0.0, 2.0]
    assert [lk.joint_damping for lk in p.links] == [0.01, 0.01]
    assert [lk.damping_ratio for lk in p.links] == [0.01, 0.03]
    assert p.n_modes == (2, 1)
    assert [lk.mass for lk in p.links] == [0.4, 0.6]
    assert [lk.linear_density for lk in p.links] == [0.8, 1.2]  # l = 0.5 m


def test_length_keeps_the_linear_density_unless_a_mass_is_given():
    p = arm_params(load_scenario("paper-case1", {"arm.length": "0.6"}))
    assert [(lk.length, lk.linear_density) for lk in p.links] == [(0.6, 1.0)] * 2
    assert [lk.mass for lk in p.links] == pytest.approx([0.6, 0.6], rel=1e-15)
    p = arm_params(load_scenario("paper-case1", {"arm.length": "0.6", "arm.link_mass": "0.5"}))
    assert [lk.mass for lk in p.links] == [0.5, 0.5]
    p = arm_params(load_scenario("paper-case1", {"arm.linear_density": "2.0"}))
    assert [lk.mass for lk in p.links] == [1.0, 1.0]


def test_arm_keys_in_a_file_and_round_trip(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("case = 1\n[arm]\npayload_mass = 0.2\nflexural_rigidity = [12.0, 9.0]\n")
    cfg = load_scenario(f)
    again = tmp_path / "again.toml"
    again.write_text(dump_toml(cfg))
    assert arm_params(load_scenario(again)) == arm_params(cfg)
    assert arm_params(cfg) == dataclasses.replace(
        paper_arm(),
        payload_mass=0.2,
        links=tuple(
            dataclasses.replace(lk, flexural_rigidity=ei)
            for lk, ei in zip(paper_arm().links, (12.0, 9.0), strict=True)
        ),
    )


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("arm.payload_mas", "0.3", "did you mean 'arm.payload_mass'"),
        ("arm.payload_mass", "[0.1, 0.2]", "arm.payload_mass must be a number"),
        ("arm.flexural_rigidity", '"stiff"', "arm.flexural_rigidity must be a number"),
        ("arm.n_modes", "1.5", "arm.n_modes must be an integer"),
        ("arm.hub_inertia", "[]", "non-empty list"),
    ],
)
def test_bad_arm_keys_are_named_at_load(key, value, match):
    with pytest.raises(ParameterError, match=match):
        load_scenario("feasible-case1", {key: value})


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("arm.flexural_rigidity", "[1, 2, 3]", "arm.flexural_rigidity: expected 2 entries"),
        ("arm.payload_mass", "-0.1", r"payload_mass must be >= 0.*kg"),
        ("arm.flexural_rigidity", "0.0", r"EI must be positive.*N·m²"),
        ("arm.length", "-1", r"length must be positive.*m"),
        ("arm.link_mass", "0.4", None),  # consistent: fine
        ("arm.n_modes", "9", "n_modes"),
    ],
)
def test_bad_arm_values_are_named_at_build(key, value, match):
    cfg = load_scenario("feasible-case1", {key: value})
    if match is None:
        assert [lk.mass for lk in arm_params(cfg).links] == [0.4, 0.4]
        return
    with pytest.raises(ParameterError, match=match):
        arm_params(cfg)
