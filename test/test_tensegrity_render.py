"""Offscreen rendering (``render_tensegrity``): the no-OpenGL exit path and, where a backend
exists, a real PNG strip."""
import functools
import os
import subprocess
import sys

import numpy as np
import pytest

from aedist_ros.sim import render, render_gait


def _run_cli(args, extra_env=None, timeout=240):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    env.update(extra_env or {})
    return subprocess.run([sys.executable, "-m", "aedist_ros.sim.render_gait", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_no_gl_backend_exits_2_naming_backends_and_packages(tmp_path):
    # GLFW needs a display; with none it cannot work here: the forced unavailable backend
    res = _run_cli(["--gl-backends", "glfw", "-o", str(tmp_path / "x.png")])
    assert res.returncode == render.EXIT_NO_GL, res.stderr
    assert "MUJOCO_GL=glfw" in res.stderr
    assert "apt-get install -y" in res.stderr and "libosmesa6" in res.stderr
    assert not (tmp_path / "x.png").exists()


def test_select_backend_raises_for_unknown_backend():
    with pytest.raises(render.NoGLBackend, match="MUJOCO_GL=nosuchgl"):
        render.select_backend(["nosuchgl"])


def test_bad_arguments_exit_2(tmp_path):
    res = _run_cli(["--frames", "0", "-o", str(tmp_path / "x.png")])
    assert res.returncode == 2 and "--frames" in res.stderr


@functools.lru_cache(maxsize=None)
def _working_backend():
    for b in render.DEFAULT_BACKENDS:
        if render.probe_backend(b) is None:
            return b
    return None


def test_png_strip_and_gif(tmp_path):
    backend = _working_backend()
    if backend is None:
        pytest.skip("no OpenGL backend here (apt-get install -y libosmesa6)")
    png, gif = tmp_path / "strip.png", tmp_path / "roll.gif"
    res = _run_cli(["-o", str(png), "--gif", str(gif), "--gif-fps", "4", "--seconds", "1",
                    "--frames", "3", "--width", "64", "--height", "48", "--incline", "10"])
    assert res.returncode == 0, res.stderr
    assert f'"gl_backend": "{backend}"' in res.stdout
    from PIL import Image
    img = np.asarray(Image.open(png))
    assert img.shape[:2] == (48, 3 * 64 + 2 * 4)
    assert img.std() > 10  # not a blank frame
    frames = Image.open(gif)
    assert frames.n_frames == 5  # t = 0, 0.25, ..., 1 s


_ENV_RENDER = ("import numpy as np\n"
               "from aedist_ros.sim.tensegrity import TensegrityEnv, make_task\n"
               "env = TensegrityEnv(task=make_task(10.0), render_mode='rgb_array')\n"
               "env.reset(seed=0)\n"
               "try:\n"
               "    img = env.render()\n"
               "except RuntimeError as exc:\n"
               "    print('ERR', exc)\n"
               "    raise SystemExit(3)\n"
               "print('SHAPE', img.shape, img.dtype, int(img.std() > 5))\n")


def _env_render(backend):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    env["MUJOCO_GL"] = backend
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.run([sys.executable, "-c", _ENV_RENDER], env=env, capture_output=True,
                          text=True, timeout=240)


def test_env_render_without_gl_raises_a_clear_error():
    res = _env_render("glfw")
    assert res.returncode == 3, res.stderr
    assert "OpenGL backend" in res.stdout and "MUJOCO_GL=egl" in res.stdout


def test_env_render_rgb_array():
    backend = _working_backend()
    if backend is None:
        pytest.skip("no OpenGL backend here (apt-get install -y libosmesa6)")
    res = _env_render(backend)
    assert res.returncode == 0, res.stderr + res.stdout
    assert "SHAPE (480, 480, 3) uint8 1" in res.stdout


def test_main_in_a_process_that_already_imported_mujoco(tmp_path):
    """mujoco is imported here without a GL backend: main renders in a fresh interpreter."""
    import mujoco  # noqa: F401
    if _working_backend() is None:
        pytest.skip("no OpenGL backend here (apt-get install -y libosmesa6)")
    png = tmp_path / "s.png"
    assert render_gait.main(["-o", str(png), "--seconds", "0.5", "--frames", "2", "--width",
                             "32", "--height", "32"]) == 0
    assert png.is_file()


def _gait_checkpoint(tmp_path):
    import torch
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.gait_policy import make_policy
    kw = {"control": "landing", "episode_seconds": 30.0}
    torch.manual_seed(0)
    path = tmp_path / "gait.safetensors"
    save_checkpoint(path, make_policy("gait_residual", 45, 50, (8,), "tanh", 0.1, kw),
                    {"family": "tensegrity_incline", "env_kwargs": kw})
    return str(path)


def test_png_strip_of_a_policy_checkpoint(tmp_path):
    backend = _working_backend()
    if backend is None:
        pytest.skip("no OpenGL backend here (apt-get install -y libosmesa6)")
    png = tmp_path / "climb.png"
    ckpt = _gait_checkpoint(tmp_path)
    res = _run_cli(["-o", str(png), "--checkpoint", ckpt, "--seconds", "1.5", "--frames", "3",
                    "--width", "64", "--height", "48", "--incline", "20"])
    assert res.returncode == 0, res.stderr
    assert f'"policy": "{ckpt}"' in res.stdout
    from PIL import Image
    img = np.asarray(Image.open(png))
    assert img.shape[:2] == (48, 3 * 64 + 2 * 4) and img.std() > 10


def test_policy_strip_of_a_bad_checkpoint_exits_2(tmp_path):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    res = _run_cli(["-o", str(tmp_path / "x.png"), "--checkpoint", str(bad)])
    if res.returncode == render.EXIT_NO_GL and "MUJOCO_GL" in res.stderr:
        pytest.skip("no OpenGL backend here")
    assert res.returncode == 2 and "--checkpoint" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x.png").exists()
