"""Style gate (ament_flake8-like): flake8 at 99 columns over the package, tests, benchmarks."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_flake8_clean():
    res = subprocess.run([sys.executable, "-m", "flake8", "--max-line-length", "99",
                          "aedist_ros", "test", "benchmarks", "scripts", "launch", "setup.py"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
