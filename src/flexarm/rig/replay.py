"""Replay a measured run: simulate its closed loop, compare, write metrics and an overlay figure."""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _io
from .. import _validation as v
from ..errors import SimulationError
from ..status import Status
from . import _loop
from . import controllers as ctl
from .data import Run, load_run
from .params import default_params
from .plant import Plant, build_plant
from .presets import RigParams

SUBSTEPS = 2  # RK4 sub-steps per 2 ms logged sample: h = 1 ms (fastest modes: 9.3 Hz stage 1,
# 62 Hz two-stage; ω h <= 0.4, RK4 amplitude error per period < 1e-3)
MAX_STATE = 1e3
#: LuGre: the most RK4 sub-steps per logged sample that the hub-on-bristle mode may ask for
#: (:func:`lugre_substeps`), and the most that the adaptive step of the sliding bristle
#: equation may reach (:func:`flexarm.rig._loop.run_rig_lugre`)
MAX_SUBSTEPS = 64
MAX_ADAPTIVE_SUBSTEPS = 512
#: LuGre: h·λ of the hub-on-bristle mode that the sub-step must keep (RK4's phase error per
#: step at ω h = 0.5 is 3e-4 rad)
BRISTLE_OMEGA_H = 0.5


@dataclass(frozen=True)
class Prediction:
    """A simulated run on the logged time grid (SI); ``deflection`` is what the rig's
    deflection channel would read under the chosen sensor model."""

    time: np.ndarray
    hub: np.ndarray  # (n, s) encoder hub angle
    deflection: np.ndarray  # (n, s) the sensor reading compared with the data
    strain_reading: np.ndarray  # (n, s) (L/3) w''(0)
    tip_deflection: np.ndarray  # (n, s) w(L)/L
    current: np.ndarray  # (n, s) commanded current
    status: Status  # Status.OK or Status.DIVERGED (a str)
    label: str = "model"
    message: str = "ok"  # why it diverged

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _ratio(period: float, dt: float) -> int:
    r = round(period / dt)
    if r < 1 or abs(r * dt - period) > 1e-6 * period:
        raise SimulationError(
            f"controller period {period} s is not a multiple of the logged sample period {dt} s"
        )
    return int(r)


def lugre_substeps(pl: Plant, dt: float) -> int:
    """RK4 sub-steps per logged sample ``dt`` for a LuGre plant: at least :data:`SUBSTEPS`,
    and enough that h·λ <= :data:`BRISTLE_OMEGA_H` for the hub on its bristles, λ =
    sqrt(σ0 (M⁻¹)_jj) + σ1 (M⁻¹)_jj (a bound of |s| for J s² + σ1 s + σ0 = 0, J = 1/(M⁻¹)_jj
    the smallest inertia the joint torque sees).  More than :data:`MAX_SUBSTEPS` is refused
    with a :class:`SimulationError` naming σ0 (a stiffer bristle than the step resolves is
    never integrated silently)."""
    lam = float(np.max(np.sqrt(pl.sigma0 * pl.minv_diag) + pl.sigma1 * pl.minv_diag))
    m = max(SUBSTEPS, math.ceil(dt * lam / BRISTLE_OMEGA_H))
    if m > MAX_SUBSTEPS:
        raise SimulationError(
            f"RigParams.bristle_stiffness {pl.sigma0.tolist()} (N·m/rad) with bristle_damping "
            f"{pl.sigma1.tolist()} (N·m·s/rad): the hub-on-bristle mode (|s| up to {lam:.4g} "
            f"1/s) needs {m} RK4 sub-steps per {dt} s sample for h·|s| <= {BRISTLE_OMEGA_H}, "
            f"more than MAX_SUBSTEPS = {MAX_SUBSTEPS}; use a softer bristle (a larger "
            "pre-sliding displacement F_c/σ0)"
        )
    return m


def _uff(run: Run, c: ctl.Controller, ratio: int) -> np.ndarray:
    n_ctrl = (run.time.size + ratio - 1) // ratio
    if c.name == "open_loop":
        return np.ascontiguousarray(run.current_cmd[::ratio][:n_ctrl])
    return np.zeros((n_ctrl, run.n_stages))


