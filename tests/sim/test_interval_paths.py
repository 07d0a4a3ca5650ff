"""The fast arm's RK4 interval (`_interval_fast`: one loop over the four stages around one
copy of the kernel, with constant sizes for the common arm shapes) against the general
interval (`_interval`, one right-hand side call per stage), which reaches the same kernel
through `_rhs_into`.

Both must give bitwise the same sub-steps, and fail the same way: the same status, the same
component, the same number of completed sub-steps and the same states, whether the failure
comes at the first stage of a later sub-step, inside the stages (M not positive definite, an
overflowing stage) or in the state check (non-finite or beyond max_state).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference.arms import general_params, random_state

import flexarm
from flexarm.sim import _loop
from flexarm.sim.disturbance import SinusoidalDisturbance

SHAPES = {
    "2x2 paper (constant sizes)": lambda: flexarm.paper_arm(n_modes=2, damping_ratio=0.02),
    "2x1 (constant sizes)": lambda: general_params(2, 1, damped=True),
    "3x1 (general sizes)": lambda: general_params(3, 1, damped=True),
    "1x2 (general sizes)": lambda: general_params(1, 2, damped=True),
}


def _general(ad, dd, x, t0, h, nsub, u, kdel, kdeld, cont, max_state):
    ws, tau, rows = _loop._workspace(ad)
    xc = x.copy()
    fr = (False, np.zeros(ad.n), np.zeros(ad.n), 1.0, 1.0)  # no joint friction
    ok1 = _loop._rhs_into(ad, dd, fr, ws, tau, xc, t0, u, kdel, kdeld, cont, rows[0])
    stt, comp, steps = _loop._interval(
        ad, dd, fr, ws, tau, rows, xc, t0, h, nsub, u, kdel, kdeld, cont, max_state, ok1
    )
    x_end = xc if stt == 0 else rows[6]
    return x_end, stt, comp, steps


def _cases(arm, rng):
    """(x, max_state): ordinary states, states far outside the model's range (M indefinite
    somewhere inside the sub-steps), fast ones that overflow, and a low max_state."""
    n = arm.n
    out = []
    for _ in range(15):
        q, qd = random_state(arm, rng)
        out.append((np.concatenate([q, qd]), 1e6))
    for scale in (30.0, 60.0, 100.0, 300.0):
        q, qd = random_state(arm, rng)
        q[n:] *= scale
        out.append((np.concatenate([q, qd * scale]), 1e6))
    for _ in range(3):
        q, qd = random_state(arm, rng)
        qd[-1] = 1e160  # its square overflows: a stage becomes non-finite
        out.append((np.concatenate([q, qd]), 1e300))
    q, qd = random_state(arm, rng)
    out.append((np.concatenate([q, 50.0 * qd]), 2.0))  # beyond max_state after a sub-step
    return out


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("nsub", [1, 3])
def test_fast_interval_is_bitwise_the_general_one(shape, nsub, rng):
    arm = flexarm.FlexibleArm(SHAPES[shape]())
    ad = arm.data
    assert ad.fast and ad.gravity == 0.0
    n, N = arm.n, arm.N
    statuses = set()
    for dist in (SinusoidalDisturbance.none(), SinusoidalDisturbance.paper()):
        dd = dist.data(n)
        for cont in (False, True):
            kdel = rng.normal(0.0, 0.5, (n, N - n))
            kdeld = rng.normal(0.0, 0.05, (n, N - n))
            for x, max_state in _cases(arm, rng):
                u = rng.normal(0.0, 1.0, n)
                args = (ad, dd, x, 0.37, 1e-3 / nsub, nsub, u, kdel, kdeld, cont, max_state)
                xa, sa, ca, na, _ok = _loop.advance(*args)
                xb, sb, cb, nb = _general(*args)
                assert (sa, ca, na) == (sb, cb, nb)
                np.testing.assert_array_equal(xa, xb)
                statuses.add(int(sa))
    # every way an interval ends was reached (on the two-link arms; the one-link arm's M
    # stays positive definite here): ok, M not positive definite, an overflowing stage,
    # and a state beyond max_state or non-finite
    if n == 1:
        return
    st = flexarm.Reason
    assert {int(st.OK), int(st.MASS_NOT_PD), int(st.STAGE_NONFINITE)} <= statuses
    assert statuses & {int(st.STATE_LARGE), int(st.STATE_NONFINITE)}
