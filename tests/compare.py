"""Bitwise comparison of two SimulationResults (stepping, batching, lockstep groups and
tabulating all run the same compiled arithmetic, so anything short of equality is a bug)."""

from __future__ import annotations

import numpy as np

SIGS = ("q", "qdot", "u", "u_ex", "u_in", "y_ref", "ydot_ref", "f_d", "time")


def same(a, b) -> None:
    """Every signal, every diagnostic (NaN equal to NaN), the status, message, failing
    component, t_fail and last state of ``a`` and ``b`` are identical."""
    for s in SIGS:
        assert np.array_equal(getattr(a, s), getattr(b, s), equal_nan=True), s
    assert a.diagnostics.keys() == b.diagnostics.keys()
    for k in a.diagnostics:
        assert np.array_equal(a.diagnostics[k], b.diagnostics[k], equal_nan=True), k
    assert (a.status, a.message, a.fail_component) == (b.status, b.message, b.fail_component)
    assert a.t_fail == b.t_fail
    assert np.array_equal(a.last_state, b.last_state)
