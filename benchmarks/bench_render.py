"""Frames per second of ``render()``: the MuJoCo 3-D view and the matplotlib fallback, same run.

    python benchmarks/bench_render.py [--frames N]

Times, on one saccade's frames (the wrapped plant, 22 deg rightward from primary: the eye's
orientation and tensions change every frame, as in an episode):

* ``MujocoEyeRenderer.draw`` at 480 x 480 (the env's frame) and 640 x 480: posing the scene,
  the per-frame geoms, MuJoCo's render and the pixel read-back;
* ``EyeRenderer.draw`` at 480 x 480, the matplotlib fallback (the anchor: the frame rate
  every machine gets);
* ``env.step`` + ``env.render()`` of ``BioEyeEnv(render_mode="rgb_array")`` (the whole loop).

It prints the OpenGL backend and renderer (a software rasteriser such as llvmpipe is far
slower than a GPU) and frames/s as the best of three rounds. Needs the optional ``mujoco``
package and an OpenGL context (``eye_gym._mujoco`` picks egl or osmesa headless).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eye_gym._mujoco import select_gl_backend
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.render import EyeRenderer
from eye_gym.envs.render_mujoco import MujocoEyeRenderer
from eye_gym.params import PlantParams


def saccade_frames(n: int) -> tuple[BioEyeEnv, list[tuple]]:
    """(env, n (quat, tension, goal) rows) of a pulse-step 22-deg saccade on the wrapped plant."""
    env = BioEyeEnv(plant_params=PlantParams(cable_path="wrapped"), control_dt_ms=1,
                    render_mode="rgb_array")
    goal = (22.0, 0.0)
    env.reset(seed=0, options={"goal": goal})
    rows = []
    for k in range(n):
        a = np.zeros(6, np.float32)
        a[[1, 3]] = (-0.8, 0.8) if k < 25 else (-0.3, 0.3)  # MR unwinds, LR winds on
        _, _, term, _, info = env.step(a)
        rows.append((info["quat"].copy(), info["tension"].copy(), goal))
        if term:
            env.reset(seed=k, options={"goal": goal})
    return env, rows


def fps(draw, rows, rounds: int = 3) -> float:
    """Best frames/s of ``rounds`` passes of ``draw`` over ``rows``."""
    draw(*rows[0])  # first frame: context, compile, caches
    best = np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for r in rows:
            draw(*r)
        best = min(best, time.perf_counter() - t)
    return len(rows) / best


def gl_renderer_name() -> str:
    try:
        from OpenGL import GL

        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as e:  # noqa: BLE001 - informative only
        return f"unknown ({type(e).__name__})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per round (default 60)")
    args = ap.parse_args()
    if args.frames < 1:
        ap.error(f"--frames must be >= 1, got {args.frames}")
    env, rows = saccade_frames(args.frames)
    print(f"OpenGL backend: {select_gl_backend()[1]}")
    out = {}
    for w, h in ((480, 480), (640, 480)):
        r = MujocoEyeRenderer(env.plant, w, h)
        if w == 480:
            print(f"GL renderer: {gl_renderer_name()}")
        out[f"MuJoCo {w}x{h}"] = fps(r.draw, rows)
        r.close()
    m = EyeRenderer(env.plant)
    out["matplotlib 480x480 (fallback)"] = fps(m.draw, rows)
    m.close()

    env.reset(seed=0, options={"goal": (22.0, 0.0)})
    step = np.zeros(6, np.float32)

    def env_frame(*_):
        _, _, term, _, _ = env.step(step)
        if term:
            env.reset(seed=0, options={"goal": (22.0, 0.0)})
        env.render()

    out["env.step + render() 480x480 (MuJoCo)"] = fps(env_frame, rows)
    env.close()
    for k, v in out.items():
        print(f"{k:40s} {v:8.1f} frames/s")


if __name__ == "__main__":
    main()
