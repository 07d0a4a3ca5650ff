"""The drive's current offset (RigParams.current_offset): delivered current
clip(i_cmd, ±i_max) + i_off, against hand calculations; offset 0 replays bit for bit as
before; bad values and parameter files refused with named errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexarm.errors import ParameterError
from flexarm.model import ArmParams, LinkParams
from flexarm.rig import _loop, quanser_stage1, quanser_two_stage
from flexarm.rig import identify as idf
from flexarm.rig import replay as rp
from flexarm.rig.data import RigDataError, Run
from flexarm.rig.presets import RigParams

KTG = 8.925  # N m/A, the rig's Ktg1 = 0.75 Km Kg


def test_offset_adds_to_the_clipped_command():
    """τ = Ktg k_τ (clip(i, ±i_max) + i_off): zero command gives Ktg k_τ i_off; a clipped
    command gives Ktg k_τ (i_max + i_off) (the offset arises after the software's clip)."""
    ktg, kt, imax = np.array([KTG]), np.array([0.8]), np.array([0.9])
    off = np.array([-0.0156])
    tau = _loop.drive_torque_offset(np.array([0.0]), ktg, kt, imax, off)
    assert tau[0] == pytest.approx(KTG * 0.8 * -0.0156, rel=1e-15)
    tau = _loop.drive_torque_offset(np.array([2.0]), ktg, kt, imax, off)
    assert tau[0] == pytest.approx(KTG * 0.8 * (0.9 - 0.0156), rel=1e-15)
    tau = _loop.drive_torque_offset(np.array([-2.0]), ktg, kt, imax, off)
    assert tau[0] == pytest.approx(KTG * 0.8 * (-0.9 - 0.0156), rel=1e-15)
    # a zero offset is the drive without one, bit for bit
    for i in (0.0, -0.0, 0.3, -1.7, 5e-17):
        a = _loop.drive_torque_offset(np.array([i]), ktg, kt, imax, np.zeros(1))
        b = _loop.drive_torque(np.array([i]), ktg, kt, imax)
        assert a[0] == b[0] and math.copysign(1, a[0]) == math.copysign(1, b[0])


def _rigid_rig(coulomb=0.0, stiction=0.0, b=0.0, **kw) -> tuple[RigParams, float]:
    """A rigid one-link arm on the rig's drive: J = J_h + m L²/3 + m_p L² + J_p."""
    arm = ArmParams(
        links=(LinkParams(length=0.2, mass=0.15, flexural_rigidity=2.7, hub_inertia=0.06,
                          n_modes=0, joint_damping=b),),
        payload_mass=1.5,
        payload_inertia=0.1,
    )  # fmt: skip
    J = 0.06 + 0.15 * 0.2**2 / 3 + 1.5 * 0.2**2 + 0.1
    p = RigParams(arm=arm, torque_constant=(KTG,), coulomb=(coulomb,), stiction=(stiction,),
                  encoder_quantum=(0.0,), **kw)  # fmt: skip
    return p, J


def _open_run(i_cmd, t_final=1.0, dt=0.002) -> Run:
    t = np.arange(0.0, t_final + dt / 2, dt)
    z = np.zeros((t.size, 1))
    return Run(name="open", layout="step", controller="lqg", time=t, reference=z, hub=z,
               deflection=z, current_cmd=np.full((t.size, 1), float(i_cmd)))  # fmt: skip


def test_a_hub_held_by_friction_holds_the_offset_torque():
    """Zero command, offset o, |Ktg k_τ o| < F_s: the hub stays exactly at rest and the
    friction holds −Ktg k_τ o (the Karnopp kernel fed the drive's torque)."""
    p, J = _rigid_rig(coulomb=0.3, stiction=0.5, current_offset=-0.03)
    T = KTG * 1.0 * -0.03  # -0.268 N m
    pr = rp.simulate_run(_open_run(0.0), p, mode="open")
    assert pr.ok and np.all(pr.hub == 0.0)
    pl = rp.build_plant(p)
    tau = _loop.drive_torque_offset(np.zeros(1), pl.ktg, pl.k_tau, pl.i_max, pl.current_offset)
    qdd, f, ok = _loop.friction_dynamics(np.zeros(1), np.zeros(1), tau, pl.ad, pl.fc,
                                         pl.vs, 0.002, pl.fs)  # fmt: skip
    assert ok and tau[0] == pytest.approx(T, rel=1e-15)
    assert f[0] == pytest.approx(-T, rel=1e-12) and qdd[0] == pytest.approx(0.0, abs=1e-12)
    assert J > 0


def test_offset_above_breakaway_accelerates_the_hub_as_the_closed_form():
    """Zero command, Ktg k_τ o = T > F_s: the hub slides with θ = ½ (T − F_c)/J t² (RK4 exact
    for a constant acceleration); with viscous friction b and no Coulomb level
    θ = (T/b)(t − τ(1 − e^(−t/τ))), τ = J/b."""
    o = 0.06
    p, J = _rigid_rig(coulomb=0.3, stiction=0.3, torque_factor=(0.9,), current_offset=o)
    T = KTG * 0.9 * o
    pr = rp.simulate_run(_open_run(0.0), p, mode="open")
    t = pr.time
    assert pr.hub[:, 0] == pytest.approx(0.5 * (T - 0.3) / J * t**2, rel=1e-9, abs=1e-15)
    # the offset's sign: a negative offset drives the hub the other way
    pr = rp.simulate_run(_open_run(0.0), p.replace(current_offset=-o), mode="open")
    assert pr.hub[:, 0] == pytest.approx(-0.5 * (T - 0.3) / J * t**2, rel=1e-9, abs=1e-15)
    b = 0.7
    q, J = _rigid_rig(b=b, current_offset=-0.02)
    T, tau = KTG * -0.02, J / b
    pr = rp.simulate_run(_open_run(0.0, t_final=2.0), q, mode="open")
    t = pr.time
    exact = (T / b) * (t - tau * (1 - np.exp(-t / tau)))
    assert np.abs(pr.hub[:, 0] - exact).max() < 1e-9 * np.abs(exact).max()


@pytest.mark.parametrize("friction", ["karnopp", "lugre"])
def test_offset_is_a_constant_current_below_the_clip(friction):
    """On the rig's flexible stage 1, offset o with command i is the command i + o without
    offset (|i + o| < i_max; here Ktg·0.06 A = 0.54 N m > F_s: the hub slides), bit for bit, for both friction models (the offset reaches the
    LuGre loop too); with i beyond the clip it is i_max + o, not clip(i + o)."""
    base = quanser_stage1().replace(coulomb=(0.2,), stiction=(0.3,), encoder_quantum=(0.0,))
    if friction == "lugre":
        base = idf.apply(base, {"presliding_displacement": 1e-3, "bristle_damping_ratio": 1.0,
                                "stribeck_velocity": 0.01})  # fmt: skip
    o = -0.04
    a = rp.simulate_run(_open_run(0.1), base.replace(current_offset=o), mode="open")
    b = rp.simulate_run(_open_run(0.1 + o), base, mode="open")
    assert a.ok and np.any(a.hub != 0.0)
    assert np.array_equal(a.hub, b.hub) and np.array_equal(a.deflection, b.deflection)
    if friction == "karnopp":
        c = rp.simulate_run(_open_run(2.0, t_final=0.3), base.replace(current_offset=o), "open")
        d = rp.simulate_run(_open_run(0.9 + o, t_final=0.3), base, mode="open")
        assert np.array_equal(c.hub, d.hub)


def test_bad_offsets_are_named_errors():
    p = quanser_stage1()
    for bad in (math.nan, math.inf):
        with pytest.raises(
            ParameterError, match=r"RigParams\.current_offset\[0\] must be finite \(A\)"
        ):
            p.replace(current_offset=bad)
    with pytest.raises(ParameterError,
                       match=r"current_offset\[0\] must satisfy \|offset\| <= 0\.1 x "
                             r"current_limit\[0\] = 0\.09 \(A\).*got -0\.1"):  # fmt: skip
        p.replace(current_offset=-0.1)
    assert p.replace(current_offset=-0.09).current_offset == (-0.09,)
    with pytest.raises(ParameterError, match=r"current_offset: expected 1 values"):
        p.replace(current_offset=(0.01, 0.02))
    with pytest.raises(TypeError, match=r"current_offset\[0\]"):
        p.replace(current_offset=("-0.01",))
    two = quanser_two_stage().replace(current_offset=(-0.0156, -0.0231))
    assert two.current_offset == (-0.0156, -0.0231)
    with pytest.raises(ParameterError, match=r"measured, not fitted"):
        idf.identify(["lqg_step_10deg_run01"], names=("current_offset",))


def test_offset_parameter_file_round_trip_and_checks(tmp_path):
    """The offset is read from and written to [parameters] (measured: never fitted, so the
    default fitted set is unchanged); values out of range or not numbers are refused."""
    assert "current_offset" not in idf.DEFAULT_PARAMETERS
    assert "current_offset" not in idf.values_of(idf.default_params(1))  # 0: not written
    vals = idf.values_of(idf.default_params(1))
    p = idf.apply(quanser_stage1(), {**vals, "current_offset": -0.0156})
    assert p.current_offset == (-0.0156,)
    ident = idf.Identification(
        params=p, names=tuple(vals), values=vals, initial=vals,
        sigma_log=dict.fromkeys(vals, 0.1), ci95={k: (v * 0.9, v * 1.1) for k, v in vals.items()},
        cost=0.0, nfev=1, wall_s=0.0, train=("a",), train_fit={}, message="",
    )  # fmt: skip
    f = tmp_path / "identified.toml"
    f.write_text(idf.identified_toml(ident))
    text = f.read_text()
    assert '"current_offset" = -0.0156' in text
    q = idf.load_params(f)
    assert q.current_offset == (-0.0156,)
    assert q.coulomb == p.coulomb and q.torque_factor == p.torque_factor
    q2 = idf.load_params(f, 2)  # stage 1's offset on the two-stage arm, stage 2 none
    assert q2.current_offset == (-0.0156, 0.0)
    f.write_text(text.replace('"current_offset" = -0.0156', '"current_offset" = -0.0156\n'
                              '"current_offset_2" = -0.0231'))  # fmt: skip
    assert idf.load_params(f, 2).current_offset == (-0.0156, -0.0231)
    assert idf.load_params(f, 1).current_offset == (-0.0156,)
    for bad in ("0.5", "nan", '"-0.01"', "true"):
        f.write_text(text.replace('"current_offset" = -0.0156', f'"current_offset" = {bad}'))
        with pytest.raises(RigDataError, match=r"current_offset must be a finite number within "
                                               r"\[-0\.09, 0\.09\] \(A"):  # fmt: skip
            idf.load_params(f)
