"""Commit or restore a study run's small resumable state (job records and long jobs' checkpoints).

A study work dir (``study --work DIR``) holds ``jobs/<key>.json`` (finished jobs) and
``scratch/<key>/`` (what a long job, such as a meta-training, resumes from). ``save`` copies
the records and each scratch directory's small files (``checkpoints/last.safetensors`` and
``best.safetensors``, configs and curves; never the periodic ``iter_*`` checkpoints or files
over 2 MB) into ``results/study/arm_<arm>_cache/``; ``restore`` copies them back, so that the
same ``study`` command resumes on a fresh checkout or another machine. Neither overwrites a
file it did not copy: ``restore`` leaves a work dir's newer file alone (same name, newer
modification time). Usage::

    .venv/bin/python scripts/study_cache.py save --arm b [--work runs/study/arm_b_full]
    .venv/bin/python scripts/study_cache.py restore --arm b [--work runs/study/arm_b_full]
"""
import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 2 * 1024 * 1024
SKIP_PREFIX = "iter_"


def small_files(src: Path):
    """The files of a work dir worth committing (relative paths)."""
    for p in sorted((src / "jobs").glob("*.json")):
        yield p.relative_to(src)
    for p in sorted((src / "scratch").rglob("*")):
        if p.is_file() and not p.name.startswith(SKIP_PREFIX) and \
                p.stat().st_size <= MAX_BYTES and not p.name.endswith(".tmp"):
            yield p.relative_to(src)


def copy_tree(src: Path, dst: Path, newer_only: bool = False) -> int:
    n = 0
    for rel in small_files(src):
        a, b = src / rel, dst / rel
        if newer_only and b.exists() and b.stat().st_mtime >= a.stat().st_mtime:
            continue
        b.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(a, b)
        n += 1
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("save", "restore"))
    ap.add_argument("--arm", required=True, choices=("a", "b", "c"))
    ap.add_argument("--work", type=Path, default=None,
                    help="the study work dir (default runs/study/arm_<arm>_full)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="the committed copy (default results/study/arm_<arm>_cache)")
    args = ap.parse_args(argv)
    work = args.work or ROOT / "runs" / "study" / f"arm_{args.arm}_full"
    cache = args.cache or ROOT / "results" / "study" / f"arm_{args.arm}_cache"
    src, dst = (work, cache) if args.action == "save" else (cache, work)
    if not (src / "jobs").is_dir() and not (src / "scratch").is_dir():
        print(f"study_cache: {src} holds no jobs/ or scratch/ (nothing to {args.action})",
              file=sys.stderr)
        return 2
    n = copy_tree(src, dst, newer_only=args.action == "restore")
    print(f"{args.action}: {n} files {src} -> {dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
