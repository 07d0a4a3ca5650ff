"""SimulationResult on disk: CSV + JSON round trip, readable without flexarm; NetCDF."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import flexarm
from flexarm.control import InternalGains, SinusoidalReference, composite_learning, observer_control
from flexarm.sim import SimulationResult, SinusoidalDisturbance, simulate
from flexarm.sim.result import SIGNALS

ALPHA = (0.9, 0.81)


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


@pytest.fixture(scope="module")
def ok_result(arm):
    ctrl = observer_control(
        arm,
        sample_period=0.001,
        alpha=ALPHA,
        k1=[2.0, 2.0],
        k2=[2.0, 2.0],
        k_d2=[5.0, 5.0],
        internal=InternalGains.printed(),
        input_gain="rigid",
    )
    res = simulate(
        arm,
        ctrl,
        SinusoidalReference.paper(2, amplitude=0.1),
        t_final=0.05,
        disturbance=SinusoidalDisturbance.paper(),
        metadata={"seed": 7, "note": "round trip"},
    )
    assert res.status == "ok"
    return res


@pytest.fixture(scope="module")
def diverged_result(arm):
    ctrl = composite_learning(
        arm,
        sample_period=0.01,
        alpha=ALPHA,
        k1=[6.0, 60.0],
        k2=[1.0, 30.0],
        internal=InternalGains.printed(),
    )
    res = simulate(arm, ctrl, SinusoidalReference.paper(2), t_final=1.0, dt=0.001)
    assert res.status == "diverged"
    return res


def assert_same(a: SimulationResult, b: SimulationResult):
    assert np.array_equal(a.time, b.time)
    for sig in SIGNALS:
        x, y = getattr(a, sig), getattr(b, sig)
        assert x.shape == y.shape and np.array_equal(x, y), sig
    assert sorted(a.diagnostics) == sorted(b.diagnostics)
    for key in a.diagnostics:
        assert a.diagnostics[key].shape == b.diagnostics[key].shape
        assert np.array_equal(a.diagnostics[key], b.diagnostics[key]), key
    assert (a.status, a.t_fail, a.message, a.fail_component) == (
        b.status,
        b.t_fail,
        b.message,
        b.fail_component,
    )
    assert np.array_equal(a.last_state, b.last_state)
    assert a.coordinate_names == b.coordinate_names
    # JSON turns tuples into lists: compare with the JSON image of the original
    assert b.metadata == json.loads(json.dumps(a.metadata))


@pytest.mark.parametrize("which", ["ok_result", "diverged_result"])
def test_csv_json_round_trip(which, request, tmp_path):
    res = request.getfixturevalue(which)
    path = res.save(tmp_path / "run.csv")
    assert path == tmp_path / "run.csv"
    assert (tmp_path / "run.json").is_file()
    back = SimulationResult.load(path)
    assert_same(res, back)
    # saving again gives the same bytes (deterministic writer)
    again = back.save(tmp_path / "again.csv")
    assert again.read_bytes() == path.read_bytes()
    # no temporary files left behind by the atomic writer
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "again.csv",
        "again.json",
        "run.csv",
        "run.json",
    ]


def test_save_adds_csv_suffix(ok_result, tmp_path):
    path = ok_result.save(tmp_path / "noext")
    assert path.suffix == ".csv" and path.is_file()
    assert_same(ok_result, SimulationResult.load(tmp_path / "noext.json"))


def test_csv_readable_without_flexarm(ok_result, tmp_path):
    path = ok_result.save(tmp_path / "run.csv")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "time"
    assert "q[theta1]" in header and "qdot[delta22]" in header and "u[2]" in header
    assert "diag.observer_estimate[1]" in header
    assert len(rows) - 1 == len(ok_result)
    table = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_array_equal(table["time"], ok_result.time)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, header.index("u[1]")], ok_result.u[:, 0])
    np.testing.assert_array_equal(data[:, header.index("q[delta11]")], ok_result.q[:, 2])
    meta = json.loads((tmp_path / "run.json").read_text(encoding="utf-8"))
    assert meta["status"] == "ok" and meta["metadata"]["seed"] == 7
    assert meta["metadata"]["flexarm_version"] == flexarm.__version__
    assert meta["metadata"]["sample_period"] == 0.001


def test_diverged_metadata_on_disk(diverged_result, tmp_path):
    diverged_result.save(tmp_path / "d.csv")
    meta = json.loads((tmp_path / "d.json").read_text(encoding="utf-8"))
    assert meta["status"] == "diverged"
    assert meta["t_fail"] == diverged_result.t_fail
    assert meta["fail_component"] == diverged_result.fail_component
    assert "diverged at t=" in meta["message"]
    assert len(meta["last_state"]) == 12


def test_netcdf_round_trip(ok_result, diverged_result, tmp_path):
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    pytest.importorskip("h5py")  # h5netcdf's backend
    for i, res in enumerate((ok_result, diverged_result)):
        path = res.save(tmp_path / f"r{i}.nc")
        assert path.suffix == ".nc"
        assert_same(res, SimulationResult.load(path))
