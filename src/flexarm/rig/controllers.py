"""The rig's recorded discrete controllers as matrices of one linear form.

Every controller reads y = [θ_h (n), θ_t (n), r (n)] at its sample instants and computes

    u = clip(Cc z + Dc y + u_ff[k], ±u_max),   z ← Ac z + Bc y + Bu u,

(current commands in A), which the compiled loop (:mod:`flexarm.rig._loop`) runs.

- ``lqg``: the steady-state Kalman predictor and LQR gain of ``orr_controllers.mat``:
  u = clip(−K (x̂ − [r, 0, 0, 0])), x̂ ← Ad x̂ + Bd u + L (y − C_POS x̂) (the clipped u
  feeds the predictor), 10 ms.
- ``hinf``: ``hinf_ss`` of the same file, the H∞ controller with its tracking-error
  integrator appended (7 states; inputs [X1_meas (4), X1_ref (4)] of which it uses θ_h,
  θ_t and the tip reference), 10 ms.
- ``lqr``: the rig's full-state LQR of ``lqr_full_10deg.mat`` on both stages,
  u_j = −K_j [θ_hj − r_j, θ_tj, θ̇_hj, θ̇_tj], the rates from the rig's filtered
  derivative ω_f² s/(s² + 2ζ_f ω_f s + ω_f²) (``wcf``, ``zetaf``, Tustin at 2 ms), 2 ms.
  The same gains reproduce the commanded currents of the ``fsf`` runs too (see
  :func:`current_reconstruction`), so ``fsf`` replays with them.
- ``open_loop``: u = the logged commanded current (u_ff), no feedback.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
import scipy.io
import scipy.signal

from .. import _validation as v
from .data import RigDataError, Run, data_dir

LQR_PERIOD = 0.002


class Controller(NamedTuple):
    """A recorded rig controller as a discrete state-space law sampled at ``sample_period`` (s)."""

    name: str
    sample_period: float
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Bu: np.ndarray
    umax: np.ndarray
    z0: np.ndarray

    @property
    def period(self) -> float:
        """Deprecated name of :attr:`sample_period` (s)."""
        v.deprecated_alias("Controller", "period", "sample_period")
        return self.sample_period


@lru_cache(maxsize=4)
def _mat(name: str) -> dict:
    path = data_dir() / name
    if not path.exists():
        raise RigDataError(f"rig controller file {str(path)!r} is missing")
    return scipy.io.loadmat(str(path))


def _field(st, key):
    return np.atleast_2d(np.asarray(st[0, 0][key], dtype=float))


def lqg(y0: np.ndarray) -> Controller:
    st = _mat("orr_controllers.mat")["lqg"]
    Ad, Bd, C, L, K = (_field(st, k) for k in ("Ad", "Bd", "C_POS", "L", "K"))
    umax = float(_field(st, "umax")[0, 0])
    Bc = np.zeros((4, 3))
    Bc[:, :2] = L
    Dc = np.zeros((1, 3))
    Dc[0, 2] = K[0, 0]
    z0 = np.array([y0[0], y0[1], 0.0, 0.0])
    return Controller("lqg", 0.01, Ad - L @ C, Bc, -K, Dc, Bd, np.array([umax]), z0)


def hinf(y0: np.ndarray) -> Controller:
    st = _mat("orr_controllers.mat")["hinf_ss"]
    A, B, C, D = (_field(st, k) for k in ("A", "B", "C", "D"))
    umax = float(_field(st, "umax")[0, 0])
    unused = np.delete(np.arange(8), [0, 1, 4])
    if np.abs(B[:, unused]).max() > 0 or np.abs(D).max() > 0:  # pragma: no cover - data check
        raise RigDataError("hinf_ss uses inputs other than θ_h, θ_t and the tip reference")
    Bc = B[:, [0, 1, 4]]
    nz = A.shape[0]
    return Controller(
        "hinf", 0.01, A, Bc, C, np.zeros((1, 3)), np.zeros((nz, 1)), np.array([umax]),
        np.zeros(nz),
    )  # fmt: skip


def derivative_filter(sample_period: float | None = None, *, dt: float | None = None):
    """(Af, bf, cf, df) of the rig's filtered derivative, Tustin-discretised at
    ``sample_period`` (s, default the LQR's 2 ms; ``dt`` is its deprecated name)."""
    sp = v.renamed("derivative_filter", "sample_period", sample_period, "dt", dt, LQR_PERIOD)
    sp = v.positive("derivative_filter", "sample_period", sp, "s")
    d = _mat("lqr_full_10deg.mat")
    wc, z = float(d["wcf"].item()), float(d["zetaf"].item())
    num, den, _ = scipy.signal.cont2discrete(
        ([wc**2, 0.0], [1.0, 2 * z * wc, wc**2]), sp, "bilinear"
    )
    A, B, C, D = scipy.signal.tf2ss(np.ravel(num), np.ravel(den))
    return A, B[:, 0], C[0], float(D[0, 0])


def lqr_gains() -> np.ndarray:
    d = _mat("lqr_full_10deg.mat")
    return np.vstack([d["K1"].ravel(), d["K2"].ravel()]).astype(float)


def lqr(y0: np.ndarray, n: int = 2, umax: float = np.inf) -> Controller:
    """The full-state LQR of both stages (``n`` = 2) on y = [θ_h1, θ_h2, θ_t1, θ_t2, r1, r2]."""
    K = lqr_gains()[:n]
    Af, bf, cf, df = derivative_filter()
    m = Af.shape[0]
    nz = 2 * n * m  # one filter per (stage, channel)
    ny = 3 * n
    Ac = np.zeros((nz, nz))
    Bc = np.zeros((nz, ny))
    Cc = np.zeros((n, nz))
    Dc = np.zeros((n, ny))
    z0 = np.zeros(nz)
    for j in range(n):
        for c, yi in enumerate((j, n + j)):  # channel 0: θ_h, 1: θ_t
            s = slice((2 * j + c) * m, (2 * j + c + 1) * m)
            Ac[s, s] = Af
            Bc[s, yi] = bf
            Cc[j, s] = -K[j, 2 + c] * cf
            Dc[j, yi] += -K[j, 2 + c] * df - K[j, c]
            z0[s] = np.linalg.solve(np.eye(m) - Af, bf * y0[yi])
        Dc[j, 2 * n + j] = K[j, 0]
    return Controller("lqr", LQR_PERIOD, Ac, Bc, Cc, Dc, np.zeros((nz, n)), np.full(n, umax), z0)


def open_loop(n: int, sample_period: float) -> Controller:
    """No feedback: the loop's u_ff (the logged commanded current) is the command."""
    return Controller(
        "open_loop", sample_period, np.zeros((1, 1)), np.zeros((1, 3 * n)), np.zeros((n, 1)),
        np.zeros((n, 3 * n)), np.zeros((1, n)), np.full(n, np.inf), np.zeros(1),
    )  # fmt: skip


def for_run(run: Run, mode: str = "closed") -> Controller:
    """The controller that produced ``run`` (``mode="open"``: drive with the logged current)."""
    y0 = np.concatenate([run.hub[0], run.deflection[0], run.reference[0]])
    if mode == "open":
        if run.current_cmd is None:
            raise RigDataError(f"run {run.name!r} has no logged current to drive open loop")
        return open_loop(run.n_stages, run.sample_period)
    if run.controller == "lqg":
        return lqg(y0)
    if run.controller == "hinf":
        return hinf(y0)
    if run.controller in ("lqr", "fsf"):
        return lqr(y0, run.n_stages)
    raise RigDataError(f"run {run.name!r}: no controller for {run.controller!r}")


def current_reconstruction(run: Run) -> np.ndarray:
    """Relative RMS error per stage of the LQR's current, computed from the logged signals,
    against the logged commanded current (evidence of which gains ran)."""
    if run.current_cmd is None:
        raise RigDataError(f"run {run.name!r} has no logged current")
    c = lqr(np.concatenate([run.hub[0], run.deflection[0], run.reference[0]]), run.n_stages)
    z = c.z0.copy()
    u = np.empty_like(run.current_cmd)
    Y = np.column_stack([run.hub, run.deflection, run.reference])
    for k in range(Y.shape[0]):
        u[k] = c.Cc @ z + c.Dc @ Y[k]
        z = c.Ac @ z + c.Bc @ Y[k]
    e = u - run.current_cmd
    return np.sqrt(np.mean(e**2, axis=0)) / np.sqrt(np.mean(run.current_cmd**2, axis=0))


def lumped_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The rig's own lumped model (A, B) (continuous, input current A), stage by stage."""
    d = _mat("lqr_full_10deg.mat")
    A = np.zeros((4 * n, 4 * n))
    B = np.zeros((4 * n, n))
    for j in range(n):
        A[4 * j : 4 * j + 4, 4 * j : 4 * j + 4] = d[f"A{j + 1}"]
        B[4 * j : 4 * j + 4, j] = d[f"B{j + 1}"].ravel()
    return A, B
