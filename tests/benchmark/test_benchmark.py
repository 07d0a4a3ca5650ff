"""`flexarm benchmark`: tables complete, scores inside their intervals, the Wilson interval
against scipy, a user's controller in every table, named errors, a self-contained page.

The runs here are cut short (t_final = 0.6 s, 2 draws per cell): they check the machinery,
not the benchmark's numbers (docs/benchmark.md gives those)."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

import flexarm
from flexarm.benchmark import BUILTIN, TASKS, TESTS, run_benchmark, wilson_interval
from flexarm.benchmark.controllers import on_plant, select
from flexarm.benchmark.tasks import settling_time

# the shared benchmark run compiles the loops of every law family (scalar and lockstep) first:
# minutes on an empty numba cache (CI), beyond the suite's default safety net: about 24 min
# on a quiet 2-core machine, and more than 50 (the earlier limit, 3000 s) on one with two
# other compiling jobs beside the suite; a hang would still end inside CI's 90 minutes
pytestmark = pytest.mark.timeout(4800)

HERE = Path(__file__).resolve().parent
USER = f"mine={HERE / 'user_ctrl.py'}:make"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "b"
    res = run_benchmark(out, samples=2, controllers=[USER], t_final=0.6, progress=False)
    return out, res


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_every_controller_has_a_row_for_every_task_and_test(bench):
    out, _ = bench
    rows = _read(out / "scores.csv")
    want = {(c, t, s) for c in [*BUILTIN, "mine"] for t in TASKS for s in TESTS}
    got = [(r["controller"], r["task"], r["test"]) for r in rows]
    assert len(got) == len(set(got)) == len(want)
    assert set(got) == want
    assert list(rows[0]) == [
        "controller",
        "task",
        "test",
        "samples",
        "successes",
        "score",
        "ci_low",
        "ci_high",
        "median_degradation",
    ]
    nominal = _read(out / "nominal.csv")
    assert {(r["controller"], r["task"]) for r in nominal} == {
        (c, t) for c in [*BUILTIN, "mine"] for t in TASKS
    }
    slew = [r for r in nominal if r["task"] == "slew" and r["status"] == "ok"]
    assert slew and all(float(r["residual_vibration"]) >= 0 for r in slew)
    board = _read(out / "leaderboard.csv")
    assert {r["controller"] for r in board} == {*BUILTIN, "mine"}
    assert sorted(int(r["rank"]) for r in board)[0] == 1
    scores = [float(r["overall_score"]) for r in board]
    assert scores == sorted(scores, reverse=True)
    for f in ("report.md", "index.html", "draws.csv", "settings.json"):
        assert (out / f).is_file()
    assert "mine" in (out / "report.md").read_text()
    assert len(list((out / "figures").glob("*.png"))) == 2 * len(TASKS)


def test_scores_inside_their_intervals_and_counts_consistent(bench):
    out, _ = bench
    for r in _read(out / "scores.csv"):
        n, k = int(r["samples"]), int(r["successes"])
        s, lo, hi = float(r["score"]), float(r["ci_low"]), float(r["ci_high"])
        assert 0 <= k <= n and s == k / n
        assert 0.0 <= lo <= s <= hi <= 1.0
        assert n == (1 if r["test"] == "nominal" else 2)
    # the draws table holds exactly the runs the scores count
    draws = _read(out / "draws.csv")
    assert len(draws) == sum(int(r["samples"]) for r in _read(out / "scores.csv"))
    by = {}
    for d in draws:
        by.setdefault((d["controller"], d["task"], d["test"]), []).append(d["success"] == "true")
    for r in _read(out / "scores.csv"):
        assert sum(by[r["controller"], r["task"], r["test"]]) == int(r["successes"])


def test_no_nan_written(bench):
    out, _ = bench
    for f in ("scores.csv", "nominal.csv", "leaderboard.csv", "draws.csv", "settings.json"):
        assert not re.search(r"\bnan\b", (out / f).read_text(), re.IGNORECASE), f


def test_html_is_self_contained(bench):
    out, _ = bench
    page = (out / "index.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.IGNORECASE)
    assert "http://" not in page and "https://" not in page
    assert page.count("data:image/png;base64,") == 2 * len(TASKS)
    assert "mine" in page


@pytest.mark.parametrize("n", [1, 2, 5, 32])
def test_wilson_interval_against_scipy(n):
    for k in range(n + 1):
        ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        lo, hi = wilson_interval(k, n)
        assert lo == pytest.approx(ci.low, abs=1e-12)
        assert hi == pytest.approx(ci.high, abs=1e-12)


def test_settling_time():
    t = np.arange(6) * 0.1
    assert settling_time(t, np.array([1, 1, 0, 1, 0, 0.0]), 0.5) == pytest.approx(0.4)
    assert settling_time(t, np.zeros(6), 0.5) == 0.0
    assert math.isinf(settling_time(t, np.array([0, 0, 0, 0, 0, 1.0]), 0.5))


def test_on_plant_embeds_the_design_gains():
    """A 2-mode design on a 3-mode plant: the design's gains on their modes, zeros on the
    third; the loop stays on the compiled path."""
    design = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))
    plant = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=3, damping_ratio=0.02))
    for name in ("lqr", "composite", "singular_perturbation", "pd"):
        c2 = BUILTIN[name].factory(design, 1e-3)
        c3 = on_plant(c2, design, plant)
        loop = flexarm.ClosedLoop(plant, c3, TASKS["tracking"].reference(2), dt=1e-3)
        assert loop.compiled  # accepted by the plant's size checks, on the compiled path
        # (no claim that it stays stable: on this plant even the pd designed on 3 modes
        # diverges at Ts = 1 ms, docs/benchmark.md)
    lqr2 = BUILTIN["lqr"].factory(design, 1e-3)
    K3 = on_plant(lqr2, design, plant).data.K
    # plant state [θ1 θ2 | l1 m1 m2 m3 | l2 m1 m2 m3] then rates: mode 3 columns zero
    assert np.all(K3[:, [4, 7, 12, 15]] == 0)
    np.testing.assert_array_equal(K3[:, [0, 1, 2, 3, 5, 6]], lqr2.data.K[:, :6])
    sp3 = on_plant(BUILTIN["singular_perturbation"].factory(design, 1e-3), design, plant)
    assert np.all(sp3.K_delta[:, [2, 5]] == 0)


# --------------------------------------------------------------------- named errors
def test_user_controller_errors(tmp_path):
    with pytest.raises(ValueError, match=r"controller file .*nope.py' does not exist"):
        select(None, ["x=nope.py:make"])
    with pytest.raises(ValueError, match="has no function 'absent'"):
        select(None, [f"x={HERE / 'user_ctrl.py'}:absent"])
    with pytest.raises(ValueError, match="has no function 'NOT_CALLABLE'"):
        select(None, [f"x={HERE / 'user_ctrl.py'}:NOT_CALLABLE"])
    with pytest.raises(ValueError, match=r"must be NAME=FILE\.py:FUNCTION"):
        select(None, ["user_ctrl.py:make"])
    with pytest.raises(ValueError, match="no ':FUNCTION'"):
        select(None, [f"x={HERE / 'user_ctrl.py'}"])
    with pytest.raises(ValueError, match="built-in controller's"):
        select(None, [f"pd={HERE / 'user_ctrl.py'}:make"])
    e = select(["x"], [f"x={HERE / 'user_ctrl.py'}:not_a_controller"])["x"]
    arm = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2))
    with pytest.raises(TypeError, match="returned int 42, not a flexarm controller"):
        e.factory(arm, 1e-3)
    with pytest.raises(TypeError, match="not a flexarm controller"):
        run_benchmark(
            None,
            samples=1,
            controllers=[f"x={HERE / 'user_ctrl.py'}:not_a_controller"],
            only=["x"],
            progress=False,
        )
    bad = tmp_path / "bad.py"
    bad.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(ValueError, match=r"cannot import controller file .*RuntimeError: boom"):
        select(None, [f"x={bad}:make"])


def test_unknown_names():
    with pytest.raises(ValueError, match="--only: unknown controller 'lqrr'; valid: pd, pd_zv"):
        select(["lqrr"])
    with pytest.raises(ValueError, match="tests: unknown name 'nosie'"):
        run_benchmark(None, tests=["nosie"], progress=False)
    with pytest.raises(ValueError, match="tasks: unknown name 'slw'; did you mean 'slew'"):
        run_benchmark(None, tasks=["slw"], progress=False)
    with pytest.raises(ValueError, match=r"samples must be an integer in \[1, 100000\], got 0"):
        run_benchmark(None, samples=0, progress=False)


def test_cli_usage_errors(tmp_path, capsys):
    from flexarm.cli import main

    assert main(["benchmark", "--out", str(tmp_path / "o"), "--only", "nobody"]) == 2
    assert "unknown controller 'nobody'" in capsys.readouterr().err
    rc = main(["benchmark", "--out", str(tmp_path / "o"), "--controller", "x=missing.py:f"])
    assert rc == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "a").write_text("x")
    assert main(["benchmark", "--out", str(tmp_path / "full"), "--only", "pd"]) == 2
    assert not (tmp_path / "o").exists()


def test_perturbation_pulses_land_inside_each_task_window():
    """The perturbation draw's two pulses start inside the window they are scored on, at the
    documented fractions of it, and reach the plant as f_d on exactly the samples they cover
    (start <= t_k < start + duration), not as the actuator's tau."""
    from flexarm.benchmark.robustness import (
        PULSE_AMPLITUDE,
        PULSE_AT,
        PULSE_DURATION,
        rng_for,
    )
    from flexarm.model import FlexibleArm, paper_arm

    design = FlexibleArm(paper_arm(n_modes=2, damping_ratio=0.02))
    d = TESTS["perturbation"].draw(design.params, rng_for(0, "perturbation", 0), 0)
    assert d.params is None and d.effects is None and len(d.pulses) == 2
    for (f, dur, amp), (lo, hi) in zip(d.pulses, PULSE_AT, strict=True):
        assert lo <= f <= hi
        assert PULSE_DURATION[0] <= dur <= PULSE_DURATION[1]
        assert all(PULSE_AMPLITUDE[0] <= abs(a) <= PULSE_AMPLITUDE[1] for a in amp)
    window = (0.3, 0.6)
    fx = d.effects_for(window)
    pulses = fx.disturbance.pulses
    for (start, dur, amp), (f, dur0, amp0) in zip(pulses, d.pulses, strict=True):
        assert start == pytest.approx(0.3 + 0.3 * f, abs=1e-15)
        assert (dur, tuple(amp)) == (dur0, amp0)
    ctrl = BUILTIN["pd"].factory(design, 1e-3)
    ref = TASKS["disturbance"].reference(design.n)
    res = flexarm.ClosedLoop(design, ctrl, ref, effects=fx, dt=1e-3).run(0.6)
    assert res.status == "ok"
    k = np.arange(res.time.size)
    want = np.zeros((k.size, design.n))
    for start, dur, amp in pulses:
        on = (k * 1e-3 >= start) & (k * 1e-3 < start + dur)
        want[on] += np.asarray(amp)
    np.testing.assert_array_equal(res.f_d, want)
    np.testing.assert_array_equal(res.tau, res.u)  # pulses are not the actuator's output
    free = flexarm.ClosedLoop(design, ctrl, ref, dt=1e-3).run(0.6)
    first = round(pulses[0][0] / 1e-3)
    np.testing.assert_array_equal(res.q[: first + 1], free.q[: first + 1])
    assert np.abs(res.q[-1] - free.q[-1]).max() > 1e-4


