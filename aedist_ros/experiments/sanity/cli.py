"""``python -m aedist_ros.experiments.sanity`` / ``aedist_sanity``.
"""
from __future__ import annotations

import argparse
from typing import Optional, Sequence

from aedist_ros.experiments.sanity.checks import SanityBudget, run_sanity
from aedist_ros.experiments.sanity.report import write_outputs


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``python -m aedist_ros.experiments.sanity``."""
    p = argparse.ArgumentParser(
        prog="aedist_sanity",
        description="AEDist sanity properties on the tensegrity incline sweep and Ant "
                    "forward/backward; writes aedist_sanity.json/.md and heatmaps.")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--quick", action="store_true",
                   help="small budget (inclines 0..30, few episodes and epochs)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1; the machine is shared)")
    p.add_argument("--ant-experts", default=None, metavar="DIR",
                   help="expert cache (train_experts --cache DIR); adds an Ant matrix with "
                        "the cached ant_direction experts when both exist")
    p.add_argument("--strict", action="store_true", help="exit 1 if any check fails")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry point; prints a one-line JSON summary on stdout."""
    import json
    import torch
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed must be a non-negative integer, got {args.seed}")
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    from aedist_ros.outputs import output_dir_error
    if output_dir_error(args.out):
        parser.error(output_dir_error(args.out))
    torch.set_num_threads(args.threads)
    budget = SanityBudget.quick() if args.quick else SanityBudget()
    report = run_sanity(budget, seed=args.seed, ant_experts=args.ant_experts,
                        verbose=not args.quiet)
    cmd = "python -m aedist_ros.experiments.sanity --out " + args.out + \
        (" --quick" if args.quick else "") + (f" --seed {args.seed}" if args.seed else "")
    paths = write_outputs(report, args.out, command=cmd)
    failed = [c["name"] for c in report["checks"] if c["required"] and not c["passed"]]
    observed = [c["name"] for c in report["checks"] if not c["required"] and not c["passed"]]
    print(json.dumps({"all_passed": report["all_passed"], "failed": failed,
                      "observations_not_holding": observed,
                      "wall_s": report["timing"]["wall_s"],
                      "env_steps": report["env_steps"]["total"], "files": paths}))
    return 1 if (args.strict and failed) else 0
