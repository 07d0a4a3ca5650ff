"""Reference trajectories y_r(t) with their first two derivatives (pure functions)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _validation as v
from ..errors import ParameterError


class RefData(NamedTuple):
    amplitude: np.ndarray  # (n,) rad
    frequency: np.ndarray  # (n,) Hz
    phase: np.ndarray  # (n,) rad
    offset: np.ndarray  # (n,) rad


@njit(cache=True, nogil=True)
def ref_eval(r, t):
    """(y_r, ẏ_r, ÿ_r) at time t for ``offset + amplitude cos(2π f t + phase)``."""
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
        return RefData(
            np.array(self.amplitude),
            np.array(self.frequency),
            np.array(self.phase),
            np.array(self.offset),
        )

    def __call__(self, t: float):
        """(y_r, ẏ_r, ÿ_r) at time t (s)."""
        return ref_eval(self.data(), float(t))
