"""A discrete linear controller in state-space form: a law added through the law registry.

The controller measures, at each of its samples, y = [θ (n joint angles, as the sensor
effects deliver them), C_y q (n deflection readings, linear in the generalised
coordinates: a strain gauge, a tip sensor), y_r (n reference angles)] and computes

    v = clip(C_c z + D_c y + v_ff[j], ±v_max),     z⁺ = A_c z + B_c y + B_u v,

the sums accumulated in that order (the feedforward first, then C_c z, then D_c y; the
state update from 0.0: A_c z, B_c y, B_u v).  Its output v is in the controller's own
unit (the rig's: a motor current in A); the joint torque is u = g·v per joint (``gain``,
N·m per unit of v), a saturation of the drive belongs in the actuator effect
(:class:`flexarm.sim.Actuator` ``torque_limit``).  The controller may run slower than the
loop: it updates every ``hold`` loop samples (j = k // hold) and holds v in between.

State (flat): [z (n_z), v (n, the held output), k (the loop-sample counter)].  Diagnostics:
v (``output``).  This is how the Quanser rig's controllers run on the simulator
(:mod:`flexarm.rig.replay`); any LTI controller designed elsewhere (python-control,
MATLAB) runs the same way.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _validation as v
from .. import status as st
from ..errors import DimensionError
from ..model import FlexibleArm
from ._registry import LawSpec, register_law
from .builtin import CompiledController


class StateSpaceData(NamedTuple):
    n: int
    N: int
    Ac: np.ndarray  # (nz, nz)
    Bc: np.ndarray  # (nz, 3n)
    Cc: np.ndarray  # (n, nz)
    Dc: np.ndarray  # (n, 3n)
    Bu: np.ndarray  # (nz, n)
    vmax: np.ndarray  # (n,) output limit (controller unit)
    gain: np.ndarray  # (n,) N·m per unit of output
    Cy: np.ndarray  # (n, N) deflection readings
    vff: np.ndarray  # (n_ff, n) feedforward rows, one per controller sample
    z0: np.ndarray  # (nz,)
    hold: int
    k_delta: np.ndarray  # zeros: no separate u_in
    k_delta_dot: np.ndarray
    uin_continuous: bool
    torque_limit: float
    Ts: float


@njit(cache=True, nogil=True)
def _ss_init(cd, q, qd):
    nz = cd.z0.shape[0]
    s = np.zeros(nz + cd.n + 1)
    for i in range(nz):
        s[i] = cd.z0[i]
    return s


@njit(cache=True, nogil=True)
def _ss_update(cd, ad, q, qd, yr, ydr, yddr, s):
    n, N = cd.n, cd.N
    nz = cd.z0.shape[0]
    ny = 3 * n
    s_new = s.copy()
    k = int(s[nz + n])
    if k % cd.hold == 0:
        y = np.empty(ny)
        for i in range(n):
            y[i] = q[i]
            acc = 0.0
            for c in range(N):
                acc += cd.Cy[i, c] * q[c]
            y[n + i] = acc
            y[2 * n + i] = yr[i]
        j = k // cd.hold
        for i in range(n):
            acc = cd.vff[j, i] if j < cd.vff.shape[0] else 0.0
            for c in range(nz):
                acc += cd.Cc[i, c] * s[c]
            for c in range(ny):
                acc += cd.Dc[i, c] * y[c]
            s_new[nz + i] = min(max(acc, -cd.vmax[i]), cd.vmax[i])
        for i in range(nz):
            acc = 0.0
            for c in range(nz):
                acc += cd.Ac[i, c] * s[c]
            for c in range(ny):
                acc += cd.Bc[i, c] * y[c]
            for c in range(n):
                acc += cd.Bu[i, c] * s_new[nz + c]
            s_new[i] = acc
    s_new[nz + n] = k + 1
    u = np.empty(n)
    diag = np.empty(n)
    for i in range(n):
        diag[i] = s_new[nz + i]
        u[i] = cd.gain[i] * s_new[nz + i]
    status = st.OK
    for i in range(n):
        if not np.isfinite(u[i]):
            status = st.TORQUE_NONFINITE
    return u, u.copy(), np.zeros(n), s_new, diag, status


register_law(StateSpaceData, init=_ss_init, update=_ss_update)


def _matrix(who: str, name: str, value, shape: tuple[int, int]) -> np.ndarray:
    a = np.ascontiguousarray(v.float_array(who, name, value, "SI"), dtype=float)
    if a.ndim == 1 and shape[0] * shape[1] == a.size:
        a = a.reshape(shape)
    if a.shape != shape:
        raise DimensionError(f"{who}: {name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DimensionError(f"{who}: {name} must be finite, got {a.tolist()}")
    return a


class StateSpaceController(CompiledController):
    """A discrete LTI controller (module docstring), compiled into the loop.

    ``Ac, Bc, Cc, Dc, Bu``: the controller matrices, shapes (n_z, n_z), (n_z, 3n), (n, n_z),
    (n, 3n), (n_z, n); ``readings`` (n, N): the deflection readings C_y; ``gain`` (n,)
    N·m per unit of the output; ``output_limit`` (n,) or scalar, the output's clip (inf:
    none); ``feedforward`` (n_ff, n): v_ff rows per controller sample (default none);
    ``hold``: loop samples per controller sample (≥ 1); ``z0`` the initial state.
    """

    def __init__(
        self,
        arm: FlexibleArm,
        *,
        sample_period: float,
        Ac,
        Bc,
        Cc,
        Dc,
        Bu,
        readings,
        gain,
        output_limit=np.inf,
        feedforward=None,
        hold: int = 1,
        z0=None,
        name: str = "state_space",
    ) -> None:
        who = "StateSpaceController"
        self._kw = dict(
            sample_period=sample_period, Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc, Bu=Bu, readings=readings,
            gain=gain, output_limit=output_limit, feedforward=feedforward, hold=hold, z0=z0,
            name=name,
        )  # fmt: skip
        if not isinstance(arm, FlexibleArm):
            raise TypeError(f"{who}: arm must be a FlexibleArm, got {type(arm).__name__}")
        n, N = arm.n, arm.N
        self.arm, self.name = arm, name
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        Ac = np.atleast_2d(np.asarray(Ac, dtype=float))
        nz = 0 if Ac.size == 0 else Ac.shape[0]
        Ac = _matrix(who, "Ac", Ac, (nz, nz)) if nz else np.zeros((0, 0))
        Bc = _matrix(who, "Bc", Bc, (nz, 3 * n)) if nz else np.zeros((0, 3 * n))
        Cc = _matrix(who, "Cc", Cc, (n, nz)) if nz else np.zeros((n, 0))
        Dc = _matrix(who, "Dc", Dc, (n, 3 * n))
        Bu = _matrix(who, "Bu", Bu, (nz, n)) if nz else np.zeros((0, n))
        Cy = _matrix(who, "readings", readings, (n, N))
        g = v.float_array(who, "gain", gain, "N·m per unit of output")
        g = np.ascontiguousarray(np.broadcast_to(g, (n,)), dtype=float)
        if not np.all(np.isfinite(g) & (g > 0)):
            raise DimensionError(f"{who}: gain (N·m per unit) must be finite and > 0, got {g}")
        lim = np.ascontiguousarray(np.broadcast_to(np.asarray(output_limit, float), (n,)))
        if not np.all(lim > 0):
            raise DimensionError(f"{who}: output_limit must be > 0 (inf: none), got {lim}")
        ff = (
            np.zeros((0, n))
            if feedforward is None
            else _matrix(who, "feedforward", feedforward, (np.asarray(feedforward).shape[0], n))
        )
        self.hold = v.integer(who, "hold", hold, 1)
        z = np.zeros(nz) if z0 is None else np.asarray(z0, dtype=float).reshape(-1)
        if z.shape != (nz,):
            raise DimensionError(f"{who}: z0 must have shape ({nz},), got shape {z.shape}")
        self.data = StateSpaceData(
            n=n, N=N, Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc, Bu=Bu, vmax=lim, gain=g, Cy=Cy,
            vff=np.ascontiguousarray(ff), z0=z.copy(), hold=self.hold,
            k_delta=np.zeros((n, N - n)), k_delta_dot=np.zeros((n, N - n)),
            uin_continuous=False, torque_limit=np.inf, Ts=self.sample_period,
        )  # fmt: skip
        self.law = LawSpec(
            name=name,
            state_layout=(("z", nz), ("output", n), ("sample", 1)),
            diag_layout=(("output", n),),
        )

    def replace(self, **changes) -> StateSpaceController:
        """A copy with some constructor arguments changed (``arm`` included, e.g. for a
        sweep over the plant's parameters)."""
        kw = dict(self._kw)
        kw.update(changes)
        arm = kw.pop("arm", self.arm)
        return StateSpaceController(arm, **kw)

    def __repr__(self) -> str:
        return (
            f"StateSpaceController({self.name!r}, Ts={self.sample_period}, "
            f"n_z={self.data.z0.size}, hold={self.hold})"
        )
