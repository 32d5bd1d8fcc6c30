"""aedist_node: buffers every task's transitions and publishes per-task transfer distances.

Transitions go through :class:`aedist_ros.scoring.Intake` (the ingestion score_bag uses too):
malformed, mis-shaped and out-of-range ones are dropped and counted; those of task ids no sim
announced on ``aedist/sim/tasks`` are held and not scored unless ``score_unannounced``. Each
round (every ``score_period_s`` and on the ``score_now`` service) scores one snapshot of the
buffers with :func:`aedist_ros.scoring.score_configured`, the function ``score_bag`` uses
offline, and publishes one DiagnosticStatus per task on ``aedist/scores`` and the plain number
on ``aedist/score/<task>``; the counts in a reply or status are those of the snapshot scored.

``score_now`` (std_srvs/Trigger) with ``expect_received`` = N > 0 waits until N transitions
were received and scores exactly that snapshot (taken under the intake's lock); after
``score_now_timeout_s`` it answers success false with the counts so far.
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
                                     run_nodes, status_array, steady_timer, warn_dropped)
from aedist_ros.ros import codec, diagnostics as D, params as P, topics as T
from aedist_ros.scoring import Intake, score_configured

_LEVEL = {"ok": DiagnosticStatus.OK, "insufficient_data": DiagnosticStatus.WARN}


class AEDistNode(Node):
    """Subscribes to ``aedist/transition``; publishes ``aedist/scores`` and per-task scores."""

    node_name = "aedist_node"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.cfg = declare_and_read(self, P.AEDIST, self._apply_params)
        self.metric_config = json.loads(self.cfg["metric_config"])
        self.intake = Intake(int(self.cfg["max_samples_per_task"]),
                             bool(self.cfg["score_unannounced"]))
        self.last_table, self.last_counts = None, {}
        self._stopping = threading.Event()
        rx, work = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()
        hot_subscription(self, Float64MultiArray, T.TRANSITION, self._on_transition,
                         "reliable_deep", callback_group=rx)
        self.create_subscription(Float64MultiArray, T.SIM_TASKS, self._on_tasks,
                                 qos("task_list", subscriber=True), callback_group=rx)
        self.pub_scores = self.create_publisher(DiagnosticArray, T.SCORES,
                                                qos("reliable_latched"))
        self.pub_status = self.create_publisher(DiagnosticArray, T.METRIC_STATUS,
                                                qos("reliable_latched"))
        self.pub_task = {}
        self.create_service(Trigger, T.SRV_SCORE_NOW, self._on_score_now, callback_group=work)
        self._work_group = work
        self._score_timer = None
        self._set_score_timer()
        steady_timer(self, 1.0, self._publish_status)
        # /diagnostics about once a second (wall time, as diagnostic tools expect)
        self.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS,
                                              qos("reliable_deep"))
        steady_timer(self, 1.0, self.publish_diagnostics)
        self.sim_time_check = SimTimeCheck(self, [T.TRANSITION])

    def _set_score_timer(self) -> None:
        if self._score_timer is not None:
            self.destroy_timer(self._score_timer)
            self._score_timer = None
        if self.cfg["score_on_timer"]:
            self._score_timer = self.create_timer(float(self.cfg["score_period_s"]),
                                                  self.score_round,
                                                  callback_group=self._work_group)

    def _apply_params(self, changed: dict) -> None:
        """Run-time parameter changes (the dynamic ones of ``params.AEDIST``): the next
        round uses them (a new dict: a round running now keeps the one it read)."""
        self.cfg = {**self.cfg, **changed}
        self.metric_config = json.loads(self.cfg["metric_config"])
        if {"score_period_s", "score_on_timer"} & set(changed):
            self._set_score_timer()

    @property
    def received(self) -> int:
        """Transitions buffered for scoring."""
        return self.intake.counts["received"]

    @property
    def dropped(self) -> int:
        """Transitions rejected (malformed, dimension mismatch, out of range)."""
        return self.intake.counts["dropped"]

    def _on_transition(self, msg) -> None:
        why = self.intake.add_message(msg)
        if why is not None:
            warn_dropped(self, "transition", self.dropped, why)

    def _on_tasks(self, msg) -> None:
        try:
            tasks = codec.decode_task_list(msg)
        except codec.CodecError as exc:
            self.get_logger().warning(f"ignored a malformed task list: {exc}")
            return
        self.intake.announce(tasks)

    def score_round(self, snapshot=None):
        """Train on the source and publish the scores of one ``(buffers, counts)`` snapshot
        (default: taken now); returns the table (its counts are ``last_counts``)."""
        buffers, counts = snapshot if snapshot is not None else self.intake.snapshot()
        table = score_configured(buffers, self.cfg, stop=self._stopping.is_set)
        if table.status == "interrupted":
            return table
        self.last_table, self.last_counts = table, counts
        self._publish(table, counts)
        return table

    def _publish(self, table, counts: dict) -> None:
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
                         KeyValue(key="status", value=s.status)]
            st.values += [KeyValue(key=k, value=str(v)) for k, v in counts.items()]
            arr.status.append(st)
            if s.distance is not None:
                if s.task not in self.pub_task:
                    self.pub_task[s.task] = self.create_publisher(
                        Float64, T.score_topic(s.task), qos("reliable_latched"))
                self.pub_task[s.task].publish(Float64(data=float(s.distance)))
        self.pub_scores.publish(arr)

    def request_stop(self) -> None:
        """Shutting down: end a training round or a score_now wait in progress now."""
        self._stopping.set()
        self.intake.interrupt()

    def _publish_status(self) -> None:
        counts = self.intake.counters()
        self.pub_status.publish(status_array(
            self, "aedist_node", counts, warn=bool(counts["dropped"] or counts["sequence_gaps"]),
            message=f"{len(self.intake.announced)} announced tasks"))

    def publish_diagnostics(self) -> None:
        """One status per scored task and a summary (:mod:`aedist_ros.ros.diagnostics`)."""
        statuses = D.score_statuses(self.get_namespace(), self.get_name(), self.last_table,
                                    self.received, self.dropped)
        self.pub_diag.publish(D.to_msg(statuses, self.get_clock().now().to_msg()))

    def _on_score_now(self, request, response):
        expect = int(self.get_parameter("expect_received").value)
        if expect > 0:
            timeout = float(self.get_parameter("score_now_timeout_s").value)
            reached, buffers, counts = self.intake.wait_snapshot(expect, timeout)
            if not reached:
                response.success = False
                response.message = json.dumps(dict(
                    status="timeout", message=f"received {counts['received']} of the "
                    f"{expect} transitions expected within {timeout:g} s", **counts))
                return response
            table = self.score_round((buffers, counts))
        else:
            table = self.score_round()
        response.success = table.status == "ok"
        doc = table.to_dict()
        doc.update(self.last_counts)
        response.message = json.dumps(doc)
        return response


def main(args=None) -> int:
    """Console script ``aedist_node``."""
    return run_nodes([AEDistNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
