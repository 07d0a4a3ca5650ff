"""Replay metrics by hand; identification recovers known parameters; named input errors."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

from flexarm.cli import main
from flexarm.errors import ParameterError
from flexarm.rig import data_dir, load_run, quanser_stage1
from flexarm.rig import identify as idf
from flexarm.rig.data import RigDataError, Run
from flexarm.rig.replay import dominant_frequency, nrmse, simulate_run, step_metrics


def test_nrmse_and_step_metrics_by_hand():
    meas = np.array([0.0, 1.0, 2.0, 3.0])
    assert nrmse(meas + 0.3, meas) == pytest.approx(0.1)
    t = np.arange(0, 4, 0.002)
    ref = np.where(t >= 0.1, 0.2, 0.0)
    tau = 0.25
    y = np.where(t >= 0.1, 0.2 * (1 - np.exp(-(t - 0.1) / tau)), 0.0)
    m = step_metrics(t, ref, y, np.zeros_like(t))
    assert m["rise_time"] == pytest.approx(tau * math.log(9), abs=0.004)
    assert m["overshoot"] == 0.0
    assert m["steady_state_error"] == pytest.approx(0.2 * np.exp(-3.65 / tau), abs=1e-6)
    # an underdamped tip angle: overshoot exp(-ζπ/√(1-ζ²)); ringing deflection at 1.8 Hz
    z, wn = 0.2, 2 * math.pi * 1.0
    wd = wn * math.sqrt(1 - z * z)
    s = t - 0.1
    yy = np.where(
        s >= 0,
        0.2
        * (1 - np.exp(-z * wn * s) * (np.cos(wd * s) + z / math.sqrt(1 - z * z) * np.sin(wd * s))),
        0.0,
    )
    defl = np.where(s >= 0, 0.01 * np.exp(-0.5 * s) * np.sin(2 * math.pi * 1.8 * s), 0.0)
    m = step_metrics(t, ref, yy - defl, defl)
    assert m["overshoot"] == pytest.approx(
        100 * math.exp(-z * math.pi / math.sqrt(1 - z * z)), rel=1e-3
    )
    assert m["resonance_hz"] == pytest.approx(1.8, abs=0.02)
    assert m["max_abs_deflection"] == pytest.approx(float(np.abs(defl).max()))
    assert dominant_frequency(np.sin(2 * math.pi * 3.3 * t), 0.002) == pytest.approx(3.3, abs=0.005)


def _synthetic(true: dict, t_final: float = 2.0) -> Run:
    """A run made by flexarm itself: the LQG closed loop on a logged reference, true params."""
    real = load_run(data_dir() / "steps" / "lqg_step_20deg_run01.mat")
    p = idf.apply(quanser_stage1(), true)
    pred = simulate_run(real, p, t_final=t_final)
    k = pred.time.size
    return Run(
        name="synthetic_lqg", layout="step", controller="lqg", time=real.time[:k],
        reference=real.reference[:k], hub=pred.hub, deflection=pred.deflection,
    )  # fmt: skip


TRUE = {"ei_factor": 1.08, "coulomb": 0.3}


@functools.cache
def _synthetic_fit() -> idf.Identification:
    """The fit of ei_factor and coulomb on a synthetic run made with :data:`TRUE`."""
    return idf.identify([_synthetic(TRUE)], names=("ei_factor", "coulomb"),
                        initial={"ei_factor": 1.0, "coulomb": 0.1}, max_nfev=30)  # fmt: skip


def test_identification_recovers_known_parameters(figures):
    """From a start 7 % and 67 % off, the fit finds the parameters that made the run."""
    ident = _synthetic_fit()
    assert ident.converged, ident.message
    for k, v in TRUE.items():
        figures.record(f"synthetic_recovered_{k}", ident.values[k])
        assert ident.values[k] == pytest.approx(v, rel=5e-3)
    assert ident.train_fit["synthetic_lqg"]["nrmse_hub_angle"] < 1e-3
    # the fit moved: its cost at the identified values is far below that at the start
    start = idf._residual(_synthetic(TRUE), idf.apply(quanser_stage1(), ident.initial), None)
    assert ident.cost < 1e-3 * 0.5 * float(start @ start)


@pytest.mark.xfail(
    strict=True,
    reason="issue 17/19: the intervals are still too narrow. Issue 17: (J^T J)^-1 s^2 gave a "
    "half-width of 3e-6 on ei_factor 4e-5 from the truth. Issue 19 (sandwich over 0.5-s "
    "blocks, 2 % Jacobian step): ei_factor 1.07997 in 1.07987-1.08006 (holds), coulomb "
    "0.30056 in 0.30015-0.30096 (misses 0.3 by 1.5e-4): on a noise-free run the residual "
    "left at the optimum is the roughness of the loop (encoder quantisation, stick events), "
    "which no covariance of the residuals measures",
)
def test_true_parameters_lie_inside_the_95_percent_intervals():
    """The check the intervals must pass to mean what they say (replaces a lo <= value <= hi
    assertion on an interval built around the value, which could not fail)."""
    ident = _synthetic_fit()
    for k, v in TRUE.items():
        lo, hi = ident.ci95[k]
        assert lo <= v <= hi, (k, v, lo, hi)


@pytest.mark.xfail(
    strict=True,
    reason="issue 19: with white noise of 1 % of each channel's range the sandwich intervals "
    "still miss: over seeds 0-7 the true ei_factor lies inside its 95 % interval in 7 of 8, "
    "coulomb in 5 of 8 (|z| up to 4.7; before the 2 % Jacobian step and the sandwich: 7 of 8 "
    "outside, up to 33 sigma); seed 2 puts coulomb 4.15 sigma off",
)
def test_true_parameters_inside_the_intervals_with_white_noise():
    import dataclasses

    base = _synthetic(TRUE)
    rng = np.random.default_rng(2)
    run = dataclasses.replace(
        base,
        name="noisy_lqg",
        hub=base.hub + 0.01 * np.ptp(base.hub) * rng.standard_normal(base.hub.shape),
        deflection=base.deflection
        + 0.01 * np.ptp(base.deflection) * rng.standard_normal(base.deflection.shape),
    )
    ident = idf.identify([run], names=("ei_factor", "coulomb"),
                         initial={"ei_factor": 1.0, "coulomb": 0.1}, max_nfev=30)  # fmt: skip
    assert ident.converged, ident.message
    for k, v in TRUE.items():
        lo, hi = ident.ci95[k]
        assert lo <= v <= hi, (k, v, lo, hi)


def test_shipped_parameters_say_which_leave_their_physical_range():
    """The shipped file loads (every value within the range the model accepts), and the values
    outside their physical range are exactly those its [outside_physical_range] table names,
    with the range of :data:`idf.PARAMETERS`."""
    import tomllib

    f = idf.SHIPPED / "identified.toml"
    vals = idf._read_parameters(f)  # refuses values outside the accepted range
    assert set(idf.DEFAULT_PARAMETERS) <= set(vals)
    declared = tomllib.loads(f.read_text(encoding="utf-8")).get("outside_physical_range", {})
    outside = idf.outside_physical_range(vals)
    assert set(declared) == set(outside)
    for k, (lo, hi) in outside.items():
        assert declared[k]["value"] == vals[k]
        assert (declared[k]["low"], declared[k]["high"]) == (lo, hi)


@pytest.mark.xfail(
    strict=True,
    reason="issue 19: the shipped values are the unbounded fit of issue 17 again (modal damping "
    "0.211 outside 0.002-0.05, torque factor 0.385 outside 0.7-1.3): no physically bounded "
    "fit of the four training runs (four Karnopp starts, eight with the LuGre hub friction, "
    "docs/validation.md) predicted the left-out runs' hub angle, deflection and steady-state "
    "error as well",
)
def test_shipped_parameters_inside_their_physical_ranges():
    """Every shipped value within the documented physical bounds."""
    vals = idf._read_parameters(idf.SHIPPED / "identified.toml")
    assert idf.outside_physical_range(vals) == {}


def test_identified_toml_round_trip(tmp_path):
    vals = {"ei_factor": 1.1, "tip_inertia": 0.09, "viscous": 3.0, "coulomb": 0.2,
            "stiction_factor": 1.5, "damping_ratio": 0.02, "torque_factor": 0.95,
            "hub_inertia_factor": 1.3}  # fmt: skip
    ident = idf.Identification(
        params=idf.apply(quanser_stage1(), vals), names=tuple(vals), values=vals,
        initial=vals, sigma_log=dict.fromkeys(vals, 0.1), ci95={k: (v * 0.9, v * 1.1) for k, v in vals.items()},
        cost=0.0, nfev=1, wall_s=0.0, train=("a",), train_fit={}, message="",
    )  # fmt: skip
    f = tmp_path / "identified.toml"
    f.write_text(idf.identified_toml(ident))
    p = idf.load_params(f)
    got = idf.values_of(p)
    for k, v in vals.items():
        assert got[k] == pytest.approx(v, rel=1e-12)
    # the two-stage arm gets the stage-1 values, its tip inertia through the housing
    p2 = idf.load_params(f, 2)
    assert idf.values_of(p2)["tip_inertia"] == pytest.approx(0.09, rel=1e-12)
    assert p2.arm.links[0].flexural_rigidity == pytest.approx(p.arm.links[0].flexural_rigidity)
    # stage-2 values apply to the two-stage arm only
    s2 = {"viscous_2": 0.3, "coulomb_2": 0.05, "damping_ratio_2": 0.03, "torque_factor_2": 0.9}
    got2 = idf.values_of(idf.apply(p2, s2))
    for k, v in {**s2, "coulomb": 0.2, "torque_factor": 0.95}.items():
        assert got2[k] == pytest.approx(v, rel=1e-12)
    with pytest.raises(ParameterError, match="need the two-stage arm"):
        idf.apply(p, {"viscous_2": 0.3})


def test_bad_identification_inputs(tmp_path):
    with pytest.raises(ParameterError, match="training list is empty"):
        idf.identify([])
    with pytest.raises(ParameterError, match="empty"):
        idf.run_identify(None, [], ["lqg_step_10deg_run01"], tmp_path)
    with pytest.raises(
        ParameterError, match=r"overlap: 'lqg_step_10deg_run01' \(--validate\) holds"
    ):
        idf.run_identify(None, ["lqg_step_10deg_run01", "hinf_step_10deg_run01"],
                         ["lqg_step_10deg_run01"], tmp_path)  # fmt: skip
    with pytest.raises(ParameterError, match="unknown"):
        idf.identify(["lqg_step_10deg_run01"], names=("stiffness",))
    with pytest.raises(RigDataError, match="not found"):
        idf.identify(["no_such_run"])
    with pytest.raises(ParameterError, match="one stage"):
        idf.identify(["lqr_full_10deg"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters\nx=1")
    with pytest.raises(RigDataError, match="not valid TOML"):
        idf.load_params(bad)
    bad.write_text("[other]\nx = 1\n")
    with pytest.raises(RigDataError, match=r"no \[parameters\]"):
        idf.load_params(bad)
    assert not any(p.name.endswith(".toml") for p in tmp_path.iterdir() if p != bad)


def test_cli_replay_and_identify_errors(tmp_path, capsys):
    rc = main(["replay", "lqg_step_10deg_run01", "--out", str(tmp_path / "r")])
    out, err = capsys.readouterr()
    assert rc == 0, err
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert set(m["fit"]) == {"nrmse_hub_angle", "nrmse_deflection"}
    keys = {"rise_time", "overshoot", "max_abs_deflection", "steady_state_error", "resonance_hz"}
    assert set(m["measured"]) == keys == set(m["predicted"])
    assert (tmp_path / "r" / "overlay.png").stat().st_size > 10_000
    assert "NRMSE" in out
    # the folder is written whole: a second replay into it needs --overwrite
    (tmp_path / "r" / "stale.txt").write_text("from an earlier run")
    rc = main(["replay", "lqg_step_10deg_run01", "--out", str(tmp_path / "r")])
    _, err = capsys.readouterr()
    assert rc == 2 and "--overwrite" in err and (tmp_path / "r" / "stale.txt").exists()
    rc = main(["replay", "lqg_step_10deg_run01", "--out", str(tmp_path / "r"), "--overwrite"])
    capsys.readouterr()
    assert rc == 0 and not (tmp_path / "r" / "stale.txt").exists()
    assert (tmp_path / "r" / "metrics.json").is_file()
    rc = main(["identify", "--train", "--out", str(tmp_path / "i")])
    _, err = capsys.readouterr()
    assert rc == 2 and "empty" in err
    rc = main(["identify", "--train", "lqg_step_10deg_run01", "--validate",
               "lqg_step_10deg_run01", "--out", str(tmp_path / "i")])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 2 and "overlap" in err
    rc = main(["replay", str(tmp_path / "missing.mat"), "--out", str(tmp_path / "x")])
    _, err = capsys.readouterr()
    assert rc == 2 and "not found" in err
    assert not (tmp_path / "i").exists() and not (tmp_path / "x").exists()


def test_shipped_identified_parameters_load():
    """``flexarm replay`` without --params uses the committed identification result."""
    assert (idf.SHIPPED / "identified.toml").is_file() and (idf.SHIPPED / "report.md").is_file()
    p = idf.default_params(1)
    assert p.name == "identified (shipped)" and p.n_joints == 1
    assert idf.values_of(p) != idf.values_of(quanser_stage1())
    assert idf.default_params(2).n_joints == 2


def test_substep_converged(monkeypatch):
    """Halving the 1 ms RK4 sub-step changes a replay by under 0.01° (an encoder count is
    0.0009°), on a stage-1 and a two-stage run."""
    import flexarm.rig.replay as rp

    for name, n in (("steps/lqg_step_10deg_run01.mat", 1), ("lqr_full_10deg.mat", 2)):
        run = load_run(data_dir() / name)
        p = idf.default_params(n)
        a = rp.simulate_run(run, p, t_final=1.5)
        monkeypatch.setattr(rp, "SUBSTEPS", 2 * rp.SUBSTEPS)
        b = rp.simulate_run(run, p, t_final=1.5)
        monkeypatch.undo()
        assert a.ok and b.ok
        assert np.degrees(np.abs(a.hub - b.hub).max()) < 0.01
        assert np.degrees(np.abs(a.deflection - b.deflection).max()) < 0.01


def test_cli_replays_a_two_stage_run(tmp_path, capsys):
    rc = main(["replay", str(data_dir() / "fsf"), "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 0, err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == "fsf" and m["status"] == "ok"
    assert {"nrmse_hub_angle_2", "nrmse_deflection_2", "nrmse_current"} <= set(m["fit"])
    assert m["fit"]["nrmse_hub_angle"] < 0.05  # stage 1 follows the measured hub closely


def test_cli_identify_without_train_uses_the_default_split(tmp_path, capsys):
    """``flexarm identify`` with no --train fits the four runs of DEFAULT_TRAIN and
    validates on the six of DEFAULT_VALIDATE, and says so."""
    import json

    out = tmp_path / "id"
    rc = main(["identify", "--params", "ei_factor", "--max-nfev", "1", "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    assert "default split" in stdout
    rep = json.loads((out / "report.json").read_text())
    assert [t.removesuffix(".mat") for t in rep["train"]] == list(idf.DEFAULT_TRAIN)
    names = {k.removesuffix(".mat") for k in rep["validation"]}
    assert names == set(idf.DEFAULT_VALIDATE)
    # with --data the runs' names are the user's: no default split, a named error
    rc = main(["identify", "--data", str(tmp_path), "--out", str(tmp_path / "x")])
    _, err = capsys.readouterr()
    assert rc == 2 and "--train is empty" in err
