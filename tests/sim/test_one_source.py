"""The one RK4, the one Cholesky and the one forward-dynamics kernel, each written once over
a lane width (flexarm._simd rows): their arithmetic against hand calculations and
independent references, and the lane form against the scalar form, bitwise.

``tests/sim/test_lanes.py`` checks the same property end to end (whole lockstep runs
against runs alone); here each kernel is checked on its own, so that a failure names it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from numba import njit

import flexarm
from flexarm._simd import LANES
from flexarm.model import _kernels as kn
from flexarm.sim._rk4 import rk4_stage_into, rk4_update_into

SRC = Path(flexarm.__file__).parent


# --- the RK4 tableau ------------------------------------------------------------------------


@njit(cache=False)
def _matvec(A, x, out):
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit(cache=False)
def _rk4_scalar(A, x0, h, steps):
    """x' = A x by the tableau on arrays (one lane)."""
    m = x0.shape[0]
    xc, xs, acc, xn = x0.copy(), np.empty(m), np.empty(m), np.empty(m)
    k = np.empty((4, m))
    for _ in range(steps):
        _matvec(A, xc, k[0])
        for sg in range(1, 4):
            rk4_stage_into(sg, m, 0.0, h, xc, k[0], k[1], k[2], xs, acc)
            _matvec(A, xs, k[sg])
        rk4_update_into(m, h, xc, acc, k[3], xn)
        xc[:] = xn
    return xc


@njit(cache=False)
def _rk4_lanes(A, X0, h, steps):
    """The same on lane rows: slot s of B holds element s of every lane's row.  Rows
    (slots): xc 0..m, xs, acc, xn, k1..k4; X0 (LANES, m)."""
    m = X0.shape[1]
    B = np.zeros(LANES * 8 * m)
    XC, XS, ACC, XN, K1, K2, K3, K4 = 0, m, 2 * m, 3 * m, 4 * m, 5 * m, 6 * m, 7 * m
    for ln in range(LANES):
        for i in range(m):
            B[LANES * (XC + i) + ln] = X0[ln, i]
    for _ in range(steps):
        for sg in range(4):
            src = XC if sg == 0 else XS
            out = K1 + sg * m
            for ln in range(LANES):  # k = A x, lane by lane, in the scalar order
                for i in range(m):
                    acc_ = 0.0
                    for j in range(m):
                        acc_ += A[i, j] * B[LANES * (src + j) + ln]
                    B[LANES * (out + i) + ln] = acc_
            if sg < 3:
                rk4_stage_into(sg + 1, m, 0.0, h, (B, XC), (B, K1), (B, K2), (B, K3), (B, XS),
                               (B, ACC))  # fmt: skip
        rk4_update_into(m, h, (B, XC), (B, ACC), (B, K4), (B, XN))
        for i in range(m):
            for ln in range(LANES):
                B[LANES * (XC + i) + ln] = B[LANES * (XN + i) + ln]
    res = np.empty((LANES, m))
    for ln in range(LANES):
        for i in range(m):
            res[ln, i] = B[LANES * (XC + i) + ln]
    return res


def test_rk4_is_fourth_order_on_a_linear_oscillator():
    """x' = A x, A a damped oscillator: the global error at t = 1 falls 2⁴× per halving of h
    (the exact solution from the matrix exponential)."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-25.0, -0.4]])
    x0 = np.array([1.0, 0.0])
    exact = expm(A) @ x0
    errs = [np.linalg.norm(_rk4_scalar(A, x0, 1.0 / s, s) - exact) for s in (100, 200, 400, 800)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.1), orders


def test_rk4_one_step_is_the_taylor_polynomial_of_degree_four():
    """For x' = a x one RK4 step multiplies x by 1 + z + z²/2 + z³/6 + z⁴/24, z = a h."""
    a, h = -3.0, 0.1
    z = a * h
    x1 = _rk4_scalar(np.array([[a]]), np.array([2.0]), h, 1)[0]
    assert x1 == pytest.approx(2.0 * (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24), rel=1e-15)


