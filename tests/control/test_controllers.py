"""Built-in controllers with hand-made inputs (docs/verification.md L5.21, L5.24; docs/model.md §8, §10).

Every check here calls ``update`` directly: no simulator, no integrator.  The law is
recomputed independently in numpy (``reference_law``) from the spec's equations, with B
from ``numpy.linalg.inv(M)`` and C from the mode tip values, and the "exact" adaptation
rule from ``scipy.linalg.expm`` of the held-input linear ODE (not from closed forms).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

import flexarm
from flexarm.control import (
    BuiltinController,
    Controller,
    InternalGains,
    JointPD,
    NNParams,
    RBFNetwork,
    SinusoidalReference,
    composite_learning,
    error_learning,
    grid_centers,
    place_internal_poles,
)

ALPHA = (0.9, 0.81)
#: the law is a few O(N³) solves on M (cond ~1e3 here) and sums of O(1) terms:
#: independent numpy evaluation agrees to round-off amplified by cond(B)
LAW_RTOL = 1e-10


@pytest.fixture(scope="module")
def arm():
    return flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))


def literal_case1(arm, **kw):
    base = dict(
        sample_period=0.01,
        alpha=ALPHA,
        k1=[6.0, 60.0],
        k2=[1.0, 30.0],
        internal=InternalGains.printed(),
    )
    base.update(kw)
    return composite_learning(arm, **base)


# --------------------------------------------------------------- reference law
def output_matrix(arm, alpha):
    """C_i = (α_i / l_i) [φ_i1(l_i) ... φ_im(l_i)] (docs/model.md §5), built from the mode tip values."""
    n, N = arm.n, arm.N
    C = np.zeros((n, N - n))
    col = 0
    for i, md in enumerate(arm.modes):
        m = md.n_modes
        C[i, col : col + m] = alpha[i] / arm.params.links[i].length * np.asarray(md.tip_value)
        col += m
    return C


def input_gain(arm, q, alpha, kind):
    n = arm.n
    M = arm.mass_matrix(q)
    if kind == "rigid":
        return np.linalg.inv(M[:n, :n])
    H = np.linalg.inv(M)
    C = output_matrix(arm, alpha)
    return H[:n, :n] + C @ H[n:, :n]


def held_affine(A, b, x0, Ts):
    """x(Ts) for x' = A x + b with b held: expm of the augmented matrix."""
    A = np.atleast_2d(A)
    k = A.shape[0]
    Maug = np.zeros((k + 1, k + 1))
    Maug[:k, :k] = A
    Maug[:k, k] = b
    E = scipy.linalg.expm(Maug * Ts)
    return E[:k, :k] @ x0 + E[:k, k]


def held_scalar(a, Ts):
    """(φ, ψ) with x(Ts) = φ x0 + ψ b for x' = a x + b, b held (from expm, any a incl. 0)."""
    E = scipy.linalg.expm(np.array([[a, 1.0], [0.0, 0.0]]) * Ts)
    return E[0, 0], E[0, 1]


