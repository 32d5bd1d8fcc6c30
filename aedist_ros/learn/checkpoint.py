"""Policy checkpoints without pickle: one safetensors file, JSON in its metadata.

A checkpoint holds

* tensors ``policy.<name>``: the policy parameters (numpy arrays, float32/float64);
* tensors ``inner_lr.<name>`` (only with Meta-SGD, ``learn_inner_lr``): the learned inner
  step size of parameter ``<name>``, the same shape as it;
* tensors ``rng.<stream>``: numpy PCG64 generator states as ``uint64[6]`` arrays
  (``state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger``);
* metadata ``format`` (:data:`FORMAT`), ``version`` (:data:`VERSION`), ``sha256`` (digest of
  every tensor's name, dtype, shape and bytes, so bit rot is detected) and ``json``: a JSON
  object with ``policy_spec`` (constructor arguments of the policy), ``config`` (the run's
  config dict) and ``state`` (trainer state: iteration, best return, ...).

Files are written atomically (temporary file + rename). Anything unexpected on load -- not a
file, not safetensors, truncated, foreign (no or wrong ``format``), missing keys, checksum
mismatch, a policy of another shape -- raises :class:`CheckpointError` naming the problem.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
import torch

from aedist_ros.learn.policy import GaussianMLPPolicy

#: value of the ``format`` metadata entry
FORMAT = "aedist_ros.learn.checkpoint"
#: checkpoint layout version
VERSION = "1"
_MASK64 = (1 << 64) - 1


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (corrupted, truncated, foreign, mismatched)."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """The checkpoint file does not exist."""


# -- rng states -------------------------------------------------------------------------------
def rng_state_to_array(gen: np.random.Generator) -> np.ndarray:
    """State of a PCG64 ``Generator`` as a ``uint64[6]`` array."""
    st = gen.bit_generator.state
    if st.get("bit_generator") != "PCG64":
        raise TypeError(f"only PCG64 generators can be checkpointed, got "
                        f"{st.get('bit_generator')}")
    s, inc = int(st["state"]["state"]), int(st["state"]["inc"])
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64, int(st["has_uint32"]),
                     int(st["uinteger"])], dtype=np.uint64)


def restore_rng(gen: np.random.Generator, arr: np.ndarray) -> np.random.Generator:
    """Put the state saved by :func:`rng_state_to_array` back into ``gen`` (PCG64)."""
    a = [int(x) for x in np.asarray(arr, dtype=np.uint64).reshape(-1)]
    if len(a) != 6:
        raise CheckpointError(f"an rng state must have 6 uint64 entries, got {len(a)}")
    gen.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (a[0] << 64) | a[1], "inc": (a[2] << 64) | a[3]},
        "has_uint32": a[4], "uinteger": a[5]}
    return gen


def rng_from_array(arr: np.ndarray) -> np.random.Generator:
    """A new PCG64 ``Generator`` in the saved state."""
    return restore_rng(np.random.Generator(np.random.PCG64()), arr)


# -- file format -------------------------------------------------------------------------------
#: ``state['kind']`` -> the config spec its checkpoints hold (a module that writes another kind
#: registers it, e.g. ``learn.experts``: 'expert' -> ExpertConfig); any other: MAMLConfig
CONFIG_KINDS: dict = {}


@dataclass
class Checkpoint:
    """Contents of a checkpoint file."""

    params: "OrderedDict[str, torch.Tensor]"
    """Policy parameters by name."""
    policy_spec: dict
    """Constructor arguments of :class:`GaussianMLPPolicy`."""
    config: dict = field(default_factory=dict)
    """The run's configuration (``MAMLConfig.to_dict()``)."""
    state: dict = field(default_factory=dict)
    """Trainer state (JSON values)."""
    rng_states: dict = field(default_factory=dict)
    """Generator states (``uint64[6]`` arrays) by stream name."""
    inner_lr: "OrderedDict[str, torch.Tensor]" = field(default_factory=OrderedDict)
    """Meta-SGD's learned inner step size by parameter name (empty: none was learned)."""
    path: Optional[Path] = None
    """File it was read from."""

    def typed_config(self, missing_ok: bool = False) -> Any:
        """The run's config as its typed spec: an expert checkpoint (``state['kind']``
        'expert') gives an :class:`~aedist_ros.learn.experts.ExpertConfig`, any other a
        :class:`~aedist_ros.learn.config.MAMLConfig`. A checkpoint without a config gives None
        when ``missing_ok``; otherwise, and for an invalid config, :class:`CheckpointError`."""
        from aedist_ros.learn.config import ConfigError, MAMLConfig
        cls = CONFIG_KINDS.get(self.state.get("kind"), MAMLConfig)
        if not self.config:
            if missing_ok:
                return None
            raise CheckpointError(f"checkpoint {self._where()}carries no training config "
                                  f"(family, horizon, ...); only checkpoints written by "
                                  f"train_maml or train_experts have one")
        try:
            return cls.from_dict(self.config)
        except (ConfigError, TypeError) as exc:
            tool = "train_experts" if cls is not MAMLConfig else "train_maml"
            raise CheckpointError(f"checkpoint {self._where()}is not a {tool} checkpoint: its "
                                  f"config is no valid {cls.__name__} ({exc})") from None

    def make_policy(self) -> GaussianMLPPolicy:
        """A new policy built from ``policy_spec`` with the saved parameters."""
        try:
            from aedist_ros.learn.gait_policy import policy_from_spec
            policy = policy_from_spec(self.policy_spec)
        except (TypeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {self._where()}has an invalid policy_spec "
                                  f"{self.policy_spec!r}: {exc}") from None
        first = next(iter(self.params.values()))
        policy.to(first.dtype)
        self.load_into(policy)
        return policy

    def load_into(self, policy: GaussianMLPPolicy) -> GaussianMLPPolicy:
        """Copy the saved parameters into ``policy`` (names and shapes must match)."""
        own = policy.params()
        missing = [n for n in own if n not in self.params]
        extra = [n for n in self.params if n not in own]
        if missing or extra:
            raise CheckpointError(f"checkpoint {self._where()}does not match the policy: "
                                  f"missing parameters {missing}, unexpected {extra}")
        for n, p in own.items():
            v = self.params[n]
            if tuple(v.shape) != tuple(p.shape):
                raise CheckpointError(
                    f"checkpoint {self._where()}parameter {n!r} has shape {tuple(v.shape)}, "
                    f"the policy expects {tuple(p.shape)} (saved policy: {self.policy_spec})")
        with torch.no_grad():
            for n, p in own.items():
                p.copy_(self.params[n].to(p.dtype))
        return policy

    def _where(self) -> str:
        return f"{str(self.path)!r} " if self.path is not None else ""


