"""The rig's overlay figure in the plotting layer (flexarm.plotting.rig): its panels, its
lines, and an atomic PNG; predictions made from the run's own signals (nothing simulated)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from flexarm.plotting.rig import overlay_figure, save_overlay
from flexarm.rig.data import load_run, resolve
from flexarm.rig.replay import Prediction
from flexarm.status import Status


def _pred(run, label, scale=1.0, current=None):
    n, s = run.hub.shape
    cur = np.full((n, s), np.nan) if current is None else current
    return Prediction(time=run.time, hub=scale * run.hub, deflection=scale * run.deflection,
                      strain_reading=run.deflection, tip_deflection=run.deflection,
                      current=cur, status=Status.OK, label=label)  # fmt: skip


@pytest.mark.parametrize(
    ("name", "stages", "rows"),
    [("lqg_step_10deg_run01", 1, 3), ("lqr_full_10deg", 2, 4)],  # a step run logs no current
)
def test_overlay_panels_and_lines(name, stages, rows):
    run = load_run(resolve(name))
    assert run.n_stages == stages
    preds = [_pred(run, "model"), _pred(run, "lumped", 0.9)]
    fig = overlay_figure(run, preds)
    assert isinstance(fig, Figure)  # pyplot-free
    axes = fig.axes
    assert len(axes) == rows * stages
    grid = np.array(axes).reshape(rows, stages)
    for j in range(stages):
        assert grid[0, j].get_title() == f"{run.name}: stage {j + 1}"
        hub = grid[0, j]
        labels = [ln.get_label() for ln in hub.get_lines()]
        assert labels == ["measured", "model", "lumped", "reference"]
        # the hub panel in degrees: the measured line is the run's hub angle x 180/pi
        np.testing.assert_allclose(hub.get_lines()[0].get_ydata(), np.degrees(run.hub[:, j]))
        np.testing.assert_allclose(hub.get_lines()[2].get_ydata(),
                                   0.9 * np.degrees(run.hub[:, j]))  # fmt: skip
    assert grid[-1, 0].get_xlabel() == "time (s)"


def test_save_overlay_writes_a_png_atomically(tmp_path):
    run = load_run(resolve("lqg_step_10deg_run01"))
    path = save_overlay(run, [_pred(run, "model")], tmp_path / "overlay.png")
    assert path == tmp_path / "overlay.png"
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 300
    assert [p.name for p in tmp_path.iterdir()] == ["overlay.png"]  # no temporary left
