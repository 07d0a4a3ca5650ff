"""Configuration of a flexible-arm task and the drawing of its episodes (no gymnasium here).

Shared by :class:`~flexarm.gym.FlexibleArmEnv` and
:class:`~flexarm.gym.FlexibleArmVectorEnv`, so that an episode of a sub-environment is
drawn by exactly the same code, from the same generator, as a single environment's.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _validation as v
from ..control import SinusoidalReference, TabulatedReference
from ..control.reference import RefData
from ..errors import ParameterError
from ..model import ArmParams, FlexibleArm, deluca_siciliano_arm, paper_arm
from ..sim import SinusoidalDisturbance
from ..sim.disturbance import DistData
from . import _kernels as gk

PRESETS = {"paper": paper_arm, "deluca_siciliano": deluca_siciliano_arm}
TASKS = ("regulation", "tracking")
ARM_FIELDS = ("payload_mass", "payload_inertia", "gravity")
LINK_FIELDS = (
    "length",
    "flexural_rigidity",
    "mass",
    "linear_density",
    "hub_mass",
    "hub_inertia",
    "damping_ratio",
    "joint_damping",
)
PARAM_NAMES = ARM_FIELDS + LINK_FIELDS
COMPONENTS = ("tracking", "deflection", "torque", "smoothness", "termination")
OPTION_KEYS = ("params", "randomize", "initial_state", "target")

_OWNER = "FlexibleArmEnv"


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward ``r = sum of the components`` (see docs/gym.md).

    tracking : 1/rad²
        on ``-Σ e_i²``, e = θ − y_r (rad, not wrapped: a full turn of a joint is an error).
    deflection : 1/m²
        on ``-Σ w_i²``, w_i the elastic tip deflection of link i (m).
    torque : dimensionless
        on ``-Σ a_i²``, a = u / torque_limit the clipped action.
    smoothness : dimensionless
        on ``-Σ (a_i − a_prev,i)²``, the change of action over one control period.
    termination : dimensionless
        charged per step the episode had left (this one included) on the step where it
        terminates (divergence or ``error_limit``): ending early never pays when it exceeds
        the per-step cost.
    """

    tracking: float = 1.0
    deflection: float = 100.0
    torque: float = 0.01
    smoothness: float = 0.01
    termination: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(
                self,
                f.name,
                v.nonnegative("RewardWeights", f.name, getattr(self, f.name), "see docs/gym.md"),
            )

    def array(self) -> np.ndarray:
        return np.array([getattr(self, c) for c in COMPONENTS], dtype=float)


class Episode(NamedTuple):
    """What a reset draws: the arm, its compiled data, the signals and the initial state."""

    params: ArmParams
    arm: FlexibleArm
    dd: DistData
    rd: RefData
    x0: np.ndarray
    reference: SinusoidalReference


# ------------------------------------------------------------------ helpers
def _steps(Ts: float, dt: float | None) -> tuple[float, int]:
    """(h, nsub) as in flexarm.simulate: the largest step <= 1 ms dividing Ts, or dt."""
    if dt is None:
        nsub = max(1, math.ceil(Ts / 1e-3 - 1e-9))
        return Ts / nsub, nsub
    dt = v.positive(_OWNER, "dt", dt, "s")
    ratio = Ts / dt
    nsub = round(ratio)
    if nsub < 1 or abs(ratio - nsub) > 1e-9 * ratio:
        raise ParameterError(
            f"{_OWNER}: sample_period must be an integer multiple of dt (s), "
            f"got sample_period={Ts}, dt={dt}"
        )
    return Ts / nsub, nsub


def _unknown(name, where: str) -> ParameterError:
    near = v.nearest(str(name), PARAM_NAMES)
    hint = f"; did you mean {near!r}?" if near else ""
    return ParameterError(
        f"{where}: unknown parameter {name!r}{hint} (valid: {', '.join(PARAM_NAMES)})"
    )


