"""render(): the MuJoCo 3-D view (eye_gym.envs.render_mujoco), its matplotlib fallback
(eye_gym.envs.render.EyeRenderer) and the geometry both draw (issue 21 item 4).

The tests that render through MuJoCo need the optional ``mujoco`` package and an OpenGL context
(egl or osmesa headless, chosen by eye_gym._mujoco); they skip, with the reason, only where
either is missing. The rest (the drawn geometry, the fallback, the backend choice) run anywhere.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import eye_gym._mujoco as M
import eye_gym.envs.render_mujoco as RM
from eye_gym import rotations as rot
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.render import (
    ARC_STEP_RAD,
    EyeRenderer,
    cable_polylines,
    dashes,
    tension_rgba,
)
from eye_gym.params import CABLES, PlantParams
from eye_gym.plant import EyePlant

LR, SO = CABLES.index("LR"), CABLES.index("SO")
WRAPPED = PlantParams(cable_path="wrapped")


def orientations(n: int, seed: int, max_deg: float = 35.0) -> np.ndarray:
    """``n`` orientations: random axes, angles uniform in [0, max_deg] (torsion included)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.radians(rng.uniform(0.0, max_deg, n)) / 2
    return np.hstack([np.cos(half)[:, None], np.sin(half)[:, None] * axis])


# -- the drawn geometry (no MuJoCo) -------------------------------------------------------------
def test_straight_polylines_are_the_segments():
    plant = EyePlant()
    for q in orientations(50, 1):
        R = rot.quat_to_matrix(q)
        for m, path in enumerate(cable_polylines(plant, q)):
            np.testing.assert_array_equal(path, np.vstack([R @ plant.params.eye_points[m],
                                                           plant.params.head_points[m]]))


def test_wrapped_polylines_follow_the_plant_paths():
    """Wrapped: from E, tangent onto the globe, over it (every arc point on the sphere), tangent
    off it to H; the polyline's length is the plant's path length less the arc's chord
    deficit (exactly, up to rounding); cables that clear the globe are the segment."""
    plant = EyePlant(WRAPPED)
    p = plant.params
    a = p.eye_radius
    n_arcs = 0
    worst = 0.0
    for q in orientations(300, 2):
        R = rot.quat_to_matrix(q)
        L, _, _, W = plant.cable_paths(q)
        for m, path in enumerate(cable_polylines(plant, q)):
            np.testing.assert_array_equal(path[0], R @ p.eye_points[m])
            np.testing.assert_array_equal(path[-1], p.head_points[m])
            if W[m] <= 0.0:
                assert len(path) == 2
                continue
            n_arcs += 1
            arc = path[1:-1]
            k = len(arc) - 1  # chords over the arc, each at most ARC_STEP_RAD
            assert k >= 1 and W[m] / k <= ARC_STEP_RAD * (1 + 1e-12)
            # on the sphere: |R x| = a, rounding of a few operations on 0.04 m (measured 2.1e-17)
            np.testing.assert_allclose(np.linalg.norm(arc, axis=1), a, rtol=0, atol=1e-15)
            # the straight ends are tangent to the sphere at the arc's ends: cosine of the angle
            # between the segment and the radius 0, to the rounding of atan2 and cos/sin of the
            # arc angle (measured 2.2e-15)
            for t, x in ((path[1], path[0]), (path[-2], path[-1])):
                assert abs((x - t) @ t) / (np.linalg.norm(x - t) * a) <= 1e-13
            chord = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
            expect = L[m] - a * W[m] + 2 * k * a * np.sin(W[m] / (2 * k))
            worst = max(worst, abs(chord - expect))
    assert worst <= 1e-15  # rounding of ~20 terms of 0.01-0.1 m (measured 5.6e-17)
    assert n_arcs >= 300  # LR wraps at every orientation


def test_polylines_meet_mujoco_at_its_tangent_points():
    """MuJoCo's own sphere wrap (its tendon path through eye_gym.plant.mjcf's model) leaves and
    rejoins the straight line at the polyline's arc ends, for the same cables."""
    pytest.importorskip("mujoco")
    from eye_gym.plant.mjcf import MujocoEye

    plant, mj = EyePlant(WRAPPED), MujocoEye(WRAPPED)
    worst = 0.0
    for q in orientations(300, 3):
        mj.geometry(q)  # poses the model and computes the tendon paths
        pts = mj.data.wrap_xpos.reshape(-1, 3)
        adr, num = mj.data.ten_wrapadr, mj.data.ten_wrapnum
        for m, path in enumerate(cable_polylines(plant, q)):
            assert (num[m] == 4) == (len(path) > 2), (q, CABLES[m])  # wraps: 2 tangent points
            if num[m] == 4:
                worst = max(worst, np.abs(path[1] - pts[adr[m] + 1]).max(),
                            np.abs(path[-2] - pts[adr[m] + 2]).max())
    assert worst <= 1e-9  # the MuJoCo agreement of tests/test_mujoco.py (measured 1.6e-16)


