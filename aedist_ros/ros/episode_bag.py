"""Episode batches into a rosbag2 (MCAP) bag in the codec layout: the offline bag writer of
``reproduce`` (CDR bytes from rclpy, so it lives on the ROS side; the cores only call it).
"""
from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, Optional

import numpy as np


class BagRecorder:
    """Transitions of episode batches into one rosbag2 (MCAP) bag, codec layout.

    Every valid step of a batch becomes one ``std_msgs/msg/Float64MultiArray`` on
    ``/aedist/transition`` whose label carries the task id and the policy tag (``meta`` for
    meta-policy rollouts, ``adapted`` for fine-tuned ones, ``random`` for the learner without
    transfer, ``expert`` for expert rollouts). Episode numbers count up per task id, so every
    episode of a task id is distinct; log times advance by the control period. CDR bytes come
    from ``rclpy.serialization.serialize_message`` (imported here, lazily).
    """

    def __init__(self, bag_dir: Path, dt: float = 0.05,
                 trajs_per_batch: Optional[int] = None) -> None:
        from aedist_ros.bag.qos import QosProfile
        from aedist_ros.bag.writer import BagWriter
        from aedist_ros.ros import topics as T
        self.path = Path(bag_dir)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = BagWriter(self.path)
        self.topic = T.full_name(T.TRANSITION)
        rel, dur, depth = T.QOS["reliable_deep"]
        self.writer.add_topic(self.topic, T.F64_ARRAY,
                              [QosProfile(depth=depth, reliability=rel, durability=dur)])
        self.dt = float(dt)
        self.trajs_per_batch = trajs_per_batch
        self._episodes: dict[str, int] = {}
        self._t_ns = 1_000_000_000
        self.count = 0
        self.task_ids: "OrderedDict[str, int]" = OrderedDict()

    def add(self, tid: str, batch: Any, policy: str) -> None:
        """Write the valid transitions of one EpisodeBatch (at most ``trajs_per_batch`` of its
        trajectories) under task id ``tid``."""
        from rclpy.serialization import serialize_message
        from aedist_ros.ros import codec
        tr = batch.to_transitions()
        valid = batch.mask.numpy().T > 0.5
        done = batch.terminated.numpy().T[valid]
        base = self._episodes.get(tid, 0)
        n_eps = int(batch.batch_size)
        rows = np.arange(len(tr["step"]))
        if self.trajs_per_batch is not None and n_eps > self.trajs_per_batch:
            n_eps = int(self.trajs_per_batch)
            rows = rows[tr["episode"] < n_eps]
        msg = None
        for i in rows:
            t = codec.Transition(task=tid, episode=base + int(tr["episode"][i]),
                                 step=int(tr["step"][i]),
                                 sim_time=float(tr["step"][i]) * self.dt,
                                 reward=float(tr["reward"][i]), done=bool(done[i]),
                                 s=tr["s"][i], a=tr["a"][i], s_next=tr["s_next"][i],
                                 policy=policy)
            label, data = codec.encode_transition(t)
            msg = codec.to_msg(label, data, msg)
            self.writer.write(self.topic, serialize_message(msg), self._t_ns)
            self._t_ns += int(self.dt * 1e9)
        self._episodes[tid] = base + n_eps
        self.count += len(rows)
        self.task_ids[tid] = self.task_ids.get(tid, 0) + len(rows)

    def close(self) -> dict:
        """Finish the bag; its summary (path, messages, task ids)."""
        self.writer.close()
        size = sum(p.stat().st_size for p in self.path.glob("*") if p.is_file())
        return {"path": str(self.path), "messages": int(self.count), "bytes": int(size),
                "task_ids": dict(self.task_ids)}