def _digest(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(path: Union[str, os.PathLike], policy: GaussianMLPPolicy,
                    config: Optional[Mapping[str, Any]] = None,
                    state: Optional[Mapping[str, Any]] = None,
                    rngs: Optional[Mapping[str, np.random.Generator]] = None,
                    inner_lr: Optional[Mapping[str, torch.Tensor]] = None) -> Path:
    """Write ``policy`` (+ config dict, trainer state, generator states, a learned inner step
    size by parameter name) to ``path``.

    ``config`` may be a ``MAMLConfig`` (anything with ``to_dict``) or a dict; ``state`` and
    ``config`` must be JSON serialisable. Returns the path.
    """
    from safetensors.numpy import save_file

    path = Path(path)
    if hasattr(config, "to_dict"):
        config = config.to_dict()
    arrays: dict[str, np.ndarray] = {}
    for n, p in policy.named_parameters():
        arrays[f"policy.{n}"] = p.detach().cpu().numpy().copy()
    own = policy.params()
    for n, a in (inner_lr or {}).items():
        if n not in own or tuple(a.shape) != tuple(own[n].shape):
            raise CheckpointError(f"inner_lr entry {n!r} of shape {tuple(a.shape)} matches no "
                                  f"policy parameter ({', '.join(own)})")
        arrays[f"inner_lr.{n}"] = a.detach().cpu().numpy().copy()
    for name, gen in (rngs or {}).items():
        arrays[f"rng.{name}"] = rng_state_to_array(gen)
    try:
        blob = json.dumps({"policy_spec": policy.spec(), "config": dict(config or {}),
                           "state": dict(state or {})}, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"config/state must be JSON serialisable: {exc}") from None
    meta = {"format": FORMAT, "version": VERSION, "sha256": _digest(arrays), "json": blob}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        save_file(arrays, tmp, metadata=meta)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _checked_path(path: Union[str, os.PathLike]) -> Path:
    path = Path(path)
    if not path.exists():
        raise CheckpointNotFoundError(f"checkpoint {str(path)!r} does not exist")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} is not a regular file")
    return path


