"""Validation on a real rig: the Quanser 2-DOF serial flexible link (2DSFL).

Data loading (:mod:`.data`), the rig as flexarm parameters (:mod:`.presets`), the
hardware the model lacked (drive, hub friction, sensors) and the recorded controllers in a
compiled closed loop (:mod:`._loop`, :mod:`.controllers`), replay and metrics
(:mod:`.replay`) and output-error identification (:mod:`.identify`).
"""

from .data import RigDataError, Run, data_dir, list_runs, load_run
from .presets import RigParams, quanser_stage1, quanser_two_stage

__all__ = [
    "RigDataError",
    "RigParams",
    "Run",
    "data_dir",
    "list_runs",
    "load_run",
    "quanser_stage1",
    "quanser_two_stage",
]
