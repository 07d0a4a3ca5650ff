"""The bad-input catalogue, Gym and rig rows (issue 17).

One row per finding of issue 17 on these surfaces: Gym actions of the wrong shape or of
values that are not real numbers (single and vector environment), ``flexarm identify`` given
the same data twice (in ``--train``, or a copy of a training run as ``--validate``), parameter
files outside the fit's own bounds (reported under the file's names, not the model's
internal ones), and a fit stopped by ``max_nfev`` (said in flexarm's words, in the report and
on the command line).  Each row states the input and the error owed (type and a ``match=``
on the message: parameter, unit, constraint, value).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from flexarm.cli import main
from flexarm.errors import DimensionError, ParameterError
from flexarm.rig import data_dir
from flexarm.rig import identify as idf
from flexarm.rig.data import RigDataError, data_digest, load_run

gym = pytest.importorskip("gymnasium")

import flexarm.gym as fg  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Row:
    """``call(tmp)`` must raise ``expect`` with a message matching ``match``."""

    id: str
    call: Callable[[Path], object]
    expect: type
    match: str

    def param(self):
        return pytest.param(self, id=self.id)


# ------------------------------------------------------------------------------ gym
@functools.cache
def _env():
    env = fg.FlexibleArmEnv(t_final=0.2)
    env.reset(seed=0)
    return env


@functools.cache
def _venv():
    env = fg.FlexibleArmVectorEnv(3, t_final=0.2)
    env.reset(seed=0)
    return env


def step(action):
    return lambda _tmp: _env().step(action)


def vstep(actions):
    return lambda _tmp: _venv().step(actions)


SPACE = r"Box\(-1, 1, \(2,\), float32\)"
VSPACE = r"Box\(-1, 1, \(3, 2\), float32\)"
GYM = [
    Row("action (1, 2)", step(np.zeros((1, 2))), DimensionError,
        rf"FlexibleArmEnv\.step: action must have shape \(2,\) for the action space {SPACE}, "
        r"got shape \(1, 2\)"),
    Row("action (2, 1)", step(np.zeros((2, 1))), DimensionError,
        r"action must have shape \(2,\) .*got shape \(2, 1\)"),
    Row("action scalar", step(0.5), DimensionError, r"action must have shape \(2,\) .*got shape \(\)"),
    Row("action numeric strings", step(["0.5", "0.1"]), TypeError,
        r"FlexibleArmEnv\.step\.action: expected real numbers .*\(dimensionless: torque / "
        r"torque_limit\), got strings \['0\.5', '0\.1'\]"),
    Row("action numeric string array", step(np.array(["0.5", "0.1"])), TypeError,
        r"action must be an array of real numbers \(dimensionless: torque / torque_limit\) "
        r".*got an array of dtype <U3"),
    Row("action complex array", step(np.array([0.5 + 0j, 0.1])), TypeError,
        r"action must be an array of real numbers .*got an array of dtype complex128"),
    Row("action complex list", step([0.5j, 0.0]), TypeError,
        r"action: expected real numbers .*got complex \[0\.5j, 0\.0\]"),
    Row("action bool array", step(np.array([True, False])), TypeError,
        r"got an array of dtype bool"),
    Row("action object array", step(np.array([0.5, 0.1], dtype=object)), TypeError,
        r"got an array of dtype object"),
    Row("action nan", step([np.nan, 0.0]), ParameterError,
        r"action must be finite \(dimensionless: torque / torque_limit\), got \[nan, 0\.0\]"),
    Row("vector action (1, 3, 2)", vstep(np.zeros((1, 3, 2))), DimensionError,
        rf"FlexibleArmVectorEnv\.step: action must have shape \(3, 2\) for the action space "
        rf"{VSPACE}, got shape \(1, 3, 2\)"),
    Row("vector action flat", vstep(np.zeros(6)), DimensionError,
        r"must have shape \(3, 2\) .*got shape \(6,\)"),
    Row("vector action transposed", vstep(np.zeros((2, 3))), DimensionError,
        r"must have shape \(3, 2\) .*got shape \(2, 3\)"),
    Row("vector action numeric strings", vstep(np.full((3, 2), "0.1")), TypeError,
        r"FlexibleArmVectorEnv\.step: action must be an array of real numbers .*dtype <U3"),
    Row("vector action complex", vstep(np.zeros((3, 2), complex)), TypeError,
        r"got an array of dtype complex128"),
]  # fmt: skip


@pytest.mark.parametrize("row", [r.param() for r in GYM])
def test_gym_row(row: Row, tmp_path):
    with pytest.raises(row.expect, match=row.match):
        row.call(tmp_path)


def test_refused_actions_step_nothing():
    env = fg.FlexibleArmEnv(t_final=0.2)
    env.reset(seed=0)
    x = env.state
    for bad in (np.zeros((1, 2)), ["0.1", "0"], np.zeros(2, complex)):
        with pytest.raises((TypeError, ValueError)):
            env.step(bad)
    assert env.time == 0.0 and np.array_equal(env.state, x)
    for good in (np.zeros(2, np.float32), np.zeros(2), np.zeros(2, np.int64)):
        env.step(good)
    assert env.time == pytest.approx(0.03)


# ------------------------------------------------------------------------------ rig
STEPS = "lqg_step_10deg_run01"


def _copy(tmp: Path, name: str) -> str:
    """A byte-identical copy of a shipped run under another name (a valid step-run name)."""
    dst = tmp / name
    shutil.copyfile(data_dir() / "steps" / f"{STEPS}.mat", dst)
    return str(dst)


def identify_args(train, validate):
    def call(tmp: Path):
        tr = [_copy(tmp, x) if x.endswith(".mat") else x for x in train]
        va = [_copy(tmp, x) if x.endswith(".mat") else x for x in validate]
        return idf.run_identify(None, tr, va, tmp / "out")

    return call


def params_file(body: str, n_stages: int = 1):
    def call(tmp: Path):
        f = tmp / "identified.toml"
        f.write_text(body, encoding="utf-8")
        return idf.load_params(f, n_stages)

    return call


RIG = [
    Row("identify: the same run twice in --train",
        identify_args([STEPS, "hinf_step_10deg_run01", STEPS], []), ParameterError,
        r"--train holds the same run twice: 'lqg_step_10deg_run01' is given twice "
        r"\(entries 1 and 3\)"),
    Row("identify: a copy of a training run in --train",
        identify_args([STEPS, "lqg_copy.mat"], []), ParameterError,
        r"--train holds the same run twice: 'lqg_step_10deg_run01' \(entry 1\) and "
        r"'.*lqg_copy\.mat' \(entry 2\) hold the same data \(data SHA-256 [0-9a-f]{16}"),
    Row("identify: --validate a byte-identical copy of a training run",
        identify_args(["lqg_step_20deg_run01", STEPS], ["hinf_copy.mat"]), ParameterError,
        r"training and validation lists overlap: '.*hinf_copy\.mat' \(--validate\) holds the "
        r"same data as 'lqg_step_10deg_run01' \(--train\)"),
    Row("identify: --validate the same run twice",
        identify_args(["lqg_step_20deg_run01"], [STEPS, "lqg_copy.mat"]), ParameterError,
        r"--validate holds the same run twice"),
    Row("identify: max_nfev = 0",
        lambda tmp: idf.identify([STEPS], names=("ei_factor",), max_nfev=0), ParameterError,
        r"identify\.max_nfev must be an integer >= 1, got 0"),
    Row("params file: ei_factor = 1e6, outside the fit's bounds",
        params_file("[parameters]\nei_factor = 1e6\n"), RigDataError,
        r"identified\.toml': ei_factor must be within \[0\.3, 3\] \(dimensionless\), the range "
        r"the rig model accepts \(its physical range, the bounds of flexarm identify's fit, is "
        r"\[0\.85, 1\.12\]\), got 1000000\.0"),
    Row("params file: ei_factor = 0.1, below the bounds",
        params_file("[parameters]\nei_factor = 0.1\n"), RigDataError,
        r"ei_factor must be within \[0\.3, 3\] \(dimensionless\).*physical range.*is "
        r"\[0\.85, 1\.12\]\), got 0\.1"),
    Row("params file: viscous < 0 under the file's name",
        params_file("[parameters]\nviscous = -1.0\n"), RigDataError,
        r"identified\.toml': viscous must be within \[0\.01, 20\] \(N·m·s/rad\).*got -1\.0"),
    Row("params file: tip_inertia < 0 under the file's name",
        params_file("[parameters]\ntip_inertia = -1.0\n"), RigDataError,
        r"identified\.toml': tip_inertia must be within \[0\.01, 0\.6\] \(kg·m²\).*is "
        r"\[0\.03, 0\.2\]\), got -1\.0"),
    Row("params file: damping_ratio = nan",
        params_file("[parameters]\ndamping_ratio = nan\n"), RigDataError,
        r"damping_ratio must be within \[0\.0001, 0\.3\] \(dimensionless\).*is "
        r"\[0\.002, 0\.05\]\), got nan"),
    Row("params file: coulomb = inf",
        params_file("[parameters]\ncoulomb = inf\n"), RigDataError,
        r"coulomb must be within \[0\.001, 3\] \(N·m\).*got inf"),
    Row("params file: torque_factor a string",
        params_file('[parameters]\ntorque_factor = "0.9"\n'), RigDataError,
        r"torque_factor must be a number \(dimensionless\), got '0\.9'"),
    Row("params file: stage-2 value out of bounds",
        params_file("[parameters]\nviscous_2 = 50.0\n", 2), RigDataError,
        r"viscous_2 must be within \[0\.005, 10\] \(N·m·s/rad\).*got 50\.0"),
    Row("params file: unknown name",
        params_file("[parameters]\nei_factr = 1.0\n"), RigDataError,
        r"unknown key 'ei_factr' in \[parameters\]; did you mean 'ei_factor'\?"),
    Row("params file: tip_inertia too small for the two-stage arm",
        params_file("[parameters]\ntip_inertia = 0.015\n", 2), RigDataError,
        r"tip_inertia must be >= 0\.02\d+ \(kg·m²\) on the two-stage arm.*got 0\.015"),
]  # fmt: skip


@pytest.mark.parametrize("row", [r.param() for r in RIG])
def test_rig_row(row: Row, tmp_path):
    with pytest.raises(row.expect, match=row.match):
        row.call(tmp_path)
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_internal_names_never_reach_a_parameter_file_error(tmp_path):
    """The model's own names (LinkParams[1].joint_damping, ArmParams.payload_inertia, ...)
    stay out of the messages of every out-of-bounds value of every parameter."""
    f = tmp_path / "p.toml"
    for name, (lo, hi) in idf.ACCEPTED.items():
        unit = idf.PARAMETERS[name][0]
        for bad in (-1.0, 0.0, lo / 2, hi * 2, float("nan")):
            f.write_text(f"[parameters]\n{name} = {bad!r}\n")
            with pytest.raises(RigDataError) as info:
                idf.load_params(f, 2)
            msg = str(info.value)
            assert re.search(rf"\b{name} must be within .*\({re.escape(unit)}\)", msg), msg
            assert "Params" not in msg and "joint_damping" not in msg, msg


def test_bounds_are_the_fit_own_and_its_results_load(tmp_path):
    """A value on a bound of the fit (as the fit may leave one, through exp(log(bound))) or
    of the accepted range loads; one between them loads and is named as outside its physical
    range."""
    f = tmp_path / "p.toml"
    for name, (_unit, plo, phi) in idf.PARAMETERS.items():
        lo, hi = idf.ACCEPTED[name]
        assert lo <= plo < phi <= hi, name  # the physical range lies inside the accepted one
        for raw in (plo, phi, lo, hi):
            edge = float(np.exp(np.log(raw)))
            f.write_text(f"[parameters]\n{name} = {edge!r}\n")
            if name == "tip_inertia" and edge < 0.03:
                idf.load_params(f, 1)  # too small for the two-stage housing (a row above)
            else:
                idf.load_params(f, 2)
            outside = idf.outside_physical_range({name: edge})
            assert (name in outside) == (raw in (lo, hi) and raw not in (plo, phi)), name


def test_copy_has_the_digest_of_its_original(tmp_path):
    a = load_run(data_dir() / "steps" / f"{STEPS}.mat")
    b = load_run(_copy(tmp_path, "hinf_renamed.mat"))
    assert a.name != b.name and a.controller != b.controller
    assert data_digest(a) == data_digest(b)
    c = load_run(data_dir() / "steps" / "lqg_step_20deg_run01.mat")
    assert data_digest(c) != data_digest(a)
    d = dataclasses.replace(a, hub=a.hub + 1e-12)  # one changed bit of data: another digest
    assert data_digest(d) != data_digest(a)


def test_cli_identify_refuses_the_same_data_twice(tmp_path, capsys):
    copy = _copy(tmp_path, "lqg_copy.mat")
    for argv in (
        ["--train", STEPS, STEPS],
        ["--train", STEPS, copy],
        ["--train", "lqg_step_20deg_run01", STEPS, "--validate", copy],
    ):
        rc = main(["identify", *argv, "--out", str(tmp_path / "id")])
        _out, err = capsys.readouterr()
        assert rc == 2, err
        assert re.search(r"same run twice|overlap: .*holds the same data", err), err
        assert "Traceback" not in err
        assert not (tmp_path / "id").exists()


def test_max_nfev_stop_is_said_in_flexarm_words(tmp_path, capsys):
    """A fit stopped by max_nfev: the report, report.json and the command line say so in
    flexarm's words, and scipy's own sentence does not reach the user."""
    out = tmp_path / "id"
    rc = main(["identify", "--train", "lqg_step_20deg_run01", "--params", "ei_factor",
               "--max-nfev", "1", "--out", str(out)])  # fmt: skip
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    scipy_words = "maximum number of function evaluations"
    said = r"the fit did not converge: it stopped after 1 evaluations? of the residual, the limit"
    assert re.search(said, err) and "raise --max-nfev" in err, err
    report = (out / "report.md").read_text()
    assert re.search(said, report) and "did not converge" in report
    doc = json.loads((out / "report.json").read_text())
    assert doc["converged"] is False and re.search(said, doc["stop"])
    toml = (out / "identified.toml").read_text()
    assert "converged" in toml
    for text in (err, stdout, report, toml, json.dumps(doc)):
        assert scipy_words not in text.lower()
    idf.load_params(out / "identified.toml")  # its values are within the bounds
