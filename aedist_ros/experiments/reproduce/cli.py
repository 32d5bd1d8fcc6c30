"""The ``reproduce`` command: :func:`run_reproduce` (every part, resume, the report) and
:func:`main`.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import yaml

from aedist_ros.experiments.reproduce.presets import (PARTS, REPORT_FORMAT, ReproduceConfig,
                                                      ReproduceConfigError, load_reproduce_config)
from aedist_ros.experiments.reproduce.runstate import (Run, _checkpoint_digests, _finished_part,
                                                       previous_report)
from aedist_ros.experiments.reproduce.report import _machine, _write_report, failed_parts
from aedist_ros.experiments.reproduce.parts import part_guided_maml, part_tables
from aedist_ros.experiments.reproduce.parts_beyond import part_incline_study, part_many_tasks


def run_reproduce(config: ReproduceConfig, out: Union[str, Path],
                  work: Union[str, Path, None] = None, checkpoints: Sequence[str] = (),
                  tensegrity_checkpoints: Sequence[str] = (),
                  experts_dir: Optional[str] = None, progress: bool = True,
                  command: str = "", resume: bool = False) -> dict:
    """Run every part of ``config`` and write report.json, REPORT.md and the figures into
    ``out``; returns the report dict. A part that raises is recorded (``error``, with the
    traceback's last line) and the remaining parts still run; report.json and REPORT.md are
    rewritten after every part.

    ``resume``: keep the parts an earlier run with the same configuration finished in ``out``
    (see :func:`previous_report`), with their budgets and bags, and run only the others; MAML
    runs in ``work`` continue from their checkpoints either way (:func:`train_meta`)."""
    import torch
    config.validate()
    out = Path(out)
    digests = _checkpoint_digests(checkpoints, tensegrity_checkpoints)
    prev = previous_report(out, config, checkpoints, tensegrity_checkpoints,
                           digests) if resume else None
    out.mkdir(parents=True, exist_ok=True)
    work = Path(work) if work is not None else out / "work"
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.torch_threads)
    t_all = time.perf_counter()
    run = Run(config, out, work, checkpoints, tensegrity_checkpoints, experts_dir, progress,
              command)
    report: dict = {"format": REPORT_FORMAT, "preset": config.preset, "smoke": config.smoke,
                    "expected_wall_time": config.expected_wall_time,
                    "command": command, "config": config.to_dict(), "machine": _machine(),
                    "seeds": list(config.seeds), "checkpoints": list(checkpoints),
                    "tensegrity_checkpoints": list(tensegrity_checkpoints),
                    "checkpoint_digests": digests}
    funcs = {"vanilla": lambda: part_tables(run, "vanilla"),
             "guided_ae": lambda: part_tables(run, "guided_ae"),
             "guided_maml": lambda: part_guided_maml(run),
             "many_tasks": lambda: part_many_tasks(run),
             "incline_study": lambda: part_incline_study(run)}
    todo = _selected_parts(config, report)
    reused = _keep_finished_parts(run, report, prev)
    try:
        for part in todo:
            if part not in reused:
                _run_part(run, report, part, funcs[part])
                _write_report(run, report, t_all, final=False)
    finally:
        run.close()
    return _write_report(run, report, t_all, final=True)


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


def _keep_finished_parts(run: Run, report: dict, prev: Optional[Mapping[str, Any]]) -> list:
    """Every part the earlier run ``prev`` finished is kept (selected now or not), with its
    budget, bags, notes and experts; the names of the kept parts."""
    reused = [p for p in PARTS if prev is not None and _finished_part(prev.get(p))]
    if not reused:
        return reused
    pb = prev.get("budget") or {}
    for part in reused:
        report[part] = prev[part]
        run.env_steps[part] = int((pb.get("env_steps") or {}).get(part, 0))
        run.wall[part] = float((pb.get("wall_s") or {}).get(part, 0.0))
        run.bags += [b for b in prev.get("bags", [])
                     if str(b.get("section", "")).split("/")[0] == part]
    run.notes += list(prev.get("notes", []))
    run.reused_meta_policies = dict(pb.get("meta_policies") or {})
    for fam, e in (prev.get("experts") or {}).items():
        run.used_experts.setdefault(fam, OrderedDict()).update((e or {}).get("used") or {})
    report["resumed_parts"] = reused
    run.log(f"resuming: kept the finished parts {', '.join(reused)} of the earlier run")
    return reused


def _run_part(run: Run, report: dict, part: str, func: Any) -> None:
    """Run one part into ``report[part]``; an exception is recorded, not raised."""
    import traceback
    run.section = part
    t0 = time.perf_counter()
    run.log("start")
    try:
        report[part] = func()
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # noqa: BLE001 - recorded, the other parts still run
        tb = traceback.format_exc()
        run.log(f"FAILED: {exc!r}")
        report[part] = {"skipped": True, "reason": f"failed: {exc!r}",
                        "error": repr(exc), "traceback": tb.splitlines()[-12:]}
    run.wall[part] = round(time.perf_counter() - t0, 2)
    run.log(f"done in {run.wall[part]:.1f} s")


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
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def _parse_overrides(items: Sequence[str]) -> dict:
    out = {}
    for item in items:
        key, sep, raw = str(item).partition("=")
        if not sep or not key.strip():
            raise ReproduceConfigError(f"override {item!r} must look like section.key=value")
        try:
            out[key.strip()] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise ReproduceConfigError(f"override {item!r}: value is not valid YAML") from None
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``reproduce``; returns the exit status (0 ok, 1 a part failed, 2 bad
    input)."""
    args = build_parser().parse_args(argv)
    from aedist_ros.learn.checkpoint import CheckpointError
    from aedist_ros.learn.config import ConfigError
    words = list(sys.argv[1:] if argv is None else argv)
    command = "reproduce " + " ".join(shlex.quote(w) for w in words)
    try:
        overrides = _parse_overrides(args.overrides)
        if args.seeds is not None:
            overrides["seeds"] = list(args.seeds)
        if args.parts is not None:
            overrides["parts"] = list(args.parts)
        config = load_reproduce_config(args.preset, overrides)
        for c in list(args.checkpoint) + list(args.tensegrity_checkpoint):
            if not Path(c).is_file():
                raise FileNotFoundError(f"checkpoint {c!r} does not exist")
        rep = run_reproduce(config, args.out, args.work, args.checkpoint,
                            args.tensegrity_checkpoint, args.experts, not args.quiet, command,
                            resume=args.resume)
    except (ReproduceConfigError, ConfigError, CheckpointError, FileNotFoundError) as exc:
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
