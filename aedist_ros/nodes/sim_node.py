"""sim_node: hosts MuJoCo tasks and publishes observations, transitions, rewards and /clock.

Each observation carries the reward of the step that led to it and a done flag; the final
state of every episode is published too (done = terminated or truncated, no action expected),
so a policy learns from the observation stream alone.

Lockstep mode: task k is stepped exactly when the action for its pending (episode, step)
arrives, so a run is deterministic; after ``action_timeout_s`` without it the fallback action
(zero or hold) is applied and ``lockstep_timeouts`` is incremented. Free mode: a timer steps
every task at ``real_time_factor`` with the latest action received.
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from aedist_ros.graph_tasks import parse_task_spec
from aedist_ros.nodes.common import (SimTimeCheck, StartupError, declare_and_read,
                                     hot_publisher, hot_subscription, qos, run_nodes,
                                     steady_timer)
from aedist_ros.ros import codec, diagnostics as D, params as P, topics as T
from aedist_ros.sim import make_env


class _TaskSlot:
    """One hosted task: its env, episode/step counters and the observation awaiting an action."""

    def __init__(self, task_id, task, env, seed):
        self.id, self.task, self.env, self.seed = task_id, task, env, seed
        self.episode, self.step, self.sim_time = 0, 0, 0.0
        self.obs = None
        self.last_action = np.zeros(env.action_space.shape)
        self.waiting_since = None
        self.finished = False
        self.episode_return = 0.0
        self.reward_in = 0.0      # reward of the step that led to ``obs`` (0 after a reset)
        self.timeouts = 0         # lockstep timeouts of this task (fallback actions applied)


class SimNode(Node):
    """Hosts the configured tasks; see the module docstring for the stepping modes."""

    node_name = "sim_node"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.cfg = declare_and_read(self, P.SIM, self._apply_params)
        cfg = self.cfg
        env_kwargs = json.loads(cfg["env_kwargs"])
        self.slots = []
        for i, (tid, spec) in enumerate(zip(cfg["task_ids"], cfg["task_specs"])):
            task = parse_task_spec(spec)
            try:
                env = make_env(task.family, task=task, horizon=int(cfg["horizon"]),
                               **env_kwargs)
            except (TypeError, ValueError) as exc:
                raise StartupError(f"task {tid!r} ({spec}) with env_kwargs "
                                   f"{cfg['env_kwargs']}: {exc}") from None
            self.slots.append(_TaskSlot(tid, task, env, int(cfg["seed"]) + 1000 * i))
        self.by_id = {s.id: s for s in self.slots}
        self.dt = float(self.slots[0].env.unwrapped.dt) if hasattr(
            self.slots[0].env.unwrapped, "dt") else 0.05
        self.lock = threading.Lock()
        self.paused = bool(cfg["start_paused"])
        self.counters = {"steps": 0, "episodes": 0, "lockstep_timeouts": 0,
                         "dropped_actions": 0, "stale_actions": 0}
        arr = Float64MultiArray
        self.pub_obs = hot_publisher(self, arr, T.OBSERVATION, "reliable_deep")
        self.pub_tr = hot_publisher(self, arr, T.TRANSITION, "reliable_deep")
        self.pub_rew = hot_publisher(self, arr, T.REWARD, "reliable_deep")
        self.pub_ret = hot_publisher(self, arr, T.EPISODE_RETURN, "reliable_deep")
        self.pub_clock = hot_publisher(self, Clock, T.CLOCK, "clock")
        self.pub_status = self.create_publisher(DiagnosticArray, T.SIM_STATUS,
                                                qos("reliable_latched"))
        self.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS, qos("reliable_deep"))
        hot_subscription(self, arr, T.ACTION, self._on_action, "reliable_deep")
        self.create_service(Trigger, T.SRV_SIM_RESET, self._on_reset)
        self.create_service(SetBool, T.SRV_SIM_PAUSE, self._on_pause)
        self.started = False
        self.ready_since = None
        self.delivered = False
        for s in self.slots:
            self._reset_slot(s)
        # the hosted tasks, latched: aedist_node scores only announced tasks
        self.pub_tasks = self.create_publisher(arr, T.SIM_TASKS, qos("task_list"))
        self.pub_tasks.publish(codec.to_msg(*codec.encode_task_list(codec.TaskList(
            [s.id for s in self.slots], [(s.obs.size, s.last_action.size) for s in self.slots]))))
        # the sim's own timers run on the steady clock: with use_sim_time the node's ROS clock
        # follows /clock, which only this node publishes
        if cfg["mode"] == "lockstep":
            steady_timer(self, 0.05, self._lockstep_tick)
        else:
            self._free_timer = steady_timer(self, self._free_period(), self._free_tick)
        steady_timer(self, 1.0, self._publish_status)
        self.sim_time_check = SimTimeCheck(self, [T.OBSERVATION, T.TRANSITION, T.ACTION])

    def _free_period(self) -> float:
        rtf = float(self.cfg["real_time_factor"])
        return self.dt / rtf if rtf > 0 else 1e-4

    def _apply_params(self, changed: dict) -> None:
        """Run-time parameter changes (the dynamic ones of ``params.SIM``)."""
        with self.lock:
            self.cfg.update(changed)
            if "real_time_factor" in changed and self.cfg["mode"] == "free":
                self.destroy_timer(self._free_timer)
                self._free_timer = steady_timer(self, self._free_period(), self._free_tick)

    # -- episode bookkeeping ---------------------------------------------------------------
    def _reset_slot(self, s: _TaskSlot) -> None:
        obs, _ = s.env.reset(seed=s.seed + s.episode)
        s.obs, s.step, s.episode_return = np.asarray(obs, float), 0, 0.0
        s.reward_in = 0.0
        s.waiting_since = None

    def _publish_obs(self, s: _TaskSlot) -> None:
        """Publish the state awaiting an action (lockstep: start the timeout clock)."""
        o = codec.Observation(s.id, s.episode, s.step, s.sim_time, s.obs, s.reward_in)
        self.pub_obs.publish(codec.to_msg(*codec.encode_observation(o)))
        s.waiting_since = time.monotonic()

    def _advance(self, s: _TaskSlot, action: np.ndarray, policy: str) -> None:
        """Step one task with ``action`` and publish everything the step produced."""
        env = s.env
        a = env.check_action(np.clip(action, env.action_space.low, env.action_space.high))
        s_prev = s.obs
        obs, reward, term, trunc, info = env.step(a)
        s.sim_time += self.dt
        s.last_action = a
        done = bool(term or trunc)
        tr = codec.Transition(s.id, s.episode, s.step, s.sim_time, float(reward), done,
                              s_prev, a, np.asarray(obs, float), policy)
        self.pub_tr.publish(codec.to_msg(*codec.encode_transition(tr)))
        rt = codec.RewardTerms(s.id, s.episode, s.step, float(reward),
                               info.get("reward_terms", {}))
        self.pub_rew.publish(codec.to_msg(*codec.encode_reward(rt)))
        s.episode_return += float(reward)
        self.counters["steps"] += 1
        self.pub_clock.publish(Clock(clock=self._stamp(min(x.sim_time for x in self.slots))))
        if done:
            # the episode's final state, for policies that learn from observations alone
            final = codec.Observation(s.id, s.episode, s.step + 1, s.sim_time,
                                      np.asarray(obs, float), float(reward),
                                      codec.TERMINATED if term else codec.TRUNCATED)
            self.pub_obs.publish(codec.to_msg(*codec.encode_observation(final)))
            er = codec.EpisodeReturn(s.id, s.episode, s.episode_return, s.step + 1, policy)
            self.pub_ret.publish(codec.to_msg(*codec.encode_episode_return(er)))
            self.counters["episodes"] += 1
            s.episode += 1
            if 0 < self.cfg["max_episodes"] <= s.episode:
                s.finished, s.waiting_since = True, None
                return
            self._reset_slot(s)
        else:
            s.obs, s.step, s.reward_in = np.asarray(obs, float), s.step + 1, float(reward)

    @staticmethod
    def _stamp(t: float):
        from builtin_interfaces.msg import Time
        sec = int(t)
        return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)

    # -- callbacks --------------------------------------------------------------------------
    def _on_action(self, msg) -> None:
        try:
            act = codec.decode_action(msg)
        except codec.CodecError as exc:
            self.counters["dropped_actions"] += 1
            self.get_logger().warning(f"dropped malformed action: {exc}", throttle_duration_sec=5)
            return
        with self.lock:
            s = self.by_id.get(act.task)
            if s is None or act.action.shape != s.last_action.shape:
                self.counters["dropped_actions"] += 1
                self.get_logger().warning(
                    f"dropped action for task {act.task!r} shape {act.action.shape}: hosted "
                    f"tasks {list(self.by_id)}", throttle_duration_sec=5)
                return
            if self.cfg["mode"] == "free":
                s.last_action = act.action
                return
            if s.finished or (act.episode, act.step) != (s.episode, s.step) \
                    or s.waiting_since is None:
                self.counters["stale_actions"] += 1
                return
            if self.paused:
                s.last_action = act.action
                return
            self._advance(s, act.action, act.policy)
            if not s.finished:
                self._publish_obs(s)

    def _ready(self) -> bool:
        if self.pub_obs.get_subscription_count() < 1 or \
                self.pub_tr.get_subscription_count() < self.cfg["min_subscribers"]:
            self.ready_since = None
            return False
        if self.ready_since is None:
            self.ready_since = time.monotonic()
        return time.monotonic() - self.ready_since >= self.cfg["start_delay_s"]

    def _lockstep_tick(self) -> None:
        with self.lock:
            if self.paused:
                return
            if not self.started:
                if not self._ready():
                    return
                self.started = True
                for s in self.slots:
                    self._publish_obs(s)
                return
            now = time.monotonic()
            for s in self.slots:
                if s.finished or s.waiting_since is None:
                    continue
                if now - s.waiting_since > self.cfg["action_timeout_s"]:
                    self.counters["lockstep_timeouts"] += 1
                    s.timeouts += 1
                    fb = s.last_action if self.cfg["fallback"] == "hold" else \
                        np.zeros_like(s.last_action)
                    self._advance(s, fb, "fallback")
                    if not s.finished:
                        self._publish_obs(s)

    def _free_tick(self) -> None:
        with self.lock:
            if self.paused:
                return
            for s in self.slots:
                if not s.finished:
                    self._publish_obs(s)
                    self._advance(s, s.last_action, "free")

    def _on_reset(self, request, response):
        with self.lock:
            self.delivered = False
            for s in self.slots:
                s.episode, s.sim_time, s.finished = 0, 0.0, False
                self._reset_slot(s)
                if self.started and self.cfg["mode"] == "lockstep" and not self.paused:
                    self._publish_obs(s)
        response.success, response.message = True, f"reset {len(self.slots)} tasks"
        return response

    def _on_pause(self, request, response):
        with self.lock:
            was = self.paused
            self.paused = bool(request.data)
            if was and not self.paused and self.started and self.cfg["mode"] == "lockstep":
                for s in self.slots:
                    if not s.finished:
                        self._publish_obs(s)
        response.success = True
        response.message = "paused" if self.paused else "running"
        return response

    def _publish_status(self) -> None:
        st = DiagnosticStatus(name="sim_node", hardware_id="mujoco")
        st.level = DiagnosticStatus.OK if self.counters["lockstep_timeouts"] == 0 \
            else DiagnosticStatus.WARN
        finished = all(s.finished for s in self.slots)
        if finished and not self.delivered:
            # 'finished' promises that every reliable subscriber (recorder, aedist_node) has
            # received every message: wait for their acknowledgements first
            from rclpy.duration import Duration
            self.delivered = all(
                p.wait_for_all_acked(Duration(seconds=10.0))
                for p in (self.pub_obs, self.pub_tr, self.pub_rew, self.pub_ret))
            if not self.delivered:
                self.get_logger().warning("not every subscriber acknowledged the last "
                                          "messages within 10 s")
                self.delivered = True
        st.message = "finished" if finished else ("paused" if self.paused else "running")
        st.values = [KeyValue(key=k, value=str(v)) for k, v in self.counters.items()]
        st.values += [KeyValue(key=f"episode/{s.id}", value=str(s.episode)) for s in self.slots]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(arr)
        self._publish_diagnostics(st.message, arr.header.stamp)

    def _publish_diagnostics(self, state: str, stamp) -> None:
        """/diagnostics: one status per task and a summary (:mod:`aedist_ros.ros.diagnostics`)."""
        if state == "running" and not self.started and self.cfg["mode"] == "lockstep":
            state = "waiting for subscribers"
        tasks = [{"id": s.id, "episode": s.episode, "step": s.step, "sim_time": s.sim_time,
                  "lockstep_timeouts": s.timeouts, "finished": s.finished} for s in self.slots]
        statuses = D.sim_statuses(self.get_namespace(), self.get_name(), tasks, self.counters,
                                  state)
        self.pub_diag.publish(D.to_msg(statuses, stamp))

    @property
    def finished(self) -> bool:
        """True once every task reached ``max_episodes``."""
        return all(s.finished for s in self.slots)


def main(args=None) -> int:
    """Console script ``sim_node``."""
    return run_nodes([SimNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
