"""L2 convergence: assumed-modes frequencies against a finite-element model of the same arm.

Reference: tests/reference/fe_beam.py (Hermite-cubic Euler-Bernoulli elements, consistent
mass, hubs and payload lumped, inextensible links; 24 and 48 elements per link, Richardson-
extrapolated: error ≤ 2e-9 on the lowest three modes).  The assumed-modes model with m modes
per link is a Rayleigh-Ritz approximation of the same continuum on nested subspaces (mode j
does not depend on m), so its frequencies are upper bounds, non-increasing in m; for a single
locked link its modes are the exact eigenfunctions, so it must match the FE reference to FE
accuracy.
"""

from __future__ import annotations

import numpy as np
import pytest
import tolerances as tol
from reference import fe_beam as fe
from reference.arms import (
    EI,
    HUB_INERTIA,
    HUB_MASS,
    LENGTH,
    PAYLOAD_INERTIA,
    PAYLOAD_MASS,
    RHO,
    general_arm,
)

N_LOW = 3  # lowest frequencies compared


def _fe_links(n):
    return [fe.Link(LENGTH[i], RHO[i], EI[i], HUB_MASS[i], HUB_INERTIA[i]) for i in range(n)]


def _errors(n, theta, joints):
    ref, bound = fe.richardson_frequencies(
        _fe_links(n), PAYLOAD_MASS, PAYLOAD_INERTIA, theta[1] if n == 2 else 0.0, joints
    )
    errs = {}
    for m in (1, 2, 3, 4, 5):
        f = general_arm(n, m).natural_frequencies(theta, joints=joints)[:N_LOW]
        errs[m] = f / ref[: f.size] - 1.0
    return errs, bound[:N_LOW] / ref[:N_LOW]


def test_single_locked_link_matches_fe_to_fe_accuracy(figures):
    errs, bound = _errors(1, (0.0,), "locked")
    worst = max(np.abs(e).max() for e in errs.values())
    figures.record("FE: 1 link locked, max |rel. error| over m=1..5 (exact modes)", worst)
    assert worst <= tol.FE_EXACT, (errs, bound)


CASES = [
    (1, (0.0,), "free"),
    (2, (0.0, 0.0), "locked"),
    (2, (0.0, np.pi / 2), "locked"),
    (2, (0.0, 1.1), "locked"),
    (2, (0.0, 0.0), "free"),
    (2, (0.0, np.pi / 2), "free"),
]


@pytest.mark.parametrize(
    ("n", "theta", "joints"),
    CASES,
    ids=[f"n{n}-{joints}-th2={th[-1]:.3g}" for n, th, joints in CASES],
)
def test_frequencies_converge_to_fe_from_above(n, theta, joints, figures):
    errs, _ = _errors(n, theta, joints)
    table = {m: e.tolist() for m, e in errs.items()}
    figures.record(
        f"FE rel. error of f1..f3, n={n} {joints} theta={np.round(theta, 4).tolist()}, m=1..5",
        [errs[m] for m in sorted(errs)],
    )
    for m, e in errs.items():
        assert np.all(e >= -tol.FE_MONOTONE), (m, table)  # Rayleigh-Ritz upper bound
    for m in (2, 3, 4):
        k = min(errs[m].size, errs[m + 1].size)
        assert np.all(errs[m + 1][:k] <= errs[m][:k] + tol.FE_MONOTONE), (m, table)
    assert errs[4].size == N_LOW and np.all(errs[4] <= tol.FE_M4), table


def test_fe_reference_has_the_exact_single_link_limit():
    """FE self-check: a clamped-free beam gives βl = 1.87510, 4.69409, 7.85476."""
    link = fe.Link(0.7, 0.42, 3.1)
    f, _ = fe.richardson_frequencies([link], 0.0, 0.0)
    lam = np.sqrt(2 * np.pi * f[:3] * np.sqrt(link.rho * link.length**4 / link.EI))
    np.testing.assert_allclose(lam, [1.8751040687, 4.6940911330, 7.8547574382], rtol=tol.FE_EXACT)
