"""Composite-learning weight convergence in a realisable case (eqs. 22–28; docs/verification.md L5.22).

Synthetic plant, 1 output: ẏ = x2, ẋ2 = ω*ᵀϑ(y, x2) + B u, with B = 1/J from a rigid
1-link arm (so the controller's B is exact) and ω* drawn once from a seeded generator.
Plant and reference are advanced by forward Euler at Ts, like the law's own serial-parallel
model, so the whole loop is one exact discrete system:

- z_N obeys z_N,k+1 = (1 − Ts β) z_N,k + Ts ω̃_kᵀ ϑ_k exactly;
- the reference samples satisfy y_r,k+1 = y_r,k + Ts ẏ_r,k, ẏ_r,k+1 = ẏ_r,k + Ts ÿ_r,k, so with
  ω̂ = ω* the backstepping errors obey an exact stable linear recursion with no forcing:
  ω̂ = ω* is an equilibrium of both laws (ξ = 0, no bias).

ÿ_r is a two-tone signal (0.37 and 1.13 Hz) pulled towards a multisine, which excites
the 4-centre network {−1, 1}² persistently.  Measured (T = 20 s, γ = 20, β = 10, γ_z = 10,
k1 = k2 = 2): see the recorded figures; composite learning converges to round-off while
error learning (γ_z = 0) is still at tens of percent.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm.control import NNParams, RBFNetwork, composite_learning, error_learning, grid_centers
from flexarm.control.rbf import rbf_eval
from flexarm.model import ArmParams, LinkParams

Ts = 0.01


@pytest.fixture(scope="module")
def arm():
    link = LinkParams(
        length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=0.013, n_modes=0
    )
    return flexarm.FlexibleArm(ArmParams((link,), payload_mass=0.23, payload_inertia=0.002))


def desired(t):
    w1, w2 = 2 * np.pi * 0.37, 2 * np.pi * 1.13
    return (
        0.7 * np.sin(w1 * t) + 0.5 * np.sin(w2 * t + 0.4),
        0.7 * w1 * np.cos(w1 * t) + 0.5 * w2 * np.cos(w2 * t + 0.4),
        -0.7 * w1**2 * np.sin(w1 * t) - 0.5 * w2**2 * np.sin(w2 * t + 0.4),
    )


def run(arm, gamma_z, T, gamma=20.0, levels=(-1.0, 1.0), seed=20240613, adaptation="euler"):
    net = RBFNetwork(n=1, centers=grid_centers(2, levels), width=1.0)
    P = net.size
    wstar = np.random.default_rng(seed).uniform(-3.0, 3.0, P)
    nn = NNParams(beta=10.0, gamma=gamma, gamma_z=gamma_z, xi=0.0, network=net)
    kw = dict(nn=nn, sample_period=Ts, alpha=[0.0], k1=2.0, k2=2.0, adaptation=adaptation)
    ctrl = composite_learning(arm, **kw) if gamma_z > 0 else error_learning(arm, **kw)
    J = float(arm.mass_matrix(np.zeros(1))[0, 0])
    yr, ydr, _ = desired(0.0)
    y, x2 = yr, ydr
    s = ctrl.init_state(0.0, np.array([y]), np.array([x2]), None)
    scale = np.array(net.scale)
    werr, zn, track, gram = [], [], [], np.zeros((P, P))
    K = round(T / Ts)
    for k in range(K + 1):
        t = k * Ts
        d = desired(t)
        yddr = d[2] - 4.0 * (yr - d[0]) - 4.0 * (ydr - d[1])
        W = s[1 : 1 + P]
        werr.append(np.linalg.norm(W - wstar))
        zn.append(x2 - s[0])
        u, s_new, diag = ctrl.update(
            t, s, np.array([y]), np.array([x2]), (np.array([yr]), np.array([ydr]), np.array([yddr]))
        )
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(s_new))
        th = rbf_eval(np.array([y, x2]), scale, net.centers, 1.0)
        gram += np.outer(th, th)
        np.testing.assert_allclose(diag["B"], [[1.0 / J]], rtol=1e-14)
        y, x2 = y + Ts * x2, x2 + Ts * (wstar @ th + u[0] / J)
        yr, ydr = yr + Ts * ydr, ydr + Ts * yddr
        track.append(y - yr)
        s = s_new
    werr = np.array(werr)
    return {
        "ratio": werr[-1] / werr[0],
        "ratio_half": werr[len(werr) // 2] / werr[0],
        "werr": werr,
        "zn": np.array(zn),
        "track": np.array(track),
        "lambda_min": float(np.linalg.eigvalsh(gram / (K + 1)).min()),
    }


@pytest.fixture(scope="module")
def runs(arm):
    return {"composite": run(arm, 10.0, 20.0), "error": run(arm, 0.0, 20.0)}


def test_regressor_is_persistently_excited(runs):
    assert runs["composite"]["lambda_min"] > 0.02


def test_composite_weights_converge(runs, figures):
    c = runs["composite"]
    figures.record("RBF weight-error ratio, composite (T=20 s)", c["ratio"])
    figures.record("RBF weight-error ratio, composite (T=10 s)", c["ratio_half"])
    assert c["ratio"] <= 1e-3  # docs/verification.md L5.22 target; measured ~1e-9
    assert c["ratio"] < c["ratio_half"] < 1.0
    # the prediction error and the tracking error go to 0 with the weights
    assert np.abs(c["zn"][-200:]).max() <= 1e-6 * np.abs(c["zn"]).max()
    assert np.abs(c["track"][-200:]).max() <= 1e-6


def test_error_learning_converges_more_slowly(runs, figures):
    """Observed: error learning also reduces ‖ω̃‖, but far less; composite is faster here."""
    c, e = runs["composite"], runs["error"]
    figures.record("RBF weight-error ratio, error learning (T=20 s)", e["ratio"])
    assert e["ratio"] < 0.5
    assert c["ratio"] < 1e-3 * e["ratio"]


def test_exact_rule_is_biased_on_an_euler_plant(arm, figures):
    """adaptation='exact' advances x̂2 with the effective step (1 − e^{−βTs})/β ≈ 0.95 Ts, not
    Ts, so on this forward-Euler plant z_N carries a persistent, regressor-correlated error
    and ω̂ settles at a biased value (measured ratio ≈ 0.42 at 20 s): it still decreases."""
    r = run(arm, 10.0, 20.0, adaptation="exact")
    figures.record(
        "RBF weight-error ratio, composite, exact rule on Euler plant (T=20 s)", r["ratio"]
    )
    assert r["ratio"] < 0.6
    assert np.all(np.isfinite(r["werr"]))


def test_no_excitation_weights_stay_bounded(arm):
    """Constant regressor (everything at rest at the origin): weights stay put, no drift."""
    net = RBFNetwork(n=1, centers=grid_centers(2, (-1.0, 1.0)))
    ctrl = composite_learning(
        arm, nn=NNParams(xi=0.0, network=net), sample_period=Ts, alpha=[0.0], k1=2.0, k2=2.0
    )
    z = np.zeros(1)
    s = ctrl.init_state(0.0, z, z, None)
    ref = (z, z, z)
    for k in range(500):
        _, s, _ = ctrl.update(k * Ts, s, z, z, ref)
    assert not np.any(s)


def test_paper_gains_three_level_grid(arm, figures):
    """The paper's γ = 0.5 on a 3-level grid ({−1, 0, 1}², 9 centres, as the paper's 3⁴ for
    one link): poorly excited (λ_min ≈ 5e-4), so both laws learn slowly in 60 s; recorded,
    with the only assertion that both decrease and composite is not slower here."""
    c = run(arm, 10.0, 60.0, gamma=0.5, levels=(-1.0, 0.0, 1.0))
    e = run(arm, 0.0, 60.0, gamma=0.5, levels=(-1.0, 0.0, 1.0))
    figures.record(
        "RBF weight-error ratio, paper gamma=0.5, 9 centres, composite (T=60 s)", c["ratio"]
    )
    figures.record("RBF weight-error ratio, paper gamma=0.5, 9 centres, error (T=60 s)", e["ratio"])
    figures.record("RBF regressor lambda_min, 9 centres", c["lambda_min"])
    assert c["ratio"] < 1.0 and e["ratio"] < 1.0
    assert c["ratio"] <= e["ratio"]
