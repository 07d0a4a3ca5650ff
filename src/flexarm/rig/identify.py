"""Output-error identification of the rig's uncertain parameters from measured runs.

The residual of a training run is the simulated minus the measured hub angle and deflection
(every 5th logged sample, 10 ms), each divided by the measured signal's range and by the
square root of its length (every run and channel weighs the same), plus the deflection over
the late ringing (from 0.3 s after the largest swing, over the ringing's own range) and the
relative error of the ringing's dominant frequency: without these the 0.2° ringing that
shows the structural mode weighs nothing against the 2° swing of the step.  The parameters are
fitted in log space (all are positive) by :func:`scipy.optimize.least_squares` (trust-region
reflective, forward-difference Jacobian); the simulations of the runs go in parallel threads
(the compiled loop releases the GIL).

Confidence intervals: the residuals are correlated in time (m counts samples, not independent
errors), so cov(log p) is the cluster-robust sandwich (JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g) (JᵀJ)⁻¹
over time blocks g of :data:`BLOCK_S` seconds of every run (:func:`sandwich_covariance`),
never narrower than the white-noise (JᵀJ)⁻¹ s²; 95 % as exp(log p ± 1.96 σ).  Both σ and the
correlation matrix of the estimates are written to ``identified.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .. import _io, _validation
from ..errors import ParameterError
from .data import Run, data_digest, load_run, resolve
from .params import (  # noqa: F401 - the parameter files, re-exported for identify's users
    ACCEPTED,
    BOUND_SLACK,
    LUGRE,
    LUGRE_START,
    MEASURED,
    PARAMETERS,
    SHIPPED,
    STAGE2,
    _friction_model_of,
    _lugre_values,
    _read_parameters,
    _stage2_values,
    _toml_value,
    apply,
    default_params,
    load_params,
    outside_physical_range,
    to_toml,
    values_of,
)
from .plant import build_plant
from .presets import (
    RigParams,
    quanser_stage1,
    quanser_two_stage,
)
from .replay import (
    compare,
    dominant_frequency,
    nrmse,
    overlay_figure,
    simulate_lumped,
    simulate_run,
    step_window,
    write_json,
)

DEFAULT_PARAMETERS = (
    "ei_factor", "tip_inertia", "viscous", "coulomb", "stiction_factor", "damping_ratio",
    "torque_factor",
)  # fmt: skip
DEFAULT_TRAIN = (
    "lqg_step_20deg_run01",
    "lqg_step_neg_10deg_run01",
    "hinf_step_neg_20deg_run01",
    "hinf_step_10deg_run01",
)
DEFAULT_VALIDATE = (
    "lqg_step_neg_20deg_run01",
    "lqg_step_10deg_run01",
    "lqg_step_0deg_run02",
    "hinf_step_20deg_run01",
    "hinf_step_neg_10deg_run01",
    "hinf_step_0deg_run02",
)
DECIMATE = 5


def _runs(items) -> list[Run]:
    return [x if isinstance(x, Run) else load_run(resolve(x)) for x in items]


def _label(item, run: Run) -> str:
    return repr(str(item)) if not isinstance(item, Run) else f"run {run.name!r}"


def _check_distinct(what: str, items, runs: list[Run]) -> list[str]:
    """The data digests of ``runs``; a :class:`ParameterError` if two hold the same data
    (the same file twice, or a byte-identical copy under another name)."""
    digests = [data_digest(r) for r in runs]
    seen: dict[str, int] = {}
    for i, d in enumerate(digests):
        if d in seen:
            j = seen[d]
            a, b = _label(items[j], runs[j]), _label(items[i], runs[i])
            same = (
                f"{a} is given twice (entries {j + 1} and {i + 1})"
                if a == b
                else f"{a} (entry {j + 1}) and {b} (entry {i + 1}) hold the same data"
            )
            raise ParameterError(
                f"identify: {what} holds the same run twice: {same} (data SHA-256 "
                f"{d[:16]}...); give each run once"
            )
        seen[d] = i
    return digests


#: scipy.optimize.least_squares's status codes, in flexarm's words
_STOPS = {
    1: "converged: the gradient fell below gtol = 1e-8",
    2: "converged: the cost changed by less than ftol = 1e-8 (relative) in the last step",
    3: "converged: the step fell below xtol = 1e-8 (relative)",
    4: "converged: the cost change and the step both fell below ftol = xtol = 1e-8",
}


def _stop_message(status: int, nfev: int, max_nfev: int, scipy_message: str) -> str:
    evals = f"{nfev} evaluation{'' if nfev == 1 else 's'} of the residual"
    if status == 0:
        return (
            f"the fit did not converge: it stopped after {evals}, "
            f"the limit max_nfev = {max_nfev} (the Jacobian's finite differences are not "
            "counted), so the values are its last iterate, not an optimum, and their "
            "intervals do not hold; raise --max-nfev (identify(max_nfev=...) from Python) and fit again"
        )
    if status in _STOPS:
        return f"{_STOPS[status]} after {evals}"
    return f"the fit failed (scipy least_squares status {status}: {scipy_message})"


def ringing_window(run: Run) -> tuple[int, int] | None:
    """(start, end) of the measured ringing: from 0.3 s after the largest deflection swing
    that follows the step to the end of the step's window (None without a step)."""
    w = step_window(run.time, run.reference[:, 0])
    if w is None:
        return None
    k0, k1, _, _ = w
    kp = k0 + int(np.argmax(np.abs(run.deflection[k0:k1, 0])))
    start = kp + round(0.3 / run.sample_period)
    return (start, k1) if k1 - start > 200 else None


