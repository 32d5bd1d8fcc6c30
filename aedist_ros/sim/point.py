"""2-D point navigation to a random goal (Finn et al. 2017, section 5.3): a tiny, fast toy env.

The agent is a point in the plane that starts at the origin. Each step it moves by its action,
clipped to ``[-max_action, max_action]^2``; the reward is minus the Euclidean distance to the
task's goal after the move (reward term ``distance``). The family ``point_goal`` samples goals
uniformly from ``[goal_low, goal_high]^2`` (``U(-0.5, 0.5)^2`` by default, as in the MAML
paper). An episode terminates when the point is within ``goal_tolerance`` of the goal in both
coordinates (as in the reference implementation; 0 disables it) and is truncated after
``horizon`` steps. Numpy only; one step costs a few microseconds.
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from gymnasium import spaces

from aedist_ros.sim.base import Task, TaskEnv, check_range

#: Goals (of any task, sampled or given) must lie in this box, per coordinate.
GOAL_BOUND = 5.0


class PointEnv(TaskEnv):
    """Point-mass navigation to a goal; family ``point_goal``, task parameter ``goal=(gx, gy)``.

    Parameters
    ----------
    family:
        Task family (only ``'point_goal'``).
    task:
        Initial task (default: the family's default task).
    horizon:
        Episode length: ``truncated`` becomes True after this many steps (default 100).
    goal_low, goal_high:
        Bounds of the uniform goal distribution per coordinate (default -0.5, 0.5).
    max_action:
        Per-coordinate action bound; actions are clipped to ``[-max_action, max_action]``
        (default 0.1).
    goal_tolerance:
        Terminate when ``|x - gx| < tol`` and ``|y - gy| < tol`` (default 0.01; 0 disables).
    """

    families = ("point_goal",)
    obs_names = ("x", "y")
    action_names = ("dx", "dy")

    def __init__(self, family: Optional[str] = None, task: Optional[Task] = None, *,
                 horizon: int = 100, goal_low: float = -0.5, goal_high: float = 0.5,
                 max_action: float = 0.1, goal_tolerance: float = 0.01) -> None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) \
                or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        low = check_range("goal_low", goal_low, -GOAL_BOUND, GOAL_BOUND)
        high = check_range("goal_high", goal_high, -GOAL_BOUND, GOAL_BOUND)
        if not low < high:
            raise ValueError(f"goal_low must be < goal_high, got {low:g} >= {high:g}")
        self.horizon = int(horizon)
        self.goal_low, self.goal_high = low, high
        self.max_action = check_range("max_action", max_action, 1e-9, math.inf)
        self.goal_tolerance = check_range("goal_tolerance", goal_tolerance, 0.0, math.inf)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.action_space = spaces.Box(-self.max_action, self.max_action, shape=(2,),
                                       dtype=np.float64)
        self._pos = np.zeros(2)
        self._goal = (0.0, 0.0)
        self._t = 0
        self._needs_reset = True
        super().__init__(family=family, task=task)

    # -- tasks -------------------------------------------------------------------------------
    def _sample_task(self, rng: np.random.Generator) -> Task:
        goal = rng.uniform(self.goal_low, self.goal_high, size=2)
        return Task.make("point_goal", goal=(float(goal[0]), float(goal[1])))

    def _apply_task(self, task: Task) -> None:
        p = task.p
        if set(p) != {"goal"}:
            raise ValueError(f"point_goal tasks take exactly one parameter 'goal' (gx, gy), "
                             f"got {sorted(p)}")
        goal = p["goal"]
        if not isinstance(goal, tuple) or len(goal) != 2:
            raise ValueError(f"point_goal 'goal' must be a pair (gx, gy), got {goal!r}")
        self._pending_goal = (check_range("goal x", goal[0], -GOAL_BOUND, GOAL_BOUND),
                              check_range("goal y", goal[1], -GOAL_BOUND, GOAL_BOUND))

    @property
    def goal(self) -> tuple[float, float]:
        """Goal of the running episode (the current task's goal after the next reset)."""
        return self._goal

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at the origin with the current task's goal."""
        super().reset(seed=seed)
        self._goal = self._pending_goal
        self._pos = np.zeros(2)
        self._t = 0
        self._needs_reset = False
        return self._pos.copy(), {"task": self.task.name}

    def step(self, action: Any):
        """Move by the clipped action; reward ``-distance`` to the goal after the move."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has not started)")
        a = self.check_action(action)
        m = self.max_action
        pos = self._pos
        pos[0] += min(max(a[0], -m), m)
        pos[1] += min(max(a[1], -m), m)
        dx = pos[0] - self._goal[0]
        dy = pos[1] - self._goal[1]
        dist = math.hypot(dx, dy)
        self._t += 1
        tol = self.goal_tolerance
        terminated = bool(tol > 0.0 and abs(dx) < tol and abs(dy) < tol)
        truncated = (not terminated) and self._t >= self.horizon
        info = {"reward_terms": {"distance": -dist}, "reward_distance": -dist}
        return pos.copy(), -dist, terminated, truncated, info