def test_rk4_lane_form_is_bitwise_the_scalar_form():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 5))
    X0 = rng.normal(size=(LANES, 5))
    lanes = _rk4_lanes(A, X0, 0.013, 37)
    for ln in range(LANES):
        assert np.array_equal(lanes[ln], _rk4_scalar(A, X0[ln], 0.013, 37))


def test_rk4_weights_live_in_one_place():
    """No module but sim/_rk4.py writes the RK4 update weight h/6 (a second RK4 would)."""
    hits = []
    for p in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if (
                isinstance(node, ast.BinOp)
                and isinstance(node.op, ast.Div)
                and isinstance(node.right, ast.Constant)
                and node.right.value == 6.0
                and isinstance(node.left, ast.Name)
                and node.left.id in {"h", "dt", "step"}
            ):
                hits.append(f"{p.relative_to(SRC)}:{node.lineno}")
    assert hits == ["sim/_rk4.py:" + hits[0].split(":")[1]] and len(hits) == 1, hits


# --- the Cholesky factor and solve ----------------------------------------------------------


@njit(cache=False)
def _factor(M):
    L = kn.pack_lower(M)
    ok = kn.chol_factor_packed(M.shape[0], L)
    return L, ok


def _unpack(L, N):
    out = np.zeros((N, N))
    p = 0
    for i in range(N):
        out[i, : i + 1] = L[p : p + i + 1]
        p += i + 1
    return out


@pytest.mark.parametrize("N", [1, 2, 6, 9])
def test_cholesky_factor_matches_numpy_and_solves(N):
    rng = np.random.default_rng(N)
    X = rng.normal(size=(N, N))
    M = X @ X.T + N * np.eye(N)
    L, ok = _factor(M)
    assert ok == 1.0
    Lf = _unpack(L, N)
    np.testing.assert_allclose(Lf, np.linalg.cholesky(M), rtol=1e-13, atol=1e-13)
    b = rng.normal(size=N)
    x, ok2 = kn.cholesky_solve(M, b)
    assert ok2
    np.testing.assert_allclose(M @ x, b, rtol=1e-12, atol=1e-12)


def test_cholesky_reports_an_indefinite_matrix_with_nan():
    M = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and −1
    L, ok = _factor(M)
    assert ok == 0.0 and np.isnan(L[2])
    x, ok2 = kn.cholesky_solve(M, np.ones(2))
    assert not ok2 and np.all(np.isnan(x))


# --- the forward-dynamics kernel ------------------------------------------------------------


@pytest.mark.parametrize("modes", [1, 2, 3])
def test_fast_kernel_solves_the_dense_equation_of_motion(modes):
    """fd_rows (through forward_dynamics_fast_ws) against the dense model: M(q) q̈ equals
    [τ; 0] − S(q, q̇) − D q̇ − K q, to round-off."""
    from flexarm.experiments.runner import build_arm
    from flexarm.experiments.scenario import load_scenario

    d = build_arm(load_scenario("feasible-case1", {"arm.n_modes": modes})).data
    rng = np.random.default_rng(modes)
    for _ in range(20):
        q = rng.normal(size=d.N) * np.r_[np.ones(d.n), 0.01 * np.ones(d.N - d.n)]
        qd = rng.normal(size=d.N)
        tau = rng.normal(size=d.n)
        qdd = np.empty(d.N)
        ok = kn.forward_dynamics_fast_ws(
            q, qd, tau, d.n, d.ang, d.lp_r, d.lp_c, d.K, d.D, kn.fd_workspace(d), qdd
        )
        assert ok
        lhs = kn.mass_matrix(q, d) @ qdd
        rhs = kn.generalized_rhs(q, qd, tau, d)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-10 * np.abs(rhs).max())