def _quantise(x: np.ndarray, quantum: np.ndarray) -> np.ndarray:
    """The rig's encoder reading of the angles ``x`` (rows: samples): the nearest multiple
    of each joint's ``quantum`` (ties up, as :func:`flexarm.rig._loop.quantise`)."""
    out = x.copy()
    for j, qj in enumerate(quantum):
        if qj > 0.0:
            out[:, j] = qj * np.floor(x[:, j] / qj + 0.5)
    return out


def _readings(C: np.ndarray, q: np.ndarray) -> np.ndarray:
    """C q per sample, the sum over the coordinates in their order (as the compiled loop)."""
    out = np.zeros((q.shape[0], C.shape[0]))
    for c in range(C.shape[1]):
        out = out + C[:, c] * q[:, c : c + 1]
    return out


def rig_loop(run: Run, pl: Plant, c: ctl.Controller, ratio: int, n_log: int, x0, uff, i_off):
    """The rig's closed loop on flexarm's simulator: its controller as a
    :class:`flexarm.control.StateSpaceController` (output: the commanded current, torque
    Ktg·k_τ per ampere), its drive's current limit as the actuator's torque limit
    (Ktg·k_τ·i_max), its encoders as the sensor's quantisation, its hub friction as the
    Karnopp friction effect, the drive's current offset as a constant torque
    (Ktg·k_τ·i_off).  Returns the :class:`flexarm.ClosedLoop` (not yet run)."""
    from ..control.reference import TabulatedReference
    from ..control.statespace import StateSpaceController
    from ..sim import ClosedLoop
    from ..sim.effects import Actuator, Friction, PlantEffects, Sensor, TorqueDisturbance

    dt = run.sample_period
    arm = pl.arm
    if pl.ad is not arm.data:  # the housing inertia (build_plant): the plant's own M
        arm = copy.copy(arm)
        arm.data = pl.ad
    gain = pl.ktg * pl.k_tau
    ctrl = StateSpaceController(
        arm, sample_period=dt, Ac=c.Ac, Bc=c.Bc, Cc=c.Cc, Dc=c.Dc, Bu=c.Bu,
        readings=pl.c_sg if pl.use_sg else pl.c_tip, gain=gain, output_limit=c.umax,
        feedforward=uff, hold=ratio, z0=c.z0, name=c.name,
    )  # fmt: skip
    dist = None
    if np.any(i_off != 0.0):
        dist = TorqueDisturbance(constant=tuple(float(x) for x in gain * i_off))
    effects = PlantEffects(
        actuator=Actuator(torque_limit=tuple(float(x) for x in gain * pl.i_max)),
        sensor=Sensor(quantization=tuple(float(x) for x in pl.quantum)),
        friction=Friction(
            coulomb=tuple(float(x) for x in pl.fc),
            stiction=tuple(float(x) for x in pl.fs),
            stick_velocity=float(pl.vs),
        ),
        disturbance=dist,
    )
    ref = TabulatedReference(np.ascontiguousarray(run.reference[:n_log]), sample_period=dt)
    return ClosedLoop(arm, ctrl, ref, effects=effects, dt=dt / SUBSTEPS, x0=x0,
                      max_state=MAX_STATE)  # fmt: skip


def _from_result(res, pl: Plant, n_log: int) -> np.ndarray:
    """The replay's columns (n each: hub encoder, strain reading, w(L)/L, current command,
    true hub) from a simulator result, NaN past its end."""
    n = pl.arm.n
    out = np.full((n_log, 5 * n), np.nan)
    q = res.q
    m = q.shape[0]
    out[:m, :n] = _quantise(q[:, :n], pl.quantum)
    out[:m, n : 2 * n] = _readings(pl.c_sg, q)
    out[:m, 2 * n : 3 * n] = _readings(pl.c_tip, q)
    out[:m, 3 * n : 4 * n] = res.diagnostics["output"]
    out[:m, 4 * n :] = q[:, :n]
    return out


