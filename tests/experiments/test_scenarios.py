"""Scenario files: loading, overrides, errors, building and running (guide §3.9 row 42; L6.28)."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm.control import BuiltinController
from flexarm.errors import ParameterError
from flexarm.experiments.runner import build, run_scenario
from flexarm.experiments.scenario import (
    RUNS,
    SCHEMA,
    builtin_names,
    dump_toml,
    leaf_paths,
    load_scenario,
    resolve_key,
)
from flexarm.sim import SimulationResult

NAMES = builtin_names()
REQUIRED = ("paper-case1", "paper-case2", "feasible-case1", "feasible-case2")


def test_builtin_names():
    assert set(REQUIRED) <= set(NAMES)
    assert NAMES == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_every_builtin_loads_and_builds(name):
    cfg = load_scenario(name)
    assert cfg["name"] == name and cfg["source"] == f"builtin:{name}"
    assert cfg["case"] in (1, 2)
    assert set(leaf_paths(cfg)) >= set(leaf_paths()) - {"source"}
    setup = build(cfg)
    assert tuple(setup.controllers) == RUNS[cfg["case"]]
    for ctrl in setup.controllers.values():
        assert isinstance(ctrl, BuiltinController)
        assert ctrl.sample_period == cfg["sim"]["sample_period"]
        np.testing.assert_array_equal(ctrl.alpha, cfg["controller"]["alpha"])
        np.testing.assert_array_equal(np.diag(ctrl.k1), cfg["controller"]["k1"])
        assert ctrl.input_gain == cfg["controller"]["input_gain"]
    # y_r = −amplitude·cos(2π f t)
    y0 = setup.reference(0.0)[0]
    np.testing.assert_allclose(
        y0, -np.broadcast_to(cfg["reference"]["amplitude"], (2,)), rtol=1e-15
    )
    assert setup.arm.n == 2 and setup.arm.n_modes == (cfg["arm"]["n_modes"],) * 2
    if cfg["case"] == 1:
        assert setup.controllers["composite"].nn.gamma_z == cfg["controller"]["nn"]["gamma_z"]
        assert setup.controllers["error"].nn.gamma_z == 0.0
    else:
        np.testing.assert_array_equal(
            np.diag(setup.controllers["observer"].k_d2), cfg["controller"]["observer"]["k_d2"]
        )
        assert setup.controllers["no_observer"].compensation == "none"


def test_literal_scenarios_are_the_printed_values():
    for name, case in (("paper-case1", 1), ("paper-case2", 2)):
        cfg = load_scenario(name)
        c = cfg["controller"]
        assert cfg["literal"] is True and cfg["case"] == case
        assert (
            c["alpha"] == [0.9, 0.81]
            and c["input_gain"] == "io"
            and c["internal"]["mode"] == "printed"
        )
        assert cfg["sim"]["sample_period"] == 0.01 and cfg["reference"]["amplitude"] == 1.0
        if case == 1:
            assert (c["k1"], c["k2"]) == ([6.0, 60.0], [1.0, 30.0])
            nn = c["nn"]
            assert (nn["beta"], nn["gamma"], nn["gamma_z"], nn["xi"]) == (10.0, 0.5, 10.0, 0.2)
        else:
            assert (c["k1"], c["k2"], c["observer"]["k_d2"]) == (
                [1.0, 20.0],
                [4.0, 40.0],
                [5.0, 5.0],
            )
            d = cfg["disturbance"]
            assert (d["offset"], d["amplitude"], d["omega"], d["joints"]) == (0.5, 0.5, 1.0, [1, 2])


def test_feasible_scenarios_are_spec_section_4():
    for name in ("feasible-case1", "feasible-case2"):
        cfg = load_scenario(name)
        c = cfg["controller"]
        assert cfg["literal"] is False and cfg["departures"]
        assert c["input_gain"] == "rigid" and c["k1"] == c["k2"] == [2.0, 2.0]
        assert cfg["sim"]["sample_period"] == 0.001 and cfg["reference"]["amplitude"] == 0.1
        assert cfg["arm"]["damping_ratio"] == 0.02 and cfg["sim"]["t_final"] == 10.0


# ---------------------------------------------------------------- overrides
def test_dotted_leaf_and_double_underscore_keys():
    assert load_scenario("paper-case1", {"sim.t_final": 0.5})["sim"]["t_final"] == 0.5
    assert load_scenario("paper-case1", {"t_final": 0.25})["sim"]["t_final"] == 0.25
    assert load_scenario("paper-case1", {"sim__t_final": 0.125})["sim"]["t_final"] == 0.125
    cfg = load_scenario("paper-case2", {"controller.observer.k_d2": [7.0, 8.0], "gamma_z": 3.0})
    assert (
        cfg["controller"]["observer"]["k_d2"] == [7.0, 8.0]
        and cfg["controller"]["nn"]["gamma_z"] == 3.0
    )
    assert resolve_key("k_d2") == "controller.observer.k_d2"
    assert resolve_key("internal.mode") == "controller.internal.mode"


def test_override_strings_are_parsed_as_toml():
    cfg = load_scenario(
        "paper-case1",
        {
            "sim.t_final": "0.5",
            "controller.k1": "[3, 4]",
            "controller.input_gain": "rigid",
            "torque_limit": "inf",
        },
    )
    assert cfg["sim"]["t_final"] == 0.5
    assert cfg["controller"]["k1"] == [3, 4]
    assert cfg["controller"]["input_gain"] == "rigid"
    assert cfg["controller"]["torque_limit"] == np.inf
    assert load_scenario("paper-case1", {"literal": "false"})["literal"] is False
    assert load_scenario("paper-case2", {"disturbance.joints": 1})["disturbance"]["joints"] == [1]


def test_overrides_do_not_leak_between_loads():
    load_scenario("paper-case1", {"sim.t_final": 0.5, "controller.k1": [3.0, 3.0]})
    cfg = load_scenario("paper-case1")
    assert cfg["sim"]["t_final"] == 10.0 and cfg["controller"]["k1"] == [6.0, 60.0]
    assert SCHEMA["sim"]["t_final"] == 10.0


@pytest.mark.parametrize(
    "key, near",
    [
        ("sim.t_finl", "sim.t_final"),
        ("t_finl", "t_final"),
        ("controller.k_1", "controller.k1"),
        ("sim.sample_perod", "sim.sample_period"),
    ],
)
def test_unknown_key_names_the_nearest(key, near):
    with pytest.raises(
        ParameterError,
        match=rf"unknown scenario key '{key}'; did you mean '{near}'\? \(valid: .*sim\.t_final",
    ):
        load_scenario("paper-case1", {key: 1.0})


@pytest.mark.parametrize(
    "leaf, paths",
    [
        ("amplitude", "reference.amplitude, disturbance.amplitude"),
        ("damping_ratio", "arm.damping_ratio, controller.internal.damping_ratio"),
    ],
)
def test_ambiguous_leaf_name(leaf, paths):
    with pytest.raises(
        ParameterError, match=rf"ambiguous scenario key '{leaf}'; use one of {paths}"
    ):
        load_scenario("paper-case1", {leaf: 0.5})


@pytest.mark.parametrize(
    "key, value, msg",
    [
        ("sim.t_final", True, "scenario key sim.t_final must be a number, got True"),
        ("sim.t_final", "abc", "scenario key sim.t_final: cannot parse 'abc' as a TOML value"),
        ("literal", 1, "scenario key literal must be true or false, got 1"),
        ("controller.k1", "x", "scenario key controller.k1: cannot parse 'x'"),
        ("controller.k1", "true", "scenario key controller.k1 must be a list, got True"),
    ],
)
def test_override_types(key, value, msg):
    with pytest.raises(ParameterError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        load_scenario("paper-case1", {key: value})


def test_unknown_scenario_lists_the_builtins():
    with pytest.raises(
        ParameterError,
        match=r"unknown scenario 'paper-cas1'; did you mean 'paper-case1'\? \(built-in: "
        + ", ".join(NAMES),
    ):
        load_scenario("paper-cas1")


def test_case_must_be_1_or_2():
    with pytest.raises(ParameterError, match="case must be 1 or 2, got 3"):
        load_scenario("paper-case1", {"case": 3})


# ------------------------------------------------------------------ TOML files
SMALL = """\
case = 2
title = "tiny"
[sim]
t_final = 0.05
sample_period = 0.001
[reference]
amplitude = 0.1
[controller]
input_gain = "rigid"
k1 = [2.0, 2.0]
k2 = [2.0, 2.0]
"""


def test_toml_file_path(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SMALL, encoding="utf-8")
    cfg = load_scenario(path)
    assert cfg["name"] == "tiny" and cfg["source"] == str(path) and cfg["title"] == "tiny"
    assert cfg["sim"]["dt"] == SCHEMA["sim"]["dt"]  # defaults filled in
    out = run_scenario(str(path))
    assert list(out) == ["observer", "no_observer"]
    assert all(r.status == "ok" and len(r) == 51 for r in out.values())
    assert out["observer"].metadata["scenario"] == "tiny"
    assert out["observer"].metadata["scenario_source"] == str(path)


@pytest.mark.parametrize(
    "text, msg",
    [
        (
            "case = 2\n[sim]\nt_fnal = 0.05\n",
            r"unknown key 't_fnal' in sim; did you mean 't_final'\?",
        ),
        ("case = 2\n[sm]\nt_final = 0.05\n", r"unknown key 'sm' in scenario; did you mean 'sim'\?"),
        ("case = 2\n[sim\n", r"invalid TOML"),
        ("case = 2\nsim = 3\n", r"scenario key sim must be a table"),
        (
            "[controller.nn]\nbta = 1.0\n",
            r"unknown key 'bta' in controller.nn; did you mean 'beta'\?",
        ),
    ],
)
def test_bad_toml_files(tmp_path, text, msg):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ParameterError, match=msg):
        load_scenario(path)


def test_missing_toml_file(tmp_path):
    with pytest.raises(ParameterError, match=r"scenario file .*nope\.toml does not exist"):
        load_scenario(tmp_path / "nope.toml")


@pytest.mark.parametrize("name", NAMES)
def test_dump_toml_round_trip(tmp_path, name):
    cfg = load_scenario(name, {"sim.t_final": 0.5, "controller.torque_limit": np.inf})
    path = tmp_path / "dumped.toml"
    path.write_text(dump_toml(cfg), encoding="utf-8")
    again = load_scenario(path)
    for key in cfg:
        if key != "source":
            assert again[key] == cfg[key], key


# ------------------------------------------------------------------- running
@pytest.mark.parametrize(
    "name, keys",
    [("feasible-case1", ("composite", "error")), ("feasible-case2", ("observer", "no_observer"))],
)
def test_run_scenario_returns_results(name, keys):
    out = run_scenario(name, {"sim.t_final": 0.05})
    assert tuple(out) == keys
    for run, res in out.items():
        assert isinstance(res, SimulationResult)
        assert res.status == "ok" and res.t_fail is None
        K = 51
        assert res.time.shape == (K,) and res.u.shape == (K, 2) and res.y.shape == (K, 2)
        assert res.y_ref.shape == (K, 2)
        assert res.metadata["scenario"] == name and res.metadata["run"] == run
        np.testing.assert_allclose(res.y_ref[0], [-0.1, -0.1], rtol=1e-15)


def test_run_scenario_keyword_overrides():
    out = run_scenario("feasible-case2", t_final=0.01, k_d2=[6.0, 6.0])
    assert len(out["observer"]) == 11
    assert "k_d2" not in out["no_observer"].metadata
    with pytest.raises(ParameterError, match="did you mean 't_final'"):
        run_scenario("feasible-case2", t_finl=0.01)


@pytest.mark.parametrize("name", [n for n in NAMES if load_scenario(n)["literal"]])
def test_literal_scenarios_diverge(name, figures):
    """Spec §4: both runs of every literal scenario diverge well within 1 s."""
    out = run_scenario(name, {"sim.t_final": 1.0})
    for run, res in out.items():
        figures.record(f"t_fail {name}/{run} (s)", res.t_fail)
        assert res.status == "diverged", run
        assert res.t_fail is not None and 0.0 < res.t_fail < 1.0
        assert res.fail_component is not None
        assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.q))


@pytest.mark.parametrize("name", [n for n in NAMES if not load_scenario(n)["literal"]])
def test_non_literal_scenarios_run_a_short_horizon(name):
    cfg = load_scenario(name)
    T = 20 * cfg["sim"]["sample_period"]
    out = run_scenario(name, {"sim.t_final": T})
    assert all(r.status == "ok" for r in out.values())
