"""Closed-loop lockstep control rate through the real nodes, against raw rclpy ping-pong.

SimNode and PolicyNode (the production classes) run in one process on a
SingleThreadedExecutor, like the ping-pong baseline (two nodes, one executor, an 80-double
Float64MultiArray), measured in the same run. A lockstep step moves three messages out of the
sim (observation, transition, reward), /clock once per round of the tasks (when the slowest
task's sim time advances) and one message back (the action), and the policy
evaluates its MLP, so the ratio measures the graph's overhead over the transport's ceiling.
Several tasks run once per ``--step-threads`` value (sim_node's ``step_threads``: 1 steps
each task as its action arrives, 2 steps the awaiting tasks together on two threads).
Prints one JSON object.

``--emit-ab N`` instead runs 4 tensegrity tasks N times with sim_node's publishing as before
(a fresh message object per publish) and N times as now (one message per topic, refilled),
alternately, beside ping-pong: ``emit_ab`` lists the rates and the median ratio. ``--clock-ab
N`` does the same for the engine's /clock (every task step as before / once per round as now):
``clock_ab``.

    python benchmarks/bench_graph_lockstep.py [--seconds 5] [--tasks 1 4] [--step-threads 1 2]
    python benchmarks/bench_graph_lockstep.py --emit-ab 3 [--seconds 4]
    python benchmarks/bench_graph_lockstep.py --clock-ab 3 [--seconds 4]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from benchlib import add_out_argument, emit, machine  # noqa: E402


def lockstep_rate(family_spec: str, n_tasks: int, seconds: float, obs_dim: int,
                  act_dim: int, hidden=(100, 100), domain: int = 77,
                  step_threads: int = 1) -> dict:
    """Sim steps/s (all tasks together) of SimNode + PolicyNode in lockstep."""
    import rclpy
    import torch
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.policy import GaussianMLPPolicy
    from aedist_ros.nodes.policy_node import PolicyNode
    from aedist_ros.nodes.sim_node import SimNode

    torch.manual_seed(0)
    ckpt = os.path.join(tempfile.mkdtemp(), "policy.safetensors")
    save_checkpoint(ckpt, GaussianMLPPolicy(obs_dim, act_dim, hidden=hidden),
                    config={"family": family_spec.split(":")[0]})
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        ids = [f"t{i}" for i in range(n_tasks)]
        sim = SimNode(context=ctx, parameter_overrides=[
            Parameter("task_ids", value=ids),
            Parameter("task_specs", value=[family_spec] * n_tasks),
            Parameter("horizon", value=200), Parameter("max_episodes", value=0),
            Parameter("step_threads", value=step_threads)])
        pol = PolicyNode(context=ctx, parameter_overrides=[
            Parameter("checkpoint", value=ckpt), Parameter("adapt_after_episodes", value=0)])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(sim)
        ex.add_node(pol)
        deadline = time.monotonic() + 20
        while not sim.started and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(200):   # warm-up
            ex.spin_once(timeout_sec=0.1)
        s0, t0 = sim.counters["steps"], time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ex.spin_once(timeout_sec=0.1)
        steps, wall = sim.counters["steps"] - s0, time.perf_counter() - t0
        timeouts = sim.counters["lockstep_timeouts"]
        ex.shutdown()
        pol.destroy_node()
        sim.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return {"steps_per_s": steps / wall, "steps": steps, "lockstep_timeouts": timeouts,
            "tasks": n_tasks, "step_threads": step_threads}


def _fresh_message_emit(self, kind: str, record) -> None:
    """sim_node's ``_emit`` before the refilled messages: new message objects per publish."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    from aedist_ros.nodes import sim_node
    from aedist_ros.ros import codec
    if kind == "clock":
        sec, nanosec = sim_node._sec_nsec(record)
        self.pub_clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
    else:
        self.pubs[kind].publish(codec.to_msg(*sim_node._ENCODERS[kind](record)))


