"""Checkpoints: round trip (params, config, state, rng) and clear errors for bad files."""
import json

import numpy as np
import pytest
import torch
from safetensors.numpy import save_file

from aedist_ros.learn.checkpoint import (FORMAT, CheckpointError, CheckpointNotFoundError,
                                         load_checkpoint, load_checkpoint_config,
                                         rng_from_array, rng_state_to_array, save_checkpoint)
from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.policy import GaussianMLPPolicy

torch.set_num_threads(1)


def policy(hidden=(8, 8), seed=0):
    torch.manual_seed(seed)
    return GaussianMLPPolicy(2, 2, hidden=hidden)


@pytest.fixture
def ckpt_path(tmp_path):
    rng = np.random.default_rng(5)
    rng.normal(size=3)
    path = save_checkpoint(tmp_path / "c.safetensors", policy(), MAMLConfig(seed=4),
                           {"iteration": 7, "best_return": -1.5}, {"task": rng})
    return path


def test_round_trip(ckpt_path):
    ck = load_checkpoint(ckpt_path)
    assert ck.state == {"iteration": 7, "best_return": -1.5}
    assert MAMLConfig.from_dict(ck.config).seed == 4
    pol = ck.make_policy()
    ref = policy()
    for (n, a), (_, b) in zip(pol.named_parameters(), ref.named_parameters()):
        assert torch.equal(a, b), n
    other = policy(seed=1)
    load_checkpoint(ckpt_path, other)
    assert torch.equal(other.mu.weight, ref.mu.weight)
    rng = np.random.default_rng(5)
    rng.normal(size=3)
    restored = rng_from_array(ck.rng_states["task"])
    assert np.array_equal(restored.normal(size=4), rng.normal(size=4))


def test_config_alone_from_the_metadata(ckpt_path, tmp_path):
    """load_checkpoint_config gives what load_checkpoint(...).typed_config() gives, with the
    same errors for files that are no checkpoint."""
    assert load_checkpoint_config(ckpt_path) == load_checkpoint(ckpt_path).typed_config()
    assert load_checkpoint_config(ckpt_path).seed == 4
    bare = save_checkpoint(tmp_path / "bare.safetensors", policy())
    assert load_checkpoint_config(bare, missing_ok=True) is None
    with pytest.raises(CheckpointError, match="carries no training config"):
        load_checkpoint_config(bare)
    with pytest.raises(CheckpointNotFoundError, match="does not exist"):
        load_checkpoint_config(tmp_path / "nope.safetensors")
    text = tmp_path / "notes.safetensors"
    text.write_text("this is not a checkpoint\n")
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        load_checkpoint_config(text)


def test_rng_state_array_round_trip():
    g = np.random.default_rng(123)
    g.integers(0, 10, size=5)
    arr = rng_state_to_array(g)
    assert arr.dtype == np.uint64 and arr.shape == (6,)
    assert rng_from_array(arr).random() == g.random()
    with pytest.raises(TypeError, match="PCG64"):
        rng_state_to_array(np.random.Generator(np.random.MT19937(0)))


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.safetensors")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "nope.safetensors")
    with pytest.raises(CheckpointError, match="not a regular file"):
        load_checkpoint(tmp_path)


def test_text_file(tmp_path):
    p = tmp_path / "notes.safetensors"
    p.write_text("this is not a checkpoint\n")
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        load_checkpoint(p)


def test_truncated_file(ckpt_path):
    data = ckpt_path.read_bytes()
    ckpt_path.write_bytes(data[: len(data) - 40])
    with pytest.raises(CheckpointError, match="corrupted or truncated"):
        load_checkpoint(ckpt_path)


def test_corrupted_tensor_bytes(ckpt_path):
    data = bytearray(ckpt_path.read_bytes())
    data[-5] ^= 0xFF
    ckpt_path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        load_checkpoint(ckpt_path)


def test_foreign_safetensors(tmp_path):
    p = tmp_path / "random.safetensors"
    save_file({"weight": np.random.default_rng(0).normal(size=(3, 3)).astype(np.float32)}, p)
    with pytest.raises(CheckpointError, match="not an aedist_ros policy checkpoint"):
        load_checkpoint(p)
    # right format tag but no policy tensors / missing metadata
    meta = {"format": FORMAT, "version": "1"}
    save_file({"weight": np.zeros(2, np.float32)}, p, metadata=meta)
    with pytest.raises(CheckpointError, match="lacks the metadata entry"):
        load_checkpoint(p)


def _rewrite(src, dst, drop=(), meta_change=None):
    from safetensors import safe_open
    with safe_open(str(src), framework="np") as f:
        meta = dict(f.metadata())
        arrays = {k: f.get_tensor(k) for k in f.keys() if k not in drop}
    from aedist_ros.learn.checkpoint import _digest
    meta["sha256"] = _digest(arrays)
    if meta_change:
        meta.update(meta_change)
    save_file(arrays, dst, metadata=meta)


def test_missing_policy_tensor(ckpt_path, tmp_path):
    bad = tmp_path / "bad.safetensors"
    _rewrite(ckpt_path, bad, drop=("policy.mu.bias",))
    with pytest.raises(CheckpointError, match="policy.mu.bias"):
        load_checkpoint(bad)


def test_bad_json_and_version(ckpt_path, tmp_path):
    bad = tmp_path / "bad.safetensors"
    _rewrite(ckpt_path, bad, meta_change={"json": "{not json"})
    with pytest.raises(CheckpointError, match="invalid JSON"):
        load_checkpoint(bad)
    _rewrite(ckpt_path, bad, meta_change={"json": json.dumps({"config": {}})})
    with pytest.raises(CheckpointError, match="policy_spec"):
        load_checkpoint(bad)
    _rewrite(ckpt_path, bad, meta_change={"version": "99"})
    with pytest.raises(CheckpointError, match="version"):
        load_checkpoint(bad)


def test_wrong_shape_policy(ckpt_path):
    with pytest.raises(CheckpointError, match="has shape .* the policy expects"):
        load_checkpoint(ckpt_path, policy(hidden=(16, 8)))
    with pytest.raises(CheckpointError, match="missing parameters"):
        load_checkpoint(ckpt_path, policy(hidden=(8,)))


def test_unserialisable_state(tmp_path):
    with pytest.raises(CheckpointError, match="JSON serialisable"):
        save_checkpoint(tmp_path / "x.safetensors", policy(), None, {"obj": object()})
    assert not list(tmp_path.iterdir())
