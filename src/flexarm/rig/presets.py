"""The Quanser 2DSFL rig as flexarm parameters, each value with its source.

Sources: [R] the rig's data README (``data/quanser-2dsfl/README.md``, read from the
configuration files of the source repository) and the rig's model parameters stored in
``lqr_full_10deg.mat`` (``J11``, ``Ks1``, ``Ktg1``...); [A] an assumption of this module.

Stage 1 (``quanser_stage1``, stage 2 locked and carried as a rigid tip load):

=================  =============================  ==============================================
quantity           value                          source
=================  =============================  ==============================================
length             0.202 m                        [R] base strain gauge to tip load
width × thickness  76.2 mm × 1.27 mm              [R] 3.0 in × 0.050 in
E                  2.068427e11 Pa                 [R] 30e6 psi
density            7850 kg/m³                     [A] carbon/spring steel (handbook value, the
                                                  README gives none); link mass 0.153 kg
EI                 E w t³/12 = 2.690 N m²         [R] (Ks = 3 EI/L = 39.96 N m/rad, as the rig)
hub inertia        0.0628 + 0.00073616 kg m²      [R] Kg² Jm + motor fixture (= J11 = 0.06354)
joint damping      4.0 N m s/rad                  [R] B11, "adjusted from open-loop step"
tip mass           1.578 kg                       [R] the whole stage-2 assembly
tip inertia        0.18028 − 1.578·0.202² kg m²   [R] CAD inertia about the stage-1 axis, moved
                   = 0.1159 kg m²                 to the tip, [A] centre of mass at the tip
modal damping ζ    0.01                           [A] (no value in the rig's files)
modes              2 (9.3 Hz second mode)         [A] the third is at 166 Hz
Ktg                0.75·0.119·100 = 8.925 N m/A   [R] 0.75 is a drive efficiency in the rig files
current limit      0.9 A                          [R] used in the step experiments
Coulomb friction   0                              [R] the rig's model has none (identified)
encoder            2π/(4·1024)/100 rad            [R]
=================  =============================  ==============================================

Two stages (``quanser_two_stage``): link 1 as above; joint 2 carries the stage-2 motor and
harmonic drive (mass 1.578 − 0.157 − link-2 mass = 1.367 kg [R]/[A]), its reflected
rotor inertia and fixture J21 = 50²·1.03e-6 + 0.00044455 = 0.00302 kg m² [R] as the hub
inertia of joint 2; link 2: 0.20185 m, 38.1 mm × 0.889 mm steel [R]; end effector
0.157 kg point mass at its tip with the block's own inertia 0.157 (44.5² + 22.4²) mm²/12
= 3.25e-5 kg m² [R]/[A]; B21 = 1.5 N m s/rad [R]; Ktg2 = 8.925 → 0.87 N m/A [R].
The stage-2 housing rotates with link 1's tip frame, not with link 2: its inertia
(``housing_inertia``, chosen so that the stage-2 assembly's inertia about the stage-1 axis
is the CAD 0.18028 kg m² [R]) is added to the constant rotational part of M on the
gradient of link 1's tip angle (exact for the ``"full"`` inertia option; see
:func:`flexarm.rig.plant.build_plant`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .. import _validation as v
from ..errors import ParameterError
from ..model import ArmParams, LinkParams
from ..sim.effects import check_lugre

# ---------------------------------------------------------------- datasheet facts [R]
E_STEEL = 2.068427e11  # Pa, 30e6 psi
RHO_STEEL = 7850.0  # kg/m^3 [A]
L1, W1, T1 = 0.202, 0.0762, 0.00127
L2, W2, T2 = 0.20185, 0.0381, 0.000889
KG = (100.0, 50.0)
KM = (0.119, 0.0232)
DRIVE_EFFICIENCY = 0.75
J_REFLECTED = (0.0628, 0.002575)
J_FIXTURE = (0.00073616, 0.00044455)
B_JOINT = (4.0, 1.5)
M_STAGE2 = 1.578  # kg, the whole stage-2 assembly
J_STAGE2_AXIS1 = 0.18028  # kg m^2 about the stage-1 axis (CAD)
M_END = 0.157
END_BLOCK = (0.0445, 0.0224)  # m
CURRENT_LIMIT = 0.9  # A
ENCODER_LINES = 1024  # quadrature: 4 counts per line
ZETA = 0.01  # [A]

#: the largest |current_offset| a RigParams accepts, as a fraction of the joint's current limit
#: (0.09 A at the rig's 0.9 A; the rig's measured offsets are 9-23 mA, 1-3 % of it)
MAX_OFFSET_FRACTION = 0.1

SENSORS = ("strain", "tip")
FRICTION_MODELS = ("karnopp", "lugre")


def encoder_quantum(gear_ratio: float) -> float:
    """Hub-angle resolution 2π/(4·1024)/Kg (rad)."""
    return 2.0 * math.pi / (4 * ENCODER_LINES) / gear_ratio


def _tup(owner, name, value, n, unit, check):
    if isinstance(value, int | float):
        value = (value,) * n
    value = tuple(value)
    if len(value) != n:
        raise ParameterError(
            f"{owner}.{name}: expected {n} values (one per joint), got {len(value)}"
        )
    return tuple(check(owner, f"{name}[{i}]", x, unit) for i, x in enumerate(value))


@dataclass(frozen=True)
class RigParams:
    """A flexarm arm plus the hardware the model lacked: drive, hub friction, sensors.

    Parameters
    ----------
    arm : ArmParams
        The mechanics; ``joint_damping`` is the viscous hub friction (N m s/rad).
    torque_constant : per joint, N m/A
        Ktg = 0.75 Km Kg, torque at the drive output per ampere of current command.
    torque_factor : per joint
        Dimensionless correction of Ktg (1 on the datasheet).
    current_limit : per joint, A
        The drive clips the current command to ±this.
    coulomb : per joint, N m
        Coulomb (slipping) hub friction Fc of the Karnopp model.
    stiction : per joint, N m
        Breakaway level Fs that a joint at rest holds before it slips (at Fc); values below
        ``coulomb`` (the default 0) mean Fs = Fc.
    stick_velocity : rad/s
        Half-width of the Karnopp stick band.
    encoder_quantum : per joint, rad (0: no quantisation)
    deflection_sensor : {"strain", "tip"}
        What the deflection channel reads: the strain-gauge calibration
        (2/3)(L/t)·ε with ε = (t/2) w''(0), i.e. (L/3) w''(0), or the true w(L)/L.
    housing_inertia : kg m²
        Inertia rotating with the tip frame of link 1 (two-stage arm only, else 0).
    friction_model : {"karnopp", "lugre"}
        The hub friction: "karnopp" (default; ``coulomb``, ``stiction``, ``stick_velocity``)
        or "lugre", the LuGre bristle model (:func:`flexarm.sim.effects.lugre_friction`:
        pre-sliding spring, Stribeck curve g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²) with
        F_c = ``coulomb``, F_s = max(``stiction``, ``coulomb``), its bristle state z per
        joint integrated with the plant).  A joint with coulomb = stiction = 0 has none.
    bristle_stiffness : per joint, N m/rad
        LuGre σ0 (> 0 on a joint with friction); F_c/σ0 is the pre-sliding displacement.
    bristle_damping : per joint, N m s/rad
        LuGre micro-damping σ1, applied as σ1 exp(−(v/v_s)²), within the passivity bound
        0 <= σ1 <= 4 sqrt(2e) F_c / v_s (:func:`flexarm.sim.effects.lugre_passivity_limit`).
    stribeck_velocity : rad/s
        LuGre v_s (> 0): width of the Stribeck curve and of the micro-damping.
    current_offset : per joint, A
        The drive's current offset i_off: the delivered current is
        clip(i_cmd, ±current_limit) + i_off, so the joint torque is
        Ktg·k_τ·(clip(i_cmd, ±current_limit) + i_off).  It adds after the clip: the limit
        is the rig software's saturation of the command, the offset arises downstream of it
        (DAC, amplifier).  Finite, |i_off| <= :data:`MAX_OFFSET_FRACTION` of the joint's
        current limit (an offset, not a second command); default 0 (none).  The rig's
        measured current sits 9-16 mA (stage 1) below the command (docs/validation.md, "The
        drive's current offset").
    """

    arm: ArmParams
    torque_constant: tuple[float, ...]
    torque_factor: tuple[float, ...] = (1.0,)
    current_limit: tuple[float, ...] = (CURRENT_LIMIT,)
    coulomb: tuple[float, ...] = (0.0,)
    stiction: tuple[float, ...] = (0.0,)
    stick_velocity: float = 0.01
    encoder_quantum: tuple[float, ...] = (0.0,)
    deflection_sensor: str = "strain"
    housing_inertia: float = 0.0
    friction_model: str = "karnopp"
    bristle_stiffness: tuple[float, ...] = 0.0  # a number: the same on every joint
    bristle_damping: tuple[float, ...] = 0.0
    stribeck_velocity: float = 0.01
    current_offset: tuple[float, ...] = 0.0  # a number: the same on every joint
    name: str = dataclasses.field(default="", compare=False)

    def __post_init__(self):
        who = "RigParams"
        if not isinstance(self.arm, ArmParams):
            raise TypeError(f"{who}.arm must be an ArmParams, got {type(self.arm).__name__}")
        n = self.arm.n_links
        s = object.__setattr__
        s(
            self,
            "torque_constant",
            _tup(who, "torque_constant", self.torque_constant, n, "N·m/A", v.positive),
        )
        s(
            self,
            "torque_factor",
            _tup(who, "torque_factor", self.torque_factor, n, "dimensionless", v.positive),
        )
        s(self, "current_limit", _tup(who, "current_limit", self.current_limit, n, "A", v.positive))
        s(self, "coulomb", _tup(who, "coulomb", self.coulomb, n, "N·m", v.nonnegative))
        s(self, "stiction", _tup(who, "stiction", self.stiction, n, "N·m", v.nonnegative))
        s(
            self,
            "encoder_quantum",
            _tup(who, "encoder_quantum", self.encoder_quantum, n, "rad", v.nonnegative),
        )
        s(self, "stick_velocity", v.positive(who, "stick_velocity", self.stick_velocity, "rad/s"))
        s(
            self,
            "housing_inertia",
            v.nonnegative(who, "housing_inertia", self.housing_inertia, "kg·m²"),
        )
        s(
            self,
            "deflection_sensor",
            v.choice(who, "deflection_sensor", self.deflection_sensor, SENSORS),
        )
        s(
            self,
            "friction_model",
            v.choice(who, "friction_model", self.friction_model, FRICTION_MODELS),
        )
        s(
            self,
            "bristle_stiffness",
            _tup(who, "bristle_stiffness", self.bristle_stiffness, n, "N·m/rad", v.nonnegative),
        )
        s(
            self,
            "bristle_damping",
            _tup(who, "bristle_damping", self.bristle_damping, n, "N·m·s/rad", v.nonnegative),
        )
        s(
            self,
            "stribeck_velocity",
            v.positive(who, "stribeck_velocity", self.stribeck_velocity, "rad/s"),
        )
        s(
            self,
            "current_offset",
            _tup(who, "current_offset", self.current_offset, n, "A", v.finite),
        )
        for j, (off, lim) in enumerate(zip(self.current_offset, self.current_limit, strict=True)):
            if abs(off) > MAX_OFFSET_FRACTION * lim:
                raise ParameterError(
                    f"{who}.current_offset[{j}] must satisfy |offset| <= "
                    f"{MAX_OFFSET_FRACTION:g} x current_limit[{j}] = {MAX_OFFSET_FRACTION * lim:g} "
                    f"(A): an offset of the drive, not a command, got {off!r}"
                )
        if self.friction_model == "lugre":
            check_lugre(
                who,
                self.coulomb,
                tuple(max(a, b) for a, b in zip(self.stiction, self.coulomb, strict=True)),
                self.stribeck_velocity,
                self.bristle_stiffness,
                self.bristle_damping,
            )
        if self.housing_inertia > 0 and n < 2:
            raise ParameterError(f"{who}.housing_inertia needs an arm of >= 2 links, got {n}")

    @property
    def n_joints(self) -> int:
        return self.arm.n_links

    def replace(self, **kw) -> RigParams:
        return dataclasses.replace(self, **kw)


def _link1(n_modes: int, zeta: float) -> dict:
    rho = RHO_STEEL * W1 * T1
    return dict(
        length=L1,
        flexural_rigidity=E_STEEL * W1 * T1**3 / 12.0,
        linear_density=rho,
        hub_inertia=J_REFLECTED[0] + J_FIXTURE[0],
        n_modes=n_modes,
        damping_ratio=zeta,
        joint_damping=B_JOINT[0],
    )


def quanser_stage1(n_modes: int = 2, damping_ratio: float = ZETA) -> RigParams:
    """Stage 1 of the 2DSFL with stage 2 locked as a rigid tip load (see the module table)."""
    arm = ArmParams(
        links=(LinkParams(name="1", **_link1(n_modes, damping_ratio)),),
        payload_mass=M_STAGE2,
        payload_inertia=J_STAGE2_AXIS1 - M_STAGE2 * L1**2,
    )
    return RigParams(
        arm=arm,
        torque_constant=(DRIVE_EFFICIENCY * KM[0] * KG[0],),
        current_limit=(CURRENT_LIMIT,),
        encoder_quantum=(encoder_quantum(KG[0]),),
        name="quanser_stage1",
    )


def quanser_two_stage(n_modes: int = 2, damping_ratio: float = ZETA) -> RigParams:
    """Both stages of the 2DSFL (see the module docstring for every value's source)."""
    rho2 = RHO_STEEL * W2 * T2
    m_link2 = rho2 * L2
    m_h2 = M_STAGE2 - M_END - m_link2
    j_h2 = J_REFLECTED[1] + J_FIXTURE[1]
    j_end = M_END * (END_BLOCK[0] ** 2 + END_BLOCK[1] ** 2) / 12.0
    link2 = LinkParams(
        name="2",
        length=L2,
        flexural_rigidity=E_STEEL * W2 * T2**3 / 12.0,
        linear_density=rho2,
        hub_mass=m_h2,
        hub_inertia=j_h2,
        n_modes=n_modes,
        damping_ratio=damping_ratio,
        joint_damping=B_JOINT[1],
    )
    arm = ArmParams(
        links=(LinkParams(name="1", **_link1(n_modes, damping_ratio)), link2),
        payload_mass=M_END,
        payload_inertia=j_end,
    )
    # stage-2 assembly about the stage-1 axis, straight, as flexarm models it
    j_model = (
        m_h2 * L1**2 + j_h2 + rho2 * ((L1 + L2) ** 3 - L1**3) / 3.0 + M_END * (L1 + L2) ** 2 + j_end
    )
    housing = J_STAGE2_AXIS1 - j_model
    return RigParams(
        arm=arm,
        torque_constant=tuple(DRIVE_EFFICIENCY * km * kg for km, kg in zip(KM, KG, strict=True)),
        torque_factor=(1.0, 1.0),
        current_limit=(CURRENT_LIMIT, CURRENT_LIMIT),
        coulomb=(0.0, 0.0),
        stiction=(0.0, 0.0),
        encoder_quantum=tuple(encoder_quantum(kg) for kg in KG),
        housing_inertia=housing,
        name="quanser_two_stage",
    )
