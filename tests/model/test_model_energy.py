"""L1.4: pointwise energy identity dE/dt = θ̇ᵀ(u + f_d) − q̇ᵀDq̇ (no time integration).

dE/dt = ∇E·f is the derivative at t = 0 of E(q + t q̇, q̇ + t q̈) with q̈ = forward_dynamics(...)
(a straight line in state space tangent to the flow), taken by the 6th-order central
difference of reference.numdiff with h = 1e-3 / rate (rate: reference.arms.path_rate); its
error is estimated from the steps h and h/2 and reported.  The residual is relative
to the sum of the magnitudes of the power terms |q̇ᵀMq̈| + |q̇ᵀS| + |q̇ᵀKq| + |q̇ᵀG| + |θ̇ᵀτ| +
|q̇ᵀDq̇|, the terms that cancel in the identity.  This checks M, S, K, G, D, the energy
functions and forward_dynamics together.
"""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference.arms import GRAVITY, general_arm, path_rate, random_state
from reference.numdiff import central6_with_error

CONFIGS = [(n, m) for n in (1, 2, 3) for m in (1, 2, 3)]
N_STATES = 12


def _check_state(arm, q, qd, u, fd):
    qdd = arm.forward_dynamics(q, qd, u, fd)
    # E along the line is (polynomial in t, with large coefficients from q̈) x (trigonometric
    # in t): the 6th-order error is ~ (h·rate)⁶ times those coefficients; h·rate = 1e-3 gives
    # ~1e-12 (measured: 1e-9 at h·rate = 1e-2, falling as h⁶), round-off ~2 EPS |E|/h.
    h = 1e-3 / path_rate(arm, qd, gravity=arm.params.gravity != 0.0)
    dE, trunc = central6_with_error(lambda t: arm.energy(q + t * qd, qd + t * qdd), h)
    P = arm.power(q, qd, u, fd)
    M = arm.mass_matrix(q)
    S = arm.bias_forces(q, qd)
    K = arm.stiffness_matrix()
    D = arm.damping_matrix()
    G = arm.gravity_forces(q)
    tau = u + (0.0 if fd is None else fd)
    scale = (
        abs(qd @ M @ qdd)
        + abs(qd @ S)
        + abs(qd @ K @ q)
        + abs(qd @ G)
        + abs(qd[: arm.n] @ tau)
        + abs(qd @ D @ qd)
    )
    # round-off of the difference quotient: ≈ 2 EPS |E| / h
    scale += 2.0 * tol.EPS * abs(arm.energy(q, qd)) / h / tol.ENERGY_IDENTITY
    return abs(float(dE) - P) / scale, float(trunc) / scale


@pytest.mark.parametrize("gravity", [0.0, GRAVITY], ids=["g0", "g"])
@pytest.mark.parametrize("inertia", ["first_order", "full"])
@pytest.mark.parametrize(("n", "m"), [*CONFIGS, ((2, 0), None), ((1, 3), None)], ids=str)
def test_energy_identity_forced_damped(n, m, inertia, gravity, rng, figures):
    """Random states, torques u, disturbances f_d; modal and joint damping on."""
    if m is None:  # per-link mode counts, e.g. a rigid second link
        n, m = len(n), list(n)
    arm = general_arm(n, m if isinstance(m, int) else tuple(m), inertia, gravity, damped=True)
    worst = worst_trunc = 0.0
    for _ in range(N_STATES):
        q, qd = random_state(arm, rng)
        u = rng.uniform(-0.5, 0.5, n)
        fd = rng.uniform(-0.2, 0.2, n)
        r, t = _check_state(arm, q, qd, u, fd)
        worst, worst_trunc = max(worst, r), max(worst_trunc, t)
    where = f"n={n} m={m} {inertia} g={gravity}"
    figures.worst("energy identity residual (relative, forced+damped)", worst, where=where)
    figures.worst(
        "energy identity FD6 error estimate |D(h)-D(h/2)| (relative)", worst_trunc, where=where
    )
    assert worst <= tol.ENERGY_IDENTITY, (
        f"{where}: worst residual {worst:.3g}, FD estimate {worst_trunc:.3g}"
    )


@pytest.mark.parametrize("inertia", ["first_order", "full"])
@pytest.mark.parametrize(("n", "m"), [(1, 2), (2, 2), (3, 3)])
def test_energy_conserved_unforced_undamped(n, m, inertia, rng, figures):
    """u = f_d = 0, D = 0 (gravity on): dE/dt = 0 to round-off and P = 0 exactly."""
    arm = general_arm(n, m, inertia, GRAVITY, damped=False)
    assert np.all(arm.damping_matrix() == 0.0)
    worst = 0.0
    for _ in range(N_STATES):
        q, qd = random_state(arm, rng)
        zero = np.zeros(n)
        assert arm.power(q, qd, zero, zero) == 0.0
        r, _ = _check_state(arm, q, qd, zero, zero)
        worst = max(worst, r)
    figures.worst(
        "energy identity residual (relative, conservative)", worst, where=f"n={n} m={m} {inertia}"
    )
    assert worst <= tol.ENERGY_IDENTITY, worst


@pytest.mark.parametrize("inertia", ["first_order", "full"])
def test_energy_functions_consistent(inertia, rng):
    """E = T + V, T = ½q̇ᵀMq̇, V = ½qᵀKq + U_g, power = θ̇ᵀ(u + f_d) − q̇ᵀDq̇, D as documented."""
    arm = general_arm(2, 2, inertia, GRAVITY, damped=True)
    for _ in range(20):
        q, qd = random_state(arm, rng)
        T = arm.kinetic_energy(q, qd)
        assert T == pytest.approx(0.5 * qd @ arm.mass_matrix(q) @ qd, rel=tol.ROUNDOFF)
        assert arm.energy(q, qd) == pytest.approx(
            T + arm.potential_energy(q), rel=tol.ROUNDOFF, abs=tol.ROUNDOFF
        )
        u, fd = rng.normal(size=2), rng.normal(size=2)
        D = arm.damping_matrix()
        assert arm.power(q, qd, u, fd) == pytest.approx(
            qd[:2] @ (u + fd) - qd @ D @ qd, rel=tol.ROUNDOFF
        )
        assert arm.power(q, qd, u) == pytest.approx(qd[:2] @ u - qd @ D @ qd, rel=tol.ROUNDOFF)
