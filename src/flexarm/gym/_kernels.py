"""Compiled step of one flexible-arm environment, and of many in one call.

One environment step is: clip the action to [-1, 1], hold ``u = a * torque_limit`` over
the control period (zero-order hold), integrate the plant by the same fixed-step RK4
sub-steps as :func:`flexarm.simulate`, then write the observation, the reward components
and the tip positions of the new state.  :func:`batch_step` calls exactly the same
:func:`env_step` for every selected environment, so a batch is bitwise equal to the
environments stepped one by one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..control.reference import ref_eval
from ..model import _kernels as kn
from ..sim import _loop

#: Scales of the observation (see docs/gym.md): value / scale, clipped to +-OBS_CLIP.
RATE_SCALE = 10.0  # rad/s, joint and reference rates
DELTA_SCALE = 0.01  # m, modal amplitudes delta_ij
DELTA_RATE_SCALE = 0.1  # m/s, modal rates
ERROR_SCALE = 0.1  # rad, tracking error (resolved up to OBS_CLIP * 0.1 = 1 rad)
ERROR_RATE_SCALE = 1.0  # rad/s, rate of the tracking error
OBS_CLIP = 10.0  # bound of the scaled (non-trigonometric) entries

N_COMPONENTS = 5  # tracking, deflection, torque, smoothness, termination

#: status of an episode ended by ``error_limit`` (beyond the simulator's Reason codes)
ST_ERROR_LIMIT = 100


@njit(cache=True, nogil=True)
def _advance(ad, dd, x, t0, h, nsub, u_hold, max_state):
    """The plant-only compiled advance of the batch core (no controller coupling)."""
    return _loop.advance_plant(ad, dd, x, t0, h, nsub, u_hold, max_state)


@njit(cache=True, nogil=True, inline="always")
def _clip(v, b):
    return min(max(v, -b), b)


@njit(cache=True, nogil=True)
def observe(ad, rd, x, k, t, a_prev, obs):
    """Write the observation of state x at sample k, time t = k Ts (layout in docs/gym.md) into ``obs``."""
    n = ad.n
    N = ad.N
    nd = N - n
    yr, ydr, _ = ref_eval(rd, k, t)
    p = 0
    for i in range(n):
        obs[p + i] = np.sin(x[i])
        obs[p + n + i] = np.cos(x[i])
    p += 2 * n
    for i in range(n):
        obs[p + i] = _clip(x[N + i] / RATE_SCALE, OBS_CLIP)
    p += n
    for j in range(nd):
        obs[p + j] = _clip(x[n + j] / DELTA_SCALE, OBS_CLIP)
    p += nd
    for j in range(nd):
        obs[p + j] = _clip(x[N + n + j] / DELTA_RATE_SCALE, OBS_CLIP)
    p += nd
    for i in range(n):
        obs[p + i] = _clip((x[i] - yr[i]) / ERROR_SCALE, OBS_CLIP)
        obs[p + n + i] = _clip((x[N + i] - ydr[i]) / ERROR_RATE_SCALE, OBS_CLIP)
        obs[p + 2 * n + i] = _clip(yr[i] / np.pi, OBS_CLIP)
        obs[p + 3 * n + i] = _clip(ydr[i] / RATE_SCALE, OBS_CLIP)
        obs[p + 4 * n + i] = a_prev[i]


@njit(cache=True, nogil=True)
def tip_positions(ad, x, tips):
    """End point of every link (deflection included) into ``tips`` (n, 2), m."""
    P, _ = kn.link_frames(x[: ad.N], ad)
    for i in range(ad.n):
        tips[i, 0] = P[i + 1, 0]
        tips[i, 1] = P[i + 1, 1]


@njit(cache=True, nogil=True)
def reward_components(ad, rd, x, k, t, a, a_prev, w, steps_left, comps):
    """The five weighted reward components of the state x at sample k (t = k Ts) after a.

    ``steps_left`` > 0 when the episode terminates here: the steps it had left, this one
    included, each charged the termination weight.
    """
    n = ad.n
    yr, _, _ = ref_eval(rd, k, t)
    e2 = 0.0
    d2 = 0.0
    u2 = 0.0
    s2 = 0.0
    for i in range(n):
        e = x[i] - yr[i]  # not wrapped: a full turn of a joint is an error
        e2 += e * e
        o = ad.off[i]
        wt = 0.0
        for j in range(ad.nm[i]):
            wt += ad.e[i, j] * x[o + j]
        d2 += wt * wt
        u2 += a[i] * a[i]
        da = a[i] - a_prev[i]
        s2 += da * da
    comps[0] = -w[0] * e2
    comps[1] = -w[1] * d2
    comps[2] = -w[2] * u2
    comps[3] = -w[3] * s2
    comps[4] = -w[4] * steps_left if steps_left > 0 else 0.0


@njit(cache=True, nogil=True)
def env_step(
    ad,
    dd,
    rd,
    x,
    k,
    Ts,
    nsub,
    action,
    a_prev,
    torque_limit,
    max_state,
    error_limit,
    n_steps,
    w,
    obs,
    comps,
    tips,
):
    """Step one environment from sample k to k + 1 in place; returns (status, component).

    ``x`` (2N,) becomes the state at t_{k+1} (the last finite state when the plant
    diverged), ``a_prev`` the clipped action just applied.
    """
    n = ad.n
    a = np.empty(n)
    u = np.empty(n)
    for i in range(n):
        ai = _clip(action[i], 1.0)
        a[i] = ai
        u[i] = ai * torque_limit[i]
    xn, st, comp, _steps, x_ok = _advance(ad, dd, x, k * Ts, Ts / nsub, nsub, u, max_state)
    if st == 0:
        x[:] = xn
    else:
        x[:] = x_ok
    t1 = (k + 1) * Ts
    if st == 0 and error_limit > 0.0:
        yr, _, _ = ref_eval(rd, k + 1, t1)
        for i in range(n):
            if abs(x[i] - yr[i]) > error_limit:
                st = ST_ERROR_LIMIT
                comp = i
                break
    reward_components(ad, rd, x, k + 1, t1, a, a_prev, w, n_steps - k if st != 0 else 0, comps)
    a_prev[:] = a
    observe(ad, rd, x, k + 1, t1, a_prev, obs)
    tip_positions(ad, x, tips)
    return st, comp


@njit(cache=True, nogil=True)
def batch_step(
    ads,
    dds,
    rds,
    X,
    K,
    Ts,
    nsub,
    A,
    Aprev,
    torque_limit,
    max_state,
    error_limit,
    n_steps,
    w,
    mask,
    lo,
    hi,
    OBS,
    COMPS,
    TIPS,
    ST,
    COMP,
):
    """:func:`env_step` for every environment i in [lo, hi) with mask[i] (typed lists of data)."""
    for i in range(lo, hi):
        if mask[i]:
            st, c = env_step(
                ads[i],
                dds[i],
                rds[i],
                X[i],
                K[i],
                Ts,
                nsub,
                A[i],
                Aprev[i],
                torque_limit,
                max_state,
                error_limit,
                n_steps,
                w,
                OBS[i],
                COMPS[i],
                TIPS[i],
            )
            ST[i] = st
            COMP[i] = c
