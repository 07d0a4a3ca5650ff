"""Simulation layer: owns the only time loop."""

from .disturbance import SinusoidalDisturbance
from .result import SimulationResult
from .simulator import INTEGRATORS, default_initial_state, simulate

__all__ = [
    "INTEGRATORS",
    "SimulationResult",
    "SinusoidalDisturbance",
    "default_initial_state",
    "simulate",
]