def simulate_run(
    run: Run,
    params: RigParams,
    mode: str = "closed",
    t_final: float | None = None,
    plant: Plant | None = None,
) -> Prediction:
    """The model's prediction of ``run`` (closed loop under its recorded controller, or
    ``mode="open"``: driven by the logged commanded current); ``plant``: ``build_plant(params)``
    if already built."""
    if params.n_joints != run.n_stages:
        raise SimulationError(
            f"run {run.name!r} has {run.n_stages} stage(s), the parameters {params.n_joints} joint(s)"
        )
    pl = build_plant(params) if plant is None else plant
    c = ctl.for_run(run, mode)
    dt = run.sample_period
    ratio = _ratio(c.sample_period, dt)
    n_log = run.time.size if t_final is None else min(run.time.size, round(t_final / dt) + 1)
    ref = np.ascontiguousarray(run.reference[:n_log])
    N, n = pl.arm.N, pl.arm.n
    x0 = np.zeros(2 * N)
    x0[:n] = run.hub[0]
    for j in range(n):
        sl = pl.arm.delta_slice(j)
        if sl.stop > sl.start:
            row = pl.c_sg[j] if pl.use_sg else pl.c_tip[j]
            x0[sl.start] = run.deflection[0, j] / row[sl.start]
    uff = _uff(run, c, ratio)[: (n_log + ratio - 1) // ratio]
    i_off = np.zeros(n) if pl.current_offset is None else pl.current_offset
    if pl.lugre:
        # the bristle state z starts at 0 (the bristles' load before the log is unknown)
        x0 = np.concatenate([x0, np.zeros(n)])
        out, status, _ = _loop.run_rig_lugre(
            pl.ad, pl.ktg, pl.k_tau, pl.i_max, i_off, pl.fc, pl.fs, pl.stribeck_velocity, pl.sigma0,
            pl.sigma1, pl.c_sg, pl.c_tip, pl.quantum, pl.use_sg, c.Ac, c.Bc, c.Cc, c.Dc, c.Bu,
            c.umax, uff, ref, ratio, lugre_substeps(pl, dt), MAX_ADAPTIVE_SUBSTEPS, dt, x0, c.z0,
            MAX_STATE,
        )  # fmt: skip
        message = _loop.STATUS_MESSAGES[int(status)]
        ok = int(status) == _loop.OK
    else:
        res = rig_loop(run, pl, c, ratio, n_log, x0, uff, i_off).run((n_log - 1) * dt)
        out = _from_result(res, pl, n_log)
        ok, message = res.status == "ok", res.message
    s = n
    sg, tip = out[:, s : 2 * s], out[:, 2 * s : 3 * s]
    return Prediction(
        time=run.time[:n_log].copy(),
        hub=out[:, :s],
        deflection=sg if pl.use_sg else tip,
        strain_reading=sg,
        tip_deflection=tip,
        current=out[:, 3 * s : 4 * s],
        status=Status.OK if ok else Status.DIVERGED,
        message=message,
        label=f"model ({params.name or 'params'}, {mode} loop)",
    )


def _acc(acc: float, row: list, v: list) -> float:
    """acc + Σ_k row[k]·v[k], added one term after the other in k's order (as the compiled
    controller does)."""
    for a, b in zip(row, v, strict=True):
        acc += a * b
    return acc


def _run_lumped(Phi, Gam, Ac, Bc, Cc, Dc, Bu, umax, uff, ref, ratio, x0, z0, i_max, scale):
    """The rig's lumped linear model x⁺ = Φ x + Γ i (per logged sample) under the controller,
    on Python floats (a few thousand samples of a 4- or 8-state model: no compiled code
    needed).  x = [θ_h, θ_t, θ̇_h, θ̇_t] per stage; the controller is
    :class:`flexarm.control.StateSpaceController`'s arithmetic, in its order.  Returns
    (n_log, 5n) columns as the replay's (no quantisation; the deflection is the model's θ_t
    in both deflection columns)."""
    n = Gam.shape[1]
    m = x0.shape[0]
    nz = z0.shape[0]
    Phi, Gam, Ac, Bc, Cc, Dc, Bu = (a.tolist() for a in (Phi, Gam, Ac, Bc, Cc, Dc, Bu))
    umax, uff, ref, i_max, scale = (a.tolist() for a in (umax, uff, ref, i_max, scale))
    n_log = len(ref)
    out = np.full((n_log, 5 * n), np.nan)
    x, z = x0.tolist(), z0.tolist()
    u = [0.0] * n
    ic = [0.0] * n
    for j in range(n_log):
        if j % ratio == 0:
            y = [x[4 * i] for i in range(n)] + [x[4 * i + 1] for i in range(n)] + ref[j][:n]
            ff = uff[j // ratio]
            u = [
                min(max(_acc(_acc(ff[i], Cc[i], z), Dc[i], y), -umax[i]), umax[i]) for i in range(n)
            ]
            z = [_acc(_acc(_acc(0.0, Ac[i], z), Bc[i], y), Bu[i], u) for i in range(nz)]
            ic = [scale[i] * min(max(u[i], -i_max[i]), i_max[i]) for i in range(n)]
        row = out[j]
        for i in range(n):
            row[i] = x[4 * i]
            row[n + i] = x[4 * i + 1]
            row[2 * n + i] = x[4 * i + 1]
            row[3 * n + i] = u[i]
            row[4 * n + i] = x[4 * i]
        x = [_acc(_acc(0.0, Phi[a], x), Gam[a], ic) for a in range(m)]
    return out


def simulate_lumped(run: Run, mode: str = "closed") -> Prediction:
    """The rig's own lumped linear model (``A1``, ``B1``...) under the same controller."""
    import scipy.linalg

    n = run.n_stages
    A, B = ctl.lumped_matrices(n)
    c = ctl.for_run(run, mode)
    dt = run.sample_period
    ratio = _ratio(c.sample_period, dt)
    m = A.shape[0]
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((n, m + n))]]) * dt)
    Phi, Gam = E[:m, :m], E[:m, m:]
    x0 = np.zeros(m)
    for j in range(n):
        x0[4 * j] = run.hub[0, j]
        x0[4 * j + 1] = run.deflection[0, j]
    from .presets import CURRENT_LIMIT

    out = _run_lumped(
        Phi, Gam, c.Ac, c.Bc, c.Cc, c.Dc, c.Bu, c.umax, _uff(run, c, ratio),
        np.ascontiguousarray(run.reference), ratio, x0, c.z0, np.full(n, CURRENT_LIMIT), np.ones(n),
    )  # fmt: skip
    ok = bool(np.all(np.isfinite(out)))
    return Prediction(
        time=run.time.copy(),
        hub=out[:, :n],
        deflection=out[:, n : 2 * n],
        strain_reading=out[:, n : 2 * n],
        tip_deflection=out[:, n : 2 * n],
        current=out[:, 3 * n : 4 * n],
        status=Status.OK if ok else Status.DIVERGED,
        label="rig's lumped model",
        message="ok" if ok else "state not finite",
    )


