"""Plain numpy/scipy reference implementation: the baseline flexarm must beat.

Run ``python benchmarks/reference_numpy.py`` (``--quick``: 1-s horizon; ``--method both``:
run the baseline with RK45 and with DOP853 and compare them).  It

1. checks the numpy model (M, S, q̈) against flexarm's ``FlexibleArm.mass_matrix``,
   ``bias_forces``, ``forward_dynamics`` at random states (relative error <= 1e-10
   required; paper arm with first-order and full inertia, 3 links x 3 modes, rigid),
2. runs the "feasible-case2" (docs/reproduction.md) closed loop (backstepping + disturbance observer,
   B = M11(q)⁻¹, Ts = 1 ms, amplitude 0.1 rad, f_d = 0.5 + 0.5 sin t, ζ = 0.02, T = 10 s)
   with a plain ``scipy.integrate.solve_ivp`` restarted at every sample (zero-order hold),
3. runs flexarm's own compiled loop on the same configuration and prints the timings,
   the speed ratio and the max difference of y between the two; and, to show that this
   difference is flexarm's RK4 truncation error at 1 ms, the difference to flexarm run
   with RK4 at Ts/4.

What is *not* flexarm here: every per-step computation (kinematic Jacobians, M, the
Christoffel terms S, q̈, outputs, controller law, observer update, ZOH loop) is numpy /
scipy code in this file.  Only constant parameters are read from flexarm: the arrays of
``arm.data`` (per-link Gram matrices, tip values/slopes of the mode shapes, rotational
inertia, K, D, index layout).  The controller gains are written out below; C is rebuilt
here from the tip values (and checked against the flexarm controller's C).

Model (the Gram formulation of ``flexarm/model/_kernels.py``'s docstring):
link i's point at abscissa x has velocity, in link i's root frame,
``Σ_a b_a(x) X_a q̇`` with ``b = [1, x, φ_i1(x)..φ_im(x)]``; hence
``M = Σ_i Σ_ab G_i,ab X_aᵀ X_b + M_rot``.  In the first-order model each X_a is split
into X⁰ (δ = 0) plus X¹ (linear in δ) and ``M = Σ G(X⁰ᵀX⁰ + X⁰ᵀX¹ + X¹ᵀX⁰) + M_rot``.
S = Ṁq̇ − ½ ∂(q̇ᵀMq̇)/∂q by complex step: M is evaluated at the N + 1 complex points
``q + ih q̇`` and ``q + ih e_k`` in *one* batched (vectorised) numpy call; the real part
of those evaluations is M(q) itself (to round-off, h = 1e-30), so one batched call gives
M, Ṁq̇ and the gradient together.  q̈ by ``numpy.linalg.solve``.

Baseline integrator (documented choice): ``solve_ivp(method="RK45")`` with scipy's
default tolerances (rtol = 1e-3, atol = 1e-6), restarted on every [t_k, t_k + Ts]: what
an ordinary scipy user writes.  On this problem it is already more accurate than
flexarm's fixed-step RK4 at 1 ms (it agrees with DOP853 at rtol = 1e-8 to ~5e-9 rad,
while both differ from flexarm by ~1e-6 rad).  ``--method DOP853`` uses DOP853 with
rtol = 1e-8, atol = 1e-10 instead (14 instead of 8 RHS evaluations per sample).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

CS_H = 1e-30  # complex-step size

# ----------------------------------------------------------------------------------
# feasible-case2 configuration (docs/model.md §8, §10/§4), written out here rather than read from
# flexarm's controller so that the baseline is an independent implementation.
TS = 1e-3
ALPHA = np.array([0.9, 0.81])
K1 = np.diag([2.0, 2.0])
K2 = np.diag([2.0, 2.0])
KD2 = np.diag([5.0, 5.0])
K_DELTA = np.array([[0.1, 0.1, 0.0, 0.0], [0.0, 0.0, 10.0, 10.0]])
K_DELTA_DOT = np.array([[0.6325, 0.6325, 0.0, 0.0], [0.0, 0.0, 6.3246, 6.3246]])
AMPLITUDE = 0.1  # y_r = −0.1 cos(2πt)
FREQ = 1.0  # Hz
FD_OFFSET, FD_AMPL, FD_OMEGA = 0.5, 0.5, 1.0  # f_d = 0.5 + 0.5 sin t, both joints
ZETA = 0.02
T_FINAL = 10.0

METHODS = {
    "RK45": dict(method="RK45"),  # scipy defaults: rtol=1e-3, atol=1e-6
    "DOP853": dict(method="DOP853", rtol=1e-8, atol=1e-10),
}


# ================================================================== numpy arm model
class NumpyArm:
    """The assumed-modes model in vectorised numpy, built from the constant data arrays.

    Layout: the 2 x N Jacobians X_a of every link and basis function are stacked into one
    (R, N) matrix, row ``(i, a, r)`` = link i, basis a, component r (0 axial, 1
    perpendicular); the Gram matrices become one block-diagonal (R, R) matrix
    ``Gb = diag(G_i ⊗ I_2)``, so that ``M = sym(X⁰ᵀ Gb (X⁰ + 2X¹)) + M_rot`` is two batched
    matrix products.  The parts of X that are linear in δ with constant coefficients are
    one constant linear map of q; only the root Jacobians need the link-by-link recursion.
    """

    def __init__(self, data) -> None:
        if float(data.gravity) != 0.0:
            raise ValueError("NumpyArm: gravity is not implemented in the reference")
        self.n = n = int(data.n)
        self.N = N = int(data.N)
        self.first_order = bool(data.first_order)
        off = np.asarray(data.off, dtype=int)
        nm = np.asarray(data.nm, dtype=int)
        length = np.asarray(data.length, dtype=float)
        gram = np.asarray(data.gram, dtype=float)  # (n, mb, mb), zero-padded
        self.m_rot = np.asarray(data.m_rot, dtype=float)
        self.K = np.asarray(data.K, dtype=float)
        self.D = np.asarray(data.D, dtype=float)
        mb = gram.shape[1]
        self.R = R = n * mb * 2
        row = lambda i, b, r: (i * mb + b) * 2 + r  # noqa: E731
        idx = [off[i] + np.arange(nm[i]) for i in range(n)]
        e = [np.asarray(data.e[i, : nm[i]], dtype=float) for i in range(n)]
        g = [np.asarray(data.g[i, : nm[i]], dtype=float) for i in range(n)]
        # a_i = ∂ϕ_i/∂q, ϕ_i = θ_1 + .. + θ_i + Σ_{k<i} φ_k'(l_k)ᵀ δ_k (constant)
        a = np.zeros((n, N))
        for i in range(n):
            a[i, : i + 1] = 1.0
            for k in range(i):
                a[i, idx[k]] = g[k]
        Gb = np.zeros((R, R))
        xc = np.zeros((R, N))  # q-independent part of X⁰
        lin = np.zeros((N, R, N))  # the axial rows −δ_ij a_i (from −ϕ̇ w): X = q @ lin
        for i in range(n):
            s = row(i, 0, 0)
            Gb[s : s + 2 * mb, s : s + 2 * mb] = np.kron(gram[i], np.eye(2))
            xc[row(i, 1, 1)] = a[i]  # x-basis: ϕ̇ x, perpendicular
            for j, k in enumerate(idx[i]):
                xc[row(i, 2 + j, 1), k] = 1.0  # δ̇_ij, perpendicular
                lin[k, row(i, 2 + j, 0)] = -a[i]
        self.Gb, self.xc = Gb, xc
        self.rows_link = 2 * mb  # rows of X per link
        self.lin = lin.reshape(N, R * N)
        # tip of link i in its own frame: J + [−(eᵀδ) aᵀ; l aᵀ + êᵀ]
        self.E = np.zeros((N, n))  # q @ E = tip deflections eᵀδ of every link
        self.Gs = np.zeros((N, n))  # q @ Gs = tip slopes gᵀδ
        self.tip0, self.tip_a = [], []
        for i in range(n):
            self.E[idx[i], i] = e[i]
            self.Gs[idx[i], i] = g[i]
            t0 = np.zeros((2, N))
            t0[1] = length[i] * a[i]
            t0[1, idx[i]] += e[i]
            ta = np.zeros((2, N))
            ta[0] = -a[i]
            self.tip0.append(t0)
            self.tip_a.append(ta)
        self.eye2 = np.eye(2)
        self.sw = np.array([[0.0, 1.0], [-1.0, 0.0]])  # d/dψ R(−ψ) = R(−ψ) sw

    # ------------------------------------------------------------------ Jacobians
    def _jacobians(self, Q):
        """Stacked X⁰, X¹ for a batch Q (P, N): arrays (P, R, N) of Q's dtype."""
        P = Q.shape[0]
        R, N = self.R, self.N
        lin = (Q @ self.lin).reshape(P, R, N)
        if self.first_order:
            X0 = np.empty((P, R, N), dtype=Q.dtype)
            X0[:] = self.xc
            X1 = lin
        else:
            X0 = lin + self.xc
            X1 = None
        if self.n == 1:
            return X0, X1
        ED = (Q @ self.E)[:, :, None, None]  # tip deflections
        GD = (Q @ self.Gs)[:, :, None, None]  # tip slopes
        TH = Q[:, 1:, None, None]
        if self.first_order:
            Rm = np.cos(TH) * self.eye2 + np.sin(TH) * self.sw  # R(−θ_{i+1}), (P, n−1, 2, 2)
        else:
            PS = TH + GD[:, :-1]
            Rm = np.cos(PS) * self.eye2 + np.sin(PS) * self.sw  # R(−θ_{i+1} − gᵀδ_i)
        J0 = J1 = None  # root Jacobian of link 1 is zero
        for i in range(self.n - 1):
            Y0 = self.tip0[i] if J0 is None else J0 + self.tip0[i]
            Ya = ED[:, i] * self.tip_a[i]
            r = self.rows_link * (i + 1)  # first row of link i+1 (basis 0)
            if self.first_order:
                Y1 = Ya if J1 is None else J1 + Ya
                # first-order part of R(−θ − gᵀδ) Y: R(−θ)(Y1 + gᵀδ sw Y0)
                J1 = Rm[:, i] @ (Y1 + GD[:, i] * (self.sw @ Y0))
                J0 = Rm[:, i] @ Y0
                X1[:, r : r + 2] = J1
            else:
                J0 = Rm[:, i] @ (Y0 + Ya)
            X0[:, r : r + 2] = J0
        return X0, X1

    def mass_matrix_batch(self, Q):
        """M at every row of Q (P, N), real or complex: (P, N, N)."""
        X0, X1 = self._jacobians(Q)
        W = self.Gb @ (X0 + 2.0 * X1) if X1 is not None else self.Gb @ X0
        T = np.swapaxes(X0, 1, 2) @ W
        return 0.5 * (T + np.swapaxes(T, 1, 2)) + self.m_rot

    def mass_matrix(self, q):
        return self.mass_matrix_batch(np.asarray(q, dtype=float)[None, :])[0]

    def _complex_batch(self, q, qd):
        """M(q), Ṁ(q, q̇) and ∂M/∂q_k from one batched complex-step evaluation."""
        N = self.N
        Q = np.empty((N + 1, N), dtype=complex)
        Q[:] = q
        Q[0] += 1j * CS_H * qd
        Q[1:] += 1j * CS_H * np.eye(N)
        Mc = self.mass_matrix_batch(Q)
        M = Mc[0].real  # = M(q) to round-off (h² = 1e-60)
        Mdot = Mc[0].imag / CS_H  # Σ_k ∂M/∂q_k q̇_k
        dM = Mc[1:].imag / CS_H  # (N, N, N): ∂M/∂q_k
        return M, Mdot, dM

    def _bias(self, Mdot, dM, qd):
        # S_k = (Ṁ q̇)_k − ½ q̇ᵀ (∂M/∂q_k) q̇
        return Mdot @ qd - 0.5 * ((dM @ qd) @ qd)

    def bias_forces(self, q, qd):
        """S = Ṁq̇ − ½ ∂(q̇ᵀMq̇)/∂q."""
        qd = np.asarray(qd, dtype=float)
        _, Mdot, dM = self._complex_batch(np.asarray(q, dtype=float), qd)
        return self._bias(Mdot, dM, qd)

    def forward_dynamics(self, q, qd, tau):
        """q̈ = M⁻¹([τ; 0] − S − D q̇ − K q) with τ = u + f_d (joint torques)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        M, Mdot, dM = self._complex_batch(q, qd)
        r = -self._bias(Mdot, dM, qd) - self.D * qd - self.K * q
        r[: self.n] += tau
        return np.linalg.solve(M, r)


# =============================================================== plain scipy loop
def output_matrix(data, alpha):
    """C_i = (α_i/l_i)[φ_i1(l_i) .. φ_im(l_i)], block diagonal, (n, N − n)."""
    n, N = int(data.n), int(data.N)
    C = np.zeros((n, N - n))
    for i in range(n):
        m = int(data.nm[i])
        o = int(data.off[i]) - n
        C[i, o : o + m] = alpha[i] / data.length[i] * data.e[i, :m]
    return C


def reference(t):
    w = 2.0 * np.pi * FREQ
    a = -AMPLITUDE
    c, s = np.cos(w * t), np.sin(w * t)
    one = np.ones(2)
    return a * c * one, -a * w * s * one, -a * w * w * c * one


def disturbance(t):
    return (FD_OFFSET + FD_AMPL * np.sin(FD_OMEGA * t)) * np.ones(2)


def run_scipy_closed_loop(model: NumpyArm, C, t_final=T_FINAL, method="RK45"):
    """feasible-case2 under ZOH with solve_ivp restarted at every sample.

    Returns (time, Y, U, X, nfev): Y, U, X sampled at t_k = k Ts, k = 0..K.
    """
    n, N = model.n, model.N
    K = round(t_final / TS)
    opts = METHODS[method]
    x = np.zeros(2 * N)
    x[:n] = reference(0.0)[0]  # θ(0) = y_r(0), δ = 0, rates 0
    Z = np.zeros(n)  # observer state Ẑ(0) = 0
    Y = np.empty((K + 1, n))
    U = np.empty((K + 1, n))
    X = np.empty((K + 1, 2 * N))
    nfev = 0
    for k in range(K + 1):
        t = k * TS
        q, qd = x[:N], x[N:]
        yr, ydr, yddr = reference(t)
        y = q[:n] + C @ q[n:]
        yd = qd[:n] + C @ qd[n:]
        e1 = y - yr
        x2d = -K1 @ e1 + ydr
        e2 = yd - x2d
        x2d_dot = -K1 @ (yd - ydr) + yddr
        M11 = model.mass_matrix(q)[:n, :n]
        B = np.linalg.inv(M11)  # rigid-body input gain B = M11(q)⁻¹
        dhat = Z + KD2 @ e2
        u_ex = np.linalg.solve(B, -K2 @ e2 - e1 - dhat + x2d_dot)  # eq. (39)
        u_in = K_DELTA @ q[n:] + K_DELTA_DOT @ qd[n:]  # eq. (13), sampled
        u = u_ex + u_in
        X[k], Y[k], U[k] = x, y, u
        if k == K:
            break
        Z = Z - TS * (KD2 @ (B @ u_ex + Z + KD2 @ e2 - x2d_dot))  # eq. (41), forward Euler

        def rhs(tt, xx, u=u):
            qdd = model.forward_dynamics(xx[:N], xx[N:], u + disturbance(tt))
            return np.concatenate((xx[N:], qdd))

        sol = solve_ivp(rhs, (t, t + TS), x, **opts)
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed at t={t}: {sol.message}")
        nfev += sol.nfev
        x = sol.y[:, -1]
    return np.arange(K + 1) * TS, Y, U, X, nfev


# =========================================================== flexarm counterpart
def flexarm_setup():
    import flexarm
    from flexarm.control import InternalGains, SinusoidalReference, observer_control
    from flexarm.sim import SinusoidalDisturbance

    arm = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=ZETA))
    ctrl = observer_control(
        arm,
        sample_period=TS,
        alpha=list(ALPHA),
        k1=[2, 2],
        k2=[2, 2],
        k_d2=[5, 5],
        internal=InternalGains.printed(),
        input_gain="rigid",
    )
    ref = SinusoidalReference.paper(2, amplitude=AMPLITUDE)
    dist = SinusoidalDisturbance.paper()
    return arm, ctrl, ref, dist


def run_flexarm(arm, ctrl, ref, dist, t_final=T_FINAL, dt=TS):
    from flexarm.sim import simulate

    return simulate(arm, ctrl, ref, t_final=t_final, dt=dt, disturbance=dist)


# ==================================================================== verification
def arm_3x3():
    """3 links x 3 modes: the paper's link (0.5 m, 0.5 kg, EI = 10) three times."""
    import flexarm

    p = flexarm.ArmParams.uniform(
        3,
        length=0.5,
        mass=0.5,
        flexural_rigidity=10.0,
        hub_mass=[0.0, 1.0, 1.0],
        hub_inertia=0.1,
        n_modes=3,
        damping_ratio=0.02,
        payload_mass=0.1,
        payload_inertia=0.0005,
    )
    return flexarm.FlexibleArm(p)


