"""Small sweeps (0.5-s runs) shared by the sweep tests."""

from __future__ import annotations

import numpy as np

BASE = {
    "scenario": "feasible-case1",
    "seed": 11,
    "set": {"sim.t_final": 0.5},
    "metrics": {"window": [0.1, 0.5]},
}


def small_spec(**kw) -> dict:
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    spec.update(
        {
            "samples": 3,
            "grid": {"controller.nn.gamma": [0.5, 2.0]},
            "random": {
                "arm.payload_mass": {"uniform": [0.05, 0.15]},
                "arm.flexural_rigidity": {"normal": [10.0, 1.0]},
            },
        }
    )
    spec.update(kw)
    return spec


METRIC_VARS = (
    "status",
    "message",
    "t_fail",
    "rms_e",
    "max_abs_e",
    "max_abs_u",
    "max_tip_deflection",
)


def assert_same_results(a, b) -> None:
    """Bitwise equality of every per-sample result and swept value."""
    assert list(a.data_vars) == list(b.data_vars)
    for name in a.data_vars:
        x, y = a[name].values, b[name].values
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
            assert x.tobytes() == y.tobytes(), name
        else:
            assert (x == y).all(), name