def _clock_every_step(self) -> None:
    """LockstepEngine's clock before it was thinned: the slowest task's sim time, every step."""
    self.emit("clock", min(x.sim_time for x in self.slots))


def _ab_variants(kind: str) -> tuple:
    """(class, attribute, before, name before, name now) of one A/B comparison."""
    if kind == "emit":
        from aedist_ros.nodes.sim_node import SimNode
        return SimNode, "_emit", _fresh_message_emit, "fresh_messages", "refilled_messages"
    from aedist_ros.lockstep import LockstepEngine
    return LockstepEngine, "_emit_clock", _clock_every_step, "clock_every_step", \
        "clock_per_round"


def ab(kind: str, rounds: int, seconds: float, ping: float) -> dict:
    """4 tensegrity tasks, the code as before / as now (``kind``: emit or clock), ABBA."""
    import statistics

    spec = "tensegrity_incline:incline=10"
    from aedist_ros.graph_tasks import parse_task_spec
    from aedist_ros.sim import make_env
    env = make_env("tensegrity_incline", task=parse_task_spec(spec))
    od, ad = env.observation_space.shape[0], env.action_space.shape[0]
    cls, attr, before, name_before, name_now = _ab_variants(kind)
    now = getattr(cls, attr)
    rates: dict = {name_before: [], name_now: []}
    try:
        for r in range(rounds):
            order = (name_before, name_now) if r % 2 == 0 else (name_now, name_before)
            for name in order:
                setattr(cls, attr, before if name == name_before else now)
                rates[name].append(round(lockstep_rate(spec, 4, seconds, od, ad)["steps_per_s"],
                                         1))
    finally:
        setattr(cls, attr, now)
    return {"task": "tensegrity_incline", "tasks": 4, "step_threads": 1, "rates": rates,
            "ratio_to_pingpong": {k: [round(v / ping, 3) for v in vs] for k, vs in rates.items()},
            "speedup_median": round(statistics.median(
                b / a for a, b in zip(rates[name_before], rates[name_now])), 3)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--tasks", type=int, nargs="+", default=[1, 4])
    p.add_argument("--step-threads", type=int, nargs="+", default=[1, 2],
                   help="sim_node step_threads values for runs of several tasks")
    p.add_argument("--emit-ab", type=int, default=0, metavar="N",
                   help="only 4 tensegrity tasks, publishing as before / as now, N runs each")
    p.add_argument("--clock-ab", type=int, default=0, metavar="N",
                   help="only 4 tensegrity tasks, /clock every step / once per round, N runs "
                   "each")
    add_out_argument(p)
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from bench_ros_pingpong import pingpong_rate

    ping = pingpong_rate(args.seconds, 80)
    out = {"machine": machine(), "pingpong_rt_per_s": ping,
           "seconds": args.seconds, "runs": []}
    if args.emit_ab > 0 or args.clock_ab > 0:
        for kind, rounds in (("emit", args.emit_ab), ("clock", args.clock_ab)):
            if rounds > 0:
                out[f"{kind}_ab"] = ab(kind, rounds, args.seconds, ping)
        out["pingpong_rt_per_s_end"] = pingpong_rate(args.seconds, 80)
        emit(out, args.out)
        return 0
    for spec, od, ad in (("point_goal:goal=(0.3,-0.2)", 2, 2),
                         ("tensegrity_incline:incline=10", None, None)):
        if od is None:
            from aedist_ros.graph_tasks import parse_task_spec
            from aedist_ros.sim import make_env
            env = make_env("tensegrity_incline", task=parse_task_spec(spec))
            od, ad = env.observation_space.shape[0], env.action_space.shape[0]
        for n in args.tasks:
            for threads in (args.step_threads if n > 1 else [1]):
                r = lockstep_rate(spec, n, args.seconds, od, ad, step_threads=threads)
                r.update(task=spec.split(":")[0], ratio_to_pingpong=r["steps_per_s"] / ping)
                out["runs"].append(r)
    emit(out, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
