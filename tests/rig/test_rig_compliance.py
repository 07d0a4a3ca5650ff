"""The compliant harmonic drive (issue 19, fifth pass; evidence only, benchmarks/rig_compliance.py):
a two-inertia joint (motor J_m, spring k_j, damping c_j, hub + beam) against hand calculations:
the rigid-joint limit k_j → ∞, the rigid-link two-inertia frequency, energy never increasing
without drive, and named errors for bad values."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from flexarm.errors import ParameterError
from flexarm.model import _kernels as kn
from flexarm.rig import identify as idf
from flexarm.rig import load_run, quanser_stage1
from flexarm.rig.data import resolve
from flexarm.rig.plant import build_plant
from flexarm.rig.presets import J_FIXTURE, J_REFLECTED, J_STAGE2_AXIS1, L1, RHO_STEEL, T1, W1
from flexarm.rig.replay import simulate_run

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import rig_compliance as rc


def _free_motion(p, comp, x0, t_end, h):
    """Integrate the compliant plant without drive; returns the states (steps, 2N+2) and ad."""
    ph, b = rc.split(p, comp)
    pl = build_plant(ph)
    x = np.array(x0, float)
    xs = [x]
    for _ in range(round(t_end / h)):
        x, ok = rc.rk4(x, 0.0, h, pl.ad, comp.k_j, comp.c_j, comp.j_motor, b,
                       float(pl.fc[0]), float(pl.fs[0]), pl.vs, 4.0 * h)  # fmt: skip
        assert ok
        xs.append(x)
    return np.array(xs), pl


def test_rigid_link_two_inertia_frequency():
    """Rigid link, no friction, no damping: θ_m − θ_h oscillates at
    ω = sqrt(k_j (1/J_m + 1/J_hub)), J_hub = fixture + ρ w t L³/3 + the tip load's inertia
    about the axis (hand values from the datasheet constants)."""
    p = quanser_stage1(n_modes=0)
    p = dataclasses.replace(p, arm=dataclasses.replace(
        p.arm, links=(dataclasses.replace(p.arm.links[0], joint_damping=0.0),)))  # fmt: skip
    comp = rc.Compliance(k_j=2e3, c_j=0.0, j_motor=J_REFLECTED[0])
    j_hub = J_FIXTURE[0] + RHO_STEEL * W1 * T1 * L1**3 / 3.0 + J_STAGE2_AXIS1
    w = math.sqrt(comp.k_j * (1.0 / comp.j_motor + 1.0 / j_hub))
    # twist 1 mrad, total momentum zero (the centre of rotation at rest)
    x0 = [0.0, 0.0, 1e-3, 0.0]
    h = 2e-5
    xs, _ = _free_motion(p, comp, x0, 0.2, h)
    d = xs[:, 2] - xs[:, 0]
    # zero crossings of the twist: half periods
    s = np.signbit(d)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tc = (idx + d[idx] / (d[idx] - d[idx + 1])) * h
    period = 2.0 * float(np.mean(np.diff(tc)))
    assert 2 * math.pi / period == pytest.approx(w, rel=1e-4)
    # the twist's amplitude stays 1 mrad (undamped, no drive)
    assert np.max(np.abs(d)) == pytest.approx(1e-3, rel=1e-4)


def test_energy_never_increases_without_drive():
    """Flexible stage 1 with modal damping, c_j, motor viscous and Karnopp friction on the
    motor, no drive: E = ½q̇ᵀM(q)q̇ + ½qᵀKq + ½J_mω_m² + ½k_j(θ_m − θ_h)² never increases
    (to RK4 round-off), and it does decrease."""
    p = idf.apply(quanser_stage1(), rc.PHYSICAL)
    comp = rc.Compliance(k_j=1e3, c_j=rc.structural_damping(1e3), j_motor=0.5 * J_REFLECTED[0])
    ph, _ = rc.split(p, comp)
    N = build_plant(ph).arm.N
    x0 = np.zeros(2 * N + 2)
    x0[1] = 0.01  # a bent beam
    x0[2 * N + 1] = 2.0  # the motor spinning at 2 rad/s
    h = 1e-4
    xs, pl = _free_motion(p, comp, x0, 1.0, h)
    K = pl.ad.K
    E = []
    for x in xs:
        q, qd = x[:N], x[N : 2 * N]
        M = kn.mass_matrix(q, pl.ad)
        E.append(0.5 * qd @ M @ qd + 0.5 * q @ (K * q) + 0.5 * comp.j_motor * x[2 * N + 1] ** 2
                 + 0.5 * comp.k_j * (x[2 * N] - q[0]) ** 2)  # fmt: skip
    E = np.array(E)
    assert np.max(np.diff(E)) <= 1e-9 * E[0]
    assert E[-1] < 0.5 * E[0]


def test_stiff_joint_is_the_rigid_model():
    """k_j → ∞ (c_j = 0): the compliant replay of an LQG run converges to today's rigid-hub
    replay (J11 = J_m + fixture, viscous and Coulomb friction at the hub), the difference
    shrinking like 1/k_j; without friction and quantisation (the closed loop is linear)."""
    p = idf.apply(quanser_stage1(), {**rc.SHIPPED, "coulomb": 0.0})
    p = dataclasses.replace(p, encoder_quantum=(0.0,), coulomb=(0.0,), stiction=(0.0,))
    run = load_run(resolve("lqg_step_10deg_run01"))
    ref = simulate_run(run, p, t_final=1.5)
    errs = []
    for kj in (1e4, 1e5, 1e6):
        pr = rc.simulate_compliant(run, p, rc.Compliance(kj, 0.0, J_REFLECTED[0]), t_final=1.5)
        assert pr.ok
        errs.append(max(np.max(np.abs(pr.hub - ref.hub)),
                        np.max(np.abs(pr.deflection - ref.deflection))))  # fmt: skip
    scale = np.max(np.abs(ref.hub))
    assert errs[1] < 0.2 * errs[0] and errs[2] < 0.2 * errs[1]
    assert errs[2] < 1e-4 * scale


def test_stiff_joint_with_friction_tends_to_the_rigid_model():
    """The same limit with the shipped Karnopp friction and the encoder's quantisation: at
    k_j = 1e6 N m/rad the replay's metrics are the rigid model's (hub to 0.01°)."""
    p = idf.apply(quanser_stage1(), rc.SHIPPED)
    run = load_run(resolve("lqg_step_10deg_run01"))
    ref = simulate_run(run, p, t_final=1.5)
    pr = rc.simulate_compliant(run, p, rc.Compliance(1e6, 0.0, J_REFLECTED[0]), t_final=1.5)
    assert np.max(np.abs(pr.hub - ref.hub)) < math.radians(0.01)


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"k_j": -1.0}, "k_j"),
        ({"k_j": math.inf}, "k_j"),
        ({"k_j": 1e3, "c_j": -0.1}, "c_j"),
        ({"k_j": 1e3, "c_j": math.nan}, "c_j"),
        ({"k_j": 1e3, "j_motor": 0.0}, "j_motor"),
        ({"k_j": 1e3, "j_motor": 0.07}, "j_motor"),  # above J11 = 0.06354
    ],
)
def test_bad_values_are_named(kw, name):
    with pytest.raises(ParameterError, match=f"Compliance.{name}") as e:
        rc.split(quanser_stage1(), rc.Compliance(**kw))
    assert repr(list(kw.values())[-1]) in str(e.value)
