"""The one status enumeration of a closed-loop run (laws, compiled loop, Python loop, result).

Compiled code uses the plain integer constants below (numba folds module-level ints);
everything user-facing uses :class:`Status` and its :attr:`Status.message`.
"""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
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


_MESSAGES = {
    Status.OK: "ok",
    Status.MASS_NOT_PD: "mass matrix not positive definite (deflection outside the model's range)",
    Status.STATE_NONFINITE: "state became non-finite",
    Status.STATE_LARGE: "state exceeded max_state",
    Status.SINGULAR_B: "input gain B singular",
    Status.TORQUE_NONFINITE: "controller returned a non-finite torque",
    Status.REFERENCE_NONFINITE: "reference returned a non-finite value",
    Status.STAGE_NONFINITE: "state became non-finite inside an RK4 stage (overflow)",
}
_COMPONENTS = {
    Status.MASS_NOT_PD: "M(q)",
    Status.SINGULAR_B: "B",
    Status.TORQUE_NONFINITE: "u",
    Status.REFERENCE_NONFINITE: "y_r",
    Status.STAGE_NONFINITE: "x",
}

# integer constants for compiled code
OK = int(Status.OK)
MASS_NOT_PD = int(Status.MASS_NOT_PD)
STATE_NONFINITE = int(Status.STATE_NONFINITE)
STATE_LARGE = int(Status.STATE_LARGE)
SINGULAR_B = int(Status.SINGULAR_B)
TORQUE_NONFINITE = int(Status.TORQUE_NONFINITE)
REFERENCE_NONFINITE = int(Status.REFERENCE_NONFINITE)
STAGE_NONFINITE = int(Status.STAGE_NONFINITE)