def test_dashes_cut_the_path():
    path = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.01, 0.013, 0]])  # 23 mm, one corner
    parts = dashes(path, 0.004, 0.003)
    assert len(parts) == 4  # starts 0, 7, 14, 21 mm
    starts = [0.0, 0.007, 0.014, 0.021]
    for d, s in zip(parts, starts, strict=True):
        length = np.linalg.norm(np.diff(d, axis=0), axis=1).sum()
        assert length == pytest.approx(min(0.004, 0.023 - s), abs=1e-15)
    np.testing.assert_allclose(parts[1], [[0.007, 0, 0], [0.01, 0, 0], [0.01, 0.001, 0]],
                               atol=1e-17)  # the dash round the corner keeps the corner


def test_fallback_drawing_follows_the_wrapped_paths():
    """The matplotlib drawing: each cable's line is its polyline (LR over the globe), the slack
    one dashed grey, the taut ones solid in their tension colour."""
    plant = EyePlant(WRAPPED)
    q = rot.listing_quat(15.0, -5.0)
    tension = np.array([6.0, 0.0, 9.0, 13.0, 3.0, 7.0])
    r = EyeRenderer(plant)
    frame = r.draw(q, tension, (15.0, -5.0))
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    lines = r.ax.lines[:6]  # the cables, drawn first
    for m, (line, path) in enumerate(zip(lines, cable_polylines(plant, q), strict=True)):
        np.testing.assert_array_equal(np.column_stack(line.get_data_3d()), path)
        if tension[m] > 0:
            assert line.get_linestyle() == "-"
            np.testing.assert_array_equal(line.get_color(), tension_rgba(tension[m]))
        else:
            assert line.get_linestyle() == "--" and line.get_color() == "0.5"
    assert len(lines[LR].get_data_3d()[0]) > 2  # LR wraps
    r.close()


# -- the MuJoCo view ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gl():
    """Skips (with the reason) where MuJoCo cannot render here."""
    pytest.importorskip("mujoco", reason="the optional mujoco package is not installed")
    try:
        RM.MujocoEyeRenderer(EyePlant(), 32, 32).close()
    except Exception as e:  # noqa: BLE001
        pytest.skip(f"MuJoCo cannot create a GL context here: {e} ({M.select_gl_backend()[1]})")


def _px(frame, renderer, point) -> np.ndarray:
    col, row = renderer.pixels(point)[0]
    return frame[int(row), int(col)].astype(float)


