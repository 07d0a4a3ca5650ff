"""`simulate`: the one sampled-data closed-loop simulator.

The controller is updated at t_k = k·Ts (Ts = ``controller.sample_period``) and its
torque held (zero-order hold); the plant is integrated by fixed-step RK4 with a step
``dt`` that divides Ts exactly (or, for verification, by ``scipy.integrate.solve_ivp``
restarted at every sample).  Built-in controllers run together with the plant in one
compiled loop; any other controller is called back from Python at each sample.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .. import __version__
from .. import _validation as v
from ..control import BuiltinController, SinusoidalReference
from ..errors import (
    ControllerError,
    ParameterError,
    SimulationDiverged,
    SimulationError,
    SingularInputGainError,
)
from ..model import FlexibleArm
from ..model import _kernels as kn
from . import _loop
from .disturbance import SinusoidalDisturbance
from .result import SimulationResult

INTEGRATORS = ("rk4", "solve_ivp")
ON_DIVERGENCE = ("return", "raise")
_REASONS = {
    _loop.ST_MASS: "mass matrix not positive definite (deflection outside the model's range)",
    _loop.ST_NONFINITE: "state became non-finite",
    _loop.ST_LARGE: "state exceeded max_state",
    _loop.ST_SINGULAR_B: "input gain B singular",
    _loop.ST_TORQUE: "controller returned a non-finite torque",
}


def _steps(Ts: float, dt: float | None) -> tuple[float, int]:
    if dt is None:
        nsub = max(1, math.ceil(Ts / 1e-3 - 1e-9))
        return Ts / nsub, nsub
    dt = v.positive("simulate", "dt", dt, "s")
    if dt > Ts * (1 + 1e-12):
        raise ParameterError(f"simulate: dt must satisfy 0 < dt <= Ts (s), got dt={dt}, Ts={Ts}")
    ratio = Ts / dt
    nsub = round(ratio)
    if abs(ratio - nsub) > 1e-9 * ratio:
        raise ParameterError(
            f"simulate: Ts must be an integer multiple of dt (Ts/dt = {ratio:.4g})"
        )
    return Ts / nsub, nsub


def _name(controller) -> str:
    return getattr(controller, "name", "") or type(controller).__name__


def _ref_sample(reference, t: float, n: int):
    """(y_r, ẏ_r, ÿ_r) at t, checked: three finite arrays of shape (n,)."""
    ref = reference(t)
    if not isinstance(ref, tuple | list) or len(ref) != 3:
        got = f"{len(ref)} items" if isinstance(ref, tuple | list) else type(ref).__name__
        raise ParameterError(
            f"reference must return (y_r, ẏ_r, ÿ_r) (rad, rad/s, rad/s²), got {got} at t={t:g} s"
        )
    out = []
    for name, r in zip(("y_r", "ẏ_r", "ÿ_r"), ref, strict=True):
        a = np.asarray(r, dtype=float)
        if a.shape != (n,):
            raise ParameterError(
                f"reference returned {name} of shape {a.shape}, expected ({n},) at t={t:g} s"
            )
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"reference returned non-finite {name} = {a} at t={t:g} s")
        out.append(a)
    return tuple(out)


def default_initial_state(arm: FlexibleArm, reference) -> np.ndarray:
    """θ(0) = y_r(0), δ(0) = 0, q̇(0) = 0 (spec §3; the paper is silent)."""
    yr0 = _ref_sample(reference, 0.0, arm.n)[0]
    x0 = np.zeros(2 * arm.N)
    x0[: arm.n] = yr0
    return x0


def simulate(
    arm: FlexibleArm,
    controller,
    reference=None,
    *,
    t_final: float,
    dt: float | None = None,
    x0=None,
    disturbance: SinusoidalDisturbance | None = None,
    integrator: str = "rk4",
    rtol: float = 1e-9,
    atol: float = 1e-12,
    max_state: float = 1e6,
    on_divergence: str = "return",
    compiled: bool = True,
    progress: bool = False,
    metadata: dict | None = None,
) -> SimulationResult:
    """Simulate the sampled-data closed loop of ``arm`` under ``controller``.

    Parameters
    ----------
    arm : FlexibleArm
    controller : BuiltinController or any :class:`~flexarm.control.Controller`
        Must have ``sample_period`` Ts (s).
    reference : SinusoidalReference or callable t -> (y_r, ẏ_r, ÿ_r); default the paper's
        ``−cos 2πt`` on every output.
    t_final : float
        T (s); T/Ts must be an integer; K = T/Ts + 1 controller updates are made.
    dt : float, optional
        RK4 step (s), must divide Ts; default the largest step <= 1 ms that does.
    x0 : array (2N,), optional
        [q, q̇] at t = 0; default θ = y_r(0), δ = 0, rates 0.
    disturbance : SinusoidalDisturbance, optional
        f_d(t) on the joints (eq. 1); default none.
    integrator : {"rk4", "solve_ivp"}
        Fixed-step compiled RK4, or adaptive DOP853 (``rtol``, ``atol``) restarted at
        every sample, for verification.
    max_state : float
        |x_i| above this stops the run as diverged.
    on_divergence : {"return", "raise"}
        Return a result with ``status="diverged"`` or raise :class:`SimulationDiverged`.
    compiled : bool
        Run built-in controllers inside the compiled loop (default) or call them back
        from Python (same results; for testing).

    Returns
    -------
    SimulationResult
        Never holds NaN with ``status="ok"``.
    """
    if not isinstance(arm, FlexibleArm):
        raise TypeError("simulate: arm must be a FlexibleArm")
    if not hasattr(controller, "sample_period") or not hasattr(controller, "update"):
        raise TypeError(
            "simulate: controller needs sample_period, init_state and update (see flexarm.control.Controller)"
        )
    Ts = v.positive("simulate", "Ts", controller.sample_period, "s")
    T = v.positive("simulate", "t_final", t_final, "s")
    if T < Ts * (1 - 1e-12):
        raise ParameterError(f"simulate: t_final must be >= Ts (s), got t_final={T}, Ts={Ts}")
    K = round(T / Ts)
    if abs(T / Ts - K) > 1e-9 * max(1.0, T / Ts):
        raise ParameterError(f"simulate: t_final/Ts must be an integer, got {T / Ts:.6g}")
    h, nsub = _steps(Ts, dt)
    v.choice("simulate", "integrator", integrator, INTEGRATORS)
    v.choice("simulate", "on_divergence", on_divergence, ON_DIVERGENCE)
    max_state = v.positive("simulate", "max_state", max_state, "SI units of x")
    n, N = arm.n, arm.N
    if reference is None:
        reference = SinusoidalReference.paper(n)
    if isinstance(reference, SinusoidalReference) and reference.n != n:
        raise ParameterError(
            f"simulate: reference has {reference.n} outputs, the arm has {n} links"
        )
    disturbance = disturbance or SinusoidalDisturbance.none()
    dd = disturbance.data(n)
    if x0 is None:
        x0 = default_initial_state(arm, reference)
    else:
        x0 = v.vector("simulate", "x0", x0, 2 * N, "rad, m, rad/s, m/s")
        big = np.abs(x0[:n]).max()
        if big > 2 * np.pi:
            warnings.warn(
                f"simulate: angles are in radians; got {big:g} (did you pass degrees? "
                f"{big:g} deg = {np.deg2rad(big):.4g} rad)",
                UserWarning,
                stacklevel=2,
            )
    _check_step(arm, x0, h)
    names = arm.coordinate_names
    state_names = tuple(names) + tuple(f"{c}_dot" for c in names)
    alpha = getattr(controller, "alpha", None)
    C = arm.output_matrix(alpha) if alpha is not None else np.zeros((n, N - n))
    meta = {
        "flexarm_version": __version__,
        "controller": repr(controller),
        "controller_name": _name(controller),
        "sample_period": Ts,
        "dt": h,
        "integrator": integrator
        if integrator != "solve_ivp"
        else f"solve_ivp(DOP853, rtol={rtol}, atol={atol})",
        "t_final": T,
        "inertia": arm.inertia,
        "n_links": n,
        "n_modes": list(arm.n_modes),
        "tip_shape_values": [
            md.tip_value.tolist() for md in arm.modes
        ],  # φ_ij(l_i), for deflections
        "alpha": None if alpha is None else [float(a) for a in alpha],
        "disturbance": repr(disturbance),
        "reference": repr(reference),
        **(metadata or {}),
    }
    builtin = isinstance(controller, BuiltinController)
    if builtin and compiled and integrator == "rk4" and isinstance(reference, SinusoidalReference):
        out = _loop.run_builtin(
            arm.data, controller.data, reference.data(), dd, x0, K, nsub, max_state
        )
        X, U, YR, YRD, FD, TRUE, DIAG, status, comp, k_last, t_fail, x_fail = out
        m = k_last + 1
        diags = _diag_columns(DIAG[:m], n)
        if controller.data.kind == 0:  # backstepping laws: the lumped unknown they estimate
            diags["true_unknown"] = TRUE[:m]
        u_ex = DIAG[:m, :n]
        u_in = DIAG[:m, n : 2 * n]
        res = _assemble(
            arm,
            C,
            Ts,
            X[:m],
            U[:m],
            u_ex,
            u_in,
            YR[:m],
            YRD[:m],
            FD[:m],
            diags,
            int(status),
            int(comp),
            float(t_fail),
            x_fail,
            state_names,
            meta,
        )
    else:
        res = _python_loop(
            arm,
            controller,
            reference,
            dd,
            x0,
            K,
            Ts,
            h,
            nsub,
            integrator,
            rtol,
            atol,
            max_state,
            C,
            state_names,
            meta,
            progress,
        )
    if res.status != "ok" and on_divergence == "raise":
        raise SimulationDiverged(res.message)
    return res


def _diag_columns(D: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Split the compiled law's diagnostics rows (see ``_law.update``) into named columns."""
    return {
        "nn_estimate": D[:, 2 * n : 3 * n].copy(),
        "observer_estimate": D[:, 3 * n : 4 * n].copy(),
        "omega_norm": D[:, 4 * n : 5 * n].copy(),
    }


