"""The rig's remaining compiled loop: the replay with the LuGre hub friction.

The default replay (Karnopp hub friction) runs on flexarm's simulator, not here: the
controller is a :class:`flexarm.control.StateSpaceController`, the drive, encoders and
friction are plant effects (:func:`flexarm.rig.replay.rig_loop`).  What is left here has no
counterpart in the core yet: :func:`run_rig_lugre`, the closed loop with the LuGre bristle
model (:func:`flexarm.sim.effects.lugre_friction`), whose state z is appended to the plant
state and integrated by the same RK4 (:mod:`flexarm.sim._rk4`) with an adaptive number of
sub-steps (the core's friction effect is Karnopp only).  The rig's lumped model runs in
Python (:func:`flexarm.rig.replay.simulate_lumped`).

Plant of :func:`run_rig_lugre`: the model's ``forward_dynamics`` (any arm, full inertia) with
joint torques τ = Ktg·k_τ·(clip(i, ±i_max) + i_off) + τ_f (``i_off``: the drive's current
offset, :attr:`flexarm.rig.presets.RigParams.current_offset`, 0 by default), the current
command held (zero-order hold) over each controller period.  Controller (any discrete
linear one, fed y = [θ_h meas (n), θ_t meas (n), reference (n)]):
u = clip(Cc z + Dc y + u_ff[k], ±u_max); z ← Ac z + Bc y + Bu u: the arithmetic of
:class:`flexarm.control.StateSpaceController`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sim._rk4 import rk4_stage_into, rk4_update_into
from ..sim.effects import friction_dynamics as _karnopp
from ..sim.effects import lugre_dynamics

OK, MASS_NOT_PD, STATE_NONFINITE, STATE_LARGE, FRICTION_STIFF = 0, 1, 2, 3, 4
STATUS_MESSAGES = {
    OK: "ok",
    MASS_NOT_PD: "mass matrix not positive definite",
    STATE_NONFINITE: "state not finite",
    STATE_LARGE: "state beyond max_state",
    FRICTION_STIFF: "LuGre bristle equation too stiff for the RK4 step (max_substeps reached)",
}

#: the largest h·σ0|v|/g(v) (the bristle equation's decay rate times the RK4 step) that
#: ``run_rig_lugre`` accepts in any RK4 stage: RK4's amplification at h·λ = −1 is 0.375
#: against exp(−1) = 0.368 (its stability limit on the real axis is 2.785)
STIFF_LIMIT = 1.0


@njit(cache=True, nogil=True)
def drive_torque_offset(i_cmd, ktg, k_tau, i_max, i_off):
    """Joint torque (N m) of the current-driven motor with the drive's current offset
    ``i_off`` (A): Ktg·k_τ·(clip(i, ±i_max) + i_off).

    The offset adds after the clip: ``i_max`` is the limit the rig's software puts on the
    command before the DAC, the offset arises downstream (DAC and amplifier), so it shifts
    the delivered current even when the command is clipped.  A zero offset is not added at
    all (the torque is then bit for bit Ktg·k_τ·clip(i, ±i_max))."""
    n = i_cmd.shape[0]
    tau = np.empty(n)
    for j in range(n):
        i = min(max(i_cmd[j], -i_max[j]), i_max[j])
        if i_off[j] != 0.0:
            i = i + i_off[j]
        tau[j] = ktg[j] * k_tau[j] * i
    return tau


@njit(cache=True, nogil=True)
def drive_torque(i_cmd, ktg, k_tau, i_max):
    """Joint torque (N m) of the current-driven motor: Ktg·k_τ·clip(i, ±i_max)."""
    return drive_torque_offset(i_cmd, ktg, k_tau, i_max, np.zeros(i_cmd.shape[0]))


@njit(cache=True, nogil=True)
def quantise(x, quantum):
    """Encoder reading: the nearest multiple of ``quantum`` (0: no quantisation)."""
    if quantum <= 0.0:
        return x
    return quantum * math.floor(x / quantum + 0.5)


@njit(cache=True, nogil=True)
def friction_dynamics(q, qd, tau_drive, ad, fc, vs, tau_s, fs):
    """q̈ with the Karnopp hub friction; returns (q̈, friction torques (n,), ok).

    ``fc``: Coulomb (slipping) level, ``fs`` (>= fc): the stiction (breakaway) level that a
    joint in the stick band can hold before it slips at ``fc``.  The one Karnopp model of
    flexarm, :func:`flexarm.sim.effects.friction_dynamics` (the simulator's joint friction),
    in the rig's argument order."""
    return _karnopp(q, qd, tau_drive, ad, fc, fs, vs, tau_s)


@njit(cache=True, nogil=True)
def _measure(x, n, N, c_sg, c_tip, quantum, use_sg, y):
    for j in range(n):
        y[j] = quantise(x[j], quantum[j])
        s = 0.0
        for k in range(N):
            s += (c_sg[j, k] if use_sg else c_tip[j, k]) * x[k]
        y[n + j] = s


@njit(cache=True, nogil=True)
def _control(z, y, Ac, Bc, Cc, Dc, Bu, umax, uff_k):
    nu = Cc.shape[0]
    nz = z.shape[0]
    u = np.empty(nu)
    for i in range(nu):
        s = uff_k[i]
        for k in range(nz):
            s += Cc[i, k] * z[k]
        for k in range(y.shape[0]):
            s += Dc[i, k] * y[k]
        u[i] = min(max(s, -umax[i]), umax[i])
    zn = np.empty(nz)
    for i in range(nz):
        s = 0.0
        for k in range(nz):
            s += Ac[i, k] * z[k]
        for k in range(y.shape[0]):
            s += Bc[i, k] * y[k]
        for k in range(nu):
            s += Bu[i, k] * u[k]
        zn[i] = s
    return u, zn


# ------------------------------------------------------------------ LuGre hub friction
@njit(cache=True, nogil=True)
def _rhs_lugre(x, tau_drive, ad, fc, fs, vs, s0, s1):
    N, n = ad.N, ad.n
    qdd, zd, _, a, ok = lugre_dynamics(
        x[:N], x[N : 2 * N], x[2 * N :], tau_drive, ad, fc, fs, vs, s0, s1
    )
    out = np.empty(2 * N + n)
    out[:N] = x[N : 2 * N]
    out[N : 2 * N] = qdd
    out[2 * N :] = zd
    return out, a, ok


@njit(cache=True, nogil=True)
def rk4_step_lugre(x, tau_drive, h, ad, fc, fs, vs, s0, s1):
    """One RK4 step of x = [q, q̇, z]; returns (x, largest bristle decay rate over the four
    stages (1/s), ok)."""
    m = x.shape[0]
    xs = np.empty(m)
    acc = np.empty(m)
    k1, a1, ok1 = _rhs_lugre(x, tau_drive, ad, fc, fs, vs, s0, s1)
    rk4_stage_into(1, m, 0.0, h, x, k1, k1, k1, xs, acc)
    k2, a2, ok2 = _rhs_lugre(xs, tau_drive, ad, fc, fs, vs, s0, s1)
    rk4_stage_into(2, m, 0.0, h, x, k1, k2, k2, xs, acc)
    k3, a3, ok3 = _rhs_lugre(xs, tau_drive, ad, fc, fs, vs, s0, s1)
    rk4_stage_into(3, m, 0.0, h, x, k1, k2, k3, xs, acc)
    k4, a4, ok4 = _rhs_lugre(xs, tau_drive, ad, fc, fs, vs, s0, s1)
    a = max(max(a1, a2), max(a3, a4))
    xn = np.empty(m)
    rk4_update_into(m, h, x, acc, k4, xn)
    return xn, a, ok1 and ok2 and ok3 and ok4


@njit(cache=True, nogil=True)
def run_rig_lugre(
    ad, ktg, k_tau, i_max, i_off, fc, fs, vs, s0, s1, c_sg, c_tip, quantum, use_sg,
    Ac, Bc, Cc, Dc, Bu, umax, uff, ref, ratio, nsub, max_sub, h_log, x0, z0, max_state,
):  # fmt: skip
    """:func:`run_rig` with LuGre hub friction: the plant state is x = [q, q̇, z] (2N + n,
    z the bristle deflection of each joint, rad), integrated by the same RK4.

    The bristle equation is stiff while the hub slides (decay rate σ0|v|/g(v)), so the
    number of sub-steps is adaptive: each logged sample is integrated with ``nsub``
    sub-steps and, where an RK4 stage sees h·σ0|v|/g > :data:`STIFF_LIMIT`, integrated
    again from its start with twice as many, up to ``max_sub`` (beyond it the run stops with
    ``FRICTION_STIFF``: never an unresolved stiff step).  The hub-on-bristle mode
    sqrt(σ0/J) is resolved by the caller's choice of ``nsub``
    (:func:`flexarm.rig.replay.lugre_substeps`).  Deterministic: the same inputs give the
    same sub-steps.  Returns as :func:`run_rig`.
    """
    n, N = ad.n, ad.N
    n_log = ref.shape[0]
    out = np.full((n_log, 5 * n), np.nan)
    x = x0.copy()
    z = z0.copy()
    y = np.empty(3 * n)
    ym = np.empty(3 * n)
    u = np.zeros(n)
    tau_d = np.zeros(n)
    nx = 2 * N + n
    for j in range(n_log):
        if j % ratio == 0:
            _measure(x, n, N, c_sg, c_tip, quantum, use_sg, y)
            for i in range(n):
                y[2 * n + i] = ref[j, i]
            u, z = _control(z, y, Ac, Bc, Cc, Dc, Bu, umax, uff[j // ratio])
            tau_d = drive_torque_offset(u, ktg, k_tau, i_max, i_off)
        _measure(x, n, N, c_sg, c_tip, quantum, True, ym)
        for i in range(n):
            out[j, i] = ym[i]
            out[j, n + i] = ym[n + i]
            s = 0.0
            for k in range(N):
                s += c_tip[i, k] * x[k]
            out[j, 2 * n + i] = s
            out[j, 3 * n + i] = u[i]
            out[j, 4 * n + i] = x[i]
        if j == n_log - 1:
            break
        m = nsub
        while True:
            h = h_log / m
            xs = x.copy()
            stiff = False
            for _ in range(m):
                xs, a, ok = rk4_step_lugre(xs, tau_d, h, ad, fc, fs, vs, s0, s1)
                if not ok:
                    return out, MASS_NOT_PD, j
                if a * h > STIFF_LIMIT:
                    stiff = True
                    break
                for k in range(nx):
                    if not np.isfinite(xs[k]):
                        return out, STATE_NONFINITE, j
                    if abs(xs[k]) > max_state:
                        return out, STATE_LARGE, j
            if not stiff:
                x = xs
                break
            m *= 2
            if m > max_sub:
                return out, FRICTION_STIFF, j
    return out, OK, -1
