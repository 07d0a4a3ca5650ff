"""Loading the shipped 2DSFL data; named errors for bad files; the recorded controllers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io

from flexarm.rig import RigDataError, data_dir, list_runs, load_run
from flexarm.rig import controllers as ctl


def test_shipped_data_and_licence_present():
    d = data_dir()
    assert "MIT" in (d / "LICENSE").read_text()
    runs = list_runs()
    assert len(runs) == 14  # 12 step runs, lqr_full_10deg.mat, fsf/


def test_step_run_units_and_layout():
    r = load_run(data_dir() / "steps" / "lqg_step_20deg_run01.mat")
    assert r.layout == "step" and r.controller == "lqg" and r.n_stages == 1
    assert r.time.size == 2000 and r.sample_period == pytest.approx(0.002)
    # the +20° step starts from the -10° level (README)
    assert math.degrees(r.reference[0, 0]) == pytest.approx(-10.0, abs=1e-6)
    assert math.degrees(r.reference[-1, 0]) == pytest.approx(20.0, abs=1e-6)
    assert r.current_cmd is None


def test_two_stage_runs_are_converted_from_degrees():
    r = load_run(data_dir() / "lqr_full_10deg.mat")
    assert r.layout == "two_stage" and r.n_stages == 2 and r.time.size == 10000
    assert np.degrees(np.abs(r.reference[:, 0])).max() == pytest.approx(25.0)
    assert np.degrees(np.abs(r.reference[:, 1])).max() == pytest.approx(10.0)
    f = load_run(data_dir() / "fsf" / "data_fsf_Im2.mat")  # any file of the folder
    assert f.layout == "fsf" and f.time.size == 9719 and f.current_cmd.shape == (9719, 2)


def test_missing_malformed_and_unknown_files(tmp_path):
    with pytest.raises(RigDataError, match="does not exist"):
        load_run(tmp_path / "nope.mat")
    bad = tmp_path / "lqg_step_bad.mat"
    bad.write_bytes(b"this is not a MATLAB file at all" * 10)
    with pytest.raises(RigDataError, match="not a readable MATLAB"):
        load_run(bad)
    other = tmp_path / "other.mat"
    scipy.io.savemat(str(other), {"foo": np.zeros((3, 3))})
    with pytest.raises(RigDataError, match="unknown layout"):
        load_run(other)
    noname = tmp_path / "mystery_step.mat"
    t = np.arange(100)[:, None] * 0.002
    scipy.io.savemat(
        str(noname), {"time": t, "X1_meas": np.zeros((100, 4)), "X1_ref": np.zeros((100, 4))}
    )
    with pytest.raises(RigDataError, match="which controller"):
        load_run(noname)
    short = tmp_path / "lqg_step_short.mat"
    scipy.io.savemat(
        str(short), {"time": t, "X1_meas": np.zeros((100, 3)), "X1_ref": np.zeros((100, 4))}
    )
    with pytest.raises(RigDataError, match="X1_meas"):
        load_run(short)
    nan = tmp_path / "lqg_step_nan.mat"
    X = np.zeros((100, 4))
    X[5, 0] = np.nan
    scipy.io.savemat(str(nan), {"time": t, "X1_meas": X, "X1_ref": np.zeros((100, 4))})
    with pytest.raises(RigDataError, match="non-finite"):
        load_run(nan)
    fsf = tmp_path / "fsf"
    fsf.mkdir()
    scipy.io.savemat(str(fsf / "data_fsf_th11.mat"), {"data_th11": np.zeros((100, 3))})
    with pytest.raises(RigDataError, match=r"data_fsf_th12\.mat' is missing"):
        load_run(fsf)


@pytest.mark.parametrize("name", ["lqr_full_10deg.mat", "fsf"])
def test_lqr_gains_reproduce_the_logged_current(name, figures):
    """The rig's K1, K2 with its filtered derivative, fed the logged signals, give the logged
    commanded current (evidence that these gains ran, in the fsf runs too)."""
    rel = ctl.current_reconstruction(load_run(data_dir() / name))
    figures.record(f"lqr_current_reconstruction_{name}", rel.tolist())
    assert np.all(rel < 0.05)


def test_lqg_form_matches_the_files_lqg_ss():
    """The predictor form of README (u from x̂, then x̂ update with the clipped u) equals the
    file's own state-space lqg_ss when u does not clip."""
    d = scipy.io.loadmat(str(data_dir() / "orr_controllers.mat"))
    ss = d["lqg_ss"][0, 0]
    A, B, C, D = (np.atleast_2d(ss[k]).astype(float) for k in "ABCD")
    c = ctl.lqg(np.zeros(3))
    rng = np.random.default_rng(3)
    Y = rng.normal(size=(50, 3)) * 0.01
    z1 = np.zeros(4)
    z2 = np.zeros(4)
    for y in Y:
        u1 = c.Cc @ z1 + c.Dc @ y
        z1 = c.Ac @ z1 + c.Bc @ y + c.Bu @ u1
        y8 = np.zeros(8)
        y8[[0, 1, 4]] = y
        u2 = C @ z2 + D @ y8
        z2 = A @ z2 + B @ y8
        assert u1 == pytest.approx(u2, abs=1e-9)
