"""Drawing the deforming arm for ``render_mode`` "rgb_array" (Agg canvas) and "human"."""

from __future__ import annotations

import numpy as np

from ..plotting.style import COLORS, LINK_COLORS


class ArmRenderer:
    """One figure, reused: links from ``arm.link_points``, joints, tip and the target tip."""

    def __init__(self, mode: str, fps: float, size_px: int = 400) -> None:
        self.mode = mode
        self.fps = fps
        dpi = 100
        if mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
            plt.ion()
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.12, 0.1, 0.85, 0.82))
        self._lines = None
        self._reach = None

    def _setup(self, arm) -> None:
        ax = self.ax
        ax.clear()
        reach = float(sum(lk.length for lk in arm.params.links))
        lim = 1.12 * reach
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_autoscale_on(False)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.plot([0.0], [0.0], marker="s", markersize=9, color=COLORS["base"], linestyle="none")
        links = [
            ax.plot([], [], color=LINK_COLORS[i % len(LINK_COLORS)], linewidth=2.6)[0]
            for i in range(arm.n)
        ]
        (joints,) = ax.plot([], [], marker="o", markersize=5, color="k", linestyle="none")
        (goal,) = ax.plot(
            [],
            [],
            marker="x",
            markersize=8,
            color=COLORS["trail"],
            linestyle="none",
            label="reference (rigid)",
        )
        ax.legend(loc="upper right", fontsize="x-small")
        self._lines = (links, joints, goal, ax.set_title(" "))
        self._reach = reach
        self._arm = arm

    def draw(self, arm, q: np.ndarray, t: float, ref_angles):
        if self._lines is None or arm is not self._arm:
            self._setup(arm)
        links, joints, goal, title = self._lines
        pts = arm.link_points(q, 21)
        for i, ln in enumerate(links):
            ln.set_data(pts[i, :, 0], pts[i, :, 1])
        joints.set_data(pts[:, 0, 0], pts[:, 0, 1])
        if ref_angles is not None:
            qr = np.zeros(arm.N)
            qr[: arm.n] = ref_angles
            tip = arm.tip_positions(qr)[-1]
            goal.set_data([tip[0]], [tip[1]])
        title.set_text(f"t = {t:.3f} s")
        canvas = self.fig.canvas
        canvas.draw()
        if self.mode == "human":
            self._plt.pause(1.0 / self.fps)
            return None
        rgba = np.asarray(canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        if self.mode == "human":
            self._plt.close(self.fig)
