"""Hooks into the meta-training loop (what AEDist-guided MAML plugs into).

Per meta-iteration the :class:`~aedist_ros.learn.train.Trainer` calls, for every registered
hook and in registration order:

1. ``on_iteration_start(iteration, tasks)`` once the task batch ``T_i ~ p(T)`` is drawn;
2. ``task_weights(tasks, train_episodes, valid_episodes)`` after the pre-adaptation episodes
   ``D_Ti`` and the post-adaptation episodes ``D'_i`` were sampled, before the outer step: a
   hook may return ``M`` weights (one per task) that multiply the task's post-adaptation loss
   term in that iteration's outer step (Algorithm 1, line 16: ``b * (1 - AEDist_i)``), or
   None. Weights of several hooks multiply;
3. ``on_iteration_end(iteration, tasks, train_episodes, valid_episodes, stats)`` after the
   outer step, with the iteration's statistics (including per-task returns).

``train_episodes`` is the list (one :class:`~aedist_ros.learn.sampler.EpisodeBatch` per task)
sampled with the meta-policy, ``valid_episodes`` the list sampled with the adapted policies;
each batch knows its ``task`` and its returns (``mean_return()``, ``to_transitions()``). With
several inner steps, the intermediate batches are in ``stats['inner_episodes']``. For the
multi-task 'pretrain' algorithm both lists are the same (there is no adaptation).
``on_train_start(trainer)`` / ``on_train_end(trainer)`` bracket :meth:`Trainer.train`.
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np


class MetaHook:
    """Base class of trainer hooks; every method is a no-op, override what you need."""

    def on_train_start(self, trainer: Any) -> None:
        """Called once when :meth:`Trainer.train` starts (access policy, sampler, config)."""

    def on_iteration_start(self, iteration: int, tasks: Sequence[Any]) -> None:
        """Called after the iteration's task batch was sampled (0-based ``iteration``)."""

    def task_weights(self, tasks: Sequence[Any], train_episodes: Sequence[Any],
                     valid_episodes: Sequence[Any]) -> Optional[np.ndarray]:
        """Per-task weights ``(M,)`` for this iteration's outer step, or None (all ones)."""
        return None

    def on_iteration_end(self, iteration: int, tasks: Sequence[Any],
                         train_episodes: Sequence[Any], valid_episodes: Sequence[Any],
                         stats: dict) -> None:
        """Called after the outer step with the iteration's statistics."""

    def on_train_end(self, trainer: Any) -> None:
        """Called once when :meth:`Trainer.train` returns."""


def combine_task_weights(hooks: Sequence[MetaHook], tasks: Sequence[Any],
                         train_episodes: Sequence[Any], valid_episodes: Sequence[Any]
                         ) -> Optional[np.ndarray]:
    """Product of the weights returned by ``hooks`` (None when no hook returns weights).

    Raises ValueError when a hook returns weights of the wrong shape or non-finite values.
    """
    m = len(tasks)
    out: Optional[np.ndarray] = None
    for hook in hooks:
        w = hook.task_weights(tasks, train_episodes, valid_episodes)
        if w is None:
            continue
        try:
            w = np.asarray(w, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{type(hook).__name__}.task_weights must return {m} numbers or "
                             f"None, got {type(w).__name__}") from None
        if w.shape != (m,):
            raise ValueError(f"{type(hook).__name__}.task_weights must return shape ({m},) "
                             f"(one weight per task) or None, got {w.shape}")
        if not np.isfinite(w).all():
            raise ValueError(f"{type(hook).__name__}.task_weights returned non-finite weights "
                             f"{w.tolist()}; weights must be finite")
        out = w if out is None else out * w
    return out
