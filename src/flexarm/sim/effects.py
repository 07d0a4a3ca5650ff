"""Plant effects: what stands between the controller and the plant.

An :class:`Actuator` acts between the commanded torque u and the joint torque τ, a
:class:`Sensor` on what the controller measures (the law's q, q̇), a
:class:`TorqueDisturbance` adds external joint torques to the plant (past the actuator);
:class:`PlantEffects` carries them and the seed of their noise.  Every effect is applied once per sample
(zero-order hold): the compiled loop (:func:`flexarm.sim._loop.run_samples`), the lockstep
lanes (:mod:`flexarm.sim._lanes`) and the Python path all call the same two functions,
:func:`sense_into` and :func:`actuate_into`, on one data record (:class:`EffectsData`: one
numba type whatever is on or off) and one state vector (the delay lines and the rate
limiter's last value, carried from sample to sample and in a :class:`Checkpoint`).

Order of the operations at sample k (t_k = k·Ts):

* sensor: the true state x_k → delay (the state of sample k − d_s; before t = 0 the
  initial state) → additive white noise (angles, modal coordinates, joint rates) →
  quantisation of the joint angles (the nearest multiple of the step, ties to even);
  the modal rates are measured without noise.  The logged state stays the true one.
* actuator: the command u_k → transport delay (u_{k−d}; zero before t = 0: the drive
  is off before the run starts) → saturation at ±torque_limit → first-order lag
  (time_constant T, below) → rate limit (|τ_k − τ_{k−1}| ≤ rate_limit·Ts, with
  τ_{−1} = 0) → additive white torque noise (the torque ripple: it is not limited, so |τ|
  may exceed torque_limit by the noise; the rate limiter follows the noise-free value).
* external disturbance: τ_k + d_k is held over [t_k, t_{k+1}) (d_k of
  :class:`TorqueDisturbance` at t_k, a zero-order hold like u); the logged ``tau`` is the
  actuator's τ_k, the logged ``f_d`` the paper's sinusoid f_d(t_k) plus d_k.  The law's
  u (and u_in) is not changed.

The lag: τ̇_a = (v − τ_a)/T with v the delayed, saturated command, held over the sample.
Its exact solution over [t_k, t_{k+1}) with a = exp(−Ts/T) advances the state as
τ_a,k+1 = v_k + (τ_a,k − v_k)·a (τ_a,0 = 0), and the torque applied over the sample is the
lag's mean over it, τ̄_k = v_k + (τ_a,k − v_k)·(T/Ts)(1 − a): the impulse ∫τ_a dt over each
sample is exact, the shape inside the sample (the exponential) is not resolved (the
plant sees the mean as a constant, as it sees every held torque), so the state error is
O(Ts²) in the torque's curvature; T ≪ Ts makes it the command itself, T = 0 is no lag.

The disturbance table d (rows, n): constant + tabulated (linear interpolation at t_k, the
end values held outside the table) + rectangular pulses (amplitude on the samples with
start <= t_k < start + duration, an edge within 1e-9·Ts counting as reached) + seeded
noise, one row per sample, row k a function of k and the seed only (grown on demand in
sample order, like the noise table).  Its noise is drawn from a stream of its own
(``SeedSequence(seed, spawn_key=(DIST_STREAM,))``), so adding a disturbance leaves the
actuator and sensor noise of a seed unchanged: white standard-normal rows (n numbers a
sample), low-pass filtered by a 2nd-order digital Butterworth at ``noise_bandwidth``
(``scipy.signal.butter``, −3 dB at the bandwidth, −40 dB/decade above; run by
``sosfilt`` with its state kept, so the table grows bitwise the same in pieces), started
from the filter's stationary state (2 more normals a joint, drawn first: the noise is
stationary from t = 0) and scaled by noise_std/σ_f, σ_f² the filter's output variance for
unit white input (its H2 norm², from the discrete Lyapunov equation of the filter's
state).  A bandwidth at or above the Nyquist frequency 1/(2 Ts) (default inf) is white
noise at the sample rate.

Noise is drawn in Python (``numpy.random.Generator(PCG64(seed))``, standard normal, one
row of 2n + N numbers per sample in sample order: n actuator, n angle, N − n modal
coordinate, n rate columns), scaled by the standard deviations and handed to the loop
as a table: no random numbers are drawn in compiled code, the same seed gives bitwise
the same run, and the noise does not depend on the worker count or on step(K) vs run(K).

The effects' state vector ``es``: the actuator's delay line (d·n), τ_{k−1} (n), the lag's
τ_a (n, only with a lag), the sensor's delay line (d_s·2N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _validation as v
from ..errors import ParameterError
from ..model import _kernels as kn

#: relative tolerance of "a whole number of samples"
DELAY_RTOL = 1e-9

#: spawn key of the disturbance noise's stream (independent of the actuator/sensor noise)
DIST_STREAM = 0x64697374  # "dist"


class EffectsData(NamedTuple):
    """The compiled form of :class:`PlantEffects` for one loop (one numba type for all).

    Off values: ``act_on``/``sens_on`` False, delays 0, limits inf, quantisation 0, the
    noise flags False (the table then has no rows)."""

    act_on: bool  # any actuator effect
    act_noise_on: bool
    delay_a: int  # actuator delay (samples)
    torque_limit: np.ndarray  # (n,) N·m, inf = none
    rate_step: np.ndarray  # (n,) rate_limit·Ts (N·m a sample), inf = none
    sens_on: bool  # any sensor effect
    sens_noise_on: bool
    delay_s: int  # sensor delay (samples)
    quant: np.ndarray  # (n,) encoder step (rad), 0 = none
    noise: np.ndarray  # (rows, 2n + N) noise, already scaled (see the module docstring)
    fric_on: bool  # Karnopp joint friction inside the RK4 stages
    coulomb: np.ndarray  # (n,) N·m
    stiction: np.ndarray  # (n,) N·m, >= coulomb
    stick_velocity: float  # rad/s, half-width of the stick band
    lag_on: bool  # a first-order actuator lag on some joint (its state: n numbers in es)
    lag_a: np.ndarray  # (n,) exp(−Ts/T), 0 = no lag on the joint
    lag_b: np.ndarray  # (n,) (T/Ts)(1 − exp(−Ts/T)), 0 = no lag on the joint
    dist_on: bool  # an external disturbance torque table
    dist: np.ndarray  # (rows, n) N·m, d_k held over [t_k, t_{k+1}) (no rows when off)


def state_size(ed: EffectsData, n: int, N: int) -> int:
    """Length of the effects' state vector: actuator delay line, τ_{k−1}, the lag's τ_a
    (with a lag), sensor delay line."""
    return _sensor_base(ed, n) + ed.delay_s * 2 * N


@njit(cache=True, nogil=True, inline="always")
def _sensor_base(ed, n):
    """Where the sensor's delay line starts in ``es`` (after the actuator's state)."""
    return ed.delay_a * n + n + (n if ed.lag_on else 0)


@njit(cache=True, nogil=True, inline="always")
def sense_into(ed, es, k, commit, xc, q, qd):
    """What the controller measures at sample k, in place: ``q``, ``qd`` hold the true
    state on entry (``xc`` = [q; q̇] true too).  ``commit``: store x_k in the delay line
    (False for a row that is logged but not applied)."""
    N = q.shape[0]
    n = ed.quant.shape[0]
    ds = ed.delay_s
    if ds > 0:
        j = _sensor_base(ed, n) + (k % ds) * 2 * N
        for i in range(N):
            q[i] = es[j + i]
            qd[i] = es[j + N + i]
        if commit:
            for i in range(2 * N):
                es[j + i] = xc[i]
    if ed.sens_noise_on:
        for i in range(N):  # angle columns n.., then the modal coordinates'
            q[i] += ed.noise[k, n + i]
        for i in range(n):
            qd[i] += ed.noise[k, n + N + i]
    for i in range(n):
        qz = ed.quant[i]
        if qz > 0.0:
            q[i] = np.round(q[i] / qz) * qz


@njit(cache=True, nogil=True, inline="always")
def actuate_into(ed, es, k, commit, u, tau):
    """The joint torque τ_k from the command ``u`` into ``tau`` (may be ``u`` itself).
    ``commit``: advance the delay line, the lag and the rate limiter (False for a row that
    is logged but not applied)."""
    n = tau.shape[0]
    da = ed.delay_a
    for i in range(n):
        val = u[i]
        if da > 0:
            j = (k % da) * n + i
            old = es[j]
            if commit:
                es[j] = val
            val = old
        lim = ed.torque_limit[i]
        if val > lim:
            val = lim
        elif val < -lim:
            val = -lim
        if ed.lag_on:
            b = ed.lag_b[i]
            if b > 0.0:  # τ̄ = v + (τ_a − v) b over the sample, τ_a ← v + (τ_a − v) a
                j = da * n + n + i
                dev = es[j] - val
                if commit:
                    es[j] = val + dev * ed.lag_a[i]
                val = val + dev * b
        r = ed.rate_step[i]
        if r < np.inf:
            p = es[da * n + i]
            if val - p > r:
                val = p + r
            elif val - p < -r:
                val = p - r
        if commit:
            es[da * n + i] = val
        if ed.act_noise_on:
            val += ed.noise[k, i]
        tau[i] = val


@njit(cache=True, nogil=True)
def sense(ed, es, k, commit, x):
    """:func:`sense_into` on copies (for the Python path): (q, q̇) measured."""
    N = x.shape[0] // 2
    q = x[:N].copy()
    qd = x[N:].copy()
    sense_into(ed, es, k, commit, x, q, qd)
    return q, qd


@njit(cache=True, nogil=True)
def actuate(ed, es, k, commit, u):
    """:func:`actuate_into` into a new array (for the Python path)."""
    tau = np.empty(u.shape[0])
    actuate_into(ed, es, k, commit, u, tau)
    return tau


@njit(cache=True, nogil=True)
def friction_dynamics(q, qd, tau_drive, ad, fc, fs, vs, tau_s):
    """q̈ with Karnopp joint friction; returns (q̈, friction torques (n,), ok).

    Outside the stick band (|ω| >= vs) the friction is −F_c sign(ω).  Inside it, it is
    the torque that makes the hub decelerate as θ̈ = −ω/τ_s (τ_s a few RK4 steps: the
    band is a stiff but stable velocity sink for the fixed-step RK4, so a joint that
    sticks stays at rest instead of creeping), found from the linearity of q̈ in τ (one
    extra forward dynamics per joint in the band); where it would exceed the stiction
    F_s the joint breaks away and slips with ±F_c.  Several joints in the band are solved
    together, those that break away moved to slipping one at a time.  The rig's hub
    friction (:mod:`flexarm.rig._loop`) is the case F_s = F_c.
    """
    n = ad.n
    tau = tau_drive.copy()
    f = np.zeros(n)
    band = np.zeros(n, dtype=np.bool_)
    nb = 0
    for j in range(n):
        w = qd[j]
        if fs[j] <= 0.0:
            continue
        if abs(w) >= vs:
            f[j] = -fc[j] if w > 0 else fc[j]
            tau[j] += f[j]
        else:
            band[j] = True
            nb += 1
    a0, ok = kn.forward_dynamics(q, qd, tau, ad)
    if nb == 0 or not ok:
        return a0, f, ok
    N = ad.N
    H = np.zeros(N * n)  # column j of ∂q̈/∂τ at j N (q̈ is affine in τ)
    e = tau.copy()
    for j in range(n):
        if band[j]:
            e[j] += 1.0
            a1, ok1 = kn.forward_dynamics(q, qd, e, ad)
            if not ok1:
                return a0, f, False
            e[j] -= 1.0
            for i in range(N):
                H[j * N + i] = a1[i] - a0[i]
    flags = np.zeros(n)
    for j in range(n):
        if band[j]:
            flags[j] = 1.0
    fb = np.zeros(n)
    qdd = a0.copy()
    _stick_forces(qdd, qd, H, flags, flags.copy(), fb, np.empty(n), np.empty(n * n), fc, fs,
                  tau_s, n, N)  # fmt: skip
    for j in range(n):
        if band[j]:
            f[j] = fb[j]
    return qdd, f, True


@njit(cache=True, nogil=True, inline="always")
def friction_workspace_size(N, n):
    """Scratch (float64) of :func:`friction_core`: τ, the band flags, the active flags, the
    band forces, the right-hand side (n each), the columns of ∂q̈/∂τ (N n), the stick
    system (n n) and one column being solved (N)."""
    return 5 * n + N * n + n * n + N


@njit(cache=True, nogil=True, error_model="numpy")
def friction_core(q, qd, tau_drive, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, fc, fs,
                  vs, tau_s, fw, qdd):  # fmt: skip
    """:func:`friction_dynamics` for a fast arm without gravity, allocation-free: q̈ into
    ``qdd``, returns ok.

    The arguments up to R are those of :func:`flexarm.model._kernels.fd_core` (the arm's
    arrays and its split workspace); ``fc``, ``fs`` (n,) the Coulomb and stiction levels
    (N m), ``vs`` the stick band (rad/s), ``tau_s`` the band's time constant (s), ``fw``
    :func:`friction_workspace_size` elements of scratch.  The same stick-band rule as
    :func:`friction_dynamics`; two things are computed another way, so the two agree to
    round-off, not bitwise: q̈ comes from the fast kernel instead of the dense model, and
    the column ∂q̈/∂τ_j = M⁻¹e_j of a joint in the band from the Cholesky factor that the
    kernel leaves in M, instead of a second forward dynamics with τ_j + 1 (q̈ is affine in
    τ).  Preconditions as :func:`flexarm.model._kernels.forward_dynamics_fast_ws`.
    """
    N = q.shape[0]
    tau = fw[0:n]
    band = fw[n : 2 * n]
    active = fw[2 * n : 3 * n]
    fb = fw[3 * n : 4 * n]
    b = fw[4 * n : 5 * n]
    H = fw[5 * n : 5 * n + N * n]  # column j of ∂q̈/∂τ at j N
    S = fw[5 * n + N * n : 5 * n + N * n + n * n]  # row r of the stick system at r n
    e = fw[5 * n + N * n + n * n : 5 * n + N * n + n * n + N]
    nb = 0
    for j in range(n):
        tau[j] = tau_drive[j]
        band[j] = 0.0
        fb[j] = 0.0
        w = qd[j]
        if fs[j] <= 0.0:
            continue
        if abs(w) >= vs:
            tau[j] += -fc[j] if w > 0 else fc[j]
        else:
            band[j] = 1.0
            nb += 1
    ok = kn.fd_core(q, qd, tau, n, ang, lp_r, lp_c, K, D, M, A, P, G, F, Fp, W, R, qdd)
    if nb == 0 or not ok:
        return ok
    for j in range(n):  # M⁻¹e_j from the factor left in M
        active[j] = band[j]
        if band[j] != 0.0:
            for i in range(N):
                e[i] = 0.0
            e[j] = 1.0
            kn.chol_solve_factored(N, M, e)
            for i in range(N):
                H[j * N + i] = e[i]
    _stick_forces(qdd, qd, H, band, active, fb, b, S, fc, fs, tau_s, n, N)
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _stick_forces(qdd, qd, H, band, active, fb, b, S, fc, fs, tau_s, n, N):
    """The stick band of :func:`friction_dynamics` and :func:`friction_core`, written once:
    given q̈ without the band's forces (``qdd``) and their columns ∂q̈/∂τ_j (``H``, column
    j at j N), the band forces ``fb`` that make q̈_j = −q̇_j/τ_s on every sticking joint;
    a joint whose force would exceed its stiction breaks away (±F_c), one at a time; then
    q̈ += H fb.  ``band``/``active``: flags (1.0/0.0; ``active`` = ``band`` on entry),
    ``b``, ``S``: scratch (n, n n)."""
    for _ in range(n):
        m = 0
        for r in range(n):
            if active[r] != 0.0:
                acc = qdd[r]
                for j in range(n):
                    if band[j] != 0.0 and active[j] == 0.0:
                        acc += H[j * N + r] * fb[j]
                b[m] = -qd[r] / tau_s - acc
                c = 0
                for j in range(n):
                    if active[j] != 0.0:
                        S[m * n + c] = H[j * N + r]
                        c += 1
                m += 1
        if m == 0:
            break
        _solve_small_into(S, n, b, m)  # the solution in b[:m]
        worst = -1
        excess = 0.0
        r = 0
        for j in range(n):
            if active[j] != 0.0:
                fb[j] = b[r]
                ex = abs(b[r]) - fs[j]
                if ex > excess:
                    excess = ex
                    worst = j
                r += 1
        if worst < 0:
            break
        fb[worst] = fc[worst] if fb[worst] > 0 else -fc[worst]
        active[worst] = 0.0
    for j in range(n):
        if band[j] != 0.0:
            for k in range(N):
                qdd[k] += H[j * N + k] * fb[j]


@njit(cache=True, nogil=True, error_model="numpy")
def _solve_small_into(A, lda, b, m):
    """Gaussian elimination with partial pivoting for the tiny stick systems (m <= n), in
    place: A (rows of stride ``lda``, overwritten) x = b[:m], x into b[:m]."""
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(A[r * lda + c]) > abs(A[p * lda + c]):
                p = r
        if p != c:
            for k in range(m):
                A[c * lda + k], A[p * lda + k] = A[p * lda + k], A[c * lda + k]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, m):
            f = A[r * lda + c] / A[c * lda + c]
            for k in range(c, m):
                A[r * lda + k] -= f * A[c * lda + k]
            b[r] -= f * b[c]
    for c in range(m - 1, -1, -1):
        t = b[c]
        for k in range(c + 1, m):
            t -= A[c * lda + k] * b[k]
        b[c] = t / A[c * lda + c]


# ---------------------------------------------------------------- LuGre friction
#: 4·sqrt(2e): the passivity bound of the velocity-dependent micro-damping, σ1·v_s ≤ this·F_c
#: (:func:`lugre_passivity_limit`)
LUGRE_PASSIVITY = 4.0 * math.sqrt(2.0 * math.e)


@njit(cache=True, nogil=True)
def lugre_friction(v, z, fc, fs, vs, sigma0, sigma1):
    """The LuGre friction of one joint (Canudas de Wit, Olsson, Åström, Lischinsky 1995).

    g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²) (the Stribeck curve), ż = v − σ0 |v| z / g(v),
    F = σ0 z + σ1(v) ż with the velocity-dependent micro-damping σ1(v) = σ1 exp(−(v/v_s)²)
    (the variant of Canudas de Wit et al. 1995, Sec. 3, with v_d = v_s; see
    :func:`lugre_passivity_limit` for why).  F is the friction force that opposes the
    motion (the joint feels −F); the viscous part σ2 v is the arm's ``joint_damping``, not
    here.  Units: v rad/s, z rad, F_c, F_s N·m, σ0 N·m/rad, σ1 N·m·s/rad, v_s rad/s.

    Returns (F, ż, σ0 |v| / g(v)): the last is the decay rate (1/s) of the bristle
    equation, the stiffness a fixed-step integrator must resolve.
    """
    r = v / vs
    e = math.exp(-r * r)
    g = fc + (fs - fc) * e
    a = sigma0 * abs(v) / g
    zd = v - a * z
    return sigma0 * z + sigma1 * e * zd, zd, a


@njit(cache=True, nogil=True)
def lugre_dynamics(q, qd, z, tau_drive, ad, fc, fs, vs, sigma0, sigma1):
    """q̈ and ż with LuGre joint friction (:func:`lugre_friction` per joint).

    Returns (q̈, ż (n,), friction forces F (n,), the largest bristle decay rate (1/s), ok).
    A joint with σ0 <= 0 has no LuGre friction (F = 0, ż = 0).  q̈ is the model's forward
    dynamics under τ_drive − F: one ``forward_dynamics`` per evaluation (no stick set to
    solve: the bristle state z carries the sticking)."""
    n = ad.n
    tau = tau_drive.copy()
    F = np.zeros(n)
    zd = np.zeros(n)
    amax = 0.0
    for j in range(n):
        if sigma0[j] <= 0.0:
            continue
        f, d, a = lugre_friction(qd[j], z[j], fc[j], fs[j], vs, sigma0[j], sigma1[j])
        F[j] = f
        zd[j] = d
        tau[j] -= f
        if a > amax:
            amax = a
    qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
    return qdd, zd, F, amax, ok


def lugre_passivity_limit(fc: float, vs: float) -> float:
    """The largest micro-damping σ1 (N·m·s/rad) for which the LuGre friction is dissipative
    at every velocity: σ1 ≤ 4 sqrt(2e) F_c / v_s.

    Derivation (storage V = ½ q̇ᵀ M q̇ + ½ qᵀ K q + ½ σ0 z², i.e. the arm's energy plus the
    bristles' spring energy; the arm's own damping only removes energy).  Per joint, with
    a = σ0 |v| / g(v) >= 0 and ż = v − a z, the friction's contribution to dV/dt is
    −v F + σ0 z ż − σ2 v² = −(σ1(v) + σ2) v² + σ1(v) a z v − σ0 a z² (σ2 the viscous
    joint damping >= 0), a quadratic form in (v, z) that is <= 0 iff
    4 (σ1(v) + σ2) g(v) >= σ1(v)² |v|.  With a constant σ1 this fails at large |v| unless
    σ2 grows with it (Barabanov & Ortega 2000 give the exact condition for that case);
    with σ1(v) = σ1 exp(−(v/v_s)²) it holds for every v if σ1(v) |v| <= 4 g(v), and since
    max_v |v| exp(−(v/v_s)²) = v_s / sqrt(2e) and g >= F_c, σ1 v_s <= 4 sqrt(2e) F_c is
    enough (sufficient, σ2 >= 0 not needed).  So the micro-damping acts where the joint
    is in pre-sliding (|v| ≲ v_s) and the friction can never feed energy into the arm.
    """
    return LUGRE_PASSIVITY * fc / vs


def check_lugre(owner, fc, fs, vs, sigma0, sigma1):
    """Check per-joint LuGre parameters (sequences of one value per joint) and ``vs``;
    a :class:`ParameterError` naming the parameter, unit, constraint and value.  A joint
    with no friction (F_c = F_s = 0) needs no bristles (σ0 = σ1 = 0 is allowed there)."""
    vs = v.real(owner, "stribeck_velocity", vs, "rad/s")
    if not (vs > 0 and math.isfinite(vs)):
        raise ParameterError(
            f"{owner}.stribeck_velocity must be > 0 and finite (rad/s), got {vs!r}"
        )
    for j, (c, s, s0, s1) in enumerate(zip(fc, fs, sigma0, sigma1, strict=True)):
        if c == 0 and s == 0 and s0 == 0 and s1 == 0:
            continue
        if not c > 0:
            raise ParameterError(
                f"{owner}.coulomb[{j}] must be > 0 (N·m) with LuGre friction on the joint "
                f"(g(v) >= F_c divides the bristle equation), got {c!r}"
            )
        if not (s0 > 0 and math.isfinite(s0)):
            raise ParameterError(
                f"{owner}.bristle_stiffness[{j}] must be > 0 and finite (N·m/rad) with LuGre "
                f"friction on the joint, got {s0!r}"
            )
        lim = lugre_passivity_limit(c, vs)
        if not (s1 >= 0 and s1 <= lim):
            raise ParameterError(
                f"{owner}.bristle_damping[{j}] must be within [0, 4·sqrt(2e)·F_c/v_s] = "
                f"[0, {lim:.6g}] (N·m·s/rad; passivity, F_c={c!r} N·m, v_s={vs!r} rad/s), "
                f"got {s1!r}"
            )


# ---------------------------------------------------------------- Python classes
def _per_joint(owner, name, value, length, unit, *, positive, what="joint"):
    """A scalar or a vector of ``length`` (one per joint), >= 0 (or > 0), never NaN; inf
    only where ``positive`` (limits)."""
    arr = v.float_array(owner, name, value, unit)
    if arr.ndim == 0:
        arr = np.full(length, float(arr))
    elif arr.ndim != 1 or arr.shape[0] != length:
        raise ParameterError(
            f"{owner}.{name} must be a number or {length} numbers (one per {what}) ({unit}), "
            f"got shape {arr.shape}: {value!r}"
        )
    _check_values(owner, name, arr, unit, positive)
    return arr


def _check_values(owner, name, arr, unit, positive):
    arr = np.atleast_1d(arr)
    for x in arr:
        if math.isnan(x):
            raise ParameterError(f"{owner}.{name} must be a number ({unit}), got NaN in {arr}")
        if positive and not x > 0:
            raise ParameterError(
                f"{owner}.{name} must be > 0 ({unit}; inf = none), got {float(x)!r}"
            )
        if not positive and not (x >= 0 and math.isfinite(x)):
            raise ParameterError(
                f"{owner}.{name} must be >= 0 and finite ({unit}), got {float(x)!r}"
            )


def _early(owner, name, value, unit, positive):
    """Check what can be checked without the arm: numbers, not NaN, the sign."""
    arr = v.float_array(owner, name, value, unit)
    if arr.ndim > 1:
        raise ParameterError(
            f"{owner}.{name} must be a number or a list of numbers ({unit}), got {value!r}"
        )
    _check_values(owner, name, arr, unit, positive)
    return float(arr) if arr.ndim == 0 else tuple(float(x) for x in arr)


def _samples(owner, name, delay, Ts) -> int:
    """A delay (s) as a whole number of samples of Ts (relative tolerance DELAY_RTOL)."""
    ratio = delay / Ts
    d = round(ratio)
    if abs(ratio - d) > DELAY_RTOL * max(1.0, ratio):
        raise ParameterError(
            f"{owner}.{name} must be a whole number of samples (s): {name}/Ts = {ratio:.10g} "
            f"({name}={delay!r} s, Ts={Ts!r} s)"
        )
    return int(d)


@dataclass(frozen=True)
class Actuator:
    """The drive between the command u and the joint torque τ (applied once per sample).

    torque_limit : N·m, > 0, scalar or one per joint; τ is clipped to ±torque_limit
        (inf: none).
    rate_limit : N·m/s, > 0, scalar or per joint: |τ_k − τ_{k−1}| ≤ rate_limit·Ts
        (τ_{−1} = 0; inf: none).
    delay : s, >= 0, a whole number of samples d: τ_k is made from u_{k−d} (0 before t = 0).
    noise_std : N·m, >= 0, scalar or per joint: white noise added to τ each sample.
    time_constant : s, >= 0, scalar or per joint: first-order lag of the drive,
        τ̇_a = (v − τ_a)/T on the delayed, saturated command v held over the sample
        (τ_a = 0 at t = 0; 0: none).  Discretised exactly per sample: the torque applied
        over [t_k, t_{k+1}) is the lag's mean over it, v_k + (τ_a,k − v_k)(T/Ts)(1 − a),
        a = exp(−Ts/T), and τ_a,k+1 = v_k + (τ_a,k − v_k)·a.  The impulse over each sample
        is exact; the exponential's shape inside a sample is not resolved (the plant gets
        the mean, held), an error O(Ts²) in the state.

    Order: delay, saturation, lag, rate limit, noise (see :mod:`flexarm.sim.effects`).
    """

    torque_limit: float | tuple = math.inf
    rate_limit: float | tuple = math.inf
    delay: float = 0.0
    noise_std: float | tuple = 0.0
    time_constant: float | tuple = 0.0

    def __post_init__(self) -> None:
        own = "Actuator"
        object.__setattr__(
            self, "torque_limit", _early(own, "torque_limit", self.torque_limit, "N·m", True)
        )
        object.__setattr__(
            self, "rate_limit", _early(own, "rate_limit", self.rate_limit, "N·m/s", True)
        )
        object.__setattr__(self, "delay", v.nonnegative(own, "delay", self.delay, "s"))
        object.__setattr__(
            self, "noise_std", _early(own, "noise_std", self.noise_std, "N·m", False)
        )
        object.__setattr__(
            self, "time_constant", _early(own, "time_constant", self.time_constant, "s", False)
        )

    @property
    def is_off(self) -> bool:
        lim = np.atleast_1d(self.torque_limit)
        rate = np.atleast_1d(self.rate_limit)
        return (
            bool(np.all(np.isinf(lim)) and np.all(np.isinf(rate)))
            and self.delay == 0.0
            and not np.any(np.atleast_1d(self.noise_std) > 0)
            and not np.any(np.atleast_1d(self.time_constant) > 0)
        )


@dataclass(frozen=True)
class Sensor:
    """What the controller measures (applied once per sample; the logged state is true).

    angle_noise_std : rad, >= 0, scalar or per joint, on the joint angles.
    rate_noise_std : rad/s, >= 0, scalar or per joint, on the joint rates.
    deflection_noise_std : m, >= 0, scalar or one per modal coordinate.
    quantization : rad, >= 0, scalar or per joint: the angle is rounded to the nearest
        multiple of this encoder step (0: none).
    delay : s, >= 0, a whole number of samples d: the controller sees x_{k−d} (x_0 before
        t = 0).

    Order: delay, noise, quantisation (see :mod:`flexarm.sim.effects`).
    """

    angle_noise_std: float | tuple = 0.0
    rate_noise_std: float | tuple = 0.0
    deflection_noise_std: float | tuple = 0.0
    quantization: float | tuple = 0.0
    delay: float = 0.0

    def __post_init__(self) -> None:
        own = "Sensor"
        for name, unit in (
            ("angle_noise_std", "rad"),
            ("rate_noise_std", "rad/s"),
            ("deflection_noise_std", "m"),
            ("quantization", "rad"),
        ):
            object.__setattr__(self, name, _early(own, name, getattr(self, name), unit, False))
        object.__setattr__(self, "delay", v.nonnegative(own, "delay", self.delay, "s"))

    @property
    def is_off(self) -> bool:
        vals = (self.angle_noise_std, self.rate_noise_std, self.deflection_noise_std)
        return (
            not any(np.any(np.atleast_1d(x) > 0) for x in vals)
            and not np.any(np.atleast_1d(self.quantization) > 0)
            and self.delay == 0.0
        )


@dataclass(frozen=True)
class Friction:
    """Karnopp joint friction, inside the RK4 stages (viscous friction stays
    ``arm.joint_damping``).

    coulomb : N·m, >= 0, scalar or per joint: the sliding friction F_c.
    stiction : N·m, >= coulomb, scalar or per joint (default: coulomb): the largest
        friction a sticking joint can take before it breaks away.
    stick_velocity : rad/s, > 0: half-width of the stick band |ω| < v_s.

    In the band the friction holds the joint (θ̈ = −ω/τ_s with τ_s = 4 RK4 steps), up to
    the stiction; see :func:`friction_dynamics` and, for a fast arm, :func:`friction_core`
    (the one the loop runs).  Loops with friction run alone (not in lockstep groups).
    """

    coulomb: float | tuple = 0.0
    stiction: float | tuple | None = None
    stick_velocity: float = 0.01

    def __post_init__(self) -> None:
        own = "Friction"
        c = _early(own, "coulomb", self.coulomb, "N·m", False)
        object.__setattr__(self, "coulomb", c)
        st = c if self.stiction is None else _early(own, "stiction", self.stiction, "N·m", False)
        object.__setattr__(self, "stiction", st)
        ca, sa = np.atleast_1d(c), np.atleast_1d(st)
        if (ca.size == 1 or sa.size == 1 or ca.size == sa.size) and np.any(sa < ca):
            raise ParameterError(
                f"Friction.stiction must be >= coulomb (N·m), got stiction={st!r}, coulomb={c!r}"
            )
        object.__setattr__(
            self, "stick_velocity", v.positive(own, "stick_velocity", self.stick_velocity, "rad/s")
        )

    @property
    def is_off(self) -> bool:
        return not (
            np.any(np.atleast_1d(self.coulomb) > 0) or np.any(np.atleast_1d(self.stiction) > 0)
        )


def _signed(owner, name, value, unit):
    """A finite number (any sign) or a list of them, as a float or a tuple of floats."""
    arr = v.float_array(owner, name, value, unit)
    if arr.ndim > 1:
        raise ParameterError(
            f"{owner}.{name} must be a number or a list of numbers ({unit}), got {value!r}"
        )
    for x in np.atleast_1d(arr):
        if not math.isfinite(x):
            raise ParameterError(
                f"{owner}.{name} must be finite ({unit}), got {float(x)!r} in {value!r}"
            )
    return float(arr) if arr.ndim == 0 else tuple(float(x) for x in arr)


def _joint_row(owner, name, value, n, unit):
    """A number (every joint) or n numbers as an (n,) array."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(
            f"{owner}.{name} must be a number or {n} numbers (one per joint) ({unit}), got "
            f"{value!r}"
        )
    return arr.copy()


