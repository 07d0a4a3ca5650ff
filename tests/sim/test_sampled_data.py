"""Sampled-data semantics of `simulate` (docs/verification.md L4.17–18).

Plant: a rigid 1-link arm (n_modes = 0), exactly J θ̈ + d θ̇ = u (+ f_d): linear, so under
the joint PD (u_k = kp(y_r,k − θ_k) + kd(ẏ_r,k − θ̇_k), held) the closed loop is exactly

    x_{k+1} = Φ x_k + Γ u_k,   [Φ Γ; 0 I] = expm([A B; 0 0] Ts),

computed here with scipy.linalg.expm.  With d > 0 the solution is exponential, so RK4's
error is visible and its order measurable; with d = 0 it is polynomial and RK4 is exact.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import flexarm
from flexarm.control import Controller, JointPD, SinusoidalReference
from flexarm.model import ArmParams, LinkParams
from flexarm.sim import SinusoidalDisturbance, simulate

L, RHO, J_HUB, M_P, J_P = 0.7, 0.42, 0.013, 0.23, 0.002
J = J_HUB + RHO * L**3 / 3 + M_P * L**2 + J_P  # 0.17572 kg m², rigid link about the joint


def rigid_arm(joint_damping=0.0):
    link = LinkParams(
        length=L,
        flexural_rigidity=3.1,
        linear_density=RHO,
        hub_inertia=J_HUB,
        n_modes=0,
        joint_damping=joint_damping,
    )
    return flexarm.FlexibleArm(ArmParams((link,), payload_mass=M_P, payload_inertia=J_P))


@pytest.fixture(scope="module")
def damped():
    return rigid_arm(joint_damping=3.5)  # d/J ≈ 20 1/s: d·Ts/J ≈ 0.2 at Ts = 10 ms


@pytest.fixture(scope="module")
def undamped():
    return rigid_arm()


REF = SinusoidalReference(amplitude=(0.3,), frequency=(0.7,), phase=(0.2,), offset=(0.1,))
KP, KD, TS = 3.0, 0.4, 0.01
X0 = np.array([0.5, -0.2])


def zoh(d, Ts):
    A = np.array([[0.0, 1.0], [0.0, -d / J]])
    B = np.array([0.0, 1.0 / J])
    Maug = np.zeros((3, 3))
    Maug[:2, :2] = A
    Maug[:2, 2] = B
    E = scipy.linalg.expm(Maug * Ts)
    return E[:2, :2], E[:2, 2]


def exact_closed_loop(d, K, fd=None):
    Phi, Gam = zoh(d, TS)
    x = X0.copy()
    X, U = [x.copy()], []
    for k in range(K + 1):
        yr, ydr, _ = REF(k * TS)
        u = KP * (yr[0] - x[0]) + KD * (ydr[0] - x[1])
        U.append(u)
        if k == K:
            break
        x = Phi @ x + Gam * (u + (0.0 if fd is None else fd))
        X.append(x.copy())
    return np.array(X), np.array(U)


def test_inertia_is_the_textbook_value(damped):
    np.testing.assert_allclose(damped.mass_matrix(np.zeros(1)), [[J]], rtol=1e-14)
    np.testing.assert_allclose(damped.damping_matrix(), [[3.5]], rtol=1e-15)


def test_exact_discrete_closed_loop(damped, figures):
    """RK4 with dt = Ts/8 against the exact ZOH solution: ≤ 1e-9 (measured ≈ 2e-10)."""
    pd = JointPD(damped, sample_period=TS, kp=KP, kd=KD)
    T = 1.0
    K = round(T / TS)
    Xe, Ue = exact_closed_loop(3.5, K)
    res = simulate(damped, pd, REF, t_final=T, dt=TS / 8, x0=X0)
    assert res.status == "ok" and len(res) == K + 1
    err = float(np.abs(np.hstack([res.q, res.qdot]) - Xe).max())
    figures.record("sampled-data exactness error (RK4, dt=Ts/8, 1 s)", err)
    assert err <= 1e-9
    np.testing.assert_allclose(res.u[:, 0], Ue, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.y, res.q)  # no modes: y = θ


def test_exact_discrete_closed_loop_with_disturbance(damped):
    """A constant f_d adds Γ f_d per sample (it is applied like the held torque)."""
    pd = JointPD(damped, sample_period=TS, kp=KP, kd=KD)
    K = 50
    Xe, _ = exact_closed_loop(3.5, K, fd=0.25)
    res = simulate(
        damped,
        pd,
        REF,
        t_final=K * TS,
        dt=TS / 8,
        x0=X0,
        disturbance=SinusoidalDisturbance(offset=0.25, amplitude=0.0),
    )
    assert np.abs(np.hstack([res.q, res.qdot]) - Xe).max() <= 1e-9
    np.testing.assert_array_equal(res.f_d, np.full((K + 1, 1), 0.25))


def test_observed_order_is_four(damped, figures):
    pd = JointPD(damped, sample_period=TS, kp=KP, kd=KD)
    T = 1.0
    Xe, _ = exact_closed_loop(3.5, round(T / TS))
    errs = []
    for nsub in (1, 2, 4, 8):
        res = simulate(damped, pd, REF, t_final=T, dt=TS / nsub, x0=X0)
        errs.append(float(np.abs(np.hstack([res.q, res.qdot]) - Xe).max()))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    figures.record("RK4 observed order vs exact ZOH (dt = Ts, Ts/2, Ts/4, Ts/8)", orders)
    figures.record("RK4 error vs exact ZOH (dt = Ts .. Ts/8)", errs)
    assert np.all((orders >= 3.7) & (orders <= 4.3)), orders


def test_polynomial_plant_is_integrated_exactly(undamped):
    """J θ̈ = u with u held: θ is quadratic on each interval, which RK4 integrates exactly."""
    pd = JointPD(undamped, sample_period=TS, kp=KP, kd=KD)
    Xe, _ = exact_closed_loop(0.0, 100)
    res = simulate(undamped, pd, REF, t_final=1.0, dt=TS, x0=X0)
    assert np.abs(np.hstack([res.q, res.qdot]) - Xe).max() <= 1e-13


@pytest.mark.parametrize("ratio", [1.3, 7.69, 2.5])
def test_misaligned_dt_rejected(damped, ratio):
    pd = JointPD(damped, sample_period=TS, kp=KP, kd=KD)
    with pytest.raises(
        ValueError, match=rf"Ts must be an integer multiple of dt \(Ts/dt = {ratio:g}; "
    ):
        simulate(damped, pd, REF, t_final=1.0, dt=TS / ratio, x0=X0)


def test_default_dt_is_largest_divisor_below_1ms(damped):
    pd = JointPD(damped, sample_period=TS, kp=KP, kd=KD)
    res = simulate(damped, pd, REF, t_final=0.1, x0=X0)
    assert res.metadata["dt"] == pytest.approx(0.001, rel=1e-15)
    pd3 = JointPD(damped, sample_period=0.0025, kp=KP, kd=KD)
    res = simulate(damped, pd3, REF, t_final=0.1, x0=X0)
    assert res.metadata["dt"] == pytest.approx(0.0025 / 3, rel=1e-15)


# ------------------------------------------------------------- sample instants
class Recorder(Controller):
    """Records every call; returns u_k = a_k, a k-dependent torque (state = k)."""

    name = "recorder"

    def __init__(self, Ts):
        self.sample_period = Ts
        self.calls: list[tuple[float, int]] = []

    @staticmethod
    def torque(k):
        return 0.3 * np.sin(1.7 * k) + 0.05 * (k % 3)

    def init_state(self, t0, q, qdot, ref):
        self.init_t = t0
        return 0

    def update(self, t, state, q, qdot, ref):
        self.calls.append((t, state))
        return np.array([self.torque(state)]), state + 1, {"k": np.array([float(state)])}


@pytest.mark.parametrize("T, Ts", [(1.0, 0.01), (0.3, 0.01), (0.21, 0.007), (0.05, 0.05)])
def test_update_count_and_exact_instants(undamped, T, Ts):
    """K + 1 = T/Ts + 1 updates, at t_k = k·Ts computed from the integer k."""
    ctrl = Recorder(Ts)
    res = simulate(undamped, ctrl, REF, t_final=T)
    K = round(T / Ts)
    assert len(ctrl.calls) == K + 1
    assert ctrl.init_t == 0.0
    for k, (t, state) in enumerate(ctrl.calls):
        assert state == k  # the state returned at t_k is the one passed at t_{k+1}
        assert t == k * Ts  # bit-exact, never an accumulated sum
    assert np.array_equal(res.time, np.arange(K + 1) * Ts)
    assert res.time[-1] == K * Ts
    np.testing.assert_array_equal(res.diagnostics["k"][:, 0], np.arange(K + 1))


def test_zero_order_hold(undamped):
    """Each u_k acts on [t_k, t_{k+1}) and only there:
    Δθ̇_k = u_k Ts/J and Δθ_k = θ̇_k Ts + u_k Ts²/(2J)."""
    Ts = 0.01
    ctrl = Recorder(Ts)
    x0 = np.array([0.2, -0.1])
    res = simulate(undamped, ctrl, REF, t_final=0.5, dt=Ts / 4, x0=x0)
    K = 50
    u = np.array([Recorder.torque(k) for k in range(K + 1)])
    np.testing.assert_array_equal(res.u[:, 0], u)
    dv = np.diff(res.qdot[:, 0])
    np.testing.assert_allclose(dv, u[:-1] * Ts / J, rtol=0, atol=1e-14)
    dth = np.diff(res.q[:, 0])
    np.testing.assert_allclose(
        dth, res.qdot[:-1, 0] * Ts + u[:-1] * Ts**2 / (2 * J), rtol=0, atol=1e-14
    )
    # a one-sample delay would be a different history
    assert np.abs(dv[1:] - u[:-2] * Ts / J).max() > 1e-3
    np.testing.assert_array_equal(res.q[0], x0[:1])
    np.testing.assert_array_equal(res.qdot[0], x0[1:])


def test_measurement_precedes_update(undamped):
    """The controller at t_k sees x(t_k), the state logged at row k."""
    seen = []

    class Spy(Recorder):
        def update(self, t, state, q, qdot, ref):
            seen.append(np.concatenate([q, qdot]))
            return super().update(t, state, q, qdot, ref)

    res = simulate(undamped, Spy(0.01), REF, t_final=0.2, x0=np.array([0.2, -0.1]))
    np.testing.assert_array_equal(np.array(seen), np.hstack([res.q, res.qdot]))
    yr = np.array([REF(k * 0.01)[0] for k in range(21)])
    np.testing.assert_array_equal(res.y_ref, yr)
