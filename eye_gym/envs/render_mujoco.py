"""The 3-D view of the eye through MuJoCo's renderer (optional ``mujoco`` package).

The scene is the MuJoCo model of the plant (:func:`eye_gym.plant.mjcf.mjcf`: the globe on its
ball joint, the insertion and routing sites) with visual-only additions made here on a copy
(:func:`scene_spec`; the physics document is unchanged): lights, a sclera colour, an iris and
pupil at the gaze axis and a mark at the eye's +z axis (torsion shows), the head frame's axes
(thin, x forward = primary gaze). Per frame the globe is posed at the env's quaternion (``qpos``,
w x y z, eye -> head, the convention of :class:`~eye_gym.plant.mjcf.MujocoEye`), and added to
the scene as user geoms:

* the six cables along the plant's own paths (:func:`eye_gym.envs.render.cable_polylines`:
  wrapped over the globe where they wrap), as tubes coloured by tension (plasma, 0 ..
  ``max_tension`` N); a slack cable is a thin grey dashed tube (MuJoCo's tendon drawing cannot
  dash, so MuJoCo's own tendon drawing is off and the cables are drawn from these polylines,
  which agree with MuJoCo's own wrap: tests/test_render.py); each named at its routing point;
* the gaze line (green) from the pupil out to :data:`TARGET_DISTANCE` eye radii, and the target
  (red ball) in the goal direction at that distance: the line meets the ball on target.

Text: gaze and target (deg) at the top left, the tensions (N, or "slack") at the bottom left,
the colour legend at the top right. The camera (:data:`CAMERA`) looks from the right, a little
behind and above, so that the lateral rectus' wrap, the cables' run to their routing points
and goals within 40 deg all lie in the frame. :class:`MujocoEyeRenderer` renders offscreen
into uint8 (H, W, 3) frames (MuJoCo's default 4x multisampling); :class:`MujocoEyeViewer`
shows the same scene in MuJoCo's passive viewer. Both need an OpenGL backend
(:mod:`eye_gym._mujoco` chooses one); :func:`make_renderer` falls back to the matplotlib
drawing where there is none.
"""

from __future__ import annotations

import warnings

import numpy as np

from eye_gym import rotations as rot
from eye_gym._mujoco import has_display, import_mujoco, select_gl_backend
from eye_gym.envs.render import (
    MAX_TENSION_N,
    EyeRenderer,
    cable_polylines,
    dashes,
    tension_rgba,
)
from eye_gym.params import CABLES

CABLE_RADIUS_M = 0.0009  # taut cable tube
SLACK_RADIUS_M = 0.0004  # slack cable: thinner, grey, dashed
SLACK_RGBA = (0.55, 0.55, 0.55, 1.0)
DASH_M, GAP_M = 0.004, 0.003
TARGET_DISTANCE = 2.3  # target and end of the gaze line, in eye radii from the centre
GAZE_RGBA = (0.1, 0.75, 0.2, 1.0)
TARGET_RGBA = (0.9, 0.1, 0.1, 1.0)
# the default view: from the right, a little behind, above (MuJoCo free camera; deg)
CAMERA = {"lookat": (0.0, 0.005, 0.0), "distance": 0.30, "azimuth": 80.0,
          "elevation": -25.0}
INSTALL_HINT = "for the 3-D view install the mujoco extra: pip install 'eye_gym[mujoco]'"
GL_HINT = ("for the 3-D view give MuJoCo an OpenGL backend: a display, or MUJOCO_GL=egl "
           "(libEGL) or MUJOCO_GL=osmesa (libOSMesa) set before mujoco is imported")