# ------------------------------------------------------------------------- metrics
def nrmse(pred: np.ndarray, meas: np.ndarray) -> float:
    """RMS residual over the range of the measured signal (NaN where the range is zero)."""
    pred, meas = np.asarray(pred, float), np.asarray(meas, float)
    k = min(pred.size, meas.size)
    rng = float(np.ptp(meas[:k]))
    if not (rng > 0) or not np.all(np.isfinite(pred[:k])):
        return math.nan
    return float(np.sqrt(np.mean((pred[:k] - meas[:k]) ** 2)) / rng)


def step_window(t: np.ndarray, ref: np.ndarray) -> tuple[int, int, float, float] | None:
    """(first, end index, r0, r1) of the first reference step; None without one."""
    r0 = ref[0]
    moved = np.nonzero(np.abs(ref - r0) > math.radians(0.5))[0]
    if moved.size == 0:
        return None
    k0 = int(moved[0])
    # the step's end: the reference settles, then the window lasts until it moves again
    dr = np.abs(np.diff(ref))
    settle = k0
    while settle < ref.size - 1 and dr[settle] > 1e-9:
        settle += 1
    r1 = float(ref[settle])
    later = np.nonzero(np.abs(ref[settle:] - r1) > math.radians(0.5))[0]
    k1 = settle + int(later[0]) if later.size else ref.size
    # include the smoothed ramp's start: the step begins where the reference first left r0
    start = int(np.nonzero(np.abs(ref - r0) > 1e-9)[0][0])
    return start, k1, float(r0), r1