def test_friction_draw_and_what_it_does_to_a_joint_pd():
    """The friction draw: Karnopp levels per joint inside the documented ranges, stiction
    at least the Coulomb level, the same plant for the same (seed, draw).  And its physics
    on the joint PD, which has no integral action: after the slew the hubs come to rest
    off the target, each held by the friction (|k_p e| <= F_s: the hub sticks where its rate
    enters the stick band, anywhere in that dead band), an error that the frictionless
    plant does not have."""
    from flexarm.benchmark.robustness import FRICTION_COULOMB, STICTION_FACTOR, rng_for
    from flexarm.model import FlexibleArm, paper_arm
    from flexarm.sim.effects import Friction, PlantEffects

    design = FlexibleArm(paper_arm(n_modes=2, damping_ratio=0.02))
    draws = [TESTS["friction"].draw(design.params, rng_for(0, "friction", j), 0) for j in range(8)]
    again = TESTS["friction"].draw(design.params, rng_for(0, "friction", 3), 0)
    assert again.effects == draws[3].effects and again.label == draws[3].label
    for d in draws:
        f = d.effects.friction
        assert d.params is None and len(f.coulomb) == len(f.stiction) == design.n
        for fc, fs in zip(f.coulomb, f.stiction, strict=True):
            assert FRICTION_COULOMB[0] <= fc <= FRICTION_COULOMB[1]
            assert fc * STICTION_FACTOR[0] <= fs <= fc * STICTION_FACTOR[1] * (1 + 1e-12)
    ctrl = BUILTIN["pd"].factory(design, 1e-3)
    kp = np.diag(ctrl.kp)
    task = TASKS["slew"]
    ref = task.reference(design.n)
    fs = np.array([0.4, 0.3])
    fx = PlantEffects(friction=Friction(coulomb=(0.3, 0.2), stiction=tuple(fs)))
    res = flexarm.ClosedLoop(design, ctrl, ref, effects=fx, dt=1e-3).run(4.0)
    assert res.status == "ok"
    n = design.n
    e = res.y_ref[-1] - res.q[-1, :n]
    assert np.all(np.abs(res.qdot[-1, :n]) < 1e-6)  # at rest
    last = res.time >= 3.5  # stuck: the hub angle does not move over the last 0.5 s
    assert np.all(np.ptp(res.q[last, :n], axis=0) < 1e-7)
    assert np.all(np.abs(kp * e) <= fs * 1.05)  # held by the stiction
    assert np.all(np.abs(e) > 1e-5)  # off the target: a PD's friction dead band
