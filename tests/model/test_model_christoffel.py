"""L1.3: S(q, q̇) are the Christoffel terms of M: power identity and skew-symmetry of Ṁ − 2C.

All derivatives of M are 6th-order central differences of the public ``mass_matrix`` (steps:
reference.arms.path_rate / coordinate_steps), so this is independent of the kernel's complex
steps.  C is not unique, but the Christoffel C is: S is quadratic in q̇, so its symmetric
bilinear form B(a, b) = ½[S(a + b) − S(a) − S(b)] gives C(q, q̇) x = B(q̇, x) (polarisation).
Identities checked:

- q̇ᵀS = ½ q̇ᵀṀq̇  (the work of S is zero: q̇ᵀ(Ṁ − 2C)q̇ = 0);
- N = Ṁ − 2C is skew: xᵀN x = 0 for all x, N + Nᵀ = 0;
- S_k = Σ_ij (∂_i M_kj − ½ ∂_k M_ij) q̇_i q̇_j with ∂M/∂q by differences.
"""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference.arms import coordinate_steps, general_arm, path_rate, random_state
from reference.numdiff import central6

CONFIGS = [(n, m) for n in (1, 2, 3) for m in (1, 2, 3)]
INERTIA = ("first_order", "full")
N_STATES = 30


def _mdot(arm, q, qd):
    """(Ṁ by FD6 along q̇, the bound 100 EPS ‖M‖/h on its round-off per entry)."""
    h = 1e-2 / path_rate(arm, qd)
    Md = central6(lambda t: arm.mass_matrix(q + t * qd), h)
    return Md, 100.0 * tol.EPS * np.abs(arm.mass_matrix(q)).max() / h


def _christoffel_matrix(arm, q, qd):
    """C(q, q̇) of the Christoffel form, column by column by polarisation of S."""
    S = arm.bias_forces(q, qd)
    s = np.maximum(np.abs(qd), 0.1 * np.abs(qd).max())
    cols = []
    for j in range(arm.N):
        e = np.zeros(arm.N)
        e[j] = s[j]
        cols.append(0.5 * (arm.bias_forces(q, qd + e) - S - arm.bias_forces(q, e)) / s[j])
    return np.column_stack(cols)


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), CONFIGS)
def test_bias_forces_do_no_work_and_mdot_minus_2c_is_skew(n, m, inertia, rng, figures):
    arm = general_arm(n, m, inertia)
    worst = {"power": 0.0, "xNx": 0.0, "N+N^T": 0.0}
    for _ in range(N_STATES):
        q, qd = random_state(arm, rng)
        Md, fd_round = _mdot(arm, q, qd)
        S = arm.bias_forces(q, qd)
        a = np.abs(qd)
        # each residual relative to its natural scale plus the FD round-off allowance / SKEW
        power = abs(qd @ S - 0.5 * qd @ Md @ qd) / (
            a @ np.abs(Md) @ a + fd_round * a.sum() ** 2 / tol.SKEW
        )
        C = _christoffel_matrix(arm, q, qd)
        Nm = Md - 2.0 * C
        sym = np.abs(Nm + Nm.T).max() / (np.abs(Md).max() + 2.0 * fd_round / tol.SKEW)
        xnx = 0.0
        for _ in range(5):
            x = rng.normal(size=arm.N) * np.maximum(a, 0.1 * a.max())
            ax = np.abs(x)
            scale = ax @ np.abs(Md) @ ax + 2.0 * ax @ np.abs(C) @ ax
            xnx = max(xnx, abs(x @ Nm @ x) / (scale + fd_round * ax.sum() ** 2 / tol.SKEW))
        worst["power"] = max(worst["power"], power)
        worst["N+N^T"] = max(worst["N+N^T"], sym)
        worst["xNx"] = max(worst["xNx"], xnx)
    where = f"n={n} m={m} {inertia}"
    for k, v in worst.items():
        figures.worst(f"skew residual {k} (relative)", v, where=where)
    assert worst["power"] <= tol.SKEW, (where, worst)
    assert worst["xNx"] <= tol.SKEW, (where, worst)
    assert worst["N+N^T"] <= tol.SKEW, (where, worst)


@pytest.mark.parametrize("inertia", INERTIA)
@pytest.mark.parametrize(("n", "m"), [(1, 2), (2, 1), (2, 2), (3, 2), (2, 3)])
def test_bias_forces_equal_christoffel_terms_of_differenced_mass_matrix(
    n, m, inertia, rng, figures
):
    arm = general_arm(n, m, inertia)
    steps = coordinate_steps(arm)
    worst = 0.0
    for _ in range(15):
        q, qd = random_state(arm, rng)
        dM = np.array(
            [
                central6(lambda t, k=k, q=q: arm.mass_matrix(q + t * np.eye(arm.N)[k]), steps[k])
                for k in range(arm.N)
            ]
        )  # dM[k] = ∂M/∂q_k
        mdot = np.einsum("ikj,i->kj", dM, qd)
        s_fd = mdot @ qd - 0.5 * np.einsum("kij,i,j->k", dM, qd, qd)
        a = np.abs(qd)
        scale = np.einsum("ikj,i,j->k", np.abs(dM), a, a) + np.einsum(
            "kij,i,j->k", np.abs(dM), a, a
        )
        scale = (
            scale
            + 100.0
            * tol.EPS
            * np.abs(arm.mass_matrix(q)).max()
            / steps.min()
            * a.sum() ** 2
            / tol.FD6
        )
        err = np.abs(arm.bias_forces(q, qd) - s_fd) / scale
        worst = max(worst, err.max())
    figures.worst("S vs Christoffel of FD dM/dq (relative)", worst, where=f"n={n} m={m} {inertia}")
    assert worst <= tol.FD6, worst


@pytest.mark.parametrize("inertia", INERTIA)
def test_bias_forces_quadratic_in_velocity(inertia, rng):
    """S(q, c q̇) = c² S(q, q̇) and S(q, 0) = 0 (no velocity-independent terms in S)."""
    arm = general_arm(2, 2, inertia)
    for _ in range(20):
        q, qd = random_state(arm, rng)
        c = rng.uniform(-3.0, 3.0)
        S = arm.bias_forces(q, qd)
        assert np.allclose(
            arm.bias_forces(q, c * qd),
            c * c * S,
            rtol=tol.ROUNDOFF,
            atol=tol.ROUNDOFF * np.abs(S).max(),
        )
        assert np.all(arm.bias_forces(q, np.zeros(arm.N)) == 0.0)
