"""Copy the tensegrity MAML runs' small resumable state into results/, or back (--restore).

Reads what ``scripts/tensegrity_maml.sh`` writes under ``runs/tensegrity_maml/`` (``s<S>/``:
MAML, ``pretrain_s<S>/``: the pretrained baseline) and writes
``results/tensegrity_locomotion/maml/<run>/``: ``checkpoints/last.safetensors`` (parameters,
RNG streams, iteration: what ``train_maml --resume`` continues from), ``config.json``,
``curve.csv``/``curve.json``/``curve.png`` and ``eval.csv``/``eval.json`` when evaluated; and
``results/tensegrity_locomotion/meta/<maml|pretrained>_<run>.safetensors`` (the last
parameters; ``<run>`` is the run's name without its ``pretrain_`` prefix: ``s0`` ->
``maml_s0``, ``pretrain_s0`` -> ``pretrained_s0``, ``bias_s0`` -> ``maml_bias_s0``), which
``scripts/tensegrity_locomotion_table.py`` evaluates before and after 1-3 adaptation steps. Usage::

    .venv/bin/python scripts/tensegrity_maml_collect.py [--runs runs/tensegrity_maml] [--restore]
"""
import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "tensegrity_locomotion"
RUN_FILES = ("config.json", "curve.csv", "curve.json", "curve.png", "eval.csv", "eval.json",
             "checkpoints/last.safetensors")


def copy_run(src: Path, dst: Path) -> list[str]:
    copied = []
    for name in RUN_FILES:
        if (src / name).is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src / name, dst / name)
            copied.append(name)
    return copied


def meta_name(run: str) -> str:
    """The meta-policy's file stem for run directory ``run``."""
    if run.startswith("pretrain_"):
        return f"pretrained_{run[len('pretrain_'):]}"
    return f"maml_{run}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/tensegrity_maml")
    p.add_argument("--restore", action="store_true",
                   help="copy the committed state back into --runs instead")
    args = p.parse_args(argv)
    runs, store = Path(args.runs), OUT / "maml"
    if args.restore:
        for run in sorted(d for d in store.glob("*") if d.is_dir()):
            print(f"{run.name}: restored {', '.join(copy_run(run, runs / run.name))}")
        return 0
    if not runs.is_dir():
        print(f"tensegrity_maml_collect: no runs in {str(runs)!r}", file=sys.stderr)
        return 2
    for run in sorted(d for d in runs.glob("*") if d.is_dir()):
        copied = copy_run(run, store / run.name)
        last = run / "checkpoints" / "last.safetensors"
        if last.is_file():
            (OUT / "meta").mkdir(exist_ok=True)
            shutil.copy2(last, OUT / "meta" / f"{meta_name(run.name)}.safetensors")
        print(f"{run.name}: {', '.join(copied)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
