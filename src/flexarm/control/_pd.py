"""Compiled laws without adaptation: the joint PD baseline and an externally set torque."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import status as st
from ._law import _clip, _dot_row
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
    """Clip u = u_ex + u_in (:func:`saturate`, in place on u_ex) and make the return tuple."""
    diag = np.empty(2 * n)
    u = np.empty(n)
    finite = True
    for i in range(n):
        u_ex[i], u[i] = _clip(u_ex[i], u_in[i], lim)
        finite = finite and np.isfinite(u[i])
        diag[i] = u_ex[i]
        diag[n + i] = u_in[i]
    status = st.OK if finite else st.TORQUE_NONFINITE
    return u, u_ex, u_in, s.copy(), diag, status


@njit(cache=True, nogil=True)
def pd_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n = cd.n
    u_in = np.empty(n)
    u_ex = np.empty(n)
    e = np.empty(2 * n)  # [y_r − θ | ẏ_r − θ̇]
    for i in range(n):
        u_in[i] = _dot_row(cd.k_delta, i, q, n) + _dot_row(cd.k_delta_dot, i, qd, n)
        e[i] = yr[i] - q[i]
        e[n + i] = ydr[i] - qd[i]
    for i in range(n):  # u_ex = k_p (y_r − θ) + k_d (ẏ_r − θ̇)
        u_ex[i] = _dot_row(cd.kp, i, e, 0) + _dot_row(cd.kd, i, e, n)
    return _finish(n, u_ex, u_in, s, cd.torque_limit)


@njit(cache=True, nogil=True)
def external_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n = cd.n
    return _finish(n, cd.u_cmd.copy(), np.zeros(n), s, cd.torque_limit)


register_law(JointPDData, init=no_state, update=pd_update)
register_law(ExternalTorqueData, init=no_state, update=external_update)
