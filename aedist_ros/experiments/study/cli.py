"""``study``: run an arm of the transfer study as a job graph (local Ray by default).

Usage::

    study [--arm {a,b,c}] [--size {full,smoke}] [--work DIR] [--out DIR]
          [--executor {ray,direct}] [--address HOST:PORT] [--num-cpus N]
          [--overhead] [--no-progress]

``--work`` holds the job cache (``jobs/<key>.json``) and the long jobs' checkpoints
(``scratch/``): rerun the same command to resume; another machine given the same work dir
skips what is done. ``--out`` gets ``arm_<arm>.json`` (every number) and ``arm_<arm>.md``
(generated from it). Arm A is the positive control on point_goal
(:mod:`~aedist_ros.experiments.study.arm_a`), arm B the Ant velocity family on rllab's Ant
with the committed velocity oracle (:mod:`~aedist_ros.experiments.study.arm_b`), arm C the
tensegrity incline pairs on the committed locomotion experts
(:mod:`~aedist_ros.experiments.study.arm_c`).
``--address`` (or ``RAY_ADDRESS``) runs on a Ray cluster, whose nodes must have this
package installed; without it a local Ray with ``--num-cpus`` CPUs (default: all) starts and
stops with the run. ``--overhead`` then runs the jobs after meta-training again, uncached,
called directly and through Ray with 1 and N CPUs, and records the wall times and CPU use.
Exit status: 0 when every job finished, 1 when some failed (the report marks what is
missing), 2 on bad input or an unreachable cluster.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence

from aedist_ros.experiments.study.graph import (EXECUTORS, GraphError, job_keys,
                                                list_schedule, main_error, record_path,
                                                run_graph, write_json_atomic)

RESULT_FORMAT = "aedist_ros.study.arm_a/1"
ARMS = ("a", "b", "c")


def result_format(arm: str) -> str:
    """The ``format`` field of ``arm_<arm>.json``."""
    return RESULT_FORMAT if arm == "a" else f"aedist_ros.study.arm_{arm}/1"


def our_files(arm: str) -> tuple:
    """The files the study writes into ``--out`` for ``arm``."""
    return (f"arm_{arm}.json", f"arm_{arm}.md")


def arm_module(arm: str):
    """The module that builds and reports ``arm``."""
    from aedist_ros.experiments.study import arm_a, arm_b, arm_c
    return {"a": arm_a, "b": arm_b, "c": arm_c}[arm]


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "unknown"


def design_commit() -> Optional[str]:
    """The commit of ``docs/study_design.md`` this checkout has (None outside git)."""
    root = Path(__file__).resolve().parents[3]
    try:
        out = subprocess.run(["git", "-C", str(root), "log", "-1", "--format=%H", "--",
                              "docs/study_design.md"], capture_output=True, text=True,
                             timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def check_out_dir(out: Path, arm: str = "a") -> None:
    """GraphError when ``out`` holds files this program did not write."""
    if out.exists() and not out.is_dir():
        raise GraphError(f"--out {str(out)!r} exists and is not a directory")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in our_files(arm))
        if foreign:
            raise GraphError(f"--out {str(out)!r} holds files this program did not write "
                             f"({', '.join(foreign[:3])}); give an empty or new directory")


def measure_overhead(jobs, workdir: Path, num_cpus: int, progress) -> dict:
    """The jobs after meta-training, uncached, directly and through Ray (1 and N CPUs)."""
    keys = job_keys(jobs)
    train = [j for j in jobs if j.kind == "train"]
    runs = []
    for executor, cpus in (("direct", 1), ("ray", 1), ("ray", num_cpus)):
        with tempfile.TemporaryDirectory(prefix="study_overhead_") as tmp:
            for j in train:      # meta-policies from the main run's cache
                dst = record_path(Path(tmp), keys[j.name])
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(record_path(workdir, keys[j.name]), dst)
            res = run_graph(jobs, tmp, executor=executor, num_cpus=cpus, progress=progress)
            summ = res.summary()
            summ["load_after"] = _load()
            runs.append(summ)
    direct, ray1 = runs[0]["wall_s"], runs[1]["wall_s"]
    return {"jobs": f"{len(jobs) - len(train)} jobs after meta-training (train results cached)",
            "load": _load(), "runs": runs,
            "ray_cost_fraction": (ray1 - direct) / ray1 if ray1 > 0 else None}


def cached_only(jobs, work: Path) -> tuple:
    """The graph cut to the jobs already cached in ``work`` plus the report job, whose inputs
    list what is missing (so its key differs from the complete report's); and the names of
    the jobs left out."""
    from aedist_ros.experiments.study.graph import Job, load_record
    keys = job_keys(jobs)
    have = {j.name for j in jobs if load_record(work, keys[j.name]) is not None}
    kept, left = [], []
    for j in jobs:
        if j.needs_all and j.name not in have:
            left.append(j.name)
        elif j.needs_all:
            kept.append(j)
        else:
            kept.append(Job(j.name, j.func, dict(j.inputs, not_run=sorted(
                d for d in j.deps if d not in have)), tuple(d for d in j.deps if d in have),
                j.num_cpus, j.needs_all))
    return kept, left


def _earlier_runs(out: Path, size: str, jobs, arm: str = "a") -> list:
    """The run summaries of an earlier ``arm_<arm>.json`` of the same size in ``out`` (kept, so
    that a resumed or cached rerun does not lose the timing of the run that did the work)."""
    try:
        old = json.loads((out / f"arm_{arm}.json").read_text())
    except (OSError, ValueError):
        return []
    if old.get("format") != result_format(arm) or old.get("size") != size:
        return []
    runs = old.get("runs") or [old["graph"]]
    for r in runs:
        if "computed" not in r:   # a summary written before 'computed' was recorded
            train = [j.name for j in jobs if j.kind == "train"]
            cached = train if r.get("cached") == len(train) else []
            r["computed"] = sorted(j.name for j in jobs if j.name not in cached)
            r.setdefault("load", old.get("load"))
    return runs


def _add_ideal(run: dict, jobs, records) -> None:
    """The wall time of the run's computed jobs on an ideal scheduler (see list_schedule)."""
    secs = {n: records[n]["seconds"] for n in run["computed"] if n in records}
    ideal = list_schedule(jobs, secs, run["num_cpus"])
    run["ideal_wall_s"] = ideal
    run["scheduler_cost_fraction"] = (run["wall_s"] - ideal) / run["wall_s"] \
        if run["wall_s"] > 0 and secs else None


def build_parser() -> argparse.ArgumentParser:
    """The ``study`` argument parser."""
    from aedist_ros.experiments.study import arm_a, arm_b, arm_c
    sizes = sorted(set(arm_a.SIZES) | set(arm_b.SIZES) | set(arm_c.SIZES))
    p = argparse.ArgumentParser(prog="study", description=__doc__.split("\n\n")[0])
    p.add_argument("--arm", choices=ARMS, default="a",
                   help="study arm: a (positive control, point_goal), b (the Ant velocity "
                        "family on rllab's Ant), c (tensegrity incline pairs)")
    p.add_argument("--size", choices=sizes, default="full",
                   help="full: the design's size; smoke: a seconds-long check")
    p.add_argument("--work", type=Path, default=None,
                   help="job cache and checkpoints (default runs/study/arm_<arm>_<size>)")
    p.add_argument("--out", type=Path, default=None,
                   help="report directory (default results/study/arm_<arm> for full, else "
                        "<work>/report)")
    p.add_argument("--executor", choices=EXECUTORS, default="ray")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="CPUs of the local Ray (default: all of this machine)")
    p.add_argument("--overhead", action="store_true",
                   help="also measure Ray's cost against the same jobs called directly")
    p.add_argument("--report-now", action="store_true",
                   help="report from the jobs already in the work dir's cache (run directly); "
                        "the others are listed as not run")
    p.add_argument("--jobs", action="append", metavar="GLOB", default=None,
                   help="run only the jobs whose names match GLOB (e.g. 'train/*', "
                        "repeatable) and what they depend on, into the same cache; no report "
                        "is written (a later full run finds them cached)")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    return p


