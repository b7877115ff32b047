"""Regenerates the rendering examples: docs/render/saccades.mp4, docs/render_example.png and
docs/render/wrapped_example.png.

    python docs/render/make_video.py [--out docs/render] [--fps 10] [--wrapped-only]

The shipped PPO (``make_policy("ppo")``) and plant-sqp (``make_policy("plant-sqp")``) play the
same saccades through the episode runner (:func:`eye_gym.runner.run_saccade`, the evaluated
behaviour) in ``BioEyeEnv()`` (the default env, the straight plant they are scored on): 22 deg
rightward from primary, then an oblique one to (-15, 12) deg. Each control step (3 ms) becomes
one frame of :class:`eye_gym.envs.render_mujoco.MujocoEyeRenderer` at the env's 480 x 480 (the
frame ``env.render()`` returns for that state), PPO left and plant-sqp right, time-aligned
from the first command (the one that ends first holds its last frame), with 0.5 s of the
start and 1 s of the end held. At ``--fps 10`` a 3-ms step lasts 0.1 s: about 33x slower than
real time. Also writes docs/render_example.png, plant-sqp's frame at its peak speed in the
rightward saccade, and docs/render/wrapped_example.png, ``env.render()`` of the wrapped plant
with a slack cable (:func:`wrapped_example`).

Needs the optional ``mujoco`` package with an OpenGL context (headless: ``MUJOCO_GL=egl``, which
eye_gym picks where it works) and ``imageio`` with ``imageio-ffmpeg`` for the mp4 (H.264).
plant-sqp solves each saccade (about a minute each on 2 cores).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from eye_gym.agents.registry import make_policy
from eye_gym.envs import BioEyeEnv
from eye_gym.envs.render_mujoco import MujocoEyeRenderer
from eye_gym.params import CABLES, PlantParams
from eye_gym.runner import run_saccade

HERE = Path(__file__).resolve().parent
SACCADES = (((22.0, 0.0), "22 deg rightward from primary"),
            ((-15.0, 12.0), "oblique, up-left from primary"))
POLICIES = (("ppo", "PPO (shipped)"), ("plant-sqp", "plant-sqp (optimum)"))
HOLD_START_S, HOLD_END_S = 0.5, 1.0
HEADER_PX = 48  # 480 + 48: a multiple of 8 (H.264 macro blocks)


def episode_frames(renderer, env, record) -> list[np.ndarray]:
    """The start at rest and one frame per control step of ``record``."""
    states = [(record.start_quat, env.plant.tension(record.start_quat, record.u_hold))]
    states += list(zip(record.quat, record.tension, strict=True))
    return [renderer.draw(q, f, record.goal_azel) for q, f in states]


def header(width: int, texts: list[str], t_ms: float, title: str) -> np.ndarray:
    """A caption strip: each panel's policy and cost, the time and the saccade."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGB", (width, HEADER_PX), (24, 24, 28))
    d = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=15)
    except TypeError:  # Pillow < 10.1: one bitmap size
        font = ImageFont.load_default()
    panel = width // len(texts)
    for i, s in enumerate(texts):
        d.text((i * panel + 8, 4), s, fill=(235, 235, 235), font=font)
    d.text((8, 24), f"{title}    t = {t_ms:5.0f} ms after the first command", fill=(180, 200, 255),
           font=font)
    return np.asarray(img)


def wrapped_example(path: Path) -> None:
    """``env.render()`` of the wrapped plant (1-ms control) 3 ms into a leftward pulse from
    (10, 5) deg that winds MR on and unwinds LR fully: LR slack, dashed over the globe."""
    from PIL import Image

    env = BioEyeEnv(plant_params=PlantParams(cable_path="wrapped"), control_dt_ms=1,
                    render_mode="rgb_array")
    env.reset(seed=0, options={"goal": (-20.0, -10.0), "start": (10.0, 5.0)})
    a = np.zeros(6, np.float32)
    a[CABLES.index("MR")], a[CABLES.index("LR")] = 1.0, -1.0
    for _ in range(3):
        _, _, _, _, info = env.step(a)
    print(f"wrapped example: tensions {np.round(info['tension'], 2)} N")
    Image.fromarray(env.render()).save(path)
    env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="folder of saccades.mp4")
    ap.add_argument("--fps", type=int, default=10, help="frames per second (default 10)")
    ap.add_argument("--example", type=Path, default=HERE.parent / "render_example.png",
                    help="where to write the example frame")
    ap.add_argument("--wrapped-only", action="store_true",
                    help="only write the wrapped plant's example frame (no policies, no video)")
    args = ap.parse_args()
    if args.fps < 1:
        ap.error(f"--fps must be >= 1, got {args.fps}")
    import imageio.v2 as imageio
    from PIL import Image

    args.out.mkdir(parents=True, exist_ok=True)
    wrapped_example(args.out / "wrapped_example.png")
    if args.wrapped_only:
        return

    env = BioEyeEnv()
    renderer = MujocoEyeRenderer(env.plant, 480, 480)
    policies = [(make_policy(name), name, label) for name, label in POLICIES]
    video = []
    for goal, title in SACCADES:
        panels, texts = [], []
        for policy, name, label in policies:
            rec = run_saccade(env, policy, goal, "zero", policy_name=name)
            print(f"{name:10s} goal {goal}: J {rec.J:.4f}, T {rec.cost['T_ms']:.0f} ms, "
                  f"error {rec.info['gaze_error_deg']:.2f} deg, {rec.n_steps} steps")
            panels.append(episode_frames(renderer, env, rec))
            texts.append(f"{label}: J = {rec.J:.3f}, T = {rec.cost['T_ms']:.0f} ms")
            if name == "plant-sqp" and goal == SACCADES[0][0]:
                peak = int(np.argmax(np.linalg.norm(rec.omega, axis=1)))
                Image.fromarray(panels[-1][peak + 1]).save(args.example)
        n = max(len(p) for p in panels)
        dt = env.control_dt_ms
        for k in range(n):
            row = np.hstack([p[min(k, len(p) - 1)] for p in panels])
            frame = np.vstack([header(row.shape[1], texts, k * dt, title), row])
            reps = (round(HOLD_START_S * args.fps) if k == 0 else
                    round(HOLD_END_S * args.fps) if k == n - 1 else 1)
            video.extend([frame] * max(1, reps))
    renderer.close()
    env.close()
    path = args.out / "saccades.mp4"
    imageio.mimwrite(path, video, fps=args.fps, codec="libx264", quality=7,
                     macro_block_size=8, pixelformat="yuv420p")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, {len(video)} frames) and "
          f"{args.example}")


if __name__ == "__main__":
    main()