@dataclass(frozen=True)
class TorqueDisturbance:
    """External joint torques d(t) (N·m) added to the actuator's τ in the plant.

    Held over each sample (zero-order hold at t_k, like u); not part of the logged ``tau``
    (the actuator's output) but logged in the result's ``f_d`` (with the paper's sinusoid,
    when there is one).  The law's u and u_in are not changed.  The parts add up:

    constant : N·m, finite, scalar or per joint.
    times, values : a tabulated torque: ``times`` (s) strictly increasing and finite,
        ``values`` one row per time (N·m), each a number (every joint) or one per joint;
        linear interpolation at t_k, the first and last values held outside the table.
    pulses : ((start s >= 0, duration s > 0, amplitude N·m scalar or per joint), ...):
        rectangular pulses, ``amplitude`` on the samples with start <= t_k < start +
        duration (an edge within 1e-9·Ts counts as reached).  A pulse shorter than Ts could
        fall between two samples and be missed: a duration < Ts is refused when the loop
        is built (``PlantEffects.resolve``); overlapping pulses add.
    noise_std : N·m, >= 0, scalar or per joint: the standard deviation of a stationary
        Gaussian noise, seeded from ``PlantEffects.seed`` (a stream of its own: the
        actuator's and sensor's noise of that seed stay the same).
    noise_bandwidth : Hz, > 0 (default inf): the noise is white standard-normal rows
        low-pass filtered by a 2nd-order Butterworth with its −3 dB point here, rescaled to
        ``noise_std``; at or above the Nyquist frequency 1/(2 Ts) it is white at the
        sample rate (see :mod:`flexarm.sim.effects`).
    """

    constant: float | tuple = 0.0
    times: tuple = ()
    values: tuple = ()
    pulses: tuple = ()
    noise_std: float | tuple = 0.0
    noise_bandwidth: float = math.inf

    def __post_init__(self) -> None:
        own = "TorqueDisturbance"
        object.__setattr__(self, "constant", _signed(own, "constant", self.constant, "N·m"))
        times = v.float_array(own, "times", self.times, "s")
        if times.ndim != 1:
            raise ParameterError(f"{own}.times must be a list of numbers (s), got {self.times!r}")
        for x in times:
            if not math.isfinite(x):
                raise ParameterError(
                    f"{own}.times must be finite (s), got {float(x)!r} in {self.times!r}"
                )
        if times.size > 1 and not np.all(np.diff(times) > 0):
            j = int(np.argmax(~(np.diff(times) > 0)))
            raise ParameterError(
                f"{own}.times must be strictly increasing (s), got times[{j}]="
                f"{float(times[j])!r} then times[{j + 1}]={float(times[j + 1])!r}"
            )
        if not isinstance(self.values, tuple | list | np.ndarray):
            raise ParameterError(
                f"{own}.values must be a list with one row per time (N·m), got {self.values!r}"
            )
        values = tuple(
            _signed(own, f"values[{j}]", row, "N·m") for j, row in enumerate(self.values)
        )
        if len(values) != times.size:
            raise ParameterError(
                f"{own}.values must have one row per time (N·m): {times.size} times, got "
                f"{len(values)} rows"
            )
        object.__setattr__(self, "times", tuple(float(x) for x in times))
        object.__setattr__(self, "values", values)
        if not isinstance(self.pulses, tuple | list):
            raise ParameterError(
                f"{own}.pulses must be a list of (start s, duration s, amplitude N·m), got "
                f"{self.pulses!r}"
            )
        pulses = []
        for j, p in enumerate(self.pulses):
            if isinstance(p, str | bytes) or not isinstance(p, tuple | list) or len(p) != 3:
                raise ParameterError(
                    f"{own}.pulses[{j}] must be (start s, duration s, amplitude N·m), got {p!r}"
                )
            start = v.nonnegative(own, f"pulses[{j}].start", p[0], "s")
            dur = v.positive(own, f"pulses[{j}].duration", p[1], "s")
            amp = _signed(own, f"pulses[{j}].amplitude", p[2], "N·m")
            pulses.append((start, dur, amp))
        object.__setattr__(self, "pulses", tuple(pulses))
        object.__setattr__(
            self, "noise_std", _early(own, "noise_std", self.noise_std, "N·m", False)
        )
        bw = v.real(own, "noise_bandwidth", self.noise_bandwidth, "Hz")
        if not bw > 0:
            raise ParameterError(f"{own}.noise_bandwidth must be > 0 (Hz; inf = white), got {bw!r}")
        object.__setattr__(self, "noise_bandwidth", bw)

    @property
    def is_off(self) -> bool:
        def zero(x):
            return not np.any(np.atleast_1d(x) != 0)

        return (
            zero(self.constant)
            and all(zero(row) for row in self.values)
            and all(zero(p[2]) for p in self.pulses)
            and zero(self.noise_std)
        )


