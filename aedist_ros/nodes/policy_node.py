"""policy_node: serves the meta-policy's actions per task and adapts online (few-shot).

Observations in, actions out (tagged ``meta`` or ``adapted``). Each observation carries the
reward of the step that led to it and a done flag, so the policy's own (obs, action) pairs
plus the next observation feed :class:`aedist_ros.learn.online.OnlineAdapter`, which takes
the inner-loop step for a task after ``adapt_after_episodes`` of its episodes. Everything
arrives on one topic in order, so whether an episode runs on the meta or the adapted
parameters does not depend on message timing (lockstep determinism).
"""
from __future__ import annotations

import json

import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.online import OnlineAdapter
from aedist_ros.nodes.common import (StartupError, declare_and_read, hot_publisher,
                                     hot_subscription, qos, run_nodes, status_array,
                                     steady_timer, warn_dropped)
from aedist_ros.ros import codec, params as P, topics as T
from aedist_ros.sim.conventions import check_served


class PolicyNode(Node):
    """Answers ``aedist/observation`` with ``aedist/action``; publishes adaptation events."""

    node_name = "policy_node"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.cfg = cfg = declare_and_read(self, P.POLICY)
        torch.set_num_threads(1)
        try:
            ckpt = load_checkpoint(cfg["checkpoint"])
            policy = ckpt.make_policy()
            mconf = ckpt.typed_config(missing_ok=True)   # None: saved without a config
        except CheckpointError as exc:
            raise StartupError(str(exc)) from None
        self.obs_dim, self.act_dim = policy.obs_dim, policy.act_dim
        try:
            check_served(mconf.family if mconf else "", cfg["convention"],
                         f"checkpoint {cfg['checkpoint']}")
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.adapter = OnlineAdapter(
            policy, adapt_after=int(cfg["adapt_after_episodes"]),
            max_steps=int(cfg["adapt_steps"]), step_size=float(cfg["adapt_step_size"]),
            gamma=(mconf or MAMLConfig).gamma, gae_lambda=(mconf or MAMLConfig).gae_lambda,
            seed=int(cfg["seed"]), deterministic=bool(cfg["deterministic"]),
            inner_params=getattr(mconf, "inner_params", "all"),
            inner_lr=ckpt.inner_lr or None)
        self.family = mconf.family if mconf else ""
        self.dropped = 0
        self.served = 0
        self.pending: dict[str, tuple] = {}   # task -> (episode, step, obs, action) served
        self.pub_act = hot_publisher(self, Float64MultiArray, T.ACTION, "reliable_deep")
        # actions wait here until the action writer has matched a reader (the sim's): a
        # volatile writer drops what it publishes before discovery completes
        self.unsent: list = []
        steady_timer(self, 0.02, self._flush)
        self.pub_events = self.create_publisher(String, T.POLICY_EVENTS, qos("reliable_latched"))
        hot_subscription(self, Float64MultiArray, T.OBSERVATION, self._on_obs, "reliable_deep")
        self.pub_status = self.create_publisher(DiagnosticArray, T.POLICY_STATUS,
                                                qos("reliable_latched"))
        self.create_timer(1.0, lambda: self.pub_status.publish(status_array(
            self, "policy_node", {"served": self.served, "dropped": self.dropped},
            warn=self.dropped > 0)))
        self.create_service(Trigger, T.SRV_POLICY_ADAPT, self._on_adapt)
        self.create_service(Trigger, T.SRV_POLICY_RESET, self._on_reset)
        self.get_logger().info(f"serving {cfg['checkpoint']} (obs {self.obs_dim}, act "
                               f"{self.act_dim}, trained on {self.family or 'unknown'})")
        if mconf and mconf.env_kwargs:
            self.get_logger().info(
                f"the policy was trained with env_kwargs {json.dumps(mconf.env_kwargs)}: "
                f"run sim_node with the same env_kwargs (bringup copies them)")

    def _drop(self, why: str) -> None:
        self.dropped += 1
        warn_dropped(self, "message", self.dropped, why)

    def _on_obs(self, msg) -> None:
        try:
            o = codec.decode_observation(msg)
        except codec.CodecError as exc:
            return self._drop(str(exc))
        if o.obs.size != self.obs_dim:
            return self._drop(f"task {o.task!r}: observation has {o.obs.size} dims, the "
                              f"policy expects {self.obs_dim}")
        prev = self.pending.pop(o.task, None)
        if prev is not None and (prev[0], prev[1] + 1) == (o.episode, o.step):
            # the step (s, a) we served ended in this state with this reward
            event = self.adapter.record(o.task, o.episode, prev[2], prev[3], o.reward, o.obs,
                                        o.done != codec.RUNNING, o.done == codec.TERMINATED)
            if event is not None:
                self._publish_event(event.to_dict())
        if o.done != codec.RUNNING:
            return
        a = self.adapter.act(o.task, o.obs)
        self.pending[o.task] = (o.episode, o.step, o.obs, a)
        act = codec.Action(o.task, o.episode, o.step, a, self.adapter.tag(o.task))
        self.unsent.append(codec.to_msg(*codec.encode_action(act)))
        self.served += 1
        self._flush()

    def _flush(self) -> None:
        """Publish the waiting actions, in order, once the action writer has a reader."""
        if self.unsent and self.pub_act.get_subscription_count() > 0:
            for msg in self.unsent:
                self.pub_act.publish(msg)
            self.unsent.clear()

    def _publish_event(self, event: dict) -> None:
        self.pub_events.publish(String(data=json.dumps(event)))
        self.get_logger().info(f"adaptation: {event}")

    def _on_adapt(self, request, response):
        events = [e.to_dict() for e in
                  (self.adapter.adapt_now(t) for t in list(self.adapter.tasks)) if e]
        for e in events:
            self._publish_event(e)
        response.success = bool(events)
        response.message = json.dumps(events) if events else "no task had complete episodes"
        return response

    def _on_reset(self, request, response):
        self.adapter.reset()
        self._publish_event({"event": "reset", "task": "*"})
        response.success, response.message = True, "all tasks back on the meta-parameters"
        return response


def main(args=None) -> int:
    """Console script ``policy_node``."""
    return run_nodes([PolicyNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