def dominant_frequency(
    x: np.ndarray, sample_period: float | None = None, band=(0.8, 25.0), *, dt=None
) -> float:
    """Frequency (Hz) of the largest spectral peak of ``x`` sampled every ``sample_period``
    (s; ``dt`` is its deprecated name), detrended, Hann-windowed, zero-padded."""
    sp = v.renamed("dominant_frequency", "sample_period", sample_period, "dt", dt)
    sp = v.positive("dominant_frequency", "sample_period", sp, "s")
    x = np.asarray(x, float)
    if x.size < 16 or not np.all(np.isfinite(x)):
        return math.nan
    t = np.arange(x.size)
    x = x - np.polyval(np.polyfit(t, x, 1), t)
    nfft = 1 << max(16, math.ceil(math.log2(x.size)) + 4)
    X = np.abs(np.fft.rfft(x * np.hanning(x.size), nfft))
    f = np.fft.rfftfreq(nfft, sp)
    sel = np.nonzero((f >= band[0]) & (f <= band[1]))[0]
    if sel.size < 3 or X[sel].max() <= 0:
        return math.nan
    i = sel[np.argmax(X[sel])]
    a, b, c = X[i - 1], X[i], X[i + 1]
    den = a - 2 * b + c
    shift = 0.5 * (a - c) / den if den != 0 else 0.0
    return float(f[i] + shift * (f[1] - f[0]))


def step_metrics(t, ref, hub, defl) -> dict:
    """rise_time (s, 10-90 % of the reference step, tip angle θ_h + θ_t), overshoot (% of the
    step), max_abs_deflection (rad), steady_state_error (rad, r − mean tip angle over the last
    0.5 s of the window), resonance_hz (dominant frequency of θ_t from 0.3 s after its
    largest swing after the step to the end of the window: the ringing; NaN if under 0.4 s)."""
    nan = math.nan
    w = step_window(t, ref)
    out = dict(
        rise_time=nan, overshoot=nan, max_abs_deflection=nan, steady_state_error=nan,
        resonance_hz=nan,
    )  # fmt: skip
    if w is None:
        return out
    k0, k1, r0, r1 = w
    y = (hub + defl)[k0:k1]
    tt = t[k0:k1] - t[k0]
    d = r1 - r0
    s = 1.0 if d > 0 else -1.0
    frac = (y - r0) / d
    i10 = np.nonzero(frac >= 0.1)[0]
    i90 = np.nonzero(frac >= 0.9)[0]
    if i10.size and i90.size:
        out["rise_time"] = float(tt[i90[0]] - tt[i10[0]])
    out["overshoot"] = float(max(0.0, float(np.max(s * (y - r1)))) / abs(d) * 100.0)
    out["max_abs_deflection"] = float(np.max(np.abs(defl[k0:k1])))
    dt = float(t[1] - t[0])
    tail = max(1, round(0.5 / dt))
    out["steady_state_error"] = float(r1 - np.mean(y[-tail:]))
    # the ringing: from 0.3 s after the largest swing of θ_t after the step to the window's end
    dd = defl[k0:k1]
    kp = int(np.argmax(np.abs(dd))) + round(0.3 / dt)
    out["resonance_hz"] = dominant_frequency(dd[kp:], dt) if dd.size - kp > 200 else nan
    return out


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def compare(run: Run, pred: Prediction) -> dict:
    """The issue's metrics dict: fit (NRMSE) and measured / predicted step metrics (stage 1;
    two-stage runs add ``nrmse_hub_angle_2``, ``nrmse_deflection_2`` for stage 2)."""
    fit = {
        "nrmse_hub_angle": nrmse(pred.hub[:, 0], run.hub[:, 0]),
        "nrmse_deflection": nrmse(pred.deflection[:, 0], run.deflection[:, 0]),
    }
    for j in range(1, run.n_stages):
        fit[f"nrmse_hub_angle_{j + 1}"] = nrmse(pred.hub[:, j], run.hub[:, j])
        fit[f"nrmse_deflection_{j + 1}"] = nrmse(pred.deflection[:, j], run.deflection[:, j])
    if run.current_cmd is not None:
        for j in range(run.n_stages):
            sfx = "" if j == 0 else f"_{j + 1}"
            fit[f"nrmse_current{sfx}"] = nrmse(pred.current[:, j], run.current_cmd[:, j])
    k = pred.time.size
    t, r = run.time[:k], run.reference[:k, 0]
    return _clean(
        {
            "fit": fit,
            "measured": step_metrics(t, r, run.hub[:k, 0], run.deflection[:k, 0]),
            "predicted": step_metrics(t, r, pred.hub[:, 0], pred.deflection[:, 0]),
            "status": pred.status.value,
            **({} if pred.ok else {"message": pred.message}),
        }
    )


