"""Run metrics and the report's verdicts, on hand-made results (docs/model.md §8, §10 metrics)."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm.experiments.metrics import compare, run_metrics
from flexarm.experiments.report import estimate_correlation, scenario_section, verdict
from flexarm.sim import SimulationResult

TS = 0.01


def make_result(e, u=None, delta=None, status="ok", t_fail=None, diagnostics=None, tip=None):
    """y_ref = sin t, y = y_ref + e; q = [θ, δ] with θ = y (alpha = 0)."""
    e = np.asarray(e, dtype=float)
    K, n = e.shape
    t = np.arange(K) * TS
    y_ref = np.column_stack([np.sin(t + i) for i in range(n)])
    y = y_ref + e
    delta = np.zeros((K, 0)) if delta is None else np.asarray(delta, float)
    q = np.hstack([y, delta])
    u = np.zeros((K, n)) if u is None else np.asarray(u, float)
    meta = {} if tip is None else {"tip_shape_values": tip}
    return SimulationResult(
        time=t,
        q=q,
        qdot=np.zeros_like(q),
        y=y,
        y_ref=y_ref,
        ydot_ref=np.zeros((K, n)),
        u=u,
        u_ex=u,
        u_in=np.zeros((K, n)),
        f_d=np.zeros((K, n)),
        diagnostics=diagnostics or {},
        status=status,
        t_fail=t_fail,
        message="ok" if status == "ok" else "diverged",
        metadata=meta,
    )


def test_run_metrics_by_hand(rng):
    K = 401  # 0 .. 4 s
    e = rng.normal(size=(K, 2))
    u = rng.normal(size=(K, 2)) * 3
    delta = rng.normal(size=(K, 4)) * 0.01
    res = make_result(e, u=u, delta=delta)
    m = run_metrics(res)
    np.testing.assert_allclose(m["rms_e"], np.sqrt(np.mean(e**2, axis=0)), rtol=1e-13)
    np.testing.assert_allclose(m["max_e"], np.abs(e).max(axis=0), rtol=1e-13)
    late = np.arange(K) * TS >= 2.0
    assert late.sum() == 201  # t = 2.00 s included
    np.testing.assert_allclose(m["rms_e_late"], np.sqrt(np.mean(e[late] ** 2, axis=0)), rtol=1e-13)
    np.testing.assert_allclose(m["max_e_late"], np.abs(e[late]).max(axis=0), rtol=1e-13)
    np.testing.assert_allclose(m["max_u"], np.abs(u).max(axis=0), rtol=1e-15)
    assert m["max_delta"] == pytest.approx(np.abs(delta).max(), rel=1e-15)
    assert m["status"] == "ok" and m["t_fail"] is None and m["t_end"] == pytest.approx(4.0)
    assert m["settle"] == 2.0


def test_tip_deflection_metric(rng):
    K = 50
    delta = rng.normal(size=(K, 4)) * 0.01
    tip = [[0.3, 0.4], [1.5, -0.7]]
    m = run_metrics(make_result(np.zeros((K, 2)), delta=delta, tip=tip))
    w1 = delta[:, :2] @ tip[0]
    w2 = delta[:, 2:] @ tip[1]
    np.testing.assert_allclose(
        m["max_tip_deflection"], [np.abs(w1).max(), np.abs(w2).max()], rtol=1e-14
    )
    assert run_metrics(make_result(np.zeros((K, 2))))["max_tip_deflection"] is None


def test_metrics_of_a_short_or_diverged_run():
    res = make_result(np.full((31, 2), 0.1), status="diverged", t_fail=0.305)
    m = run_metrics(res)
    assert m["status"] == "diverged" and m["t_fail"] == 0.305
    assert m["rms_e_late"] is None and m["max_e_late"] is None
    np.testing.assert_allclose(m["rms_e"], [0.1, 0.1], rtol=1e-14)
    m = run_metrics(res, settle=0.1)
    assert m["rms_e_late"] is not None


def test_compare():
    a = run_metrics(make_result(np.full((301, 2), [0.1, 0.4])))
    b = run_metrics(make_result(np.full((301, 2), [0.2, 0.2])))
    np.testing.assert_allclose(compare(a, b)["ratio"], [0.5, 2.0], rtol=1e-12)
    np.testing.assert_allclose(compare(a, b, late=False)["ratio"], [0.5, 2.0], rtol=1e-12)
    c = run_metrics(make_result(np.full((31, 2), 0.1), status="diverged", t_fail=0.3))
    assert compare(a, c) == {"ratio": None}


def _pair(case, ea, eb, sa="ok", sb="ok", K=301):
    names = ("composite", "error") if case == 1 else ("observer", "no_observer")
    ra = make_result(np.full((K, 2), ea), status=sa, t_fail=None if sa == "ok" else 0.2)
    rb = make_result(np.full((K, 2), eb), status=sb, t_fail=None if sb == "ok" else 0.15)
    results = {names[0]: ra, names[1]: rb}
    return {k: run_metrics(r) for k, r in results.items()}, results


@pytest.mark.parametrize(
    "case, ea, eb, sa, sb, want",
    [
        (1, 0.1, 0.2, "ok", "ok", "holds"),
        (2, 0.1, 0.3, "ok", "ok", "holds (error at least halved)"),
        (2, 0.1, 0.15, "ok", "ok", "holds"),
        (1, [0.1, 0.3], 0.2, "ok", "ok", "holds for some outputs only"),
        (1, 0.3, 0.2, "ok", "ok", "does not hold"),
        (1, 0.3, 0.2, "diverged", "ok", "does not hold"),
        (2, 0.3, 0.2, "ok", "diverged", "holds (trivially)"),
        (2, 0.3, 0.2, "diverged", "diverged", "cannot be judged"),
    ],
)
def test_verdicts(case, ea, eb, sa, sb, want):
    metrics, results = _pair(case, ea, eb, sa, sb)
    v, why = verdict(case, metrics, results)
    assert v == want
    assert why


def test_verdict_text_names_the_window_it_used():
    metrics, results = _pair(1, 0.1, 0.2, K=21)  # 0.2 s: no samples after 2 s
    assert metrics["composite"]["rms_e_late"] is None
    _, why = verdict(1, metrics, results)
    assert "after 2 s" not in why


def test_estimate_correlation():
    K = 400  # 4 s: past any settle window
    t = np.arange(K) * TS
    true = np.column_stack([np.sin(t), np.cos(3 * t)])
    est = np.column_stack([2 * np.sin(t) + 1, -np.cos(3 * t)])
    res = make_result(
        np.zeros((K, 2)), diagnostics={"observer_estimate": est, "true_unknown": true}
    )
    np.testing.assert_allclose(estimate_correlation(res), [1.0, -1.0], atol=1e-12)
    assert estimate_correlation(make_result(np.zeros((K, 2)))) is None


def test_scenario_section():
    _, results = _pair(2, 0.1, 0.3)
    cfg = {
        "name": "demo",
        "title": "Demo",
        "case": 2,
        "literal": False,
        "departures": ["Ts = 1 ms"],
        "description": "a demo",
    }
    text, summary = scenario_section(cfg, results, "analysis text", ["fig8_link1"])
    assert text.startswith("## demo: Demo")
    assert (
        "- Ts = 1 ms" in text
        and "analysis text" in text
        and "(demo/figures/fig8_link1.png)" in text
    )
    assert "| With observer | ok |" in text and "| Without observer | ok |" in text
    assert summary["verdict"] == "holds (error at least halved)"
    assert set(summary["metrics"]) == {"observer", "no_observer"}
