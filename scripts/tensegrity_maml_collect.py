"""Copy the tensegrity MAML runs' small resumable state into results/, or back (--restore).

Reads what ``scripts/tensegrity_maml.sh`` writes under ``runs/tensegrity_maml/`` (``s<S>/``:
MAML, ``pretrain_s<S>/``: the pretrained baseline) and writes
``results/tensegrity_locomotion/maml/<run>/``: ``checkpoints/last.safetensors`` (parameters,
RNG streams, iteration: what ``train_maml --resume`` continues from), ``config.json``,
``curve.csv``/``curve.json``/``curve.png`` and ``eval.csv``/``eval.json`` when evaluated; and
``results/tensegrity_locomotion/meta/<maml|pretrained>_s<S>.safetensors`` (the last
parameters), which ``scripts/tensegrity_locomotion_table.py`` evaluates before and after 1-3
adaptation steps. Usage::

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
            kind = "pretrained" if run.name.startswith("pretrain") else "maml"
            (OUT / "meta").mkdir(exist_ok=True)
            shutil.copy2(last, OUT / "meta" / f"{kind}_{run.name.split('_')[-1]}.safetensors")
        print(f"{run.name}: {', '.join(copied)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