def scene_spec(plant, width: int, height: int):
    """The compiled MuJoCo model (``mujoco.MjModel``) of the render scene: :func:`mjcf` of the
    plant's parameters plus the visual-only elements of the module docstring (no mass, no
    contacts; the scene is posed, never stepped) and an offscreen buffer of at least
    ``width`` x ``height`` pixels."""
    mujoco = import_mujoco()
    from eye_gym.plant.mjcf import mjcf

    p = plant.params
    a = p.eye_radius
    spec = mujoco.MjSpec.from_string(mjcf(p))
    vis = spec.visual
    vis.global_.offwidth = max(int(width), vis.global_.offwidth)
    vis.global_.offheight = max(int(height), vis.global_.offheight)
    vis.headlight.ambient = (0.35, 0.35, 0.35)
    vis.headlight.diffuse = (0.5, 0.5, 0.5)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=(0.42, 0.46, 0.52),
                     rgb2=(0.08, 0.08, 0.1), width=64, height=64)
    spec.worldbody.add_light(pos=(0.1, -0.15, 0.3), dir=(-0.3, 0.45, -0.85),
                             diffuse=(0.6, 0.6, 0.6), castshadow=False)
    spec.geom("globe").rgba = (0.93, 0.91, 0.86, 0.55)  # sclera, see-through: arcs behind show
    eye = spec.body("eye")
    off = dict(contype=0, conaffinity=0, mass=0.0, group=1)
    to_x = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)  # cylinder axis z -> eye x
    for name, r, rgba, lift in (("iris", 0.42, (0.25, 0.45, 0.75, 1.0), 0.0005),
                                ("pupil", 0.18, (0.02, 0.02, 0.02, 1.0), 0.0010)):
        x = a * np.sqrt(1.0 - r * r) + lift
        eye.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=(r * a, 0.0005, 0),
                     pos=(x, 0.0, 0.0), quat=to_x, rgba=rgba, **off)
    eye.add_geom(name="torsion_mark", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=(0.0025, 0, 0),
                 pos=(0.0, 0.0, a), rgba=(0.2, 0.3, 0.6, 1.0), **off)
    axis_len = 1.6 * a
    for i, rgba in enumerate(((0.8, 0.2, 0.2, 0.6), (0.2, 0.7, 0.2, 0.6),
                              (0.2, 0.3, 0.8, 0.6))):
        end = np.zeros(3)
        end[i] = axis_len
        spec.worldbody.add_geom(name=f"head_{'xyz'[i]}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                fromto=(0, 0, 0, *end), size=(0.0003, 0, 0), rgba=rgba, **off)
    for c in CABLES:  # routing points (head) dark, insertions (eye) light
        spec.site(f"H_{c}").rgba = (0.3, 0.3, 0.3, 1.0)
        spec.site(f"E_{c}").rgba = (0.8, 0.8, 0.8, 1.0)
    return spec.compile()


class _Scene:
    """Model, data and options of the render scene, and the per-frame geoms (shared by the
    offscreen renderer and the viewer)."""

    def __init__(self, plant, width: int, height: int, max_tension: float) -> None:
        mujoco = import_mujoco()
        self.mujoco = mujoco
        self.plant = plant
        self.max_tension = float(max_tension)
        self.model = scene_spec(plant, width, height)
        self.data = mujoco.MjData(self.model)
        self.option = mujoco.MjvOption()
        self.option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 0  # drawn from the plant's paths
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = CAMERA["lookat"]
        self.camera.distance = CAMERA["distance"]
        self.camera.azimuth = CAMERA["azimuth"]
        self.camera.elevation = CAMERA["elevation"]

    def pose(self, quat) -> None:
        """The globe at ``quat`` (w, x, y, z): qpos, then the kinematics the scene reads."""
        self.data.qpos[:] = quat
        self.mujoco.mj_kinematics(self.model, self.data)

    def _add(self, scn, kind, size, pos, mat, rgba, label: str = "") -> None:
        if scn.ngeom >= scn.maxgeom:
            raise RuntimeError(f"render scene full ({scn.maxgeom} geoms)")
        g = scn.geoms[scn.ngeom]
        self.mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                                 np.asarray(mat, float).ravel(), np.asarray(rgba, np.float32))
        g.category = self.mujoco.mjtCatBit.mjCAT_DECOR
        if label:
            g.label = label
        scn.ngeom += 1

    def _tube(self, scn, a, b, radius: float, rgba) -> None:
        if scn.ngeom >= scn.maxgeom:
            raise RuntimeError(f"render scene full ({scn.maxgeom} geoms)")
        g = scn.geoms[scn.ngeom]
        mj = self.mujoco
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
        mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a, float),
                         np.asarray(b, float))
        g.category = mj.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1

    def add_geoms(self, scn, quat, tension, goal_azel) -> None:
        """The cables, gaze line and target of one frame, appended to the scene ``scn``."""
        sphere = self.mujoco.mjtGeom.mjGEOM_SPHERE
        a = self.plant.params.eye_radius
        for m, path in enumerate(cable_polylines(self.plant, quat)):
            f = float(tension[m])
            if f <= 0.0:
                for d in dashes(path, DASH_M, GAP_M):
                    for i in range(len(d) - 1):
                        self._tube(scn, d[i], d[i + 1], SLACK_RADIUS_M, SLACK_RGBA)
                rgba = SLACK_RGBA
            else:
                rgba = tension_rgba(f, self.max_tension)
                for i in range(len(path) - 1):
                    self._tube(scn, path[i], path[i + 1], CABLE_RADIUS_M, rgba)
            self._add(scn, sphere, (0.0022, 0, 0), path[-1], np.eye(3), rgba, CABLES[m])
        g = rot.quat_to_matrix(np.asarray(quat, float))[:, 0]
        self._tube(scn, a * g, TARGET_DISTANCE * a * g, 0.0006, GAZE_RGBA)
        tg = rot.azel_to_gaze(float(goal_azel[0]), float(goal_azel[1]))
        self._add(scn, sphere, (0.003, 0, 0), TARGET_DISTANCE * a * tg, np.eye(3), TARGET_RGBA)

    def overlays(self, quat, tension, goal_azel) -> list[tuple]:
        """The text of one frame: (grid position, left column, right column) per block, for
        ``mjr_overlay`` / the viewer's ``set_texts``: gaze and target at the top left, the
        tensions at the bottom left."""
        gp = self.mujoco.mjtGridPos
        az, el = rot.gaze_to_azel(rot.quat_to_matrix(np.asarray(quat, float))[:, 0])
        title = (f"gaze   ({float(az):+6.1f}, {float(el):+6.1f}) deg\n"
                 f"target ({float(goal_azel[0]):+6.1f}, {float(goal_azel[1]):+6.1f}) deg")
        names = "\n".join(CABLES)
        values = "\n".join(f"{f:5.1f} N" if f > 0 else "slack" for f in map(float, tension))
        legend = f"cable colour: tension\n0-{self.max_tension:g} N (plasma)\nslack: grey dashed"
        return [(gp.mjGRID_TOPLEFT, title, ""), (gp.mjGRID_BOTTOMLEFT, names, values),
                (gp.mjGRID_TOPRIGHT, legend, "")]


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else ""