def reference_law(ctrl: BuiltinController, arm, q, qd, ref, s):
    """Independent evaluation of docs/model.md §8, §10 (eqs. 12–13, 14–19, 22–28, 39–42)."""
    n, _N = arm.n, arm.N
    Ts = ctrl.sample_period
    yr, ydr, yddr = (np.asarray(r, float) for r in ref)
    C = output_matrix(arm, ctrl.alpha)
    y = q[:n] + C @ q[n:]
    yd = qd[:n] + C @ qd[n:]
    k1, k2 = ctrl.k1, ctrl.k2
    e1 = y - yr
    x2d = -k1 @ e1 + ydr
    e2 = yd - x2d
    x2d_dot = -k1 @ (yd - ydr) + yddr
    B = input_gain(arm, q, ctrl.alpha, ctrl.input_gain)
    u_in = ctrl.internal.k_delta @ q[n:] + ctrl.internal.k_delta_dot @ qd[n:]
    nn = ctrl.nn
    P = nn.network.size if nn is not None else 0
    x2h, W, Z = s[:n], s[n : n + P * n].reshape(P, n), s[n + P * n :]
    v = -k2 @ e2 - e1 + x2d_dot
    est = np.zeros(n)
    if nn is not None:
        net = nn.network
        z = np.concatenate([y, yd]) if net.input == "y_ydot" else np.concatenate([e1, e2])
        zbar = np.asarray(net.scale) * z
        th = np.exp(-np.sum((zbar[None, :] - net.centers) ** 2, axis=1) / net.width**2)
        est = W.T @ th
        v = v - est
    dhat = np.zeros(n)
    if ctrl.compensation == "observer":
        dhat = Z + ctrl.k_d2 @ e2
        v = v - dhat
    u_ex = np.linalg.solve(B, v)
    # saturation of the total torque, the cut attributed to u_ex; the estimators below see
    # the applied u_ex (see test_estimators_use_the_applied_input_under_saturation)
    lim = ctrl.torque_limit
    u = u_ex + u_in
    if np.isfinite(lim):
        u = np.clip(u, -lim, lim)
        u_ex = u - u_in
    s_new = s.copy()
    if nn is not None:
        zN = yd - x2h
        g = e2 + nn.gamma_z * zN
        if ctrl.adaptation == "euler":
            x2h_new = x2h + Ts * (est + B @ u_ex + nn.beta * zN)
            W_new = W + Ts * nn.gamma * (np.outer(th, g) - nn.xi * W)
        else:
            # scalar held-input solutions x(Ts) = φ x0 + ψ b of x' = a x + b, from expm
            # x̂2' = −β x̂2 + (ω̂ᵀϑ + B u_ex + β ẏ);  ω̂' = −γξ ω̂ + γ ϑ gᵀ
            phi, psi = held_scalar(-nn.beta, Ts)
            x2h_new = phi * x2h + psi * (est + B @ u_ex + nn.beta * yd)
            phi, psi = held_scalar(-nn.gamma * nn.xi, Ts)
            W_new = phi * W + psi * nn.gamma * np.outer(th, g)
        s_new[:n] = x2h_new
        s_new[n : n + P * n] = W_new.reshape(-1)
    if ctrl.compensation == "observer":
        Kd = ctrl.k_d2
        forcing = B @ u_ex + Kd @ e2 - x2d_dot
        if ctrl.adaptation == "euler":
            Z_new = Z - Ts * Kd @ (Z + forcing)
        else:
            Z_new = held_affine(-Kd, -Kd @ forcing, Z, Ts)
        s_new[n + P * n :] = Z_new
    return u, u_ex, u_in, s_new, B, est, dhat


def random_state(arm, rng, ctrl):
    n, N = arm.n, arm.N
    q = np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.01, 0.01, N - n)])
    qd = np.concatenate([rng.uniform(-2, 2, n), rng.uniform(-0.1, 0.1, N - n)])
    ref = (rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n))
    s = ctrl.init_state(0.0, q, qd, ref)
    s = s + rng.normal(scale=0.3, size=s.shape)  # x̂2, ω̂, Ẑ all nonzero
    return q, qd, ref, s


def assert_close(actual, expected, rtol=LAW_RTOL, what=""):
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(1.0, float(np.abs(expected).max()))
    err = float(np.abs(actual - expected).max()) / scale
    assert err <= rtol, f"{what}: relative error {err:.3g} > {rtol:g}"
    return err


# ------------------------------------------------------------ first sample
@pytest.mark.parametrize("input_gain", ["io", "rigid"])
def test_first_sample_of_literal_case1(arm, input_gain):
    """u(0) = B(q0)⁻¹ ÿ_r(0) + u_in(q0) at q0 = (y_r(0), 0), q̇ = 0, ω̂ = 0 (e1 = e2 = 0)."""
    ctrl = literal_case1(arm, input_gain=input_gain)
    ref = SinusoidalReference.paper(2)
    r0 = ref(0.0)
    assert np.array_equal(r0[0], [-1.0, -1.0]) and np.array_equal(r0[1], [0.0, 0.0])
    np.testing.assert_allclose(r0[2], [4 * np.pi**2] * 2, rtol=1e-15)
    q0 = np.zeros(arm.N)
    q0[:2] = r0[0]
    qd0 = np.zeros(arm.N)
    s0 = ctrl.init_state(0.0, q0, qd0, r0)
    u, _s1, diag = ctrl.update(0.0, s0, q0, qd0, r0)
    M = arm.mass_matrix(q0)
    if input_gain == "io":
        H = np.linalg.inv(M)
        B = H[:2, :2] + output_matrix(arm, ALPHA) @ H[2:, :2]
        _, B_io = arm.io_terms(q0, qd0, ALPHA)
        np.testing.assert_allclose(B, B_io, rtol=1e-12, atol=1e-12 * np.abs(B).max())
    else:
        B = np.linalg.inv(M[:2, :2])
    u_in = InternalGains.printed().k_delta @ q0[2:] + InternalGains.printed().k_delta_dot @ qd0[2:]
    expected = np.linalg.solve(B, r0[2]) + u_in
    np.testing.assert_allclose(u, expected, rtol=1e-12)
    np.testing.assert_allclose(diag["B"], B, rtol=1e-12, atol=1e-12 * np.abs(B).max())
    np.testing.assert_array_equal(diag["u_in"], np.zeros(2))
    np.testing.assert_allclose(diag["u_ex"], expected, rtol=1e-12)


