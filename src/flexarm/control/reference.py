"""Reference trajectories y_r(t) with their first two derivatives (pure functions)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _validation as v
from ..errors import ParameterError

REF_SINUSOID = 0
REF_TABLE = 1


class RefData(NamedTuple):
    """A reference in compiled form: a sinusoid, or a table of samples (one type for both)."""

    amplitude: np.ndarray  # (n,) rad
    frequency: np.ndarray  # (n,) Hz
    phase: np.ndarray  # (n,) rad
    offset: np.ndarray  # (n,) rad
    kind: int = REF_SINUSOID
    table: np.ndarray = np.zeros((0, 3, 0))  # (rows, 3, n): y_r, ẏ_r, ÿ_r at t_k = k Ts


def sinusoid_data(amplitude, frequency, phase, offset) -> RefData:
    n = len(amplitude)
    return RefData(
        np.array(amplitude, dtype=float),
        np.array(frequency, dtype=float),
        np.array(phase, dtype=float),
        np.array(offset, dtype=float),
        REF_SINUSOID,
        np.zeros((0, 3, n)),
    )


def table_data(table: np.ndarray) -> RefData:
    n = table.shape[2]
    z = np.zeros(n)
    return RefData(z, z, z, z, REF_TABLE, table)


@njit(cache=True, nogil=True)
def ref_eval(r, k, t):
    """(y_r, ẏ_r, ÿ_r) at sample k (time t = k Ts): row k of a table, or the sinusoid
    ``offset + amplitude cos(2π f t + phase)``."""
    if r.kind == REF_TABLE:
        return r.table[k, 0].copy(), r.table[k, 1].copy(), r.table[k, 2].copy()
    n = r.amplitude.shape[0]
    y = np.empty(n)
    yd = np.empty(n)
    ydd = np.empty(n)
    for i in range(n):
        w = 2.0 * np.pi * r.frequency[i]
        arg = w * t + r.phase[i]
        c, s = np.cos(arg), np.sin(arg)
        y[i] = r.offset[i] + r.amplitude[i] * c
        yd[i] = -r.amplitude[i] * w * s
        ydd[i] = -r.amplitude[i] * w * w * c
    return y, yd, ydd


@njit(cache=True, nogil=True)
def ref_eval_into(r, k, t, out):
    """:func:`ref_eval` into the rows of ``out`` (3, n): y_r, ẏ_r, ÿ_r (the same values)."""
    n = out.shape[1]
    if r.kind == REF_TABLE:
        for j in range(3):
            for i in range(n):
                out[j, i] = r.table[k, j, i]
        return
    for i in range(n):
        w = 2.0 * np.pi * r.frequency[i]
        arg = w * t + r.phase[i]
        c, s = np.cos(arg), np.sin(arg)
        out[0, i] = r.offset[i] + r.amplitude[i] * c
        out[1, i] = -r.amplitude[i] * w * s
        out[2, i] = -r.amplitude[i] * w * w * c


@dataclass(frozen=True)
class SinusoidalReference:
    """``y_r,i(t) = offset_i + amplitude_i cos(2π frequency_i t + phase_i)`` (rad, Hz).

    The paper's reference ``y_r = −cos(2πt)`` is ``amplitude=-1, frequency=1``; a constant
    set point is ``amplitude=0, offset=value``.
    """

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...] | None = None
    offset: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        who = "SinusoidalReference"
        amp = np.atleast_1d(v.float_array(who, "amplitude", self.amplitude, "rad"))
        if amp.ndim != 1 or amp.size < 1:
            raise v.DimensionError(
                f"{who}.amplitude must be a number or a vector (rad), got shape {amp.shape}"
            )
        n = amp.size
        set_ = object.__setattr__
        units = {"frequency": "Hz", "phase": "rad", "offset": "rad"}

        def per(name, val, default):
            if val is None:
                return tuple([default] * n)
            arr = np.atleast_1d(v.float_array(who, name, val, units[name]))
            if arr.size == 1:
                arr = np.full(n, float(arr[0]))
            return tuple(v.vector(who, name, arr, n, units[name]).tolist())

        set_(
            self,
            "amplitude",
            tuple(v.vector("SinusoidalReference", "amplitude", amp, n, "rad").tolist()),
        )
        freq = per("frequency", self.frequency, 0.0)
        if any(f < 0 for f in freq):
            raise ParameterError(f"SinusoidalReference.frequency must be >= 0 (Hz), got {freq}")
        set_(self, "frequency", freq)
        set_(self, "phase", per("phase", self.phase, 0.0))
        set_(self, "offset", per("offset", self.offset, 0.0))
        for name in ("amplitude", "offset"):
            big = max(abs(x) for x in getattr(self, name))
            if big > 2.0 * np.pi:
                warnings.warn(
                    f"{who}.{name}: angles are in radians; got {big:g} (did you pass degrees? "
                    f"{big:g} deg = {np.deg2rad(big):.4g} rad)",
                    UserWarning,
                    stacklevel=3,
                )

    @classmethod
    def paper(cls, n: int = 2, amplitude: float = 1.0) -> SinusoidalReference:
        """``y_r = −amplitude·cos(2πt)`` on every output (paper §6 with amplitude 1 rad)."""
        return cls(amplitude=tuple([-amplitude] * n), frequency=tuple([1.0] * n))

    @property
    def n(self) -> int:
        return len(self.amplitude)

    def data(self) -> RefData:
        return sinusoid_data(self.amplitude, self.frequency, self.phase, self.offset)

    def __call__(self, t: float):
        """(y_r, ẏ_r, ÿ_r) at time t (s)."""
        return ref_eval(self.data(), 0, float(t))


class TabulatedReference:
    """A reference given by its samples at the controller instants t_k = k·Ts.

    ``y``, ``ydot``, ``yddot``: arrays of shape (K + 1, n) (rad, rad/s, rad/s²), row k at
    t_k; ``ydot`` and ``yddot`` default to zero.  Runs on the compiled path; a run or a step
    beyond the last row is an error.  ``sample_period`` (s) must equal the controller's Ts.
    Called at a time t it returns row round(t/Ts) (t must be a sample instant).
    """

    def __init__(self, y, ydot=None, yddot=None, *, sample_period: float) -> None:
        who = "TabulatedReference"
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if y.ndim != 2 or y.shape[0] < 1:
            raise ParameterError(
                f"{who}: y must have shape (K + 1, n) (rad), got shape {np.shape(y)}"
            )
        n = y.shape[1]
        parts = [y]
        for name, a, unit in (("ydot", ydot, "rad/s"), ("yddot", yddot, "rad/s²")):
            if a is None:
                parts.append(np.zeros_like(y))
                continue
            a = np.asarray(a, dtype=float)
            if a.ndim == 1 and n == 1:
                a = a[:, None]
            if a.shape != y.shape:
                raise ParameterError(
                    f"{who}: {name} ({unit}) must have the shape of y {y.shape}, got {a.shape}"
                )
            parts.append(a)
        for name, a in zip(("y", "ydot", "yddot"), parts, strict=True):
            if not np.all(np.isfinite(a)):
                bad = int(np.argwhere(~np.isfinite(a))[0, 0])
                raise ParameterError(f"{who}: {name} must be finite, got {a[bad]} in row {bad}")
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        self.table = np.ascontiguousarray(np.stack(parts, axis=1))  # (rows, 3, n)
        self.table.setflags(write=False)

    @classmethod
    def from_function(cls, reference, sample_period: float, n_samples: int):
        """Tabulate a callable t -> (y_r, ẏ_r, ÿ_r) at t_k = k Ts, k = 0 .. n_samples - 1."""
        rows = [reference(k * sample_period) for k in range(int(n_samples))]
        y, yd, ydd = (np.array([r[i] for r in rows], dtype=float) for i in range(3))
        return cls(y, yd, ydd, sample_period=sample_period)

    @property
    def n(self) -> int:
        return int(self.table.shape[2])

    @property
    def n_samples(self) -> int:
        return int(self.table.shape[0])

    def data(self) -> RefData:
        return table_data(self.table)

    def __call__(self, t: float):
        k = round(float(t) / self.sample_period)
        if abs(k * self.sample_period - float(t)) > 1e-9 * max(1.0, abs(float(t))):
            raise ParameterError(
                f"TabulatedReference: t={t} s is not a sample instant (Ts={self.sample_period} s)"
            )
        if not 0 <= k < self.n_samples:
            raise ParameterError(
                f"TabulatedReference: t={t} s is beyond the table (rows 0..{self.n_samples - 1})"
            )
        return tuple(self.table[k, i].copy() for i in range(3))

    def __repr__(self) -> str:
        return f"TabulatedReference(n={self.n}, rows={self.n_samples}, Ts={self.sample_period})"
