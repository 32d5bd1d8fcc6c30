"""Offscreen rendering of the tensegrity rolling under the scripted gait (``render_tensegrity``).

``main`` writes a PNG strip (several frames side by side) and optionally a GIF (written with
Pillow, which matplotlib already depends on).

MuJoCo renders offscreen through an OpenGL backend chosen by the ``MUJOCO_GL`` environment
variable when ``mujoco`` is first imported. ``main`` probes the candidates in a subprocess each
(``egl`` then ``osmesa`` by default, or ``--gl-backends``; an already-set ``MUJOCO_GL`` is tried
first), sets the first that works and only then imports MuJoCo. Where none works it exits with
code 2 and a message naming the backends tried and the Debian/Ubuntu packages to install:

* EGL (GPU driver, or Mesa's software rasteriser): ``libegl1 libegl-mesa0 libgl1-mesa-dri``
* OSMesa (software, no GPU): ``libosmesa6``

The Python side (``PyOpenGL``) comes with the ``mujoco`` wheel.

Inclines are simulated by tilting gravity over a level floor (see
:mod:`aedist_ros.sim.tensegrity`); for the picture the scene is turned back so that gravity
points down the image and the floor appears as the slope it stands for.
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

#: Backends probed, in order, when neither --gl-backends nor MUJOCO_GL says otherwise.
DEFAULT_BACKENDS = ("egl", "osmesa")
#: apt packages that provide each backend's native library (Debian 12 / Ubuntu names).
APT_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6",
                "glfw": "libglfw3 (and an X display)", "glx": "libgl1 libglx-mesa0 "
                "(and an X display)"}
#: Exit status when no OpenGL backend works.
EXIT_NO_GL = 2

_PROBE = ("import mujoco\n"
          "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
          "</worldbody></mujoco>')\n"
          "r = mujoco.Renderer(m, 16, 16)\n"
          "d = mujoco.MjData(m)\n"
          "mujoco.mj_forward(m, d)\n"
          "r.update_scene(d)\n"
          "r.render()\n"
          "r.close()\n")


class NoGLBackend(RuntimeError):
    """No OpenGL backend could create a MuJoCo offscreen context."""


def _gl_env(backend: str) -> dict[str, str]:
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        env["PYOPENGL_PLATFORM"] = backend
    else:
        env.pop("PYOPENGL_PLATFORM", None)
    return env


def probe_backend(backend: str, timeout: float = 120.0) -> Optional[str]:
    """None if ``MUJOCO_GL=backend`` renders in a fresh interpreter, else the error's last line."""
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=_gl_env(backend),
                             capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout:g} s"
    if res.returncode == 0:
        return None
    lines = [ln for ln in (res.stderr or res.stdout).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {res.returncode}"


def select_backend(candidates: Optional[Sequence[str]] = None) -> str:
    """The first working backend of ``candidates`` (default: $MUJOCO_GL, then egl, osmesa).

    Raises :class:`NoGLBackend` naming every backend tried, its error and the apt packages.
    """
    if candidates is None:
        candidates = list(DEFAULT_BACKENDS)
        env_gl = os.environ.get("MUJOCO_GL", "").strip().lower()
        if env_gl:
            candidates = [env_gl] + [c for c in candidates if c != env_gl]
    errors = {}
    for b in candidates:
        err = probe_backend(b)
        if err is None:
            return b
        errors[b] = err
    tried = "; ".join(f"MUJOCO_GL={b}: {e}" for b, e in errors.items())
    pkgs = "; ".join(f"{b}: apt-get install -y {APT_PACKAGES.get(b, '?')}" for b in errors)
    raise NoGLBackend(f"no OpenGL backend for MuJoCo offscreen rendering works (tried {tried}). "
                      f"Install one (Debian/Ubuntu): {pkgs}; OSMesa needs no GPU "
                      f"(apt-get install -y {APT_PACKAGES['osmesa']}).")


# -- drawing ---------------------------------------------------------------------------------
def make_renderer(model: Any, width: int = 480, height: int = 480):
    """A ``mujoco.Renderer`` and a free camera for the robot; RuntimeError without OpenGL."""
    import mujoco
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # mujoco.FatalError / ImportError when no GL context can be made
        raise RuntimeError(
            f"cannot create a MuJoCo renderer ({exc}); rendering needs an OpenGL backend: set "
            "MUJOCO_GL=egl or MUJOCO_GL=osmesa before importing mujoco (apt-get install -y "
            f"{APT_PACKAGES['osmesa']} for OSMesa), or run render_tensegrity, which picks one"
        ) from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 4.5, -15.0, 90.0
    return renderer, cam


def _display_rotation(incline_deg: float, heading_deg: float):
    """Rotation that turns the tilted-gravity world so gravity points straight down."""
    import numpy as np
    i, h = math.radians(incline_deg), math.radians(heading_deg)
    axis = np.array([-math.sin(h), math.cos(h), 0.0])  # lateral axis
    c, s = math.cos(-i), math.sin(-i)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)  # Rodrigues