def test_first_sample_through_simulate(arm):
    """The simulator applies that same first sample (compiled loop)."""
    from flexarm.sim import simulate

    ctrl = literal_case1(arm)
    res = simulate(arm, ctrl, SinusoidalReference.paper(2), t_final=0.01, dt=0.001)
    q0 = np.zeros(arm.N)
    q0[:2] = -1.0
    _, B = arm.io_terms(q0, np.zeros(arm.N), ALPHA)
    np.testing.assert_allclose(res.u[0], np.linalg.solve(B, [4 * np.pi**2] * 2), rtol=1e-11)


def test_init_state_layout(arm):
    """x̂2(0) = ẏ(0), ω̂(0) = 0, Ẑ(0) = 0; layout [x̂2 | ω̂ (P·n) | Ẑ]."""
    ctrl = literal_case1(arm)
    rng = np.random.default_rng(7)
    q = rng.normal(scale=0.01, size=arm.N)
    qd = rng.normal(size=arm.N)
    s = ctrl.init_state(0.0, q, qd, None)
    P = ctrl.nn.network.size
    assert P == 81
    assert s.shape == (2 + 81 * 2 + 2,)
    C = output_matrix(arm, ALPHA)
    np.testing.assert_allclose(s[:2], qd[:2] + C @ qd[2:], rtol=1e-14)
    assert not np.any(s[2:])


# ---------------------------------------------------- the law, independently
CONFIGS = {
    "composite-io-euler": dict(compensation="nn", input_gain="io", adaptation="euler"),
    "composite-rigid-exact": dict(compensation="nn", input_gain="rigid", adaptation="exact"),
    "composite-e1e2-xi0-exact": dict(
        compensation="nn",
        input_gain="io",
        adaptation="exact",
        nn=NNParams(xi=0.0, network=RBFNetwork(n=2, input="e1_e2")),
    ),
    "error-learning": dict(
        compensation="nn",
        input_gain="rigid",
        adaptation="euler",
        nn=NNParams(gamma_z=0.0, gamma=3.0, beta=4.0),
    ),
    "observer-io-euler": dict(
        compensation="observer", input_gain="io", adaptation="euler", k_d2=[[5.0, 1.0], [1.0, 7.0]]
    ),
    "observer-rigid-exact": dict(
        compensation="observer", input_gain="rigid", adaptation="exact", k_d2=[5.0, 30.0]
    ),
    "none-continuous-uin": dict(compensation="none", input_gain="io", u_in="continuous"),
    "observer-saturated": dict(
        compensation="observer", input_gain="rigid", k_d2=[5.0, 5.0], torque_limit=0.5
    ),
}


