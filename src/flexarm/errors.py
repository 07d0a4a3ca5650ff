"""Exception types of flexarm.

Every error raised for bad user input is a subclass of :class:`ValueError` or
:class:`TypeError`, so callers can catch the built-in types; the flexarm types add
precision for those who want it.
"""

from __future__ import annotations


class FlexarmError(Exception):
    """Base class of every flexarm-specific error."""


class ParameterError(FlexarmError, ValueError):
    """A parameter has a bad value (its message names parameter, unit, constraint, value)."""


class DimensionError(FlexarmError, ValueError):
    """An array argument has the wrong shape."""


class SimulationError(FlexarmError, RuntimeError):
    """A simulation could not proceed (singular mass matrix, singular input gain...)."""


class SimulationDiverged(SimulationError):
    """Raised instead of returning a ``"diverged"`` result when ``on_divergence="raise"``."""


class ControllerError(SimulationError):
    """A controller returned a non-finite or mis-shaped torque."""


class UnstableClosedLoopError(ParameterError):
    """The linearised sampled-data closed loop of a design is unstable."""


class ResultFileError(FlexarmError, ValueError):
    """A result file is missing, damaged, or does not belong with its companion file
    (the message gives the path and what is wrong)."""


class OutputExistsError(FlexarmError, ValueError):
    """An output folder exists and is not empty (pass ``overwrite=True``/``--overwrite``)."""


class SingularInputGainError(SimulationError):
    """The input gain B of a built-in law is singular at the current state."""


class SlowPathWarning(UserWarning):
    """A controller that could run in the compiled loop runs from Python (the reason is given)."""
