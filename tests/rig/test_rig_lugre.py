"""The rig loop with LuGre hub friction (RigParams.friction_model = "lugre"): the bristle
state integrated with the plant, the step-size guards, and the Karnopp default unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexarm.errors import SimulationError
from flexarm.rig import _loop, data_dir, load_run, quanser_stage1
from flexarm.rig import identify as idf
from flexarm.rig import replay as rp
from flexarm.rig.data import Run

#: the Karnopp default's replay metrics before the LuGre option existed (commit 9d061ff,
#: ``compare(run, simulate_run(run, idf.default_params(n)))``): the default path must give
#: them to 1e-9
KARNOPP_BEFORE = {
    "lqg_step_10deg_run01": {
        "nrmse_hub_angle": 0.038817303880674815, "nrmse_deflection": 0.10616094413367966,
        "max_abs_deflection": 0.017911924748174747,
        "steady_state_error": 0.0011154264101358724, "resonance_hz": 1.771763156601625,
    },
    "hinf_step_neg_10deg_run01": {
        "nrmse_hub_angle": 0.1482683423201604, "nrmse_deflection": 0.11323397035085653,
        "max_abs_deflection": 0.006798362292875767,
        "steady_state_error": -0.056646803603492196, "resonance_hz": 1.7322186456488982,
    },
    "lqr_full_10deg": {
        "nrmse_hub_angle": 0.012984545718708074, "nrmse_deflection": 0.11248344960168358,
        "nrmse_hub_angle_2": 0.08293420873664031, "nrmse_deflection_2": 0.1301853184413692,
    },
}  # fmt: skip


@pytest.mark.parametrize("name", list(KARNOPP_BEFORE))
def test_karnopp_default_replays_as_before(name):
    path = data_dir() / ("lqr_full_10deg.mat" if name == "lqr_full_10deg" else f"steps/{name}.mat")
    run = load_run(path)
    p = idf.default_params(run.n_stages)
    assert p.friction_model == "karnopp"
    assert p.current_offset == (0.0,) * run.n_stages  # no drive offset either (test_rig_offset)
    c = rp.compare(run, rp.simulate_run(run, p))
    got = {**c["fit"], **c["predicted"]}
    for k, v in KARNOPP_BEFORE[name].items():
        assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


FC, FS, Z0 = 0.5, 0.8, 1e-3  # N m, N m, rad


def lugre_stage1(**kw):
    """Stage 1 with LuGre friction: σ0 = F_c/z0 = 500 N m/rad, a critically damped bristle
    mode on J11, no encoder quantisation (the pre-sliding is 1e-3 rad, 65 counts)."""
    p = idf.apply(quanser_stage1(), {"coulomb": FC, "stiction_factor": FS / FC,
                                      "presliding_displacement": Z0,
                                      "bristle_damping_ratio": 1.0, "stribeck_velocity": 0.01})  # fmt: skip
    return p.replace(encoder_quantum=(0.0,), **kw)


def ramp_run(i_top, up=4.0, hold=2.0, dt=0.002):
    """An open-loop record: the current ramped to i_top, held, ramped back to 0, held."""
    t = np.arange(0.0, 2 * (up + hold) + dt / 2, dt)
    i = i_top * np.clip(np.minimum(t / up, (2 * up + hold - t) / up), 0.0, 1.0)
    z = np.zeros((t.size, 1))
    return Run(name="ramp", layout="step", controller="lqg", time=t, reference=z, hub=z,
               deflection=z, current_cmd=i[:, None])  # fmt: skip


def test_presliding_of_the_rig_hub_under_a_slow_current_ramp():
    """The drive torque T = Ktg k_τ i ramped to T = F_s/2 moves the hub of the flexible arm by
    the quasi-static pre-sliding −(F_s/σ0) ln(1 − T/F_s) (the beam carries no static load
    without gravity) and leaves −(F_s/σ0) ln(1 − (T/F_s)²) when the current is removed; the
    Karnopp hub does not move at all (it sticks below F_s)."""
    p = lugre_stage1()
    assert p.bristle_stiffness[0] == pytest.approx(FC / Z0)
    T = 0.5 * FS
    i_top = T / (p.torque_constant[0] * p.torque_factor[0])
    run = ramp_run(i_top)
    pr = rp.simulate_run(run, p, mode="open")
    assert pr.ok
    k_top, k_end = round(6.0 / 0.002), run.time.size - 1
    s0 = p.bristle_stiffness[0]
    # to 2 %, not exactly: the current is a 2-ms staircase and the beam rings (ζ = 0.01), so
    # the hub's velocity changes sign in small loops that the monotone formula leaves out
    # (the rigid hub of tests/sim/test_lugre.py meets it to 0.5 %)
    assert pr.hub[k_top, 0] == pytest.approx(-(FS / s0) * math.log(1 - T / FS), rel=2e-2)
    assert pr.hub[k_end, 0] == pytest.approx(-(FS / s0) * math.log(1 - (T / FS) ** 2), rel=2e-2)
    kar = rp.simulate_run(run, quanser_stage1().replace(coulomb=(FC,), stiction=(FS,),
                                                        encoder_quantum=(0.0,)), mode="open")  # fmt: skip
    assert np.abs(kar.hub).max() < 1e-6


def test_lugre_replay_substep_converged(monkeypatch):
    """Twice the RK4 sub-steps change a LuGre replay by under 0.01° (hub and deflection)."""
    run = load_run(data_dir() / "steps" / "hinf_step_20deg_run01.mat")
    p = idf.apply(quanser_stage1(), {"coulomb": 0.7, "stiction_factor": 1.5,
                                      "presliding_displacement": 2e-4,
                                      "bristle_damping_ratio": 1.0, "stribeck_velocity": 0.01})  # fmt: skip
    a = rp.simulate_run(run, p, t_final=2.0)
    monkeypatch.setattr(rp, "SUBSTEPS", 2 * rp.SUBSTEPS)
    b = rp.simulate_run(run, p, t_final=2.0)
    assert a.ok and b.ok
    assert np.degrees(np.abs(a.hub - b.hub).max()) < 0.01
    assert np.degrees(np.abs(a.deflection - b.deflection).max()) < 0.01


def test_a_bristle_too_stiff_for_the_step_is_refused(monkeypatch):
    """The hub-on-bristle mode beyond MAX_SUBSTEPS: a SimulationError naming σ0; the sliding
    bristle equation beyond the adaptive limit: the run stops with its own status."""
    run = load_run(data_dir() / "steps" / "lqg_step_10deg_run01.mat")
    stiff = lugre_stage1().replace(bristle_stiffness=(5e7,), bristle_damping=(0.0,))
    with pytest.raises(SimulationError, match=r"bristle_stiffness \[50000000\.0\] \(N·m/rad\)"):
        rp.simulate_run(run, stiff)
    p = idf.apply(lugre_stage1(), {"presliding_displacement": 1e-4})
    assert rp.simulate_run(run, p).ok  # σ0|v|/g up to ~5e3 1/s: resolved by halving the step
    monkeypatch.setattr(rp, "MAX_ADAPTIVE_SUBSTEPS", rp.SUBSTEPS)  # no halving allowed
    pr = rp.simulate_run(run, p)
    assert pr.status == "diverged"
    assert pr.message == _loop.STATUS_MESSAGES[_loop.FRICTION_STIFF]


def test_lugre_parameters_round_trip_and_file_checks(tmp_path):
    vals = {**{k: v for k, v in idf.values_of(idf.default_params(1)).items()},
            "damping_ratio": 0.03, "torque_factor": 0.8, "presliding_displacement": 2e-3,
            "bristle_damping_ratio": 0.7, "stribeck_velocity": 0.02}  # fmt: skip
    p = idf.apply(quanser_stage1(), vals)
    assert p.friction_model == "lugre"
    got = idf.values_of(p)
    for k, v in vals.items():
        assert got[k] == pytest.approx(v, rel=1e-12), k
    assert p.bristle_stiffness[0] == pytest.approx(vals["coulomb"] / 2e-3)
    j = p.arm.links[0].hub_inertia
    assert p.bristle_damping[0] == pytest.approx(2 * 0.7 * math.sqrt(p.bristle_stiffness[0] * j))
    ident = idf.Identification(
        params=p, names=tuple(vals), values=vals, initial=vals,
        sigma_log=dict.fromkeys(vals, 0.1), ci95={k: (v * 0.9, v * 1.1) for k, v in vals.items()},
        cost=0.0, nfev=1, wall_s=0.0, train=("a",), train_fit={}, message="",
    )  # fmt: skip
    f = tmp_path / "identified.toml"
    f.write_text(idf.identified_toml(ident))
    assert 'friction_model = "lugre"' in f.read_text()
    q = idf.load_params(f)
    assert q.friction_model == "lugre" and q.bristle_stiffness == p.bristle_stiffness
    assert idf.load_params(f, 2).friction_model == "lugre"
    from flexarm.rig.data import RigDataError

    text = f.read_text()
    f.write_text(text.replace('friction_model = "lugre"', 'friction_model = "karnopp"'))
    with pytest.raises(RigDataError, match=r"'karnopp' but \[parameters\] holds the LuGre"):
        idf.load_params(f)
    f.write_text(text.replace('"stribeck_velocity" = 0.02\n', "", 1))
    assert idf.load_params(f).stribeck_velocity == idf.LUGRE_START["stribeck_velocity"]
    f.write_text(text.replace('friction_model = "lugre"', 'friction_model = "dahl"'))
    with pytest.raises(RigDataError, match=r"friction_model must be one of"):
        idf.load_params(f)


def test_cli_identify_fits_the_lugre_parameters(tmp_path, capsys):
    """``flexarm identify --friction lugre`` fits the LuGre parameters too and writes a file
    that ``flexarm replay --params`` reads back as LuGre friction."""
    from flexarm.cli import main

    out = tmp_path / "i"
    rc = main(["identify", "--train", "lqg_step_10deg_run01", "--friction", "lugre",
               "--max-nfev", "1", "--out", str(out)])  # fmt: skip
    printed, err = capsys.readouterr()
    assert rc == 0, err
    for k in idf.LUGRE:
        assert k in printed
    p = idf.load_params(out / "identified.toml")
    assert p.friction_model == "lugre" and p.bristle_stiffness[0] > 0
    rc = main(["replay", "lqg_step_10deg_run01", "--params", str(out / "identified.toml"),
               "--out", str(tmp_path / "r")])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 0, err