def _along(path, lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` points of the last segment of ``path`` between fractions ``lo`` and ``hi``."""
    s = np.linspace(lo, hi, n)[:, None]
    return path[-2] + s * (path[-1] - path[-2])


def test_rgb_array_frames(gl):
    """480 x 480 uint8 through MuJoCo; another orientation another frame; the gaze line (green)
    and the target (red) where they are in 3-D, the text at the top left."""
    env = BioEyeEnv(render_mode="rgb_array")
    frames = []
    for goal in ((22.0, 0.0), (-10.0, 15.0)):
        env.reset(seed=0, options={"goal": goal, "start": goal})  # at rest on the goal
        f = env.render()
        assert isinstance(env._renderer, RM.MujocoEyeRenderer)
        assert f.shape == (480, 480, 3) and f.dtype == np.uint8
        r, q = env._renderer, env.state_vector[:4]
        a = env.plant.params.eye_radius
        g = rot.quat_to_matrix(q)[:, 0]
        green = _px(f, r, 2.0 * a * g)
        assert green[1] > green[0] + 60 and green[1] > green[2] + 60, green
        red = _px(f, r, RM.TARGET_DISTANCE * a * rot.azel_to_gaze(*goal))
        assert red[0] > red[1] + 80 and red[0] > red[2] + 80, red
        frames.append(f)
    assert np.abs(frames[0].astype(int) - frames[1]).max() > 100
    env.close()


def test_tension_colour_and_slack(gl):
    """SO's free segment: sampled where it is in the frame, its pixels are nearer its own
    tension's colour than the other's (2 N vs 14 N); slack, it is thin, grey and dashed: the
    samples are grey or background, alternating (gaps), never the taut colour."""
    plant = EyePlant()
    r = RM.MujocoEyeRenderer(plant, 480, 480, text=False)
    q = rot.listing_quat(10.0, 5.0)
    pts = _along(cable_polylines(plant, q)[SO], 0.3, 0.9, 60)
    base = np.full(6, 7.0)
    frames = {}
    for f in (2.0, 14.0, 0.0):
        ten = base.copy()
        ten[SO] = f
        frames[f] = r.draw(q, ten, (10.0, 5.0))
    cols = np.array([tension_rgba(f)[:3] for f in (2.0, 14.0)]) * 255
    for i, f in enumerate((2.0, 14.0)):
        px = np.array([_px(frames[f], r, p) for p in pts])
        d_own = np.linalg.norm(px / px.max(axis=1, keepdims=True) * cols[i].max() - cols[i],
                               axis=1)
        d_other = np.linalg.norm(px / px.max(axis=1, keepdims=True) * cols[1 - i].max()
                                 - cols[1 - i], axis=1)
        assert np.all(d_own < d_other), (f, px[d_own >= d_other])
    slack = np.array([_px(frames[0.0], r, p) for p in pts])
    taut = np.array([_px(frames[14.0], r, p) for p in pts])
    sat = slack.max(axis=1) - slack.min(axis=1)
    assert sat.max() <= 40, sat  # grey cable or the grey-blue background (measured 14)
    assert (taut.max(axis=1) - taut.min(axis=1)).min() >= 100  # the taut one is coloured (162)
    b = slack.mean(axis=1)
    lit = b > (b.min() + b.max()) / 2  # on a dash (brighter than the background in the gaps)
    # dashes 4 mm, gaps 3 mm: 4/7 of the samples lit, and the tube's width; many runs
    # (measured 0.60 lit, 15 edges)
    assert 0.4 <= lit.mean() <= 0.85 and np.count_nonzero(np.diff(lit)) >= 8, lit
    r.close()


def test_wrapped_and_straight_frames_differ_where_lr_wraps(gl):
    """Over LR's arc (wrapped plant) the frame shows the cable in its colour; the straight
    plant's frame there shows the globe (its LR runs through it)."""
    q = rot.listing_quat(10.0, 0.0)
    ten = np.full(6, 13.0)
    out = {}
    for path in ("wrapped", "straight"):
        plant = EyePlant(PlantParams(cable_path=path))
        r = RM.MujocoEyeRenderer(plant, 480, 480, text=False)
        arc = cable_polylines(EyePlant(WRAPPED), q)[LR]
        assert len(arc) >= 10  # an arc of ~40 deg in 3-deg steps (measured 16 points)
        out[path] = (r.draw(q, ten, (10.0, 0.0)), r.pixels(arc[2:-2]))
        r.close()
    (fw, px), (fs, _) = out["wrapped"], out["straight"]
    cols, rows = px[:, 0].astype(int), px[:, 1].astype(int)
    wrapped, straight = fw[rows, cols].astype(float), fs[rows, cols].astype(float)
    c = np.array(tension_rgba(13.0)[:3]) * 255  # yellow: blue far below red and green
    assert np.all(wrapped[:, 2] < 0.5 * wrapped[:, 0]), (wrapped, c)
    assert np.all(straight.max(axis=1) - straight.min(axis=1) < 40), straight  # the sclera


def test_close_frees_the_gl_context_and_envs_do_not_leak(gl):
    """close() frees the renderer's GL context (a later draw is an error; render() makes a new
    one); 20 envs rendered and closed keep the process's memory flat (one unclosed renderer
    holds ~90 MB here, llvmpipe)."""
    def rss_mib() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    env = BioEyeEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    r = env._renderer
    env.close()
    assert env._renderer is None and r._con is None and r._ctx is None
    with pytest.raises(RuntimeError, match=r"draw\(\) after close\(\)"):
        r.draw((1.0, 0, 0, 0), np.ones(6), (0.0, 0.0))
    assert env.render().shape == (480, 480, 3)  # a new renderer
    env.close()
    if not sys.platform.startswith("linux"):
        return
    before = rss_mib()
    for i in range(20):
        env = BioEyeEnv(render_mode="rgb_array")
        env.reset(seed=i)
        env.render()
        env.close()
    assert rss_mib() - before < 45  # measured +8 MiB


# -- fallback -------------------------------------------------------------------------------------
def _render_twice(monkeypatch, fail) -> tuple[list, list]:
    monkeypatch.setattr(RM, "import_mujoco", lambda: None)
    monkeypatch.setattr(RM, "MujocoEyeRenderer", fail)
    env = BioEyeEnv(render_mode="rgb_array")
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = [env.render(), env.render()]
    assert isinstance(env._renderer, EyeRenderer)
    env.close()
    return frames, [str(w.message) for w in caught]


def test_fallback_without_gl_warns_once(monkeypatch):
    def no_gl(*args, **kwargs):
        raise RuntimeError("eglInitialize failed: no EGL device")

    frames, said = _render_twice(monkeypatch, no_gl)
    assert all(f.shape == (480, 480, 3) and f.dtype == np.uint8 and f.std() > 0 for f in frames)
    assert len(said) == 1, said
    assert "2-D fallback" in said[0] and "no EGL device" in said[0]
    assert "MUJOCO_GL=egl" in said[0] and "\n" not in said[0]


def test_fallback_without_mujoco_says_how_to_install(monkeypatch):
    def missing():
        raise ImportError("No module named 'mujoco'")

    monkeypatch.setattr(RM, "import_mujoco", missing)
    env = BioEyeEnv(render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r"No module named 'mujoco'.*pip install "
                                         r"'eye_gym\[mujoco\]'"):
        frame = env.render()
    assert frame.shape == (480, 480, 3)
    env.close()


def test_fallback_in_a_process_without_gl(tmp_path):
    """The real path: MUJOCO_GL=disable (MuJoCo without GL contexts, or mujoco absent): one
    warning line, 2-D frames."""
    code = ("import numpy as np\n"
            "from eye_gym.envs import BioEyeEnv\n"
            "env = BioEyeEnv(render_mode='rgb_array')\n"
            "env.reset(seed=0)\n"
            "f = [env.render() for _ in range(3)][-1]\n"
            "print(f.shape, f.dtype, type(env._renderer).__name__)\n"
            "env.close()\n")
    env = dict(os.environ, MUJOCO_GL="disable", MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "(480, 480, 3) uint8 EyeRenderer"
    notes = [ln for ln in r.stderr.splitlines() if "2-D fallback" in ln]
    assert len(notes) == 1, r.stderr


def test_human_mode_without_a_display_shows_nothing_and_says_so_once(monkeypatch):
    """No window can open: the env runs on (check_env makes every declared mode), one note."""
    monkeypatch.setattr(M.sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = BioEyeEnv(render_mode="human")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)  # renders in human mode
        env.step(np.zeros(6, np.float32))
        assert env.render() is None
    said = [str(w.message) for w in caught]
    assert len(said) == 1 and "render_mode='human' shows nothing: no display" in said[0], said
    assert isinstance(env._renderer, RM.NoWindow)
    env.close()


def test_human_mode_opens_the_viewer(gl):
    """With a display (e.g. under xvfb-run): MuJoCo's passive viewer, synced each step with this
    frame's cables, gaze line and target as its user geoms; close() closes it."""
    if not M.has_display():
        pytest.skip("no display (DISPLAY and WAYLAND_DISPLAY unset; run under xvfb-run)")
    env = BioEyeEnv(render_mode="human", plant_params=WRAPPED)
    env.reset(seed=0, options={"goal": (22.0, 0.0)})
    viewer = env._renderer
    assert isinstance(viewer, RM.MujocoEyeViewer) and viewer._handle.is_running()
    assert env.render() is None
    env.step(np.zeros(6, np.float32))
    n_tubes = sum(len(p) - 1 for p in cable_polylines(env.plant, env.state_vector[:4]))
    assert viewer._handle.user_scn.ngeom >= n_tubes + 6 + 2  # tubes, labels, gaze, target
    env.close()
    assert env._renderer is None and viewer._handle is None


# -- the OpenGL backend ----------------------------------------------------------------------
@pytest.fixture
def fresh_choice(monkeypatch):
    """select_gl_backend as in a process that has not imported mujoco yet; environment restored."""
    monkeypatch.setattr(M, "_choice", None)
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(M.sys, "platform", "linux")
    for var in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(M, "find_spec", lambda name: object(), raising=False)
    return monkeypatch


def test_headless_backend_is_the_first_that_works(fresh_choice):
    tried = []
    fresh_choice.setattr(M, "_probe", lambda b: tried.append(b) or b == "osmesa")
    assert M.select_gl_backend()[0] == "osmesa"
    assert tried == ["egl", "osmesa"] and os.environ["MUJOCO_GL"] == "osmesa"
    tried.clear()
    assert M.select_gl_backend()[0] == "osmesa" and tried == []  # once per process


def test_no_working_backend_sets_nothing(fresh_choice):
    fresh_choice.setattr(M, "_probe", lambda b: False)
    backend, how = M.select_gl_backend()
    assert backend is None and "none of ('egl', 'osmesa')" in how
    assert "MUJOCO_GL" not in os.environ


def test_user_backend_and_display_are_left_alone(fresh_choice):
    def never(b):
        raise AssertionError("probed")

    fresh_choice.setattr(M, "_probe", never)
    fresh_choice.setenv("MUJOCO_GL", "osmesa")
    assert M.select_gl_backend() == ("osmesa", "MUJOCO_GL='osmesa' set by the user")
    fresh_choice.setattr(M, "_choice", None)
    fresh_choice.delenv("MUJOCO_GL")
    fresh_choice.setenv("DISPLAY", ":0")
    assert M.select_gl_backend()[0] is None and "MUJOCO_GL" not in os.environ
