"""The ``reproduce`` command: :func:`run_reproduce` (the job graph of :mod:`.jobs` run
directly or on Ray, resume, the report) and :func:`main`.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

from aedist_ros.experiments.reproduce.presets import (PARTS, REPORT_FORMAT, ReproduceConfig,
                                                      ReproduceConfigError, load_reproduce_config)
from aedist_ros.experiments.reproduce.resume import (checkpoint_digests, finished_part,
                                                     previous_report)
from aedist_ros.experiments.reproduce.runstate import rel_to
from aedist_ros.experiments.reproduce.report import (Ledger, _machine, _write_report,
                                                     failed_parts)
from aedist_ros.experiments.reproduce.jobs import build_jobs, part_job_name
from aedist_ros.experiments.study.graph import (EXECUTORS, GraphError, job_keys, preflight,
                                                record_path, run_graph, write_json_atomic)
from aedist_ros.spec import parse_set_items


def run_reproduce(config: ReproduceConfig, out: Union[str, Path],
                  work: Union[str, Path, None] = None, checkpoints: Sequence[str] = (),
                  tensegrity_checkpoints: Sequence[str] = (),
                  experts_dir: Optional[str] = None, progress: bool = True,
                  command: str = "", resume: bool = False, executor: str = "ray",
                  address: Optional[str] = None, num_cpus: Optional[int] = None) -> dict:
    """Run every part of ``config`` as a job graph (:mod:`.jobs`) and write report.json,
    REPORT.md and the figures into ``out`` (and the graph's summary into ``jobs.json``);
    returns the report dict. A part whose job fails twice, or whose trainings failed, is
    recorded (``error``) and the other parts still run; report.json and REPORT.md are
    rewritten whenever a part finishes.

    ``executor``: 'ray' (a local Ray with ``num_cpus`` CPUs, or the cluster at ``address``)
    or 'direct' (every job in this process). Trainings (meta-policies, experts) are cached by
    content in ``<work>/jobs`` and their run directories, so a rerun loads what is done.
    ``resume``: keep the parts an earlier run with the same configuration finished in ``out``
    (see :func:`previous_report`), with their budgets and bags, and run only the others
    (without it, every part runs again: their cached results are dropped)."""
    import torch
    config.validate()
    preflight(executor, address)
    out = Path(out)
    digests = checkpoint_digests(checkpoints, tensegrity_checkpoints)
    prev = previous_report(out, config, checkpoints, tensegrity_checkpoints,
                           digests) if resume else None
    out.mkdir(parents=True, exist_ok=True)
    work = Path(work) if work is not None else out / "work"
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.torch_threads)
    t_all = time.perf_counter()
    report: dict = {"format": REPORT_FORMAT, "preset": config.preset, "smoke": config.smoke,
                    "expected_wall_time": config.expected_wall_time,
                    "command": command, "config": config.to_dict(), "machine": _machine(),
                    "seeds": list(config.seeds), "checkpoints": list(checkpoints),
                    "tensegrity_checkpoints": list(tensegrity_checkpoints),
                    "checkpoint_digests": digests}
    todo = _selected_parts(config, report)
    base = Ledger(out, rel_to(out, work))
    reused = _keep_finished_parts(base, report, prev)
    parts = [p for p in todo if p not in reused]
    jobs = build_jobs(config, parts, checkpoints, tensegrity_checkpoints, experts_dir, work,
                      base.used, digests)
    if not resume:
        _forget_parts(jobs, work)
    results: dict = {}

    def on_result(name: str, result: dict) -> None:
        if name.startswith("part/"):
            results[result["part"]] = result
            _write_report(_gathered(base, report, results), report, t_all, final=False)

    context = {"out": str(out), "work": str(work), "cwd": os.getcwd(),
               "progress": bool(progress) and executor == "direct"}
    res = run_graph(jobs, work, executor=executor, address=address, num_cpus=num_cpus,
                    progress=sys.stderr if progress else None, context=context,
                    on_result=on_result, label="reproduce")
    by_name = {j.name: j for j in jobs}
    for part in parts:
        if part not in results:
            report[part] = _missing(by_name[part_job_name(part)], res)
    write_json_atomic(out / "jobs.json", {"format": "aedist_ros.reproduce.jobs/1",
                                          **res.summary()})
    return _write_report(_gathered(base, report, results), report, t_all, final=True)


def _gathered(base: Ledger, report: dict, results: Mapping[str, dict]) -> Ledger:
    """``base`` (the kept parts) plus the finished parts' results, in PARTS order; their
    sections go into ``report``."""
    led = copy.deepcopy(base)
    for part in PARTS:
        if part in results:
            report[part] = results[part]["section"]
            led.add(results[part])
    return led


def _missing(job: Any, res: Any) -> dict:
    """The report section of a part whose job failed (twice) or could not run."""
    if job.name in res.failed:
        err = res.failed[job.name]["error"]
        return {"skipped": True, "reason": f"failed: {err}", "error": err,
                "attempts": res.failed[job.name]["attempts"]}
    why = res.skipped.get(job.name, "did not run")
    causes = [f"{d}: {res.failed[d]['error']}" for d in job.deps if d in res.failed]
    return {"skipped": True, "reason": f"not run: {why}",
            "error": "; ".join(causes) or why}


def _forget_parts(jobs: Sequence[Any], work: Path) -> None:
    """Drop the cached results of the part jobs (without --resume every part runs again;
    trainings stay cached, as their run directories and the expert cache always did)."""
    keys = job_keys(jobs)
    for j in jobs:
        if j.name.startswith("part/"):
            record_path(work, keys[j.name]).unlink(missing_ok=True)


def _selected_parts(config: ReproduceConfig, report: dict) -> list:
    """The parts to run, in order; every part gets its 'not run yet' / 'not selected' entry."""
    todo = []
    for part in PARTS:
        enabled = part in config.parts and not (
            part == "many_tasks" and not config.many_tasks.enabled) and not (
            part == "incline_study" and not config.incline_study.enabled)
        if enabled:
            todo.append(part)
            report[part] = {"skipped": True, "reason": "not run yet"}
        else:
            report[part] = {"skipped": True, "reason": "not selected in parts / disabled in "
                                                       "the preset"}
    return todo


def _keep_finished_parts(base: Ledger, report: dict, prev: Optional[Mapping[str, Any]]
                         ) -> list:
    """Every part the earlier run ``prev`` finished is kept (selected now or not), with its
    budget, bags, notes and experts; the names of the kept parts."""
    reused = [p for p in PARTS if prev is not None and finished_part(prev.get(p))]
    if not reused:
        return reused
    for part in reused:
        report[part] = prev[part]
        base.keep(part, prev)
    base.keep_run(prev)
    report["resumed_parts"] = reused
    print(f"reproduce: resuming: kept the finished parts {', '.join(reused)} of the earlier "
          "run", file=sys.stderr)
    return reused


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``reproduce``."""
    p = argparse.ArgumentParser(
        prog="reproduce",
        description="Reproduce the seed paper's section 3 (Tables 1-4, Figures 2-5) and its "
                    "future work (many tasks, metric variants, tensegrity inclines, bags).")
    p.add_argument("--preset", required=True,
                   help="preset name in params/reproduce (smoke, full) or a YAML path")
    p.add_argument("--out", required=True, help="output directory (report.json, REPORT.md, "
                                                "figures)")
    p.add_argument("--work", help="directory for training runs, the expert cache and bags "
                                  "(default <out>/work)")
    p.add_argument("--checkpoint", action="append", default=[], metavar="PATH",
                   help="ant_direction train_maml checkpoint used as the Ant meta-policy of the "
                        "i-th seed (repeatable); seeds without one train their own")
    p.add_argument("--tensegrity-checkpoint", action="append", default=[], metavar="PATH",
                   help="tensegrity_incline train_maml checkpoint per seed (repeatable)")
    p.add_argument("--experts", help="expert cache directory (default: the preset's "
                                     "experts.cache or <work>/experts)")
    p.add_argument("--seeds", type=int, nargs="+", help="study seeds (override the preset)")
    p.add_argument("--parts", nargs="+", choices=PARTS, help="run only these parts")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a preset key, dotted (value parsed as "
                                             "YAML), e.g. transfer.steps=5; repeatable")
    p.add_argument("--resume", action="store_true",
                   help="keep the parts an earlier run with the same preset and checkpoints "
                        "finished in --out and run the rest (MAML runs in --work continue "
                        "from their checkpoints in any case)")
    p.add_argument("--executor", choices=EXECUTORS, default="ray",
                   help="ray (default): the jobs on a local Ray, or on the cluster at "
                        "--address; direct: one after another in this process")
    p.add_argument("--address", default=None,
                   help="Ray cluster address host:port or ray://host:port (default: "
                        "RAY_ADDRESS; unset: a local Ray); its nodes need this package")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="CPUs of the local Ray (default: every core of this machine)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``reproduce``; returns the exit status (0 ok, 1 a part failed, 2 bad
    input)."""
    args = build_parser().parse_args(argv)
    from aedist_ros.learn.checkpoint import CheckpointError
    from aedist_ros.learn.config import ConfigError
    words = list(sys.argv[1:] if argv is None else argv)
    command = "reproduce " + " ".join(shlex.quote(w) for w in words)
    try:
        overrides = parse_set_items(args.overrides, ReproduceConfigError)
        if args.seeds is not None:
            overrides["seeds"] = list(args.seeds)
        if args.parts is not None:
            overrides["parts"] = list(args.parts)
        config = load_reproduce_config(args.preset, overrides)
        for c in list(args.checkpoint) + list(args.tensegrity_checkpoint):
            if not Path(c).is_file():
                raise FileNotFoundError(f"checkpoint {c!r} does not exist")
        if args.num_cpus is not None and args.num_cpus < 1:
            raise GraphError(f"--num-cpus must be a positive integer, got {args.num_cpus}")
        address = args.address or os.environ.get("RAY_ADDRESS") or None
        rep = run_reproduce(config, args.out, args.work, args.checkpoint,
                            args.tensegrity_checkpoint, args.experts, not args.quiet, command,
                            resume=args.resume, executor=args.executor, address=address,
                            num_cpus=args.num_cpus)
    except (ReproduceConfigError, ConfigError, CheckpointError, FileNotFoundError,
            GraphError) as exc:
        msg = " ".join(str(exc).split())
        print(f"reproduce: error: {msg}", file=sys.stderr)
        return 2
    failed = failed_parts(rep)
    print(json.dumps({"out": str(args.out), "wall_s": rep["budget"]["wall_s_total"],
                      "env_steps": rep["budget"]["env_steps_total"], "failed_parts": failed,
                      "bags": [b["path"] for b in rep["bags"]]}))
    if failed:
        print(f"reproduce: error: part(s) {', '.join(failed)} failed; see report.json",
              file=sys.stderr)
        return 1
    return 0
