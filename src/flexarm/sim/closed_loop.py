"""`ClosedLoop`: the sampled-data closed loop as an object that can be stepped and run.

The controller is updated at t_k = k·Ts (Ts = ``controller.sample_period``) and its torque
held (zero-order hold); the plant is integrated by fixed-step RK4 with a step ``dt`` that
divides Ts exactly (or, for verification, by ``scipy.integrate.solve_ivp`` restarted at
every sample).  Controllers with a registered compiled law (every built-in one) run with
the plant in one compiled loop (:func:`flexarm.sim._loop.run_samples`); any other
controller is called back from Python at each sample.  ``step`` and ``run`` are the same
compiled call, so K steps and a run of K samples give bitwise-identical trajectories.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import warnings
from typing import Any, NamedTuple

import numba
import numpy as np

from .. import __version__
from .. import _validation as v
from ..control import SinusoidalReference, TabulatedReference
from ..control._registry import is_registered
from ..control.reference import table_data
from ..errors import (
    ControllerError,
    ParameterError,
    SimulationError,
    SingularInputGainError,
    SlowPathWarning,
)
from ..model import FlexibleArm
from ..model import _kernels as kn
from ..status import Reason, Status
from . import _loop
from .disturbance import SinusoidalDisturbance, dist_eval
from .effects import PlantEffects, actuate, no_effects_data, sense
from .result import SimulationResult

INTEGRATORS = ("rk4", "solve_ivp")
_WARNED: set[str] = set()


class Checkpoint(NamedTuple):
    """Everything a closed loop needs to go on from sample ``k`` (see ClosedLoop.checkpoint).

    ``owner`` records the loop it was taken on, as ``(key, value)`` pairs: the arm's
    parameters and a SHA-256 of its compiled data, the law's data type and state layout,
    Ts and the RK4 step; ``digest`` is a SHA-256 of the owner, ``k``, ``x`` and the
    controller state.  :meth:`ClosedLoop.restore` refuses a checkpoint whose owner is not
    the loop restored into, or whose contents no longer match the digest.  A checkpoint
    made by hand, ``Checkpoint(k, x, controller)`` (no owner, no digest), is restored
    after its sizes are checked.
    """

    k: int
    x: np.ndarray
    controller: Any
    owner: tuple = ()
    digest: str = ""
    effects: Any = None  # the plant effects' state (delay lines, rate limiter), or None


class LoopState(NamedTuple):
    """State of a closed loop at its current sample: plant ``q``, ``qdot`` and the
    controller's own state (copies)."""

    q: np.ndarray
    qdot: np.ndarray
    controller: Any


def _warn_once(reason: str) -> None:
    if reason not in _WARNED:
        _WARNED.add(reason)
        warnings.warn(
            f"flexarm: the controller runs from Python, not in the compiled loop: {reason}",
            SlowPathWarning,
            stacklevel=4,
        )


def _memory_limit() -> int:
    """Bytes a process may hold: the machine's physical memory, or the address-space limit
    (RLIMIT_AS) or the control group's memory limit when lower."""
    try:
        limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        limit = 1 << 62
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as f:
                text = f.read().strip()
        except OSError:
            continue
        if text.isdigit() and 0 < int(text) < limit:
            limit = int(text)
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY and 0 < soft < limit:
            limit = soft
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    return int(limit)


def human_bytes(n: float) -> str:
    """``n`` bytes as a short text with a binary unit (``873 TiB``)."""
    if not math.isfinite(n):
        return "more than 1e+308 bytes"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024.0 or unit == "PiB":
            break
        n /= 1024.0
    return f"{n:.3g} {unit}"


def count(n: int) -> str:
    """An integer count, in full up to 10¹², else in e-notation."""
    return str(n) if abs(n) < 10**12 else f"{float(n):.3g}"


def check_memory(who: str, what: str, need: float, limit: int | None = None) -> None:
    """Refuse, before allocating, ``need`` bytes that cannot fit in this process's memory."""
    limit = _memory_limit() if limit is None else limit
    if need > limit:
        raise ParameterError(
            f"{who}: {what} would need {human_bytes(need)} of memory, more than this "
            f"machine's {human_bytes(limit)} (memory must fit: run shorter or fewer loops, "
            "or in pieces)"
        )


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(str((p.dtype.str, p.shape)).encode())
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()


def _arm_digest(arm: FlexibleArm) -> str:
    """SHA-256 of an arm's compiled data (every array and number the loop reads)."""
    return _digest(*_data_fields(arm.data))


def _data_fields(data):
    return tuple(np.asarray(f) if not isinstance(f, bool) else f for f in data)


def _law_arm_data(arm, controller):
    """The arm data a compiled law evaluates its model terms on: its own design arm's
    (``controller.arm``) when that has the plant's layout (links, modes, the same compiled
    type and array shapes), else the plant's.  A law designed on a nominal arm and run on
    a perturbed plant so computes M11(q) from its model, not from the plant it cannot
    know (docs/architecture.md, "The law's model and the plant")."""
    own = getattr(controller, "arm", None)
    if own is None or own is arm or not hasattr(own, "data"):
        return arm.data
    a, b = own.data, arm.data
    if type(a) is not type(b) or (own.n, own.N) != (arm.n, arm.N):
        return arm.data
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray) != isinstance(y, np.ndarray):
            return arm.data
        if isinstance(x, np.ndarray) and (x.shape != y.shape or x.dtype != y.dtype):
            return arm.data
    if numba.typeof(a) != numba.typeof(b):
        return arm.data
    return a


def _arm_items(arm: FlexibleArm) -> tuple:
    """The arm's parameters as (name, value) pairs: links[i].field, payload_mass, ..."""
    p = arm.params
    items = [("inertia", arm.inertia)]
    for i, link in enumerate(p.links):
        for f in dataclasses.fields(link):
            if f.compare:
                items.append((f"links[{i}].{f.name}", getattr(link, f.name)))
    for f in dataclasses.fields(p):
        if f.name != "links" and f.compare:
            items.append((f.name, getattr(p, f.name)))
    return tuple(items)