def _read(path: Path, tensors: bool) -> tuple[dict, dict]:
    """The file's safetensors metadata and (with ``tensors``) its arrays by name."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="np") as f:
            meta = f.metadata() or {}
            arrays = {k: f.get_tensor(k) for k in f.keys()} if tensors else {}
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own error types
        raise CheckpointError(f"checkpoint {str(path)!r} is not a readable safetensors file "
                              f"(corrupted or truncated?): {exc}") from None
    return meta, arrays


def _json_metadata(meta: dict, where: str, arrays: Optional[dict] = None) -> dict:
    """The checked JSON metadata object (``policy_spec``, ``config``, ``state``); with
    ``arrays`` their digest is checked against the stored one first."""
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{where} is not an aedist_ros policy checkpoint: metadata "
                              f"'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {where} has layout version {meta.get('version')!r};"
                              f" this code reads version {VERSION!r}")
    for key in ("json", "sha256"):
        if key not in meta:
            raise CheckpointError(f"checkpoint {where} lacks the metadata entry {key!r}")
    if arrays is not None and _digest(arrays) != meta["sha256"]:
        raise CheckpointError(f"checkpoint {where} is corrupted: its tensor data does not "
                              "match the stored sha256 digest")
    try:
        blob = json.loads(meta["json"])
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {where} has invalid JSON metadata: {exc}") from None
    if not isinstance(blob, dict) or not isinstance(blob.get("policy_spec"), dict):
        raise CheckpointError(f"checkpoint {where} JSON metadata lacks a 'policy_spec' object")
    return blob


def load_checkpoint(path: Union[str, os.PathLike],
                    policy: Optional[GaussianMLPPolicy] = None) -> Checkpoint:
    """Read a checkpoint; with ``policy`` also copy the parameters into it.

    Raises :class:`CheckpointNotFoundError` for a missing file and :class:`CheckpointError`
    for anything else that is wrong with it.
    """
    path = _checked_path(path)
    where = repr(str(path))
    meta, arrays = _read(path, tensors=True)
    blob = _json_metadata(meta, where, arrays)
    params = OrderedDict((k[len("policy."):], torch.from_numpy(np.array(v)))
                         for k, v in arrays.items() if k.startswith("policy."))
    if not params:
        raise CheckpointError(f"checkpoint {where} holds no policy parameters "
                              "('policy.*' tensors)")
    rngs = {k[len("rng."):]: v for k, v in arrays.items() if k.startswith("rng.")}
    lr = OrderedDict((k[len("inner_lr."):], torch.from_numpy(np.array(v)))
                     for k, v in arrays.items() if k.startswith("inner_lr."))
    for n, a in lr.items():
        if n not in params or tuple(a.shape) != tuple(params[n].shape):
            raise CheckpointError(f"checkpoint {where} has an inner step size 'inner_lr.{n}' "
                                  f"of shape {tuple(a.shape)} that matches no policy tensor")
    ckpt = Checkpoint(params=params, policy_spec=blob["policy_spec"],
                      config=blob.get("config") or {}, state=blob.get("state") or {},
                      rng_states=rngs, path=path, inner_lr=lr)
    expected = _expected_names(ckpt.policy_spec)
    if expected is not None:
        missing = [n for n in expected if n not in params]
        if missing:
            raise CheckpointError(f"checkpoint {where} lacks policy tensors "
                                  f"{['policy.' + n for n in missing]}")
    if policy is not None:
        ckpt.load_into(policy)
    return ckpt


def load_checkpoint_config(path: Union[str, os.PathLike], missing_ok: bool = False) -> Any:
    """A checkpoint's training config as its typed spec (see :meth:`Checkpoint.typed_config`)
    from the file's metadata alone: no tensor is read (so their digest is not checked either;
    :func:`load_checkpoint` does both). For a tool that needs only the config beside the node
    that loads the policy (bringup beside policy_node). Errors as :func:`load_checkpoint`."""
    path = _checked_path(path)
    meta, _ = _read(path, tensors=False)
    blob = _json_metadata(meta, repr(str(path)))
    return Checkpoint(params=OrderedDict(), policy_spec=blob["policy_spec"],
                      config=blob.get("config") or {}, state=blob.get("state") or {},
                      path=path).typed_config(missing_ok)


def _expected_names(spec: Mapping[str, Any]) -> Optional[list[str]]:
    hidden = spec.get("hidden")
    if not isinstance(hidden, list):
        return None
    names = []
    for i in range(len(hidden)):
        names += [f"layers.{i}.weight", f"layers.{i}.bias"]
    return names + ["mu.weight", "mu.bias", "log_std"]
