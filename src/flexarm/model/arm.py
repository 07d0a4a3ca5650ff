"""`FlexibleArm`: the De Luca-Siciliano assumed-modes model as a thin object over compiled kernels.

State conventions (paper eq. 2): generalised coordinates
``q = [θ_1..θ_n, δ_11..δ_1m_1, ..., δ_n1..δ_nm_n]`` (rad, then modal amplitudes in m,
since the mode shapes are dimensionless), and the simulator state ``x = [q, q̇]``.
Equations of motion (eq. 1):

    M(q) q̈ + S(q, q̇) + D q̇ + K q + G(q) = [u + f_d; 0]

with S the Christoffel terms of the same M (exactly Lagrangian), D = diag(D1, D2),
K = diag(0, K2) and G the optional gravity forces.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from .. import _validation as v
from ..errors import ParameterError
from . import _kernels as kn
from .modes import LinkModes, arm_modes
from .params import ArmParams

INERTIA_OPTIONS = ("first_order", "full")

#: A (nearly) massless link for its stiffness shows as both an ill-conditioned M at rest and
#: a free mode far above anything a sampled controller or a fixed-step integrator can
#: follow; construction warns when cond M(0) > COND_WARN and the fastest free mode is above
#: FREQ_WARN (the paper's arm: cond 2.3e3, 42 Hz; 3 modes per link: 1.4e4, 149 Hz; a link
#: of 1e-9 kg: cond 1.6e9, 0.69 MHz).  An ill-conditioned M alone is physical (a light
#: link carrying a heavy one) and is not warned about.
COND_WARN = 1e8
FREQ_WARN = 1e4  # Hz
JOINT_OPTIONS = ("locked", "free")


@dataclass(frozen=True)
class ZeroDynamics:
    """Result of :meth:`FlexibleArm.zero_dynamics`.

    ``eigenvalues`` are those of ``(M22 - M21 C)⁻¹ K2`` (1/s²); ``poles`` the zero-dynamics
    poles s (1/s) of the linearisation (damping included).  Minimum phase means every
    pole has Re s <= tol; ``marginal`` that some lie on the imaginary axis.
    """

    alpha: np.ndarray
    theta: np.ndarray
    eigenvalues: np.ndarray
    poles: np.ndarray
    minimum_phase: bool
    marginal: bool

    def __str__(self) -> str:
        kind = "minimum phase" if self.minimum_phase else "NON-minimum phase"
        if self.minimum_phase and self.marginal:
            kind = "marginally minimum phase (undamped zero dynamics)"
        ev = ", ".join(f"{z:.4g}" for z in self.eigenvalues)
        return f"alpha={self.alpha.tolist()}: {kind}; eig((M22-M21 C)^-1 K2) = [{ev}]"


@dataclass(frozen=True)
class LinearModel:
    """Continuous-time linearisation ``ẋ = A x + B u``, ``y = C x`` about ``(q0, 0)``.

    x = [q, q̇] - [q0, 0]; u = joint torques minus the equilibrium torque ``u0`` (N m);
    outputs y = θ + Cδ (or θ when no α is given).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    q0: np.ndarray
    u0: np.ndarray

    def to_control(self):
        """Return a ``control.StateSpace`` (needs the optional python-control package)."""
        try:
            import control
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "LinearModel.to_control needs python-control: pip install 'flexarm[control]'"
            ) from exc
        return control.ss(self.A, self.B, self.C, self.D)


