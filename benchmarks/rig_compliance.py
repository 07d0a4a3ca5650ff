"""Issue 19, fifth pass: the compliant harmonic drive (a two-inertia joint), evidence only.

The candidate: the drive's rotor and wave generator, reflected through the gear (J_m =
Kg² J_rotor = 0.0628 kg m², presets.J_REFLECTED, 99 % of the rig's J11 = 0.06354), sit on
the MOTOR side of a torsional spring k_j (and a structural damping c_j) that carries the
hub fixture (J11 − J_m = 0.00074 kg m², presets.J_FIXTURE) and the beam.  The drive torque
Ktg·k_τ·clip(i), the viscous friction (the rig's B11) and the Karnopp Coulomb/stiction
friction act on the motor side; the encoder is on the motor shaft (its quantum is
2π/(4·1024)/Kg, presets.encoder_quantum: counts of the motor shaft divided by the gear
ratio), so the controller and the logged "hub angle" see θ_m, and the strain gauge sees the
beam's bending relative to the hub θ_h.

    J_m θ̈_m = τ_d − b θ̇_m − τ_f − τ_j,   τ_j = k_j (θ_m − θ_h) + c_j (θ̇_m − θ̇_h)
    M(q) q̈ + … = [τ_j, 0…] (the model's forward dynamics, hub inertia J11 − J_m, D1 = 0)

Karnopp on the motor: outside |θ̇_m| < v_s, τ_f = F_c sign θ̇_m; inside, τ_f is the torque
that gives θ̈_m = −θ̇_m/τ_s (τ_s = 4 sub-steps), saturated to ±F_c when it exceeds F_s.
With k_j → ∞ (and c_j = 0) this is today's rigid-hub model (checked by
tests/rig/test_rig_compliance.py).  This module is not part of flexarm: it does not ship.

    python benchmarks/rig_compliance.py OUT.json      # the scan and its judgement (minutes)
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

from flexarm.errors import ParameterError
from flexarm.model import _kernels as kn
from flexarm.rig import _loop
from flexarm.rig import controllers as ctl
from flexarm.rig import identify as idf
from flexarm.rig.data import Run, load_run, resolve
from flexarm.rig.plant import build_plant
from flexarm.rig.presets import J_REFLECTED, RigParams, quanser_stage1
from flexarm.rig.replay import (
    MAX_STATE,
    Prediction,
    Status,
    _ratio,
    _uff,
    simulate_run,
)

#: the reflected rotor inertia Kg² J_rotor of stage 1 (kg m², presets.J_REFLECTED)
J_MOTOR = J_REFLECTED[0]
#: physical range of a small harmonic drive's torsional stiffness (N m/rad)
KJ_RANGE = (1e3, 5e4)
#: RK4 h·|s| kept for the fastest mode of the compliant plant
OMEGA_H = 0.5
MAX_SUBSTEPS = 4096


@dataclasses.dataclass(frozen=True)
class Compliance:
    """The two-inertia joint of stage 1: spring ``k_j`` (N m/rad), structural damping
    ``c_j`` (N m s/rad) and the motor-side inertia ``j_motor`` (kg m²)."""

    k_j: float
    c_j: float = 0.0
    j_motor: float = J_MOTOR

    def check(self, hub_inertia: float) -> None:
        for name, unit, val in (("k_j", "N·m/rad", self.k_j), ("j_motor", "kg·m²", self.j_motor)):
            if not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
                raise ParameterError(
                    f"Compliance.{name} ({unit}) must be finite and > 0, got {val!r}"
                )
        if not (isinstance(self.c_j, int | float) and math.isfinite(self.c_j) and self.c_j >= 0):
            raise ParameterError(
                f"Compliance.c_j (N·m·s/rad) must be finite and >= 0, got {self.c_j!r}"
            )
        if self.j_motor >= hub_inertia:
            raise ParameterError(
                f"Compliance.j_motor (kg·m²) must be below the hub inertia {hub_inertia:.6g} "
                f"(the motor side is part of it; the rest carries the beam), got {self.j_motor!r}"
            )


@njit(cache=True, nogil=True)
def motor_friction(rest, w, jm, fc, fs, vs, tau_s):
    """Karnopp friction torque τ_f on the motor (subtracted): ``rest`` the other torques."""
    if fs <= 0.0:
        return 0.0
    if abs(w) >= vs:
        return fc if w > 0 else -fc
    need = rest + jm * w / tau_s  # τ_f giving jm θ̈ = rest − τ_f = −jm w/τ_s
    if abs(need) <= fs:
        return need
    return fc if need > 0 else -fc


@njit(cache=True, nogil=True)
def _rhs(x, tau_d, ad, kj, cj, jm, bm, fc, fs, vs, tau_s):
    N = ad.N
    q = x[:N]
    qd = x[N : 2 * N]
    th, w = x[2 * N], x[2 * N + 1]
    tj = kj * (th - q[0]) + cj * (w - qd[0])
    tau = np.zeros(ad.n)
    tau[0] = tj
    qdd, ok = kn.forward_dynamics(q, qd, tau, ad)
    rest = tau_d - bm * w - tj
    tf = motor_friction(rest, w, jm, fc, fs, vs, tau_s)
    out = np.empty(2 * N + 2)
    out[:N] = qd
    out[N : 2 * N] = qdd
    out[2 * N] = w
    out[2 * N + 1] = (rest - tf) / jm
    return out, ok


@njit(cache=True, nogil=True)
def rk4(x, tau_d, h, ad, kj, cj, jm, bm, fc, fs, vs, tau_s):
    k1, o1 = _rhs(x, tau_d, ad, kj, cj, jm, bm, fc, fs, vs, tau_s)
    k2, o2 = _rhs(x + 0.5 * h * k1, tau_d, ad, kj, cj, jm, bm, fc, fs, vs, tau_s)
    k3, o3 = _rhs(x + 0.5 * h * k2, tau_d, ad, kj, cj, jm, bm, fc, fs, vs, tau_s)
    k4, o4 = _rhs(x + h * k3, tau_d, ad, kj, cj, jm, bm, fc, fs, vs, tau_s)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), o1 and o2 and o3 and o4


@njit(cache=True, nogil=True)
def run_compliant(
    ad, ktg, k_tau, i_max, kj, cj, jm, bm, fc, fs, vs, c_sg, c_tip, quantum, use_sg,
    Ac, Bc, Cc, Dc, Bu, umax, uff, ref, ratio, nsub, h_log, x0, z0, max_state,
):  # fmt: skip
    """The rig's replay loop (:func:`flexarm.rig.replay.rig_loop`) for one stage with the two-inertia joint; x = [q, q̇, θ_m, θ̇_m].
    Output columns as the replay's: [encoder (θ_m), strain reading, w(L)/L, current, θ_h]."""
    N = ad.N
    n_log = ref.shape[0]
    out = np.full((n_log, 5), np.nan)
    x = x0.copy()
    z = z0.copy()
    y = np.empty(3)
    h = h_log / nsub
    tau_s = 4.0 * h
    u = np.zeros(1)
    tau_d = 0.0
    for j in range(n_log):
        sg = 0.0
        tip = 0.0
        for k in range(N):
            sg += c_sg[0, k] * x[k]
            tip += c_tip[0, k] * x[k]
        if j % ratio == 0:
            y[0] = _loop.quantise(x[2 * N], quantum)
            y[1] = sg if use_sg else tip
            y[2] = ref[j, 0]
            u, z = _loop._control(z, y, Ac, Bc, Cc, Dc, Bu, umax, uff[j // ratio])
            tau_d = ktg * k_tau * min(max(u[0], -i_max), i_max)
        out[j, 0] = _loop.quantise(x[2 * N], quantum)
        out[j, 1] = sg
        out[j, 2] = tip
        out[j, 3] = u[0]
        out[j, 4] = x[0]
        if j == n_log - 1:
            break
        for _ in range(nsub):
            x, ok = rk4(x, tau_d, h, ad, kj, cj, jm, bm, fc, fs, vs, tau_s)
            if not ok:
                return out, _loop.MASS_NOT_PD, j
            for k in range(x.shape[0]):
                if not np.isfinite(x[k]):
                    return out, _loop.STATE_NONFINITE, j
                if abs(x[k]) > max_state:
                    return out, _loop.STATE_LARGE, j
    return out, _loop.OK, -1


def split(p: RigParams, comp: Compliance) -> tuple[RigParams, float]:
    """(hub-side parameters: hub inertia J11 − J_m, no viscous hub damping; motor viscous b)."""
    link = p.arm.links[0]
    comp.check(link.hub_inertia)
    hub = dataclasses.replace(link, hub_inertia=link.hub_inertia - comp.j_motor, joint_damping=0.0)
    arm = dataclasses.replace(p.arm, links=(hub, *p.arm.links[1:]))
    return dataclasses.replace(p, arm=arm), float(link.joint_damping)


def linear_matrices(p: RigParams, comp: Compliance):
    """(M, K, C) of the compliant plant linearised at rest, coordinates [q, θ_m]."""
    ph, b = split(p, comp)
    pl = build_plant(ph)
    N = pl.arm.N
    M = np.zeros((N + 1, N + 1))
    M[:N, :N] = kn.mass_matrix(np.zeros(N), pl.ad)
    M[N, N] = comp.j_motor
    K = np.zeros_like(M)
    K[:N, :N] = np.diag(pl.ad.K)
    C = np.zeros_like(M)
    C[:N, :N] = np.diag(pl.ad.D)
    C[N, N] = b
    for A, g in ((K, comp.k_j), (C, comp.c_j)):
        A[0, 0] += g
        A[N, N] += g
        A[0, N] -= g
        A[N, 0] -= g
    return M, K, C


def eigen_rates(p: RigParams, comp: Compliance) -> np.ndarray:
    """Eigenvalues (1/s) of the linearised compliant plant (friction not included)."""
    M, K, C = linear_matrices(p, comp)
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    return np.linalg.eigvals(A)


def substeps(p: RigParams, comp: Compliance, dt: float) -> int:
    lam = float(np.max(np.abs(eigen_rates(p, comp))))
    m = max(2, math.ceil(dt * lam / OMEGA_H))
    if m > MAX_SUBSTEPS:
        raise ParameterError(
            f"Compliance.k_j {comp.k_j} N·m/rad: the joint mode (|s| {lam:.4g} 1/s) needs {m} "
            f"RK4 sub-steps per {dt} s sample, more than {MAX_SUBSTEPS}"
        )
    return m


def simulate_compliant(
    run: Run, p: RigParams, comp: Compliance, t_final: float | None = None, nsub: int | None = None
) -> Prediction:
    """The closed-loop prediction of a stage-1 run with the compliant joint."""
    if p.n_joints != 1 or run.n_stages != 1:
        raise ParameterError("simulate_compliant: stage-1 runs and parameters only")
    if float(np.asarray(p.current_offset, float)[0]) != 0.0 or p.friction_model != "karnopp":
        raise ParameterError("simulate_compliant: Karnopp friction without current offset only")
    ph, b = split(p, comp)
    pl = build_plant(ph)
    c = ctl.for_run(run, "closed")
    dt = run.sample_period
    ratio = _ratio(c.sample_period, dt)
    n_log = run.time.size if t_final is None else min(run.time.size, round(t_final / dt) + 1)
    ref = np.ascontiguousarray(run.reference[:n_log])
    N = pl.arm.N
    x0 = np.zeros(2 * N + 2)
    x0[0] = x0[2 * N] = run.hub[0, 0]
    row = pl.c_sg[0] if pl.use_sg else pl.c_tip[0]
    x0[1] = run.deflection[0, 0] / row[1]
    uff = _uff(run, c, ratio)[: (n_log + ratio - 1) // ratio]
    m = substeps(p, comp, dt) if nsub is None else nsub
    out, status, _ = run_compliant(
        pl.ad, float(pl.ktg[0]), float(pl.k_tau[0]), float(pl.i_max[0]), comp.k_j, comp.c_j,
        comp.j_motor, b, float(pl.fc[0]), float(pl.fs[0]), pl.vs, pl.c_sg, pl.c_tip,
        float(pl.quantum[0]), pl.use_sg, c.Ac, c.Bc, c.Cc, c.Dc, c.Bu, c.umax, uff, ref, ratio,
        m, dt, x0, c.z0, MAX_STATE,
    )  # fmt: skip
    return Prediction(
        time=run.time[:n_log].copy(),
        hub=out[:, :1],
        deflection=out[:, 1:2] if pl.use_sg else out[:, 2:3],
        strain_reading=out[:, 1:2],
        tip_deflection=out[:, 2:3],
        current=out[:, 3:4],
        status=Status.OK if int(status) == _loop.OK else Status.DIVERGED,
        message=_loop.STATUS_MESSAGES[int(status)],
        label="model (compliant joint)",
    )


def _sim(p, comp):
    if comp is None:
        return lambda run, q=p, **kw: simulate_run(run, q, t_final=kw.get("t_final"))
    return lambda run, q=p, **kw: simulate_compliant(run, q, comp, t_final=kw.get("t_final"))


def training_cost(values: dict, comp: Compliance | None) -> float:
    """identify's cost 0.5 Σ r² on the four training runs (its own residual)."""
    p = idf.apply(quanser_stage1(), values)
    sim = _sim(p, comp)
    orig = idf.simulate_run
    idf.simulate_run = lambda run, q, t_final=None, plant=None: sim(run, t_final=t_final)
    try:
        r = np.concatenate(
            [idf._residual(load_run(resolve(n)), p, None) for n in idf.DEFAULT_TRAIN]
        )
    finally:
        idf.simulate_run = orig
    return 0.5 * float(r @ r)


def heldout(values: dict, comp: Compliance | None) -> dict:
    """rig_evidence.heldout (the same criteria, the six left-out runs) with the compliant joint."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import rig_evidence

    return rig_evidence.heldout(values, lambda p: _sim(p, comp))


def ringing_decay(values: dict, comp: Compliance | None) -> dict:
    """Damping ratio and frequency of θ_t's ringing (identify.ringing_window, a decaying
    sinusoid fitted as in rig_evidence (d)) on every left-out run: measured, predicted."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from rig_evidence import _decay_fit

    p = idf.apply(quanser_stage1(), values)
    sim = _sim(p, comp)
    out = {}
    for name in idf.DEFAULT_VALIDATE:
        run = load_run(resolve(name))
        w = idf.ringing_window(run)
        if w is None:
            continue
        a, b = w
        pred = sim(run)
        fm, zm, rm = _decay_fit(run.deflection[a:b, 0])
        fp, zp, rp = _decay_fit(pred.deflection[a:b, 0])
        out[name] = {"measured": [fm, zm, rm], "predicted": [fp, zp, rp]}
    return out


#: the shipped (issue-17 unbounded) values, and physical ones: ζ 0.02 from the free decay,
#: k_τ 0.85 (the middle of 0.75–1), F_c 0.75 N m and F_s 1.25 N m (the held torques at rest,
#: evidence (b)); EI, tip inertia and viscous at the shipped fit's values
SHIPPED = {
    "ei_factor": 1.0581518381543336,
    "tip_inertia": 0.09094817709789685,
    "viscous": 0.9464628823089914,
    "coulomb": 0.5654194260479675,
    "stiction_factor": 1.0,
    "damping_ratio": 0.21115817174910637,
    "torque_factor": 0.3847686948280888,
}
PHYSICAL = {**SHIPPED, "coulomb": 0.75, "stiction_factor": 1.25 / 0.75, "damping_ratio": 0.02,
            "torque_factor": 0.85}  # fmt: skip


def structural_damping(k_j: float, eta: float = 0.1, f_hz: float = 1.84) -> float:
    """c_j of a loss factor η at the ringing: η k_j / ω (η ≈ 0.1: a generous structural loss of
    a flexspline; hysteresis loops of harmonic drives are a few % of the torque range)."""
    return eta * k_j / (2 * math.pi * f_hz)


def _judged(values: dict, comp: Compliance | None) -> dict:
    return {"cost": training_cost(values, comp), **heldout(values, comp)}


def scan() -> dict:
    """The physical candidates, chosen by TRAINING cost, judged on the left-out runs.

    k_j over its range 1e3-5e4 N m/rad, J_m the datasheet's Kg² J_rotor (and 0.5 J11 as a
    sensitivity), c_j from a loss factor 0.1 at the ringing; a loss factor 1 at the softest
    k_j as an (unphysical) upper bound; the drive factor and friction levels of the evidence
    (k_τ 0.75 / 1, F_c 0.75 / F_s 1.25 or F_c = F_s = 1 N m) on the rigid and the best joint;
    the shipped values with the best joint; the ringing's decay of the left-out runs."""
    j11 = quanser_stage1().arm.links[0].hub_inertia
    out = {}
    t0 = time.perf_counter()
    out["shipped_rigid"] = _judged(SHIPPED, None)
    out["physical_rigid"] = _judged(PHYSICAL, None)
    costs = {}
    for kj in (1e3, 3e3, 1e4, 5e4):
        for jm in (J_MOTOR, 0.5 * j11):
            comp = Compliance(kj, structural_damping(kj), jm)
            key = f"kj={comp.k_j:g} cj={comp.c_j:.4g} jm={comp.j_motor:.4g}"
            costs[key] = {"comp": dataclasses.asdict(comp), "cost": training_cost(PHYSICAL, comp)}
            print(f"{key}: training cost {costs[key]['cost']:.4f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    out["scan_costs"] = costs
    best = min(costs, key=lambda k: costs[k]["cost"])
    comp = Compliance(**costs[best]["comp"])
    out["best"] = best
    out["physical_best_joint"] = {"comp": costs[best]["comp"], **_judged(PHYSICAL, comp)}
    bound = Compliance(1e3, structural_damping(1e3, 1.0), J_MOTOR)
    out["physical_loss_factor_1"] = {"comp": dataclasses.asdict(bound), **_judged(PHYSICAL, bound)}
    fric = {}
    for kt in (0.75, 1.0):
        for fc, fs in ((0.75, 1.25), (1.0, 1.0)):
            v = {**PHYSICAL, "torque_factor": kt, "coulomb": fc, "stiction_factor": fs / fc}
            fric[f"kt={kt} fc={fc} fs={fs}"] = {
                "rigid": training_cost(v, None), "best_joint": training_cost(v, comp)}  # fmt: skip
    out["friction_costs"] = fric
    kbest = min(fric, key=lambda k: fric[k]["rigid"])
    kt, fc, fs = (float(x.split("=")[1]) for x in kbest.split())
    v2 = {**PHYSICAL, "torque_factor": kt, "coulomb": fc, "stiction_factor": fs / fc}
    out["friction_best"] = kbest
    out["physical2_rigid"] = _judged(v2, None)
    out["physical2_best_joint"] = _judged(v2, comp)
    out["shipped_best_joint"] = _judged(SHIPPED, comp)
    out["ringing"] = {
        "shipped_rigid": ringing_decay(SHIPPED, None),
        "physical_rigid": ringing_decay(PHYSICAL, None),
        "physical_best_joint": ringing_decay(PHYSICAL, comp),
    }
    out["wall_s"] = time.perf_counter() - t0
    return out


def main(argv: list[str]) -> dict:
    res = scan()
    if argv:
        Path(argv[0]).write_text(json.dumps(res, indent=1, default=float))
    for k, v in res.items():
        if isinstance(v, dict) and "summary" in v:
            print(k, round(v["cost"], 4), json.dumps(v["summary"]))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
