"""Joint disturbance torques f_d(t) of eq. (1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _validation as v


class DistData(NamedTuple):
    offset: float
    amplitude: float
    omega: float
    phase: float
    mask: np.ndarray  # (n,) 1.0 on the joints the disturbance acts on


@njit(cache=True, nogil=True)
def dist_eval(dd, t):
    val = dd.offset + dd.amplitude * np.sin(dd.omega * t + dd.phase)
    return dd.mask * val


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """``f_d(t) = offset + amplitude·sin(omega·t + phase)`` (N m) on the selected joints.

    The paper's case 2 is ``offset=0.5, amplitude=0.5, omega=1`` (printed as a scalar;
    ``joints`` says which joints it acts on, default all).  ``omega`` is in rad/s.
    """

    offset: float = 0.0
    amplitude: float = 0.0
    omega: float = 1.0
    phase: float = 0.0
    joints: tuple[int, ...] | None = None  # 1-based joint numbers; None = all

    def __post_init__(self) -> None:
        for name, unit in (
            ("offset", "N·m"),
            ("amplitude", "N·m"),
            ("omega", "rad/s"),
            ("phase", "rad"),
        ):
            object.__setattr__(
                self, name, v.finite("SinusoidalDisturbance", name, getattr(self, name), unit)
            )
        if self.joints is not None:
            js = tuple(int(v.integer("SinusoidalDisturbance", "joints", j, 1)) for j in self.joints)
            object.__setattr__(self, "joints", js)

    @classmethod
    def none(cls) -> SinusoidalDisturbance:
        return cls()

    @classmethod
    def paper(cls, joints=None) -> SinusoidalDisturbance:
        """f_d = 0.5 + 0.5 sin t (paper §6, case 2)."""
        return cls(0.5, 0.5, 1.0, 0.0, joints)

    def data(self, n: int) -> DistData:
        mask = np.zeros(n)
        if self.joints is None:
            mask[:] = 1.0
        else:
            for j in self.joints:
                if j > n:
                    raise v.ParameterError(
                        f"SinusoidalDisturbance.joints: joint {j} > n_links = {n}"
                    )
                mask[j - 1] = 1.0
        return DistData(self.offset, self.amplitude, self.omega, self.phase, mask)

    def __call__(self, t: float, n: int) -> np.ndarray:
        return dist_eval(self.data(n), float(t))