def _owned(cls):
    """MuJoCo's GL context class without its ``__del__`` (the renderer frees the context: a
    context whose creation failed half-way would report an error from ``__del__``)."""
    if not isinstance(cls, type):
        return cls
    return type(f"_Owned{cls.__name__}", (cls,), {"__del__": lambda self: None})


class MujocoEyeRenderer:
    """Offscreen 3-D frames of the eye (module docstring): :meth:`draw` -> uint8 (H, W, 3).

    Args:
        plant: the env's :class:`~eye_gym.plant.EyePlant` (its parameters and cable paths).
        width, height: frame size (pixels).
        max_tension: top of the tension colour scale (N).
        text: draw the text (gaze, target, tensions, legend) over the scene.

    Raises:
        ImportError: without the ``mujoco`` package; any error of MuJoCo's GL context creation
        (no usable OpenGL backend): :func:`make_renderer` turns both into the fallback.
    """

    def __init__(self, plant, width: int = 480, height: int = 480,
                 max_tension: float = MAX_TENSION_N, text: bool = True) -> None:
        self._ctx = self._con = None
        self.text = bool(text)
        s = _Scene(plant, width, height, max_tension)
        mj = s.mujoco
        self.scene = s
        self.width, self.height = int(width), int(height)
        self._scn = mj.MjvScene(s.model, maxgeom=2000)
        self._rect = mj.MjrRect(0, 0, self.width, self.height)
        with warnings.catch_warnings(record=True) as caught:  # e.g. GLFW's "no DISPLAY"
            warnings.simplefilter("always")
            try:
                gl = getattr(mj, "GLContext", None)
                if gl is None:
                    raise RuntimeError("mujoco has no GL context class (MUJOCO_GL disables it)")
                self._ctx = _owned(gl)(self.width, self.height)
                self._ctx.make_current()
                self._con = mj.MjrContext(s.model, mj.mjtFontScale.mjFONTSCALE_100)
            except Exception as e:
                said = "; ".join(dict.fromkeys(str(w.message) for w in caught))
                self.close()
                raise RuntimeError(f"{type(e).__name__}: {_first_line(e)}"
                                   + (f" ({said})" if said else "")) from e
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, self._con)

    def draw(self, quat, tension, goal_azel) -> np.ndarray:
        """The frame (uint8 (height, width, 3)) of orientation ``quat`` (w, x, y, z), cable
        tensions ``tension`` (6,) N and goal ``goal_azel`` (azimuth, elevation) deg."""
        if self._con is None:
            raise RuntimeError("MujocoEyeRenderer.draw() after close()")
        s, mj = self.scene, self.scene.mujoco
        s.pose(quat)
        mj.mjv_updateScene(s.model, s.data, s.option, None, s.camera, mj.mjtCatBit.mjCAT_ALL,
                           self._scn)
        s.add_geoms(self._scn, quat, tension, goal_azel)
        self._ctx.make_current()
        mj.mjr_render(self._rect, self._scn, self._con)
        for pos, left, right in s.overlays(quat, tension, goal_azel) if self.text else ():
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, pos, self._rect, left, right, self._con)
        frame = np.empty((self.height, self.width, 3), np.uint8)
        mj.mjr_readPixels(frame, None, self._rect, self._con)
        return np.flipud(frame).copy()  # GL rows run bottom-up

    def pixels(self, points) -> np.ndarray:
        """(N, 2) pixel coordinates (column, row; row 0 at the top, pixel centres at .5) in
        this renderer's frames of the head-frame points ``points`` (N, 3) m: the perspective
        of MuJoCo's free camera (:func:`mujoco.mjv_cameraFrame`, :func:`mujoco.mjv_cameraFrustum`;
        mono: the head position between the stereo pair of the scene's cameras)."""
        s, mj = self.scene, self.scene.mujoco
        head, fwd, up, right = (np.zeros(3) for _ in range(4))
        mj.mjv_cameraFrame(head, fwd, up, right, s.data, s.camera)
        zver, zhor, zclip = (np.zeros(2, np.float32) for _ in range(3))
        mj.mjv_cameraFrustum(zver, zhor, zclip, s.model, s.camera)
        v = np.atleast_2d(np.asarray(points, float)) - head
        depth = v @ fwd
        half_h = float(zver[0]) / float(zclip[0])  # tan(fovy / 2): frustum half-height at 1 m
        half_w = half_h * self.width / self.height
        col = (0.5 + 0.5 * (v @ right) / depth / half_w) * self.width
        row = (0.5 - 0.5 * (v @ up) / depth / half_h) * self.height
        return np.column_stack([col, row])

    def close(self) -> None:
        """Frees the GL context (idempotent)."""
        if self._con is not None:
            self._ctx.make_current()
            self._con.free()
            self._con = None
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown: GL may be gone already
            pass


