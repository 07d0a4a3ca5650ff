"""Discrete LQR state feedback on the linearised arm: a law added through the law registry.

The arm is linearised about the rest configuration q0 = (θ0, δ = 0)
(:meth:`FlexibleArm.linearize`), ẋ = A x + B u with x = [q − q0, q̇], and discretised
exactly under the zero-order hold at Ts (``expm`` of the augmented matrix).  With an
output redefinition α the error coordinates are z = T x with
T = [[I, C, 0, 0], [0, I, 0, 0], [0, 0, I, C], [0, 0, 0, I]] (y = θ + Cδ and ẏ on the
joint rows), otherwise T = I.  The gain minimises Σ zᵀQz + ũᵀRũ of the sampled model:
K = (R + BdᵀPBd)⁻¹BdᵀPAd with P the stabilising solution of the discrete algebraic
Riccati equation (:func:`scipy.linalg.solve_discrete_are`).  The law tracks the reference
on the outputs (on θ without α): with r = [y_r, 0, ẏ_r, 0],

    u = u0 − K (T [q; q̇] − r),

u0 the torque that holds q0 (zero without gravity).  No feedforward of ÿ_r: the tracking
error of a moving reference is that of a state-feedback regulator.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg
from numba import njit

from .. import _validation as v
from .. import status as st
from ..errors import ParameterError
from ..model import FlexibleArm
from ._law import _clip
from ._registry import LawSpec, register_law
from .builtin import CompiledController


class LQRData(NamedTuple):
    n: int
    N: int
    K: np.ndarray  # (n, 2N) gain on z = T x − r
    T: np.ndarray  # (2N, 2N) error coordinates
    q0: np.ndarray  # (N,) linearisation point
    u0: np.ndarray  # (n,) holding torque at q0
    k_delta: np.ndarray  # zeros: the law has no separate u_in
    k_delta_dot: np.ndarray
    uin_continuous: bool
    torque_limit: float
    Ts: float


@njit(cache=True, nogil=True)
def _lqr_init(cd, q, qd):
    return np.zeros(0)


@njit(cache=True, nogil=True)
def _lqr_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n, N = cd.n, cd.N
    w = np.empty(4 * N)  # [x | z]
    for i in range(N):
        w[i] = q[i] - cd.q0[i]
        w[N + i] = qd[i]
    for i in range(2 * N):  # z = T x
        acc = 0.0
        for j in range(2 * N):
            acc += cd.T[i, j] * w[j]
        w[2 * N + i] = acc
    for i in range(n):  # r = [y_r, 0, ẏ_r, 0] relative to q0
        w[2 * N + i] -= yr[i] - cd.q0[i]
        w[3 * N + i] -= ydr[i]
    u_ex = np.empty(n)
    u = np.empty(n)
    diag = np.empty(n)
    finite = True
    for i in range(n):  # u = u0 − K z, clipped like saturate(u_ex, 0)
        acc = 0.0
        for j in range(2 * N):
            acc += cd.K[i, j] * w[2 * N + j]
        u_ex[i], u[i] = _clip(cd.u0[i] - acc, 0.0, cd.torque_limit)
        finite = finite and np.isfinite(u[i])
        diag[i] = u_ex[i]
    status = st.OK if finite else st.TORQUE_NONFINITE
    return u, u_ex, np.zeros(n), s.copy(), diag, status


register_law(LQRData, init=_lqr_init, update=_lqr_update)


def _weight(who: str, name: str, value, size: int, unit: str, definite: bool) -> np.ndarray:
    """A weight given as a scalar, a diagonal of length ``size`` or a symmetric matrix."""
    if isinstance(value, str | bool) or value is None:
        raise TypeError(
            f"{who}: {name} must be a number, a length-{size} diagonal or a {size}x{size} "
            f"matrix ({unit}), got {value!r}"
        )
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{who}: {name} must be numbers ({unit}), got {value!r}") from None
    if a.ndim == 0:
        a = np.eye(size) * float(a)
    elif a.ndim == 1:
        if a.size != size:
            raise ParameterError(f"{who}: {name} diagonal must have {size} entries, got {a.size}")
        a = np.diag(a)
    if a.shape != (size, size):
        raise ParameterError(f"{who}: {name} must be {size}x{size}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{who}: {name} must be finite, got {a}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
        raise ParameterError(f"{who}: {name} must be symmetric")
    lam = np.linalg.eigvalsh(a)
    if definite and not lam.min() > 0:
        raise ParameterError(
            f"{who}: {name} must be positive definite ({unit}), smallest eigenvalue {lam.min():.3g}"
        )
    if not definite and lam.min() < -1e-12 * max(1.0, lam.max()):
        raise ParameterError(
            f"{who}: {name} must be positive semidefinite ({unit}), smallest eigenvalue {lam.min():.3g}"
        )
    return 0.5 * (a + a.T)


def discrete_model(arm: FlexibleArm, sample_period: float, q0=None, alpha=None):
    """(Ad, Bd, T, q0, u0): the ZOH-sampled linearisation in the LQR's error coordinates."""
    n, N = arm.n, arm.N
    q0 = np.zeros(N) if q0 is None else v.vector("lqr_control", "q0", q0, N, "rad, m")
    if arm.data.gravity != 0.0:
        q0 = arm.equilibrium(q0[:n])
    lin = arm.linearize(q0)
    T = np.eye(2 * N)
    if alpha is not None:
        C = arm.output_matrix(alpha)
        T[:n, n:N] = C
        T[N : N + n, N + n :] = C
    Ti = np.linalg.inv(T)
    A = T @ lin.A @ Ti
    B = T @ lin.B
    M = np.zeros((2 * N + n, 2 * N + n))
    M[: 2 * N, : 2 * N] = A * sample_period
    M[: 2 * N, 2 * N :] = B * sample_period
    E = scipy.linalg.expm(M)
    return E[: 2 * N, : 2 * N], E[: 2 * N, 2 * N :], T, q0, lin.u0


