"""flexarm: modelling, simulation and control of planar flexible-link manipulators.

All quantities are SI (rad, m, kg, s, N m).  Layers import one way only:
model -> control -> sim -> experiments -> plotting / cli.

``import flexarm`` is light: the names below and the subpackages are imported on first
use (PEP 562), so that the ``flexarm`` command installs its signal handlers before numba,
scipy and the compiled kernels load.
"""

from __future__ import annotations

import importlib
import os
import sys

__version__ = "0.1.0"

# signals received before flexarm.cli.main installs its handlers (see _catch_early_signals)
_EARLY_SIGNALS: list[int] = []


def _catch_early_signals() -> None:
    """When this import is the ``flexarm`` command's start (its console script, or
    ``python -m flexarm``), record SIGINT / SIGTERM until ``flexarm.cli.main`` installs its
    handlers and acts on them (exit 130 / 143): without this, a signal while the command
    still imports ends it with Python's traceback (SIGINT) or a bare kill (SIGTERM).  A
    library import changes nothing."""
    main = sys.modules.get("__main__")
    script = os.path.basename(getattr(main, "__file__", None) or "")
    argv = list(getattr(sys, "orig_argv", ()))
    as_module = any(argv[i : i + 2] == ["-m", "flexarm"] for i in range(len(argv) - 1))
    if script not in ("flexarm", "flexarm-script.py") and not as_module:
        return
    import signal

    def record(signum, frame):
        _EARLY_SIGNALS.append(signum)

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, record)
    except ValueError:  # pragma: no cover - not the main thread
        return
    if os.environ.get("FLEXARM_DEBUG_PHASES"):  # the tests' phase hook (flexarm._io.phase)
        print("flexarm: phase import", file=sys.stderr, flush=True)
        if os.environ.get("FLEXARM_DEBUG_PAUSE") == "import":
            import time

            print("flexarm: paused", file=sys.stderr, flush=True)
            t0 = time.monotonic()
            while not _EARLY_SIGNALS and time.monotonic() - t0 < 900:
                time.sleep(0.01)


_catch_early_signals()

# public name -> the module that defines it (imported on first access)
_LAZY = {
    "ArmParams": ".model",
    "FlexibleArm": ".model",
    "LinkParams": ".model",
    "deluca_siciliano_arm": ".model",
    "paper_arm": ".model",
    "ClosedLoop": ".sim",
    "simulate_batch": ".sim",
    "Status": ".status",
    "Reason": ".status",
    # the plant effects (flexarm.sim.effects)
    "Actuator": ".sim",
    "Friction": ".sim",
    "PlantEffects": ".sim",
    "Sensor": ".sim",
    "TorqueDisturbance": ".sim",
}
_SUBPACKAGES = frozenset(
    {"control", "experiments", "gym", "model", "plotting", "rig", "sim", "sweep", "workflows"}
)


def run_scenario(name_or_path, overrides=None, **kw):
    """Run a scenario; see :func:`flexarm.experiments.runner.run_scenario`."""
    from .experiments.runner import run_scenario as _run

    return _run(name_or_path, overrides, **kw)


def simulate(*args, **kw):
    """The sampled-data simulator; see :func:`flexarm.sim.simulate`."""
    from .sim import simulate as _sim

    return _sim(*args, **kw)


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'flexarm' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | _SUBPACKAGES)


__all__ = [
    "Actuator",
    "ArmParams",
    "ClosedLoop",
    "FlexibleArm",
    "Friction",
    "LinkParams",
    "PlantEffects",
    "Reason",
    "Sensor",
    "Status",
    "TorqueDisturbance",
    "__version__",
    "deluca_siciliano_arm",
    "paper_arm",
    "run_scenario",
    "simulate",
    "simulate_batch",
]
