"""Gymnasium's convention for third-party envs: ``import aedist_ros`` registers the ids (in
either import order) and stays cheap (no gymnasium, numpy, torch or MuJoCo imported)."""
import json
import subprocess
import sys

import pytest

from aedist_ros.gym_ids import GYM_IDS

HEAVY = ("gymnasium", "numpy", "torch", "mujoco", "rclpy")


def _run(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_aedist_ros_is_cheap():
    got = _run("import sys, json, aedist_ros\n"
               f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    assert got == []


@pytest.mark.parametrize("first", ["aedist_ros", "gymnasium"])
def test_gym_make_works_after_import_aedist_ros(first):
    second = "gymnasium" if first == "aedist_ros" else "aedist_ros"
    got = _run(f"import json, {first}, {second}\n"
               "import gymnasium as gym\n"
               "env = gym.make('aedist_ros/PointGoal-v0')\n"
               "obs, _ = env.reset(seed=0)\n"
               "ids = sorted(i for i in gym.registry if i.startswith('aedist_ros/'))\n"
               "print(json.dumps({'ids': ids, 'obs': len(obs), "
               "'ant': gym.spec('aedist_ros/Ant-v0').entry_point}))")
    assert got["ids"] == sorted(GYM_IDS)
    assert got["obs"] > 0 and got["ant"] == "aedist_ros.sim.ant:AntEnv"


def test_gym_make_ant_after_import_aedist_ros():
    got = _run("import json, aedist_ros, gymnasium as gym\n"
               "env = gym.make('aedist_ros/Ant-v0')\n"
               "obs, _ = env.reset(seed=0)\n"
               "print(json.dumps({'obs': len(obs)}))")
    assert got["obs"] == 29


def test_registration_is_idempotent_with_aedist_ros_sim():
    got = _run("import json, gymnasium as gym, aedist_ros, aedist_ros.sim\n"
               "aedist_ros.sim.register_envs()\n"
               "print(json.dumps(sorted(i for i in gym.registry if "
               "i.startswith('aedist_ros/'))))")
    assert got == sorted(GYM_IDS)
