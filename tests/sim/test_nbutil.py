"""Views without a reference count (flexarm._nbutil) and the memory safety of the loop
that uses them."""

from __future__ import annotations

import gc
from typing import NamedTuple

import numpy as np
from numba import njit

import flexarm
from flexarm._nbutil import raw, uncounted
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario


class _Rec(NamedTuple):
    n: int
    a: np.ndarray
    b: np.ndarray
    x: float


@njit
def _write_through_raw(a):
    r = raw(a)
    r[1, 2] = -7.0
    return r.shape, r[0, 1]


@njit
def _read_uncounted(rec):
    u = uncounted(rec)
    u.b[0] = 3.0
    return u.n + u.a.sum() + u.x


def test_raw_is_a_view_of_the_same_memory():
    a = np.arange(12.0).reshape(3, 4)
    shape, v = _write_through_raw(a)
    assert shape == (3, 4) and v == 1.0 and a[1, 2] == -7.0


def test_uncounted_record_keeps_its_values_and_memory():
    rec = _Rec(2, np.arange(3.0), np.zeros(2), 0.5)
    assert _read_uncounted(rec) == 2 + 3.0 + 0.5
    assert rec.b[0] == 3.0


def test_loop_results_own_their_memory():
    """The compiled loop hands back owned arrays (never a view of a buffer it frees):
    results stay bitwise the same after the loop is gone and the memory is reused."""
    sc = build(load_scenario("feasible-case1"))
    c = sc.controllers["composite"]

    def run():
        loop = flexarm.ClosedLoop(sc.arm, c, sc.reference, dt=0.001)
        loop.step(150)
        st = loop.state
        return loop.result(), st

    r1, st1 = run()
    keep = (r1.q.copy(), r1.u.copy(), st1.q.copy(), np.asarray(st1.controller).copy())
    gc.collect()
    junk = [np.full(4096, 1e300) for _ in range(200)]  # reuse freed memory
    r2, st2 = run()
    del junk
    for a, b in zip(keep, (r1.q, r1.u, st1.q, np.asarray(st1.controller)), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(r1.q, r2.q) and np.array_equal(st1.controller, st2.controller)
