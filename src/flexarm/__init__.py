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


def run_scenario(name_or_path, overrides=None, **kw):
    """Run a scenario; see :func:`flexarm.experiments.runner.run_scenario`."""
    from .experiments.runner import run_scenario as _run

    return _run(name_or_path, overrides, **kw)


def __getattr__(name):
    # the simulation layer is imported on first use (``import flexarm`` stays light)
    if name in ("ClosedLoop", "simulate_batch", "Status"):
        from . import sim

        return getattr(sim, name)
    raise AttributeError(f"module 'flexarm' has no attribute {name!r}")


def simulate(*args, **kw):
    """The sampled-data simulator; see :func:`flexarm.sim.simulate`."""
    from .sim import simulate as _sim

    return _sim(*args, **kw)


__all__ = [
    "ArmParams",
    "ClosedLoop",
    "FlexibleArm",
    "LinkParams",
    "Status",
    "__version__",
    "deluca_siciliano_arm",
    "paper_arm",
    "run_scenario",
    "simulate",
    "simulate_batch",
]