class MujocoEyeViewer:
    """The same scene in MuJoCo's passive viewer (``mujoco.viewer.launch_passive``): :meth:`draw`
    poses the globe, replaces the viewer's user geoms with this frame's and syncs.

    Raises:
        RuntimeError: without a display (the viewer's window would never open).
        ImportError: without the ``mujoco`` package.
    """

    def __init__(self, plant, max_tension: float = MAX_TENSION_N) -> None:
        self._handle = None
        if not has_display():
            raise RuntimeError("render_mode='human' needs a display (DISPLAY and "
                               "WAYLAND_DISPLAY are unset); use render_mode='rgb_array' for "
                               "frames")
        s = _Scene(plant, 640, 480, max_tension)
        import mujoco.viewer

        self.scene = s
        self._handle = mujoco.viewer.launch_passive(s.model, s.data, show_left_ui=False,
                                                    show_right_ui=False)
        with self._handle.lock():
            self._handle.opt.flags[s.mujoco.mjtVisFlag.mjVIS_TENDON] = 0
            cam = self._handle.cam
            cam.lookat[:] = s.camera.lookat
            cam.distance, cam.azimuth, cam.elevation = (s.camera.distance, s.camera.azimuth,
                                                        s.camera.elevation)

    def draw(self, quat, tension, goal_azel) -> None:
        h = self._handle
        if h is None or not h.is_running():
            return  # closed, or the window was closed by the user
        s = self.scene
        with h.lock():
            s.pose(quat)
            h.user_scn.ngeom = 0
            s.add_geoms(h.user_scn, quat, tension, goal_azel)
        h.set_texts([(None, pos, left, right)
                     for pos, left, right in s.overlays(quat, tension, goal_azel)])
        h.sync()

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None


