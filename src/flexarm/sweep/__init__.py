"""Monte Carlo and design sweeps over scenario keys (``flexarm sweep``).

``run_sweep(spec, out=..., workers=..., scheduler=..., resume=...)`` expands a sweep file
(grid × random draws), runs every sample's closed loops on the batch core (threads on all
cores, or chunks on a Dask cluster), writes chunk results as they finish, and returns an
``xarray.Dataset``; see ``docs/sweeps.md``.
"""

from .engine import SweepIncomplete, evaluate_samples, replay_sample, run_sweep
from .report import claim_summary, wilson
from .spec import SweepSpec, builtin_studies, load_sweep, parse_sweep

__all__ = [
    "SweepIncomplete",
    "SweepSpec",
    "builtin_studies",
    "claim_summary",
    "evaluate_samples",
    "load_sweep",
    "parse_sweep",
    "replay_sample",
    "run_sweep",
    "wilson",
]
