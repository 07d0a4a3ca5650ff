"""Simulation layer: owns the only time loop."""

from ..status import Reason, Status
from .batch import RunSummary, simulate_batch, summarize
from .closed_loop import Checkpoint, ClosedLoop, LoopState
from .disturbance import SinusoidalDisturbance
from .effects import Actuator, Friction, PlantEffects, Sensor, TorqueDisturbance
from .result import SimulationResult
from .simulator import INTEGRATORS, default_initial_state, simulate

__all__ = [
    "INTEGRATORS",
    "Actuator",
    "Checkpoint",
    "ClosedLoop",
    "Friction",
    "LoopState",
    "PlantEffects",
    "Reason",
    "RunSummary",
    "Sensor",
    "SimulationResult",
    "SinusoidalDisturbance",
    "Status",
    "TorqueDisturbance",
    "default_initial_state",
    "simulate",
    "simulate_batch",
    "summarize",
]