def _check_step(arm: FlexibleArm, x0: np.ndarray, h: float) -> None:
    """Warn when the RK4 step cannot follow the fastest mode (ω h > 2; limit ≈ 2.8)."""
    if arm.N == arm.n:
        return
    try:
        f = arm.natural_frequencies(x0[: arm.n], joints="free")
    except Exception:  # pragma: no cover - linear algebra on exotic input
        return
    wmax = 2 * np.pi * float(f.max())
    if wmax * h > 2.0:
        warnings.warn(
            f"simulate: dt={h:g} s is too coarse for the fastest mode ({wmax / (2 * np.pi):.1f} Hz, "
            f"ω·dt = {wmax * h:.2f} > 2); RK4 will be inaccurate or unstable",
            UserWarning,
            stacklevel=3,
        )


def _assemble(
    arm,
    C,
    Ts,
    X,
    U,
    u_ex,
    u_in,
    YR,
    YRD,
    FD,
    diags,
    status,
    comp,
    t_fail,
    x_fail,
    state_names,
    meta,
) -> SimulationResult:
    N = arm.N
    n = arm.n
    m = X.shape[0]
    q = X[:, :N]
    qd = X[:, N:]
    y = q[:, :n] + q[:, n:] @ C.T
    time = np.arange(m) * Ts
    if status == _loop.OK:
        st, msg, tf, comp_name = "ok", "ok", None, None
    else:
        st = "diverged"
        tf = float(t_fail)
        comp_name = (
            state_names[comp]
            if 0 <= comp < len(state_names)
            else (
                "B"
                if status == _loop.ST_SINGULAR_B
                else "u"
                if status == _loop.ST_TORQUE
                else "M(q)"
            )
        )
        msg = f"diverged at t={tf:.6g} s in component {comp_name}: {_REASONS[status]}"
    # the last logged sample must be finite; anything else was cut above
    return SimulationResult(
        time=time,
        q=q,
        qdot=qd,
        y=y,
        y_ref=YR,
        ydot_ref=YRD,
        u=U,
        u_ex=u_ex,
        u_in=u_in,
        f_d=FD,
        diagnostics=diags,
        status=st,
        t_fail=tf,
        message=msg,
        fail_component=comp_name,
        last_state=np.asarray(x_fail, dtype=float),
        coordinate_names=tuple(arm.coordinate_names),
        metadata=meta,
    )


