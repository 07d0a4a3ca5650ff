"""Evidence from the Quanser 2DSFL data for which physical effects the rig model lacks (issue 19).

    python benchmarks/rig_evidence.py [OUT.json]
    python benchmarks/rig_evidence.py --multistart [OUT.json]     # (f), about 10 min
    python benchmarks/rig_evidence.py --lugre [OUT.json]          # (g), LuGre hub friction
    python benchmarks/rig_evidence.py --offset [OUT.json]         # (h), the current offset
    python benchmarks/rig_evidence.py --offset-refit [OUT.json]   # (h), refits with it fixed
    python benchmarks/rig_evidence.py --start-e [OUT.json]        # (i), a physical start E

Prints a markdown report (the numbers of docs/validation.md, "Evidence from the data") and,
with OUT.json, writes them as JSON.  Only the shipped data and the rig model are used:

(a) torque factor vs hub inertia: short open-loop windows at the starts of the two-stage
    runs' moves (hub at rest, then driven by the *measured* current for 60 ms): the hub's
    response depends only on k_τ / J_hub there (friction and the spring are small); the
    error of each candidate model over these windows says which ratio the data support.
(b) friction: in the step runs the hub rests for long stretches (no encoder count changes);
    at rest θ̈_h = θ̇_h = 0, so the friction holds T = k_τ Ktg i + Ks θ_t (the root moment
    EI w''(0) is what the strain gauge is calibrated to: Ks θ_t, Ks = 3 EI / L).  The current
    is the controller's command recomputed from the logged signals (exact for the LQG; the
    H∞ controller from a zero state).  max |T| at rest bounds the stiction from below; T at
    the last rest sample before the hub moves again is a breakaway level.
(c) the current amplifier: measured vs commanded current (gain, delay + first-order lag,
    offset, residual, by hub speed) in lqr_full_10deg.mat and fsf/.
(d) modal damping: a decaying sinusoid fitted to θ_t where the hub rests after the step's
    swing (the hub-clamped mode's free decay; log decrement).
(e) strain-gauge dynamics / a tip-load mode: spectral peaks of θ_t above the first mode in
    the same rest windows, relative to the first mode's peak.
(f) ``--multistart``: the physically bounded fit from the evidence-based starts A-D (Coulomb
    0.4-0.9 N m, stiction 1.3-2.5 F_c, torque factor 0.75-1, ζ 0.01-0.02), every candidate
    judged on the left-out runs (deflection and hub NRMSE, resonance, peak deflection,
    steady-state error) beside the unbounded fit of issue 17; since (i) also from its start E.
(g) ``--lugre``: the same bounded fit with the LuGre hub friction (RigParams.friction_model
    "lugre": the seven default parameters plus the pre-sliding displacement, the bristle
    damping ratio and the Stribeck velocity, :data:`flexarm.rig.identify.LUGRE`) from the
    starts :data:`LUGRE_STARTS`, each end point judged on the left-out runs as in (f).
(h) ``--offset``: the drive's current offset (RigParams.current_offset): measured minus
    commanded current in the two runs that log both (per stage; over time, by the command's
    sign, the hub's speed and side), then the MEASURED offsets (not fitted) added to the
    shipped parameters and to (f)'s bounded end points A-D, judged on the left-out runs as in
    (f) (with the opposite sign as a control), and the two-stage runs replayed with their
    own measured offsets.
(i) ``--start-e``: physical candidates around the compliance pass's friction-scan point
    (k_τ 0.75, EI, tip and viscous at the shipped values; ζ 0.02 / 0.035 / 0.05, F_c 0.9 /
    1.0 / 1.1 N m, F_s/F_c 1 / 1.2), each scored by its TRAINING cost and judged on the
    left-out runs; the bounded fit of (f) from the one of least training cost (start "E").
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, filtfilt, lfilter, savgol_filter

from flexarm.rig import controllers as ctl
from flexarm.rig import data_dir, list_runs, load_run
from flexarm.rig.data import Run
from flexarm.rig.identify import apply
from flexarm.rig.presets import quanser_stage1, quanser_two_stage
from flexarm.rig.replay import dominant_frequency, simulate_run

DT = 0.002
#: the identification shipped before issue 19 (unbounded fit, docs/validation.md of then)
OLD_FIT = {
    "ei_factor": 1.0581518381543336,
    "tip_inertia": 0.09094817709789685,
    "viscous": 0.9464628823089914,
    "coulomb": 0.5654194260479675,
    "damping_ratio": 0.21115817174910637,
    "torque_factor": 0.3847686948280888,
}


def reconstructed_current(run: Run) -> np.ndarray:
    """The step run's commanded current, recomputed by its controller from the logged y."""
    c = ctl.for_run(run)
    ratio = round(c.sample_period / DT)
    z = c.z0.copy()
    u = np.zeros(run.time.size)
    uk = 0.0
    Y = np.column_stack([run.hub, run.deflection, run.reference])
    for k in range(run.time.size):
        if k % ratio == 0:
            uk = float(np.clip(c.Cc @ z + c.Dc @ Y[k], -c.umax, c.umax)[0])
            z = c.Ac @ z + c.Bc @ Y[k] + c.Bu[:, 0] * uk
        u[k] = uk
    return u


