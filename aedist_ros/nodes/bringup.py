"""bringup: the whole graph in one process on a MultiThreadedExecutor, from one params file.

    bringup --params params/graph_tensegrity.yaml --checkpoint runs/x/best.safetensors \\
            [--bag bags/run1] [--until-finished] [--timeout 300] \\
            [--scores-json out.json [--force]] [--namespace /robot1] [--use-sim-time] \\
            [--ros-args ...]

Without ``--bag`` nothing is recorded. With ``--until-finished`` it stops once every task
has run ``max_episodes`` and the aedist_node has received every transition, scores once
more, prints the per-task table and finalises the bag. Without it, it runs until Ctrl-C (or
``--timeout``). Every node reads the params file (and ``--ros-args``) with rcl's section
rules; everything is validated before any node starts (one error line, exit 2), including
``--scores-json``, which must go into an existing directory and does not replace a file
unless ``--force`` is given. ``--namespace`` moves every node and topic (``-r __ns:=...``
for all nodes); ``--use-sim-time`` sets ``use_sim_time`` on every node (the sim steps on the
steady clock and publishes /clock, everyone else follows it).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from aedist_ros.nodes.common import (STARTUP_ERRORS, StartupError, check_namespace,
                                     check_namespace_args, preflight, startup_failure)
from aedist_ros.resources import params_path
from aedist_ros.ros import params as P


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0])
    p.add_argument("--params", default="graph_tensegrity",
                   help="graph params file (a path, or a name under params/)")
    p.add_argument("--checkpoint", required=True, help="meta-policy checkpoint (train_maml)")
    p.add_argument("--bag", default=None, help="bag directory to record (default: none)")
    p.add_argument("--until-finished", action="store_true",
                   help="stop when every task reached max_episodes")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="stop after this many seconds (0 = no limit)")
    p.add_argument("--scores-json", default=None, help="write the final score table here")
    p.add_argument("--force", action="store_true",
                   help="let --scores-json replace an existing file")
    p.add_argument("--namespace", default=None,
                   help="namespace of every node and topic, e.g. /robot1 (default: root)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="use_sim_time:=true on every node (they follow the sim's /clock)")
    return p


def sim_params_given(params_file: str, ros_args=()) -> dict:
    """The sim_node parameters that the params file and ``ros_args`` set (rcl's section
    rules, :func:`aedist_ros.ros.params.resolve`): ``{name: value}``, defaults left out.
    What bringup reads of the sim's parameters, parsed once for the whole plan."""
    ros = P.parse_ros_args(["--ros-args", "--params-file", params_file, *ros_args])
    given, _ = P.resolve(ros.sources, P.fqn("sim_node", ros.namespace))
    return {name: value for name, (value, _) in given.items()}


def _checkpoint_env_kwargs(checkpoint: str, sim: dict):
    """The sim's ``env_kwargs`` (JSON) from the checkpoint's training config when ``sim``
    (:func:`sim_params_given`) sets none, so that the simulated env is the one the policy was
    trained on (the Ant presets' torque actions, for one); None leaves the params' value.
    Params that set other env_kwargs than the checkpoint's get a warning and win. Only the
    checkpoint's metadata is read (policy_node loads the policy)."""
    import json

    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint_config
    try:
        cfg = load_checkpoint_config(checkpoint, missing_ok=True)
        trained = cfg.env_kwargs if cfg is not None else {}
    except (CheckpointError, OSError):
        return None   # the policy node reports the unreadable checkpoint
    given = sim.get("env_kwargs")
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


def _check_outputs(args) -> None:
    """Argument checks before anything starts (ParamError)."""
    if not (math.isfinite(args.timeout) and args.timeout >= 0):
        raise P.ParamError(f"--timeout {args.timeout:g}: must be a number of seconds >= 0 "
                           "(0 = no limit)")
    if args.bag and (os.path.isfile(args.bag) or os.path.isdir(args.bag)
                     and os.listdir(args.bag)):
        raise P.ParamError(f"--bag {args.bag!r} exists and is not an empty directory; "
                           "refusing to overwrite (give a new directory)")
    if args.scores_json:
        path = os.path.abspath(args.scores_json)
        folder = os.path.dirname(path)
        if not os.path.isdir(folder):
            raise P.ParamError(f"--scores-json {args.scores_json!r}: directory {folder!r} does "
                               "not exist; create it first")
        if os.path.isdir(path):
            raise P.ParamError(f"--scores-json {args.scores_json!r} is a directory; give a "
                               "file path")
        if os.path.exists(path) and not args.force:
            raise P.ParamError(f"--scores-json {args.scores_json!r} exists; pass --force to "
                               "replace it")
        if not os.access(folder, os.W_OK):
            raise P.ParamError(f"--scores-json {args.scores_json!r}: directory {folder!r} is "
                               "not writable")


