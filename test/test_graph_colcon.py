"""``colcon build`` of the package (from a temporary copy) and ``ros2 run``-style lookup of
every console script through the ament index, run under the pip rclpy."""
import ast
import os
import shutil
import subprocess
import sys

import pytest

import graph_utils as G

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = "aedist_ros"
COLCON = os.path.join(os.path.dirname(sys.executable), "colcon")
_IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "__pycache__",
                                 "*.egg-info", ".pytest_cache", "runs", "bags", "*.pyc",
                                 "test", "benchmarks")

pytestmark = pytest.mark.skipif(
    not os.path.isfile(COLCON),
    reason=f"colcon is not installed in this environment ({COLCON} missing; "
           "pip install colcon-common-extensions)")


def console_scripts():
    """Names of the console scripts declared in setup.py (CONSOLE_SCRIPTS, read by ast)."""
    tree = ast.parse(open(os.path.join(ROOT, "setup.py")).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                getattr(t, "id", None) == "CONSOLE_SCRIPTS" for t in node.targets):
            return [ast.literal_eval(e).split("=")[0].strip() for e in node.value.elts]
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """Build a copy of the package with colcon; returns (install prefix of the package,
    environment as after sourcing install/setup.bash)."""
    tmp = tmp_path_factory.mktemp("colcon")
    before = {n: os.path.exists(os.path.join(ROOT, n)) for n in ("build", "install", "log")}
    src = tmp / "src" / PKG
    shutil.copytree(ROOT, src, ignore=_IGNORE)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    cmd = [COLCON, "--log-base", str(tmp / "log"), "build", "--base-paths", str(tmp / "src"),
           "--build-base", str(tmp / "build"), "--install-base", str(tmp / "install"),
           "--packages-select", PKG, "--event-handlers", "console_direct-"]
    out = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    after = {n: os.path.exists(os.path.join(ROOT, n)) for n in before}
    assert after == before, "colcon wrote build/, install/ or log/ into the repository"
    prefix = tmp / "install" / PKG
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / \
        "site-packages"
    assert site.is_dir(), f"no {site}"
    run_env = G.ros_env(AMENT_PREFIX_PATH=f"{prefix}{os.pathsep}{sys.prefix}",
                        PYTHONPATH=str(site))
    return prefix, run_env


def test_ament_index_finds_every_executable(colcon_install):
    prefix, env = colcon_install
    code = ("import ament_index_python as a; print(a.get_package_prefix('aedist_ros')); "
            "print(a.get_package_share_directory('aedist_ros'))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    found_prefix, share = out.stdout.split()
    assert os.path.samefile(found_prefix, prefix)
    names = console_scripts()
    assert {"recorder_node", "replay_bag", "watch_scores"} <= set(names)
    missing = [n for n in names if not os.access(os.path.join(found_prefix, "lib", PKG, n),
                                                 os.X_OK)]
    assert not missing, f"not installed as executables under lib/{PKG}: {missing}"
    assert os.path.isfile(os.path.join(share, "package.xml"))
    for sub in ("mjcf", "params", "launch"):
        here = [f for f in os.listdir(os.path.join(ROOT, sub))
                if not f.startswith(".") and f != "__pycache__"]   # a local byte-code cache
        if here:   # setup.py installs only what exists (an empty folder installs nothing)
            assert os.path.isdir(os.path.join(share, sub)), f"share/{PKG}/{sub} missing"
            assert set(here) <= set(os.listdir(os.path.join(share, sub)))
    assert os.path.isfile(os.path.join(share, "params", "graph_tensegrity.yaml"))


def test_installed_executables_run_under_pip_rclpy(colcon_install, tmp_path):
    prefix, env = colcon_install
    lib = prefix / "lib" / PKG
    out = subprocess.run([str(lib / "watch_scores"), "--help"], env=env, capture_output=True,
                         text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 0 and "usage: watch_scores" in out.stdout, out.stderr
    where = subprocess.run([sys.executable, "-c", "import aedist_ros; print(aedist_ros.__file__)"],
                           env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert str(prefix) in where.stdout, where.stdout + where.stderr   # the installed copy
    bad = tmp_path / "full"
    bad.mkdir()
    (bad / "x").write_text("x")
    out = subprocess.run([str(lib / "recorder_node"), "--ros-args", "-p", f"output:={bad}"],
                         env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "invalid configuration" in out.stderr and "not empty" in out.stderr
