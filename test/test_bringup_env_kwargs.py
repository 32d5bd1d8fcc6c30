"""bringup gives the sim the env_kwargs the checkpoint was trained with (no ROS graph)."""
from __future__ import annotations

import json

import pytest

from aedist_ros.learn.checkpoint import save_checkpoint
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.nodes.bringup import _checkpoint_env_kwargs, sim_params_given

ANT = {"action_scale": 150.0, "frame_skip": 2}


@pytest.fixture
def ckpt(tmp_path):
    path = tmp_path / "ant.safetensors"
    save_checkpoint(path, GaussianMLPPolicy(29, 8, (4,)),
                    {"family": "ant_direction", "env_kwargs": ANT})
    return path


def _params(tmp_path, sim):
    """What bringup reads of the sim from a params file that gives it ``sim``."""
    p = tmp_path / "graph.yaml"
    p.write_text(json.dumps({"sim_node": {"ros__parameters": sim}}))  # JSON is YAML
    return sim_params_given(str(p))


def test_copied_when_the_params_file_sets_none(ckpt, tmp_path):
    got = _checkpoint_env_kwargs(str(ckpt), _params(tmp_path, {"horizon": 10}))
    assert json.loads(got) == ANT


def test_params_file_wins_and_a_mismatch_is_not_copied(ckpt, tmp_path):
    assert _checkpoint_env_kwargs(str(ckpt), _params(tmp_path, {"env_kwargs": "{}"})) is None
    same = json.dumps(ANT)
    assert _checkpoint_env_kwargs(str(ckpt), _params(tmp_path, {"env_kwargs": same})) is None


def test_checkpoint_without_env_kwargs_or_unreadable(tmp_path):
    plain = tmp_path / "p.safetensors"
    save_checkpoint(plain, GaussianMLPPolicy(2, 2, (4,)), {"family": "point_goal"})
    params = _params(tmp_path, {})
    assert _checkpoint_env_kwargs(str(plain), params) is None
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    assert _checkpoint_env_kwargs(str(bad), params) is None


def test_only_the_metadata_is_read(ckpt, tmp_path, monkeypatch):
    """bringup reads the checkpoint's config without its tensors (policy_node loads those)."""
    import aedist_ros.learn.checkpoint as C

    def no_full_load(*a, **k):
        raise AssertionError("bringup loaded the whole checkpoint")

    monkeypatch.setattr(C, "load_checkpoint", no_full_load)
    got = _checkpoint_env_kwargs(str(ckpt), _params(tmp_path, {}))
    assert json.loads(got) == ANT


def test_sim_params_given_leaves_defaults_out_and_reads_ros_args(tmp_path):
    p = tmp_path / "graph.yaml"
    p.write_text(json.dumps({"sim_node": {"ros__parameters": {"horizon": 10}}}))
    assert sim_params_given(str(p)) == {"horizon": 10}
    assert sim_params_given(str(p), ["--ros-args", "-p", "horizon:=20"]) == {"horizon": 20}
