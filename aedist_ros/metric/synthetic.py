"""Synthetic linear dynamics families for tests, benchmarks and examples.

``s' = A(theta) s + B a + noise`` with ``A(theta) = rho * blockdiag(R(theta), R(theta), ...)``,
``R`` a 2-D rotation (odd ``ds``: the last block is the 1x1 ``[1]``): theta is the task
parameter, and the distance between two tasks' dynamics
grows with ``|theta_A - theta_B|`` (for ``|theta_A - theta_B| < pi``). ``B`` is fixed by
``b_seed`` so all tasks of a family share it; actions are i.i.d. ``N(0, action_std^2)``.
"""
from __future__ import annotations

import numpy as np

from aedist_ros.metric.data import TransitionSet
from aedist_ros.seeding import make_rng

__all__ = ["rotation_dynamics", "linear_family"]


def rotation_dynamics(theta: float, ds: int = 4, rho: float = 0.9) -> np.ndarray:
    """The (ds, ds) matrix ``rho * blockdiag(R(theta), ..., [1] if ds is odd)``."""
    if isinstance(ds, bool) or not isinstance(ds, (int, np.integer)) or ds < 1:
        raise ValueError(f"ds must be an integer >= 1, got {ds!r}")
    c, s = np.cos(theta), np.sin(theta)
    a = np.zeros((ds, ds))
    for i in range(0, ds - 1, 2):
        a[i:i + 2, i:i + 2] = [[c, -s], [s, c]]
    if ds % 2:
        a[-1, -1] = 1.0
    return rho * a


def linear_family(theta: float, *, n_episodes: int = 20, horizon: int = 50, ds: int = 4,
                  da: int = 2, noise: float = 0.05, action_std: float = 1.0, rho: float = 0.9,
                  seed: int = 0, b_seed: int = 12345, task_id: str = None) -> TransitionSet:
    """Rollouts of ``n_episodes`` x ``horizon`` steps of the theta task as a TransitionSet."""
    rng = make_rng(seed)
    a_mat = rotation_dynamics(theta, ds, rho)
    b_mat = make_rng(b_seed).normal(0.0, 1.0 / np.sqrt(da), size=(ds, da))
    obs = np.empty((horizon + 1, n_episodes, ds))
    obs[0] = rng.normal(0.0, 1.0, size=(n_episodes, ds))
    act = rng.normal(0.0, action_std, size=(horizon, n_episodes, da))
    for t in range(horizon):
        obs[t + 1] = (obs[t] @ a_mat.T + act[t] @ b_mat.T
                      + rng.normal(0.0, noise, size=(n_episodes, ds)))
    tid = task_id if task_id is not None else f"theta={theta:g}"
    return TransitionSet.from_rollouts(obs, act, task_id=tid,
                                       metadata={"theta": float(theta)})
