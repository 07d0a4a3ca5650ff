"""The compiled backstepping law against a plain numpy transcription of its equations.

:func:`flexarm.control._law.update` computes the RBF vector, the estimate, the weight
norms and the weight update (28) in one pass over the centres, element by element.  Here
the same sample is written in vector form (docs/model.md, "Controllers": eqs. 14–28) with
numpy and compared for every weight rule (forward Euler; the exact rule with ξ > 0 and
with ξ = 0), for composite (γ_z > 0) and error learning, at random states.  numpy's exp
and reductions round differently, so the comparison is to round-off (1e-12 relative).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexarm.control import _law
from flexarm.control._registry import py_update
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario


@pytest.fixture(scope="module")
def case1():
    return build(load_scenario("feasible-case1"))


def reference_update(cd, arm, q, qd, yr, ydr, yddr, s):
    """eqs. (13)–(28) in vector form (rigid input gain B = M11⁻¹, no observer)."""
    n = cd.n
    P = cd.centers.shape[0]
    C = cd.C
    y = q[:n] + C @ q[n:]
    yd = qd[:n] + C @ qd[n:]
    e1 = y - yr
    x2d = -cd.k1 @ e1 + ydr
    e2 = yd - x2d
    xd = -cd.k1 @ (yd - ydr) + yddr
    B = np.linalg.inv(arm.mass_matrix(q)[:n, :n])
    z = np.concatenate([y, yd]) if cd.nn_input == _law.NNIN_Y else np.concatenate([e1, e2])
    theta = np.exp(-np.sum((cd.nn_scale * z - cd.centers) ** 2, axis=1) * cd.inv_b2)
    W = s[n : n + P * n].reshape(P, n)
    est = W.T @ theta
    v = -cd.k2 @ e2 - e1 + xd - est
    u_in = cd.k_delta @ q[n:] + cd.k_delta_dot @ qd[n:]
    u_ex = np.linalg.solve(B, v)
    u_ex = np.clip(u_ex + u_in, -cd.torque_limit, cd.torque_limit) - u_in
    zn = yd - s[:n]
    g = e2 + cd.gamma_z * zn
    if cd.adapt == _law.ADAPT_EULER:
        W_new = W + cd.Ts * cd.gamma * (np.outer(theta, g) - cd.xi * W)
        x2_new = s[:n] + cd.Ts * (est + B @ u_ex + cd.beta * zn)
    else:
        if cd.gamma * cd.xi > 0:
            a = np.exp(-cd.gamma * cd.xi * cd.Ts)
            W_new = a * W + (1 - a) / cd.xi * np.outer(theta, g)
        else:
            W_new = W + cd.Ts * cd.gamma * np.outer(theta, g)
        a = np.exp(-cd.beta * cd.Ts)
        x2_new = a * s[:n] + (1 - a) / cd.beta * (est + B @ u_ex + cd.beta * yd)
    s_new = s.copy()
    s_new[:n] = x2_new
    s_new[n : n + P * n] = W_new.ravel()
    return u_ex + u_in, est, np.linalg.norm(W, axis=0), s_new


@pytest.mark.parametrize("law", ["composite", "error"])
@pytest.mark.parametrize("rule", ["euler", "exact", "exact_xi0"])
def test_update_equals_vector_form(case1, law, rule, rng):
    arm = case1.arm
    cd = case1.controllers[law].data
    if rule != "euler":
        cd = cd._replace(adapt=_law.ADAPT_EXACT)
    if rule == "exact_xi0":
        cd = cd._replace(xi=0.0)
    assert cd.use_nn and not cd.use_dob and cd.input_gain == _law.GAIN_RIGID
    n, N, P = cd.n, arm.N, cd.centers.shape[0]
    for _ in range(20):
        q = np.concatenate([rng.uniform(-0.3, 0.3, n), rng.normal(0, 0.01, N - n)])
        qd = rng.normal(0, 0.5, N)
        yr, ydr, yddr = (rng.normal(0, 0.2, n) for _ in range(3))
        s = np.concatenate([rng.normal(0, 0.3, n), rng.normal(0, 0.5, P * n), np.zeros(n)])
        u, _ue, _ui, s_new, diag, status = py_update(cd, arm.data, q, qd, yr, ydr, yddr, s)
        assert status == 0
        u_ref, est_ref, nrm_ref, s_ref = reference_update(cd, arm, q, qd, yr, ydr, yddr, s)
        np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(diag[2 * n : 3 * n], est_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(diag[4 * n : 5 * n], nrm_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s_new, s_ref, rtol=1e-12, atol=1e-14)


def _random_sample(rng, cd, arm):
    n, N, P = cd.n, arm.N, cd.centers.shape[0]
    q = np.concatenate([rng.uniform(-0.3, 0.3, n), rng.normal(0, 0.01, N - n)])
    qd = rng.normal(0, 0.5, N)
    yr, ydr, yddr = (rng.normal(0, 0.2, n) for _ in range(3))
    s = np.concatenate([rng.normal(0, 0.3, n), rng.normal(0, 0.5, P * n), np.zeros(n)])
    return q, qd, yr, ydr, yddr, s


@pytest.mark.parametrize(
    "links, centers",
    [(1, "grid3"), (3, "grid3"), (2, "random"), (2, "grid2")],
)
def test_update_equals_vector_form_other_networks(links, centers, rng):
    """The general path (n != 2) and the direct RBF (centres that are no grid), and the
    factorised RBF on a grid other than {-1, 0, 1}, against the vector form."""
    from reference.arms import general_params

    from flexarm import FlexibleArm
    from flexarm.control import NNParams, RBFNetwork, composite_learning
    from flexarm.control.rbf import grid_centers

    arm = FlexibleArm(general_params(links, 1, damped=True))
    din = 2 * links
    if centers == "random":
        c = rng.uniform(-1.0, 1.0, (30, din))
    elif centers == "grid2":
        c = grid_centers(din, levels=(-0.5, 0.7))
    else:
        c = "grid3"
    net = RBFNetwork(n=links, centers=c, width=1.3)
    ctrl = composite_learning(
        arm,
        nn=NNParams(network=net),
        sample_period=1e-3,
        alpha=np.zeros(links),
        k1=5.0,
        k2=5.0,
        input_gain="rigid",
    )
    cd = ctrl.data
    assert (cd.grid_levels.size == 0) == (centers == "random")
    for _ in range(10):
        q, qd, yr, ydr, yddr, s = _random_sample(rng, cd, arm)
        u, _ue, _ui, s_new, diag, status = py_update(cd, arm.data, q, qd, yr, ydr, yddr, s)
        assert status == 0
        u_ref, est_ref, nrm_ref, s_ref = reference_update(cd, arm, q, qd, yr, ydr, yddr, s)
        n = links
        np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(diag[2 * n : 3 * n], est_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(diag[4 * n : 5 * n], nrm_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s_new, s_ref, rtol=1e-12, atol=1e-14)


def test_grid_rbf_equals_the_direct_rbf_to_round_off(case1, rng, figures):
    """The factorised grid RBF (the default) against the direct evaluation of the same
    centres (the law with its grid levels removed): equal to a few units in the last
    place, not bitwise (exp of a sum against a product of exps)."""
    arm = case1.arm
    cd = case1.controllers["composite"].data
    assert cd.grid_levels.shape == (4, 3)
    direct = cd._replace(grid_levels=np.zeros((0, 0)))
    worst = 0.0
    for _ in range(50):
        q, qd, yr, ydr, yddr, s = _random_sample(rng, cd, arm)
        a = py_update(cd, arm.data, q, qd, yr, ydr, yddr, s)
        b = py_update(direct, arm.data, q, qd, yr, ydr, yddr, s)
        for x, y in zip(a[:5], b[:5], strict=True):
            scale = max(np.abs(y).max(), 1e-300)
            err = np.abs(x - y).max() / scale
            assert err <= 1e-14
            worst = max(worst, err)
    figures.worst("grid RBF vs direct RBF, law outputs, max rel", worst)
