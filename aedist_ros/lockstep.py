"""The sim's stepping engine, ROS-free: hosted tasks, pending actions, the timeout fallback.

:class:`LockstepEngine` is what ``sim_node`` drives; it knows nothing of DDS. It emits every
record it produces (the codec's dataclasses) through ``emit(kind, record)``; the node encodes
and publishes them, a test collects them in a list.

Lockstep mode
    Each task awaits the action for its pending ``(episode, step)``; :meth:`on_action` steps
    it exactly then, so a run is deterministic whatever the message timing. :meth:`tick`
    applies the fallback action (``zero`` or ``hold``) to every task whose action is overdue
    by ``action_timeout_s`` and counts it (``lockstep_timeouts``). With ``step_threads > 1``
    an action is kept until every awaiting task has its own (or its fallback), then those
    tasks are stepped together on ``step_threads`` threads (MuJoCo releases the GIL inside
    its step) and their records are emitted in task order: each task's run is the same as
    with one thread, only the interleaving of the tasks' records differs.
Free mode
    :meth:`free_tick` steps every task with the latest action received.

Each step emits ``transition`` and ``reward``, then ``clock`` when the sim time of the slowest
unfinished task has advanced past the last one emitted (so /clock is monotonic between resets
and one per round with several tasks, not one per task step: the repeats carried nothing);
the next state goes out as an ``observation`` carrying the step's reward. At the end of an episode
the final state is emitted too (done = TERMINATED or TRUNCATED, no action expected) with the
``episode_return``; after ``max_episodes`` episodes (0 = never) a task is finished.
Counters: ``steps``, ``episodes``, ``lockstep_timeouts``, ``dropped_actions`` (unknown task
or wrong shape), ``stale_actions`` (not for the pending step).
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Optional, Sequence

import numpy as np

from aedist_ros.ros import codec

#: record kinds :class:`LockstepEngine` emits, in the order one step emits them
KINDS = ("transition", "reward", "clock", "observation", "episode_return")
MODES = ("lockstep", "free")
FALLBACKS = ("zero", "hold")


class TaskSlot:
    """One hosted task: its env, episode/step counters and the observation awaiting an action.

    The environment of episode ``e`` is reset with seed ``seed + e``."""

    def __init__(self, task_id: str, task, env, seed: int):
        self.id, self.task, self.env, self.seed = task_id, task, env, seed
        self.episode, self.step, self.sim_time = 0, 0, 0.0
        self.obs: Optional[np.ndarray] = None
        self.last_action = np.zeros(env.action_space.shape)
        self.waiting_since: Optional[float] = None
        self.finished = False
        self.episode_return = 0.0
        self.reward_in = 0.0      # reward of the step that led to ``obs`` (0 after a reset)
        self.timeouts = 0         # lockstep timeouts of this task (fallback actions applied)
        self.ready: Optional[tuple] = None    # (action, policy) kept for a batched step

    def reset(self) -> None:
        obs, _ = self.env.reset(seed=self.seed + self.episode)
        self.obs, self.step, self.episode_return = np.asarray(obs, float), 0, 0.0
        self.reward_in = 0.0
        self.waiting_since = None
        self.ready = None


def make_slots(task_ids: Sequence[str], task_specs: Sequence[str], *, horizon: int,
               env_kwargs: dict, seed: int) -> list[TaskSlot]:
    """One slot per ``(task_id, spec)``: task i's env is seeded ``seed + 1000 * i``.
    ValueError naming the task, its spec and the env_kwargs when an env cannot be built."""
    from aedist_ros.graph_tasks import parse_task_spec
    from aedist_ros.sim import make_env

    slots = []
    for i, (tid, spec) in enumerate(zip(task_ids, task_specs)):
        task = parse_task_spec(spec)
        try:
            env = make_env(task.family, task=task, horizon=int(horizon), **env_kwargs)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"task {tid!r} ({spec}) with env_kwargs {env_kwargs}: "
                             f"{exc}") from None
        slots.append(TaskSlot(tid, task, env, int(seed) + 1000 * i))
    return slots


class LockstepEngine:
    """Steps ``slots`` (see the module docstring); not thread-safe: the caller serialises."""

    def __init__(self, slots: Sequence[TaskSlot], emit: Callable[[str, object], None], *,
                 mode: str = "lockstep", action_timeout_s: float = 10.0,
                 fallback: str = "zero", max_episodes: int = 0, paused: bool = False,
                 clock: Callable[[], float] = time.monotonic, step_threads: int = 1):
        if not slots:
            raise ValueError("the engine needs at least one task")
        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: allowed {', '.join(MODES)}")
        if isinstance(step_threads, bool) or not isinstance(step_threads, int) \
                or not 1 <= step_threads <= 64:
            raise ValueError(f"step_threads must be an integer in [1, 64], got {step_threads!r}")
        self.step_threads = step_threads
        # the calling thread steps one share of a batch, the pool the others
        self._pool = ThreadPoolExecutor(step_threads - 1) if step_threads > 1 else None
        self.slots = list(slots)
        self.by_id = {s.id: s for s in self.slots}
        if len(self.by_id) != len(self.slots):
            raise ValueError(f"task ids must be unique, got {[s.id for s in self.slots]}")
        self.emit, self.mode, self.clock = emit, mode, clock
        self.action_timeout_s, self.max_episodes = float(action_timeout_s), int(max_episodes)
        self.fallback = fallback
        env = self.slots[0].env.unwrapped
        self.dt = float(env.dt) if hasattr(env, "dt") else 0.05
        self.paused = bool(paused)
        self.started = False
        self._clock_out: Optional[float] = None   # the last clock emitted (None: none yet)
        self.counters = {"steps": 0, "episodes": 0, "lockstep_timeouts": 0,
                         "dropped_actions": 0, "stale_actions": 0}
        for s in self.slots:
            s.reset()

    @property
    def fallback(self) -> str:
        return self._fallback

    @fallback.setter
    def fallback(self, value: str) -> None:
        if value not in FALLBACKS:
            raise ValueError(f"fallback {value!r}: allowed {', '.join(FALLBACKS)}")
        self._fallback = value

    @property
    def finished(self) -> bool:
        """True once every task reached ``max_episodes``."""
        return all(s.finished for s in self.slots)

    def task_list(self) -> codec.TaskList:
        """The hosted tasks with their (observation, action) sizes (the sim's announcement)."""
        return codec.TaskList([s.id for s in self.slots],
                              [(s.obs.size, s.last_action.size) for s in self.slots])

    # -- lockstep ---------------------------------------------------------------------------
    def start(self) -> None:
        """Lockstep: emit every task's first observation (once; later calls do nothing)."""
        if self.started:
            return
        self.started = True
        if not self.paused:
            self._await_all()

    def on_action(self, act: codec.Action) -> Optional[str]:
        """Take an action; returns None if it was used or kept, else why it was not
        (``dropped``: unknown task or wrong shape; ``stale``: not for the pending step)."""
        s = self.by_id.get(act.task)
        if s is None or act.action.shape != s.last_action.shape:
            self.counters["dropped_actions"] += 1
            return "dropped"
        if self.mode == "free":
            s.last_action = act.action
            return None
        if s.finished or (act.episode, act.step) != (s.episode, s.step) \
                or s.waiting_since is None or s.ready is not None:
            self.counters["stale_actions"] += 1
            return "stale"
        if self.paused:
            s.last_action = act.action
            return None
        if self._pool is not None:
            s.ready = (act.action, act.policy)
            self._step_ready()
            return None
        self._advance(s, act.action, act.policy)
        if not s.finished:
            self._await(s)
        return None

    def tick(self) -> int:
        """Lockstep: apply the fallback to every overdue task; returns how many."""
        if self.paused or not self.started or self.mode != "lockstep":
            return 0
        now, n = self.clock(), 0
        for s in self.slots:
            if s.finished or s.waiting_since is None or s.ready is not None:
                continue
            if now - s.waiting_since > self.action_timeout_s:
                self.counters["lockstep_timeouts"] += 1
                s.timeouts += 1
                n += 1
                fb = s.last_action if self.fallback == "hold" else np.zeros_like(s.last_action)
                if self._pool is not None:
                    s.ready = (fb, "fallback")
                    continue
                self._advance(s, fb, "fallback")
                if not s.finished:
                    self._await(s)
        if n and self._pool is not None:
            self._step_ready()
        return n

    # -- free mode --------------------------------------------------------------------------
    def free_tick(self) -> None:
        """Free mode: one step of every unfinished task with its latest action."""
        if self.paused:
            return
        for s in self.slots:
            if not s.finished:
                self._await(s)
                self._advance(s, s.last_action, "free")

    # -- services ---------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the stepping threads (``step_threads > 1``)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def reset(self) -> None:
        """Every task back to episode 0 (lockstep, started and running: awaiting again)."""
        for s in self.slots:
            s.episode, s.sim_time, s.finished = 0, 0.0, False
            s.reset()
        self._clock_out = None
        if self.started and self.mode == "lockstep" and not self.paused:
            self._await_all()

    def set_paused(self, paused: bool) -> None:
        """Pause or resume; resuming a started lockstep run re-emits the pending states."""
        was, self.paused = self.paused, bool(paused)
        if was and not self.paused and self.started and self.mode == "lockstep":
            self._await_all()

    # -- stepping ---------------------------------------------------------------------------
    def _await_all(self) -> None:
        for s in self.slots:
            if not s.finished:
                self._await(s)

    def _await(self, s: TaskSlot) -> None:
        """Emit the state awaiting an action and start its timeout clock."""
        self.emit("observation", codec.Observation(s.id, s.episode, s.step, s.sim_time, s.obs,
                                                   s.reward_in))
        s.waiting_since = self.clock()

    def _step_ready(self) -> None:
        """Step the awaiting tasks together once each has its action (``step_threads > 1``)."""
        batch = [s for s in self.slots if not s.finished and s.waiting_since is not None]
        if not batch or any(s.ready is None for s in batch):
            return
        jobs = [(s,) + s.ready for s in batch]
        for s in batch:
            s.ready = None
        k = self.step_threads
        shares = [jobs[i::k] for i in range(k)]
        futures = [self._pool.submit(self._physics_all, sh) for sh in shares[1:] if sh]
        results = {id(s): r for s, r in self._physics_all(shares[0])}
        for f in futures:
            results.update((id(s), r) for s, r in f.result())
        for s, _, policy in jobs:
            self._emit_step(s, policy, *results[id(s)])
            if not s.finished:
                self._await(s)

    def _physics_all(self, jobs) -> list:
        return [(s, self._physics(s, action)) for s, action, _ in jobs]

    @staticmethod
    def _physics(s: TaskSlot, action: np.ndarray) -> tuple:
        """The environment step of one task (touches only that task's env)."""
        env = s.env
        a = env.check_action(np.clip(action, env.action_space.low, env.action_space.high))
        return (a,) + tuple(env.step(a))

    def _emit_clock(self) -> None:
        """Emit the slowest unfinished task's sim time if it advanced (the module docstring)."""
        live = [x.sim_time for x in self.slots if not x.finished]
        t = min(live) if live else max(x.sim_time for x in self.slots)
        if self._clock_out is None or t > self._clock_out:
            self._clock_out = t
            self.emit("clock", t)

    def _advance(self, s: TaskSlot, action: np.ndarray, policy: str) -> None:
        """Step one task with ``action`` and emit everything the step produced."""
        self._emit_step(s, policy, *self._physics(s, action))

    def _emit_step(self, s: TaskSlot, policy: str, a, obs, reward, term, trunc, info) -> None:
        """Book-keeping and records of one task's step (``obs`` etc. from the env)."""
        s_prev = s.obs
        obs = np.asarray(obs, float)
        s.sim_time += self.dt
        s.last_action = a
        done = bool(term or trunc)
        self.emit("transition", codec.Transition(s.id, s.episode, s.step, s.sim_time,
                                                 float(reward), done, s_prev, a, obs, policy))
        self.emit("reward", codec.RewardTerms(s.id, s.episode, s.step, float(reward),
                                              info.get("reward_terms", {})))
        s.episode_return += float(reward)
        self.counters["steps"] += 1
        self._emit_clock()
        if not done:
            s.obs, s.step, s.reward_in = obs, s.step + 1, float(reward)
            return
        # the episode's final state, for policies that learn from observations alone
        self.emit("observation", codec.Observation(
            s.id, s.episode, s.step + 1, s.sim_time, obs, float(reward),
            codec.TERMINATED if term else codec.TRUNCATED))
        self.emit("episode_return", codec.EpisodeReturn(s.id, s.episode, s.episode_return,
                                                        s.step + 1, policy))
        self.counters["episodes"] += 1
        s.episode += 1
        if 0 < self.max_episodes <= s.episode:
            s.finished, s.waiting_since = True, None
            return
        s.reset()
