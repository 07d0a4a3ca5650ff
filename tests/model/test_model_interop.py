"""Interop: LinearModel.to_control() gives a python-control StateSpace with the same matrices,
and the undamped linearisation's poles are 0 (multiplicity 2n: each rigid joint motion is a
double integrator) and ±j 2π f for the free-joint natural frequencies f."""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference.arms import general_arm, general_params

import flexarm

control = pytest.importorskip("control")


@pytest.mark.parametrize(
    ("n", "m", "theta"), [(1, 2, (0.4,)), (2, 2, (0.3, -1.2)), (3, 1, (0.0, 0.7, 2.1))]
)
def test_to_control_and_poles(n, m, theta):
    arm = general_arm(n, m)
    q0 = np.concatenate([theta, np.zeros(arm.N - n)])
    lin = arm.linearize(q0, alpha=[0.9, 0.81, 0.5][:n])
    sys = lin.to_control()
    assert isinstance(sys, control.StateSpace)
    for got, want in ((sys.A, lin.A), (sys.B, lin.B), (sys.C, lin.C), (sys.D, lin.D)):
        np.testing.assert_array_equal(np.asarray(got), want)
    assert sys.nstates == 2 * arm.N and sys.ninputs == n and sys.noutputs == n
    poles = np.asarray(control.poles(sys))
    omega_max = 2 * np.pi * arm.natural_frequencies(theta, joints="free").max()
    small = np.sort(np.abs(poles))[: 2 * n]
    # a 2x2 Jordan block at 0 perturbed by round-off ε‖A‖ splits by ~sqrt(ε‖A‖)
    assert np.all(small <= tol.ZERO_POLE_FACTOR * np.sqrt(tol.EPS) * omega_max), small
    flex = poles[np.argsort(np.abs(poles))[2 * n :]]
    assert np.all(np.abs(flex.real) <= tol.POLES * np.abs(flex)), flex
    w = np.sort(flex.imag[flex.imag > 0])
    np.testing.assert_allclose(
        w, 2 * np.pi * arm.natural_frequencies(theta, joints="free"), rtol=tol.POLES
    )


def test_linearisation_input_matrix_and_output():
    """B = [0; M⁻¹[:, :n]] and y = θ + Cδ with C = output_matrix(α)."""
    arm = flexarm.FlexibleArm(flexarm.paper_arm())
    q0 = np.zeros(arm.N)
    alpha = [0.9, 0.81]
    lin = arm.linearize(q0, alpha)
    Minv = np.linalg.inv(arm.mass_matrix(q0))
    np.testing.assert_allclose(lin.B[arm.N :], Minv[:, :2], rtol=tol.LINALG)
    assert np.all(lin.B[: arm.N] == 0.0)
    np.testing.assert_array_equal(lin.C[:, 2 : arm.N], arm.output_matrix(alpha))
    np.testing.assert_array_equal(lin.C[:, :2], np.eye(2))
    assert np.all(lin.u0 == 0.0) and np.all(lin.D == 0.0)


def test_damped_poles_in_left_half_plane():
    arm = flexarm.FlexibleArm(general_params(2, 2, damped=True))
    poles = np.asarray(control.poles(arm.linearize(np.zeros(arm.N)).to_control()))
    flex = poles[np.abs(poles) > 1e-3]
    assert np.all(flex.real < 0.0), flex


@pytest.mark.parametrize("zeta", [0.0, 0.02])
@pytest.mark.parametrize(("alpha", "minimum_phase"), [([0.9, 0.81], True), ([0.81, 0.9], False)])
def test_zero_dynamics_are_the_transmission_zeros(alpha, minimum_phase, zeta):
    """zero_dynamics(α).poles are the invariant zeros of the linearisation (A, B, C_y, 0): the
    finite generalised eigenvalues of the Rosenbrock pencil ([A B; C 0], diag(I, 0)).  Spec §2
    anchor: α = [0.9, 0.81] is (marginally) minimum phase, [0.81, 0.9] is not."""
    import scipy.linalg

    arm = flexarm.FlexibleArm(flexarm.paper_arm(damping_ratio=zeta))
    lin = arm.linearize(np.zeros(arm.N), alpha)
    nx = lin.A.shape[0]
    pencil = np.block([[lin.A, lin.B], [lin.C, lin.D]])
    E = np.zeros_like(pencil)
    E[:nx, :nx] = np.eye(nx)
    zeros = scipy.linalg.eigvals(pencil, E)
    zeros = np.sort_complex(zeros[np.isfinite(zeros)])
    zd = arm.zero_dynamics(alpha)
    poles = np.sort_complex(zd.poles)
    assert zeros.size == poles.size == 2 * (arm.N - arm.n)
    scale = np.abs(poles).max()
    # match as sets (sorting complex numbers with round-off-level real parts is unstable)
    dist = np.abs(zeros[:, None] - poles[None, :]).min(axis=1)
    assert np.all(dist <= tol.POLES * scale), dist
    assert zd.minimum_phase is minimum_phase
    assert zd.marginal is (zeta == 0.0)  # undamped: zeros on the imaginary axis
