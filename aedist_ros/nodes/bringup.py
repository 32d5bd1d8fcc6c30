"""bringup: the whole graph in one process on a MultiThreadedExecutor, from one params file.

    bringup --params params/graph_tensegrity.yaml --checkpoint runs/x/best.safetensors \\
            [--bag bags/run1 | --no-record] [--until-finished] [--timeout 300] \\
            [--scores-json out.json] [--ros-args ...]

With ``--until-finished`` it stops once every task has run ``max_episodes`` and the
aedist_node has received every transition, scores once more, prints the per-task table and
finalises the bag. Without it, it runs until Ctrl-C.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from aedist_ros.nodes.common import StartupError
from aedist_ros.resources import params_path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0])
    p.add_argument("--params", default="graph_tensegrity",
                   help="graph params file (a path, or a name under params/)")
    p.add_argument("--checkpoint", required=True, help="meta-policy checkpoint (train_maml)")
    p.add_argument("--bag", default=None, help="bag directory to record (default: none)")
    p.add_argument("--until-finished", action="store_true",
                   help="stop when every task reached max_episodes")
    p.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds")
    p.add_argument("--scores-json", default=None, help="write the final score table here")
    return p


def _checkpoint_env_kwargs(checkpoint: str, params_file: str):
    """The sim's ``env_kwargs`` (JSON) from the checkpoint's training config when the params
    file sets none, so that the simulated env is the one the policy was trained on (the Ant
    presets' torque actions, for one); None leaves the params file's value. A params file
    that sets other env_kwargs than the checkpoint's gets a warning and wins."""
    import json

    import yaml
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    try:
        cfg = load_checkpoint(checkpoint).typed_config(missing_ok=True)
        trained = cfg.env_kwargs if cfg is not None else {}
    except (CheckpointError, OSError):
        return None   # the policy node reports the unreadable checkpoint
    with open(params_file, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    given = ((doc.get("sim_node") or {}).get("ros__parameters") or {}).get("env_kwargs")
    if given is None:
        return json.dumps(trained, sort_keys=True) if trained else None
    try:
        same = json.loads(given) == trained
    except (TypeError, ValueError):
        return None   # the sim node reports the malformed value
    if not same:
        rclpy.logging.get_logger("bringup").warning(
            f"sim_node env_kwargs {given} differ from the checkpoint's training env_kwargs "
            f"{json.dumps(trained, sort_keys=True)}; the policy may act in other units")
    return None


def run(argv=None) -> int:
    """Parse arguments, build the graph, spin; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    args = build_parser().parse_args(argv)
    try:
        params_file = params_path(args.params)
    except FileNotFoundError as exc:
        print(f"bringup: {exc}", file=sys.stderr)
        return 2
    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.policy_node import PolicyNode
    from aedist_ros.nodes.sim_node import SimNode

    rclpy.init(args=["bringup", "--ros-args", "--params-file", params_file, *ros_args[1:]])
    nodes = []
    try:
        subs = 2 if args.bag else 1   # aedist_node (+ recorder) on /aedist/transition
        nodes.append(PolicyNode(parameter_overrides=[
            Parameter("checkpoint", value=os.path.abspath(args.checkpoint))]))
        ae = AEDistNode()
        nodes.append(ae)
        if args.bag:
            from aedist_ros.nodes.recorder_node import RecorderNode
            nodes.append(RecorderNode(parameter_overrides=[
                Parameter("output", value=os.path.abspath(args.bag))]))
        sim_over = [Parameter("min_subscribers", value=subs),
                    Parameter("start_delay_s", value=1.0)]
        env_kwargs = _checkpoint_env_kwargs(args.checkpoint, params_file)
        if env_kwargs is not None:
            sim_over.append(Parameter("env_kwargs", value=env_kwargs))
        sim = SimNode(parameter_overrides=sim_over)
        nodes.append(sim)
    except (StartupError, ValueError, FileNotFoundError) as exc:
        rclpy.logging.get_logger("bringup").error(f"invalid configuration: {exc}")
        for n in nodes:
            getattr(n, "close", lambda: None)()
            n.destroy_node()
        rclpy.shutdown()
        return 2
    executor = MultiThreadedExecutor(num_threads=4)
    for n in nodes:
        executor.add_node(n)
    t0 = time.monotonic()
    code = 0
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if args.timeout and time.monotonic() - t0 > args.timeout:
                print(f"bringup: timeout after {args.timeout:g} s", file=sys.stderr)
                code = 1 if args.until_finished else 0
                break
            if args.until_finished and sim.finished and sim.delivered \
                    and ae.received >= sim.counters["steps"]:
                break
        table = ae.score_round()
        steps, wall = sim.counters["steps"], time.monotonic() - t0
        print(f"\nsim: {steps} steps, {sim.counters['episodes']} episodes, "
              f"{sim.counters['lockstep_timeouts']} lockstep timeouts, {wall:.1f} s wall")
        print(table.to_markdown())
        if args.scores_json:
            with open(args.scores_json, "w") as f:
                f.write(table.to_json())
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        for n in nodes:
            getattr(n, "close", lambda: None)()
            n.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def main(argv=None) -> int:
    """Console script ``bringup``."""
    return run(argv)


if __name__ == "__main__":
    raise SystemExit(main())
