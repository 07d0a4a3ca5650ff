"""Compiled laws without adaptation: the joint PD baseline and an externally set torque."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import status as st
from ._law import internal_torque, mv, saturate
from ._registry import LawSpec, register_law


class JointPDData(NamedTuple):
    """``u = k_p(y_r − θ) + k_d(ẏ_r − θ̇) + u_in`` on the joint angles."""

    n: int
    kp: np.ndarray  # (n, n) N m/rad
    kd: np.ndarray  # (n, n) N m s/rad
    k_delta: np.ndarray
    k_delta_dot: np.ndarray
    uin_continuous: bool
    torque_limit: float
    Ts: float


class ExternalTorqueData(NamedTuple):
    """The torque is set from outside before each step (``u_cmd``, N m), clipped to the limit."""

    n: int
    u_cmd: np.ndarray  # (n,) written by ClosedLoop.step(u=...)
    k_delta: np.ndarray
    k_delta_dot: np.ndarray
    uin_continuous: bool
    torque_limit: float
    Ts: float


def io_spec(name: str, n: int) -> LawSpec:
    """A law with no state and the diagnostics [u_ex | u_in]."""
    return LawSpec(name=name, state_layout=(), diag_layout=(("u_ex", n), ("u_in", n)))


@njit(cache=True, nogil=True)
def no_state(cd, q, qd):
    return np.zeros(0)


@njit(cache=True, nogil=True)
def _finish(n, u_ex, u_in, s, lim):
    diag = np.zeros(2 * n)
    u_ex, u = saturate(u_ex, u_in, lim)
    status = st.OK
    if not np.all(np.isfinite(u)):
        status = st.TORQUE_NONFINITE
    diag[:n] = u_ex
    diag[n : 2 * n] = u_in
    return u, u_ex, u_in, s.copy(), diag, status


@njit(cache=True, nogil=True)
def pd_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n = cd.n
    u_in = internal_torque(cd.k_delta, cd.k_delta_dot, q, qd, n)
    u_ex = mv(cd.kp, yr - q[:n]) + mv(cd.kd, ydr - qd[:n])
    return _finish(n, u_ex, u_in, s, cd.torque_limit)


@njit(cache=True, nogil=True)
def external_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n = cd.n
    return _finish(n, cd.u_cmd.copy(), np.zeros(n), s, cd.torque_limit)


register_law(JointPDData, init=no_state, update=pd_update)
register_law(ExternalTorqueData, init=no_state, update=external_update)
