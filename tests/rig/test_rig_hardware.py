"""Drive, hub friction and sensor models of the rig against hand calculations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io

from flexarm.model import ArmParams, FlexibleArm, LinkParams
from flexarm.model import _kernels as kn
from flexarm.rig import _loop as lp
from flexarm.rig import data_dir, quanser_stage1, quanser_two_stage
from flexarm.rig.plant import build_plant, natural_frequencies, sensor_rows
from flexarm.rig.presets import RigParams, encoder_quantum


def test_drive_torque_gain_and_current_limit():
    ktg = np.array([8.925])
    assert lp.drive_torque(np.array([0.5]), ktg, np.array([1.0]), np.array([0.9]))[
        0
    ] == pytest.approx(4.4625)
    # clipped at ±0.9 A, scaled by the torque factor
    assert lp.drive_torque(np.array([2.0]), ktg, np.array([1.1]), np.array([0.9]))[
        0
    ] == pytest.approx(8.925 * 1.1 * 0.9)
    assert lp.drive_torque(np.array([-3.0]), ktg, np.array([1.0]), np.array([0.9]))[
        0
    ] == pytest.approx(-8.925 * 0.9)
    # the datasheet: Ktg = 0.75 Km Kg
    assert quanser_stage1().torque_constant[0] == pytest.approx(0.75 * 0.119 * 100)
    assert quanser_two_stage().torque_constant[1] == pytest.approx(0.75 * 0.0232 * 50)


def test_encoder_quantum_matches_the_rig_file():
    d = scipy.io.loadmat(str(data_dir() / "lqr_full_10deg.mat"))
    assert encoder_quantum(100) == pytest.approx(float(d["KE_D1"].item()), rel=1e-6)
    assert encoder_quantum(50) == pytest.approx(float(d["KE_D2"].item()), rel=1e-6)
    q = encoder_quantum(100)
    for x in (0.0, 0.3, -0.123456, 5 * q, 5.49 * q, 5.51 * q):
        y = lp.quantise(x, q)
        assert abs(y - x) <= q / 2 + 1e-15
        assert abs(y / q - round(y / q)) < 1e-9
    assert lp.quantise(5.51 * q, q) == pytest.approx(6 * q)
    assert lp.quantise(0.3, 0.0) == 0.3


def _rigid(b=0.7):
    """A rigid one-link arm: J = J_h + m L²/3 + m_p L² + J_p about the joint."""
    p = ArmParams(
        links=(LinkParams(length=0.2, mass=0.15, flexural_rigidity=2.7, hub_inertia=0.06,
                          n_modes=0, joint_damping=b),),
        payload_mass=1.5,
        payload_inertia=0.1,
    )  # fmt: skip
    J = 0.06 + 0.15 * 0.2**2 / 3 + 1.5 * 0.2**2 + 0.1
    return FlexibleArm(p, inertia="full").data, J


def test_friction_slipping_is_viscous_plus_coulomb():
    ad, J = _rigid(b=0.7)
    fc, vs = np.array([0.4]), 0.01
    for w, tau in ((1.0, 0.0), (-2.0, 1.0), (0.05, -0.3)):
        qdd, f, ok = lp.friction_dynamics(
            np.zeros(1), np.array([w]), np.array([tau]), ad, fc, vs, 0.004, fc
        )
        assert ok
        assert f[0] == pytest.approx(-0.4 * math.copysign(1, w))
        assert qdd[0] == pytest.approx((tau - 0.7 * w - 0.4 * math.copysign(1, w)) / J, rel=1e-12)


def test_friction_sticks_below_breakaway_and_slips_above():
    ad, J = _rigid(b=0.0)
    fc, vs, ts = np.array([0.4]), 0.01, 0.004
    # at rest, |τ| < Fc: held (the friction is exactly −τ)
    qdd, f, _ = lp.friction_dynamics(np.zeros(1), np.zeros(1), np.array([0.3]), ad, fc, vs, ts, fc)
    assert qdd[0] == pytest.approx(0.0, abs=1e-12) and f[0] == pytest.approx(-0.3)
    # inside the band the hub is brought to rest as θ̈ = −ω/τ_s
    qdd, _, _ = lp.friction_dynamics(
        np.zeros(1), np.array([0.004]), np.array([0.1]), ad, fc, vs, ts, fc
    )
    assert qdd[0] == pytest.approx(-0.004 / ts)
    # |τ| > Fc: breaks away with Fc opposing
    qdd, f, _ = lp.friction_dynamics(np.zeros(1), np.zeros(1), np.array([-1.0]), ad, fc, vs, ts, fc)
    assert f[0] == pytest.approx(0.4) and qdd[0] == pytest.approx((-1.0 + 0.4) / J)


def test_stiction_holds_above_coulomb_then_slips_at_coulomb():
    """F_s > F_c: a joint at rest holds any |τ| <= F_s; beyond it, it slips against F_c."""
    ad, J = _rigid(b=0.0)
    fc, fs, vs, ts = np.array([0.4]), np.array([0.7]), 0.01, 0.004
    qdd, f, _ = lp.friction_dynamics(np.zeros(1), np.zeros(1), np.array([0.6]), ad, fc, vs, ts, fs)
    assert qdd[0] == pytest.approx(0.0, abs=1e-12) and f[0] == pytest.approx(-0.6)
    qdd, f, _ = lp.friction_dynamics(np.zeros(1), np.zeros(1), np.array([0.8]), ad, fc, vs, ts, fs)
    assert f[0] == pytest.approx(-0.4) and qdd[0] == pytest.approx((0.8 - 0.4) / J)
    # slipping outside the band: Coulomb only, whatever the stiction level
    qdd, f, _ = lp.friction_dynamics(
        np.zeros(1), np.array([0.5]), np.array([0.0]), ad, fc, vs, ts, fs
    )
    assert f[0] == pytest.approx(-0.4)


def test_fixed_step_integration_holds_and_breaks_away():
    """RK4 on the Karnopp model: at rest under τ < Fc nothing moves for 1 s; under τ > Fc
    θ = ½ (τ − Fc)/J t² (exact for RK4: constant acceleration)."""
    from flexarm.sim import _loop as core
    from flexarm.sim.disturbance import SinusoidalDisturbance

    ad, J = _rigid(b=0.0)
    fc = np.array([0.4])
    h = 0.001
    fr = (True, fc, fc, 0.01, 4 * h)  # the replay's friction, as the simulator's loop runs it
    dd, z = SinusoidalDisturbance().data(1), np.zeros((1, 0))
    x, st, *_ = core.advance_fr(ad, dd, fr, np.zeros(2), 0.0, h, 1000, np.array([0.39]), z, z,
                                False, 1e6)  # fmt: skip
    assert st == 0 and x[0] == 0.0 and x[1] == 0.0
    x, st, *_ = core.advance_fr(ad, dd, fr, np.zeros(2), 0.0, h, 1000, np.array([1.0]), z, z,
                                False, 1e6)  # fmt: skip
    assert st == 0 and x[0] == pytest.approx(0.5 * 0.6 / J * 1.0**2, rel=1e-9)


def test_two_joint_stick_set_is_solved_together():
    """Both joints of a rigid two-link arm at rest under small torques stay at rest."""
    p = ArmParams.uniform(2, length=0.2, mass=0.2, flexural_rigidity=1.0, hub_inertia=0.01,
                          hub_mass=[0.0, 0.5], n_modes=0, payload_mass=0.2)  # fmt: skip
    ad = FlexibleArm(p, inertia="full").data
    qdd, f, ok = lp.friction_dynamics(np.zeros(2), np.zeros(2), np.array([0.05, -0.02]), ad,
                                      np.array([0.3, 0.3]), 0.01, 0.004, np.array([0.3, 0.3]))  # fmt: skip
    assert ok and np.allclose(qdd, 0.0, atol=1e-12)
    # joint 2 loaded above its breakaway: it slips at Fc, joint 1 still held
    qdd, f, _ = lp.friction_dynamics(np.zeros(2), np.zeros(2), np.array([0.05, 0.5]), ad,
                                     np.array([0.3, 0.3]), 0.01, 0.004, np.array([0.3, 0.3]))  # fmt: skip
    assert f[1] == pytest.approx(-0.3) and qdd[0] == pytest.approx(0.0, abs=1e-12)
    assert qdd[1] > 0


def _static(arm: FlexibleArm, load: np.ndarray) -> np.ndarray:
    """Ritz static deflection δ = K2⁻¹ Φᵀ load of a clamped link (joint locked)."""
    n = arm.n
    return load / arm.data.K[n:]


def test_strain_gauge_calibration_exact_for_tip_force_not_for_tip_moment(figures):
    """(L/3) w''(0) = w(L)/L under a static tip force; = (2/3) w(L)/L under a tip moment."""
    L, EI = 0.202, 2.69
    p = ArmParams(links=(LinkParams(length=L, mass=0.15, flexural_rigidity=EI, hub_inertia=0.06,
                                    n_modes=6),))  # fmt: skip
    arm = FlexibleArm(p, inertia="full")
    c_sg, c_tip = sensor_rows(arm)
    md = arm.modes[0]
    F, M = 1.0, 1.0
    d_f = _static(arm, md.tip_value * F)
    d_m = _static(arm, md.tip_slope * M)
    q = np.zeros(arm.N)
    q[1:] = d_f
    assert c_tip[0] @ q == pytest.approx(F * L**2 / (3 * EI), rel=2e-3)
    assert c_sg[0] @ q == pytest.approx(F * L**2 / (3 * EI), rel=0.03)
    q[1:] = d_m
    assert c_tip[0] @ q == pytest.approx(M * L / (2 * EI), rel=1e-2)
    # the exact ratio is 2/3; the root curvature's modal series converges slowly (from below)
    # for a tip moment, free-end modes having zero end curvature: 0.895 of M/EI at six modes
    ratio = (c_sg[0] @ q) / (c_tip[0] @ q)
    assert 0.55 < ratio < 2 / 3
    figures.record("strain_over_tip_reading_tip_moment", ratio)
    figures.record(
        "strain_reading_tip_force_rel_err", abs(c_sg[0] @ np.r_[0, d_f] / (F * L**2 / (3 * EI)) - 1)
    )


def test_presets_sources_and_frequencies():
    p = quanser_stage1()
    lk = p.arm.links[0]
    assert lk.flexural_rigidity == pytest.approx(2.068427e11 * 0.0762 * 0.00127**3 / 12)
    assert 3 * lk.flexural_rigidity / lk.length == pytest.approx(39.957, rel=1e-4)  # Ks1
    assert lk.hub_inertia == pytest.approx(0.06353616)  # J11
    assert p.arm.payload_inertia + 1.578 * 0.202**2 == pytest.approx(0.18028)
    f_locked = natural_frequencies(p)
    f_free = natural_frequencies(p, "free")
    assert f_locked[0] < 1.8 < f_free[0]  # the measured ringing lies between
    p2 = quanser_two_stage()
    pl = build_plant(p2)
    # stage-2 assembly inertia about the stage-1 axis = CAD 0.18028
    M = kn.mass_matrix(np.zeros(pl.arm.N), pl.ad)
    J_axis = M[0, 0] - (0.06353616 + 0.7596759 * 0.202**3 / 3)
    assert J_axis == pytest.approx(0.18028, rel=1e-9)
    with pytest.raises(ValueError, match="housing_inertia"):
        RigParams(arm=p.arm, torque_constant=(1.0,), housing_inertia=0.1)