# ------------------------------------------------------------------------- figure
def overlay_figure(run: Run, preds: list[Prediction], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = run.n_stages
    rows = [("hub angle θ_h (deg)", "hub"), ("deflection θ_t (deg)", "deflection"),
            ("tip angle θ_h + θ_t (deg)", "tip")]  # fmt: skip
    has_i = run.current_cmd is not None or any(np.any(np.isfinite(p.current)) for p in preds)
    if has_i:
        rows.append(("current command (A)", "current"))
    fig, axes = plt.subplots(len(rows), s, figsize=(6.5 * s, 2.2 * len(rows)), sharex=True,
                             squeeze=False)  # fmt: skip
    deg = 180.0 / math.pi

    def sig(obj, key, j):
        if key == "tip":
            return (obj.hub[:, j] + obj.deflection[:, j]) * deg
        if key == "current":
            c = obj.current_cmd if isinstance(obj, Run) else obj.current
            return None if c is None else c[:, j]
        return getattr(obj, key)[:, j] * deg

    for j in range(s):
        for r, (label, key) in enumerate(rows):
            ax = axes[r, j]
            m = sig(run, key, j)
            if m is not None:
                ax.plot(run.time, m, "k-", lw=1.2, label="measured")
            for p, style in zip(preds, ("C0-", "C3--", "C2:"), strict=False):
                v = sig(p, key, j)
                if v is not None:
                    ax.plot(p.time, v, style, lw=1.0, label=p.label)
            if key in ("hub", "tip"):
                ax.plot(run.time, run.reference[:, j] * deg, color="0.6", lw=0.8, label="reference")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"{run.name}: stage {j + 1}")
        axes[-1, j].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    with _io.atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=110)
    plt.close(fig)


def write_json(path: Path, obj) -> None:
    _io.write_text(path, json.dumps(_clean(obj), indent=2, sort_keys=False) + "\n")


def replay(path, params: RigParams | None = None, out: Path | None = None, mode: str = "closed",
           lumped: bool = True) -> dict:  # fmt: skip
    """Replay one recorded run; with ``out`` write ``metrics.json`` and ``overlay.png`` there.

    Without ``params`` the identified parameters shipped with flexarm are used (stage 1)
    or the datasheet two-stage preset with the identified stage-1 values (two stages).
    """
    run = load_run(path)
    if params is None:
        params = default_params(run.n_stages)
    pred = simulate_run(run, params, mode)
    res = compare(run, pred)
    res["run"] = run.name
    res["controller"] = run.controller if mode == "closed" else "logged current (open loop)"
    res["params"] = params.name
    preds = [pred]
    if lumped:
        lp = simulate_lumped(run, mode)
        res["lumped"] = compare(run, lp)
        preds.append(lp)
    if out is not None:
        out = Path(out)
        write_json(out / "metrics.json", res)
        overlay_figure(run, preds, out / "overlay.png")
    return res
