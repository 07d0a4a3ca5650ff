"""Sweep files: validation (named errors), expansion, per-sample random draws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sweep_helpers import small_spec

from flexarm.errors import ParameterError
from flexarm.experiments.runner import arm_params
from flexarm.sweep import load_sweep, parse_sweep, wilson

ISSUE_EXAMPLE = """
scenario = "feasible-case1"          # built-in name or path of a scenario file
runs = ["composite", "error"]        # optional: a subset of the scenario's runs
seed = 7                             # root seed; every sample replays from (seed, index)
samples = 64                         # random draws per grid point (1 when there is no [random])
[set]                                # fixed overrides, exactly like --set
"controller.internal.mode" = "none"
[grid]                               # full factorial over these keys
"controller.nn.gamma" = [0.5, 1.0, 2.0, 5.0]
"controller.nn.xi" = { logspace = [-2.0, -0.5, 4] }
[random]                             # independent draws per sample
"arm.payload_mass" = { uniform = [0.05, 0.3] }
"arm.flexural_rigidity" = { normal = [10.0, 1.0] }     # a scalar spec applies to every link
"arm.damping_ratio" = { loguniform = [0.005, 0.05] }
[metrics]
window = [2.0, 10.0]                 # s; default [2 s, T]
"""


def test_the_issue_example_parses_and_expands(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(ISSUE_EXAMPLE)
    spec = load_sweep(f)
    assert spec.n_grid == 16 and spec.samples == 64 and spec.n_samples == 1024
    assert spec.grid["controller.nn.xi"] == pytest.approx(np.logspace(-2, -0.5, 4), rel=1e-15)
    table = spec.table()
    assert [r["sample"] for r in table] == list(range(1024))
    # the last grid key varies fastest, draws fastest of all
    assert [(r["controller.nn.gamma"], r["controller.nn.xi"]) for r in table[:64:63]] == [
        (0.5, 0.01)
    ] * 2
    assert table[64]["controller.nn.xi"] == pytest.approx(10**-1.5)
    assert table[4 * 64]["controller.nn.gamma"] == 1.0
    # every grid point sees the same draws (common random numbers)
    assert table[5]["arm.payload_mass"] == table[64 * 7 + 5]["arm.payload_mass"]
    cfg = spec.sample_cfg(70)
    assert cfg["controller"]["internal"]["mode"] == "none"
    ei = table[70]["arm.flexural_rigidity"]
    assert [lk.flexural_rigidity for lk in arm_params(cfg).links] == [ei, ei]  # every link
    assert spec.window == (2.0, 10.0)


def test_a_sample_replays_from_seed_and_index_alone():
    spec = load_sweep(small_spec(samples=50))
    table = spec.table()
    again = load_sweep(small_spec(samples=50))
    for i in (0, 7, 49, 99):
        assert again.sample(i) == {k: table[i][k] for k in spec.keys}
    other = load_sweep(small_spec(samples=50, seed=12))
    assert other.sample(7) != spec.sample(7)
    # adding a random key leaves the other keys' draws unchanged
    more = small_spec(samples=50)
    more["random"] = {**more["random"], "arm.hub_inertia": {"uniform": [0.05, 0.2]}}
    assert load_sweep(more).sample(7)["arm.payload_mass"] == spec.sample(7)["arm.payload_mass"]


def _draws(dist, n=4000):
    spec = load_sweep(
        {"scenario": "feasible-case1", "samples": n, "random": {"arm.payload_mass": dist}}
    )
    return np.array([spec.draw(s)["arm.payload_mass"] for s in range(n)])


def test_distributions_have_their_moments():
    n = 4000
    u = _draws({"uniform": [0.1, 0.3]}, n)
    assert u.min() >= 0.1 and u.max() < 0.3
    assert abs(u.mean() - 0.2) < 4 * (0.2 / math.sqrt(12)) / math.sqrt(n)
    g = _draws({"normal": [0.2, 0.01]}, n)
    assert abs(g.mean() - 0.2) < 4 * 0.01 / math.sqrt(n)
    assert abs(g.std() / 0.01 - 1) < 4 / math.sqrt(2 * n)
    ln = np.log(_draws({"lognormal": [-2.0, 0.1]}, n))
    assert abs(ln.mean() + 2.0) < 4 * 0.1 / math.sqrt(n)
    lu = np.log10(_draws({"loguniform": [0.01, 1.0]}, n))
    assert lu.min() >= -2 and lu.max() < 0
    assert abs(lu.mean() + 1.0) < 4 * (2 / math.sqrt(12)) / math.sqrt(n)
    c = _draws({"choice": [0.1, 0.2]}, n)
    assert set(c) == {0.1, 0.2} and abs((c == 0.1).mean() - 0.5) < 4 * 0.5 / math.sqrt(n)


def test_wilson_interval_matches_the_textbook_value():
    lo, hi = wilson(8, 10)  # Wilson (1927) score interval, z = 1.96: [0.4902, 0.9433]
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert all(math.isnan(x) for x in wilson(0, 0))


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"sample": 3}, "unknown key 'sample' in sweep file; did you mean 'samples'"),
        ({"seed": -1}, "seed must be an integer >= 0, got -1"),
        ({"seed": 1.5}, "seed must be an integer >= 0, got 1.5"),
        ({"seed": True}, "seed must be an integer >= 0"),
        ({"samples": 0}, "samples must be an integer >= 1, got 0"),
        ({"samples": -4}, "samples must be an integer >= 1"),
        ({"grid": {"controller.nn.gama": [1.0]}}, "did you mean 'controller.nn.gamma'"),
        ({"grid": {"no_such_key": [1.0]}}, "'no_such_key' is not a scenario key"),
        ({"grid": {"controller.nn.gamma": []}}, "empty list"),
        ({"grid": {"controller.nn.gamma": {"linspace": [0, 1]}}}, r"linspace needs \[start"),
        ({"grid": {"controller.nn.gamma": {"logspace": [0, 1, 0]}}}, "n must be an integer >= 1"),
        ({"grid": {"controller.nn.gamma": {"range": [0, 1, 2]}}}, "expected a list of values"),
        ({"grid": {"controller.nn.input": [1.0]}}, "must be a string"),
        ({"random": {"arm.payload_mass": {"uniform": [0.3, 0.1]}}}, "low < high, got low = 0.3"),
        ({"random": {"arm.payload_mass": {"uniform": [0.1]}}}, r"uniform needs \[low, high\]"),
        ({"random": {"arm.payload_mass": {"normal": [0.1, -0.01]}}}, "std must be >= 0"),
        ({"random": {"arm.payload_mass": {"lognormal": [0.1, -1]}}}, "sigma must be >= 0"),
        ({"random": {"arm.payload_mass": {"loguniform": [0.0, 1.0]}}}, "0 < low"),
        ({"random": {"arm.payload_mass": {"loguniform": [2.0, 1.0]}}}, "low < high"),
        ({"random": {"arm.payload_mass": {"gaussian": [0.1, 1]}}}, "unknown distribution"),
        ({"random": {"arm.payload_mass": {"choice": []}}}, "choice needs"),
        ({"random": {"arm.payload_mass": 0.1}}, "expected a table"),
        ({"random": {"arm.payload_mass": {"uniform": [0, math.inf]}}}, "finite numbers"),
        ({"random": {"arm.n_modes": {"uniform": [1, 3]}}}, "arm.n_modes must be an integer"),
        ({"random": {"controller.nn.gamma": {"uniform": [1, 3]}}}, "also set or gridded"),
        ({"scenario": "feasibel-case1"}, "unknown scenario 'feasibel-case1'; did you mean"),
        ({"runs": ["composite", "eror"]}, "did you mean 'error'"),
        ({"set": {"sim.t_finale": 1.0}}, "did you mean 'sim.t_final'"),
        ({"metrics": {"window": [3.0, 1.0]}}, "0 <= t0 < t1"),
        ({"metrics": {"windows": [0.0, 1.0]}}, "did you mean 'window'"),
        ({"chunk_size": -1}, "chunk_size must be an integer >= 0"),
    ],
)
def test_bad_sweep_files_get_named_errors(change, match):
    data = small_spec()
    data.update(change)
    with pytest.raises(ParameterError, match=match):
        parse_sweep(data, source="test.toml")


def test_samples_is_needed_with_random_and_useless_without():
    data = small_spec()
    del data["samples"]
    with pytest.raises(ParameterError, match=r"'samples'.*is required with"):
        parse_sweep(data)
    with pytest.raises(ParameterError, match="repeats identical runs"):
        parse_sweep({"scenario": "feasible-case1", "samples": 4})


def test_bad_toml_and_missing_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("scenario = \n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_sweep(f)
    with pytest.raises(ParameterError, match="not found"):
        load_sweep(tmp_path / "absent.toml")


def test_a_scenario_path_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "my.toml").write_text("case = 1\n[arm]\npayload_mass = 0.2\n")
    (tmp_path / "s.toml").write_text(
        'scenario = "my.toml"\n[grid]\n"controller.nn.gamma" = [1.0]\n'
    )
    spec = load_sweep(tmp_path / "s.toml")
    assert spec.cfg["arm"]["payload_mass"] == 0.2


def test_a_list_of_distributions_draws_each_link_independently(tmp_path):
    data = {
        "scenario": "feasible-case1",
        "seed": 3,
        "samples": 200,
        "random": {"arm.flexural_rigidity": [{"uniform": [8.0, 9.0]}, {"normal": [12.0, 0.5]}]},
    }
    spec = load_sweep(data)
    draws = np.array([spec.sample(i)["arm.flexural_rigidity"] for i in range(200)])
    assert draws.shape == (200, 2)
    assert (draws[:, 0] >= 8).all() and (draws[:, 0] < 9).all()
    assert abs(draws[:, 1].mean() - 12.0) < 4 * 0.5 / math.sqrt(200)
    assert abs(np.corrcoef(draws.T)[0, 1]) < 4 / math.sqrt(200)  # independent links
    ei = [lk.flexural_rigidity for lk in arm_params(spec.sample_cfg(5)).links]
    assert ei == list(draws[5])
    f = tmp_path / "again.toml"
    f.write_text(spec.to_toml())
    assert load_sweep(f).table() == spec.table()


@pytest.mark.parametrize(
    ("random", "match"),
    [
        ({"arm.flexural_rigidity": [{"uniform": [8.0, 9.0]}]}, "1 distributions for an arm of 2"),
        ({"arm.flexural_rigidity": []}, "empty list of distributions"),
        ({"controller.nn.gamma": [{"uniform": [1, 2]}, {"uniform": [1, 2]}]}, "must be a number"),
        ({"arm.payload_mass": [{"uniform": [0.1, 0.2]}]}, "arm.payload_mass must be a number"),
        ({"arm.hub_inertia": [{"uniform": [0.2, 0.1]}, {"uniform": [1, 2]}]}, "low < high"),
    ],
)
def test_bad_per_link_distributions(random, match):
    with pytest.raises(ParameterError, match=match):
        parse_sweep({"scenario": "feasible-case1", "samples": 2, "random": random})