@dataclass(frozen=True)
class PlantEffects:
    """The plant effects of a loop: an :class:`Actuator`, a :class:`Sensor`, a
    :class:`Friction`, a :class:`TorqueDisturbance` (each may be None) and the ``seed``
    (an integer >= 0) of the noise."""

    actuator: Actuator | None = None
    sensor: Sensor | None = None
    seed: int = 0
    friction: Friction | None = None
    disturbance: TorqueDisturbance | None = None

    def __post_init__(self) -> None:
        if self.actuator is not None and not isinstance(self.actuator, Actuator):
            raise TypeError(
                f"PlantEffects.actuator must be an Actuator or None, got "
                f"{type(self.actuator).__name__}"
            )
        if self.sensor is not None and not isinstance(self.sensor, Sensor):
            raise TypeError(
                f"PlantEffects.sensor must be a Sensor or None, got {type(self.sensor).__name__}"
            )
        if self.friction is not None and not isinstance(self.friction, Friction):
            raise TypeError(
                f"PlantEffects.friction must be a Friction or None, got "
                f"{type(self.friction).__name__}"
            )
        if self.disturbance is not None and not isinstance(self.disturbance, TorqueDisturbance):
            raise TypeError(
                f"PlantEffects.disturbance must be a TorqueDisturbance or None, got "
                f"{type(self.disturbance).__name__}"
            )
        object.__setattr__(self, "seed", v.integer("PlantEffects", "seed", self.seed, 0))

    @property
    def is_off(self) -> bool:
        parts = (self.actuator, self.sensor, self.friction, self.disturbance)
        return all(e is None or e.is_off for e in parts)

    def resolve(self, n: int, N: int, Ts: float) -> ResolvedEffects:
        """Check the effects against an arm of n joints and N coordinates and a sample
        period Ts (lengths, whole-sample delays) and build their compiled form."""
        return ResolvedEffects(self, n, N, Ts)


