"""Offscreen rendering of MuJoCo scenes: OpenGL backend selection, renderer, one frame.

The ``render_tensegrity`` command (a strip of the tensegrity rolling under the scripted gait)
is :mod:`aedist_ros.sim.render_gait`; this module imports no env (``TensegrityEnv.render``
uses it), so the two form no import cycle.

MuJoCo renders offscreen through an OpenGL backend chosen by the ``MUJOCO_GL`` environment
variable when ``mujoco`` is first imported. ``render_gait.main`` probes the candidates in a
subprocess each (``egl`` then ``osmesa`` by default, or ``--gl-backends``; an already-set
``MUJOCO_GL`` is tried first), sets the first that works and only then imports MuJoCo. Where
none works it exits with code 2 and a message naming the backends tried and the Debian/Ubuntu
packages to install:

* EGL (GPU driver, or Mesa's software rasteriser): ``libegl1 libegl-mesa0 libgl1-mesa-dri``
* OSMesa (software, no GPU): ``libosmesa6``

The Python side (``PyOpenGL``) comes with the ``mujoco`` wheel.

Inclines are simulated by tilting gravity over a level floor (see
:mod:`aedist_ros.sim.tensegrity`); for the picture the scene is turned back so that gravity
points down the image and the floor appears as the slope it stands for.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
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