def random_states(N, n, count, rng):
    """Random states of the size the closed loop visits (and a bit beyond)."""
    out = []
    for _ in range(count):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.normal(0.0, 0.02, N - n)])
        qd = np.concatenate([rng.normal(0.0, 2.0, n), rng.normal(0.0, 0.5, N - n)])
        tau = rng.normal(0.0, 1.0, n)
        out.append((q, qd, tau))
    return out


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def verify_model(arm, count=50, seed=0, tol=1e-10, verbose=True):
    """Max relative errors of the numpy M, S, q̈ versus flexarm's; raises if > tol."""
    model = NumpyArm(arm.data)
    rng = np.random.default_rng(seed)
    worst = {"M": 0.0, "S": 0.0, "qdd": 0.0}
    for q, qd, tau in random_states(arm.N, arm.n, count, rng):
        worst["M"] = max(worst["M"], rel_err(model.mass_matrix(q), arm.mass_matrix(q)))
        worst["S"] = max(worst["S"], rel_err(model.bias_forces(q, qd), arm.bias_forces(q, qd)))
        worst["qdd"] = max(
            worst["qdd"],
            rel_err(model.forward_dynamics(q, qd, tau), arm.forward_dynamics(q, qd, tau)),
        )
    if verbose:
        print(
            f"  {arm!r}: max rel. error over {count} random states: "
            + ", ".join(f"{k} {v:.2e}" for k, v in worst.items())
        )
    bad = {k: v for k, v in worst.items() if not v <= tol}
    if bad:
        raise AssertionError(f"numpy model disagrees with flexarm beyond {tol}: {bad}")
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1-s horizon instead of 10 s")
    ap.add_argument(
        "--method",
        choices=[*sorted(METHODS), "both"],
        default="RK45",
        help="solve_ivp method of the baseline (default RK45 with scipy's default "
        "tolerances; 'both' also runs DOP853 and compares the two)",
    )
    args = ap.parse_args(argv)
    t_final = 1.0 if args.quick else T_FINAL
    methods = sorted(METHODS, reverse=True) if args.method == "both" else [args.method]

    import flexarm

    print("1. numpy model versus flexarm kernels (tolerance 1e-10)")
    for inertia in ("first_order", "full"):
        verify_model(flexarm.FlexibleArm(flexarm.paper_arm(2, ZETA), inertia=inertia))
    verify_model(arm_3x3())
    verify_model(flexarm.FlexibleArm(flexarm.paper_arm(0)))  # rigid arm

    arm, ctrl, ref, dist = flexarm_setup()
    model = NumpyArm(arm.data)
    C = output_matrix(arm.data, ALPHA)
    assert np.allclose(C, ctrl.data.C, rtol=1e-14, atol=0), "output matrix C mismatch"

    print(f"\n2. feasible-case2 closed loop, T = {t_final:g} s, Ts = 1 ms")
    tic = time.perf_counter()
    res = run_flexarm(arm, ctrl, ref, dist, t_final)
    t_first = time.perf_counter() - tic
    warm = []
    for _ in range(3):
        tic = time.perf_counter()
        res = run_flexarm(arm, ctrl, ref, dist, t_final)
        warm.append(time.perf_counter() - tic)
    t_fx = statistics.median(warm)
    if res.status != "ok":
        print(f"flexarm run did not finish: {res.message}")
        return 1

    runs = {}
    for m in methods:
        tic = time.perf_counter()
        _, Y, U, _, nfev = run_scipy_closed_loop(model, C, t_final, m)
        runs[m] = (time.perf_counter() - tic, Y, U, nfev)

    print(f"  {'implementation':<46} {'wall time (s)':>14}")
    print(f"  {'flexarm simulate (first call, incl. JIT/cache)':<46} {t_first:14.3f}")
    print(f"  {'flexarm simulate (warm, median of 3)':<46} {t_fx:14.3f}")
    K = round(t_final / TS)
    for m, (t_np, _, _, nfev) in runs.items():
        opts = ", ".join(f"{k}={v}" for k, v in METHODS[m].items() if k != "method")
        opts = opts or "default tol."
        print(
            f"  {'numpy + solve_ivp ' + m + ' (' + opts + ')':<46} {t_np:14.3f}"
            f"   ({nfev} RHS evals, {nfev / K:.1f}/sample)"
        )
    for m, (t_np, Y, U, _) in runs.items():
        dy = np.abs(Y - res.y).max(axis=0)
        du = np.abs(U - res.u).max(axis=0)
        print(
            f"  {m}: speed ratio baseline / flexarm warm = {t_np / t_fx:.1f}x; "
            f"max |y_numpy - y_flexarm| = [{dy[0]:.3e}, {dy[1]:.3e}] rad, "
            f"max |u diff| = [{du[0]:.3e}, {du[1]:.3e}] N m"
        )
    # the remaining difference is flexarm's RK4 truncation error at 1 ms: with RK4 at
    # Ts/4 (error / 256) flexarm moves onto the adaptive solution
    res4 = run_flexarm(arm, ctrl, ref, dist, t_final, dt=TS / 4)
    for m, (_, Y, _, _) in runs.items():
        d4 = np.abs(Y - res4.y).max(axis=0)
        print(
            f"  {m}: max |y_numpy - y_flexarm(RK4 at dt = Ts/4)| = [{d4[0]:.3e}, {d4[1]:.3e}] rad"
        )
    if len(runs) == 2:
        (_, Ya, _, _), (_, Yb, _, _) = runs.values()
        d = np.abs(Ya - Yb).max(axis=0)
        print(f"  RK45 versus DOP853: max |y diff| = [{d[0]:.3e}, {d[1]:.3e}] rad")
    err = np.abs(res.y - res.y_ref)
    print(
        f"  tracking (flexarm): max |y - y_r| = [{err[:, 0].max():.4f}, {err[:, 1].max():.4f}] rad"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
