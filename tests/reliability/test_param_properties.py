"""Property tests of parameter validation (issue 9; docs/verification.md L0/L1.1), with Hypothesis.

- Valid parameters drawn within the documented ranges build an arm (the only warning
  allowed is the one about a nearly massless link, which a light link carrying a heavy
  one can legitimately draw), whose mass matrix is symmetric positive definite at random states: θ ~ U(−π, π) and,
  for the exact kinetic energy (``inertia="full"``), each link's deflection at most 10 %
  of its length; the first-order model (the paper's) is checked at δ = 0 only, because
  it is positive definite only in a neighbourhood of δ = 0 that shrinks with the mass
  carried beyond a light link (Hypothesis found: a 0.25 kg flexible link 1 carrying a
  1 kg rigid link 2, no hubs, loses positive definiteness within the 10 % deflection
  bound; the simulator reports such a state as diverged, "component M(q)").
- One invalid field in otherwise valid parameters raises one of flexarm's named errors
  (ParameterError, DimensionError or TypeError) whose message names the field; never
  anything else (no ZeroDivisionError, no numpy error, no silent acceptance).

Deterministic (``derandomize=True``, no example database) and fast (50 examples each).
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference.arms import random_state

from flexarm.errors import DimensionError, ParameterError
from flexarm.model import MAX_MODES, ArmParams, FlexibleArm, LinkParams

SETTINGS = settings(
    max_examples=50,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _reals(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


# documented ranges (docs/model.md, guide §3: general, never-all-one values)
LINK = {
    "length": _reals(0.1, 2.0),  # m
    "flexural_rigidity": _reals(0.1, 100.0),  # N·m²
    "linear_density": _reals(0.05, 5.0),  # kg/m
    "hub_mass": _reals(0.0, 2.0),  # kg
    "hub_inertia": _reals(0.0, 0.5),  # kg·m²
    "n_modes": st.integers(0, 2),
    "damping_ratio": _reals(0.0, 0.1),
    "joint_damping": _reals(0.0, 1.0),  # N·m·s/rad
}
ARM = {
    "payload_mass": _reals(0.0, 1.0),  # kg
    "payload_inertia": _reals(0.0, 0.01),  # kg·m²
    "gravity": _reals(0.0, 20.0),  # m/s²
}

# message names used for the fields (LinkParams says EI and rho)
SHOWN = {"flexural_rigidity": "EI", "linear_density": "rho"}


@st.composite
def valid_params(draw):
    n = draw(st.integers(1, 2))
    links = tuple(
        LinkParams(name=str(i + 1), **{k: draw(s) for k, s in LINK.items()}) for i in range(n)
    )
    return ArmParams(links, **{k: draw(s) for k, s in ARM.items()}), draw(st.integers(0, 2**32))


@SETTINGS
@given(valid_params(), st.sampled_from(["first_order", "full"]))
def test_valid_parameters_give_spd_mass_matrix(drawn, inertia):
    params, seed = drawn
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arm = FlexibleArm(params, inertia=inertia)
    for w in caught:  # nothing but the conditioning warning, and that one complete
        assert re.search(r"condition number .* nearly massless.* Hz", str(w.message)), w
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q, _qd = random_state(arm, rng)
        if inertia == "first_order":
            q[arm.n :] = 0.0
        M = arm.mass_matrix(q)
        assert np.all(np.isfinite(M))
        scale = np.abs(M).max()
        assert np.abs(M - M.T).max() <= 1e-14 * scale
        np.linalg.cholesky(M)  # positive definite, or LinAlgError
        assert np.linalg.eigvalsh(M).min() > 0.0


# bad values for every field: wrong sign, non-finite, wrong type
BAD_REAL = [-1.0, math.nan, math.inf, -math.inf, "0.5", None, 1j, True, [0.5], b"1"]
BAD_POSITIVE = [0.0, *BAD_REAL]
BAD_INT = [-1, MAX_MODES + 1, 2.0, "2", None, True, 1j]
POSITIVE = {"length", "flexural_rigidity", "linear_density"}


def _bad_values(field):
    if field == "n_modes":
        return BAD_INT
    return BAD_POSITIVE if field in POSITIVE else BAD_REAL


FIELDS = [(f, b) for f in LINK for b in _bad_values(f)] + [(f, b) for f in ARM for b in BAD_REAL]


@SETTINGS
@given(valid_params(), st.sampled_from(FIELDS), st.data())
def test_invalid_parameters_raise_named_errors(drawn, field_bad, data):
    params, _seed = drawn
    field, bad = field_bad
    try:
        if field in LINK:
            i = data.draw(st.integers(0, params.n_links - 1))
            kw = {k: getattr(params.links[i], k) for k in LINK}
            kw.pop("mass", None)
            kw[field] = bad
            LinkParams(name=str(i + 1), **kw)
        else:
            ArmParams(params.links, **{**{k: getattr(params, k) for k in ARM}, field: bad})
    except (ParameterError, DimensionError, TypeError) as exc:
        assert SHOWN.get(field, field) in str(exc), str(exc)
        if isinstance(exc, TypeError):
            assert "expected" in str(exc) or "must be" in str(exc), str(exc)
    else:
        raise AssertionError(f"{field}={bad!r} was accepted")


@SETTINGS
@given(
    st.integers(1, 3),
    st.sampled_from(["length", "mass", "flexural_rigidity", "hub_inertia", "n_modes"]),
    st.sampled_from(["0.5", b"0.5", object(), {"a": 1}, 1j, None]),
)
def test_uniform_rejects_bad_per_link_values(n, field, bad):
    kw = dict(length=0.7, mass=0.3, flexural_rigidity=3.1, hub_inertia=0.05)
    kw[field] = bad
    try:
        ArmParams.uniform(n, **kw)
    except (ParameterError, DimensionError, TypeError) as exc:
        shown = "EI" if field == "flexural_rigidity" else field
        assert shown in str(exc) or field in str(exc), str(exc)
    else:
        raise AssertionError(f"uniform({field}={bad!r}) was accepted")


@SETTINGS
@given(st.integers(1, 3), st.integers(1, 4))
def test_uniform_rejects_wrong_list_lengths(n, k):
    if k == n:
        k += 1
    try:
        ArmParams.uniform(n, length=[0.5] * k, mass=0.3, flexural_rigidity=3.1, hub_inertia=0.05)
    except ParameterError as exc:
        assert f"expected {n} entries (one per link), got {k}" in str(exc)
    else:
        raise AssertionError("accepted")
