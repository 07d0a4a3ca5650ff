"""The allocation-free helpers of the compiled laws against the plain helpers they replace.

The fused law update (:func:`flexarm.control._law.update`) promises results bitwise equal
to the vector form (``mv``, ``inverse_small``, ``kn.joint_block``, ``kn.cholesky_solve``,
``ref_eval``); these checks hold each replacement to that, including the sign of zeros,
the pivoting branches and the failure flags.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm.control import _law
from flexarm.control.reference import (
    SinusoidalReference,
    TabulatedReference,
    ref_eval,
    ref_eval_into,
)
from flexarm.model import _kernels as kn


def same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return (
        a.shape == b.shape
        and np.array_equal(a, b, equal_nan=True)
        and np.array_equal(np.signbit(a), np.signbit(b))
    )


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def _matrices():
    rng = np.random.default_rng(3)
    mats = [rng.normal(size=(2, 2)) for _ in range(200)]
    mats += [
        np.array([[1e-3, 2.0], [3.0, 4.0]]),  # pivot swap in column 0
        np.array([[2.0, 0.0], [0.0, 3.0]]),  # f == 0 in both columns
        np.array([[-2.0, 0.0], [1.0, -3.0]]),  # negative pivots: signed zeros
        np.array([[1.0, 2.0], [2.0, 4.0]]),  # singular
        np.array([[1.0, 1.0], [1.0, 1.0 + 1e-15]]),  # below the pivot tolerance
        np.zeros((2, 2)),
        np.array([[np.nan, 1.0], [0.0, 1.0]]),
        np.array([[np.inf, 1.0], [0.0, 1.0]]),
        np.array([[0.0, 1.0], [1.0, 0.0]]),
    ]
    return mats


def test_inv2_is_inverse_small_bitwise():
    for A in _matrices():
        ref, ok_ref = _law.inverse_small(A.copy())
        *vals, ok = _law._inv2(A[0, 0], A[0, 1], A[1, 0], A[1, 1])
        assert ok == ok_ref, A
        if ok:
            assert same(np.array(vals).reshape(2, 2), ref), A


def test_joint_block_and_gain_are_the_kernels_bitwise(arm):
    rng = np.random.default_rng(4)
    n, N = arm.n, arm.N
    C = rng.normal(size=(n, N - n))
    slow = arm.data._replace(fast=False)
    for _ in range(50):
        q = np.concatenate([rng.uniform(-4, 4, n), rng.normal(0, 0.05, N - n)])
        out = np.full(n * n + 1, 7.0)
        _law._joint_block_into(q, arm.data, out, 1)
        assert same(out[1:].reshape(n, n), kn.joint_block(q, arm.data))
        for d in (arm.data, slow):
            for mode in (_law.GAIN_IO, _law.GAIN_RIGID):
                B, ok = _law.input_gain(mode, C, d, q)
                got = np.zeros(n * n)
                assert _law._gain_into(mode, C, d, q, got, 0) == ok
                assert ok
                assert same(got.reshape(n, n), B)


def test_gain_reports_a_mass_matrix_that_is_not_pd(arm):
    n, N = arm.n, arm.N
    # a made-up rotational inertia that makes M indefinite (generic kernel, M += m_rot)
    bad = arm.data._replace(fast=False, m_rot=-1e3 * np.eye(N))
    q = np.zeros(N)
    C = np.zeros((n, N - n))
    _B, ok = _law.input_gain(_law.GAIN_IO, C, bad, q)
    assert not ok
    assert not _law._gain_into(_law.GAIN_IO, C, bad, q, np.zeros(n * n), 0)


def test_ref_eval_into_is_ref_eval():
    out = np.empty((3, 2))
    sin = SinusoidalReference(amplitude=(-1.0, 0.3), frequency=(1.0, 0.7), phase=(0.1, -2.0))
    tab = TabulatedReference.from_function(sin, sample_period=0.01, n_samples=21)
    for r in (sin.data(), tab.data()):
        for k in (0, 3, 20):
            t = k * 0.01
            ref_eval_into(r, k, t, out)
            for j, a in enumerate(ref_eval(r, k, t)):
                assert same(out[j], a)
