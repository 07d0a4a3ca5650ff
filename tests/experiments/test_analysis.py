"""Linearised sampled-data analysis (docs/reproduction.md, Findings: why the literal loops diverge, in numbers)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import flexarm
from flexarm.control import no_observer
from flexarm.experiments.analysis import analyze_controller, analyze_setup, format_analysis
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario
from flexarm.model import ArmParams, LinkParams

GRID = np.linspace(-np.pi, np.pi, 3)


@pytest.fixture(scope="module")
def analyses():
    out = {}
    for name in ("paper-case2", "feasible-case2"):
        setup = build(load_scenario(name))
        out[name] = (setup, analyze_setup(setup, GRID))
    return out


def test_paper_case2_sampled_loop_is_unstable(analyses, figures):
    _setup, res = analyses["paper-case2"]
    for run, la in res["loops"].items():
        np.testing.assert_array_equal(la.theta2, GRID)
        figures.record(f"spectral radius paper-case2/{run} (3-point theta2 grid)", la.worst["rho"])
        assert np.all(la.rho > 1.0), run
        # also with A known exactly: docs/reproduction.md, Findings
        assert np.all(la.rho_ideal > 1.0), run
        # and in continuous time the printed design is unstable too
        assert la.worst["max_re_ct"] > 0


def test_feasible_case2_sampled_loop_is_stable(analyses, figures):
    _setup, res = analyses["feasible-case2"]
    for run, la in res["loops"].items():
        figures.record(
            f"spectral radius feasible-case2/{run} (3-point theta2 grid)", la.worst["rho"]
        )
        assert np.all(la.rho < 1.0), run
        assert la.worst["max_re_ct"] < 0


def test_format_analysis(analyses):
    setup, res = analyses["paper-case2"]
    text = format_analysis(res, setup.cfg)
    assert text.startswith("# analysis of paper-case2")
    assert "rho design" in text and "UNSTABLE" in text
    setup, res = analyses["feasible-case2"]
    assert "locally stable" in format_analysis(res, setup.cfg)


def test_zero_dynamics_reported(analyses):
    _, res = analyses["paper-case2"]
    assert len(res["zero_dynamics"]) == 2


def test_sampled_jacobian_of_a_linear_loop_is_exact():
    """Rigid 1-link arm, backstepping without compensation: u = −J(1 + k1k2) e1 − J(k1 + k2) θ̇,
    so the sampled loop is exactly Φ − ΓK (ZOH via expm) and the continuous one has
    s² + (k1 + k2) s + (1 + k1 k2).  The analysis must find their spectral radius and
    largest real part (central differences: ~1e-8)."""
    link = LinkParams(
        length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=0.013, n_modes=0
    )
    arm = flexarm.FlexibleArm(ArmParams((link,), payload_mass=0.23, payload_inertia=0.002))
    J = float(arm.mass_matrix(np.zeros(1))[0, 0])
    k1, k2, Ts = 3.0, 5.0, 0.05
    ctrl = no_observer(arm, sample_period=Ts, alpha=[0.0], k1=k1, k2=k2)
    la = analyze_controller(arm, ctrl, nsub=5, theta2_grid=[0.0])
    Maug = np.zeros((3, 3))
    Maug[0, 1] = 1.0
    Maug[1, 2] = 1.0 / J
    E = scipy.linalg.expm(Maug * Ts)
    Phi, Gam = E[:2, :2], E[:2, 2:]
    K = J * np.array([[1 + k1 * k2, k1 + k2]])
    rho = float(np.abs(np.linalg.eigvals(Phi - Gam @ K)).max())
    re = float(np.linalg.eigvals(np.array([[0.0, 1.0], [-(1 + k1 * k2), -(k1 + k2)]])).real.max())
    assert la.rho[0] == pytest.approx(rho, abs=1e-7)
    assert la.max_re_ct[0] == pytest.approx(re, abs=1e-6)
    # no unknown A on a rigid arm at rest and no u_in: the ideal law is the same loop
    assert la.rho_ideal[0] == pytest.approx(rho, abs=1e-7)
    assert la.rho_ideal_no_uin[0] == pytest.approx(rho, abs=1e-7)