def make(arm, cfg):
    cfg = dict(cfg)
    if cfg.get("compensation") == "nn" and "nn" not in cfg:
        cfg["nn"] = NNParams()
    return BuiltinController(
        arm,
        sample_period=0.004,
        alpha=ALPHA,
        k1=[[6.0, 1.0], [1.0, 3.0]],
        k2=[2.0, 30.0],
        internal=InternalGains.printed(),
        **cfg,
    )


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_law_matches_independent_evaluation(arm, name, figures, rng):
    ctrl = make(arm, CONFIGS[name])
    worst = 0.0
    for _ in range(25):
        q, qd, ref, s = random_state(arm, rng, ctrl)
        u, s_new, diag = ctrl.update(0.3, s, q, qd, ref)
        u_r, uex_r, uin_r, s_r, B_r, est_r, dhat_r = reference_law(ctrl, arm, q, qd, ref, s)
        worst = max(worst, assert_close(u, u_r, what="u"))
        assert_close(diag["u_ex"], uex_r, what="u_ex")
        assert_close(diag["u_in"], uin_r, what="u_in")
        assert_close(diag["B"], B_r, what="B")
        assert_close(diag["nn_estimate"], est_r, what="ω̂ᵀϑ")
        assert_close(diag["observer_estimate"], dhat_r, what="D̂")
        worst = max(worst, assert_close(s_new, s_r, what="new state"))
        if np.isfinite(ctrl.torque_limit):
            assert np.all(np.abs(u) <= ctrl.torque_limit * (1 + 1e-15))
    figures.worst("controller law vs independent numpy (relative)", worst, where=name)


def test_estimators_use_the_applied_input_under_saturation(arm):
    """With saturation active, Ẑ and x̂2 advance with B·(applied u_ex), as the plant sees it."""
    ctrl = make(arm, CONFIGS["observer-saturated"])
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(10):
        q, qd, ref, s = random_state(arm, rng, ctrl)
        u, s_new, diag = ctrl.update(0.0, s, q, qd, ref)
        if np.all(np.abs(u) < ctrl.torque_limit):
            continue
        hits += 1
        B = diag["B"]
        C = output_matrix(arm, ALPHA)
        yd = qd[:2] + C @ qd[2:]
        y = q[:2] + C @ q[2:]
        e2 = yd - (-ctrl.k1 @ (y - ref[0]) + ref[1])
        x2d_dot = -ctrl.k1 @ (yd - ref[1]) + ref[2]
        Z = s[2:]
        Z_applied = Z - ctrl.sample_period * ctrl.k_d2 @ (
            Z + B @ diag["u_ex"] + ctrl.k_d2 @ e2 - x2d_dot
        )
        np.testing.assert_allclose(s_new[2:], Z_applied, rtol=1e-10)
    assert hits > 0


def _saturated_samples(arm, seed=11, count=20):
    ctrl = make(arm, CONFIGS["observer-saturated"])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q, qd, ref, s = random_state(arm, rng, ctrl)
        u, _, diag = ctrl.update(0.0, s, q, qd, ref)
        out.append((u, diag))
    return out


def test_torque_limit_saturates_total_torque(arm):
    """|u_i| <= torque_limit (to one ulp) and u = u_ex + u_in with the cut in u_ex."""
    samples = _saturated_samples(arm)
    saturated = 0
    for u, diag in samples:
        assert np.all(np.abs(u) <= np.nextafter(0.5, 1.0))
        np.testing.assert_allclose(u, diag["u_ex"] + diag["u_in"], rtol=0, atol=1e-15)
        saturated += int(np.any(np.abs(np.abs(u) - 0.5) <= 1e-15))
    assert saturated > 0


def test_torque_limit_is_never_exceeded(arm):
    for u, _ in _saturated_samples(arm):
        assert np.all(np.abs(u) <= 0.5)


def test_joint_pd_law(arm):
    pd = JointPD(
        arm,
        sample_period=0.002,
        kp=[[4.0, 1.0], [1.0, 3.0]],
        kd=[0.5, 0.2],
        internal=InternalGains.printed(),
    )
    rng = np.random.default_rng(5)
    q, qd, ref, _ = random_state(arm, rng, pd)
    s = pd.init_state(0.0, q, qd, ref)
    u, s_new, _diag = pd.update(0.0, s, q, qd, ref)
    u_ex = pd.kp @ (ref[0] - q[:2]) + pd.kd @ (ref[1] - qd[:2])
    u_in = InternalGains.printed().k_delta @ q[2:] + InternalGains.printed().k_delta_dot @ qd[2:]
    np.testing.assert_allclose(u, u_ex + u_in, rtol=1e-13)
    np.testing.assert_array_equal(s_new, s)


