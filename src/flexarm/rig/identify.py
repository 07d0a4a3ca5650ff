"""Output-error identification of the rig's uncertain parameters from measured runs.

The residual of a training run is the simulated minus the measured hub angle and deflection
(every 5th logged sample, 10 ms), each divided by the measured signal's range and by the
square root of its length (every run and channel weighs the same), plus the deflection over
the late ringing (from 0.3 s after the largest swing, over the ringing's own range) and the
relative error of the ringing's dominant frequency: without these the 0.2° ringing that
shows the structural mode weighs nothing against the 2° swing of the step.  The parameters are
fitted in log space (all are positive) by :func:`scipy.optimize.least_squares` (trust-region
reflective, forward-difference Jacobian); the simulations of the runs go in parallel threads
(the compiled loop releases the GIL).

Confidence intervals: the residuals are correlated in time (m counts samples, not independent
errors), so cov(log p) is the cluster-robust sandwich (JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g) (JᵀJ)⁻¹
over time blocks g of :data:`BLOCK_S` seconds of every run (:func:`sandwich_covariance`),
never narrower than the white-noise (JᵀJ)⁻¹ s²; 95 % as exp(log p ± 1.96 σ).  Both σ and the
correlation matrix of the estimates are written to ``identified.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .. import _io, _validation
from ..errors import ParameterError
from .data import RigDataError, Run, data_digest, load_run, resolve
from .plant import build_plant
from .presets import (
    CURRENT_LIMIT,
    MAX_OFFSET_FRACTION,
    RigParams,
    quanser_stage1,
    quanser_two_stage,
)
from .replay import (
    compare,
    dominant_frequency,
    nrmse,
    overlay_figure,
    simulate_lumped,
    simulate_run,
    step_window,
    write_json,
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
DEFAULT_PARAMETERS = (
    "ei_factor", "tip_inertia", "viscous", "coulomb", "stiction_factor", "damping_ratio",
    "torque_factor",
)  # fmt: skip
DEFAULT_TRAIN = (
    "lqg_step_20deg_run01",
    "lqg_step_neg_10deg_run01",
    "hinf_step_neg_20deg_run01",
    "hinf_step_10deg_run01",
)
DEFAULT_VALIDATE = (
    "lqg_step_neg_20deg_run01",
    "lqg_step_10deg_run01",
    "lqg_step_0deg_run02",
    "hinf_step_20deg_run01",
    "hinf_step_neg_10deg_run01",
    "hinf_step_0deg_run02",
)
DECIMATE = 5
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
def _runs(items) -> list[Run]:
    return [x if isinstance(x, Run) else load_run(resolve(x)) for x in items]


def _label(item, run: Run) -> str:
    return repr(str(item)) if not isinstance(item, Run) else f"run {run.name!r}"


def _check_distinct(what: str, items, runs: list[Run]) -> list[str]:
    """The data digests of ``runs``; a :class:`ParameterError` if two hold the same data
    (the same file twice, or a byte-identical copy under another name)."""
    digests = [data_digest(r) for r in runs]
    seen: dict[str, int] = {}
    for i, d in enumerate(digests):
        if d in seen:
            j = seen[d]
            a, b = _label(items[j], runs[j]), _label(items[i], runs[i])
            same = (
                f"{a} is given twice (entries {j + 1} and {i + 1})"
                if a == b
                else f"{a} (entry {j + 1}) and {b} (entry {i + 1}) hold the same data"
            )
            raise ParameterError(
                f"identify: {what} holds the same run twice: {same} (data SHA-256 "
                f"{d[:16]}...); give each run once"
            )
        seen[d] = i
    return digests


#: scipy.optimize.least_squares's status codes, in flexarm's words
_STOPS = {
    1: "converged: the gradient fell below gtol = 1e-8",
    2: "converged: the cost changed by less than ftol = 1e-8 (relative) in the last step",
    3: "converged: the step fell below xtol = 1e-8 (relative)",
    4: "converged: the cost change and the step both fell below ftol = xtol = 1e-8",
}


def _stop_message(status: int, nfev: int, max_nfev: int, scipy_message: str) -> str:
    evals = f"{nfev} evaluation{'' if nfev == 1 else 's'} of the residual"
    if status == 0:
        return (
            f"the fit did not converge: it stopped after {evals}, "
            f"the limit max_nfev = {max_nfev} (the Jacobian's finite differences are not "
            "counted), so the values are its last iterate, not an optimum, and their "
            "intervals do not hold; raise --max-nfev (identify(max_nfev=...) from Python) and fit again"
        )
    if status in _STOPS:
        return f"{_STOPS[status]} after {evals}"
    return f"the fit failed (scipy least_squares status {status}: {scipy_message})"


def ringing_window(run: Run) -> tuple[int, int] | None:
    """(start, end) of the measured ringing: from 0.3 s after the largest deflection swing
    that follows the step to the end of the step's window (None without a step)."""
    w = step_window(run.time, run.reference[:, 0])
    if w is None:
        return None
    k0, k1, _, _ = w
    kp = k0 + int(np.argmax(np.abs(run.deflection[k0:k1, 0])))
    start = kp + round(0.3 / run.sample_period)
    return (start, k1) if k1 - start > 200 else None


