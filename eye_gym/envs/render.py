"""Drawing of the eye for ``render()``: the shared geometry of what is drawn
(:func:`cable_polylines`, :func:`dashes`, :func:`tension_rgba`) and the matplotlib drawing
:class:`EyeRenderer` (headless Agg: the fallback of the MuJoCo 3-D view,
:mod:`eye_gym.envs.render_mujoco`): globe, six cables along their paths (wrapped ones over the
globe) coloured by tension (slack cables dashed grey), gaze direction and target."""

from __future__ import annotations

import numpy as np

from eye_gym import rotations as rot
from eye_gym.params import CABLES

MAX_TENSION_N = 15.0  # top of the tension colour scale (N); tensions above it share its colour
ARC_STEP_RAD = np.radians(3.0)  # polyline step along a cable's arc on the globe
TENSION_CMAP = "plasma"


def cable_polylines(plant, quat) -> list[np.ndarray]:
    """Each cable's path at orientation ``quat`` (w, x, y, z) as a polyline (K, 3), head frame
    (m), from its insertion E to its routing point H, as the plant models it
    (:meth:`eye_gym.plant.EyePlant.cable_paths`, one source of the geometry): the segment E -> H
    where the cable runs straight; for a wrapped cable that meets the globe the tangent segment
    from E to the sphere (along the path's direction at E; ``sqrt(|E|^2 - a^2)`` long, 0 for an
    insertion on the sphere), the great-circle arc over the path's arc angle (points every
    :data:`ARC_STEP_RAD`, about the moment arm's axis, the normal of the plane through the
    centre, E and H) and the tangent segment to H."""
    p = plant.params
    R = rot.quat_to_matrix(np.asarray(quat, float))
    _, arms, dirs, arcs = plant.cable_paths(quat)
    a = p.eye_radius
    out = []
    for m in range(6):
        e, h = p.eye_points[m], p.head_points[m]
        n_norm = float(np.linalg.norm(arms[:, m]))
        if arcs[m] <= 0.0 or n_norm == 0.0:
            # straight, or (measure zero) E, centre and H collinear: no plane to draw an arc in
            out.append(np.vstack([R @ e, h]))
            continue
        t = e + np.sqrt(max(float(e @ e) - a * a, 0.0)) * dirs[m]  # first tangent point
        n = arms[:, m] / n_norm
        k = max(2, int(np.ceil(arcs[m] / ARC_STEP_RAD)) + 1)
        phi = np.linspace(0.0, arcs[m], k)[:, None]
        # Rodrigues: t rotated about n (t is orthogonal to n: it lies in the plane)
        arc = np.cos(phi) * t + np.sin(phi) * np.cross(n, t)
        out.append(np.vstack([R @ e, arc @ R.T, h]))
    return out


def dashes(points: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    """The polyline ``points`` (K, 3) cut into dashes ``dash`` long with ``gap`` between them
    (same unit), each a polyline; the first starts at ``points[0]``."""
    seg = np.diff(points, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    out = []
    s = 0.0
    while s < cum[-1]:
        e = min(s + dash, cum[-1])
        inner = points[1:-1][(cum[1:-1] > s) & (cum[1:-1] < e)]
        ends = [np.array([np.interp(v, cum, points[:, i]) for i in range(3)]) for v in (s, e)]
        out.append(np.vstack([ends[0], inner, ends[1]]))
        s += dash + gap
    return out


def tension_rgba(tension: float, max_tension: float = MAX_TENSION_N) -> tuple:
    """RGBA in [0, 1] of a taut cable's tension (N) on the colour scale 0 .. ``max_tension``."""
    import matplotlib

    return matplotlib.colormaps[TENSION_CMAP](min(1.0, max(0.0, tension / max_tension)))


class EyeRenderer:
    """The matplotlib drawing (Agg canvas; uint8 (H, W, 3) frames), in ``human`` mode also
    shown in a matplotlib window."""

    def __init__(self, plant, human: bool = False, size_px: int = 480,
                 max_tension: float = MAX_TENSION_N):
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
        p = self.plant.params
        R = rot.quat_to_matrix(quat)
        ax = self.ax
        ax.cla()
        rad = p.eye_radius
        for m, (name, path) in enumerate(zip(CABLES, cable_polylines(self.plant, quat),
                                             strict=True)):
            if tension[m] <= 0.0:
                ax.plot(*path.T, color="0.5", linestyle="--", linewidth=1.5)
            else:
                ax.plot(*path.T, color=tension_rgba(tension[m], self.max_tension),
                        linewidth=2.5)
            ax.text(*p.head_points[m], f"{name} {tension[m]:.1f}N", fontsize=7)
        ax.plot_wireframe(rad * self._sphere[0], rad * self._sphere[1], rad * self._sphere[2],
                          color="0.8", linewidth=0.4)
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
