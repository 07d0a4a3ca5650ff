"""The allocation-free forward dynamics ``forward_dynamics_fast_ws`` (issue 6).

It must give the q̈ of the original ``forward_dynamics_fast`` to round-off on random
states (1x1, 2x2, 2x3 and 3x3 arms), whatever the workspace held before, and report a
mass matrix that is not positive definite the same way (False, and NaN rather than
numbers).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference.arms import general_params, random_state

import flexarm
from flexarm.model import _kernels as kn

ARMS = {
    "1x1": lambda: general_params(1, 1, damped=True),
    "2x2 paper": lambda: flexarm.paper_arm(n_modes=2, damping_ratio=0.02),
    "2x3": lambda: general_params(2, 3, damped=True),
    "3x3": lambda: general_params(3, 3, damped=True),
}


def _old(q, qd, tau, d):
    return kn.forward_dynamics_fast(
        q, qd, tau, d.n, d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk, d.K, d.D
    )


def _new(q, qd, tau, d, ws, qdd):
    return kn.forward_dynamics_fast_ws(q, qd, tau, d.n, d.ang, d.lp_r, d.lp_c, d.K, d.D, ws, qdd)


@pytest.mark.parametrize("name", ARMS)
def test_ws_kernel_equals_original(name, rng, figures):
    arm = flexarm.FlexibleArm(ARMS[name]())
    d = arm.data
    assert d.fast and d.gravity == 0.0
    ws = kn.fd_workspace(d)
    assert ws.shape == (kn.fd_workspace_size(d.N, d.ang.shape[0]),)
    worst = 0.0
    for _ in range(200):
        q, qd = random_state(arm, rng)
        qd = qd * rng.uniform(0.1, 10.0)  # fast and slow motions
        tau = rng.normal(0.0, 2.0, arm.n)
        ref, ok_ref = _old(q, qd, tau, d)
        ws[:] = rng.normal(size=ws.size) * 1e6  # the workspace's content must not matter
        qdd = np.full(arm.N, np.nan)
        ok = _new(q, qd, tau, d, ws, qdd)
        assert ok and ok_ref
        err = np.abs(qdd - ref).max() / np.abs(ref).max()
        assert err <= 1e-13
        worst = max(worst, err)
        # and agrees with the generic path and the public API
        np.testing.assert_allclose(
            qdd, arm.forward_dynamics(q, qd, tau), rtol=0, atol=1e-12 * np.abs(ref).max()
        )
    figures.worst("forward_dynamics_fast_ws vs forward_dynamics_fast, max rel", worst, where=name)


def test_ws_kernel_output_into_a_view(rng):
    """q̈ may be written into part of a larger vector (an RK4 stage [q̇; q̈])."""
    arm = flexarm.FlexibleArm(ARMS["2x2 paper"]())
    d = arm.data
    q, qd = random_state(arm, rng)
    tau = rng.normal(size=arm.n)
    ref, _ = _old(q, qd, tau, d)
    x = np.concatenate([q, qd])
    k = np.full(2 * arm.N, -7.0)
    assert _new(x[: arm.N], x[arm.N :], tau, d, kn.fd_workspace(d), k[arm.N :])
    np.testing.assert_allclose(k[arm.N :], ref, rtol=1e-13, atol=0)
    np.testing.assert_array_equal(k[: arm.N], -7.0)  # nothing written outside qdd
    np.testing.assert_array_equal(x, np.concatenate([q, qd]))  # inputs untouched


def test_ws_kernel_not_positive_definite():
    """Far outside the first-order model's range M(q) is indefinite: False and NaN."""
    arm = flexarm.FlexibleArm(ARMS["2x2 paper"]())
    d = arm.data
    found = 0
    for scale in (1.0, 3.0, 10.0, 30.0, 100.0):
        q = np.zeros(arm.N)
        q[1] = 2.0
        q[arm.n :] = scale * np.array([1.0, -1.0, 1.0, -1.0])
        qd = np.ones(arm.N)
        tau = np.ones(arm.n)
        ref, ok_ref = _old(q, qd, tau, d)
        qdd = np.zeros(arm.N)
        ok = _new(q, qd, tau, d, kn.fd_workspace(d), qdd)
        assert ok == ok_ref
        if ok:
            np.testing.assert_allclose(qdd, ref, rtol=1e-11)
        else:
            found += 1
            assert np.isnan(qdd).all()
    assert found > 0  # the branch was reached


SIZED = {
    "1x1": ARMS["1x1"],
    "2x1": lambda: general_params(2, 1, damped=True),
    "2x2 paper": ARMS["2x2 paper"],
    "2x3": ARMS["2x3"],
    "3x3": ARMS["3x3"],
}


def _core(fn, q, qd, tau, d, ws, qdd):
    parts = kn.fd_split(ws, d.N, d.ang.shape[0])
    return fn(q, qd, tau, d.n, d.ang, d.lp_r, d.lp_c, d.K, d.D, *parts, qdd)


@pytest.mark.parametrize("name", SIZED)
def test_sized_kernel_is_bitwise_the_general_one(name, rng):
    """fd_core_sized (constant sizes for 2 x 2 and 2 x 1 arms, the general body otherwise)
    makes the same operations in the same order as fd_core: bitwise the same q̈, also
    where M is not positive definite (False and NaN)."""
    arm = flexarm.FlexibleArm(SIZED[name]())
    d = arm.data
    ws = kn.fd_workspace(d)
    for i in range(100):
        q, qd = random_state(arm, rng)
        if i % 10 == 9:  # far outside the model's range: M may be indefinite
            q[arm.n :] *= 300.0
        tau = rng.normal(0.0, 2.0, arm.n)
        a, b = np.zeros(arm.N), np.zeros(arm.N)
        ok_a = _core(kn.fd_core, q, qd, tau, d, ws, a)
        ok_b = _core(kn.fd_core_sized, q, qd, tau, d, ws, b)
        assert ok_a == ok_b
        np.testing.assert_array_equal(a, b)


def test_sized_kernel_reaches_the_indefinite_branch():
    arm = flexarm.FlexibleArm(ARMS["2x2 paper"]())
    d = arm.data
    q = np.zeros(arm.N)
    q[1] = 2.0
    q[arm.n :] = 100.0 * np.array([1.0, -1.0, 1.0, -1.0])
    qdd = np.zeros(arm.N)
    assert not _core(kn.fd_core_sized, q, np.ones(arm.N), np.ones(2), d, kn.fd_workspace(d), qdd)
    assert np.isnan(qdd).all()