# ------------------------------------------------------------------ hygiene
def test_update_does_not_mutate_its_inputs(arm):
    for name in ("composite-io-euler", "observer-rigid-exact"):
        ctrl = make(arm, CONFIGS[name])
        rng = np.random.default_rng(2)
        q, qd, ref, s = random_state(arm, rng, ctrl)
        copies = [a.copy() for a in (q, qd, s, *ref)]
        u, s_new, diag = ctrl.update(0.0, s, q, qd, ref)
        for a, b in zip((q, qd, s, *ref), copies, strict=True):
            assert np.array_equal(a, b)
        assert s_new is not s and not np.shares_memory(s_new, s)
        # the returned arrays are fresh: writing to them changes nothing in the next call
        u2, s_new2, _ = ctrl.update(0.0, s, q, qd, ref)
        u[:] = np.nan
        s_new[:] = np.nan
        for v in diag.values():
            v[...] = np.nan
        u3, s_new3, _ = ctrl.update(0.0, s, q, qd, ref)
        assert np.array_equal(u2, u3) and np.array_equal(s_new2, s_new3)


def _rollout(ctrl, arm, seed, steps=30, other=None):
    """Feed a hand-made input sequence; interleave calls of ``other`` if given."""
    rng = np.random.default_rng(seed)
    q, qd, _, _ = random_state(arm, rng, ctrl)
    s = ctrl.init_state(0.0, q, qd, None)
    so = other.init_state(0.0, q, qd, None) if other is not None else None
    us = []
    for k in range(steps):
        t = k * ctrl.sample_period
        ref = (
            np.array([0.2 * np.sin(t), -0.1]),
            np.array([0.2 * np.cos(t), 0.0]),
            np.array([-0.2 * np.sin(t), 0.0]),
        )
        q = q + 0.01 * qd
        qd = qd + 0.01 * rng.normal(size=qd.shape)
        u, s, _ = ctrl.update(t, s, q, qd, ref)
        us.append(np.concatenate([u, s]))
        if other is not None:
            _, so, _ = other.update(t, so, q + 0.3, 2 * qd, ref)
    return np.array(us)


def test_two_instances_do_not_interact(arm):
    a = make(arm, CONFIGS["composite-io-euler"])
    b = make(arm, CONFIGS["composite-io-euler"] | {"nn": NNParams(gamma=7.0)})
    c = make(arm, CONFIGS["observer-io-euler"])
    alone = _rollout(a, arm, seed=1)
    assert np.array_equal(alone, _rollout(a, arm, seed=1, other=b))
    assert np.array_equal(alone, _rollout(a, arm, seed=1, other=c))
    assert np.array_equal(alone, _rollout(a, arm, seed=1))


def test_determinism(arm):
    ctrl = make(arm, CONFIGS["observer-rigid-exact"])
    assert np.array_equal(_rollout(ctrl, arm, seed=4), _rollout(ctrl, arm, seed=4))
    twin = make(arm, CONFIGS["observer-rigid-exact"])
    assert np.array_equal(_rollout(ctrl, arm, seed=4), _rollout(twin, arm, seed=4))


def test_gamma_z_zero_composite_equals_error_learning(arm):
    kw = dict(
        sample_period=0.01,
        alpha=ALPHA,
        k1=[6.0, 60.0],
        k2=[1.0, 30.0],
        internal=InternalGains.printed(),
    )
    nn = NNParams(gamma=2.0, beta=7.0, xi=0.1)
    comp0 = composite_learning(arm, nn=dataclasses.replace(nn, gamma_z=0.0), **kw)
    err = error_learning(arm, nn=nn, **kw)  # error_learning forces γ_z = 0
    assert err.nn.gamma_z == 0.0 and err.name == "error"
    assert np.array_equal(_rollout(comp0, arm, seed=9), _rollout(err, arm, seed=9))
    comp = composite_learning(arm, nn=nn, **kw)
    assert not np.array_equal(_rollout(comp, arm, seed=9), _rollout(err, arm, seed=9))


def test_replace_revalidates_and_copies(arm):
    ctrl = make(arm, CONFIGS["observer-io-euler"])
    other = ctrl.replace(adaptation="exact")
    assert other.adaptation == "exact" and ctrl.adaptation == "euler"
    with pytest.raises(
        ValueError, match=r"unknown BuiltinController.adaptation 'rk4'; valid: euler, exact"
    ):
        ctrl.replace(adaptation="rk4")


def test_python_controller_interface_is_abstract():
    with pytest.raises(TypeError):
        Controller()  # type: ignore[abstract]