#: forward-difference step of the Jacobian in log space (2 % of each parameter).  The residual
#: is not smooth at small scales: the encoder's quantisation feeds the controller, and a
#: stick or slip event moves by a whole sub-step; at a 0.1 % step the stiction column of the
#: Jacobian was exactly zero and the EI column 30 times its 2 % value (issue 19)
DIFF_STEP = 2e-2

#: length (s) of the time blocks of the residuals' cluster-robust (sandwich) covariance
BLOCK_S = 0.5


def _residual(
    run: Run, p: RigParams, t_final: float | None, plant=None, blocks: bool = False
) -> np.ndarray:
    """Output error of θ_h and θ_t (each over its range), plus two terms on the ringing
    (θ_t over the ringing window, over the ringing's own range, and the relative error of
    its dominant frequency), so that the small late ringing weighs as much as the swing.

    With ``blocks``: (residual, block index of each entry), the blocks being the
    :data:`BLOCK_S`-long time windows of the run (the frequency term in the last one)."""
    pred = simulate_run(run, p, t_final=t_final, plant=plant)
    k = pred.time.size
    parts = []
    labels = []
    series = []
    kb = max(1, round(BLOCK_S / run.sample_period))
    for j in range(run.n_stages):
        series += [
            (run.hub[:k, j], pred.hub[:, j], 0),
            (run.deflection[:k, j], pred.deflection[:, j], 0),
        ]
    ring = ringing_window(run)
    if ring is not None and ring[1] <= k:
        a, b = ring
        series.append((run.deflection[a:b, 0], pred.deflection[a:b, 0], a))
    for meas, sim, first in series:
        labels.append((first + np.arange(0, meas.size, DECIMATE)) // kb)
        m, s = meas[::DECIMATE], sim[::DECIMATE]
        rng = max(float(np.ptp(m)), 1e-6)
        r = (s - m) / rng / math.sqrt(m.size)
        if not pred.ok or not np.all(np.isfinite(r)):
            r = np.where(np.isfinite(r), r, 1.0)
            r = np.maximum(np.abs(r), 1.0 / math.sqrt(m.size))
        parts.append(r)
    if ring is not None and ring[1] <= k:
        a, b = ring
        fm = dominant_frequency(run.deflection[a:b, 0], run.sample_period)
        fs = dominant_frequency(pred.deflection[a:b, 0], run.sample_period)
        parts.append(np.array([(fs - fm) / fm if math.isfinite(fs) else 1.0]))
        labels.append(np.array([(k - 1) // kb]))
    r = np.concatenate(parts)
    return (r, np.concatenate(labels)) if blocks else r


def sandwich_covariance(J: np.ndarray, r: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Cluster-robust covariance (JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g) (JᵀJ)⁻¹ · G/(G−1) of a
    least-squares estimate whose residuals are correlated within the groups (time blocks of
    the runs) and independent between them."""
    bread = np.linalg.pinv(J.T @ J)
    q = J.shape[1]
    meat = np.zeros((q, q))
    ug = np.unique(groups)
    for g in ug:
        s = J[groups == g].T @ r[groups == g]
        meat += np.outer(s, s)
    G = ug.size
    return bread @ meat @ bread * (G / max(1, G - 1))


@dataclasses.dataclass
class Identification:
    params: RigParams
    names: tuple[str, ...]
    values: dict[str, float]
    initial: dict[str, float]
    sigma_log: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    cost: float
    nfev: int
    wall_s: float
    train: tuple[str, ...]
    train_fit: dict[str, dict]
    message: str
    #: False when the fit stopped at max_nfev (``message`` says so in flexarm's words)
    converged: bool = True
    #: σ of log p from (JᵀJ)⁻¹ s² (white residuals), for comparison with ``sigma_log``
    sigma_log_iid: dict[str, float] = dataclasses.field(default_factory=dict)
    #: correlation matrix of the log-parameter estimates (sandwich covariance), names order
    correlation: list = dataclasses.field(default_factory=list)


def identify(
    train,
    *,
    base: RigParams | None = None,
    names=DEFAULT_PARAMETERS,
    initial: dict[str, float] | None = None,
    t_final: float | None = None,
    workers: int | None = None,
    max_nfev: int = 60,
    verbose: bool = False,
) -> Identification:
    """Fit ``names`` on the training runs (paths, names or :class:`Run`)."""
    train = list(train)
    if not train:
        raise ParameterError("identify: the training list is empty (give at least one run)")
    runs = _runs(train)
    _check_distinct("the training list", train, runs)
    max_nfev = _validation.integer("identify", "max_nfev", max_nfev, 1)
    base = quanser_stage1() if base is None else base
    if any(r.n_stages != base.n_joints for r in runs):
        raise ParameterError(
            f"identify: training runs must have {base.n_joints} stage(s) like the base parameters "
            "(stage-1 step runs for the default one stage)"
        )
    names = tuple(names)
    measured = [n for n in names if n in MEASURED]
    if measured:
        raise ParameterError(
            f"identify: {measured} (A) are measured, not fitted (the drive's current offset "
            "comes from the logged current); set them in the base parameters "
            "(RigParams.current_offset) instead"
        )
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown or not names:
        raise ParameterError(f"identify: unknown parameters {unknown}; known: {list(PARAMETERS)}")
    start = {**LUGRE_START, **values_of(base)}
    start["coulomb"] = max(start["coulomb"], 0.1)
    if "coulomb_2" in start:
        start["coulomb_2"] = max(start["coulomb_2"], 0.01)
    start.update(initial or {})
    lo = np.log([PARAMETERS[n][1] for n in names])
    hi = np.log([PARAMETERS[n][2] for n in names])
    x0 = np.clip(np.log([start[n] for n in names]), lo + 1e-9, hi - 1e-9)
    workers = workers or min(len(runs), os.cpu_count() or 1)
    pool = ThreadPoolExecutor(max_workers=workers)

    def params_at(x):
        return apply(base, dict(zip(names, np.exp(x).tolist(), strict=True)))

    size = []

    def fun(x):
        try:
            p = params_at(x)
        except ParameterError:
            # a combination outside the model's domain (a LuGre σ1 above its passivity bound
            # 4 sqrt(2e) F_c/v_s): the worst residual, as a run that fails
            if not size:
                raise
            return np.ones(size[0])
        pl = build_plant(p)  # one plant for all runs
        r = np.concatenate(list(pool.map(lambda r: _residual(r, p, t_final, pl), runs)))
        size[:] = [r.size]
        if verbose:
            vals = " ".join(f"{n}={v:.4g}" for n, v in zip(names, np.exp(x), strict=True))
            print(f"  cost {0.5 * r @ r:.5g}  {vals}", file=sys.stderr, flush=True)
        return r

    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    try:
        res = least_squares(fun, x0, bounds=(lo, hi), diff_step=DIFF_STEP, x_scale=1.0,
                            max_nfev=max_nfev, method="trf")  # fmt: skip
    finally:
        pool.shutdown()
    wall = time.perf_counter() - t0
    m, q = res.fun.size, len(names)
    s2 = float(res.fun @ res.fun) / max(1, m - q)
    J = res.jac
    # block labels of every residual entry: (run, time block) -> one group id
    pl = build_plant(params_at(res.x))
    groups = np.concatenate([
        1000 * i + _residual(r, params_at(res.x), t_final, pl, blocks=True)[1]
        for i, r in enumerate(runs)
    ])  # fmt: skip
    if verbose:
        print(f"  Jacobian column norms {np.linalg.norm(J, axis=0)}", file=sys.stderr)
    try:
        cov_iid = np.linalg.inv(J.T @ J) * s2
        sig_iid = np.sqrt(np.clip(np.diag(cov_iid), 0, None))
        cov = sandwich_covariance(J, res.fun, groups)
        sig = np.sqrt(np.clip(np.diag(cov), 0, None))
        # the robust interval is never narrower than the white-noise one
        sig = np.maximum(sig, sig_iid)
        d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
        corr = cov / np.outer(d, d)
    except np.linalg.LinAlgError:
        sig = sig_iid = np.full(q, np.inf)
        corr = np.full((q, q), np.nan)
    vals = dict(zip(names, np.exp(res.x).tolist(), strict=True))
    p = dataclasses.replace(params_at(res.x), name="identified")
    fits = {}
    for r in runs:
        pr = simulate_run(r, p, t_final=t_final)
        k = pr.time.size
        fits[r.name] = {
            "nrmse_hub_angle": nrmse(pr.hub[:, 0], r.hub[:k, 0]),
            "nrmse_deflection": nrmse(pr.deflection[:, 0], r.deflection[:k, 0]),
        }
    return Identification(
        params=p,
        names=names,
        values=vals,
        initial={n: float(start[n]) for n in names},
        sigma_log=dict(zip(names, sig.tolist(), strict=True)),
        sigma_log_iid=dict(zip(names, sig_iid.tolist(), strict=True)),
        correlation=corr.tolist(),
        ci95={
            n: (float(np.exp(res.x[i] - 1.96 * sig[i])), float(np.exp(res.x[i] + 1.96 * sig[i])))
            for i, n in enumerate(names)
        },
        cost=float(res.cost),
        nfev=int(res.nfev),
        wall_s=wall,
        train=tuple(r.name for r in runs),
        train_fit=fits,
        message=_stop_message(int(res.status), int(res.nfev), max_nfev, str(res.message)),
        converged=int(res.status) > 0,
    )


def _offsets_of(p: RigParams) -> dict[str, float]:
    """The nonzero current offsets of ``p`` as [parameters] entries (measured, not fitted)."""
    return {k: v for k, v in values_of(p).items() if k in MEASURED}


def identified_toml(ident: Identification) -> str:
    doc = {
        "preset": "quanser_two_stage" if ident.params.n_joints == 2 else "quanser_stage1",
        "friction_model": ident.params.friction_model,
        "note": "flexarm identify: output-error fit of stage-1 parameters; 95 % intervals "
        "from the cluster-robust sandwich covariance over 0.5-s time blocks of the runs",
        "train": list(ident.train),
        "parameters": {**ident.values, **_offsets_of(ident.params)},
        "units": {
            **{n: PARAMETERS[n][0] for n in ident.names},
            **{n: MEASURED[n][0] for n in _offsets_of(ident.params)},
        },
        "initial": dict(ident.initial),
        "ci95": {n: {"low": lo, "high": hi} for n, (lo, hi) in ident.ci95.items()},
        "sigma_log": dict(ident.sigma_log),
        "sigma_log_iid": dict(ident.sigma_log_iid),
        "correlation": {
            a: {b: float(ident.correlation[i][j]) for j, b in enumerate(ident.names)}
            for i, a in enumerate(ident.names)
        }
        if ident.correlation
        else {},
        "fit": {"cost": ident.cost, "nfev": ident.nfev, "wall_s": ident.wall_s,
                "converged": ident.converged, "stop": ident.message,
                **{f"{r}.{k}": v for r, f in ident.train_fit.items() for k, v in f.items()}},
    }  # fmt: skip
    return to_toml(doc)


# ---------------------------------------------------------------------- report
METRICS = ("rise_time", "overshoot", "max_abs_deflection", "steady_state_error", "resonance_hz")
FITS = ("nrmse_hub_angle", "nrmse_deflection")


def _fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.3e}"


def compare_models(run: Run, identified: RigParams, datasheet: RigParams | None = None) -> dict:
    datasheet = datasheet or (quanser_two_stage() if run.n_stages == 2 else quanser_stage1())
    return {
        "datasheet": compare(run, simulate_run(run, datasheet)),
        "identified": compare(run, simulate_run(run, identified)),
        "lumped": compare(run, simulate_lumped(run)),
    }


def report(ident: Identification, validate, out: Path | None = None, figures: bool = True) -> dict:
    """Compare datasheet, identified and the rig's lumped model on ``validate`` runs."""
    runs = _runs(validate)
    res = {}
    for r in runs:
        res[r.name] = compare_models(r, ident.params)
        if out is not None and figures:
            overlay_figure(
                r,
                [simulate_run(r, ident.params), simulate_lumped(r)],
                Path(out) / "figures" / f"{r.name}.png",
            )
    return res


def report_markdown(ident: Identification, comp: dict) -> str:
    L = ["# Identification of the Quanser 2DSFL (flexarm identify)", ""]
    L.append(f"Training runs: {', '.join(ident.train)}; {ident.wall_s:.0f} s; "
             f"{ident.message}.")  # fmt: skip
    if not ident.converged:
        L += ["", "**Warning: the fit did not converge** (see above): the values and intervals "
              "below are those of the last iterate."]  # fmt: skip
    L += [
        "",
        "| parameter | unit | datasheet / start | identified | 95 % interval |",
        "|---|---|---|---|---|",
    ]
    for n in ident.names:
        lo, hi = ident.ci95[n]
        L.append(f"| {n} | {PARAMETERS[n][0]} | {_fmt(ident.initial[n], 4)} | "
                 f"{_fmt(ident.values[n], 4)} | {_fmt(lo, 3)} – {_fmt(hi, 3)} |")  # fmt: skip
    L += ["", "## Left-out runs", "",
          "Absolute error of each predicted metric against the measured one, and the fit NRMSE "
          "(lower is better); **bold**: the best of the three models.", ""]  # fmt: skip
    wins = {k: [0, 0] for k in (*FITS, *METRICS)}
    for name, c in comp.items():
        L += [f"### {name}", "", "| quantity | measured | datasheet | identified | lumped (rig) |",
              "|---|---|---|---|---|"]  # fmt: skip
        for k in FITS:
            vals = [c[m]["fit"].get(k) for m in ("datasheet", "identified", "lumped")]
            L.append(_row(k, None, vals))
            _count(wins, k, vals)
        for k in METRICS:
            meas = c["identified"]["measured"][k]
            vals = [
                None if (meas is None or c[m]["predicted"][k] is None)
                else abs(c[m]["predicted"][k] - meas)
                for m in ("datasheet", "identified", "lumped")
            ]  # fmt: skip
            preds = [c[m]["predicted"][k] for m in ("datasheet", "identified", "lumped")]
            L.append(_row(f"{k} (pred; abs err)", meas, vals, preds))
            _count(wins, k, vals)
        L.append("")
    L += ["## Identified vs the rig's lumped model over the left-out runs", "",
          "| quantity | identified better | lumped better |", "|---|---|---|"]  # fmt: skip
    for k, (a, b) in wins.items():
        L.append(f"| {k} | {a} | {b} |")
    return "\n".join(L) + "\n"


def _row(k, meas, vals, preds=None):
    finite = [v for v in vals if v is not None]
    best = min(finite) if finite else None
    cells = []
    for i, v in enumerate(vals):
        s = _fmt(v) if preds is None else f"{_fmt(preds[i])}; {_fmt(v)}"
        cells.append(f"**{s}**" if v is not None and v == best else s)
    return f"| {k} | {_fmt(meas)} | " + " | ".join(cells) + " |"


def _count(wins, k, vals):
    ident, lump = vals[1], vals[2]
    if ident is None or lump is None:
        return
    if ident < lump:
        wins[k][0] += 1
    elif lump < ident:
        wins[k][1] += 1


def run_identify(data: Path | None, train, validate, out: Path, **kw) -> dict:
    """``flexarm identify``: fit, write ``identified.toml``, ``report.md``, ``report.json``."""
    train = list(train)
    validate = list(validate or [])
    if not train:
        raise ParameterError(
            "identify: --train is empty (give at least one run; with the shipped data and no "
            "--train, flexarm identify uses the default split)"
        )
    tr = [resolve(x, data) for x in train]
    va = [resolve(x, data) for x in validate]
    tr_runs = [load_run(p) for p in tr]
    va_runs = [load_run(p) for p in va]
    # the same data twice: the same path, or a copy under another name (compared by digest)
    tr_d = _check_distinct("--train", train, tr_runs)
    _check_distinct("--validate", validate, va_runs)
    where = {d: i for i, d in enumerate(tr_d)}
    overlap = [
        (validate[i], train[where[data_digest(r)]])
        for i, r in enumerate(va_runs)
        if data_digest(r) in where
    ]
    if overlap:
        raise ParameterError(
            "identify: the training and validation lists overlap: "
            + ", ".join(
                f"{v!r} (--validate) holds the same data as {t!r} (--train)" for v, t in overlap
            )
            + "; a model is not validated on its own training data"
        )
    if tr_runs[0].n_stages == 2:
        # stage 2 on two-stage runs: stage 1 keeps the shipped identified values
        kw.setdefault("base", load_params(SHIPPED / "identified.toml", 2))
        if tuple(kw.get("names", DEFAULT_PARAMETERS)) == DEFAULT_PARAMETERS:
            kw["names"] = STAGE2
    ident = identify(tr_runs, **kw)
    if not ident.converged:  # said on the command line too, not only in the report
        print(f"flexarm identify: warning: {ident.message}", file=sys.stderr, flush=True)
    out = Path(out)
    _io.write_text(out / "identified.toml", identified_toml(ident))
    comp = report(ident, va_runs, out) if va_runs else {}
    _io.write_text(out / "report.md", report_markdown(ident, comp))
    write_json(out / "report.json", {"train": list(ident.train), "values": ident.values,
                                     "ci95": ident.ci95, "converged": ident.converged,
                                     "stop": ident.message, "cost": ident.cost,
                                     "nfev": ident.nfev, "wall_s": ident.wall_s,
                                     "validation": comp})  # fmt: skip
    return {"ident": ident, "comparison": comp}
