"""GIF animation of the deforming arm from a result's generalised coordinates."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from PIL import Image

from .._io import atomic_path
from .figures import format_time
from .style import COLORS, LINK_COLORS, style_context

if TYPE_CHECKING:
    from ..model.arm import FlexibleArm
    from ..sim.result import SimulationResult

__all__ = ["animate_arm", "frame_indices"]

_TRAIL_SAMPLES = 2000  # at most this many tip points in the trail


def frame_indices(n_samples: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` sample indices, evenly spread over ``[0, n_samples)``, first
    and last included."""
    if n_samples <= 0:
        return np.zeros(0, dtype=int)
    m = min(n_samples, max_frames)
    return np.unique(np.round(np.linspace(0, n_samples - 1, m)).astype(int))


def _scaled(q: np.ndarray, n: int, scale: float) -> np.ndarray:
    if scale == 1.0:
        return q
    q = q.copy()
    q[n:] *= scale
    return q


def animate_arm(
    arm: FlexibleArm,
    result: SimulationResult,
    path: str | os.PathLike,
    fps: float = 20,
    max_frames: int = 150,
    n_points: int = 21,
    *,
    deflection_scale: float = 1.0,
    dpi: float = 80,
    title: str = "",
) -> Path:
    """Write a GIF of the deforming arm and return its path.

    Frames are up to ``max_frames`` samples of ``result.q`` spread evenly over the run (a
    diverged run is drawn up to its last finite sample).  The axes are fixed from the reach
    (the sum of the link lengths); the title shows the time; the tip of the last link leaves
    a trail.  ``deflection_scale`` magnifies the elastic coordinates δ for visibility (the
    joint angles are drawn as they are).  The file is written atomically.
    """
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"animate_arm: path must end in .gif, got {str(path)!r}")
    if (
        isinstance(max_frames, bool)
        or not isinstance(max_frames, (int, np.integer))
        or max_frames < 1
    ):
        raise ValueError(f"animate_arm: max_frames must be a positive integer, got {max_frames!r}")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 2:
        raise ValueError(f"animate_arm: n_points must be an integer >= 2, got {n_points!r}")
    if not (isinstance(fps, (int, float, np.number)) and math.isfinite(fps) and 0 < fps <= 1000):
        raise ValueError(f"animate_arm: fps must be in (0, 1000], got {fps!r}")
    if not (
        isinstance(deflection_scale, (int, float, np.number)) and math.isfinite(deflection_scale)
    ):
        raise ValueError(
            f"animate_arm: deflection_scale must be a finite number, got {deflection_scale!r}"
        )
    deflection_scale = float(deflection_scale)

    q_all = np.asarray(result.q, dtype=float)
    time = np.asarray(result.time, dtype=float)
    if q_all.ndim != 2 or q_all.shape[1] != arm.N:
        raise ValueError(
            f"animate_arm: result.q must have shape (K, {arm.N}) for this arm, got {q_all.shape}"
        )
    if time.shape != (q_all.shape[0],):
        raise ValueError(
            f"animate_arm: result.time has shape {time.shape}, q has {q_all.shape[0]} rows"
        )
    finite = np.all(np.isfinite(q_all), axis=1) & np.isfinite(time)
    bad = np.flatnonzero(~finite)
    K = int(bad[0]) if bad.size else q_all.shape[0]  # draw up to the first non-finite sample
    if K == 0:
        raise ValueError("animate_arm: result has no finite sample of q to draw")
    q_all, time = q_all[:K], time[:K]
    n = arm.n
    reach = float(sum(lk.length for lk in arm.params.links))
    lim = 1.12 * reach

    frames = frame_indices(K, int(max_frames))
    trail_idx = np.union1d(frame_indices(K, _TRAIL_SAMPLES), frames)
    tips = np.array(
        [arm.link_points(_scaled(q_all[k], n, deflection_scale), 2)[-1, -1] for k in trail_idx]
    )

    diverged = getattr(result, "status", "ok") != "ok"
    t_fail = getattr(result, "t_fail", None)
    head = f"{title} — " if title else ""
    note = f" (deflection ×{deflection_scale:g})" if deflection_scale != 1.0 else ""

    with style_context({"axes.grid": True}):
        # fixed layout (no layout engine): the background is drawn once and only the moving
        # artists are redrawn on it each frame (blitting) -- fast, and every frame the same size
        fig = Figure(figsize=(4.6, 4.6), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        fig.subplots_adjust(left=0.15, right=0.97, bottom=0.11, top=0.91)
        ax = fig.add_subplot()
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_autoscale_on(False)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.add_patch(
            Circle(
                (0.0, 0.0),
                reach,
                fill=False,
                linestyle=":",
                linewidth=0.8,
                edgecolor="0.6",
                zorder=1,
            )
        )
        ax.plot(
            [0.0], [0.0], marker="s", markersize=9, color=COLORS["base"], linestyle="none", zorder=4
        )
        (trail,) = ax.plot(
            [], [], color=COLORS["trail"], linewidth=1.0, alpha=0.8, zorder=2, label="tip trail"
        )
        links = [
            ax.plot(
                [],
                [],
                color=LINK_COLORS[i % len(LINK_COLORS)],
                linewidth=2.6,
                solid_capstyle="round",
                zorder=3,
                label=f"link {i + 1}",
            )[0]
            for i in range(n)
        ]
        (joints,) = ax.plot([], [], marker="o", markersize=5, color="k", linestyle="none", zorder=5)
        (tip,) = ax.plot(
            [], [], marker="o", markersize=4, color=COLORS["trail"], linestyle="none", zorder=5
        )
        ax.legend(loc="upper right", fontsize="x-small", frameon=True)
        ttl = ax.set_title(" ")
        moving = [trail, *links, joints, tip, ttl]
        for a in moving:
            a.set_animated(True)
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)

        def render(k: int) -> Image.Image:
            pts = arm.link_points(_scaled(q_all[k], n, deflection_scale), int(n_points))
            for i, ln in enumerate(links):
                ln.set_data(pts[i, :, 0], pts[i, :, 1])
            joints.set_data(pts[:, 0, 0], pts[:, 0, 1])
            upto = trail_idx <= k
            trail.set_data(tips[upto, 0], tips[upto, 1])
            tip.set_data(pts[-1, -1:, 0], pts[-1, -1:, 1])
            status = ""
            if diverged and k == frames[-1]:
                status = (
                    f" (diverged at t = {format_time(t_fail)} s)"
                    if t_fail is not None
                    else " (diverged)"
                )
            ttl.set_text(f"{head}t = {time[k]:.3f} s{status}{note}")
            canvas.restore_region(background)
            for a in moving:
                fig.draw_artist(a)
            rgba = np.asarray(canvas.buffer_rgba())
            return Image.fromarray(np.ascontiguousarray(rgba[..., :3]))

        # one palette for the whole GIF, from the last frame (full trail, every colour in
        # use): mapping each frame onto it is far cheaper than quantising every frame
        palette = render(int(frames[-1])).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        images = [
            render(int(k)).quantize(palette=palette, dither=Image.Dither.NONE) for k in frames
        ]

    # the same file PillowWriter writes (GIF, one duration per frame, looping)
    with atomic_path(path) as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(1, round(1000.0 / float(fps))),
            loop=0,
        )
    return path
