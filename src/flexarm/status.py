"""The one status vocabulary of flexarm, and the reasons a closed-loop run stops.

:class:`Status` is what every user-facing result carries: a ``str`` enum, so
``result.status == "ok"`` keeps working and files store the plain word.

* ``Status.OK`` (``"ok"``): every result; the run reached its end;
* ``Status.DIVERGED`` (``"diverged"``): every result; the run stopped early (its ``message``
  and :class:`Reason` say why);
* ``Status.ERROR_LIMIT`` (``"error_limit"``): Gym ``info`` only; ``error_limit`` ended the
  episode;
* ``Status.INVALID`` (``"invalid"``): sweep records only; the sample's parameters were
  refused;
* ``Status.ERROR`` (``"error"``): sweep records only; the sample raised an unexpected error.

:class:`Reason` says *why* a run diverged (``Reason.OK``: it did not).  Compiled code uses
the plain integer constants below (numba folds module-level ints); everything user-facing
uses :class:`Reason`, its :attr:`Reason.message` and :attr:`Reason.component`.

Before this release :class:`Status` was the integer enum that :class:`Reason` is now;
``Status.MASS_NOT_PD`` and the other reason names still work for this release, with a
``DeprecationWarning``.
"""

from __future__ import annotations

import warnings
from enum import Enum, EnumMeta, IntEnum


class Reason(IntEnum):
    """Why a closed-loop run stopped (``OK``: it did not)."""

    OK = 0
    MASS_NOT_PD = 1
    STATE_NONFINITE = 2
    STATE_LARGE = 3
    SINGULAR_B = 4
    TORQUE_NONFINITE = 5
    REFERENCE_NONFINITE = 6
    STAGE_NONFINITE = 7

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def component(self) -> str | None:
        """The component named when no state index applies (None: a state index is given)."""
        return _COMPONENTS.get(self)

    @property
    def status(self) -> Status:
        """The :class:`Status` of a run that stopped for this reason."""
        return Status.OK if self == Reason.OK else Status.DIVERGED


class _StatusType(EnumMeta):
    """Keeps the reason names of the old integer ``Status`` reachable, with a warning."""

    def __getattr__(cls, name: str):
        if name in globals().get("_OLD_NAMES", ()):  # (absent while the enum is built)
            warnings.warn(
                f"flexarm.Status.{name} is deprecated: the reasons a run stops are "
                f"flexarm.status.Reason.{name}; flexarm.Status is the result's status "
                "('ok', 'diverged', ...)",
                DeprecationWarning,
                stacklevel=2,
            )
            return Reason[name]
        raise AttributeError(f"type object {cls.__name__!r} has no attribute {name!r}")


class Status(str, Enum, metaclass=_StatusType):
    """The status of a run, an episode or a sweep sample (a ``str``: compare with "ok")."""

    OK = "ok"
    DIVERGED = "diverged"
    ERROR_LIMIT = "error_limit"
    INVALID = "invalid"
    ERROR = "error"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    def __repr__(self) -> str:
        return f"Status.{self.name}"

    @classmethod
    def of(cls, value, owner: str = "status") -> Status:
        """``value`` (a Status or its word) as a Status, or a ValueError naming the words."""
        try:
            return cls(value)
        except ValueError:
            words = ", ".join(repr(s.value) for s in cls)
            raise ValueError(f"{owner} must be one of {words}, got {value!r}") from None


#: the statuses of a single run (SimulationResult, ClosedLoop, the rig's replay)
RUN_STATUSES = (Status.OK, Status.DIVERGED)
#: the statuses of a sweep sample (a run's, then the sweep's own)
SWEEP_STATUSES = (Status.OK, Status.DIVERGED, Status.INVALID, Status.ERROR)

_OLD_NAMES = frozenset(Reason.__members__) - {"OK"}

_MESSAGES = {
    Reason.OK: "ok",
    Reason.MASS_NOT_PD: "mass matrix not positive definite (deflection outside the model's range)",
    Reason.STATE_NONFINITE: "state became non-finite",
    Reason.STATE_LARGE: "state exceeded max_state",
    Reason.SINGULAR_B: "input gain B singular",
    Reason.TORQUE_NONFINITE: "controller returned a non-finite torque",
    Reason.REFERENCE_NONFINITE: "reference returned a non-finite value",
    Reason.STAGE_NONFINITE: "state became non-finite inside an RK4 stage (overflow)",
}
_COMPONENTS = {
    Reason.MASS_NOT_PD: "M(q)",
    Reason.SINGULAR_B: "B",
    Reason.TORQUE_NONFINITE: "u",
    Reason.REFERENCE_NONFINITE: "y_r",
    Reason.STAGE_NONFINITE: "x",
}

# integer constants for compiled code
OK = int(Reason.OK)
MASS_NOT_PD = int(Reason.MASS_NOT_PD)
STATE_NONFINITE = int(Reason.STATE_NONFINITE)
STATE_LARGE = int(Reason.STATE_LARGE)
SINGULAR_B = int(Reason.SINGULAR_B)
TORQUE_NONFINITE = int(Reason.TORQUE_NONFINITE)
REFERENCE_NONFINITE = int(Reason.REFERENCE_NONFINITE)
STAGE_NONFINITE = int(Reason.STAGE_NONFINITE)
