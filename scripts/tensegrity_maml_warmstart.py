"""Write a MAML run's iteration-0 meta-policy: the warm start under a preset's config.

``train_maml`` writes checkpoints after meta-iterations only; this writes what the run starts
from (the preset's policy with ``init_checkpoint`` loaded, the preset's config, iteration 0), so
that ``scripts/tensegrity_locomotion_table.py --only-meta`` and ``evaluate_policy
--adapt-steps`` measure the preset's inner step without meta-training: the control that says
what the meta-iterations added. Usage::

    .venv/bin/python scripts/tensegrity_maml_warmstart.py --preset tensegrity_locomotion_bias \\
        --init results/tensegrity_locomotion/search/gait_10.safetensors \\
        --out results/tensegrity_locomotion/meta/warmstart_bias.safetensors

``--set KEY=VALUE`` (repeatable) overrides a config key as ``train_maml --set`` does, e.g.
``--set fast_lr=1 --set "eval_step_sizes=[1]"`` with ``--init`` a trained meta-policy: that
meta-policy under another inner step size (what a step size alone changes).
"""
import argparse
import sys
import tempfile

from aedist_ros.learn.config import ConfigError, load_preset, parse_overrides
from aedist_ros.learn.train import Trainer


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", required=True)
    p.add_argument("--init", required=True, help="warm-start checkpoint (init_checkpoint)")
    p.add_argument("--out", required=True, help="checkpoint to write (.safetensors)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a config key (YAML value); repeatable")
    a = p.parse_args(argv)
    try:
        over = parse_overrides(a.overrides)
        cfg = load_preset(a.preset, {**over, "init_checkpoint": a.init, "num_workers": 1})
    except (ConfigError, OSError) as exc:
        print(f"tensegrity_maml_warmstart: error: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        tr = Trainer(cfg, tmp)
        path = tr.save("last")
        data = path.read_bytes()
    with open(a.out, "wb") as f:
        f.write(data)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
