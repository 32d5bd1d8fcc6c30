"""ROS-free learning core: Gaussian policy, batched sampler, MAML-TRPO, trainer, checkpoints.

Modules (imported lazily, so ``aedist_ros.learn.transfer`` stays numpy-only):

* :mod:`~aedist_ros.learn.policy` -- :class:`GaussianMLPPolicy` (functional forward over
  parameter dicts);
* :mod:`~aedist_ros.learn.sampler` -- :class:`BatchSampler`, :class:`EpisodeBatch`;
* :mod:`~aedist_ros.learn.baseline` -- per-task linear feature baseline;
* :mod:`~aedist_ros.learn.maml` -- :func:`adapt`, :class:`MAMLTRPO`,
  :func:`evaluate_adaptation`; :mod:`~aedist_ros.learn.trpo` -- CG and line search;
  :mod:`~aedist_ros.learn.curvature` -- the outer step's meta-gradient and KL
  Hessian-vector products by hand-written batched products (:class:`MLPCurvature`);
* :mod:`~aedist_ros.learn.hooks` -- :class:`MetaHook` (AEDist-guided MAML plugs in here);
* :mod:`~aedist_ros.learn.config` -- :class:`MAMLConfig`, :func:`load_preset`;
* :mod:`~aedist_ros.learn.checkpoint` -- safetensors checkpoints, :class:`CheckpointError`;
* :mod:`~aedist_ros.learn.train` -- :class:`Trainer` and the ``train_maml`` CLI.
"""
from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "GaussianMLPPolicy": "policy",
    "BatchSampler": "sampler", "EpisodeBatch": "sampler",
    "LinearFeatureBaseline": "baseline",
    "adapt": "maml", "MAMLTRPO": "maml", "evaluate_adaptation": "maml",
    "MetaHook": "hooks",
    "MAMLConfig": "config", "ConfigError": "config", "load_preset": "config",
    "CheckpointError": "checkpoint", "save_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "Trainer": "train",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