class ResolvedEffects:
    """:class:`PlantEffects` checked for one loop: the record for the compiled loop, the
    initial state of the delay lines and the noise table (drawn in sample order, grown on
    demand: row k depends on the seed and k only)."""

    def __init__(self, fx: PlantEffects, n: int, N: int, Ts: float) -> None:
        self.effects = fx
        self.n, self.N = n, N
        a = fx.actuator if fx.actuator is not None else Actuator()
        s = fx.sensor if fx.sensor is not None else Sensor()
        lim = _per_joint("Actuator", "torque_limit", a.torque_limit, n, "N·m", positive=True)
        rate = _per_joint("Actuator", "rate_limit", a.rate_limit, n, "N·m/s", positive=True)
        an = _per_joint("Actuator", "noise_std", a.noise_std, n, "N·m", positive=False)
        sa = _per_joint("Sensor", "angle_noise_std", s.angle_noise_std, n, "rad", positive=False)
        sr = _per_joint("Sensor", "rate_noise_std", s.rate_noise_std, n, "rad/s", positive=False)
        sd = _per_joint(
            "Sensor",
            "deflection_noise_std",
            s.deflection_noise_std,
            N - n,
            "m",
            positive=False,
            what="modal coordinate",
        )
        qz = _per_joint("Sensor", "quantization", s.quantization, n, "rad", positive=False)
        tc = _per_joint("Actuator", "time_constant", a.time_constant, n, "s", positive=False)
        da = _samples("Actuator", "delay", a.delay, Ts)
        dsn = _samples("Sensor", "delay", s.delay, Ts)
        f = fx.friction if fx.friction is not None else Friction()
        fc = _per_joint("Friction", "coulomb", f.coulomb, n, "N·m", positive=False)
        fs = _per_joint("Friction", "stiction", f.stiction, n, "N·m", positive=False)
        if np.any(fs < fc):
            j = int(np.argmax(fs < fc))
            raise ParameterError(
                f"Friction.stiction must be >= coulomb (N·m) on every joint, got stiction="
                f"{fs[j]!r} < coulomb={fc[j]!r} on joint {j + 1}"
            )
        self.act_on = not a.is_off
        self.sens_on = not s.is_off
        self.fric_on = not f.is_off
        lag_on = bool(np.any(tc > 0))
        lag_a = np.zeros(n)
        lag_b = np.zeros(n)
        for i in range(n):
            if tc[i] > 0:
                r = Ts / tc[i]
                lag_a[i] = math.exp(-r)
                lag_b[i] = -math.expm1(-r) / r
        self._lag = (lag_on, lag_a, lag_b)
        d = fx.disturbance if fx.disturbance is not None else TorqueDisturbance()
        self._dist = _DisturbanceTable(d, n, Ts, fx.seed)
        self.dist_on = not d.is_off
        act_noise = bool(np.any(an > 0))
        sens_noise = bool(np.any(sa > 0) or np.any(sr > 0) or np.any(sd > 0))
        self._scale = np.concatenate([an, sa, sd, sr])
        self._noisy = act_noise or sens_noise
        self._gen = np.random.Generator(np.random.PCG64(fx.seed)) if self._noisy else None
        self._table = np.zeros((0, 2 * n + N))
        self._fric = (self.fric_on, fc, fs, float(f.stick_velocity))
        self._fixed = (
            self.act_on,
            act_noise,
            da,
            lim,
            rate * Ts,
            self.sens_on,
            sens_noise,
            dsn,
            qz,
        )

    @property
    def is_off(self) -> bool:
        return not (self.act_on or self.sens_on or self.fric_on or self.dist_on)

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The effects' state at t = 0: actuator delay line 0, τ_{−1} = 0, the lag's τ_a = 0
        (with a lag), the sensor's delay line x0."""
        da, dsn = self._fixed[2], self._fixed[7]
        n = self.n
        base = da * n + n + (n if self._lag[0] else 0)  # as _sensor_base
        es = np.zeros(base + dsn * x0.shape[0])
        es[base:] = np.tile(x0, dsn)
        return es

    def noise_rows(self, rows: int) -> np.ndarray:
        """The first ``rows`` rows of the noise table (scaled), drawn in sample order."""
        if not self._noisy:
            return self._table
        have = self._table.shape[0]
        if rows > have:
            new = max(rows, 2 * have) - have
            z = self._gen.standard_normal((new, self._scale.shape[0])) * self._scale
            self._table = np.concatenate([self._table, z])
        return self._table

    def disturbance_rows(self, rows: int) -> np.ndarray:
        """The first ``rows`` rows (at least) of the disturbance table d (N·m), no rows
        when there is no disturbance."""
        return self._dist.rows(rows) if self.dist_on else self._dist.empty

    def data(self, rows: int) -> EffectsData:
        """The record for a loop that logs rows 0 .. rows − 1."""
        return EffectsData(
            *self._fixed,
            self.noise_rows(rows),
            *self._fric,
            *self._lag,
            self.dist_on,
            self.disturbance_rows(rows),
        )

    def describe(self) -> str:
        return repr(self.effects)