# ----------------------------------------------------------------- RBF basis
def test_rbf_basis_properties():
    net = RBFNetwork(n=2)
    assert net.size == 81
    np.testing.assert_array_equal(net.centers, grid_centers(4))
    assert set(np.unique(net.centers)) == {-1.0, 0.0, 1.0}
    scale = np.array(net.scale)
    np.testing.assert_allclose(scale, [1, 1, 1 / (2 * np.pi), 1 / (2 * np.pi)], rtol=1e-15)
    rng = np.random.default_rng(0)
    for _ in range(50):
        z = rng.uniform(-3, 3, 4) / np.where(scale < 1, scale, 1)
        th = net(z)
        assert th.shape == (81,)
        assert np.all(th > 0) and np.all(th <= 1)
        expected = np.exp(-np.sum((scale * z - net.centers) ** 2, axis=1) / net.width**2)
        np.testing.assert_allclose(th, expected, rtol=1e-14)
    for j in (0, 40, 80):
        th = net(net.centers[j] / scale)
        assert th[j] == pytest.approx(1.0, abs=1e-15)
        # symmetric about its centre
        d = rng.normal(size=4)
        a = net((net.centers[j] + d) / scale)[j]
        b = net((net.centers[j] - d) / scale)[j]
        assert a == pytest.approx(b, rel=1e-14)


def test_rbf_custom_width_and_centres():
    net = RBFNetwork(n=1, centers=[[0.0, 0.0], [1.0, -1.0]], width=0.5, scale=(2.0, 1.0))
    th = net([0.5, -1.0])
    np.testing.assert_allclose(th, [np.exp(-(1.0 + 1.0) / 0.25), np.exp(-0.0)], rtol=1e-15)


# --------------------------------------------------------------- internal gains
def test_printed_internal_gains():
    g = InternalGains.printed()
    assert g.k_delta.shape == g.k_delta_dot.shape == (2, 4)
    # the printed k_δ̇ = 2√k_δ (double-integrator pole placement), to the printed 4 digits
    nz = g.k_delta > 0
    np.testing.assert_allclose(g.k_delta_dot[nz], 2 * np.sqrt(g.k_delta[nz]), rtol=1e-4)
    assert not np.any(g.k_delta_dot[~nz])


def test_place_internal_poles_places_them(arm):
    from flexarm.control import internal_model

    A, B = internal_model(arm)
    ol = np.linalg.eigvals(A)
    w = np.sort(np.abs(ol.imag[ol.imag > 0]))
    z = 0.4
    g = place_internal_poles(arm, damping_ratio=z)
    K = np.hstack([g.k_delta, g.k_delta_dot])
    cl = np.linalg.eigvals(A + B @ K)
    want = np.concatenate([w * (-z + 1j * np.sqrt(1 - z**2)), w * (-z - 1j * np.sqrt(1 - z**2))])
    key = lambda p: (round(p.real, 6), round(p.imag, 6))  # noqa: E731
    np.testing.assert_allclose(sorted(cl, key=key), sorted(want, key=key), rtol=1e-6)
    assert np.all(cl.real < 0)


# ------------------------------------------------------------------ reference
def test_sinusoidal_reference_derivatives():
    ref = SinusoidalReference(
        amplitude=(0.3, -1.0), frequency=(0.7, 1.0), phase=(0.2, 0.0), offset=(0.1, 0.0)
    )
    h = 1e-5
    for t in (0.0, 0.37, 2.1):
        y, yd, ydd = ref(t)
        yp, ydp, _ = ref(t + h)
        ym, ydm, _ = ref(t - h)
        np.testing.assert_allclose(yd, (yp - ym) / (2 * h), rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(ydd, (ydp - ydm) / (2 * h), rtol=1e-8, atol=1e-8)
    y, yd, ydd = ref(0.37)
    np.testing.assert_allclose(
        y, [0.1 + 0.3 * np.cos(2 * np.pi * 0.7 * 0.37 + 0.2), -np.cos(2 * np.pi * 0.37)], rtol=1e-15
    )
    paper = SinusoidalReference.paper(2, amplitude=0.1)
    np.testing.assert_allclose(paper(0.25)[0], [-0.1 * np.cos(np.pi / 2)] * 2, atol=1e-17)
