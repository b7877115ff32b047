"""The optional ``mujoco`` package, imported with an OpenGL backend that can render here.

MuJoCo fixes its OpenGL backend when it is first imported, from the environment variable
``MUJOCO_GL`` (unset: GLFW, which needs a display). :func:`import_mujoco` is how eye_gym imports
it (the 3-D renderer of :mod:`eye_gym.envs.render_mujoco` and :class:`eye_gym.plant.mjcf.MujocoEye`
alike), after :func:`select_gl_backend`:

* ``MUJOCO_GL`` set by the user: used as it is;
* else, on Linux without a display (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set): each of
  ``egl`` and ``osmesa`` in turn is tried in a short child process (about 0.3 s, once per
  process) and the first that creates a GL context is written to ``os.environ["MUJOCO_GL"]``,
  so MuJoCo and any child process see it (MuJoCo then sets ``PYOPENGL_PLATFORM`` to the same
  value, for PyOpenGL, when that is unset); none works: nothing is set;
* else (a display, or macOS/Windows): MuJoCo's own default.

Once ``mujoco`` has been imported (by eye_gym or by anyone), nothing is changed: the backend of
that import stays.
"""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.util import find_spec

GL_ENV = "MUJOCO_GL"
HEADLESS_BACKENDS = ("egl", "osmesa")
PROBE_TIMEOUT_S = 30.0
# a GL context of the backend in MUJOCO_GL, made current and freed: the whole probe
_PROBE = ("import mujoco\n"
          "c = mujoco.GLContext(8, 8)\n"
          "c.make_current()\n"
          "c.free()\n")

_choice: tuple[str | None, str] | None = None


def has_display() -> bool:
    """Whether a window can be opened: a display on Linux (``DISPLAY`` or ``WAYLAND_DISPLAY``);
    assumed on macOS and Windows."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _probe(backend: str) -> bool:
    """Whether ``backend`` creates a GL context, tried in a child process (a failing backend
    cannot be undone in this one)."""
    env = dict(os.environ, **{GL_ENV: backend})
    env.pop("PYOPENGL_PLATFORM", None)  # MuJoCo sets it to match the backend
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                           timeout=PROBE_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return False
    return r.returncode == 0


def select_gl_backend() -> tuple[str | None, str]:
    """(backend, how it was chosen): the value of ``MUJOCO_GL`` that MuJoCo uses (None: its
    default) and a phrase for messages; sets ``MUJOCO_GL`` where the module docstring says.
    Decided once per process."""
    global _choice
    if _choice is not None:
        return _choice
    user = os.environ.get(GL_ENV)
    if "mujoco" in sys.modules:
        _choice = (user or None, f"{GL_ENV}={user!r} when mujoco was first imported"
                   if user else f"{GL_ENV} unset when mujoco was first imported")
    elif user:
        _choice = (user, f"{GL_ENV}={user!r} set by the user")
    elif has_display():
        _choice = (None, f"{GL_ENV} unset, MuJoCo's default (a display is present)")
    else:
        if find_spec("mujoco") is None:
            return None, "mujoco not installed"  # not cached: it may be installed later
        for backend in HEADLESS_BACKENDS:
            if _probe(backend):
                os.environ[GL_ENV] = backend
                _choice = (backend, f"{GL_ENV}={backend!r} chosen by eye_gym (no display; the "
                           f"first of {HEADLESS_BACKENDS} that creates a GL context)")
                break
        else:
            _choice = (None, f"no display and none of {HEADLESS_BACKENDS} creates a GL context")
    return _choice


def import_mujoco():
    """``import mujoco`` after :func:`select_gl_backend` (ImportError without the package)."""
    select_gl_backend()
    import mujoco

    return mujoco