#: forward-difference step of the Jacobian in log space (2 % of each parameter).  The residual
#: is not smooth at small scales: the encoder's quantisation feeds the controller, and a
#: stick or slip event moves by a whole sub-step; at a 0.1 % step the stiction column of the
#: Jacobian was exactly zero and the EI column 30 times its 2 % value (issue 19)
DIFF_STEP = 2e-2

#: length (s) of the time blocks of the residuals' cluster-robust (sandwich) covariance
BLOCK_S = 0.5


def _residual(
    run: Run, p: RigParams, t_final: float | None, plant=None, blocks: bool = False
) -> np.ndarray:
    """Output error of θ_h and θ_t (each over its range), plus two terms on the ringing
    (θ_t over the ringing window, over the ringing's own range, and the relative error of
    its dominant frequency), so that the small late ringing weighs as much as the swing.

    With ``blocks``: (residual, block index of each entry), the blocks being the
    :data:`BLOCK_S`-long time windows of the run (the frequency term in the last one)."""
    pred = simulate_run(run, p, t_final=t_final, plant=plant)
    k = pred.time.size
    parts = []
    labels = []
    series = []
    kb = max(1, round(BLOCK_S / run.sample_period))
    for j in range(run.n_stages):
        series += [
            (run.hub[:k, j], pred.hub[:, j], 0),
            (run.deflection[:k, j], pred.deflection[:, j], 0),
        ]
    ring = ringing_window(run)
    if ring is not None and ring[1] <= k:
        a, b = ring
        series.append((run.deflection[a:b, 0], pred.deflection[a:b, 0], a))
    for meas, sim, first in series:
        labels.append((first + np.arange(0, meas.size, DECIMATE)) // kb)
        m, s = meas[::DECIMATE], sim[::DECIMATE]
        rng = max(float(np.ptp(m)), 1e-6)
        r = (s - m) / rng / math.sqrt(m.size)
        if not pred.ok or not np.all(np.isfinite(r)):
            r = np.where(np.isfinite(r), r, 1.0)
            r = np.maximum(np.abs(r), 1.0 / math.sqrt(m.size))
        parts.append(r)
    if ring is not None and ring[1] <= k:
        a, b = ring
        fm = dominant_frequency(run.deflection[a:b, 0], run.sample_period)
        fs = dominant_frequency(pred.deflection[a:b, 0], run.sample_period)
        parts.append(np.array([(fs - fm) / fm if math.isfinite(fs) else 1.0]))
        labels.append(np.array([(k - 1) // kb]))
    r = np.concatenate(parts)
    return (r, np.concatenate(labels)) if blocks else r


def sandwich_covariance(J: np.ndarray, r: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Cluster-robust covariance (JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g) (JᵀJ)⁻¹ · G/(G−1) of a
    least-squares estimate whose residuals are correlated within the groups (time blocks of
    the runs) and independent between them."""
    bread = np.linalg.pinv(J.T @ J)
    q = J.shape[1]
    meat = np.zeros((q, q))
    ug = np.unique(groups)
    for g in ug:
        s = J[groups == g].T @ r[groups == g]
        meat += np.outer(s, s)
    G = ug.size
    return bread @ meat @ bread * (G / max(1, G - 1))


@dataclasses.dataclass
class Identification:
    params: RigParams
    names: tuple[str, ...]
    values: dict[str, float]
    initial: dict[str, float]
    sigma_log: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    cost: float
    nfev: int
    wall_s: float
    train: tuple[str, ...]
    train_fit: dict[str, dict]
    message: str
    #: False when the fit stopped at max_nfev (``message`` says so in flexarm's words)
    converged: bool = True
    #: σ of log p from (JᵀJ)⁻¹ s² (white residuals), for comparison with ``sigma_log``
    sigma_log_iid: dict[str, float] = dataclasses.field(default_factory=dict)
    #: correlation matrix of the log-parameter estimates (sandwich covariance), names order
    correlation: list = dataclasses.field(default_factory=list)


def identify(
    train,
    *,
    base: RigParams | None = None,
    names=DEFAULT_PARAMETERS,
    initial: dict[str, float] | None = None,
    t_final: float | None = None,
    workers: int | None = None,
    max_nfev: int = 60,
    verbose: bool = False,
) -> Identification:
    """Fit ``names`` on the training runs (paths, names or :class:`Run`)."""
    train = list(train)
    if not train:
        raise ParameterError("identify: the training list is empty (give at least one run)")
    runs = _runs(train)
    _check_distinct("the training list", train, runs)
    max_nfev = _validation.integer("identify", "max_nfev", max_nfev, 1)
    base = quanser_stage1() if base is None else base
    if any(r.n_stages != base.n_joints for r in runs):
        raise ParameterError(
            f"identify: training runs must have {base.n_joints} stage(s) like the base parameters "
            "(stage-1 step runs for the default one stage)"
        )
    names = tuple(names)
    measured = [n for n in names if n in MEASURED]
    if measured:
        raise ParameterError(
            f"identify: {measured} (A) are measured, not fitted (the drive's current offset "
            "comes from the logged current); set them in the base parameters "
            "(RigParams.current_offset) instead"
        )
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown or not names:
        raise ParameterError(f"identify: unknown parameters {unknown}; known: {list(PARAMETERS)}")
    start = {**LUGRE_START, **values_of(base)}
    start["coulomb"] = max(start["coulomb"], 0.1)
    if "coulomb_2" in start:
        start["coulomb_2"] = max(start["coulomb_2"], 0.01)
    start.update(initial or {})
    lo = np.log([PARAMETERS[n][1] for n in names])
    hi = np.log([PARAMETERS[n][2] for n in names])
    x0 = np.clip(np.log([start[n] for n in names]), lo + 1e-9, hi - 1e-9)
    workers = workers or min(len(runs), os.cpu_count() or 1)
    pool = ThreadPoolExecutor(max_workers=workers)

    def params_at(x):
        return apply(base, dict(zip(names, np.exp(x).tolist(), strict=True)))

    size = []

    def fun(x):
        try:
            p = params_at(x)
        except ParameterError:
            # a combination outside the model's domain (a LuGre σ1 above its passivity bound
            # 4 sqrt(2e) F_c/v_s): the worst residual, as a run that fails
            if not size:
                raise
            return np.ones(size[0])
        pl = build_plant(p)  # one plant for all runs
        r = np.concatenate(list(pool.map(lambda r: _residual(r, p, t_final, pl), runs)))
        size[:] = [r.size]
        if verbose:
            vals = " ".join(f"{n}={v:.4g}" for n, v in zip(names, np.exp(x), strict=True))
            print(f"  cost {0.5 * r @ r:.5g}  {vals}", file=sys.stderr, flush=True)
        return r

    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    try:
        res = least_squares(fun, x0, bounds=(lo, hi), diff_step=DIFF_STEP, x_scale=1.0,
                            max_nfev=max_nfev, method="trf")  # fmt: skip
    finally:
        pool.shutdown()
    wall = time.perf_counter() - t0
    m, q = res.fun.size, len(names)
    s2 = float(res.fun @ res.fun) / max(1, m - q)
    J = res.jac
    # block labels of every residual entry: (run, time block) -> one group id
    pl = build_plant(params_at(res.x))
    groups = np.concatenate([
        1000 * i + _residual(r, params_at(res.x), t_final, pl, blocks=True)[1]
        for i, r in enumerate(runs)
    ])  # fmt: skip
    if verbose:
        print(f"  Jacobian column norms {np.linalg.norm(J, axis=0)}", file=sys.stderr)
    try:
        cov_iid = np.linalg.inv(J.T @ J) * s2
        sig_iid = np.sqrt(np.clip(np.diag(cov_iid), 0, None))
        cov = sandwich_covariance(J, res.fun, groups)
        sig = np.sqrt(np.clip(np.diag(cov), 0, None))
        # the robust interval is never narrower than the white-noise one
        sig = np.maximum(sig, sig_iid)
        d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
        corr = cov / np.outer(d, d)
    except np.linalg.LinAlgError:
        sig = sig_iid = np.full(q, np.inf)
        corr = np.full((q, q), np.nan)
    vals = dict(zip(names, np.exp(res.x).tolist(), strict=True))
    p = dataclasses.replace(params_at(res.x), name="identified")
    fits = {}
    for r in runs:
        pr = simulate_run(r, p, t_final=t_final)
        k = pr.time.size
        fits[r.name] = {
            "nrmse_hub_angle": nrmse(pr.hub[:, 0], r.hub[:k, 0]),
            "nrmse_deflection": nrmse(pr.deflection[:, 0], r.deflection[:k, 0]),
        }
    return Identification(
        params=p,
        names=names,
        values=vals,
        initial={n: float(start[n]) for n in names},
        sigma_log=dict(zip(names, sig.tolist(), strict=True)),
        sigma_log_iid=dict(zip(names, sig_iid.tolist(), strict=True)),
        correlation=corr.tolist(),
        ci95={
            n: (float(np.exp(res.x[i] - 1.96 * sig[i])), float(np.exp(res.x[i] + 1.96 * sig[i])))
            for i, n in enumerate(names)
        },
        cost=float(res.cost),
        nfev=int(res.nfev),
        wall_s=wall,
        train=tuple(r.name for r in runs),
        train_fit=fits,
        message=_stop_message(int(res.status), int(res.nfev), max_nfev, str(res.message)),
        converged=int(res.status) > 0,
    )


def _offsets_of(p: RigParams) -> dict[str, float]:
    """The nonzero current offsets of ``p`` as [parameters] entries (measured, not fitted)."""
    return {k: v for k, v in values_of(p).items() if k in MEASURED}


def identified_toml(ident: Identification) -> str:
    doc = {
        "preset": "quanser_two_stage" if ident.params.n_joints == 2 else "quanser_stage1",
        "friction_model": ident.params.friction_model,
        "note": "flexarm identify: output-error fit of stage-1 parameters; 95 % intervals "
        "from the cluster-robust sandwich covariance over 0.5-s time blocks of the runs",
        "train": list(ident.train),
        "parameters": {**ident.values, **_offsets_of(ident.params)},
        "units": {
            **{n: PARAMETERS[n][0] for n in ident.names},
            **{n: MEASURED[n][0] for n in _offsets_of(ident.params)},
        },
        "initial": dict(ident.initial),
        "ci95": {n: {"low": lo, "high": hi} for n, (lo, hi) in ident.ci95.items()},
        "sigma_log": dict(ident.sigma_log),
        "sigma_log_iid": dict(ident.sigma_log_iid),
        "correlation": {
            a: {b: float(ident.correlation[i][j]) for j, b in enumerate(ident.names)}
            for i, a in enumerate(ident.names)
        }
        if ident.correlation
        else {},
        "fit": {"cost": ident.cost, "nfev": ident.nfev, "wall_s": ident.wall_s,
                "converged": ident.converged, "stop": ident.message,
                **{f"{r}.{k}": v for r, f in ident.train_fit.items() for k, v in f.items()}},
    }  # fmt: skip
    return to_toml(doc)


# ---------------------------------------------------------------------- report
METRICS = ("rise_time", "overshoot", "max_abs_deflection", "steady_state_error", "resonance_hz")
FITS = ("nrmse_hub_angle", "nrmse_deflection")


def _fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.3e}"


def compare_models(run: Run, identified: RigParams, datasheet: RigParams | None = None) -> dict:
    datasheet = datasheet or (quanser_two_stage() if run.n_stages == 2 else quanser_stage1())
    return {
        "datasheet": compare(run, simulate_run(run, datasheet)),
        "identified": compare(run, simulate_run(run, identified)),
        "lumped": compare(run, simulate_lumped(run)),
    }


def report(ident: Identification, validate, out: Path | None = None, figures: bool = True) -> dict:
    """Compare datasheet, identified and the rig's lumped model on ``validate`` runs."""
    runs = _runs(validate)
    res = {}
    for r in runs:
        res[r.name] = compare_models(r, ident.params)
        if out is not None and figures:
            overlay_figure(
                r,
                [simulate_run(r, ident.params), simulate_lumped(r)],
                Path(out) / "figures" / f"{r.name}.png",
            )
    return res


def report_markdown(ident: Identification, comp: dict) -> str:
    L = ["# Identification of the Quanser 2DSFL (flexarm identify)", ""]
    L.append(f"Training runs: {', '.join(ident.train)}; {ident.wall_s:.0f} s; "
             f"{ident.message}.")  # fmt: skip
    if not ident.converged:
        L += ["", "**Warning: the fit did not converge** (see above): the values and intervals "
              "below are those of the last iterate."]  # fmt: skip
    L += [
        "",
        "| parameter | unit | datasheet / start | identified | 95 % interval |",
        "|---|---|---|---|---|",
    ]
    for n in ident.names:
        lo, hi = ident.ci95[n]
        L.append(f"| {n} | {PARAMETERS[n][0]} | {_fmt(ident.initial[n], 4)} | "
                 f"{_fmt(ident.values[n], 4)} | {_fmt(lo, 3)} – {_fmt(hi, 3)} |")  # fmt: skip
    L += ["", "## Left-out runs", "",
          "Absolute error of each predicted metric against the measured one, and the fit NRMSE "
          "(lower is better); **bold**: the best of the three models.", ""]  # fmt: skip
    wins = {k: [0, 0] for k in (*FITS, *METRICS)}
    for name, c in comp.items():
        L += [f"### {name}", "", "| quantity | measured | datasheet | identified | lumped (rig) |",
              "|---|---|---|---|---|"]  # fmt: skip
        for k in FITS:
            vals = [c[m]["fit"].get(k) for m in ("datasheet", "identified", "lumped")]
            L.append(_row(k, None, vals))
            _count(wins, k, vals)
        for k in METRICS:
            meas = c["identified"]["measured"][k]
            vals = [
                None if (meas is None or c[m]["predicted"][k] is None)
                else abs(c[m]["predicted"][k] - meas)
                for m in ("datasheet", "identified", "lumped")
            ]  # fmt: skip
            preds = [c[m]["predicted"][k] for m in ("datasheet", "identified", "lumped")]
            L.append(_row(f"{k} (pred; abs err)", meas, vals, preds))
            _count(wins, k, vals)
        L.append("")
    L += ["## Identified vs the rig's lumped model over the left-out runs", "",
          "| quantity | identified better | lumped better |", "|---|---|---|"]  # fmt: skip
    for k, (a, b) in wins.items():
        L.append(f"| {k} | {a} | {b} |")
    return "\n".join(L) + "\n"


def _row(k, meas, vals, preds=None):
    finite = [v for v in vals if v is not None]
    best = min(finite) if finite else None
    cells = []
    for i, v in enumerate(vals):
        s = _fmt(v) if preds is None else f"{_fmt(preds[i])}; {_fmt(v)}"
        cells.append(f"**{s}**" if v is not None and v == best else s)
    return f"| {k} | {_fmt(meas)} | " + " | ".join(cells) + " |"


def _count(wins, k, vals):
    ident, lump = vals[1], vals[2]
    if ident is None or lump is None:
        return
    if ident < lump:
        wins[k][0] += 1
    elif lump < ident:
        wins[k][1] += 1


def run_identify(data: Path | None, train, validate, out: Path, **kw) -> dict:
    """``flexarm identify``: fit, write ``identified.toml``, ``report.md``, ``report.json``."""
    train = list(train)
    validate = list(validate or [])
    if not train:
        raise ParameterError("identify: --train is empty (give at least one run)")
    tr = [resolve(x, data) for x in train]
    va = [resolve(x, data) for x in validate]
    tr_runs = [load_run(p) for p in tr]
    va_runs = [load_run(p) for p in va]
    # the same data twice: the same path, or a copy under another name (compared by digest)
    tr_d = _check_distinct("--train", train, tr_runs)
    _check_distinct("--validate", validate, va_runs)
    where = {d: i for i, d in enumerate(tr_d)}
    overlap = [
        (validate[i], train[where[data_digest(r)]])
        for i, r in enumerate(va_runs)
        if data_digest(r) in where
    ]
    if overlap:
        raise ParameterError(
            "identify: the training and validation lists overlap: "
            + ", ".join(
                f"{v!r} (--validate) holds the same data as {t!r} (--train)" for v, t in overlap
            )
            + "; a model is not validated on its own training data"
        )
    if tr_runs[0].n_stages == 2:
        # stage 2 on two-stage runs: stage 1 keeps the shipped identified values
        kw.setdefault("base", load_params(SHIPPED / "identified.toml", 2))
        if tuple(kw.get("names", DEFAULT_PARAMETERS)) == DEFAULT_PARAMETERS:
            kw["names"] = STAGE2
    ident = identify(tr_runs, **kw)
    if not ident.converged:  # said on the command line too, not only in the report
        print(f"flexarm identify: warning: {ident.message}", file=sys.stderr, flush=True)
    out = Path(out)
    _io.write_text(out / "identified.toml", identified_toml(ident))
    comp = report(ident, va_runs, out) if va_runs else {}
    _io.write_text(out / "report.md", report_markdown(ident, comp))
    write_json(out / "report.json", {"train": list(ident.train), "values": ident.values,
                                     "ci95": ident.ci95, "converged": ident.converged,
                                     "stop": ident.message, "validation": comp})  # fmt: skip
    return {"ident": ident, "comparison": comp}
