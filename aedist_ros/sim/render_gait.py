"""``render_tensegrity``: the tensegrity rolling under the scripted gait, rendered offscreen.

``main`` writes a PNG strip (several frames side by side) and optionally a GIF (written with
Pillow, which matplotlib already depends on). The OpenGL backend is chosen as
:mod:`aedist_ros.sim.render` describes; without a working one it exits 2 naming the backends
tried and the packages to install.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

from aedist_ros.sim.render import (EXIT_NO_GL, NoGLBackend, _gl_env, make_renderer,
                                   render_frame, select_backend)


def render_rollout(incline_deg: float = 0.0, seconds: float = 10.0, frames: int = 6,
                   width: int = 320, height: int = 320, seed: int = 0,
                   gif_fps: int = 0, checkpoint: Optional[str] = None) -> tuple[Any, list]:
    """Roll the robot with the open-loop gait (or ``checkpoint``'s policy under landing
    control, deterministic mean action); return (strip image, GIF frames).

    ``frames`` snapshots at equal intervals from t = 0 to ``seconds`` form the strip; with
    ``gif_fps`` > 0 a frame every ``1 / gif_fps`` s is kept for a GIF as well.
    """
    import numpy as np
    env, drive = _driver(incline_deg, seconds, seed, checkpoint)
    try:
        n = int(math.ceil(seconds / env.dt - 1e-9))
        # first pass: the path of the centre of mass, to aim a fixed camera at its middle
        path = []
        drive(lambda t: path.append(env.com()), n, first=True)
        path = np.array(path)
        lookat = 0.5 * (path.min(axis=0) + path.max(axis=0))
        lookat[2] = path[0, 2]
        span = float(np.ptp(path[:, :2], axis=0).max())
        # second pass (same seed and actions, so the same motion): the frames
        renderer, cam = make_renderer(env.physics.model, width, height)
        cam.distance = max(cam.distance, 1.1 * span + 3.0)
        ticks = len(path) - 1
        strip_at = {int(round(k * ticks / max(frames - 1, 1))) for k in range(frames)}
        gif_every = max(1, int(round(1.0 / (gif_fps * env.dt)))) if gif_fps > 0 else 0
        shots, gif = [], []

        def shoot(t: int) -> None:
            want_gif = gif_every and t % gif_every == 0
            if t in strip_at or want_gif:
                img = render_frame(renderer, cam, env.physics.data, incline_deg, 0.0,
                                   lookat=lookat, start_marker=path[0, :2])
                if t in strip_at:
                    shots.append(img)
                if want_gif:
                    gif.append(img)
        drive(shoot, n, first=True)
        renderer.close()
    finally:
        env.close()
    sep = np.full((height, 4, 3), 255, dtype=np.uint8)
    parts = []
    for k, img in enumerate(shots):
        parts += [img] + ([sep] if k < len(shots) - 1 else [])
    return np.concatenate(parts, axis=1), gif


def _driver(incline_deg: float, seconds: float, seed: int, checkpoint: Optional[str]):
    """(env, drive): ``drive(tick, n, first=False)`` resets the env with ``seed`` and advances
    it ``n`` control ticks (or to the end of the policy's episode), calling ``tick(t)`` after
    tick t = 1, 2, ... (and for t = 0 after the reset when ``first``)."""
    import numpy as np
    from aedist_ros.sim.tensegrity import make_task
    task = make_task(incline_deg, 0.0)
    if checkpoint is None:
        from aedist_ros.sim.gait import OpenLoopGait
        from aedist_ros.sim.tensegrity import TensegrityEnv
        env = TensegrityEnv(task=task, seed=seed, horizon=10 ** 9)
        gait = OpenLoopGait(env.layout.cables, env.dt)

        def drive(tick, n, first=False):
            env.reset(seed=seed)
            if first:
                tick(0)
            for t in range(n):
                env.step(gait.action(t))
                tick(t + 1)
        return env, drive
    from aedist_ros.learn.evaluate import load_policy
    from aedist_ros.sim.tensegrity_locomotion import TensegrityLocomotionEnv
    env = TensegrityLocomotionEnv(task=task, seed=seed, control="landing",
                                  episode_seconds=seconds)
    policy, _ = load_policy(checkpoint, env)
    params = policy.params()
    rng = np.random.default_rng(0)     # unused by the mean action; act() takes one

    def drive(tick, n, first=False):
        count = [0]

        def on_tick():
            count[0] += 1
            tick(count[0])
        obs, _ = env.reset(seed=seed)
        if first:
            tick(0)
        env.on_tick = on_tick
        try:
            for _ in range(n):
                a = policy.act(obs, params, deterministic=True, generator=rng)
                obs, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    break
        finally:
            env.on_tick = None
    return env, drive


def _run(args: argparse.Namespace) -> dict:
    from PIL import Image
    strip, gif = render_rollout(args.incline, args.seconds, args.frames, args.width,
                                args.height, args.seed, args.gif_fps if args.gif else 0,
                                args.checkpoint)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(strip).save(out)
    result = {"png": str(out), "png_shape": list(strip.shape), "frames": args.frames,
              "incline_deg": args.incline, "seconds": args.seconds,
              "policy": args.checkpoint or "scripted gait"}
    if args.gif:
        gpath = Path(args.gif)
        gpath.parent.mkdir(parents=True, exist_ok=True)
        imgs = [Image.fromarray(f) for f in gif]
        imgs[0].save(gpath, save_all=True, append_images=imgs[1:],
                     duration=int(round(1000 / args.gif_fps)), loop=0)
        result.update(gif=str(gpath), gif_frames=len(imgs))
    return result


def main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI (``render_tensegrity``): PNG strip (and optional GIF) of the gait, offscreen."""
    parser = argparse.ArgumentParser(
        prog="render_tensegrity",
        description="Render the 6-bar tensegrity rolling under the scripted gait, offscreen, "
                    "into a PNG strip of frames side by side (and optionally a GIF).")
    parser.add_argument("--output", "-o", default="tensegrity_strip.png",
                        help="PNG strip path (default tensegrity_strip.png)")
    parser.add_argument("--gif", default=None, help="also write an animated GIF here")
    parser.add_argument("--gif-fps", type=int, default=10, help="GIF frame rate (default 10)")
    parser.add_argument("--incline", type=float, default=0.0,
                        help="incline in degrees, uphill along the travel direction (default 0)")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="simulated seconds (default 10)")
    parser.add_argument("--frames", type=int, default=6, help="frames in the strip (default 6)")
    parser.add_argument("--width", type=int, default=320, help="frame width in pixels")
    parser.add_argument("--height", type=int, default=320, help="frame height in pixels")
    parser.add_argument("--seed", type=int, default=0, help="reset-noise seed (default 0)")
    parser.add_argument("--checkpoint", default=None,
                        help="roll this gait-residual policy checkpoint (landing control, mean "
                             "action) instead of the scripted gait")
    parser.add_argument("--gl-backends", default=None,
                        help="comma-separated MUJOCO_GL backends to try in order "
                             "(default: $MUJOCO_GL if set, then egl, osmesa)")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.width < 16 or args.height < 16 or args.gif_fps < 1 \
            or not args.seconds > 0:
        parser.error("--frames must be >= 1, --width/--height >= 16, --gif-fps >= 1 and "
                     "--seconds > 0")
    cands = None
    if args.gl_backends:
        cands = [b.strip().lower() for b in args.gl_backends.split(",") if b.strip()]
    try:
        backend = select_backend(cands)
    except NoGLBackend as exc:
        print(f"render_tensegrity: {exc}", file=sys.stderr)
        return EXIT_NO_GL
    if "mujoco" in sys.modules and os.environ.get("MUJOCO_GL", "").lower() != backend:
        # mujoco was imported with another backend: render in a fresh interpreter instead
        argv = list(sys.argv[1:] if argv is None else argv)
        argv = [a for a in argv if not a.startswith("--gl-backends")]
        res = subprocess.run([sys.executable, "-m", "aedist_ros.sim.render_gait", *argv,
                              f"--gl-backends={backend}"], env=_gl_env(backend))
        return res.returncode
    os.environ.update({k: v for k, v in _gl_env(backend).items()
                       if k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")})
    if backend not in ("egl", "osmesa"):
        os.environ.pop("PYOPENGL_PLATFORM", None)
    try:
        result = _run(args)
    except ValueError as exc:
        parser.error(str(exc))
    result["gl_backend"] = backend
    print(json.dumps(result))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