def render_frame(renderer: Any, camera: Any, data: Any, incline_deg: float = 0.0,
                 heading_deg: float = 0.0, azimuth_from_heading: float = 90.0,
                 lookat: Optional[Sequence[float]] = None,
                 start_marker: Optional[Sequence[float]] = None):
    """Render ``data``; the slope is shown tilted (gravity points down the image).

    The camera looks at ``lookat`` (default: the robot's centre of mass) across the direction of
    travel (``azimuth_from_heading`` degrees from the heading; 90 = travel runs left to right).
    ``start_marker`` (x, y) draws a red line on the ground across the path there.
    """
    import mujoco
    import numpy as np
    pivot = np.asarray(data.subtree_com[0] if lookat is None else lookat, dtype=float).copy()
    camera.lookat[:] = pivot
    camera.azimuth = heading_deg + azimuth_from_heading
    renderer.update_scene(data, camera=camera)
    scn = renderer.scene
    if start_marker is not None and scn.ngeom < scn.maxgeom:
        h = math.radians(heading_deg)
        mat = np.array([[math.cos(h), -math.sin(h), 0], [math.sin(h), math.cos(h), 0],
                        [0, 0, 1.0]])
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], int(mujoco.mjtGeom.mjGEOM_BOX),
                            np.array([0.015, 1.2, 0.002]),
                            np.array([start_marker[0], start_marker[1], 0.002]),
                            mat.reshape(-1), np.array([0.85, 0.1, 0.1, 1.0], dtype=np.float32))
        scn.ngeom += 1
    if incline_deg:
        rot = _display_rotation(incline_deg, heading_deg)
        for g in range(scn.ngeom):
            geom = scn.geoms[g]
            geom.pos[:] = rot @ (np.asarray(geom.pos) - pivot) + pivot
            geom.mat[:] = rot @ np.asarray(geom.mat).reshape(3, 3)
    return renderer.render()


def render_rollout(incline_deg: float = 0.0, seconds: float = 10.0, frames: int = 6,
                   width: int = 320, height: int = 320, seed: int = 0,
                   gif_fps: int = 0) -> tuple[Any, list]:
    """Roll the robot with the open-loop gait; return (strip image, GIF frames).

    ``frames`` snapshots at equal intervals from t = 0 to ``seconds`` form the strip; with
    ``gif_fps`` > 0 a frame every ``1 / gif_fps`` s is kept for a GIF as well.
    """
    import numpy as np
    from aedist_ros.sim.gait import OpenLoopGait
    from aedist_ros.sim.tensegrity import TensegrityEnv, make_task
    env = TensegrityEnv(task=make_task(incline_deg, 0.0), seed=seed, horizon=10 ** 9)
    try:
        gait = OpenLoopGait(env.layout.cables, env.dt)
        n = int(math.ceil(seconds / env.dt - 1e-9))
        # first pass: the path of the centre of mass, to aim a fixed camera at its middle
        env.reset(seed=seed)
        path = [env.com()]
        for t in range(n):
            env.step(gait.action(t))
            path.append(env.com())
        path = np.array(path)
        lookat = 0.5 * (path.min(axis=0) + path.max(axis=0))
        lookat[2] = path[0, 2]
        span = float(np.ptp(path[:, :2], axis=0).max())
        # second pass (same seed and actions, so the same motion): the frames
        env.reset(seed=seed)
        renderer, cam = make_renderer(env.physics.model, width, height)
        cam.distance = max(cam.distance, 1.1 * span + 3.0)
        strip_at = {int(round(k * n / max(frames - 1, 1))) for k in range(frames)}
        gif_every = max(1, int(round(1.0 / (gif_fps * env.dt)))) if gif_fps > 0 else 0
        shots, gif = [], []
        for t in range(n + 1):
            want_strip = t in strip_at
            want_gif = gif_every and t % gif_every == 0
            if want_strip or want_gif:
                img = render_frame(renderer, cam, env.physics.data, incline_deg, 0.0,
                                   lookat=lookat, start_marker=path[0, :2])
                if want_strip:
                    shots.append(img)
                if want_gif:
                    gif.append(img)
            if t < n:
                env.step(gait.action(t))
        renderer.close()
    finally:
        env.close()
    sep = np.full((height, 4, 3), 255, dtype=np.uint8)
    parts = []
    for k, img in enumerate(shots):
        parts += [img] + ([sep] if k < len(shots) - 1 else [])
    return np.concatenate(parts, axis=1), gif


def _run(args: argparse.Namespace) -> dict:
    from PIL import Image
    strip, gif = render_rollout(args.incline, args.seconds, args.frames, args.width,
                                args.height, args.seed, args.gif_fps if args.gif else 0)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(strip).save(out)
    result = {"png": str(out), "png_shape": list(strip.shape), "frames": args.frames,
              "incline_deg": args.incline, "seconds": args.seconds}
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
        res = subprocess.run([sys.executable, "-m", "aedist_ros.sim.render", *argv,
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
