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

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from aedist_ros.lockstep import LockstepEngine, make_slots
from aedist_ros.nodes.common import (SimTimeCheck, StartupError, declare_and_read,
                                     hot_publisher, hot_subscription, qos, run_nodes,
                                     steady_timer)
from aedist_ros.ros import codec, diagnostics as D, params as P, topics as T

#: the codec's encoder per record kind the engine emits (``clock`` is a rosgraph Clock)
_ENCODERS = {"observation": codec.encode_observation, "transition": codec.encode_transition,
             "reward": codec.encode_reward, "episode_return": codec.encode_episode_return}


def _sec_nsec(t: float) -> tuple[int, int]:
    """Seconds and nanoseconds of a sim time ``t`` (s), as ``builtin_interfaces/Time``."""
    sec = int(t)
    return sec, int(round((t - sec) * 1e9)) % 1_000_000_000


class SimNode(Node):
    """Hosts the configured tasks through :class:`aedist_ros.lockstep.LockstepEngine`."""

    node_name = "sim_node"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.cfg = cfg = declare_and_read(self, P.SIM, self._apply_params)
        try:
            slots = make_slots(cfg["task_ids"], cfg["task_specs"], horizon=cfg["horizon"],
                               env_kwargs=json.loads(cfg["env_kwargs"]), seed=cfg["seed"])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        arr = Float64MultiArray
        self.pubs = {k: hot_publisher(self, arr, t, "reliable_deep") for k, t in (
            ("observation", T.OBSERVATION), ("transition", T.TRANSITION),
            ("reward", T.REWARD), ("episode_return", T.EPISODE_RETURN))}
        self.pub_clock = hot_publisher(self, Clock, T.CLOCK, "clock")
        self._out_msgs: dict = {}       # one message per topic, refilled by every _emit
        self.engine = LockstepEngine(
            slots, self._emit, mode=cfg["mode"], action_timeout_s=cfg["action_timeout_s"],
            fallback=cfg["fallback"], max_episodes=cfg["max_episodes"],
            paused=cfg["start_paused"], step_threads=cfg["step_threads"])
        self.slots, self.counters = self.engine.slots, self.engine.counters
        self.dt = self.engine.dt
        self.lock = threading.Lock()
        self.pub_status = self.create_publisher(DiagnosticArray, T.SIM_STATUS,
                                                qos("reliable_latched"))
        self.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS, qos("reliable_deep"))
        self.sub_action = hot_subscription(self, arr, T.ACTION, self._on_action, "reliable_deep")
        self.create_service(Trigger, T.SRV_SIM_RESET, self._on_reset)
        self.create_service(SetBool, T.SRV_SIM_PAUSE, self._on_pause)
        self.ready_since = None
        self.delivered = False
        # the hosted tasks, latched: aedist_node scores only announced tasks
        self.pub_tasks = self.create_publisher(arr, T.SIM_TASKS, qos("task_list"))
        self.pub_tasks.publish(codec.to_msg(*codec.encode_task_list(self.engine.task_list())))
        # the sim's own timers run on the steady clock: with use_sim_time the node's ROS clock
        # follows /clock, which only this node publishes
        if cfg["mode"] == "lockstep":
            steady_timer(self, 0.05, self._lockstep_tick)
        else:
            self._free_timer = steady_timer(self, self._free_period(), self._free_tick)
        steady_timer(self, 1.0, self._publish_status)
        self.sim_time_check = SimTimeCheck(self, [T.OBSERVATION, T.TRANSITION, T.ACTION])

    @property
    def paused(self) -> bool:
        return self.engine.paused

    @property
    def started(self) -> bool:
        return self.engine.started

    @property
    def finished(self) -> bool:
        """True once every task reached ``max_episodes``."""
        return self.engine.finished

    def _free_period(self) -> float:
        rtf = float(self.cfg["real_time_factor"])
        return self.dt / rtf if rtf > 0 else 1e-4

    def _apply_params(self, changed: dict) -> None:
        """Run-time parameter changes (the dynamic ones of ``params.SIM``)."""
        with self.lock:
            self.cfg.update(changed)
            if "action_timeout_s" in changed:
                self.engine.action_timeout_s = float(changed["action_timeout_s"])
            if "fallback" in changed:
                self.engine.fallback = changed["fallback"]
            if "real_time_factor" in changed and self.cfg["mode"] == "free":
                self.destroy_timer(self._free_timer)
                self._free_timer = steady_timer(self, self._free_period(), self._free_tick)

    def _emit(self, kind: str, record) -> None:
        # one message object per topic, refilled for every publish (rclpy serialises it in
        # publish; the engine emits under self.lock): no message built on the lockstep path
        msgs = self._out_msgs
        if kind == "clock":
            msg = msgs.get(kind)
            if msg is None:
                msg = msgs[kind] = Clock()
            msg.clock.sec, msg.clock.nanosec = _sec_nsec(record)
            self.pub_clock.publish(msg)
        else:
            msg = msgs[kind] = codec.to_msg(*_ENCODERS[kind](record), msgs.get(kind))
            self.pubs[kind].publish(msg)

    # -- callbacks --------------------------------------------------------------------------
    def _on_action(self, msg) -> None:
        try:
            act = codec.decode_action(msg)
        except codec.CodecError as exc:
            with self.lock:
                self.counters["dropped_actions"] += 1
            self.get_logger().warning(f"dropped malformed action: {exc}", throttle_duration_sec=5)
            return
        with self.lock:
            why = self.engine.on_action(act)
        if why == "dropped":
            self.get_logger().warning(
                f"dropped action for task {act.task!r} shape {act.action.shape}: hosted "
                f"tasks {list(self.engine.by_id)}", throttle_duration_sec=5)

    def _ready(self) -> bool:
        """Lockstep start: the policy reads the observations and its action writer is matched
        (``min_action_publishers``), the transitions have ``min_subscribers`` readers, and
        ``start_delay_s`` has passed since all of that first held."""
        if self.pubs["observation"].get_subscription_count() < 1 or \
                self.pubs["transition"].get_subscription_count() < self.cfg["min_subscribers"] \
                or self.sub_action.get_publisher_count() < self.cfg["min_action_publishers"] \
                or not self._actors_read_observations():
            self.ready_since = None
            return False
        if self.ready_since is None:
            self.ready_since = time.monotonic()
        return time.monotonic() - self.ready_since >= self.cfg["start_delay_s"]

    def _actors_read_observations(self) -> bool:
        """Every node that publishes actions has an observation reader this node's writer has
        matched: another reader of the observations (a recorder) does not stand in for the
        policy's, whose first observation would otherwise be lost (and its step time out)."""
        actors = {(i.node_namespace, i.node_name)
                  for i in self.get_publishers_info_by_topic(self.sub_action.topic_name)}
        if not actors:
            return True
        readers = self.get_subscriptions_info_by_topic(self.pubs["observation"].topic_name)
        have = {(i.node_namespace, i.node_name) for i in readers}
        return actors <= have and \
            self.pubs["observation"].get_subscription_count() >= len(readers)

    def _lockstep_tick(self) -> None:
        with self.lock:
            if self.engine.paused:
                return
            if not self.engine.started:
                if self._ready():
                    self.engine.start()
                return
            self.engine.tick()

    def _free_tick(self) -> None:
        with self.lock:
            self.engine.free_tick()

    def _on_reset(self, request, response):
        with self.lock:
            self.delivered = False
            self.engine.reset()
        response.success, response.message = True, f"reset {len(self.slots)} tasks"
        return response

    def _on_pause(self, request, response):
        with self.lock:
            self.engine.set_paused(request.data)
        response.success = True
        response.message = "paused" if self.paused else "running"
        return response

    def _publish_status(self) -> None:
        st = DiagnosticStatus(name="sim_node", hardware_id="mujoco")
        st.level = DiagnosticStatus.OK if self.counters["lockstep_timeouts"] == 0 \
            else DiagnosticStatus.WARN
        finished = self.finished
        if finished and not self.delivered:
            # 'finished' promises that every reliable subscriber (recorder, aedist_node) has
            # received every message: wait for their acknowledgements first
            from rclpy.duration import Duration
            self.delivered = all(p.wait_for_all_acked(Duration(seconds=10.0))
                                 for p in self.pubs.values())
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

    def destroy_node(self):
        self.engine.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Console script ``sim_node``."""
    return run_nodes([SimNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
