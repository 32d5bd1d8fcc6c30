"""aedist_node: buffers every task's transitions and publishes per-task transfer distances.

Tasks are discovered from the transitions themselves (a task that appears at run time is
scored from the next round on). Each round (every ``score_period_s`` and on the
``score_now`` service) calls :func:`aedist_ros.scoring.score_tasks`, the same function
``score_bag`` uses offline, and publishes one DiagnosticStatus per task on ``aedist/scores``
and the plain number on ``aedist/score/<task>``.
"""
from __future__ import annotations

import json
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from aedist_ros.nodes.common import (SimTimeCheck, declare_and_read, hot_subscription, qos,
                                     run_nodes, steady_timer)
from aedist_ros.ros import codec, diagnostics as D, params as P, topics as T
from aedist_ros.scoring import DimensionMismatch, TaskBuffers, score_tasks

_LEVEL = {"ok": DiagnosticStatus.OK, "insufficient_data": DiagnosticStatus.WARN}


class AEDistNode(Node):
    """Subscribes to ``aedist/transition``; publishes ``aedist/scores`` and per-task scores."""

    def __init__(self, **kwargs):
        super().__init__("aedist_node", **kwargs)
        self.cfg = declare_and_read(self, P.AEDIST)
        self.metric_config = json.loads(self.cfg["metric_config"])
        self.buffers = TaskBuffers(int(self.cfg["max_samples_per_task"]))
        self.lock = threading.Lock()
        self.dropped = 0
        self.received = 0
        self.last_table = None
        rx, work = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()
        hot_subscription(self, Float64MultiArray, T.TRANSITION, self._on_transition,
                         "reliable_deep", callback_group=rx)
        self.pub_scores = self.create_publisher(DiagnosticArray, T.SCORES,
                                                qos("reliable_latched"))
        self.pub_task = {}
        self.create_service(Trigger, T.SRV_SCORE_NOW, self._on_score_now, callback_group=work)
        if self.cfg["score_on_timer"]:
            self.create_timer(float(self.cfg["score_period_s"]), self.score_round,
                              callback_group=work)
        # /diagnostics about once a second (wall time, as diagnostic tools expect)
        self.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS,
                                              qos("reliable_deep"))
        steady_timer(self, 1.0, self.publish_diagnostics)
        self.sim_time_check = SimTimeCheck(self, [T.TRANSITION])

    def _on_transition(self, msg) -> None:
        try:
            t = codec.decode_transition(msg)
            with self.lock:
                self.buffers.add(t)
                self.received += 1
        except (codec.CodecError, DimensionMismatch) as exc:
            self.dropped += 1
            self.get_logger().warning(f"dropped transition ({self.dropped} so far): {exc}",
                                      throttle_duration_sec=5)

    def score_round(self):
        """Train on the source and publish the scores of every task seen so far."""
        with self.lock:
            snapshot = TaskBuffers(self.buffers.max_per_task)
            for task in self.buffers.tasks:
                snapshot.extend(self.buffers.rows(task))
        cfg = self.cfg
        table = score_tasks(snapshot, cfg["source"], cfg["metric"], self.metric_config,
                            seed=int(cfg["seed"]),
                            min_source_samples=int(cfg["min_source_samples"]),
                            min_target_samples=int(cfg["min_target_samples"]),
                            holdout_fraction=float(cfg["holdout_fraction"]))
        self.last_table = table
        self._publish(table)
        return table

    def _publish(self, table) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for s in table.scores:
            st = DiagnosticStatus(name=s.task, hardware_id="aedist_node",
                                  level=_LEVEL.get(s.status, DiagnosticStatus.ERROR),
                                  message=s.message or s.status)
            st.values = [KeyValue(key="distance",
                                  value="" if s.distance is None else repr(s.distance)),
                         KeyValue(key="n_samples", value=str(s.n_samples)),
                         KeyValue(key="source", value=table.source),
                         KeyValue(key="metric", value=table.metric),
                         KeyValue(key="status", value=s.status),
                         KeyValue(key="dropped", value=str(self.dropped)),
                         KeyValue(key="received", value=str(self.received))]
            arr.status.append(st)
            if s.distance is not None:
                if s.task not in self.pub_task:
                    self.pub_task[s.task] = self.create_publisher(
                        Float64, T.score_topic(s.task), qos("reliable_latched"))
                self.pub_task[s.task].publish(Float64(data=float(s.distance)))
        self.pub_scores.publish(arr)

    def publish_diagnostics(self) -> None:
        """One status per scored task and a summary (:mod:`aedist_ros.ros.diagnostics`)."""
        statuses = D.score_statuses(self.get_namespace(), self.get_name(), self.last_table,
                                    self.received, self.dropped)
        self.pub_diag.publish(D.to_msg(statuses, self.get_clock().now().to_msg()))

    def _on_score_now(self, request, response):
        table = self.score_round()
        response.success = table.status == "ok"
        doc = table.to_dict()
        doc.update(received=self.received, dropped=self.dropped)
        response.message = json.dumps(doc)
        return response


def main(args=None) -> int:
    """Console script ``aedist_node``."""
    return run_nodes([AEDistNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
