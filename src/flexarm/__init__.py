"""flexarm: modelling, simulation and control of planar flexible-link manipulators.

All quantities are SI (rad, m, kg, s, N m).  Layers import one way only:
model -> control -> sim -> experiments -> plotting / cli.
"""

from .model import (
    ArmParams,
    FlexibleArm,
    LinkParams,
    deluca_siciliano_arm,
    paper_arm,
)

__version__ = "0.1.0"

__all__ = [
    "ArmParams",
    "FlexibleArm",
    "LinkParams",
    "__version__",
    "deluca_siciliano_arm",
    "paper_arm",
]
