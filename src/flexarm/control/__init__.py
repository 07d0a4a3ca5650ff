"""Control layer: sees measurements and references only, never the integrator."""

from .base import Controller
from .builtin import (
    ADAPTATIONS,
    COMPENSATIONS,
    INPUT_GAINS,
    UIN_MODES,
    BuiltinController,
    CompiledController,
    ExternalTorque,
    JointPD,
    NNParams,
    composite_learning,
    error_learning,
    no_observer,
    observer_control,
)
from .internal import InternalGains, internal_model, place_internal_poles
from .lqr import LQRController, lqr_control
from .rbf import RBFNetwork, grid_centers
from .reference import SinusoidalReference, TabulatedReference
from .shaping import InputShaper, ShapedReference, input_shaper, pd_input_shaper, shaping_mode
from .singular_perturbation import (
    SingularPerturbationController,
    pd_baseline,
    pd_gains,
    singular_perturbation_control,
)
from .statespace import StateSpaceController

__all__ = [
    "ADAPTATIONS",
    "COMPENSATIONS",
    "INPUT_GAINS",
    "UIN_MODES",
    "BuiltinController",
    "CompiledController",
    "Controller",
    "ExternalTorque",
    "InputShaper",
    "InternalGains",
    "JointPD",
    "LQRController",
    "NNParams",
    "RBFNetwork",
    "ShapedReference",
    "SingularPerturbationController",
    "SinusoidalReference",
    "StateSpaceController",
    "TabulatedReference",
    "composite_learning",
    "error_learning",
    "grid_centers",
    "input_shaper",
    "internal_model",
    "lqr_control",
    "no_observer",
    "observer_control",
    "pd_baseline",
    "pd_gains",
    "pd_input_shaper",
    "place_internal_poles",
    "shaping_mode",
    "singular_perturbation_control",
]
