"""The config spine (aedist_ros.spec): coercion, unknown keys, dotted overrides, presets, round
trips, and checkpoints that load back as their typed config."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np
import pytest

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from aedist_ros.learn.config import MAMLConfig, PolicyTRPOSpec
from aedist_ros.learn.experts import ExpertConfig
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.spec import Spec, SpecError, SpecTypeError


@dataclass
class Inner(Spec):
    steps: int = 2
    """Steps."""
    sizes: list[float] = field(default_factory=lambda: [0.1])
    """Sizes."""

    def check(self, where: str = "") -> None:
        if self.steps < 1:
            raise self.error(f"{where}steps must be >= 1, got {self.steps}")


@dataclass
class Outer(Spec):
    what: ClassVar[str] = "demo config"
    name: str = "x"
    """Name."""
    limit: Optional[int] = None
    """Limit."""
    widths: tuple[int, ...] = (4, 4)
    """Widths."""
    extra: dict = field(default_factory=dict)
    """Free mapping."""
    inner: Inner = field(default_factory=Inner)
    """A nested section."""


def test_coercion_from_annotations():
    o = Outer.from_dict({"limit": np.int64(3), "widths": [8, 2], "inner": {"sizes": [1, 2]}})
    assert o.limit == 3 and type(o.limit) is int
    assert o.widths == (8, 2) and o.inner.sizes == [1.0, 2.0]
    assert isinstance(o.inner, Inner)
    for bad in ({"limit": 2.5}, {"widths": 3}, {"name": 1}, {"extra": [1]},
                {"inner": {"steps": True}}, {"limit": "1"}):
        with pytest.raises(SpecTypeError):
            Outer.from_dict(bad)
    with pytest.raises(SpecError, match="inner.steps must be >= 1"):
        Outer.from_dict({"inner": {"steps": 0}})


def test_unknown_keys_name_the_nearest_and_the_allowed():
    with pytest.raises(SpecError, match=r"unknown demo config key 'nmae' \(did you mean "
                                        r"'name'\?\); allowed: name, limit"):
        Outer.from_dict({"nmae": "y"})
    with pytest.raises(SpecError, match="'stepz'.*section 'inner'.*allowed: steps, sizes"):
        Outer.from_dict({"inner": {"stepz": 1}})


def test_dotted_overrides():
    o = Outer().replace(**{"inner.steps": 5, "extra.a.b": 1, "name": "z"})
    assert o.inner.steps == 5 and o.extra == {"a": {"b": 1}} and o.name == "z"
    with pytest.raises(SpecError, match="takes no sub-keys"):
        Outer().replace(**{"name.x": 1})
    with pytest.raises(SpecError, match="unknown demo config key 'inner_steps'"):
        Outer().replace(inner_steps=1)


def test_round_trips():
    o = Outer.from_dict({"limit": 7, "extra": {"k": [1, 2]}, "inner": {"steps": 3}})
    assert Outer.from_yaml(o.to_yaml()) == o
    assert Outer.from_json(o.to_json()) == o
    assert Outer.from_dict(o.to_dict()) == o
    cfg = MAMLConfig.load("smoke", {"env_kwargs.horizon": 30})
    assert MAMLConfig.from_yaml(cfg.to_yaml()) == cfg and cfg.preset == "smoke"


def test_maml_and_expert_configs_share_one_policy_trpo_part():
    shared = set(PolicyTRPOSpec.field_names())
    assert shared <= set(MAMLConfig.field_names()) and shared <= set(ExpertConfig.field_names())
    assert {"gamma", "max_kl", "hidden_sizes", "init_std", "env_kwargs"} <= shared


def test_checkpoints_load_back_as_their_typed_config(tmp_path):
    cfg = MAMLConfig(family="point_goal", hidden_sizes=(4,))
    pol = GaussianMLPPolicy(2, 2, (4,))
    path = save_checkpoint(tmp_path / "m.safetensors", pol, cfg)
    assert load_checkpoint(path).typed_config() == cfg
    ecfg = ExpertConfig(family="point_goal", iterations=1)
    path = save_checkpoint(tmp_path / "e.safetensors", pol, ecfg.to_dict(), {"kind": "expert"})
    assert load_checkpoint(path).typed_config() == ecfg
    bare = save_checkpoint(tmp_path / "b.safetensors", pol)
    assert load_checkpoint(bare).typed_config(missing_ok=True) is None
    with pytest.raises(CheckpointError, match="no training config"):
        load_checkpoint(bare).typed_config()
    bad = save_checkpoint(tmp_path / "x.safetensors", pol, {"bogus": 1})
    with pytest.raises(CheckpointError, match="not a train_maml checkpoint"):
        load_checkpoint(bad).typed_config()
