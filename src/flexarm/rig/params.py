"""The rig's model parameters as files: the identified parameters' names, units and ranges,
reading and writing ``identified.toml``, and the parameters that ship with flexarm.

Below both :mod:`flexarm.rig.replay` (which replays with :func:`default_params`) and
:mod:`flexarm.rig.identify` (which fits them), so neither imports the other's way back.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from .. import _validation
from ..errors import ParameterError
from .data import RigDataError
from .presets import (
    CURRENT_LIMIT,
    MAX_OFFSET_FRACTION,
    RigParams,
    quanser_stage1,
    quanser_two_stage,
)

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: name: (unit, lower, upper bound) of the identified parameters.  The bounds are the physical
#: ranges of docs/validation.md ("Physical ranges"): EI within the steel's modulus (190-215 GPa
#: against the datasheet's 206.8) and the strip's thickness and width tolerances (t³: ±6 %),
#: modal damping 0.002-0.05 (a steel strip with a clamped root and a bolted tip load), the
#: torque factor within the drive's efficiency range (harmonic drive 0.6-0.9 against the
#: files' 0.75, Km ±10 %), the hub inertia from the datasheet J11 to 2.5 J11 (the harmonic
#: drive's own wave-generator inertia is not in J11), stiction 1-3 times the Coulomb level.
PARAMETERS = {
    "ei_factor": ("dimensionless", 0.85, 1.12),
    "tip_inertia": ("kg·m²", 0.03, 0.2),
    "viscous": ("N·m·s/rad", 0.01, 20.0),
    "coulomb": ("N·m", 1e-3, 3.0),
    "stiction_factor": ("dimensionless", 1.0, 3.0),
    "damping_ratio": ("dimensionless", 0.002, 0.05),
    "torque_factor": ("dimensionless", 0.7, 1.3),
    "hub_inertia_factor": ("dimensionless", 0.8, 2.5),
    # stage 2 (two-stage arm only)
    "viscous_2": ("N·m·s/rad", 0.005, 10.0),
    "coulomb_2": ("N·m", 1e-4, 1.0),
    "damping_ratio_2": ("dimensionless", 0.002, 0.05),
    "torque_factor_2": ("dimensionless", 0.7, 1.3),
    # LuGre hub friction of stage 1 (RigParams.friction_model = "lugre"; docs/validation.md,
    # "The LuGre hub friction"): the pre-sliding displacement z0 = F_c/σ0 at the Coulomb
    # level, from a harmonic drive's torsional compliance and lost motion (1e-4 rad: a stiff 1e4 N·m/rad
    # flexspline at 1 N·m; 1e-2 rad: 0.6°, ten times the lost motion of a 100:1 drive),
    # the bristle mode's damping ratio ζ_b = σ1/(2 sqrt(σ0 J11)) (J11 the datasheet hub
    # inertia; 0.1-2: from lightly damped to over-damped, the 1995 paper's example has 0.5)
    # and the Stribeck velocity v_s (1e-3-0.1 rad/s at the hub: 0.1-10 rad/s at the motor)
    "presliding_displacement": ("rad", 1e-4, 1e-2),
    "bristle_damping_ratio": ("dimensionless", 0.1, 2.0),
    "stribeck_velocity": ("rad/s", 1e-3, 0.1),
}
#: the LuGre parameters of :data:`PARAMETERS` and the values a fit starts from when the base
#: parameters have Karnopp friction
LUGRE = ("presliding_displacement", "bristle_damping_ratio", "stribeck_velocity")
LUGRE_START = {"presliding_displacement": 1e-3, "bristle_damping_ratio": 0.5,
               "stribeck_velocity": 0.01}  # fmt: skip
#: name: (lower, upper) of the values a parameter file may hold (``load_params``, ``flexarm
#: replay --params``): the range in which the rig model is valid, wider than the physical
#: ranges of :data:`PARAMETERS` that bound the fit.  A file may hold a value outside its
#: physical range (the unbounded fit of issue 17 that ships, docs/validation.md: modal damping
#: 0.21 and torque factor 0.385 are effective values that stand in for effects the model lacks)
ACCEPTED = {
    "ei_factor": (0.3, 3.0),
    "tip_inertia": (0.01, 0.6),
    "viscous": (0.01, 20.0),
    "coulomb": (1e-3, 3.0),
    "stiction_factor": (1.0, 3.0),
    "damping_ratio": (1e-4, 0.3),
    "torque_factor": (0.3, 3.0),
    "hub_inertia_factor": (0.8, 2.5),
    "viscous_2": (0.005, 10.0),
    "coulomb_2": (1e-4, 1.0),
    "damping_ratio_2": (1e-4, 0.3),
    "torque_factor_2": (0.2, 5.0),
    "presliding_displacement": (1e-5, 0.1),
    "bristle_damping_ratio": (0.01, 10.0),
    "stribeck_velocity": (1e-4, 1.0),
}
STAGE2 = ("viscous_2", "coulomb_2", "damping_ratio_2", "torque_factor_2")
#: name: (unit, lower, upper) of the parameters that a parameter file may hold but that are
#: measured, not fitted (``identify`` refuses them): the drive's current offset of stage 1
#: and stage 2 (:attr:`RigParams.current_offset`; measured minus commanded current, negative
#: on the rig: docs/validation.md, "The drive's current offset"), within ±MAX_OFFSET_FRACTION
#: of the 0.9-A current limit
_OFF = MAX_OFFSET_FRACTION * CURRENT_LIMIT
MEASURED = {"current_offset": ("A", -_OFF, _OFF), "current_offset_2": ("A", -_OFF, _OFF)}
SHIPPED = Path(__file__).parent / "identified"


def values_of(p: RigParams) -> dict[str, float]:
    """The identified quantities of stage 1 as they stand in ``p``."""
    lk = p.arm.links[0]
    base = quanser_stage1() if p.n_joints == 1 else quanser_two_stage()
    tip = (
        p.arm.payload_inertia
        if p.n_joints == 1
        else quanser_stage1().arm.payload_inertia + p.housing_inertia - base.housing_inertia
    )
    return {
        "ei_factor": lk.flexural_rigidity / base.arm.links[0].flexural_rigidity,
        "tip_inertia": tip,
        "viscous": lk.joint_damping,
        "coulomb": p.coulomb[0],
        "stiction_factor": max(1.0, p.stiction[0] / p.coulomb[0]) if p.coulomb[0] > 0 else 1.0,
        "damping_ratio": lk.damping_ratio,
        "torque_factor": p.torque_factor[0],
        "hub_inertia_factor": lk.hub_inertia / base.arm.links[0].hub_inertia,
        **(
            {
                "viscous_2": p.arm.links[1].joint_damping,
                "coulomb_2": p.coulomb[1],
                "damping_ratio_2": p.arm.links[1].damping_ratio,
                "torque_factor_2": p.torque_factor[1],
            }
            if p.n_joints == 2
            else {}
        ),
        **(_lugre_values(p) if p.friction_model == "lugre" else {}),
        # measured, not fitted; named only where set (a zero offset is the model without one)
        **({"current_offset": p.current_offset[0]} if p.current_offset[0] != 0.0 else {}),
        **(
            {"current_offset_2": p.current_offset[1]}
            if p.n_joints == 2 and p.current_offset[1] != 0.0
            else {}
        ),
    }


def _lugre_values(p: RigParams) -> dict[str, float]:
    """z0 = F_c/σ0, ζ_b = σ1/(2 sqrt(σ0 J11)), v_s of stage 1 (without friction, F_c = 0,
    σ0 = 0: the start values :data:`LUGRE_START`, the bristles being undefined)."""
    s0, s1, fc = p.bristle_stiffness[0], p.bristle_damping[0], p.coulomb[0]
    if not (s0 > 0 and fc > 0):
        return {**LUGRE_START, "stribeck_velocity": p.stribeck_velocity}
    j = p.arm.links[0].hub_inertia
    return {
        "presliding_displacement": fc / s0,
        "bristle_damping_ratio": s1 / (2.0 * math.sqrt(s0 * j)),
        "stribeck_velocity": p.stribeck_velocity,
    }


def apply(p: RigParams, values: dict[str, float]) -> RigParams:
    """``p`` with stage-1 quantities set from ``values`` (names of :data:`PARAMETERS`).

    ``ei_factor`` multiplies the datasheet EI of link 1; on the two-stage arm ``tip_inertia``
    (the stage-1 tip load's inertia about the tip) moves the housing inertia by its change.
    """
    unknown = set(values) - set(PARAMETERS) - set(MEASURED)
    if unknown:
        raise ParameterError(
            f"identification parameter(s) {sorted(unknown)} unknown; known: "
            f"{list(PARAMETERS) + list(MEASURED)}"
        )
    two = p.n_joints == 2
    stage2 = set(values) & {*STAGE2, "current_offset_2"}
    if not two and stage2:
        raise ParameterError(f"stage-2 parameters {sorted(stage2)} need the two-stage arm")
    base = quanser_two_stage() if two else quanser_stage1()
    link = p.arm.links[0]
    kw = {}
    if "ei_factor" in values:
        kw["flexural_rigidity"] = base.arm.links[0].flexural_rigidity * values["ei_factor"]
    if "viscous" in values:
        kw["joint_damping"] = values["viscous"]
    if "damping_ratio" in values:
        kw["damping_ratio"] = values["damping_ratio"]
    if "hub_inertia_factor" in values:
        kw["hub_inertia"] = base.arm.links[0].hub_inertia * values["hub_inertia_factor"]
    links = (dataclasses.replace(link, **kw), *p.arm.links[1:])
    kw2 = {}
    if "viscous_2" in values:
        kw2["joint_damping"] = values["viscous_2"]
    if "damping_ratio_2" in values:
        kw2["damping_ratio"] = values["damping_ratio_2"]
    if kw2:
        links = (links[0], dataclasses.replace(links[1], **kw2), *links[2:])
    arm = dataclasses.replace(p.arm, links=links)
    rkw = {}
    if "tip_inertia" in values:
        if two:
            j0 = quanser_stage1().arm.payload_inertia
            rkw["housing_inertia"] = base.housing_inertia + values["tip_inertia"] - j0
        else:
            arm = dataclasses.replace(arm, payload_inertia=values["tip_inertia"])
    if "coulomb" in values or "stiction_factor" in values:
        # the stiction level is kept as a factor of the Coulomb level
        fc_old = p.coulomb[0]
        ratio = values.get(
            "stiction_factor", max(1.0, p.stiction[0] / fc_old) if fc_old > 0 else 1.0
        )
        fc = values.get("coulomb", fc_old)
        rkw["coulomb"] = (fc, *p.coulomb[1:])
        rkw["stiction"] = (fc * ratio, *p.stiction[1:])
    if "torque_factor" in values:
        rkw["torque_factor"] = (values["torque_factor"], *p.torque_factor[1:])
    if "coulomb_2" in values:
        c = list(rkw.get("coulomb", p.coulomb))
        c[1] = values["coulomb_2"]
        rkw["coulomb"] = tuple(c)
    if "torque_factor_2" in values:
        t = list(rkw.get("torque_factor", p.torque_factor))
        t[1] = values["torque_factor_2"]
        rkw["torque_factor"] = tuple(t)
    if "current_offset" in values or "current_offset_2" in values:
        o = list(p.current_offset)
        o[0] = values.get("current_offset", o[0])
        if two:
            o[1] = values.get("current_offset_2", o[1])
        rkw["current_offset"] = tuple(o)
    if p.friction_model == "lugre" or set(values) & set(LUGRE):
        # σ0 = F_c/z0 and σ1 = 2 ζ_b sqrt(σ0 J11) from the new F_c and J11: z0, ζ_b and v_s
        # stay as they were unless given
        lv = {**(_lugre_values(p) if p.friction_model == "lugre" else LUGRE_START),
              **{k: values[k] for k in LUGRE if k in values}}  # fmt: skip
        fc = rkw.get("coulomb", p.coulomb)[0]
        s0 = fc / lv["presliding_displacement"]
        s1 = 2.0 * lv["bristle_damping_ratio"] * math.sqrt(s0 * links[0].hub_inertia)
        rkw["friction_model"] = "lugre"
        rkw["bristle_stiffness"] = (s0, *p.bristle_stiffness[1:])
        rkw["bristle_damping"] = (s1, *p.bristle_damping[1:])
        rkw["stribeck_velocity"] = lv["stribeck_velocity"]
    return dataclasses.replace(p, arm=arm, **rkw)


# ---------------------------------------------------------------------- TOML I/O
def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return "nan" if not math.isfinite(v) else repr(float(v))
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    lines = []
    top = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in top.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for sec, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"\n[{sec}]")
            for k, v in body.items():
                if isinstance(v, dict):
                    inner = ", ".join(f"{a} = {_toml_value(b)}" for a, b in v.items())
                    lines.append(f'"{k}" = {{ {inner} }}')
                else:
                    lines.append(f'"{k}" = {_toml_value(v)}')
    return "\n".join(lines) + "\n"


#: relative slack on the bounds when a parameter file is read: a value the fit left on a bound
#: comes back through exp(log(bound)) and a decimal repr, within a few ulps of it
BOUND_SLACK = 1e-9


def outside_physical_range(values: dict[str, float]) -> dict[str, tuple[float, float]]:
    """The entries of ``values`` outside their physical range (:data:`PARAMETERS`), with it."""
    out = {}
    for k, x in values.items():
        _, lo, hi = PARAMETERS[k]
        if not lo * (1 - BOUND_SLACK) <= x <= hi * (1 + BOUND_SLACK):
            out[k] = (lo, hi)
    return out


def _read_parameters(path: Path) -> dict[str, float]:
    """The ``[parameters]`` table of a parameter file, each value checked against
    :data:`ACCEPTED` (a known name, a real number within the range the rig model accepts,
    which holds the physical ranges of :data:`PARAMETERS`); the errors name the file, the
    parameter as the file spells it, its unit, the accepted range, the physical range and the
    value."""
    where = f"parameter file {str(path)!r}"
    if not path.is_file():
        raise RigDataError(f"{where} does not exist")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigDataError(f"{where} is not valid TOML: {exc}") from None
    vals = doc.get("parameters")
    if not isinstance(vals, dict) or not vals:
        raise RigDataError(f"{where} has no [parameters] table")
    out = {}
    for k, val in vals.items():
        if k in MEASURED:
            unit, lo, hi = MEASURED[k]
            x = val if isinstance(val, int | float) and not isinstance(val, bool) else None
            if x is None or not (math.isfinite(x) and lo <= x <= hi):
                raise RigDataError(
                    f"{where}: {k} must be a finite number within [{lo:g}, {hi:g}] ({unit}, "
                    f"|offset| <= {MAX_OFFSET_FRACTION:g} x the {CURRENT_LIMIT:g}-A current "
                    f"limit), got {val!r}"
                )
            out[k] = float(x)
            continue
        if k not in PARAMETERS:
            raise RigDataError(
                f"{where}: " + _validation.unknown_key_message(k, PARAMETERS, "[parameters]")
            )
        unit, plo, phi = PARAMETERS[k]
        lo, hi = ACCEPTED[k]
        if isinstance(val, bool) or not isinstance(val, int | float):
            raise RigDataError(f"{where}: {k} must be a number ({unit}), got {val!r}")
        x = float(val)
        if not (math.isfinite(x) and lo * (1 - BOUND_SLACK) <= x <= hi * (1 + BOUND_SLACK)):
            raise RigDataError(
                f"{where}: {k} must be within [{lo:g}, {hi:g}] ({unit}), the range the rig "
                f"model accepts (its physical range, the bounds of flexarm identify's fit, "
                f"is [{plo:g}, {phi:g}]), got {x!r}"
            )
        out[k] = x
    return out


def load_params(path: str | Path, n_stages: int = 1) -> RigParams:
    """Parameters from an ``identified.toml`` (its ``[parameters]`` table applied to the
    datasheet preset of ``n_stages`` stages).

    Every value must be a known parameter within the range of :data:`ACCEPTED` (wider than
    the fit's physical bounds, :data:`PARAMETERS`); anything else is refused with a
    :class:`RigDataError` naming the file, the parameter, its unit and both ranges.  Stage-2
    values are ignored for one stage.
    """
    path = Path(path)
    vals = _read_parameters(path)
    if _friction_model_of(path, vals) == "lugre":  # the LuGre values it lacks: the start's
        vals = {**LUGRE_START, **vals}
    base = quanser_two_stage() if n_stages == 2 else quanser_stage1()
    vals = {
        k: v for k, v in vals.items() if n_stages == 2 or k not in (*STAGE2, "current_offset_2")
    }
    if n_stages == 2 and "tip_inertia" in vals:
        # on the two-stage arm the tip inertia moves the housing inertia, which must stay >= 0
        low = quanser_stage1().arm.payload_inertia - base.housing_inertia
        if vals["tip_inertia"] < low:
            raise RigDataError(
                f"parameter file {str(path)!r}: tip_inertia must be >= {low:.4g} (kg·m²) on "
                f"the two-stage arm (it replaces the stage-1 tip load inside the stage-2 "
                f"housing), got {vals['tip_inertia']!r}"
            )
    try:
        p = apply(base, vals)
    except (ParameterError, TypeError) as exc:  # a combination the model refuses
        raise RigDataError(
            f"parameter file {str(path)!r}: the values {vals} give no valid arm: {exc}"
        ) from None
    return dataclasses.replace(p, name=f"identified ({path.name})")


def _friction_model_of(path: Path, vals: dict[str, float]) -> str:
    """The file's top-level ``friction_model`` ("karnopp" or "lugre"; without one: "lugre"
    where the [parameters] hold a LuGre parameter), checked against its parameters (a LuGre
    parameter the file lacks takes its start value, :data:`LUGRE_START`)."""
    from .presets import FRICTION_MODELS

    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    has = [k for k in LUGRE if k in vals]
    model = doc.get("friction_model", "lugre" if has else "karnopp")
    where = f"parameter file {str(path)!r}"
    if model not in FRICTION_MODELS:
        raise RigDataError(
            f"{where}: friction_model must be one of {list(FRICTION_MODELS)}, got {model!r}"
        )
    if model == "karnopp" and has:
        raise RigDataError(
            f"{where}: friction_model is 'karnopp' but [parameters] holds the LuGre "
            f'parameter(s) {has}; set friction_model = "lugre" or remove them'
        )
    return model


def default_params(n_stages: int = 1) -> RigParams:
    """The identified parameters shipped with flexarm (datasheet preset if none ship)."""
    f = SHIPPED / "identified.toml"
    if f.is_file():
        p = load_params(f, n_stages)
        f2 = SHIPPED / "identified_stage2.toml"
        if n_stages == 2 and f2.is_file():
            p = apply(p, _stage2_values(f2))
        return dataclasses.replace(p, name="identified (shipped)")
    return quanser_two_stage() if n_stages == 2 else quanser_stage1()


def _stage2_values(path: Path) -> dict[str, float]:
    return {k: v for k, v in _read_parameters(Path(path)).items() if k in STAGE2}


# ---------------------------------------------------------------------- fitting
