"""Plant layer: parameters, assumed modes and the flexible-arm dynamics (no controllers)."""

from .arm import FlexibleArm, LinearModel, ZeroDynamics
from .modes import LinkModes, arm_modes, frequency_roots, link_modes, tip_loads
from .params import MAX_MODES, ArmParams, LinkParams
from .presets import deluca_siciliano_arm, paper_arm

__all__ = [
    "MAX_MODES",
    "ArmParams",
    "FlexibleArm",
    "LinearModel",
    "LinkModes",
    "LinkParams",
    "ZeroDynamics",
    "arm_modes",
    "deluca_siciliano_arm",
    "frequency_roots",
    "link_modes",
    "paper_arm",
    "tip_loads",
]
