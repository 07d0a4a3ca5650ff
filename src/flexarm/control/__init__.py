"""Control layer: sees measurements and references only, never the integrator."""

from .base import Controller
from .builtin import (
    ADAPTATIONS,
    COMPENSATIONS,
    INPUT_GAINS,
    UIN_MODES,
    BuiltinController,
    JointPD,
    NNParams,
    composite_learning,
    error_learning,
    no_observer,
    observer_control,
)
from .internal import InternalGains, internal_model, place_internal_poles
from .rbf import RBFNetwork, grid_centers
from .reference import SinusoidalReference

__all__ = [
    "ADAPTATIONS",
    "COMPENSATIONS",
    "INPUT_GAINS",
    "UIN_MODES",
    "BuiltinController",
    "Controller",
    "InternalGains",
    "JointPD",
    "NNParams",
    "RBFNetwork",
    "SinusoidalReference",
    "composite_learning",
    "error_learning",
    "grid_centers",
    "internal_model",
    "no_observer",
    "observer_control",
    "place_internal_poles",
]