def no_effects_data(n: int) -> EffectsData:
    """The "off" record (for callers without effects)."""
    return EffectsData(
        False, False, 0, np.full(n, np.inf), np.full(n, np.inf), False, False, 0,
        np.zeros(n), np.zeros((0, 3 * n)), False, np.zeros(n), np.zeros(n), 1.0,
        False, np.zeros(n), np.zeros(n), False, np.zeros((0, n)),
    )  # fmt: skip


class _DisturbanceTable:
    """The table d (rows, n) of a :class:`TorqueDisturbance` at t_k = k·Ts, grown on
    demand in sample order (row k depends on k and the seed only; see the module
    docstring for the noise's stream, filter, initial state and scale)."""

    def __init__(self, d: TorqueDisturbance, n: int, Ts: float, seed: int) -> None:
        own = "TorqueDisturbance"
        self.n, self.Ts = n, Ts
        self.empty = np.zeros((0, n))
        self.constant = _joint_row(own, "constant", d.constant, n, "N·m")
        self.times = np.asarray(d.times, dtype=float)
        self.values = np.array(
            [_joint_row(own, f"values[{j}]", row, n, "N·m") for j, row in enumerate(d.values)]
        ).reshape(len(d.values), n)
        self.pulses = []
        for j, (start, dur, amp) in enumerate(d.pulses):
            if dur < Ts * (1.0 - DELAY_RTOL):
                raise ParameterError(
                    f"{own}.pulses[{j}].duration must be >= the sample period Ts (s; a "
                    f"shorter pulse may fall between two samples), got {dur!r} s < Ts={Ts!r} s"
                )
            amp = _joint_row(own, f"pulses[{j}].amplitude", amp, n, "N·m")
            self.pulses.append((start, start + dur, amp))
        std = _per_joint(own, "noise_std", d.noise_std, n, "N·m", positive=False)
        self.noisy = bool(np.any(std > 0))
        self.white = not d.noise_bandwidth < 0.5 / Ts
        self.table = np.zeros((0, n))
        self.gen = None
        if not self.noisy:
            return
        ss = np.random.SeedSequence(seed, spawn_key=(DIST_STREAM,))
        self.gen = np.random.Generator(np.random.PCG64(ss))
        if self.white:
            self.scale = std
            return
        from scipy.linalg import solve_discrete_lyapunov
        from scipy.signal import butter

        self.sos = butter(2, d.noise_bandwidth, btype="low", fs=1.0 / Ts, output="sos")
        ((b0, b1, b2, _a0, a1, a2),) = self.sos
        # sosfilt's state (transposed direct form II): y = b0 x + z0, z0' = (b1 − a1 b0) x
        # − a1 z0 + z1, z1' = (b2 − a2 b0) x − a2 z0; P = A P Aᵀ + B Bᵀ its stationary
        # covariance, σ_f² = P00 + b0² the output variance for unit white input
        A = np.array([[-a1, 1.0], [-a2, 0.0]])
        B = np.array([b1 - a1 * b0, b2 - a2 * b0])
        P = solve_discrete_lyapunov(A, np.outer(B, B))
        self.gain = math.sqrt(P[0, 0] + b0 * b0)
        self.scale = std / self.gain
        w, V = np.linalg.eigh(P)
        L = V * np.sqrt(np.maximum(w, 0.0))  # L Lᵀ = P
        z0 = self.gen.standard_normal((2, n))  # the stationary initial state, per joint
        self.zi = (L @ z0)[None, :, :]  # (sections, 2, n)

    def _noise(self, count: int) -> np.ndarray:
        z = self.gen.standard_normal((count, self.n))
        if self.white:
            return z * self.scale
        from scipy.signal import sosfilt

        y, self.zi = sosfilt(self.sos, z, axis=0, zi=self.zi)
        return y * self.scale

    def rows(self, rows: int) -> np.ndarray:
        have = self.table.shape[0]
        if rows <= have:
            return self.table
        new = max(rows, 2 * have) - have
        k = np.arange(have, have + new)
        t = k * self.Ts  # as the loop's t_k = k·Ts
        d = np.broadcast_to(self.constant, (new, self.n)).copy()
        if self.times.size:
            for j in range(self.n):
                d[:, j] += np.interp(t, self.times, self.values[:, j])
        tol = DELAY_RTOL * self.Ts
        for start, end, amp in self.pulses:
            on = (t >= start - tol) & (t < end - tol)
            d[on] += amp
        if self.noisy:
            d += self._noise(new)
        self.table = np.concatenate([self.table, d])
        return self.table
