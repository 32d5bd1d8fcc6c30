"""score_bag: score a recorded bag offline, without a running graph.

    score_bag BAG [--params params/graph_tensegrity.yaml] [--source TASK|meta] [--metric ae]
              [--namespace /robot1] [--out DIR [--force]] [--no-matrix]

Reads ``<namespace>/aedist/transition`` (the one transition topic the bag holds, or the one of
``--namespace``) from a bag directory or a bare ``.mcap`` (a truncated or corrupt
bag is read as far as possible and the report says what was skipped), trains the metric on the
source exactly as ``aedist_node`` does (:func:`aedist_ros.scoring.score_tasks`, settings from
the ``aedist_node`` section of the params file) and writes the per-task table and the
source x target matrix as JSON, Markdown and a PNG heatmap.

Bad input (a params file that does not parse or has no section for ``aedist_node``, a bad
value or ``--metric-config``, a ``--source`` that is no task of the bag, an ``--out`` that is
a file, unwritable, or an existing directory without ``--force``, a bag with no readable
transition) is one line on stderr and exit 2, before anything is written. The outputs are
written into a new directory that appears complete (renamed into place) or not at all.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile

import numpy as np

from aedist_ros.ros import codec, params as P, topics as T
from aedist_ros.scoring import Intake, _to_set, score_configured


def transition_topic(bag, namespace=None) -> str:
    """The bag's transition topic: that of ``namespace`` if given, else the one topic named
    ``.../aedist/transition`` (ValueError naming them when the bag holds several graphs')."""
    if namespace is not None:
        return T.full_name(T.TRANSITION, namespace)
    root = T.full_name(T.TRANSITION)
    found = sorted(t["name"] for t in bag.info()["topics"]
                   if t["name"] == root or t["name"].endswith(root))
    if len(found) > 1:
        raise ValueError(f"the bag holds transitions of several graphs ({', '.join(found)}); "
                         "pick one with --namespace (e.g. --namespace "
                         f"{found[-1][:-len(root)] or '/'})")
    return found[0] if found else root


def read_transitions(bag_path: str, max_per_task: int, score_unannounced: bool = False,
                     namespace=None):
    """Decode every transition of a bag through :class:`aedist_ros.scoring.Intake` (the
    ingestion aedist_node uses, with the bag's recorded task lists on ``aedist/sim/tasks``;
    a bag without one is scored whole); returns (buffers, report). ``namespace``: the
    graph's namespace (None: the bag's one transition topic)."""
    from aedist_ros.bag import open_bag

    bag = open_bag(bag_path)
    topic = transition_topic(bag, namespace)
    tasks_topic = topic[:-len(T.full_name(T.TRANSITION))] + T.full_name(T.SIM_TASKS)
    intake = Intake(max_per_task, score_unannounced)
    bad_lists = 0
    for m in bag.decoded_messages([topic, tasks_topic]):
        if m.topic == tasks_topic:
            try:
                intake.announce(codec.decode_task_list(m.message))
            except codec.CodecError:
                bad_lists += 1
        else:
            intake.add_message(m.message)
    task_list = list(intake.announced) or None
    if task_list is None:
        intake.release_held()
    buffers, counts = intake.snapshot()
    rep = bag.report
    report = {"messages_read": rep.messages_read, "messages_skipped": rep.messages_skipped,
              "truncated": rep.truncated,
              "malformed_transitions": counts["malformed"] + counts["dimension_mismatch"],
              "task_list": task_list, "malformed_task_lists": bad_lists, "intake": counts,
              "errors": list(rep.errors), "topic": topic}
    return buffers, report


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="score_bag", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--params", default=None,
                   help="graph params YAML (its aedist_node section gives the defaults)")
    p.add_argument("--source", default=None, help="source task id or 'meta'")
    p.add_argument("--metric", default=None, choices=["ae", "vae", "recurrent", "rbm"])
    p.add_argument("--metric-config", default=None, help="JSON object of metric settings")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--namespace", default=None,
                   help="namespace of the graph whose transitions to score (default: the "
                   "bag's one transition topic)")
    p.add_argument("--out", default=None, help="output directory to create (default: "
                   "<bag>_scores)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it exists (its score files are replaced)")
    p.add_argument("--no-matrix", action="store_true", help="skip the source x target matrix")
    return p


