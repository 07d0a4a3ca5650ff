"""The one classical RK4 of flexarm, written once over a lane width.

Every fixed-step integration in flexarm (the simulation loop's sample interval, its
general-arm path, the lockstep lanes, the rig's plant) takes its stage
inputs and its update from the two functions here, on rows of :mod:`flexarm._simd` (a 1-D
float64 array for one run, a lane row ``(B, slot)`` for eight in lockstep).  The drivers
own only what differs between them: where the stage derivatives come from and what
happens when a stage fails.

With stage derivatives k1..k4 at the nodes c = (0, ½, ½, 1), a step of length h is
x⁺ = x + (h/6)·(((k1 + 2 k2) + 2 k3) + k4), the sum accumulated in that order while the
stages are formed.  Stage s = 1, 2, 3 takes its input x + a_s·h·k_s with a = (½, ½, 1),
evaluated as x + (a·h)·k (the product a·h first).
"""

from __future__ import annotations

from numba import njit

from .._simd import at, put


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def rk4_stage_into(sg, m, ts, h, xc, k1, k2, k3, xs, acc):
    """The input state of RK4 stage ``sg`` (1, 2 or 3) of the step from (ts, xc) into
    ``xs``, the stage sum so far into ``acc`` (k1 + 2 k2 at stage 2, + 2 k3 at stage 3);
    returns the stage's time.  ``m`` elements; k2 (k3) is read from stage 2 (3) on."""
    if sg == 1:
        for i in range(m):
            put(xs, i, at(xc, i) + 0.5 * h * at(k1, i))
        return ts + 0.5 * h
    if sg == 2:
        for i in range(m):
            k2i = at(k2, i)
            put(xs, i, at(xc, i) + 0.5 * h * k2i)
            put(acc, i, at(k1, i) + 2.0 * k2i)
        return ts + 0.5 * h
    for i in range(m):
        k3i = at(k3, i)
        put(xs, i, at(xc, i) + h * k3i)
        put(acc, i, at(acc, i) + 2.0 * k3i)
    return ts + h


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def rk4_update_into(m, h, xc, acc, k4, xn):
    """The end of the RK4 step: xn = xc + (h/6)·(acc + k4), ``acc`` the stage sum of
    :func:`rk4_stage_into` after stage 3."""
    for i in range(m):
        put(xn, i, at(xc, i) + (h / 6.0) * (at(acc, i) + at(k4, i)))
