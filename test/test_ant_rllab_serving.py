"""A checkpoint trained under one Ant convention is refused by a sim of the other (exit 2)."""
from __future__ import annotations

import yaml
from graph_utils import run_exe

from aedist_ros.learn.checkpoint import save_checkpoint
from aedist_ros.learn.policy import GaussianMLPPolicy


def _ckpt(tmp_path, family, obs_dim):
    path = tmp_path / f"{family}.safetensors"
    save_checkpoint(path, GaussianMLPPolicy(obs_dim, 8, (4,)), {"family": family})
    return str(path)


def _error_lines(res):
    return [ln for ln in (res.stdout + res.stderr).splitlines() if "convention" in ln]


def test_policy_node_refuses_the_other_convention(tmp_path):
    ckpt = _ckpt(tmp_path, "ant_direction_rllab", 125)
    res = run_exe("policy_node", "--ros-args", "-p", f"checkpoint:={ckpt}",
                  "-p", "convention:=project", timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = _error_lines(res)
    assert len(lines) == 1 and "rllab Ant convention" in lines[0] \
        and "the project Ant convention" in lines[0], lines
    assert "Traceback" not in res.stderr
    res = run_exe("policy_node", "--ros-args", "-p", f"checkpoint:={ckpt}",
                  "-p", "convention:=torque", timeout=60)
    assert res.returncode == 2 and "project, rllab" in res.stdout + res.stderr


def test_bringup_refuses_the_other_convention(tmp_path):
    ckpt = _ckpt(tmp_path, "ant_direction", 29)
    params = tmp_path / "graph.yaml"
    params.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {
        "task_ids": ["fwd", "bwd"],
        "task_specs": ["ant_direction:direction=1,convention=rllab",
                       "ant_direction_rllab:direction=-1"]}}}))
    res = run_exe("bringup", "--params", str(params), "--checkpoint", ckpt, "--timeout", "5",
                  timeout=90)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = _error_lines(res)
    assert len(lines) == 1 and "project Ant convention (family ant_direction)" in lines[0] \
        and "the rllab Ant convention" in lines[0], lines
    assert "Traceback" not in res.stderr
