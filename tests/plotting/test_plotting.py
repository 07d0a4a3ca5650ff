"""Plotting layer: the paper's figures, saving, and the arm animation (synthetic results)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import flexarm
from flexarm.plotting import animate_arm, case_figures, format_time, save_figures, style_context
from flexarm.sim.result import SimulationResult

TS = 0.01
CASE_KEYS = {1: ("composite", "error"), 2: ("observer", "no_observer")}
CASE_NAMES = {
    1: ["fig4_link1", "fig5_link2", "fig6_inputs", "fig7_nn_weights"],
    2: ["fig8_link1", "fig9_link2", "fig10_inputs", "fig11_disturbance"],
}
CASE_LABELS = {
    1: ("Composite Learning", "Error Learning"),
    2: ("With observer", "Without observer"),
}


def make_result(
    K: int = 80,
    n: int = 2,
    N: int = 6,
    *,
    diverged: bool = False,
    amp: float = 0.05,
    deflection: float = 0.0,
) -> SimulationResult:
    """A tiny synthetic result: reference −cos(2πt), a decaying error, small deflections."""
    t = np.arange(K) * TS
    yr = -np.cos(2 * np.pi * t)[:, None] * np.ones(n)
    e = amp * np.exp(-t)[:, None] * np.sin(5 * t)[:, None] * np.arange(1, n + 1)
    if diverged:
        e = e + 1e-3 * np.exp(12 * t)[:, None]  # blows up towards the end
    y = yr + e
    q = np.zeros((K, N))
    q[:, :n] = y
    q[:, n:] = deflection * np.sin(7 * t)[:, None] * np.ones(N - n)
    u = np.sin(2 * np.pi * t)[:, None] * np.arange(1, n + 1)
    z = np.zeros((K, n))
    diags = {
        "omega_norm": np.sqrt(t)[:, None] * np.arange(1, n + 1),
        "nn_estimate": z.copy(),
        "observer_estimate": (0.5 + 0.5 * np.sin(t - 0.1))[:, None] * np.ones(n),
        "true_unknown": (0.5 + 0.5 * np.sin(t))[:, None] * np.ones(n),
    }
    return SimulationResult(
        time=t,
        q=q,
        qdot=np.zeros((K, N)),
        y=y,
        y_ref=yr,
        ydot_ref=z.copy(),
        u=u,
        u_ex=u.copy(),
        u_in=z.copy(),
        f_d=z.copy(),
        diagnostics=diags,
        status="diverged" if diverged else "ok",
        t_fail=float(t[-1]) if diverged else None,
        message="diverged" if diverged else "ok",
    )


@pytest.fixture(scope="module")
def pair():
    """An ok run and a shorter diverged one."""
    return make_result(80), make_result(50, diverged=True)


def _results(case, pair):
    a, b = CASE_KEYS[case]
    return {a: pair[0], b: pair[1]}


def _legend_texts(fig: Figure) -> list[str]:
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    for ax in fig.axes:
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    return texts


@pytest.mark.parametrize("case", [1, 2])
def test_case_figures_names_axes_labels(case, pair):
    figs = case_figures(_results(case, pair), case, title="synthetic")
    assert list(figs) == CASE_NAMES[case]
    for name, fig in figs.items():
        assert isinstance(fig, Figure)
        assert len(fig.axes) == 2, name  # tracking: output + error; others: one axis per link
        assert fig.axes[-1].get_xlabel() == "Time (s)"
        assert fig.get_suptitle().startswith("synthetic — ")
    first, second = CASE_NAMES[case][:2]
    for name in (first, second):
        ax_y, ax_e = figs[name].axes
        assert "(rad)" in ax_y.get_ylabel() and "(rad)" in ax_e.get_ylabel()
        # the reference and both methods on the top axis, both errors on the bottom one
        assert len(ax_y.get_lines()) >= 3 and len(ax_e.get_lines()) >= 2
    for ax in figs[CASE_NAMES[case][2]].axes:
        assert "(N·m)" in ax.get_ylabel()
    legend = " | ".join(_legend_texts(figs[first]))
    good, bad = CASE_LABELS[case]
    assert good in legend and bad in legend
    assert f"{bad} (diverged at t = {format_time(pair[1].t_fail)} s)" in legend
    assert "Reference" in legend
    # the diverged run's curve ends at t_fail; the x range covers the longer run
    ax_y = figs[first].axes[0]
    div_line = next(ln for ln in ax_y.get_lines() if ln.get_label().startswith(bad))
    assert np.max(div_line.get_xdata()) == pytest.approx(pair[1].t_fail)
    assert pair[0].time[-1] <= ax_y.get_xlim()[1] <= 1.02 * pair[0].time[-1]
    # ... and a vertical dashed line marks it on both axes
    for ax in figs[first].axes:
        vlines = [
            ln
            for ln in ax.get_lines()
            if ln.get_linestyle() == "--" and np.allclose(ln.get_xdata(), pair[1].t_fail)
        ]
        assert vlines, "no divergence marker"


def test_case2_disturbance_plots_estimate_against_truth(pair):
    figs = case_figures(_results(2, pair), 2)
    ax = figs["fig11_disturbance"].axes[0]
    ys = [np.asarray(ln.get_ydata()) for ln in ax.get_lines()]
    obs = pair[0].diagnostics
    for key in ("observer_estimate", "true_unknown"):
        want = obs[key][:, 0]
        assert any(y.shape == want.shape and np.allclose(y, want) for y in ys), key
    assert "rad/s" in ax.get_ylabel()
    assert figs["fig11_disturbance"].get_suptitle() == "Disturbance estimation"


def test_case1_nn_weights_both_methods(pair):
    fig = case_figures(_results(1, pair), 1)["fig7_nn_weights"]
    for i, ax in enumerate(fig.axes):
        ys = [np.asarray(ln.get_ydata()) for ln in ax.get_lines()]
        for res in pair:
            want = res.diagnostics["omega_norm"][:, i]
            assert any(y.shape == want.shape and np.allclose(y, want) for y in ys)
        assert "omega" in ax.get_ylabel()


def test_three_links_extra_tracking_figures():
    res = {"composite": make_result(40, n=3, N=9), "error": make_result(30, n=3, N=9)}
    figs = case_figures(res, 1)
    assert list(figs) == [
        "fig4_link1",
        "fig5_link2",
        "tracking_link3",
        "fig6_inputs",
        "fig7_nn_weights",
    ]
    assert len(figs["fig6_inputs"].axes) == 3
    assert len(figs["tracking_link3"].axes) == 2
    assert "$y_{3}$" in figs["tracking_link3"].axes[0].get_ylabel()


def test_single_method_and_missing_diagnostics():
    r = make_result(30)
    r.diagnostics = {}
    figs = case_figures({"observer": r}, 2)
    assert list(figs) == CASE_NAMES[2]
    texts = [t.get_text() for ax in figs["fig11_disturbance"].axes for t in ax.texts]
    assert any("not recorded" in t for t in texts)


def test_case_figures_rejects_bad_input(pair):
    with pytest.raises(ValueError, match="case must be 1 or 2"):
        case_figures(_results(1, pair), 3)
    with pytest.raises(ValueError, match="unexpected results key"):
        case_figures({"observer": pair[0]}, 1)
    with pytest.raises(ValueError, match="at least one"):
        case_figures({}, 1)
    with pytest.raises(ValueError, match="different numbers of links"):
        case_figures({"composite": pair[0], "error": make_result(20, n=3, N=9)}, 1)
    with pytest.raises(TypeError, match="SimulationResult"):
        case_figures({"composite": object()}, 1)


def test_global_rcparams_untouched(pair):
    before = dict(matplotlib.rcParams)
    case_figures(_results(1, pair), 1)
    with style_context():
        assert matplotlib.rcParams["axes.grid"] is True
    assert dict(matplotlib.rcParams) == before


def test_save_figures_writes_png_and_pdf(tmp_path, pair):
    every = case_figures(_results(2, pair), 2)
    names = ["fig8_link1", "fig11_disturbance"]  # two are enough (and keep the test fast)
    figs = {name: every[name] for name in names}
    paths = save_figures(figs, tmp_path / "figs", dpi=50)
    assert [p.name for p in paths] == [f"{n}.{e}" for n in names for e in ("png", "pdf")]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000
    png = (tmp_path / "figs" / "fig8_link1.png").read_bytes()
    pdf = (tmp_path / "figs" / "fig8_link1.pdf").read_bytes()
    assert png.startswith(b"\x89PNG") and pdf.startswith(b"%PDF")
    # no temporary files left behind
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(p.name for p in paths)


def test_save_figures_closes_pyplot_figures(tmp_path):
    import matplotlib.pyplot as plt

    fig = plt.figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    (path,) = save_figures({"pyplot_fig": fig}, tmp_path, formats="png")
    assert path.stat().st_size > 0
    assert not plt.fignum_exists(fig.number)


def test_save_figures_rejects_bad_names_and_formats(tmp_path):
    fig = Figure()
    with pytest.raises(ValueError, match="plain file name"):
        save_figures({"../evil": fig}, tmp_path)
    with pytest.raises(ValueError, match="unsupported format"):
        save_figures({"ok": fig}, tmp_path, formats=("png", "docx"))
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def paper_arm():
    return flexarm.FlexibleArm(flexarm.paper_arm())


def test_animate_arm_real_arm(tmp_path, paper_arm):
    res = make_result(60, n=paper_arm.n, N=paper_arm.N, deflection=0.01)
    path = animate_arm(
        paper_arm, res, tmp_path / "anim" / "arm.gif", fps=10, max_frames=12, n_points=11
    )
    assert path == tmp_path / "anim" / "arm.gif"
    assert path.stat().st_size > 0
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 12
        size = im.size
    assert size[0] > 100 and size[1] > 100
    assert [p.name for p in path.parent.iterdir()] == ["arm.gif"]


def test_animate_arm_diverged_and_short(tmp_path, paper_arm):
    res = make_result(5, n=paper_arm.n, N=paper_arm.N, diverged=True, deflection=0.02)
    path = animate_arm(paper_arm, res, tmp_path / "short.gif", max_frames=150, deflection_scale=3.0)
    with Image.open(path) as im:
        assert im.n_frames == 5  # never more frames than samples


def test_animate_arm_rejects_bad_input(tmp_path, paper_arm):
    res = make_result(10, n=paper_arm.n, N=paper_arm.N)
    with pytest.raises(ValueError, match=r"\.gif"):
        animate_arm(paper_arm, res, tmp_path / "arm.mp4")
    with pytest.raises(ValueError, match="shape"):
        animate_arm(paper_arm, make_result(10, n=2, N=4), tmp_path / "arm.gif")
    with pytest.raises(ValueError, match="max_frames"):
        animate_arm(paper_arm, res, tmp_path / "arm.gif", max_frames=0)