def _law_fields(arm: FlexibleArm, cd) -> dict[str, tuple]:
    """Expected shapes of a law data's arrays on ``arm`` (None: any size).  Every law's
    ``k_delta`` and ``k_delta_dot`` (the loop reads them itself); the other fields only
    for flexarm's own laws, whose names have one meaning."""
    n, N = arm.n, arm.N
    m = N - n
    shapes: dict[str, tuple] = {"k_delta": (n, m), "k_delta_dot": (n, m)}
    if type(cd).__module__.startswith("flexarm."):
        shapes.update(
            C=(n, m),
            k1=(n, n),
            k2=(n, n),
            kd2=(n, n),
            dob_phi=(n, n),
            kp=(n, n),
            kd=(n, n),
            centers=(None, 2 * n),
            nn_scale=(2 * n,),
            u_cmd=(n,),
            K=(n, 2 * N),
            T=(2 * N, 2 * N),
            q0=(N,),
            u0=(n,),
        )
    return shapes


def _check_law_sizes(arm: FlexibleArm, controller) -> None:
    """A compiled law's sizes must be the plant's: the compiled loop trusts them (a law
    built for another arm shape would read or write out of bounds)."""
    name = _name(controller)
    cd = controller.data
    own = getattr(controller, "arm", None)
    if isinstance(own, FlexibleArm) and (own.n, tuple(own.n_modes)) != (
        arm.n,
        tuple(arm.n_modes),
    ):
        raise ParameterError(
            f"ClosedLoop: controller {name!r} was built for an arm of {own.n} links with "
            f"modes {tuple(own.n_modes)} per link (N = {own.N}), the plant has {arm.n} links "
            f"with modes {tuple(arm.n_modes)} (N = {arm.N}); build the controller on an arm "
            "of the plant's shape (its parameters may differ)"
        )
    for field, want in (("n", arm.n), ("N", arm.N)):
        if hasattr(cd, field) and int(getattr(cd, field)) != want:
            raise ParameterError(
                f"ClosedLoop: controller {name!r} has {type(cd).__name__}.{field} = "
                f"{getattr(cd, field)}, the plant has {field} = {want}"
            )
    for field, want in _law_fields(arm, cd).items():
        if not hasattr(cd, field):
            continue
        got = np.shape(getattr(cd, field))
        if len(got) != len(want) or any(
            w is not None and g != w for g, w in zip(got, want, strict=False)
        ):
            shown = tuple("P" if w is None else w for w in want)
            raise ParameterError(
                f"ClosedLoop: controller {name!r} has {type(cd).__name__}.{field} of shape "
                f"{got}, the plant ({arm.n} links, N = {arm.N}) needs {shown}"
            )
    Ts_law = float(getattr(cd, "Ts", controller.sample_period))
    if not math.isclose(Ts_law, float(controller.sample_period), rel_tol=1e-12):
        raise ParameterError(
            f"ClosedLoop: controller {name!r} has {type(cd).__name__}.Ts = {Ts_law} s, its "
            f"sample_period is {controller.sample_period} s; they must be equal"
        )
    law = getattr(controller, "law", None)
    from ..control import _law as bs

    if isinstance(cd, bs.BacksteppingData) and law is not None:
        want = bs.spec(cd, law.name)
        for what in ("n_state", "n_diag", "n_truth"):
            if getattr(law, what) != getattr(want, what):
                raise ParameterError(
                    f"ClosedLoop: controller {name!r} declares {what} = {getattr(law, what)} "
                    f"in its LawSpec, its BacksteppingData needs {getattr(want, what)}"
                )


def _steps(Ts: float, dt: float | None) -> tuple[float, int]:
    if dt is None:
        nsub = max(1, math.ceil(Ts / 1e-3 - 1e-9))
        return Ts / nsub, nsub
    dt = v.positive("simulate", "dt", dt, "s")
    if dt > Ts * (1 + 1e-12):
        raise ParameterError(f"simulate: dt must satisfy 0 < dt <= Ts (s), got dt={dt}, Ts={Ts}")
    ratio = Ts / dt
    nsub = round(ratio)
    if abs(ratio - nsub) > 1e-9 * ratio:
        raise ParameterError(
            f"simulate: Ts must be an integer multiple of dt (Ts/dt = {ratio:.10g}; "
            f"Ts={Ts!r} s, dt={dt!r} s)"
        )
    return Ts / nsub, nsub


def _name(controller) -> str:
    return getattr(controller, "name", "") or type(controller).__name__


def _ref_sample(reference, t: float, n: int):
    """(y_r, ẏ_r, ÿ_r) at t, checked: three arrays of shape (n,) (finiteness is the loop's)."""
    ref = reference(t)
    if not isinstance(ref, tuple | list) or len(ref) != 3:
        got = f"{len(ref)} items" if isinstance(ref, tuple | list) else type(ref).__name__
        raise ParameterError(
            f"reference must return (y_r, ẏ_r, ÿ_r) (rad, rad/s, rad/s²), got {got} at t={t:g} s"
        )
    out = []
    for name, r in zip(("y_r", "ẏ_r", "ÿ_r"), ref, strict=True):
        try:
            a = np.asarray(r, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"reference returned {name} = {r!r}, not numbers (rad) at t={t:g} s"
            ) from None
        if a.shape != (n,):
            raise ParameterError(
                f"reference returned {name} of shape {a.shape}, expected ({n},) at t={t:g} s"
            )
        out.append(a)
    return tuple(out)


def default_initial_state(arm: FlexibleArm, reference) -> np.ndarray:
    """θ(0) = y_r(0), δ(0) = 0, q̇(0) = 0 (docs/model.md, "Initial state"; the paper is silent)."""
    yr0 = _ref_sample(reference, 0.0, arm.n)[0]
    if not np.all(np.isfinite(yr0)):
        raise ParameterError(f"reference: y_r(0) must be finite (rad), got {yr0}")
    x0 = np.zeros(2 * arm.N)
    x0[: arm.n] = yr0
    return x0


def _check_step(arm: FlexibleArm, x0: np.ndarray, h: float) -> None:
    """Warn when the RK4 step cannot follow the fastest mode (ω h > 2; limit ≈ 2.8)."""
    if arm.N == arm.n:
        return
    try:
        f = arm.natural_frequencies(x0[: arm.n], joints="free")
    except Exception:  # pragma: no cover - linear algebra on exotic input
        return
    wmax = 2 * np.pi * float(f.max())
    if wmax * h > 2.0:
        warnings.warn(
            f"simulate: dt={h:g} s is too coarse for the fastest mode ({wmax / (2 * np.pi):.1f} Hz, "
            f"ω·dt = {wmax * h:.2f} > 2); RK4 will be inaccurate or unstable",
            UserWarning,
            stacklevel=4,
        )