def _python_loop(
    arm,
    controller,
    reference,
    dd,
    x0,
    K,
    Ts,
    h,
    nsub,
    integrator,
    rtol,
    atol,
    max_state,
    C,
    state_names,
    meta,
    progress,
) -> SimulationResult:
    from .disturbance import dist_eval

    n, N = arm.n, arm.N
    builtin = isinstance(controller, BuiltinController)
    cont = builtin and controller.u_in == "continuous"
    if builtin:
        kdel, kdeld = controller.data.k_delta, controller.data.k_delta_dot
    else:
        kdel = kdeld = np.zeros((n, N - n))
    rows_x, rows_u, rows_uex, rows_uin, rows_yr, rows_yrd, rows_fd = [], [], [], [], [], [], []
    diag_rows: dict[str, list] = {}
    x = x0.copy()
    q, qd = x[:N], x[N:]
    state = controller.init_state(0.0, q.copy(), qd.copy(), _ref_sample(reference, 0.0, n))
    status, comp, t_fail, x_fail = _loop.OK, -1, float("nan"), x0.copy()
    it = range(K + 1)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc=_name(controller), unit="sample", leave=False)
    name = _name(controller)
    for k in it:
        t = k * Ts
        q, qd = x[:N].copy(), x[N:].copy()
        ref = _ref_sample(reference, t, n)
        yr, ydr = ref[0], ref[1]
        try:
            u, new_state, diag = controller.update(t, state, q, qd, ref)
        except SingularInputGainError:
            status, t_fail, x_fail = _loop.ST_SINGULAR_B, t, x.copy()
            rows_x.append(x.copy())
            rows_yr.append(yr)
            rows_yrd.append(ydr)
            rows_fd.append(dist_eval(dd, t))
            break
        u = np.asarray(u, dtype=float)
        if u.shape != (n,):
            raise ControllerError(
                f"{name} returned a torque of shape {u.shape} at t={t:.6g} s, expected ({n},)"
            )
        if not np.all(np.isfinite(u)):
            raise ControllerError(f"{name} returned non-finite torque at t={t:.6g} s: {u}")
        diag = dict(diag or {})
        u_ex = np.asarray(diag.pop("u_ex", u), dtype=float)
        u_in = np.asarray(diag.pop("u_in", np.zeros(n)), dtype=float)
        B = diag.pop("B", None)
        fd = dist_eval(dd, t)
        if builtin and controller.data.kind == 0 and B is not None:
            qdd, ok = kn.forward_dynamics(q, qd, u + fd, arm.data)
            diag["true_unknown"] = (
                (qdd[:n] + C @ qdd[n:]) - np.asarray(B) @ u_ex if ok else np.zeros(n)
            )
        for key, val in diag.items():
            diag_rows.setdefault(key, []).append(np.atleast_1d(np.asarray(val, dtype=float)).copy())
        rows_x.append(x.copy())
        rows_u.append(u)
        rows_uex.append(u_ex)
        rows_uin.append(u_in)
        rows_yr.append(yr)
        rows_yrd.append(ydr)
        rows_fd.append(fd)
        if k == K:
            break
        u_hold = u_ex if cont else u
        if integrator == "rk4":
            xn, st, c, steps, x_ok = _loop.advance(
                arm.data, dd, x, t, h, nsub, u_hold, kdel, kdeld, cont, max_state
            )
            tf = (k * nsub + steps + 1) * (Ts / nsub)  # from integers, like t_k
        else:
            xn, st, c, tf, x_ok = _ivp_interval(
                arm, dd, x, t, Ts, u_hold, kdel, kdeld, cont, rtol, atol, max_state
            )
        if st != _loop.OK:
            status, comp, t_fail, x_fail = st, c, tf, x_ok
            break
        x = xn
        state = new_state
    if status == _loop.OK:
        x_fail = x.copy()  # the last state of a run that did not fail
    m = len(rows_x)
    X = np.array(rows_x)

    def pad(rows):
        return np.array(rows + [np.zeros(n)] * (m - len(rows))) if rows or m else np.zeros((0, n))

    diags = {}
    for key, rows in diag_rows.items():
        arr = np.array(rows)
        if arr.shape[0] < m:
            arr = np.vstack([arr, np.zeros((m - arr.shape[0], *arr.shape[1:]))])
        diags[key] = arr
    return _assemble(
        arm,
        C,
        Ts,
        X,
        pad(rows_u),
        pad(rows_uex),
        pad(rows_uin),
        np.array(rows_yr),
        np.array(rows_yrd),
        np.array(rows_fd),
        diags,
        status,
        comp,
        t_fail,
        x_fail,
        state_names,
        meta,
    )


def _ivp_interval(arm, dd, x, t0, Ts, u_hold, kdel, kdeld, cont, rtol, atol, max_state):
    from scipy.integrate import solve_ivp

    _n, _N = arm.n, arm.N
    t1 = t0 + Ts
    bad = {"mass": False}

    def f(t, xx):
        if t < t0 - 1e-12 or t > t1 + 1e-12:  # the RHS is only valid on this sample interval
            raise SimulationError(f"solve_ivp evaluated the RHS at t={t} outside [{t0}, {t1}]")
        rhs, ok = _loop._rhs(arm.data, dd, xx, t, u_hold, kdel, kdeld, cont)
        if not ok:
            bad["mass"] = True
            return np.zeros_like(xx)
        return rhs

    sol = solve_ivp(f, (t0, t1), x, method="DOP853", rtol=rtol, atol=atol, max_step=Ts)
    if bad["mass"]:
        return x, _loop.ST_MASS, -1, t1, x
    if sol.status != 0:
        return x, _loop.ST_NONFINITE, -1, float(sol.t[-1]), x
    xn = sol.y[:, -1]
    st, c = _loop.check_state(xn, max_state)
    return xn, st, c, t1, x