def main(argv=None) -> int:
    """Console script ``score_bag``; exit 0 on success, 2 on unusable input."""
    args = build_parser().parse_args(argv)
    out = args.out or (os.path.normpath(args.bag).rstrip("/") + "_scores")
    try:
        cfg = P.load_node_params(args.params, "aedist_node")
        for key, val in (("source", args.source), ("metric", args.metric),
                         ("metric_config", args.metric_config), ("seed", args.seed)):
            if val is not None:
                cfg[key] = P.validate({s.name: s for s in P.AEDIST}[key], val)
        P.check_config("aedist_node", cfg)
        check_out(out, args.force)
        if args.namespace is not None:
            args.namespace = T.check_namespace(args.namespace)
        buffers, report = read_transitions(args.bag, int(cfg["max_samples_per_task"]),
                                           bool(cfg["score_unannounced"]), args.namespace)
    except (FileNotFoundError, ValueError, OSError) as exc:
        print(f"score_bag: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    if buffers.total() == 0:
        print(f"score_bag: no readable transitions on {report['topic']} in {args.bag} "
              f"(read report: {json.dumps(report)})", file=sys.stderr)
        return 2
    if cfg["source"] != "meta" and cfg["source"] not in buffers.tasks:
        print(f"score_bag: source {cfg['source']!r} is no task of {args.bag} (tasks: "
              f"{', '.join(buffers.tasks)}, or 'meta')", file=sys.stderr)
        return 2
    mconf = json.loads(cfg["metric_config"])
    table = score_configured(buffers, cfg)
    final = out
    os.makedirs(os.path.dirname(os.path.abspath(final)), exist_ok=True)
    out = tempfile.mkdtemp(prefix=".score_bag_", dir=os.path.dirname(os.path.abspath(final)))
    try:
        result, md = _write_outputs(out, args, cfg, mconf, buffers, report, table)
        _move_into_place(out, final)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    print("\n".join(md))
    extra = ", matrix.png" if "matrix" in result else ""
    print(f"\nwrote {final}/scores.json, scores.md{extra}")
    return 0


def _write_outputs(out, args, cfg, mconf, buffers, report, table):
    """scores.json, scores.md and matrix.png into ``out``; returns (result, markdown)."""
    result = {"bag": os.path.basename(os.path.normpath(args.bag)), "read": report,
              "table": table.to_dict()}
    md = ["# score_bag", "", table.to_markdown(), ""]
    if not args.no_matrix and len(buffers.tasks) >= 2:
        from aedist_ros.metric.matrix import pairwise_matrix, plot_matrix
        sets = {t: _to_set(buffers.rows(t), t) for t in buffers.tasks
                if buffers.count(t) >= int(cfg["min_target_samples"])}
        if len(sets) >= 2:
            mconf_m = dict(mconf)
            mconf_m.setdefault("min_samples", int(cfg["min_target_samples"]))
            names, mat = pairwise_matrix(sets, cfg["metric"], mconf_m, seed=int(cfg["seed"]))
            result["matrix"] = {"tasks": names,
                                "values": [[None if not np.isfinite(v) else float(v)
                                            for v in row] for row in mat]}
            plot_matrix(mat, names, os.path.join(out, "matrix.png"),
                        title=f"{cfg['metric']} distance (source row -> target column)")
            md += ["## source x target matrix", "",
                   "| source \\ target | " + " | ".join(names) + " |",
                   "|---" * (len(names) + 1) + "|"]
            for n, row in zip(names, mat):
                md.append(f"| {n} | " + " | ".join(f"{v:.4f}" for v in row) + " |")
    md += ["", f"read: {report['messages_read']} messages, skipped "
           f"{report['messages_skipped']}, truncated: {report['truncated']}, malformed "
           f"transitions: {report['malformed_transitions']}, out of range: "
           f"{report['intake']['out_of_range']}, unannounced: "
           f"{report['intake']['unannounced']}"]
    with open(os.path.join(out, "scores.json"), "w") as f:
        json.dump(result, f, indent=2)
    with open(os.path.join(out, "scores.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    return result, md


def check_out(out: str, force: bool) -> None:
    """``--out`` must be a directory this run creates (or, with ``force``, an existing
    one) in a writable place; ValueError naming the problem."""
    from aedist_ros.outputs import output_dir_error
    err = output_dir_error(out, existing_ok=force)
    if err:
        raise ValueError(err)


def _move_into_place(tmp: str, final: str) -> None:
    """Rename the finished temporary directory to ``final`` (or, when ``final`` exists and
    ``--force`` was given, move each file over)."""
    if not os.path.isdir(final):
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)   # mkdtemp's 0700 -> what makedirs would give
        os.rename(tmp, final)
        return
    for name in os.listdir(tmp):
        os.replace(os.path.join(tmp, name), os.path.join(final, name))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