class NoWindow:
    """The human-mode renderer without a display: draws nothing."""

    def draw(self, quat, tension, goal_azel) -> None:
        return None

    def close(self) -> None:
        return None


def make_renderer(plant, mode: str, width: int = 480, height: int = 480):
    """(renderer, note): the MuJoCo renderer of ``mode`` ("rgb_array": offscreen frames;
    "human": the passive viewer), else the matplotlib :class:`EyeRenderer` with a one-line
    ``note`` saying why and how to get the 3-D view (None when MuJoCo renders).

    rgb_array falls back where ``mujoco`` is not importable or MuJoCo cannot create a GL
    context; human falls back to a matplotlib window where ``mujoco`` is missing or its viewer
    fails, and shows nothing without a display (:class:`NoWindow`, with the note: no window of
    either kind can open; not an error, so that tools which make every declared render mode,
    such as Gymnasium's ``check_env``, still run headless).
    """
    if mode == "human" and not has_display():
        return NoWindow(), ("BioEye render: render_mode='human' shows nothing: no display "
                            "(DISPLAY and WAYLAND_DISPLAY are unset); use "
                            "render_mode='rgb_array' for frames")
    try:
        import_mujoco()
    except ImportError as e:
        why, hint = f"mujoco is not importable ({_first_line(e)})", INSTALL_HINT
    except Exception as e:  # noqa: BLE001 - e.g. an invalid MUJOCO_GL raises at import
        why, hint = f"mujoco failed to import ({type(e).__name__}: {_first_line(e)})", GL_HINT
    else:
        try:
            if mode == "human":
                return MujocoEyeViewer(plant), None
            return MujocoEyeRenderer(plant, width, height), None
        except Exception as e:  # noqa: BLE001 - any GL failure: the fallback, with the reason
            why = f"MuJoCo could not render ({_first_line(e)}; {select_gl_backend()[1]})"
            hint = GL_HINT
    note = f"BioEye render: no 3-D view, drawing the 2-D fallback: {why}; {hint}"
    return EyeRenderer(plant, human=mode == "human", size_px=max(width, height)), note