def _check_graph(configs: dict) -> None:
    """Checks across the nodes of the graph (ParamError)."""
    source = configs["aedist_node"]["source"]
    tasks = configs["sim_node"]["task_ids"]
    if source != "meta" and source not in tasks:
        raise P.ParamError(f"parameter 'source'={source!r} of aedist_node is no task of "
                           f"sim_node (task_ids: {tasks}); use one of them or 'meta'")


def _write_atomic(path: str, text: str) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


#: seconds the sim waits once its subscribers are there (the recorder subscribes to the rest)
START_DELAY_S = 1.0


def graph_plan(checkpoint: str, params_file: str, bag=None, ros_args=()) -> list:
    """The nodes of the graph in start order with their parameter overrides (on top of the
    params file): ``[(executable, {name: value}), ...]``. bringup builds exactly these, and
    ``launch/aedist_graph.launch.py`` declares them. The sim starts stepping only once
    aedist_node (and the recorder) subscribe to its transitions, the policy to its
    observations (``min_subscribers``) and the policy's action writer is matched
    (``min_action_publishers``), then ``START_DELAY_S`` more. ``ros_args``: the
    command line's ROS arguments (they can set the sim's env_kwargs)."""
    given = sim_params_given(params_file, ros_args)
    plan = [("policy_node", {"checkpoint": os.path.abspath(checkpoint),
                             "convention": _sim_convention(given)}),
            ("aedist_node", {})]
    if bag:
        plan.append(("recorder_node", {"output": os.path.abspath(bag)}))
    sim = {"min_subscribers": 2 if bag else 1, "min_action_publishers": 1,
           "start_delay_s": START_DELAY_S}
    env_kwargs = _checkpoint_env_kwargs(checkpoint, given)
    if env_kwargs is not None:
        sim["env_kwargs"] = env_kwargs
    plan.append(("sim_node", sim))
    return plan


def _sim_convention(sim: dict) -> str:
    """The Ant convention of the tasks the graph's sim_node hosts (its ``task_specs`` as
    ``sim`` (:func:`sim_params_given`) sets them, else the default; '' if none: the policy
    node refuses a checkpoint of the other). ValueError for mixed conventions."""
    from aedist_ros.graph_tasks import parse_task_spec
    from aedist_ros.sim.conventions import sim_convention

    specs = sim.get("task_specs")
    if specs is None:
        specs = next(sp.default for sp in P.SIM if sp.name == "task_specs")
    try:
        families = [parse_task_spec(sp).family for sp in specs]
    except (ValueError, TypeError):
        return ""   # the sim node reports the malformed spec
    return sim_convention(families)


def run(argv=None) -> int:
    """Parse arguments, validate, build the graph, spin; returns the exit code."""
    argv, ros_args = P.split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        _check_outputs(args)
        params_file = params_path(args.params)
        extra = []
        if args.namespace is not None:
            extra += ["-r", f"__ns:={check_namespace(args.namespace)}"]
        check_namespace_args(ros_args)
        if args.use_sim_time:
            extra += ["-p", "use_sim_time:=true"]
        rcl_argv = ["bringup", "--ros-args", "--params-file", params_file, *extra,
                    *ros_args[1:]]
        plan = graph_plan(args.checkpoint, params_file, args.bag, ros_args)
    except (ValueError, FileNotFoundError, StartupError) as exc:
        return startup_failure("bringup", exc)
    overrides = dict(plan)
    names = [executable for executable, _ in plan]
    code = preflight("bringup", rcl_argv, names, overrides, _check_graph)
    if code is not None:
        return code
    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.policy_node import PolicyNode
    from aedist_ros.nodes.sim_node import SimNode

    def over(node):
        return [Parameter(k, value=v) for k, v in overrides.get(node, {}).items()]

    nodes = []
    try:
        classes = {"policy_node": PolicyNode, "aedist_node": AEDistNode, "sim_node": SimNode}
        if args.bag:
            from aedist_ros.nodes.recorder_node import RecorderNode
            classes["recorder_node"] = RecorderNode
        built = {}
        for executable, _ in plan:
            built[executable] = classes[executable](parameter_overrides=over(executable))
            nodes.append(built[executable])
        ae, sim = built["aedist_node"], built["sim_node"]
    except STARTUP_ERRORS as exc:
        for n in nodes:
            getattr(n, "close", lambda: None)()
            n.destroy_node()
        rclpy.shutdown()
        return startup_failure("bringup", exc)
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
            _write_atomic(args.scores_json, table.to_json())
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