def rest_segments(hub: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """(start, end) index ranges where the encoder reading does not change."""
    still = np.concatenate([[False], np.diff(hub) == 0.0])
    out, k = [], 0
    n = hub.size
    while k < n:
        if still[k]:
            j = k
            while j < n and still[j]:
                j += 1
            if j - (k - 1) >= min_len:
                out.append((k - 1, j))
            k = j
        else:
            k += 1
    return out


# ------------------------------------------------------------------ (c) amplifier
def _lag1(c, tau):
    a = math.exp(-DT / tau)
    return lfilter([1 - a], [1, -a], c)


def amplifier_fit(c: np.ndarray, m: np.ndarray):
    """Measured current m = gain · lag(delay(c)) + offset fitted to the commanded c: the
    least-squares result, x = (gain, lag τ (s), offset (A), delay (samples))."""
    t = np.arange(c.size)

    def fun(p):
        g, tau, off, dl = p
        return g * _lag1(np.interp(t - dl, t, c), tau) + off - m

    return least_squares(fun, [1, 0.002, 0, 0.5],
                         bounds=([0.5, 1e-5, -0.2, 0], [1.5, 0.05, 0.2, 5]))  # fmt: skip


def current_fits():
    """(run, stage j, commanded c, measured m, the amplifier fit) of every stage of the two
    runs that log both currents."""
    for name in ("lqr_full_10deg.mat", "fsf"):
        r = load_run(data_dir() / name)
        for j in range(2):
            c, m = r.current_cmd[:, j], r.current_meas[:, j]
            yield r, j, c, m, amplifier_fit(c, m)


def amplifier() -> dict:
    res = {}
    for r, j, c, m, s in current_fits():
        g, tau, off, dl = s.x
        b, a = butter(4, 50 * 2 * DT)
        noise = m - filtfilt(b, a, m)
        rms_c = float(np.sqrt(np.mean(c**2)))
        entry = {
            "gain": float(g),
            "lag_ms": float(tau * 1e3),
            "delay_ms": float(dl * DT * 1e3),
            "offset_mA": float(off * 1e3),
            "residual_rel": float(np.sqrt(np.mean(s.fun**2)) / rms_c),
            "noise_rel": float(np.sqrt(np.mean(noise**2)) / rms_c),
            "raw_rel": float(np.sqrt(np.mean((m - c) ** 2)) / rms_c),
            "max_abs_cmd_A": float(np.abs(c).max()),
            "max_abs_meas_A": float(np.abs(m).max()),
        }
        if j == 0:
            w = savgol_filter(r.hub[:, 0], 15, 2, deriv=1, delta=DT)
            e = s.fun
            entry["residual_mA_by_speed"] = {
                f"{lo}-{hi} rad/s": float(np.sqrt(np.mean(e[(abs(w) >= lo) & (abs(w) < hi)] ** 2)) * 1e3)
                for lo, hi in ((0, 0.5), (0.5, 1.0), (1.0, 1.5))
                if np.sum((abs(w) >= lo) & (abs(w) < hi)) > 20
            }  # fmt: skip
        res[f"{r.name} stage {j + 1}"] = entry
    return res


# ------------------------------------------------------------------ (b) friction
def friction(k_tau: float = 1.0) -> dict:
    p = quanser_stage1()
    lk = p.arm.links[0]
    Ks = 3 * lk.flexural_rigidity / lk.length
    Ktg = p.torque_constant[0]
    out = {}
    for path in list_runs():
        run = load_run(path)
        if run.n_stages != 1 or not run.has_step:
            continue
        i = reconstructed_current(run)
        h = run.hub[:, 0]
        T = {
            k: kt * Ktg * i + Ks * run.deflection[:, 0] for k, kt in (("k1", 1.0), ("kfit", k_tau))
        }
        segs = rest_segments(h, round(0.04 / DT))
        skip = 0 if run.controller == "lqg" else round(0.5 / DT)  # H∞: zero-state transient
        held = {k: 0.0 for k in T}
        breakaway = {k: [] for k in T}
        for a, b in segs:
            if b <= skip:
                continue
            a = max(a, skip)
            for k, tt in T.items():
                held[k] = max(held[k], float(np.abs(tt[a:b]).max()))
                if b < h.size - 5:  # the hub moved again: the torque at the last rest sample
                    breakaway[k].append(float(abs(tt[b - 1])))
        out[run.name] = {
            "rest_segments": len(segs),
            "max_held_Nm_k1": held["k1"],
            "max_held_Nm_k_oldfit": held["kfit"],
            "breakaway_Nm_k1": breakaway["k1"],
            "breakaway_Nm_k_oldfit": breakaway["kfit"],
            "final_current_A": float(np.mean(i[-250:])),
        }
    return out


# ------------------------------------------------------------------ (d), (e) ringing
def _decay_fit(x: np.ndarray) -> tuple[float, float, float]:
    t = np.arange(x.size) * DT
    f0 = dominant_frequency(x, DT)

    def fun(p):
        A, s, w, ph, c, c1 = p
        return A * np.exp(-s * t) * np.cos(w * t + ph) + c + c1 * t - x

    best = None
    for ph in (0.0, 1.5, 3.0, 4.5):
        r = least_squares(fun, [np.ptp(x) / 2, 0.5, 2 * math.pi * f0, ph, float(x.mean()), 0.0])
        if best is None or r.cost < best.cost:
            best = r
    _A, s, w, ph, _c, _c1 = best.x
    wn = math.hypot(s, w)
    ss = float(np.sum(best.fun**2))
    r2 = 1 - ss / float(np.sum((x - x.mean()) ** 2))
    return float(wn / (2 * math.pi)), float(s / wn), float(r2)


def ringing() -> dict:
    out = {}
    for path in list_runs():
        run = load_run(path)
        if run.n_stages != 1 or not run.has_step:
            continue
        segs = [s for s in rest_segments(run.hub[:, 0], round(0.8 / DT)) if s[0] > 0]
        if not segs:
            out[run.name] = None
            continue
        a, b = max(segs, key=lambda s: s[1] - s[0])
        x = run.deflection[a:b, 0]
        f, z, r2 = _decay_fit(x)
        # spectral peaks above the first mode (strain-gauge dynamics, a tip-load mode)
        xd = x - np.polyval(np.polyfit(np.arange(x.size), x, 1), np.arange(x.size))
        nfft = 1 << 15
        X = np.abs(np.fft.rfft(xd * np.hanning(x.size), nfft))
        fr = np.fft.rfftfreq(nfft, DT)
        p1 = X[(fr > 1.0) & (fr < 3.0)].max()
        hi = (fr > 3.5) & (fr < 60.0)
        k = np.argmax(X * hi)
        out[run.name] = {
            "window_s": [a * DT, b * DT],
            "amplitude_deg": float(np.degrees(np.ptp(x))),
            "frequency_hz": f,
            "damping_ratio": z,
            "fit_r2": r2,
            "next_peak_hz": float(fr[k]),
            "next_peak_rel": float(X[k] / p1),
        }
    return out


# ------------------------------------------------------------------ (a) torque / inertia
def move_starts(run: Run, n_win: int) -> list[int]:
    """Starts of stage-1 moves: the hub has rested 40 ms and then moves, the current large."""
    h = run.hub[:, 0]
    out = []
    for _a, b in rest_segments(h, round(0.04 / DT)):
        k = b - 5  # 10 ms before the first count changes
        if k + n_win < h.size and np.abs(run.current_meas[b : b + n_win, 0]).mean() > 0.1:
            out.append(k)
    return out


def torque_inertia(n_win: int = 40) -> dict:
    """Hub-angle error over 60-ms open-loop windows from rest, for candidate models."""
    ds = quanser_two_stage()
    ident = apply(ds, OLD_FIT)
    lk = ds.arm.links[0]
    cands = {
        "datasheet (k_tau 1, J11)": ds,
        f"old fit (k_tau {ident.torque_factor[0]:.3f})": ident,
        "old fit, k_tau 1": replace(ident, torque_factor=(1.0, ident.torque_factor[1])),
    }
    for f in (1.5, 2.0, 2.6):
        links = (replace(ident.arm.links[0], hub_inertia=lk.hub_inertia * f), ident.arm.links[1])
        cands[f"old fit, k_tau 1, J_hub {f} J11"] = replace(
            ident, torque_factor=(1.0, ident.torque_factor[1]), arm=replace(ident.arm, links=links)
        )
    res = {k: [] for k in cands}
    n_windows = 0
    for name in ("lqr_full_10deg.mat", "fsf"):
        run = load_run(data_dir() / name)
        for k in move_starts(run, n_win):
            sl = slice(k, k + n_win)
            sub = Run(
                name=f"{run.name}@{k}", layout=run.layout, controller=run.controller,
                time=run.time[sl] - run.time[k], reference=run.reference[sl],
                hub=run.hub[sl], deflection=run.deflection[sl],
                current_cmd=np.ascontiguousarray(run.current_meas[sl]),
                current_meas=run.current_meas[sl],
            )  # fmt: skip
            n_windows += 1
            dh = run.hub[sl, 0] - run.hub[k, 0]
            for label, p in cands.items():
                pr = simulate_run(sub, p, mode="open")
                e = (pr.hub[:, 0] - pr.hub[0, 0]) - dh
                res[label].append(float(np.sqrt(np.mean(e**2)) / max(np.ptp(dh), 1e-9)))
    return {
        "windows": n_windows,
        "window_ms": n_win * DT * 1e3,
        "median_rel_error": {k: float(np.median(v)) for k, v in res.items()},
        "mean_rel_error": {k: float(np.mean(v)) for k, v in res.items()},
    }


#: (f) the evidence-based starts of the bounded multi-start fit (issue 19, second pass)
STARTS = {
    "A": {"coulomb": 0.6, "stiction_factor": 1.5, "damping_ratio": 0.02, "torque_factor": 0.8},
    "B": {"coulomb": 0.9, "stiction_factor": 1.3, "damping_ratio": 0.02, "torque_factor": 1.0},
    "C": {"ei_factor": 1.0, "tip_inertia": 0.1, "viscous": 2.0, "coulomb": 0.4,
          "stiction_factor": 2.5, "damping_ratio": 0.02, "torque_factor": 0.75},
    "D": {"ei_factor": 1.08, "tip_inertia": 0.08, "viscous": 2.5, "coulomb": 0.8,
          "stiction_factor": 1.8, "damping_ratio": 0.01, "torque_factor": 1.0},
    # (i) the physical candidate of least training cost of --start-e (issue 19, sixth pass):
    # EI, tip and viscous at the shipped values, k_τ 0.75, ζ 0.05, F_c = F_s = 1.1 N m
    "E": {"ei_factor": OLD_FIT["ei_factor"], "tip_inertia": OLD_FIT["tip_inertia"],
          "viscous": OLD_FIT["viscous"], "coulomb": 1.1, "stiction_factor": 1.0,
          "damping_ratio": 0.05, "torque_factor": 0.75},
}  # fmt: skip


def heldout(values: dict, simulator=None) -> dict:
    """Left-out metrics of one candidate: per run and summarised against issue 19's criteria.
    ``simulator(p)`` gives the function run -> Prediction of another model of the rig with
    parameters p (default: flexarm's replay, ``simulate_run``)."""
    from flexarm.rig import identify as idf
    from flexarm.rig.data import resolve
    from flexarm.rig.replay import compare, simulate_lumped

    p = idf.apply(quanser_stage1(), values)
    sim = (lambda run: simulate_run(run, p)) if simulator is None else simulator(p)
    rows = {}
    for name in idf.DEFAULT_VALIDATE:
        run = load_run(resolve(name))
        pred = sim(run)
        c, lump = compare(run, pred), compare(run, simulate_lumped(run))
        m, q = c["measured"], c["predicted"]
        rows[name] = {
            "nrmse_deflection": c["fit"]["nrmse_deflection"],
            "nrmse_hub": c["fit"]["nrmse_hub_angle"],
            "hub_le_lumped": c["fit"]["nrmse_hub_angle"] <= lump["fit"]["nrmse_hub_angle"],
            "resonance_rel_err": abs(q["resonance_hz"] / m["resonance_hz"] - 1)
            if q["resonance_hz"] else 1.0,
            "peak_rel_err": abs(q["max_abs_deflection"] / m["max_abs_deflection"] - 1),
            "sse_err_deg": abs(math.degrees(q["steady_state_error"] - m["steady_state_error"])),
            "final_hub_err_deg": math.degrees(
                float(np.mean(pred.hub[-250:, 0]) - np.mean(run.hub[-250:, 0]))
            ),
        }  # fmt: skip
    col = {k: [r[k] for r in rows.values()] for k in next(iter(rows.values()))}
    summary = {
        "deflection_nrmse_mean": float(np.mean(col["nrmse_deflection"])),
        "deflection_nrmse_max": max(col["nrmse_deflection"]),
        "hub_nrmse_mean": float(np.mean(col["nrmse_hub"])),
        "hub_le_lumped": sum(col["hub_le_lumped"]),
        "resonance_within_5pct": sum(v <= 0.05 for v in col["resonance_rel_err"]),
        "resonance_err_max": max(col["resonance_rel_err"]),
        "peak_within_30pct": sum(v <= 0.3 for v in col["peak_rel_err"]),
        "peak_err_mean": float(np.mean(col["peak_rel_err"])),
        "sse_within_0.5deg": sum(v <= 0.5 for v in col["sse_err_deg"]),
        "sse_err_mean_deg": float(np.mean(col["sse_err_deg"])),
    }
    return {"values": values, "summary": summary, "runs": rows}


def multistart(max_nfev: int = 60) -> dict:
    """(f) the bounded fit (default parameters, four training runs) from each of :data:`STARTS`
    (the rest of each start: EI 1.05, tip 0.091, viscous 1.0; E, section (i)'s, names its
    own), each candidate judged on the LEFT-OUT runs, beside the unbounded fit of issue 17
    (:data:`OLD_FIT`)."""
    from flexarm.rig import identify as idf

    base = {"ei_factor": 1.05, "tip_inertia": 0.091, "viscous": 1.0}
    out = {"old_unbounded": {**heldout({**OLD_FIT, "stiction_factor": 1.0}), "cost": 0.0636}}
    for k, st in STARTS.items():
        ident = idf.identify(list(idf.DEFAULT_TRAIN), initial={**base, **st}, max_nfev=max_nfev)
        out[k] = {**heldout(ident.values), "start": {**base, **st}, "cost": ident.cost,
                  "nfev": ident.nfev, "converged": ident.converged,
                  "on_bound": [
                      n for n, v in ident.values.items()
                      if min(abs(math.log(v / idf.PARAMETERS[n][1])),
                             abs(math.log(v / idf.PARAMETERS[n][2]))) < 0.01]}  # fmt: skip
    return out


#: (g) the starts of the LuGre fit: the friction of (f)'s starts A-D with bristles from soft
#: to stiff, and (f)'s best bounded end point C with mid-range bristles
LUGRE_STARTS = {
    "LA": {**STARTS["A"], "presliding_displacement": 3e-3, "bristle_damping_ratio": 1.0,
           "stribeck_velocity": 0.005},
    "LB": {**STARTS["B"], "presliding_displacement": 3e-4, "bristle_damping_ratio": 0.5,
           "stribeck_velocity": 0.02},
    "LC": {**STARTS["C"], "presliding_displacement": 1e-3, "bristle_damping_ratio": 0.5,
           "stribeck_velocity": 0.01},
    "LD": {**STARTS["D"], "presliding_displacement": 5e-3, "bristle_damping_ratio": 1.5,
           "stribeck_velocity": 0.01},
    "LCend": {"ei_factor": 1.085, "tip_inertia": 0.0879, "viscous": 3.0, "coulomb": 0.734,
              "stiction_factor": 2.4, "damping_ratio": 0.03, "torque_factor": 0.75,
              "presliding_displacement": 2e-3, "bristle_damping_ratio": 1.0,
              "stribeck_velocity": 0.01},
    # the Karnopp-like limit: C's end point with the stiffest bristles of the range
    "LCstiff": {"ei_factor": 1.085, "tip_inertia": 0.0879, "viscous": 3.0, "coulomb": 0.734,
                "stiction_factor": 2.4, "damping_ratio": 0.03, "torque_factor": 0.75,
                "presliding_displacement": 1.1e-4, "bristle_damping_ratio": 1.0,
                "stribeck_velocity": 0.01},
    # LA's start with the hub inertia free too (0.8-2.5 J11): a hub-side inertia that the
    # bristles may need
    "LH": {**STARTS["A"], "presliding_displacement": 3e-3, "bristle_damping_ratio": 1.0,
           "stribeck_velocity": 0.005, "hub_inertia_factor": 1.5},
    "LHstiff": {"ei_factor": 1.085, "tip_inertia": 0.0879, "viscous": 3.0, "coulomb": 0.734,
                "stiction_factor": 2.4, "damping_ratio": 0.03, "torque_factor": 0.75,
                "presliding_displacement": 1.1e-4, "bristle_damping_ratio": 1.0,
                "stribeck_velocity": 0.01, "hub_inertia_factor": 1.5},
}  # fmt: skip


def two_stage(values: dict) -> dict:
    """The two-stage criterion of issue 19 for stage-1 ``values`` (stage 2 datasheet): every
    hub and deflection NRMSE of both stages, closed loop, against the lumped model's."""
    from flexarm.rig.replay import compare, simulate_lumped

    p = apply(quanser_two_stage(), values)
    out = {}
    for name in ("lqr_full_10deg.mat", "fsf"):
        run = load_run(data_dir() / name)
        c, lump = compare(run, simulate_run(run, p)), compare(run, simulate_lumped(run))
        keys = ("nrmse_hub_angle", "nrmse_deflection", "nrmse_hub_angle_2", "nrmse_deflection_2")
        out[run.name] = {k: [c["fit"][k], lump["fit"][k]] for k in keys}
        out[run.name]["all_le_lumped"] = all(c["fit"][k] <= lump["fit"][k] for k in keys)
    return out


def multistart_lugre(max_nfev: int = 60, starts: list[str] | None = None) -> dict:
    """(g) the bounded LuGre fit (default parameters + :data:`flexarm.rig.identify.LUGRE`,
    four training runs) from each of :data:`LUGRE_STARTS`, each judged on the LEFT-OUT runs."""
    import time

    from flexarm.rig import identify as idf

    base = {"ei_factor": 1.05, "tip_inertia": 0.091, "viscous": 1.0}
    out = {}
    if not starts:  # the shipped unbounded fit, judged by the same functions
        v = {**OLD_FIT, "stiction_factor": 1.0}
        out["old_unbounded"] = {**heldout(v), "two_stage": two_stage(v), "cost": 0.0636}
        print(json.dumps({"old_unbounded": out["old_unbounded"]}, indent=1), flush=True)
    for k in starts or list(LUGRE_STARTS):
        st = {**base, **LUGRE_STARTS[k]}
        names = (*idf.DEFAULT_PARAMETERS, *idf.LUGRE,
                 *(("hub_inertia_factor",) if "hub_inertia_factor" in st else ()))  # fmt: skip
        t0 = time.perf_counter()
        ident = idf.identify(list(idf.DEFAULT_TRAIN), names=names, initial=st, max_nfev=max_nfev)
        corr = np.array(ident.correlation, float)
        off = np.abs(corr - np.diag(np.diag(corr)))
        i, j = np.unravel_index(int(np.nanargmax(off)), off.shape)
        out[k] = {**heldout(ident.values), "two_stage": two_stage(ident.values),
                  "start": st, "cost": ident.cost,
                  "nfev": ident.nfev, "converged": ident.converged, "wall_s": time.perf_counter() - t0,
                  "ci95": ident.ci95,
                  "max_correlation": [names[i], names[j], float(corr[i, j])],
                  "on_bound": [
                      n for n, v in ident.values.items()
                      if min(abs(math.log(v / idf.PARAMETERS[n][1])),
                             abs(math.log(v / idf.PARAMETERS[n][2]))) < 0.01]}  # fmt: skip
        print(json.dumps({k: out[k]}, indent=1), flush=True)
    return out


# ------------------------------------------------------------------ (h) current offset
def offset_evidence() -> dict:
    """The drive's current offset, measured minus commanded current after the gain, delay and
    lag of (c) (m − g·lag(delay(c)), mA), in the two runs that log both currents, per stage:
    its fit value, its mean and spread in 2-s windows while the hub rests (|θ̇_h| < 0.02
    rad/s), and its mean by the command's sign, by hub speed and by hub side."""
    out = {}
    for r, j, c, m, s in current_fits():
        g, tau, off, dl = s.x
        t = np.arange(c.size)
        d = (m - g * _lag1(np.interp(t - dl, t, c), tau)) * 1e3
        w = savgol_filter(r.hub[:, j], 15, 2, deriv=1, delta=DT)
        rest = np.abs(w) < 0.02
        win = round(2.0 / DT)
        means = [float(d[k : k + win][rest[k : k + win]].mean())
                 for k in range(0, c.size - win + 1, win) if rest[k : k + win].sum() > 50]  # fmt: skip
        sel = {
            "command > +10 mA": c > 0.01, "command < -10 mA": c < -0.01,
            "|command| < 10 mA": np.abs(c) < 0.01, "hub at rest": rest,
            "hub speed >= 0.02 rad/s": ~rest, "hub angle > 0": r.hub[:, j] > 0,
            "hub angle < 0": r.hub[:, j] < 0,
        }  # fmt: skip
        out[f"{r.name} stage {j + 1}"] = {
            "offset_mA": float(off * 1e3),
            "offset_A": float(off),
            "mean_raw_mA": float(np.mean(m - c) * 1e3),
            "rest_2s_window_means_mA": means,
            "rest_2s_window_mean_range_mA": [min(means), max(means)],
            "rest_std_mA": float(d[rest].std()),
            "by": {k: [float(d[v].mean()), int(v.sum())] for k, v in sel.items() if v.sum() > 20},
        }
    return out


#: (f)'s bounded end points A-D, as docs/validation.md's table gives them (rounded)
ENDPOINTS = {
    "A": (1.055, 0.0753, 0.938, 1.20, 1.52, 0.05, 0.706),
    "B": (1.043, 0.0663, 1.03, 1.18, 1.006, 0.05, 0.703),
    "C": (1.085, 0.0879, 3.00, 0.734, 2.48, 0.05, 0.711),
    "D": (1.008, 0.0766, 3.55, 0.783, 1.51, 0.030, 0.729),
}
_NAMES = ("ei_factor", "tip_inertia", "viscous", "coulomb", "stiction_factor", "damping_ratio",
          "torque_factor")  # fmt: skip


def two_stage_offset(values: dict, offsets: dict) -> dict:
    """Both two-stage runs replayed closed loop with stage-1 ``values`` (stage 2 datasheet),
    without and with each run's own measured offsets (stage 1 and 2): the NRMSE of every
    hub, deflection and commanded-current channel, and the lumped model's."""
    from flexarm.rig.replay import compare, simulate_lumped

    out = {}
    for name in ("lqr_full_10deg.mat", "fsf"):
        run = load_run(data_dir() / name)
        o1 = offsets[f"{run.name} stage 1"]["offset_A"]
        o2 = offsets[f"{run.name} stage 2"]["offset_A"]
        lump = compare(run, simulate_lumped(run))["fit"]
        row = {"lumped": lump}
        for label, oo in (("offset 0", (0.0, 0.0)), ("own offset", (o1, o2))):
            p = apply(quanser_two_stage(), values).replace(current_offset=oo)
            row[label] = compare(run, simulate_run(run, p))["fit"]
        out[run.name] = row
    return out


def offset_judgement() -> dict:
    """(h): the measured offsets added (not fitted) to the shipped fit and to A-D, each judged
    on the left-out runs by :func:`heldout`; +|offset| as a control of the sign."""
    ev = offset_evidence()
    o_lqr = ev["lqr_full_10deg stage 1"]["offset_A"]
    o_fsf = ev["fsf stage 1"]["offset_A"]
    offs = {"0": 0.0, "lqr": o_lqr, "fsf": o_fsf, "+lqr (control)": -o_lqr}
    cands = {"shipped": {**OLD_FIT, "stiction_factor": 1.0},
             **{k: dict(zip(_NAMES, v, strict=True)) for k, v in ENDPOINTS.items()}}  # fmt: skip
    judged = {}
    for k, vals in cands.items():
        for lab, o in offs.items():
            h = heldout({**vals, "current_offset": o})
            judged[f"{k}, offset {lab}"] = h
            sm = h["summary"]
            print(f"{k:8s} offset {lab:15s} ({o * 1e3:+6.2f} mA): "
                  + ", ".join(f"{a} {b:.4g}" for a, b in sm.items()), flush=True)  # fmt: skip
    return {
        "evidence": ev,
        "offsets_A": offs,
        "heldout": judged,
        "two_stage": two_stage_offset({**OLD_FIT, "stiction_factor": 1.0}, ev),
    }


def offset_refit(max_nfev: int = 60) -> dict:
    """(h) the fair test of a fixed offset: the seven default parameters fitted again on the
    four training runs with the measured stage-1 offset of lqr_full_10deg held fixed (not
    fitted), within the wide bounds of issue 17's unbounded fit (identify.ACCEPTED) from the
    shipped values, and within the physical bounds from (f)'s start C; each end point
    judged on the left-out runs by :func:`heldout`, beside the same fits without offset
    (the bounded one: (f)'s C)."""
    from flexarm.rig import identify as idf

    o = offset_evidence()["lqr_full_10deg stage 1"]["offset_A"]
    wide = {k: (idf.PARAMETERS[k][0], *idf.ACCEPTED[k]) for k in idf.PARAMETERS}
    physical = dict(idf.PARAMETERS)
    base = {"ei_factor": 1.05, "tip_inertia": 0.091, "viscous": 1.0}
    starts = {
        "unbounded from the shipped values": (wide, {**OLD_FIT, "stiction_factor": 1.0}),
        "bounded from (f)'s start C": (physical, {**base, **STARTS["C"]}),
    }
    out = {}
    for label, (bounds, start) in starts.items():
        for off in (o, 0.0) if label.startswith("unbounded") else (o,):
            idf.PARAMETERS.clear()
            idf.PARAMETERS.update(bounds)
            try:
                ident = idf.identify(list(idf.DEFAULT_TRAIN), initial=start, max_nfev=max_nfev,
                                     base=quanser_stage1().replace(current_offset=off))  # fmt: skip
            finally:
                idf.PARAMETERS.clear()
                idf.PARAMETERS.update(physical)
            key = f"{label}, offset {off * 1e3:+.2f} mA"
            out[key] = {**heldout({**ident.values, "current_offset": off}), "cost": ident.cost,
                        "nfev": ident.nfev, "converged": ident.converged}  # fmt: skip
            print(key, json.dumps({k: out[key][k] for k in ("values", "summary", "cost", "nfev")}),
                  flush=True)  # fmt: skip
    return out


# ------------------------------------------------------------------ (i) a physical start
#: (i) the physical values of the compliance pass's friction scan (docs/validation.md, "The
#: drive's compliance"): EI, tip inertia and viscous at the shipped fit's values, k_τ 0.75
#: (the lower end of the drive's 0.75-1), modal damping from the free decay (d)
PHYSICAL = {"ei_factor": OLD_FIT["ei_factor"], "tip_inertia": OLD_FIT["tip_inertia"],
            "viscous": OLD_FIT["viscous"], "torque_factor": 0.75}  # fmt: skip
#: (i) the grid around it: ζ from the free decay (0.02) to the physical upper bound (0.05),
#: F_c ±10 % about the held torques' 1 N m (b), F_s = F_c or 1.2 F_c
PHYSICAL_GRID = {"damping_ratio": (0.02, 0.035, 0.05), "coulomb": (0.9, 1.0, 1.1),
                 "stiction_factor": (1.0, 1.2)}  # fmt: skip


def training_cost(values: dict) -> float:
    """identify's cost 0.5 Σ r² of ``values`` on the four training runs (its own residual)."""
    from flexarm.rig import identify as idf
    from flexarm.rig.data import resolve

    p = idf.apply(quanser_stage1(), values)
    r = np.concatenate([idf._residual(load_run(resolve(n)), p, None) for n in idf.DEFAULT_TRAIN])
    return 0.5 * float(r @ r)


def physical_start(max_nfev: int = 60) -> dict:
    """(i) every candidate of :data:`PHYSICAL_GRID` scored by its TRAINING cost and judged on
    the left-out runs (:func:`heldout`); the bounded fit of (f) from the one of least
    training cost (start "E"), its end point judged the same way."""
    import itertools

    from flexarm.rig import identify as idf

    out = {"candidates": {}}
    names = list(PHYSICAL_GRID)
    for combo in itertools.product(*PHYSICAL_GRID.values()):
        v = {**PHYSICAL, **dict(zip(names, combo, strict=True))}
        key = " ".join(f"{n}={x:g}" for n, x in zip(names, combo, strict=True))
        out["candidates"][key] = {**heldout(v), "cost": training_cost(v)}
        sm = out["candidates"][key]["summary"]
        print(f"{key}: cost {out['candidates'][key]['cost']:.4f}; "
              + ", ".join(f"{a} {b:.4g}" for a, b in sm.items()), flush=True)  # fmt: skip
    best = min(out["candidates"], key=lambda k: out["candidates"][k]["cost"])
    start = out["candidates"][best]["values"]
    out["best"] = best
    out["best_is_STARTS_E"] = start == STARTS["E"]
    ident = idf.identify(list(idf.DEFAULT_TRAIN), initial=start, max_nfev=max_nfev)
    out["E"] = {**heldout(ident.values), "start": start, "cost": ident.cost,
                "nfev": ident.nfev, "converged": ident.converged,
                "on_bound": [
                    n for n, v in ident.values.items()
                    if min(abs(math.log(v / idf.PARAMETERS[n][1])),
                           abs(math.log(v / idf.PARAMETERS[n][2]))) < 0.01]}  # fmt: skip
    print("E", json.dumps({k: out["E"][k] for k in ("values", "summary", "cost", "nfev",
                                                   "converged", "on_bound")}), flush=True)  # fmt: skip
    return out


#: option -> (output key, section, print the JSON): each runs one section alone and writes
#: its JSON to the optional file after it
OPTIONS = {
    # (i), the physical grid and the fit from its best (minutes)
    "--start-e": ("i_physical_start", lambda rest: physical_start(), False),
    # (h), the refits with the offset fixed (minutes)
    "--offset-refit": ("h_offset_refit", lambda rest: offset_refit(), False),
    # (h) alone, about a minute
    "--offset": ("h_offset", lambda rest: offset_judgement(), True),
    # (g) alone; --lugre OUT.json [START ...]: those starts
    "--lugre": ("g_lugre", lambda rest: multistart_lugre(starts=rest[1:] or None), False),
    # (f) alone: the bounded fits from STARTS, about 2 min each
    "--multistart": ("f_multistart", lambda rest: multistart(), True),
}


def _write(out: dict, path: str | None, echo: bool) -> dict:
    if echo:
        print(json.dumps(out, indent=1))
    if path:
        with open(path, "w") as f:
            json.dump(out, f, indent=1)
    return out


def main(argv: list[str]) -> dict:
    if argv[:1] and argv[0] in OPTIONS:
        key, section, echo = OPTIONS[argv[0]]
        rest = argv[1:]
        return _write({key: section(rest)}, rest[0] if rest else None, echo)
    k_fit = OLD_FIT["torque_factor"]
    out = {
        "a_torque_inertia": torque_inertia(),
        "b_friction": friction(k_fit),
        "c_amplifier": amplifier(),
        "d_e_ringing": ringing(),
    }
    return _write(out, argv[0] if argv else None, True)


if __name__ == "__main__":
    main(sys.argv[1:])