class LQRController(CompiledController):
    """Discrete LQR state feedback on the linearised model (see the module docstring).

    Attributes: ``K`` (n x 2N gain on z = T x − r), ``P`` (Riccati solution), ``Ad``,
    ``Bd`` (the sampled model), ``closed_loop_poles`` (eig(Ad − Bd K)).
    """

    def __init__(
        self,
        arm: FlexibleArm,
        *,
        sample_period: float,
        Q,
        R,
        q0=None,
        alpha=None,
        torque_limit: float = np.inf,
        name: str = "lqr",
    ) -> None:
        who = "lqr_control"
        if not isinstance(arm, FlexibleArm):
            raise TypeError(f"{who}: arm must be a FlexibleArm, got {type(arm).__name__}")
        n, N = arm.n, arm.N
        self.arm = arm
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        self.alpha = (
            None if alpha is None else v.open_interval_vector(who, "alpha", alpha, n, -1.0, 1.0)
        )
        self.Q = _weight(who, "Q", Q, 2 * N, "SI units of z^-2", definite=False)
        self.R = _weight(who, "R", R, n, "1/(N·m)²", definite=True)
        if torque_limit != np.inf:
            torque_limit = v.positive(who, "torque_limit", torque_limit, "N·m")
        self.torque_limit = float(torque_limit)
        self.name = name
        Ad, Bd, T, q0v, u0 = discrete_model(arm, self.sample_period, q0, self.alpha)
        try:
            P = scipy.linalg.solve_discrete_are(Ad, Bd, self.Q, self.R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ParameterError(
                f"{who}: no stabilising Riccati solution for these Q and R ({exc}); Q must make "
                "every unstable or marginal mode of the sampled model observable"
            ) from None
        K = np.linalg.solve(self.R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        self.Ad, self.Bd, self.P, self.K, self.T = Ad, Bd, P, K, T
        self.closed_loop_poles = np.linalg.eigvals(Ad - Bd @ K)
        self.q0 = q0v
        self.data = LQRData(
            n=n,
            N=N,
            K=np.ascontiguousarray(K),
            T=np.ascontiguousarray(T),
            q0=q0v.copy(),
            u0=np.asarray(u0, dtype=float).copy(),
            k_delta=np.zeros((n, N - n)),
            k_delta_dot=np.zeros((n, N - n)),
            uin_continuous=False,
            torque_limit=self.torque_limit,
            Ts=self.sample_period,
        )
        self.law = LawSpec(name=name, state_layout=(), diag_layout=(("u_ex", n),))

    def replace(self, **changes) -> LQRController:
        kw = dict(
            sample_period=self.sample_period,
            Q=self.Q,
            R=self.R,
            q0=self.q0,
            alpha=self.alpha,
            torque_limit=self.torque_limit,
            name=self.name,
        )
        kw.update(changes)
        arm = kw.pop("arm", self.arm)
        return LQRController(arm, **kw)

    def __repr__(self) -> str:
        rho = float(np.abs(self.closed_loop_poles).max())
        return f"LQRController({self.name!r}, Ts={self.sample_period}, rho={rho:.4g})"


def lqr_control(
    arm: FlexibleArm, sample_period: float, Q, R, *, q0=None, alpha=None, **kw
) -> LQRController:
    """Discrete LQR on the linearised model; ``Q`` weighs z = [e_y, δ, ė_y, δ̇] (or the
    joint errors without ``alpha``), ``R`` the torques.  Scalars, diagonals or matrices."""
    return LQRController(arm, sample_period=sample_period, Q=Q, R=R, q0=q0, alpha=alpha, **kw)
