"""The learnable tensegrity in the graph: a gait-residual checkpoint served by policy_node to a
sim_node hosting the landing-control tensegrity (one decision per landing), over real DDS."""
import json

import numpy as np
import torch
from rclpy.parameter import Parameter

from graph_utils import ros_graph, wait_for

SHORT = {"control": "landing", "episode_seconds": 3.0}
SPECS = ["tensegrity_incline:incline=0", "tensegrity_incline:incline=10"]


def test_policy_node_serves_a_gait_residual_policy_to_a_landing_control_sim(tmp_path):
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.gait_policy import make_policy
    from aedist_ros.nodes.common import qos
    from aedist_ros.nodes.policy_node import PolicyNode
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import codec, topics as T
    from aedist_ros.sim import make_env
    from aedist_ros.sim.tensegrity import make_task

    env = make_env("tensegrity_incline", task=make_task(0.0), **SHORT)
    dims = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    torch.manual_seed(0)
    ckpt = tmp_path / "gait.safetensors"
    save_checkpoint(ckpt, make_policy("gait_residual", *dims, (8,), "tanh", 0.1, SHORT),
                    {"family": "tensegrity_incline", "env_kwargs": SHORT,
                     "policy_class": "gait_residual"})
    with ros_graph() as g:
        trs = []
        tap = g.node("tap")
        tap.create_subscription(Float64MultiArray, T.TRANSITION,
                                lambda m: trs.append(codec.decode_transition(m)),
                                qos("reliable_deep"))
        g.add(PolicyNode(context=g.context, parameter_overrides=[
            Parameter("checkpoint", value=str(ckpt)), Parameter("deterministic", value=True),
            Parameter("adapt_after_episodes", value=0)]))
        sim = g.add(SimNode(context=g.context, parameter_overrides=[
            Parameter("task_ids", value=["flat", "up10"]), Parameter("task_specs", value=SPECS),
            Parameter("env_kwargs", value=json.dumps(SHORT)), Parameter("max_episodes", value=1),
            Parameter("horizon", value=1000), Parameter("min_subscribers", value=1),
            Parameter("min_action_publishers", value=1)]))
        wait_for(lambda: sim.finished, 120, what="one episode of each task")
        wait_for(lambda: len(trs) == sim.counters["steps"], 30, what="every transition")
    assert sim.counters["lockstep_timeouts"] == 0 and sim.counters["dropped_actions"] == 0
    assert sim.counters["episodes"] == 2 and {t.task for t in trs} == {"flat", "up10"}
    assert all(t.policy == "meta" and t.a.shape == (dims[1],) for t in trs)
    assert all(t.s.shape == (dims[0],) and np.isfinite(t.s_next).all() for t in trs)
    # a 3 s episode holds a few landings, each one decision
    per_task = {k: sum(t.task == k for t in trs) for k in ("flat", "up10")}
    assert all(1 <= n < 60 for n in per_task.values()), per_task