class FlexibleArm:
    """An n-link planar flexible arm (assumed modes; De Luca & Siciliano 1991).

    Parameters
    ----------
    params : ArmParams
        Validated parameters.
    inertia : {"first_order", "full"}
        ``"first_order"`` (default, the closed-form model of ref. [24]) keeps M to first
        order in δ; ``"full"`` uses the exact kinetic energy of the assumed-modes
        kinematics.  Both are exactly Lagrangian.
    """

    def __init__(self, params: ArmParams, inertia: str = "first_order") -> None:
        if not isinstance(params, ArmParams):
            raise TypeError(
                f"FlexibleArm: params must be an ArmParams, got {type(params).__name__}"
            )
        self.params = params
        self.inertia = v.choice("FlexibleArm", "inertia", inertia, INERTIA_OPTIONS)
        self.modes: tuple[LinkModes, ...] = arm_modes(params)
        self.n = params.n_links
        self.n_modes = params.n_modes
        self.N = self.n + sum(self.n_modes)
        off = np.cumsum([self.n, *self.n_modes[:-1]]).astype(np.int64)
        self._off = off
        self.data = self._build_data()
        z = np.zeros(self.N)
        M0 = kn.mass_matrix(z, self.data)
        if not kn.cholesky_solve(M0, z)[1]:
            raise ParameterError(
                "FlexibleArm: the mass matrix is singular at rest; every link needs mass and "
                "the first joint needs inertia beyond it"
            )
        self._check_conditioning(M0)

    def _check_conditioning(self, M0: np.ndarray) -> None:
        """Warn about a nearly singular M at rest, naming the light link and its mode."""
        lam, vec = np.linalg.eigh(M0)
        cond = float(lam[-1] / lam[0])
        if not cond > COND_WARN or self.N == self.n:
            return
        K = np.diag(self.data.K)
        w2 = scipy.linalg.eigh(K, M0, eigvals_only=True)
        f_max = float(np.sqrt(max(w2.max(), 0.0)) / (2 * np.pi))
        if not f_max > FREQ_WARN:
            return
        w = vec[:, 0]  # the direction of (almost) no inertia: where it lies names the culprit
        share = [float(np.sum(w[: self.n] ** 2))] + [
            float(np.sum(w[self.delta_slice(i)] ** 2)) for i in range(self.n)
        ]
        k = int(np.argmax(share))
        where = "the joints (hub inertias)" if k == 0 else f"link {k}"
        if k > 0:
            lk = self.params.links[k - 1]
            where += f" (mass {lk.mass:.3g} kg, EI {lk.EI:.3g} N·m², {lk.n_modes} modes)"
        warnings.warn(
            f"FlexibleArm: mass matrix nearly singular at rest (condition number {cond:.3g} "
            f"> {COND_WARN:g}): {where} is nearly massless for its stiffness; fastest free "
            f"mode {f_max:.4g} Hz (> {FREQ_WARN:g} Hz). Sampled control and fixed-step "
            "integration cannot follow it",
            UserWarning,
            stacklevel=3,
        )

    # ------------------------------------------------------------------ layout
    @property
    def n_links(self) -> int:
        return self.n

    def delta_slice(self, i: int) -> slice:
        """Slice of q holding δ_i (link i, 0-based)."""
        return slice(int(self._off[i]), int(self._off[i]) + self.n_modes[i])

    @cached_property
    def coordinate_names(self) -> tuple[str, ...]:
        names = [f"theta{i + 1}" for i in range(self.n)]
        for i, m in enumerate(self.n_modes):
            names += [f"delta{i + 1}{j + 1}" for j in range(m)]
        return tuple(names)

    def _build_data(self) -> kn.ArmData:
        p = self.params
        n, N = self.n, self.n + sum(self.n_modes)
        mmax = max(self.n_modes) if self.n_modes else 0
        e = np.zeros((n, mmax))
        g = np.zeros((n, mmax))
        gram = np.zeros((n, mmax + 2, mmax + 2))
        K = np.zeros(N)
        D = np.zeros(N)
        m_rot = np.zeros((N, N))
        a = np.zeros(N)
        for i, (link, md) in enumerate(zip(p.links, self.modes, strict=True)):
            m = link.n_modes
            o = int(self._off[i])
            e[i, :m] = md.tip_value
            g[i, :m] = md.tip_slope
            m_tip = p.links[i + 1].hub_mass if i + 1 < n else p.payload_mass
            l = link.length
            b_tip = np.concatenate([[1.0, l], md.tip_value])
            G = np.zeros((m + 2, m + 2))
            G[0, 0] = link.mass
            G[0, 1] = G[1, 0] = link.rho * l**2 / 2.0
            G[1, 1] = link.rho * l**3 / 3.0
            G[0, 2:] = G[2:, 0] = md.v
            G[1, 2:] = G[2:, 1] = md.w
            G[2:, 2:] = md.Z
            G += m_tip * np.outer(b_tip, b_tip)
            gram[i, : m + 2, : m + 2] = G
            K[o : o + m] = md.stiffness
            D[o : o + m] = 2.0 * link.damping_ratio * link.mass * md.omega
            D[i] = link.joint_damping
            # rotational inertia of hub i: Ω = ϕ̇_i, gradient a_i
            a[i] = 1.0
            m_rot += link.hub_inertia * np.outer(a, a)
            if i == n - 1:
                ap = a.copy()
                ap[o : o + m] = md.tip_slope
                m_rot += p.payload_inertia * np.outer(ap, ap)
            a[o : o + m] = md.tip_slope
        na = n * (n - 1) // 2
        ang = np.zeros((na, n))
        a_i = 0
        for i in range(1, n):
            for j in range(i, n):
                ang[a_i, i : j + 1] = 1.0
                a_i += 1
        data = kn.ArmData(
            n=n,
            N=N,
            first_order=self.inertia == "first_order",
            off=self._off,
            nm=np.array(self.n_modes, dtype=np.int64),
            length=np.array([lk.length for lk in p.links]),
            e=e,
            g=g,
            gram=gram,
            m_rot=m_rot,
            K=K,
            D=D,
            gravity=float(p.gravity),
            fast=False,
            ang=ang,
            coef=np.zeros((1, N * N)),
            nz_ij=np.zeros(0, dtype=np.int64),
            nz_v=np.zeros(0),
            nz_blk=np.zeros(2, dtype=np.int64),
            lp_r=np.zeros(0, dtype=np.int64),
            lp_c=np.zeros((0, N * (N + 1) // 2)),
        )
        if data.first_order:
            data = self._fit_fast(data)
        return data

    def _fit_fast(self, data: kn.ArmData) -> kn.ArmData:
        """Coefficients of the first-order M in the basis {1, cos s, sin s} x {1, δ_k}.

        M_first is affine in δ and a trigonometric polynomial of degree one in the sums of
        consecutive relative angles s = θ_i + ... + θ_j (2 <= i <= j <= n), so sampling the
        generic kernel at a few θ and δ ∈ {0, e_k} determines it exactly.  The fit is
        checked against the generic kernel at random states; on failure the generic
        kernel is kept.
        """
        n, N = data.n, data.N
        nd = N - n
        nb = 1 + 2 * data.ang.shape[0]
        rng = np.random.default_rng(20261214)
        P = 3 * nb + 4
        thetas = rng.uniform(-np.pi, np.pi, size=(P, n))
        thetas[:, 0] = 0.0
        s = thetas @ data.ang.T
        Phi = np.ones((P, nb))
        Phi[:, 1::2] = np.cos(s)
        Phi[:, 2::2] = np.sin(s)
        # samples M(θ_p, 0) and M(θ_p, e_k) − M(θ_p, 0), all in one compiled call
        S = kn.fit_samples(thetas, data)
        coef = np.zeros((nb, nd + 1, N, N))
        for k in range(nd + 1):  # one solve per k: bitwise the coefficients of one at a time
            coef[:, k] = np.linalg.lstsq(Phi, S[k].reshape(P, -1), rcond=None)[0].reshape(nb, N, N)
        coef[np.abs(coef) < 1e-15 * np.abs(coef).max()] = 0.0
        flat = np.ascontiguousarray(coef.reshape(nb * (nd + 1), N * N))
        rows, cols = np.nonzero(flat)
        blk = np.searchsorted(rows, np.arange(flat.shape[0] + 1)).astype(np.int64)
        # blocks with non-zeros, lower triangles packed, for forward_dynamics_fast_ws
        lp_r = np.flatnonzero(blk[1:] > blk[:-1]).astype(np.int64)
        lower = np.flatnonzero(np.tri(N, dtype=bool))  # i*N + j, i >= j, row by row
        lp_c = np.ascontiguousarray(flat[lp_r][:, lower])
        fast = data._replace(
            fast=True,
            coef=flat,
            nz_ij=cols.astype(np.int64),
            nz_v=flat[rows, cols].copy(),
            nz_blk=blk,
            lp_r=lp_r,
            lp_c=lp_c,
        )
        Q = np.array(
            [
                np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.05, 0.05, nd)])
                for _ in range(5)
            ]
        )
        if not kn.fit_error(Q, data, fast) < 1e-12:  # pragma: no cover - incomplete basis
            return data
        return fast

    # --------------------------------------------------------------- checking
    def _q(self, q, name: str = "q") -> np.ndarray:
        return v.vector("FlexibleArm", name, q, self.N, "rad, m")

    def _tau(self, u, name: str) -> np.ndarray:
        if u is None:
            return np.zeros(self.n)
        return v.vector("FlexibleArm", name, u, self.n, "N·m")

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """M(q) of eq. (1), shape (N, N) (kg m², kg m, kg blocks)."""
        return kn.mass_matrix(self._q(q), self.data)

    def bias_forces(self, q, qdot) -> np.ndarray:
        """S(q, q̇) of eq. (1): Coriolis and centrifugal terms only, shape (N,)."""
        return kn.bias_forces(self._q(q), self._q(qdot, "qdot"), self.data)

    def gravity_forces(self, q) -> np.ndarray:
        """G(q) = ∂U_g/∂q, shape (N,); zero for the horizontal arm."""
        return kn.gravity_forces(self._q(q), self.data)

    def stiffness_matrix(self) -> np.ndarray:
        """K = diag(0, K2), shape (N, N); K2 = diag(m_link ω_ij²)."""
        return np.diag(self.data.K)

    def damping_matrix(self) -> np.ndarray:
        """D = diag(D1, D2), shape (N, N); D2 = diag(2 ζ m_link ω_ij)."""
        return np.diag(self.data.D)

    def forward_dynamics(self, q, qdot, u, f_d=None) -> np.ndarray:
        """q̈ (shape (N,)) for joint torques u (N m, shape (n,)) and disturbance f_d.

        Raises
        ------
        SimulationError
            If M(q) is not positive definite (the first-order model far outside its range).
        """
        from ..errors import SimulationError

        tau = self._tau(u, "u") + self._tau(f_d, "f_d")
        qdd, ok = kn.forward_dynamics(self._q(q), self._q(qdot, "qdot"), tau, self.data)
        if not ok:
            raise SimulationError(f"mass matrix not positive definite at q={np.asarray(q)}")
        return qdd

    def kinetic_energy(self, q, qdot) -> float:
        return float(kn.kinetic_energy(self._q(q), self._q(qdot, "qdot"), self.data))

    def potential_energy(self, q) -> float:
        """Elastic ½δᵀK2δ plus gravitational potential (J)."""
        q = self._q(q)
        return float(0.5 * q @ (self.data.K * q) + kn.potential_gravity(q, self.data).real)

    def energy(self, q, qdot) -> float:
        """Total energy E = T + ½δᵀK2δ + U_g (J)."""
        return self.kinetic_energy(q, qdot) + self.potential_energy(q)

    def power(self, q, qdot, u, f_d=None) -> float:
        """The energy balance's right-hand side θ̇ᵀ(u + f_d) − q̇ᵀDq̇ (W)."""
        qd = self._q(qdot, "qdot")
        tau = self._tau(u, "u") + self._tau(f_d, "f_d")
        return float(qd[: self.n] @ tau - qd @ (self.data.D * qd))

    # --------------------------------------------------------------- kinematics
    def tip_positions(self, q) -> np.ndarray:
        """End point of every link in the base frame, deflection included: shape (n, 2), m."""
        P, _ = kn.link_frames(self._q(q), self.data)
        return P[1:].copy()

    def link_points(self, q, n_points: int = 21) -> np.ndarray:
        """Points along every deflected link, shape (n, n_points, 2) (m); for plots."""
        q = self._q(q)
        P, ang = kn.link_frames(q, self.data)
        out = np.empty((self.n, n_points, 2))
        for i, md in enumerate(self.modes):
            x = np.linspace(0.0, self.params.links[i].length, n_points)
            w = md.shapes(x).T @ q[self.delta_slice(i)] if md.n_modes else np.zeros(n_points)
            c, s = np.cos(ang[i]), np.sin(ang[i])
            out[i, :, 0] = P[i, 0] + c * x - s * w
            out[i, :, 1] = P[i, 1] + s * x + c * w
        return out

    # ------------------------------------------------------- output redefinition
    def _alpha(self, alpha) -> np.ndarray:
        return v.open_interval_vector("FlexibleArm", "alpha", alpha, self.n, -1.0, 1.0)

    def output_matrix(self, alpha) -> np.ndarray:
        """C of eq. (5), shape (n, N-n): ``C_i = (α_i/l_i)[φ_i1(l_i), ..., φ_im(l_i)]``."""
        alpha = self._alpha(alpha)
        C = np.zeros((self.n, self.N - self.n))
        for i, md in enumerate(self.modes):
            sl = self.delta_slice(i)
            C[i, sl.start - self.n : sl.stop - self.n] = (
                alpha[i] / self.params.links[i].length * md.tip_value
            )
        return C

    def io_terms(self, q, qdot, alpha):
        """(A, B) of eqs. (7)-(8): ``ÿ = A + B u + d``; A shape (n,) (rad/s²), B (n, n).

        Gravity, when present, is included in A together with S, D q̇ and K q; the
        disturbance term of eq. (9) is ``d = B f_d``.
        """
        q = self._q(q)
        qd = self._q(qdot, "qdot")
        C = self.output_matrix(alpha)
        M = kn.mass_matrix(q, self.data)
        H = np.linalg.inv(M)
        n = self.n
        Cy = np.hstack([np.eye(n), C])  # y = Cy q
        r = kn.generalized_rhs(q, qd, np.zeros(n), self.data)  # -(S + Dq̇ + Kq + G)
        A = Cy @ H @ r
        B = Cy @ H[:, :n]
        return A, B

    def zero_dynamics(self, alpha, theta=None, tol: float = 1e-9) -> ZeroDynamics:
        """Zero dynamics of y = θ + Cδ linearised at q = (θ, 0): minimum phase or not.

        With y ≡ 0, θ = −Cδ and ``(M22 − M21 C) δ̈ + D2 δ̇ + K2 δ = 0``.
        """
        alpha = self._alpha(alpha)
        theta = (
            np.zeros(self.n)
            if theta is None
            else v.vector("FlexibleArm", "theta", theta, self.n, "rad")
        )
        C = self.output_matrix(alpha)
        q0 = np.concatenate([theta, np.zeros(self.N - self.n)])
        M = self.mass_matrix(q0)
        n = self.n
        Mz = M[n:, n:] - M[n:, :n] @ C
        K2 = np.diag(self.data.K[n:])
        D2 = np.diag(self.data.D[n:])
        eig = np.linalg.eigvals(np.linalg.solve(Mz, K2))
        eig = eig[np.argsort(eig.real)]
        nd = self.N - n
        A = np.block(
            [[np.zeros((nd, nd)), np.eye(nd)], [-np.linalg.solve(Mz, K2), -np.linalg.solve(Mz, D2)]]
        )
        poles = np.linalg.eigvals(A) if nd else np.zeros(0, complex)
        scale = max(1.0, float(np.abs(poles).max())) if nd else 1.0
        mp = bool(np.all(poles.real <= tol * scale))
        marginal = bool(np.any(np.abs(poles.real) <= tol * scale))
        eig = eig.real if np.all(np.abs(eig.imag) <= 1e-12 * np.abs(eig).max(initial=1.0)) else eig
        return ZeroDynamics(alpha, theta, eig, poles, mp, marginal)

    # ------------------------------------------------------------ linearisation
    def linearize(self, q0, alpha=None) -> LinearModel:
        """Linearise ``ẋ = f(x, u)`` about the equilibrium ``(q0, q̇ = 0)``.

        Returns A (2N x 2N), B (2N x n), outputs y = θ + Cδ (θ if ``alpha`` is None).
        q0 must be an equilibrium: without gravity any q0 with δ = 0; with gravity the
        elastic rows must balance (``K2 δ + G_δ = 0``, see :meth:`equilibrium`).
        """
        q0 = self._q(q0, "q0")
        n, N = self.n, self.N
        G = kn.gravity_forces(q0, self.data)
        resid = self.data.K * q0 + G
        scale = max(1.0, float(np.abs(resid).max()))
        if np.abs(resid[n:]).max(initial=0.0) > 1e-8 * scale:
            raise ParameterError(
                "FlexibleArm.linearize: q0 is not an equilibrium (elastic rows unbalanced by "
                f"{np.abs(resid[n:]).max():.3g} N); use FlexibleArm.equilibrium(theta)"
            )
        u0 = resid[:n].copy()
        M = self.mass_matrix(q0)
        # ∂G/∂q by central differences of the exact G (only with gravity)
        dG = np.zeros((N, N))
        if self.data.gravity != 0.0:
            for k in range(N):
                h = 1e-6
                dq = np.zeros(N)
                dq[k] = h
                dG[:, k] = (
                    kn.gravity_forces(q0 + dq, self.data) - kn.gravity_forces(q0 - dq, self.data)
                ) / (2 * h)
        Kt = np.diag(self.data.K) + dG
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((N, N)), np.eye(N)], [-Minv @ Kt, -Minv @ np.diag(self.data.D)]])
        B = np.vstack([np.zeros((N, n)), Minv[:, :n]])
        Cy = np.zeros((n, 2 * N))
        Cy[:, :n] = np.eye(n)
        if alpha is not None:
            Cy[:, n:N] = self.output_matrix(alpha)
        return LinearModel(A, B, Cy, np.zeros((n, n)), q0, u0)

    def equilibrium(self, theta) -> np.ndarray:
        """q = (θ, δ*) with the elastic rows balanced, ``K2 δ* + G_δ(θ, δ*) = 0``.

        Newton's method with a central-difference Jacobian of the exact G (linear in δ for
        the first-order model, so one step suffices there); converged to 1e-12 of the
        gravity load, or :class:`ParameterError` if the arm cannot hold itself (buckling).
        """
        theta = v.vector("FlexibleArm", "theta", theta, self.n, "rad")
        n, N = self.n, self.N
        q = np.concatenate([theta, np.zeros(N - n)])
        if self.data.gravity == 0.0 or N == n:
            return q
        K = self.data.K[n:]

        def resid(qq):
            return K * qq[n:] + kn.gravity_forces(qq, self.data)[n:]

        scale = max(1e-300, float(np.abs(kn.gravity_forces(q, self.data)).max()))
        for _ in range(50):
            r = resid(q)
            if np.abs(r).max() <= 1e-12 * scale:
                return q
            J = np.zeros((N - n, N - n))
            for k in range(N - n):
                h = 1e-7 * max(1.0, abs(q[n + k]))
                qp, qm = q.copy(), q.copy()
                qp[n + k] += h
                qm[n + k] -= h
                J[:, k] = (resid(qp) - resid(qm)) / (2 * h)
            q[n:] -= np.linalg.solve(J, r)
        raise ParameterError(
            f"FlexibleArm.equilibrium: no static equilibrium found at theta={theta.tolist()} "
            f"(gravity {self.data.gravity} m/s² may exceed what the links can hold)"
        )

    def natural_frequencies(self, theta=None, joints: str = "locked") -> np.ndarray:
        """Flexible-mode natural frequencies (Hz), ascending, at rest (undamped).

        At q = (θ, 0) for the horizontal arm; with gravity at the elastic equilibrium
        (θ, δ*) of :meth:`equilibrium`, from M and K only (the gravity stiffness ∂G/∂q is
        not included; :meth:`linearize` includes it).

        ``joints="locked"``: joints clamped at θ, eigenvalues of (K2, M22(θ)).
        ``joints="free"``: zero joint torque; the n rigid-body modes (ω = 0) are dropped.
        """
        joints = v.choice("FlexibleArm", "joints", joints, JOINT_OPTIONS)
        theta = (
            np.zeros(self.n)
            if theta is None
            else v.vector("FlexibleArm", "theta", theta, self.n, "rad")
        )
        q0 = self.equilibrium(theta)
        M = self.mass_matrix(q0)
        K = np.diag(self.data.K)
        n = self.n
        if joints == "locked":
            if self.N == n:
                return np.zeros(0)
            w2 = scipy.linalg.eigh(K[n:, n:], M[n:, n:], eigvals_only=True)
        else:
            w2 = scipy.linalg.eigh(K, M, eigvals_only=True)[n:]
        return np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi)

    def __repr__(self) -> str:
        return f"FlexibleArm(n_links={self.n}, n_modes={self.n_modes}, inertia={self.inertia!r})"
