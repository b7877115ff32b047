"""Headless drawing of the eye (matplotlib Agg): globe, six cables coloured by tension (slack
cables dashed grey), gaze direction and target."""

from __future__ import annotations

import numpy as np

from eye_gym import rotations as rot
from eye_gym.params import CABLES


class EyeRenderer:
    def __init__(self, plant, human: bool = False, size_px: int = 480, max_tension: float = 15.0):
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure

        self.plant = plant
        self.human = human
        self.max_tension = max_tension
        self.fig = Figure(figsize=(size_px / 100, size_px / 100), dpi=100)
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")
        u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
        self._sphere = (np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v))
        self._window = None

    def draw(self, quat, tension, goal_azel) -> np.ndarray:
        import matplotlib.cm as cm

        p = self.plant.params
        R = rot.quat_to_matrix(quat)
        ax = self.ax
        ax.cla()
        rad = p.eye_radius
        ax.plot_wireframe(rad * self._sphere[0], rad * self._sphere[1], rad * self._sphere[2],
                          color="0.8", linewidth=0.4)
        E_head = p.eye_points @ R.T
        cmap = cm.get_cmap("plasma") if hasattr(cm, "get_cmap") else __import__(
            "matplotlib").colormaps["plasma"]
        for m, name in enumerate(CABLES):
            a, b = E_head[m], p.head_points[m]
            if tension[m] <= 0.0:
                ax.plot(*zip(a, b, strict=True), color="0.5", linestyle="--", linewidth=1.5)
            else:
                c = cmap(min(1.0, tension[m] / self.max_tension))
                ax.plot(*zip(a, b, strict=True), color=c, linewidth=2.5)
            ax.text(*b, f"{name} {tension[m]:.1f}N", fontsize=7)
        g = R[:, 0]
        ax.plot(*zip(np.zeros(3), 2.2 * rad * g, strict=True), color="tab:green", linewidth=2)
        tg = rot.azel_to_gaze(*goal_azel)
        ax.scatter(*(2.4 * rad * tg), color="tab:red", s=30)
        ax.set_xlim(-0.11, 0.07)
        ax.set_ylim(-0.07, 0.07)
        ax.set_zlim(-0.07, 0.07)
        ax.set_box_aspect((0.18, 0.14, 0.14))
        ax.set_xlabel("x fwd (m)", fontsize=8)
        ax.set_ylabel("y left (m)", fontsize=8)
        ax.set_zlabel("z up (m)", fontsize=8)
        ax.tick_params(labelsize=6)
        az, el = rot.gaze_to_azel(g)
        ax.set_title(f"gaze ({float(az):+.1f}, {float(el):+.1f}) deg  target "
                     f"({goal_azel[0]:+.1f}, {goal_azel[1]:+.1f}) deg\n"
                     "cables coloured by tension, slack dashed", fontsize=8)
        ax.view_init(elev=20, azim=-150)
        self.canvas.draw()
        frame = np.asarray(self.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._show(frame)
        return frame

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots()
            ax.axis("off")
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