def _tolerance(name: str, value, lo_open: bool, hi: float) -> float:
    x = v.real("simulate", name, value, "dimensionless" if name == "rtol" else "SI units of x")
    ok = math.isfinite(x) and (x > 0 if lo_open else x >= 0) and x <= hi
    if not ok:
        rng = f"0 < {name} <= {hi:g}" if lo_open else f"0 <= {name} <= {hi:g}"
        raise ParameterError(f"simulate: {name} must be finite with {rng}, got {name}={x!r}")
    return x


class ClosedLoop:
    """The sampled-data closed loop of ``arm`` under ``controller``.

    Parameters
    ----------
    arm : FlexibleArm
    controller : a built-in controller or any :class:`~flexarm.control.Controller`
        Must have ``sample_period`` Ts (s).
    reference : SinusoidalReference, TabulatedReference or callable t -> (y_r, ẏ_r, ÿ_r);
        default the paper's ``−cos 2πt`` on every output.  A callable is tabulated at the
        sample instants (it must be a pure function of t), so built-in controllers stay
        on the compiled path.
    disturbance : SinusoidalDisturbance, optional; f_d(t) on the joints (eq. 1).
    effects : PlantEffects, optional; actuator, sensor and friction effects and external
        disturbance torques (:mod:`flexarm.sim.effects`); default none (the results are then bitwise those
        without the argument).
    dt : float, optional; RK4 step (s), must divide Ts; default the largest <= 1 ms.
    x0 : array (2N,), optional; [q, q̇] at t = 0; default θ = y_r(0), δ = 0, rates 0.
    max_state : float; |x_i| above this stops the run as diverged.
    integrator, rtol, atol, compiled, metadata, progress : see :func:`flexarm.simulate`.

    Use :meth:`run` for a whole run, or :meth:`reset` and :meth:`step` to advance it
    sample by sample (:attr:`time`, :attr:`state`, :attr:`status`; :meth:`result` gives
    what has been run so far).
    """

    def __init__(
        self,
        arm: FlexibleArm,
        controller,
        reference=None,
        *,
        disturbance: SinusoidalDisturbance | None = None,
        effects: PlantEffects | None = None,
        dt: float | None = None,
        x0=None,
        max_state: float = 1e6,
        integrator: str = "rk4",
        rtol: float = 1e-9,
        atol: float = 1e-12,
        compiled: bool = True,
        metadata: dict | None = None,
        progress: bool = False,
    ) -> None:
        if not isinstance(arm, FlexibleArm):
            raise TypeError(f"ClosedLoop: arm must be a FlexibleArm, got {type(arm).__name__}")
        if not hasattr(controller, "sample_period") or not hasattr(controller, "update"):
            raise TypeError(
                "ClosedLoop: controller needs sample_period, init_state and update "
                "(see flexarm.control.Controller)"
            )
        self.arm = arm
        self.controller = controller
        self.sample_period = Ts = v.positive(
            "simulate", "controller.sample_period", controller.sample_period, "s"
        )
        self.h, self.nsub = _steps(Ts, dt)
        self.integrator = v.choice("simulate", "integrator", integrator, INTEGRATORS)
        self.rtol = _tolerance("rtol", rtol, True, 0.1)
        self.atol = _tolerance("atol", atol, False, 1.0)
        self.max_state = v.positive("simulate", "max_state", max_state, "SI units of x")
        if not isinstance(compiled, bool):
            raise TypeError(f"simulate.compiled must be True or False, got {compiled!r}")
        self.progress = bool(progress)
        n, N = arm.n, arm.N
        if reference is None:
            reference = SinusoidalReference.paper(n)
        if isinstance(reference, str) or not (
            callable(reference) or isinstance(reference, SinusoidalReference)
        ):
            raise TypeError(
                "simulate: reference must be a SinusoidalReference, a TabulatedReference or a "
                f"callable t -> (y_r, ẏ_r, ÿ_r), got {type(reference).__name__} {reference!r}"
            )
        if isinstance(reference, SinusoidalReference | TabulatedReference) and reference.n != n:
            raise ParameterError(
                f"simulate: reference has {reference.n} outputs, the arm has {n} links"
            )
        if isinstance(reference, TabulatedReference) and not math.isclose(
            reference.sample_period, Ts, rel_tol=1e-12
        ):
            raise ParameterError(
                f"simulate: the tabulated reference's sample_period ({reference.sample_period} s) "
                f"must equal the controller's Ts ({Ts} s)"
            )
        self.reference = reference
        # compiled form of a sinusoidal or tabulated reference, built once (not per step)
        self._rd_fixed = (
            reference.data()
            if isinstance(reference, SinusoidalReference | TabulatedReference)
            else None
        )
        self.disturbance = disturbance or SinusoidalDisturbance.none()
        if not isinstance(self.disturbance, SinusoidalDisturbance):
            raise TypeError(
                "simulate: disturbance must be a SinusoidalDisturbance, got "
                f"{type(self.disturbance).__name__}"
            )
        self._dd = self.disturbance.data(n)
        data = getattr(controller, "data", None)
        law = getattr(controller, "law", None)
        can_compile = data is not None and law is not None and is_registered(data)
        self._has_law = can_compile  # a compiled law's state, on either path
        if can_compile:
            _check_law_sizes(arm, controller)
        self.compiled = can_compile and compiled and self.integrator == "rk4"
        # the arm a compiled law evaluates its model terms on (M11(q), h, ...): its own
        # design arm, as its Python update does, unless that arm has another layout than
        # the plant's (then the plant's: the law's coordinates are the plant's)
        self._law_ad = _law_arm_data(arm, controller) if can_compile else arm.data
        if can_compile and compiled and not self.compiled:
            _warn_once(f"integrator={self.integrator!r} (only 'rk4' is compiled)")
        elif data is not None and law is not None and compiled and not can_compile:
            _warn_once(f"the law data {type(data).__name__} is not registered")
        self._law = law if self.compiled else None
        self._init_effects(effects, data)
        if x0 is None:
            x0 = default_initial_state(arm, reference)
        else:
            x0 = v.vector("simulate", "x0", x0, 2 * N, "rad, m, rad/s, m/s")
            big = np.abs(x0[:n]).max()
            if big > 2 * np.pi:
                warnings.warn(
                    f"simulate: angles are in radians; got {big:g} (did you pass degrees? "
                    f"{big:g} deg = {np.deg2rad(big):.4g} rad)",
                    UserWarning,
                    stacklevel=3,
                )
        _check_step(arm, x0, self.h)
        self._x0 = x0
        names = arm.coordinate_names
        self.state_names = tuple(names) + tuple(f"{c}_dot" for c in names)
        alpha = getattr(controller, "alpha", None)
        self._C = arm.output_matrix(alpha) if alpha is not None else np.zeros((n, N - n))
        self._meta = {
            "flexarm_version": __version__,
            "controller": repr(controller),
            "controller_name": _name(controller),
            "sample_period": Ts,
            "dt": self.h,
            "integrator": self.integrator
            if self.integrator != "solve_ivp"
            else f"solve_ivp(DOP853, rtol={self.rtol}, atol={self.atol})",
            "inertia": arm.inertia,
            "n_links": n,
            "n_modes": list(arm.n_modes),
            "tip_shape_values": [md.tip_value.tolist() for md in arm.modes],
            "alpha": None if alpha is None else [float(a) for a in alpha],
            "disturbance": repr(self.disturbance),
            "reference": repr(reference),
            **(metadata or {}),
        }
        if self._fx is not None:
            self._meta["effects"] = repr(self.effects)
        self._tab = None  # a callable reference tabulated at the samples (compiled path)
        self._tab_rows = 0
        self._owner = self._owner_items()
        self.reset()
        if self._has_law and np.shape(self._s) != (law.n_state,):
            raise ParameterError(
                f"ClosedLoop: controller {_name(controller)!r} declares a state of "
                f"{law.n_state} numbers in its LawSpec, its law's init gives shape "
                f"{np.shape(self._s)}"
            )

    def _init_effects(self, effects, data) -> None:
        """Check ``effects`` against the arm and Ts; ``_fx`` None when every effect is off."""
        if effects is not None and not isinstance(effects, PlantEffects):
            raise TypeError(
                f"simulate: effects must be a PlantEffects or None, got {type(effects).__name__}"
            )
        self.effects = effects
        n, N = self.arm.n, self.arm.N
        fx = effects.resolve(n, N, self.sample_period) if effects is not None else None
        self._fx = None if fx is None or fx.is_off else fx
        if self._fx is not None and self._fx.act_on and getattr(data, "uin_continuous", False):
            raise ParameterError(
                "simulate: actuator effects need u_in='sampled' (the continuous u_in is added "
                "inside the RK4 stages, past the actuator), got u_in='continuous'"
            )
        if self._fx is not None and self._fx.fric_on and self.integrator != "rk4":
            raise ParameterError(
                f"simulate: joint friction (PlantEffects.friction) needs integrator='rk4' (its "
                f"stick band is made for the fixed step), got integrator={self.integrator!r}"
            )
        self._ed_off = no_effects_data(n)

    def _effects_data(self, rows: int):
        """The effects' record for rows 0 .. rows − 1 (the "off" record without effects)."""
        return self._ed_off if self._fx is None else self._fx.data(rows)

    def _effects_state0(self, x0: np.ndarray) -> np.ndarray:
        return np.zeros(0) if self._fx is None else self._fx.initial_state(x0)

    # ------------------------------------------------------------------ state
    @property
    def k(self) -> int:
        """Samples applied so far."""
        return self._k

    @property
    def time(self) -> float:
        """t_k = k·Ts (s) of the current sample."""
        return self._k * self.sample_period

    @property
    def Ts(self) -> float:
        """Deprecated name of :attr:`sample_period` (s)."""
        v.deprecated_alias("ClosedLoop", "Ts", "sample_period")
        return self.sample_period

    @property
    def state(self) -> LoopState:
        N = self.arm.N
        s = self._s
        s = s.copy() if isinstance(s, np.ndarray) else s
        return LoopState(self._x[:N].copy(), self._x[N:].copy(), s)

    @property
    def status(self) -> Status:
        """:attr:`Status.OK <flexarm.Status.OK>` or ``Status.DIVERGED`` (a str)."""
        return self._status.status

    @property
    def message(self) -> str:
        return self._message

    def reset(self, x0=None) -> ClosedLoop:
        """Back to t = 0, at ``x0`` (default: the initial state given at construction)."""
        if x0 is not None:
            x0 = v.vector("ClosedLoop.reset", "x0", x0, 2 * self.arm.N, "rad, m, rad/s, m/s")
            self._x0 = x0
        self._x = self._x0.copy()
        self._es = self._effects_state0(self._x0)
        self._k = 0
        self._status = Reason.OK
        self._comp = -1
        self._t_fail = math.nan
        self._x_fail = self._x.copy()
        self._k_last = -1
        self._message = "ok"
        self._comp_name = None
        self._cap = 0
        self._bufs = None
        self._pydiag: dict[str, list] = {}
        N = self.arm.N
        if self.compiled:
            self._s = _loop.kernels_for(self.controller.data).init_law(
                self.controller.data, self._x, N
            )
        else:
            ref0 = _ref_sample(self.reference, 0.0, self.arm.n)
            self._s = self.controller.init_state(0.0, self._x[:N].copy(), self._x[N:].copy(), ref0)
        return self

    def _owner_items(self) -> tuple:
        """What a checkpoint of this loop belongs to (see :class:`Checkpoint`)."""
        ctrl = self.controller
        law = getattr(ctrl, "law", None)
        if self._has_law:
            kind = f"{type(ctrl.data).__module__}.{type(ctrl.data).__qualname__}"
            layout = tuple((str(a), int(b)) for a, b in law.state_layout)
        else:
            kind = f"Python controller {type(ctrl).__module__}.{type(ctrl).__qualname__}"
            layout = None
        return (
            ("law", kind),
            ("state_layout", layout),
            ("Ts", float(self.sample_period)),
            ("dt", float(self.h)),
            ("nsub", int(self.nsub)),
            ("arm_shape", (self.arm.n, tuple(self.arm.n_modes))),
            *_arm_items(self.arm),
            ("arm_data_sha256", _arm_digest(self.arm)),
            ("law_arm_data_sha256", _digest(*_data_fields(self._law_ad))),
            ("effects", None if self._fx is None else repr(self.effects)),
        )

    def checkpoint(self) -> Checkpoint:
        """The complete state at the current sample: k, the plant state and the controller's
        state (RBF weights, composite-learning memory, observer state, ...), with the loop
        it belongs to and a digest (see :class:`Checkpoint`)."""
        if self._status != Reason.OK:
            raise SimulationError(f"ClosedLoop.checkpoint: the loop has diverged ({self._message})")
        s = self._s.copy() if isinstance(self._s, np.ndarray) else self._s
        x = self._x.copy()
        es = None if self._fx is None else self._es.copy()
        return Checkpoint(self._k, x, s, self._owner, _digest(self._owner, self._k, x, s, es), es)

    def restore(self, cp: Checkpoint) -> ClosedLoop:
        """Go on from a :meth:`checkpoint` (of this loop or of an identical one): stepping on
        gives bitwise what the uninterrupted loop gives.  Rows before ``cp.k`` are not kept.

        A checkpoint of another loop (another arm, law, state layout, Ts or RK4 step) or
        one edited after it was taken is refused with a :class:`ParameterError` naming
        the difference; so is a controller state of the wrong size or type.  The loop is
        unchanged when the checkpoint is refused."""
        who = "ClosedLoop.restore"
        if not isinstance(cp, Checkpoint):
            raise TypeError(f"{who}: expected a Checkpoint, got {type(cp).__name__}")
        k = v.integer(who, "checkpoint.k", cp.k, 0)
        x = v.vector(who, "checkpoint.x", cp.x, 2 * self.arm.N, "rad, m, rad/s, m/s")
        if cp.owner:
            self._check_owner(cp.owner)
        state = cp.controller
        if self._has_law:
            state = self._law_state(state)
        elif isinstance(state, np.ndarray):
            state = state.copy()
        es = None
        if self._fx is not None:
            es = getattr(cp, "effects", None)
            want = self._es.shape[0]
            if es is None or np.shape(es) != (want,):
                raise ParameterError(
                    f"{who}: the checkpoint's effects state must have {want} numbers (this "
                    f"loop's plant effects), got {None if es is None else np.shape(es)}"
                )
            es = np.asarray(es, dtype=float).copy()
        if cp.digest or cp.owner:
            if not isinstance(cp.digest, str) or cp.digest != _digest(cp.owner, k, x, state, es):
                raise ParameterError(
                    f"{who}: the checkpoint's contents (k, x, controller) do not match its "
                    "digest: it was changed after ClosedLoop.checkpoint took it; restore "
                    "a hand-made state as Checkpoint(k, x, controller) without owner and digest"
                )
        self.reset()
        self._k, self._x, self._s = k, x, state
        if self._fx is not None:
            self._es = es
        return self

    def _check_owner(self, owner) -> None:
        try:
            theirs = dict(owner)
        except (TypeError, ValueError):
            raise TypeError(
                f"ClosedLoop.restore: checkpoint.owner must be (key, value) pairs as "
                f"ClosedLoop.checkpoint records them, got {type(owner).__name__}"
            ) from None
        mine = dict(self._owner)
        for key, value in mine.items():
            if key not in theirs:
                raise ParameterError(
                    f"ClosedLoop.restore: the checkpoint does not record {key!r}; it was not "
                    "taken by ClosedLoop.checkpoint of this flexarm"
                )
            if theirs[key] != value:
                what = {
                    "law": "the law",
                    "state_layout": "the law's state layout",
                    "Ts": "Ts (s)",
                    "dt": "the RK4 step dt (s)",
                    "nsub": "the RK4 steps per sample",
                    "arm_shape": "the arm's shape (links, modes per link)",
                    "arm_data_sha256": "the arm's compiled data (SHA-256)",
                    "law_arm_data_sha256": "the arm data the law evaluates its model on (SHA-256)",
                }.get(key, f"the arm's {key}")
                raise ParameterError(
                    f"ClosedLoop.restore: the checkpoint belongs to another loop: {what} is "
                    f"{theirs[key]!r} in the checkpoint, {value!r} in this loop"
                )
        extra = sorted(set(theirs) - set(mine))
        if extra:
            raise ParameterError(
                f"ClosedLoop.restore: the checkpoint belongs to another loop: it records "
                f"{', '.join(map(repr, extra))}, which this loop does not have"
            )

    def _law_state(self, state) -> np.ndarray:
        """A compiled law's state from a checkpoint: a finite float vector of the size its
        LawSpec declares (the compiled law reads and writes exactly that many)."""
        law = self.controller.law
        layout = ", ".join(f"{a} {b}" for a, b in law.state_layout) or "no entries"
        want = f"{law.n_state} numbers ({layout})"
        where = (
            f"ClosedLoop.restore: checkpoint.controller must be the state of law "
            f"{law.name!r}: {want}"
        )
        if state is None or isinstance(state, str | bytes | bool | dict):
            raise TypeError(f"{where}, got {type(state).__name__} {state!r}"[:300])
        try:
            arr = v.float_array("ClosedLoop.restore", "checkpoint.controller", state, "")
        except TypeError as exc:
            raise TypeError(f"{where}; {exc}") from None
        if arr.shape != (law.n_state,):
            raise ParameterError(f"{where}, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise ParameterError(f"{where}, all finite; entry {bad} is {arr[bad]}")
        return np.ascontiguousarray(arr)

    # -------------------------------------------------------------- buffers
    def _widths(self) -> dict[str, int]:
        """Columns of each log buffer."""
        n, N = self.arm.n, self.arm.N
        law = self._law
        return {
            "X": 2 * N,
            "U": n,
            "TAU": n,
            "YR": n,
            "YRD": n,
            "FD": n,
            "TRUE": law.n_truth if law else 0,
            "DIAG": law.n_diag if law else 0,
        }

    def _row_bytes(self) -> int:
        """Bytes of one row of the loop's log (and of the tabulated callable reference)."""
        cols = sum(self._widths().values())
        if not isinstance(self.reference, SinusoidalReference | TabulatedReference):
            cols += 3 * self.arm.n
        return 8 * cols

    def check_rows(self, rows: int, who: str, what: str, copies: int = 1) -> None:
        """Refuse, before any allocation, a log of ``rows`` rows that cannot fit in memory
        (``copies``: the log and the result copied from it)."""
        rb = self._row_bytes()
        check_memory(
            who,
            f"{what}: {count(rows)} rows of the loop's log, {rb} bytes each"
            + (f", {copies} times (the log and its result)" if copies > 1 else ""),
            float(rows) * rb * copies,
        )

    def _ensure(self, rows: int) -> None:
        if rows <= self._cap:
            return
        # grow by doubling (amortised stepping), but never to more than memory holds
        fit = _memory_limit() // (2 * self._row_bytes())
        cap = max(rows, min(2 * self._cap, fit), 64)
        new = {k: np.zeros((cap, w)) for k, w in self._widths().items()}
        if self._bufs is not None:
            for k, a in self._bufs.items():
                new[k][: a.shape[0]] = a
        self._bufs = new
        self._cap = cap

    def _rd(self, rows: int):
        ref = self.reference
        if isinstance(ref, SinusoidalReference | TabulatedReference):
            if isinstance(ref, TabulatedReference) and rows > ref.n_samples:
                raise ParameterError(
                    f"simulate: the tabulated reference has {ref.n_samples} rows; this run needs "
                    f"{rows} (t up to {(rows - 1) * self.sample_period:g} s)"
                )
            return self._rd_fixed
        n = self.arm.n
        if self._tab is None or rows > self._tab.shape[0]:
            cap = max(rows, 2 * (0 if self._tab is None else self._tab.shape[0]))
            tab = np.zeros((cap, 3, n))
            if self._tab is not None:
                tab[: self._tab_rows] = self._tab[: self._tab_rows]
            self._tab = tab
        for k in range(self._tab_rows, rows):
            y, yd, ydd = _ref_sample(ref, k * self.sample_period, n)
            self._tab[k, 0], self._tab[k, 1], self._tab[k, 2] = y, yd, ydd
        self._tab_rows = max(self._tab_rows, rows)
        return table_data(self._tab)

    # ------------------------------------------------------------- stepping
    def step(self, n_samples: int = 1, *, u=None) -> str:
        """Advance ``n_samples`` whole controller samples (ZOH, the same RK4 sub-steps as
        :meth:`run`).  ``u`` (N m) sets the held torque of an
        :class:`~flexarm.control.ExternalTorque` controller first.  Returns :attr:`status`;
        stepping a diverged loop is an error (call :meth:`reset`)."""
        if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer):
            raise TypeError(f"ClosedLoop.step: n_samples must be an integer, got {n_samples!r}")
        if n_samples < 1:
            raise ParameterError(f"ClosedLoop.step: n_samples must be >= 1, got {n_samples}")
        if self._status != Reason.OK:
            raise SimulationError(
                f"ClosedLoop.step: the loop has diverged ({self._message}); reset() it"
            )
        k1 = self._k + int(n_samples)
        if k1 + 1 > self._cap:  # the log must grow: check that it can
            self.check_rows(
                k1 + 1,
                "ClosedLoop.step",
                f"n_samples={count(int(n_samples))} (Ts = {self.sample_period:g} s, from t = {self.time:g} "
                f"s to t = {k1 * self.sample_period:.6g} s)",
            )
        if u is not None:
            setter = getattr(self.controller, "set_torque", None)
            if setter is None:
                raise TypeError(
                    f"ClosedLoop.step: u= needs an ExternalTorque controller, got {_name(self.controller)}"
                )
            setter(u)
        self._advance(int(n_samples), final=False)
        return self.status

    def _advance(self, nk: int, final: bool) -> None:
        k0 = self._k
        rows = k0 + nk + 1
        self._ensure(rows)
        if self.compiled:
            b = self._bufs
            out = _loop.kernels_for(self.controller.data).run_samples(
                self.arm.data,
                self._law_ad,
                self.controller.data,
                self._rd(rows),
                self._dd,
                self._effects_data(rows),
                self._x,
                self._s,
                self._es,
                k0,
                nk,
                final,
                self.nsub,
                self.max_state,
                b["X"],
                b["U"],
                b["TAU"],
                b["YR"],
                b["YRD"],
                b["FD"],
                b["TRUE"],
                b["DIAG"],
            )
        else:
            out = self._python_samples(k0, nk, final)
        self._apply(k0, nk, out)

    def _apply(self, k0: int, nk: int, out) -> None:
        """Take the outcome of samples k0 .. k0 + nk − 1: (x, s, status, component, k_last,
        t_fail, x_fail[, es]) as :func:`flexarm.sim._loop.run_samples` returns it."""
        x, s, status, comp, k_last, t_fail, x_fail = out[:7]
        status = Reason(int(status))
        self._k_last = int(k_last)
        if status == Reason.OK:
            self._x, self._s = x, s
            if len(out) > 7:
                self._es = out[7]
            self._k = k0 + nk
        else:
            self._status = status
            self._comp = int(comp)
            self._t_fail = float(t_fail)
            self._x_fail = np.asarray(x_fail, dtype=float)
            self._k = int(k_last)
            self._x = self._x_fail.copy()
            self._message = self._fail_message()

    def _fail_message(self) -> str:
        st = self._status
        comp = self._comp
        name = self.state_names[comp] if 0 <= comp < len(self.state_names) else st.component
        self._comp_name = name or "x"
        reason = st.message
        if st == Reason.TORQUE_NONFINITE:
            reason = f"controller {_name(self.controller)} returned a non-finite torque"
        return f"diverged at t={self._t_fail:.6g} s in component {self._comp_name}: {reason}"

    # ------------------------------------------------------------------ run
    def run(self, t_final: float) -> SimulationResult:
        """Run from t = 0 (the initial state) to ``t_final`` (s), an integer multiple of Ts."""
        K = self._start_run(t_final)
        self._advance(K, final=True)
        return self._result()

    def _start_run(self, t_final: float, buffers: bool = True) -> int:
        """Check ``t_final``, reset to t = 0 and (``buffers``) size the log buffers; returns
        K = t_final/Ts."""
        Ts = self.sample_period
        T = v.positive("simulate", "t_final", t_final, "s")
        if T < Ts * (1 - 1e-12):
            raise ParameterError(f"simulate: t_final must be >= Ts (s), got t_final={T}, Ts={Ts}")
        if not math.isfinite(T / Ts):
            raise ParameterError(
                f"simulate: t_final={T:g} s is {T / Ts:g} samples of Ts = {Ts:g} s: too many to "
                "log (memory must fit)"
            )
        K = round(T / Ts)
        if abs(T / Ts - K) > 1e-9 * max(1.0, T / Ts):
            raise ParameterError(
                f"simulate: t_final/Ts must be an integer, got {T / Ts:.10g} "
                f"(t_final={T!r} s, Ts={Ts!r} s)"
            )
        self.check_rows(
            K + 1, "simulate", f"t_final={T:g} s ({count(K)} samples of Ts = {Ts:g} s)", copies=2
        )
        self.reset()
        self._meta["t_final"] = T
        if buffers:
            self._ensure(K + 1)
        return K

    def result(self) -> SimulationResult:
        """The trajectory so far, its last row the current sample (measured, not applied)."""
        if self._status == Reason.OK:
            x, s, k = self._x.copy(), self._s, self._k
            s = s.copy() if isinstance(s, np.ndarray) else s
            self._advance(0, final=True)
            if self._status == Reason.OK:
                self._x, self._s, self._k = x, s, k
        self._meta["t_final"] = self._k * self.sample_period
        return self._result()

    def _result(self, views: bool = False) -> SimulationResult:
        """The result of the rows run so far.  ``views``: signals as views of the loop's
        buffers and no diagnostics (for a summary that is taken at once, before the loop
        runs again)."""
        m = self._k_last + 1
        b = self._bufs
        n = self.arm.n
        law = self._law
        if views:
            diags, u_ex, u_in = {}, b["U"][:m], np.zeros((m, n))
        elif law is not None:
            cols = law.split(law.diag_layout, b["DIAG"][:m])
            u_ex = cols.pop("u_ex", b["U"][:m].copy())
            u_in = cols.pop("u_in", np.zeros((m, n)))
            cols.pop("B", None)
            diags = cols
            if law.n_truth:
                diags.update(law.split(law.truth_layout, b["TRUE"][:m]))
        else:
            diags = {}
            u_ex = np.array(self._pydiag.get("u_ex", [])).reshape(-1, n)
            u_in = np.array(self._pydiag.get("u_in", [])).reshape(-1, n)
            for key, rows in self._pydiag.items():
                if key in ("u_ex", "u_in"):
                    continue
                arr = np.array(rows)
                diags[key] = arr
            u_ex = _pad(u_ex, m, b["U"][:m])
            u_in = _pad(u_in, m, np.zeros((m, n)))
            diags = {k: _pad(a, m, np.zeros((m, *a.shape[1:]))) for k, a in diags.items()}
        sig = {
            k: b[k][:m] if views else b[k][:m].copy() for k in ("X", "U", "TAU", "YR", "YRD", "FD")
        }
        return _assemble(
            self.arm,
            self._C,
            self.sample_period,
            sig["X"],
            sig["U"],
            u_ex,
            u_in,
            sig["YR"],
            sig["YRD"],
            sig["FD"],
            diags,
            self._status,
            self._comp_name,
            self._t_fail,
            self._x_fail if self._status != Reason.OK else self._x.copy(),
            dict(self._meta),
            self._message,
            tau=sig["TAU"],
        )

    # ----------------------------------------------------- the Python loop
    def _python_samples(self, k0: int, nk: int, final: bool):
        arm, ctrl = self.arm, self.controller
        n, N = arm.n, arm.N
        Ts, h, nsub = self.sample_period, self.h, self.nsub
        b = self._bufs
        data = getattr(ctrl, "data", None)
        cont = bool(getattr(data, "uin_continuous", False))
        if cont:
            kdel, kdeld = data.k_delta, data.k_delta_dot
        else:
            kdel = kdeld = np.zeros((n, N - n))
        x = self._x.copy()
        s = self._s
        es = self._es.copy()
        fx = self._fx
        ed = self._effects_data(k0 + nk + 1)
        name = _name(ctrl)
        status, comp, t_fail, x_fail = Reason.OK, -1, math.nan, x.copy()
        k_end = k0 + nk
        k_last = k_end if final else k_end - 1
        it = range(k0, k_end + (1 if final else 0))
        if self.progress:
            from tqdm.auto import tqdm

            it = tqdm(it, desc=name, unit="sample", leave=False)
        for k in it:
            t = k * Ts
            q, qd = x[:N].copy(), x[N:].copy()
            if fx is not None and fx.sens_on:
                q, qd = sense(ed, es, k, k != k_end, x)
            ref = _ref_sample(self.reference, t, n)
            b["X"][k] = x
            fd = dist_eval(self._dd, t)
            if fx is not None and fx.dist_on:  # the external torque d_k, logged with f_d
                fd = fd + ed.dist[k]
            b["FD"][k] = fd
            if not all(np.all(np.isfinite(r)) for r in ref):
                status, k_last, t_fail, x_fail = Reason.REFERENCE_NONFINITE, k, t, x.copy()
                break
            b["YR"][k], b["YRD"][k] = ref[0], ref[1]
            try:
                out = ctrl.update(t, s, q, qd, ref)
            except SingularInputGainError:
                status, k_last, t_fail, x_fail = Reason.SINGULAR_B, k, t, x.copy()
                break
            u, new_state, diag = _check_output(out, name, t, n)
            if not np.all(np.isfinite(u)):
                status, k_last, t_fail, x_fail = Reason.TORQUE_NONFINITE, k, t, x.copy()
                break
            diag = dict(diag or {})
            u_ex = np.asarray(diag.pop("u_ex", u), dtype=float)
            u_in = np.asarray(diag.pop("u_in", np.zeros(n)), dtype=float)
            B = diag.pop("B", None)
            law = getattr(ctrl, "law", None)
            if B is not None and law is not None and law.n_truth:
                qdd, ok = kn.forward_dynamics(x[:N].copy(), x[N:].copy(), u + fd, arm.data)
                diag["true_unknown"] = (
                    (qdd[:n] + self._C @ qdd[n:]) - np.asarray(B) @ u_ex if ok else np.zeros(n)
                )
            # rows of this sample (k may be rewritten by a later step: truncate first)
            for key in list(self._pydiag):
                del self._pydiag[key][k:]
            for key, val in (("u_ex", u_ex), ("u_in", u_in), *diag.items()):
                rows = self._pydiag.setdefault(key, [])
                rows.extend([np.zeros_like(np.atleast_1d(val))] * (k - len(rows)))
                rows.append(np.atleast_1d(np.asarray(val, dtype=float)).copy())
            b["U"][k] = u
            u_hold = u_ex if cont else u
            if fx is not None and fx.act_on:
                u_hold = actuate(ed, es, k, k != k_end, np.ascontiguousarray(u_hold, dtype=float))
            b["TAU"][k] = u_hold if fx is not None and fx.act_on else u
            if fx is not None and fx.dist_on:  # d_k held with τ_k (past the logged τ)
                u_hold = u_hold + ed.dist[k]
            if k == k_end:
                break
            if self.integrator == "rk4" and fx is not None and fx.fric_on:
                fr = (True, ed.coulomb, ed.stiction, ed.stick_velocity, 4.0 * h)
                xn, stt, c, steps, x_ok = _loop.advance_fr(
                    arm.data, self._dd, fr, x, t, h, nsub, u_hold, kdel, kdeld, cont,
                    self.max_state,
                )  # fmt: skip
                tf = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
            elif self.integrator == "rk4":
                xn, stt, c, steps, x_ok = _loop.advance(
                    arm.data, self._dd, x, t, h, nsub, u_hold, kdel, kdeld, cont, self.max_state
                )
                tf = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
            else:
                xn, stt, c, tf, x_ok = _ivp_interval(
                    arm,
                    self._dd,
                    x,
                    t,
                    Ts,
                    u_hold,
                    kdel,
                    kdeld,
                    cont,
                    self.rtol,
                    self.atol,
                    self.max_state,
                )
            if stt != Reason.OK:
                status, comp, t_fail, x_fail, k_last = Reason(int(stt)), c, tf, x_ok, k
                break
            x = xn
            s = new_state
        if status == Reason.OK:
            x_fail = x.copy()
        return x, s, status, comp, k_last, t_fail, x_fail, es