def select_jobs(jobs, patterns) -> list:
    """The jobs whose names match one of ``patterns`` (fnmatch globs) and every job they
    depend on, in graph order; GraphError when a pattern matches nothing."""
    from fnmatch import fnmatchcase
    by_name = {j.name: j for j in jobs}
    want: set = set()
    for pat in patterns:
        hit = [n for n in by_name if fnmatchcase(n, pat)]
        if not hit:
            kinds = sorted({n.split("/")[0] + ("/..." if "/" in n else "") for n in by_name})
            raise GraphError(f"--jobs {pat!r} matches no job; the graph's jobs: "
                             f"{', '.join(kinds)}")
        want.update(hit)
    todo = list(want)
    while todo:
        for d in by_name[todo.pop()].deps:
            if d not in want:
                want.add(d)
                todo.append(d)
    return [j for j in jobs if j.name in want]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``study`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return _main(args, argv)
    except GraphError as exc:
        return main_error(exc)


def _main(args, argv) -> int:
    from aedist_ros.experiments.study import analysis
    arm = arm_module(args.arm)
    if args.num_cpus is not None and args.num_cpus < 1:
        raise GraphError(f"--num-cpus must be a positive integer, got {args.num_cpus}")
    work = args.work or Path("runs") / "study" / f"arm_{args.arm}_{args.size}"
    out = args.out or (Path("results") / "study" / f"arm_{args.arm}" if args.size == "full"
                       else work / "report")
    check_out_dir(out, args.arm)
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    if address and args.executor != "ray":
        raise GraphError("--address needs --executor ray")
    if args.overhead and args.arm != "a":
        raise GraphError(f"--overhead is measured on arm a; leave it out for arm {args.arm}")
    jobs = arm.build_jobs(args.size)
    not_run: list = []
    if args.jobs:
        if args.report_now or args.overhead:
            raise GraphError("--jobs runs part of the graph and writes no report; leave "
                             "--report-now and --overhead out")
        part = select_jobs(jobs, args.jobs)
        res = run_graph(part, work, executor=args.executor, address=address,
                        num_cpus=args.num_cpus,
                        progress=None if args.no_progress else sys.stderr)
        summary = res.summary()
        print(json.dumps({"work": str(work), "jobs": [j.name for j in part],
                          "done": summary["done"], "cached": summary["cached"],
                          "failed": sorted(summary["failed"]),
                          "wall_s": round(res.wall_s, 1)}))
        return 1 if summary["failed"] or summary["skipped"] else 0
    if args.report_now:
        jobs, not_run = cached_only(jobs, work)
    progress = None if args.no_progress else sys.stderr
    load_start = _load()
    res = run_graph(jobs, work, executor="direct" if args.report_now else args.executor,
                    address=address, num_cpus=args.num_cpus, progress=progress)
    summary = res.summary()
    summary["computed"] = sorted(n for n in res.records if n not in res.cached)
    summary["load"] = f"{load_start} (start), {_load()} (end)"
    runs = _earlier_runs(out, args.size, jobs, args.arm) + [summary]
    for r in runs:
        _add_ideal(r, jobs, res.records)
    doc = {"format": result_format(args.arm), "arm": args.arm, "size": args.size,
           "command": "study " + " ".join(argv if argv is not None else sys.argv[1:]),
           "design_commit": design_commit(), "load": f"{load_start} (start), {_load()} (end)",
           "graph": summary, "runs": runs, "not_run": not_run,
           "stats": res.results.get("stats")}
    if args.overhead:
        if address:
            raise GraphError("--overhead measures a local Ray; leave --address out")
        cpus = args.num_cpus or os.cpu_count() or 1
        doc["overhead"] = measure_overhead(jobs, work, cpus, progress)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / f"arm_{args.arm}.json", doc)
    md = out / f"arm_{args.arm}.md"
    if doc["stats"] is not None:
        md.write_text((analysis if args.arm == "a" else arm).markdown(doc) + "\n")
    else:
        md.write_text(
            f"# Arm {args.arm.upper()}: no report\n\nThe stats job did not finish: "
            + json.dumps(summary["failed"].get("stats") or summary["skipped"].get("stats"))
            + "\n")
    print(json.dumps({"out": str(out), "done": summary["done"], "jobs": summary["jobs"],
                      "failed": sorted(summary["failed"]), "wall_s": round(res.wall_s, 1)}))
    return 1 if summary["failed"] or summary["skipped"] or not_run else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