def _check_name(name, where: str) -> str:
    if not isinstance(name, str) or name not in PARAM_NAMES:
        if name == "n_modes":
            raise ParameterError(
                f"{where}: n_modes changes the state dimension; set it with the n_modes "
                "argument of the environment, not per episode"
            )
        raise _unknown(name, where)
    return name


def _per_link(name: str, value, n: int, where: str) -> list:
    """A scalar (the same for every link) or one value per link."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return [float(value)] * n
    vals = list(np.asarray(value, dtype=float).ravel()) if not isinstance(value, str) else None
    if vals is None or len(vals) != n:
        raise ParameterError(
            f"{where}: {name} must be a number or {n} numbers (one per link), got {value!r}"
        )
    return [float(x) for x in vals]


def apply_params(base: ArmParams, values: dict, where: str = "options['params']") -> ArmParams:
    """``base`` with the named ArmParams / LinkParams fields replaced (validated again).

    Per-link fields take a scalar (every link) or one value per link.  Changing a link's
    ``length`` keeps its mass; ``mass`` and ``linear_density`` replace each other.
    """
    if not values:
        return base
    if not isinstance(values, dict):
        raise TypeError(f"{where} must be a dict of parameter name -> value")
    n = base.n_links
    arm_kw = {}
    link_kw: list[dict] = [{} for _ in range(n)]
    for name, value in values.items():
        _check_name(name, where)
        if name in ARM_FIELDS:
            arm_kw[name] = v.real(where, name, value)
        else:
            for i, x in enumerate(_per_link(name, value, n, where)):
                link_kw[i][name] = x
    links = []
    for lk, kw in zip(base.links, link_kw, strict=True):
        if "mass" in kw and "linear_density" not in kw:
            kw["linear_density"] = None
        elif "linear_density" in kw and "mass" not in kw:
            kw["mass"] = None
        elif "length" in kw and "mass" not in kw:
            kw["linear_density"] = None  # keep the link's mass
        links.append(dataclasses.replace(lk, **kw) if kw else lk)
    return dataclasses.replace(base, links=tuple(links), **arm_kw)


def check_ranges(ranges, where: str) -> dict:
    """Validate ``{name: [low, high]}`` (per-link fields may give one pair per link)."""
    if ranges is None:
        return {}
    if not isinstance(ranges, dict):
        raise TypeError(f"{where} must be a dict of parameter name -> [low, high]")
    out = {}
    for name, rng in ranges.items():
        _check_name(name, where)
        arr = np.asarray(rng, dtype=float) if not isinstance(rng, str) else np.zeros(0)
        if (
            arr.ndim == 0
            or arr.shape[-1] != 2
            or arr.ndim > 2
            or (arr.ndim == 2 and name in ARM_FIELDS)
        ):
            raise ParameterError(
                f"{where}: {name} must be a range [low, high]"
                + (" or one [low, high] per link" if name in LINK_FIELDS else "")
                + f", got {rng!r}"
            )
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"{where}: {name} range must be finite, got {rng!r}")
        if np.any(arr[..., 0] > arr[..., 1]):
            raise ParameterError(
                f"{where}: {name} range has low > high ({rng!r}); give [low, high] with low <= high"
            )
        out[name] = arr
    return out


def draw_params(rng: np.random.Generator, ranges: dict, n: int) -> dict:
    """Uniform draws, in the order given: one per arm field, one per link for link fields."""
    out = {}
    for name, arr in ranges.items():
        if name in ARM_FIELDS:
            out[name] = float(rng.uniform(arr[0], arr[1]))
        else:
            lows = np.broadcast_to(arr[..., 0], (n,))
            highs = np.broadcast_to(arr[..., 1], (n,))
            if arr.ndim == 2 and arr.shape[0] != n:
                raise ParameterError(
                    f"randomize: {name} needs one [low, high] per link ({n}), got {arr.shape[0]}"
                )
            out[name] = [float(rng.uniform(lo, hi)) for lo, hi in zip(lows, highs, strict=True)]
    return out


class _ArmCache:
    """FlexibleArm objects by parameters (a randomised reset builds a new one)."""

    def __init__(self, size: int = 64) -> None:
        self.size = size
        self._d: OrderedDict = OrderedDict()

    def get(self, params: ArmParams) -> FlexibleArm:
        arm = self._d.get(params)
        if arm is None:
            arm = FlexibleArm(params)
            self._d[params] = arm
            if len(self._d) > self.size:
                self._d.popitem(last=False)
        else:
            self._d.move_to_end(params)
        return arm


ARM_CACHE = _ArmCache()


# ------------------------------------------------------------------ the task
class Task:
    """Validated settings of a flexible-arm environment; draws episodes.

    See :class:`flexarm.gym.FlexibleArmEnv` for the meaning of every argument.
    """

    def __init__(
        self,
        task: str = "regulation",
        arm: ArmParams | str = "paper",
        n_modes: int | None = None,
        damping_ratio: float | None = None,
        sample_period: float | None = None,
        dt: float | None = None,
        t_final: float | None = None,
        torque_limit=5.0,
        disturbance=None,
        reference=None,
        target=None,
        target_range: float = 1.0,
        initial_noise: float = 0.0,
        reward_weights=None,
        randomize=None,
        max_state: float = 1e6,
        error_limit: float | None = None,
        params: dict | None = None,
        *,
        control_period: float | None = None,
        episode_length: float | None = None,
    ) -> None:
        sample_period = v.renamed(
            _OWNER, "sample_period", sample_period, "control_period", control_period, 0.01, 4
        )
        t_final = v.renamed(_OWNER, "t_final", t_final, "episode_length", episode_length, 5.0, 4)
        self.task = v.choice(_OWNER, "task", task, TASKS)
        if isinstance(arm, str):
            if arm not in PRESETS:
                raise ParameterError(
                    f"{_OWNER}: unknown arm preset {arm!r}; valid: {', '.join(PRESETS)} "
                    "(or pass an ArmParams)"
                )
            base = PRESETS[arm](
                n_modes=2 if n_modes is None else v.integer(_OWNER, "n_modes", n_modes, 0),
                damping_ratio=0.02 if damping_ratio is None else damping_ratio,
            )
        elif isinstance(arm, ArmParams):
            base = arm
            if n_modes is not None:
                base = base.with_modes(v.integer(_OWNER, "n_modes", n_modes, 0))
            if damping_ratio is not None:
                base = base.with_damping_ratio(damping_ratio)
        else:
            raise TypeError(
                f"{_OWNER}: arm must be an ArmParams or a preset name ({', '.join(PRESETS)}), "
                f"got {type(arm).__name__}"
            )
        if params:
            base = apply_params(base, params, f"{_OWNER}(params=...)")
        self.base_params = base
        self.n = base.n_links
        self.N = self.n + sum(base.n_modes)
        self.sample_period = v.positive(_OWNER, "sample_period", sample_period, "s")
        self.h, self.nsub = _steps(self.sample_period, dt)
        T = v.positive(_OWNER, "t_final", t_final, "s")
        K = round(T / self.sample_period)
        if K < 1 or abs(T / self.sample_period - K) > 1e-9 * max(1.0, K):
            raise ParameterError(
                f"{_OWNER}: t_final must be a positive integer multiple of "
                f"sample_period (s), got t_final={T}, sample_period={self.sample_period}"
            )
        self.t_final = T
        self.n_steps = int(K)
        tl = np.atleast_1d(np.asarray(torque_limit, dtype=float))
        if tl.size == 1:
            tl = np.full(self.n, float(tl[0]))
        if tl.shape != (self.n,) or not np.all(np.isfinite(tl)) or np.any(tl <= 0):
            raise ParameterError(
                f"{_OWNER}: torque_limit must be positive and finite (N·m), a number or one per "
                f"joint ({self.n}), got {torque_limit!r}"
            )
        self.torque_limit = tl
        if disturbance is None:
            disturbance = SinusoidalDisturbance.none()
        elif disturbance == "paper":
            disturbance = SinusoidalDisturbance.paper()
        elif isinstance(disturbance, dict):
            disturbance = SinusoidalDisturbance(**disturbance)
        elif not isinstance(disturbance, SinusoidalDisturbance):
            raise TypeError(
                f"{_OWNER}: disturbance must be a SinusoidalDisturbance, a dict of its fields "
                f"or 'paper', got {type(disturbance).__name__}"
            )
        self.disturbance = disturbance
        self.dd = disturbance.data(self.n)
        self.target_range = v.nonnegative(_OWNER, "target_range", target_range, "rad")
        self.initial_noise = v.nonnegative(_OWNER, "initial_noise", initial_noise, "rad")
        if self.task == "tracking":
            if target is not None:
                raise ParameterError(
                    f"{_OWNER}: target is for task='regulation'; the tracking task follows "
                    "reference"
                )
            if reference is None:
                reference = {"amplitude": 0.1, "frequency": 1.0}
            if isinstance(reference, dict):
                unknown = set(reference) - {"amplitude", "frequency"}
                if unknown:
                    raise ParameterError(
                        f"{_OWNER}: reference dict takes amplitude (rad) and frequency (Hz), "
                        f"got {sorted(unknown)}"
                    )
                amp = v.finite(
                    _OWNER, "reference.amplitude", reference.get("amplitude", 0.1), "rad"
                )
                f = v.nonnegative(
                    _OWNER, "reference.frequency", reference.get("frequency", 1.0), "Hz"
                )
                reference = SinusoidalReference.paper(self.n, amplitude=amp)
                reference = SinusoidalReference(reference.amplitude, (f,) * self.n)
            if isinstance(reference, TabulatedReference):
                Ts = self.sample_period
                if abs(reference.sample_period - Ts) > 1e-12 * Ts:
                    raise ParameterError(
                        f"{_OWNER}: a TabulatedReference must be sampled at the control period "
                        f"(s), got reference.sample_period={reference.sample_period}, sample_period={Ts}"
                    )
                if reference.n_samples < self.n_steps + 1:
                    raise ParameterError(
                        f"{_OWNER}: the TabulatedReference has {reference.n_samples} rows; the "
                        f"episode needs t_final / sample_period + 1 = {self.n_steps + 1}"
                    )
            elif not isinstance(reference, SinusoidalReference):
                raise TypeError(
                    f"{_OWNER}: reference must be a SinusoidalReference, a TabulatedReference "
                    f"or a dict (amplitude, frequency), got {type(reference).__name__}"
                )
            if reference.n != self.n:
                raise ParameterError(
                    f"{_OWNER}: reference has {reference.n} outputs, the arm has {self.n} links"
                )
            self.reference = reference
            self.target = None
        else:
            if reference is not None:
                raise ParameterError(
                    f"{_OWNER}: reference is for task='tracking'; the regulation task takes target"
                )
            self.reference = None
            self.target = None if target is None else self._target(target, "target")
        if reward_weights is None:
            reward_weights = RewardWeights()
        elif isinstance(reward_weights, dict):
            bad = set(reward_weights) - set(COMPONENTS)
            if bad:
                raise ParameterError(
                    f"{_OWNER}: unknown reward weight(s) {sorted(bad)}; valid: {', '.join(COMPONENTS)}"
                )
            reward_weights = RewardWeights(**reward_weights)
        elif not isinstance(reward_weights, RewardWeights):
            raise TypeError(f"{_OWNER}: reward_weights must be a RewardWeights or a dict")
        self.reward_weights = reward_weights
        self.w = reward_weights.array()
        self.randomize = check_ranges(randomize, f"{_OWNER}(randomize=...)")
        self.max_state = v.positive(_OWNER, "max_state", max_state, "SI units of x")
        self.error_limit = (
            0.0 if error_limit is None else v.positive(_OWNER, "error_limit", error_limit, "rad")
        )
        # the base arm must build (validates the structure once)
        ARM_CACHE.get(self.base_params)
        self.n_obs = 8 * self.n + 2 * (self.N - self.n)
        self.obs_high = self._obs_high()

    @property
    def control_period(self) -> float:
        """Deprecated name of :attr:`sample_period` (s)."""
        v.deprecated_alias("Task", "control_period", "sample_period")
        return self.sample_period

    @property
    def episode_length(self) -> float:
        """Deprecated name of :attr:`t_final` (s)."""
        v.deprecated_alias("Task", "episode_length", "t_final")
        return self.t_final

    def _target(self, target, name) -> np.ndarray:
        t = np.atleast_1d(np.asarray(target, dtype=float))
        if t.size == 1:
            t = np.full(self.n, float(t[0]))
        return v.vector(_OWNER, name, t, self.n, "rad")

    def _obs_high(self) -> np.ndarray:
        n, nd = self.n, self.N - self.n
        c = gk.OBS_CLIP
        parts = [
            np.ones(2 * n),  # sin, cos
            np.full(n, c),  # joint rates
            np.full(nd, c),  # modal amplitudes
            np.full(nd, c),  # modal rates
            np.full(n, c),  # error
            np.full(n, c),  # error rate
            np.full(n, c),  # reference
            np.full(n, c),  # reference rate
            np.ones(n),  # previous action
        ]
        return np.concatenate(parts).astype(np.float32)

    # ------------------------------------------------------------ episodes
    def new_episode(self, rng: np.random.Generator, options: dict | None) -> Episode:
        """Draw an episode: parameters, reference or target, initial state (in this order)."""
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise TypeError("reset: options must be a dict")
        bad = [k for k in options if k not in OPTION_KEYS and k != "reset_mask"]
        if bad:
            raise ParameterError(f"reset: unknown option(s) {bad}; valid: {', '.join(OPTION_KEYS)}")
        ranges = dict(self.randomize)
        if options.get("randomize"):
            ranges.update(check_ranges(options["randomize"], "options['randomize']"))
        values = draw_params(rng, ranges, self.n)
        exact = options.get("params") or {}
        if exact:
            if not isinstance(exact, dict):
                raise TypeError("options['params'] must be a dict of parameter name -> value")
            values.update(exact)
        params = apply_params(self.base_params, values) if values else self.base_params
        arm = ARM_CACHE.get(params)
        if self.task == "tracking":
            if options.get("target") is not None:
                raise ParameterError("reset: option 'target' is for task='regulation'")
            reference = self.reference
        else:
            if options.get("target") is not None:
                target = self._target(options["target"], "options['target']")
            elif self.target is not None:
                target = self.target
            else:
                target = rng.uniform(-self.target_range, self.target_range, self.n)
            reference = SinusoidalReference(
                amplitude=(0.0,) * self.n, frequency=(0.0,) * self.n, offset=tuple(target)
            )
        rd = reference.data()
        if options.get("initial_state") is not None:
            x0 = v.vector(
                "reset",
                "options['initial_state']",
                options["initial_state"],
                2 * self.N,
                "rad, m, rad/s, m/s",
            ).copy()
        else:
            x0 = np.zeros(2 * self.N)
            if self.task == "tracking":
                x0[: self.n] = gk.ref_eval(rd, 0, 0.0)[0]  # θ(0) = y_r(0), as flexarm.simulate
            if self.initial_noise > 0:
                x0[: self.n] += rng.uniform(-self.initial_noise, self.initial_noise, self.n)
        return Episode(params, arm, self.dd, rd, x0, reference)