def _pad(a: np.ndarray, m: int, fill: np.ndarray) -> np.ndarray:
    if a.shape[0] >= m:
        return a[:m].copy()
    out = fill.copy()
    out[: a.shape[0]] = a
    return out


def _check_output(out, name: str, t: float, n: int):
    """A Python controller's (u, new_state, diagnostics), checked with named errors."""
    if not isinstance(out, tuple | list) or len(out) != 3:
        got = f"{len(out)} values" if isinstance(out, tuple | list) else type(out).__name__
        raise ControllerError(
            f"{name}.update must return (u, new_state, diagnostics), got {got} at t={t:.6g} s"
        )
    u, new_state, diag = out
    try:
        u = np.asarray(u, dtype=float)
    except (TypeError, ValueError):
        raise ControllerError(
            f"{name} returned a torque that is not numbers (N·m): {u!r} at t={t:.6g} s"
        ) from None
    if u.shape != (n,):
        raise ControllerError(
            f"{name} returned a torque of shape {u.shape} at t={t:.6g} s, expected ({n},) (N·m)"
        )
    if diag is not None and not isinstance(diag, dict):
        raise ControllerError(
            f"{name}.update must return diagnostics as a dict or None, got {type(diag).__name__}"
        )
    return u, new_state, diag


def _assemble(
    arm,
    C,
    Ts,
    X,
    U,
    u_ex,
    u_in,
    YR,
    YRD,
    FD,
    diags,
    status,
    comp_name,
    t_fail,
    last,
    meta,
    msg,
    tau=None,
) -> SimulationResult:
    N = arm.N
    n = arm.n
    m = X.shape[0]
    q = X[:, :N]
    qd = X[:, N:]
    y = q[:, :n] + q[:, n:] @ C.T
    time = np.arange(m) * Ts
    if status == Reason.OK:
        st, msg, tf, comp_name = Status.OK, "ok", None, None
    else:
        st, tf = Status.DIVERGED, float(t_fail)
    return SimulationResult(
        time=time,
        q=q,
        qdot=qd,
        y=y,
        y_ref=YR,
        ydot_ref=YRD,
        u=U,
        u_ex=u_ex,
        u_in=u_in,
        f_d=FD,
        tau=tau,
        diagnostics=diags,
        status=st,
        t_fail=tf,
        message=msg,
        fail_component=comp_name,
        last_state=np.asarray(last, dtype=float),
        coordinate_names=tuple(arm.coordinate_names),
        metadata=meta,
    )


def _ivp_interval(arm, dd, x, t0, Ts, u_hold, kdel, kdeld, cont, rtol, atol, max_state):
    from scipy.integrate import solve_ivp

    t1 = t0 + Ts
    bad = {"mass": False}

    def f(t, xx):
        if t < t0 - 1e-12 or t > t1 + 1e-12:  # the RHS is only valid on this sample interval
            raise SimulationError(f"solve_ivp evaluated the RHS at t={t} outside [{t0}, {t1}]")
        if not np.all(np.isfinite(xx)):
            bad["mass"] = "stage"
            return np.zeros_like(xx)
        rhs, ok = _loop._rhs(arm.data, dd, xx, t, u_hold, kdel, kdeld, cont)
        if not ok:
            bad["mass"] = True
            return np.zeros_like(xx)
        return rhs

    sol = solve_ivp(f, (t0, t1), x, method="DOP853", rtol=rtol, atol=atol, max_step=Ts)
    if bad["mass"] == "stage":
        return x, Reason.STAGE_NONFINITE, -1, t1, x
    if bad["mass"]:
        return x, Reason.MASS_NOT_PD, -1, t1, x
    if sol.status != 0:
        return x, Reason.STATE_NONFINITE, -1, float(sol.t[-1]), x
    xn = sol.y[:, -1]
    st, c = _loop.check_state(xn, max_state)
    return xn, st, c, t1, x
