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

``--toward CKPT --start T`` (a preset whose ``policy_class`` is ``gait_context``) builds the
context policy on the line between two gaits instead of loading ``--init`` whole: every tensor
of ``--init`` (the gait residual), ``context_basis`` the difference of the two gaits' output
biases (``--toward`` minus ``--init``) and ``context`` = T, so the policy's gait is
``(1 - T) init + T toward`` and the inner step on ``context`` moves along that line. Repeat
``--toward`` / ``--start`` for a context of several dimensions (one basis column each)::

    .venv/bin/python scripts/tensegrity_maml_warmstart.py --preset tensegrity_locomotion_context \
        --init results/tensegrity_locomotion/search/gait_10.safetensors \
        --toward results/tensegrity_locomotion/curriculum/gait_24c.safetensors --start 0.6 \
        --out results/tensegrity_locomotion/meta/warmstart_context.safetensors

An ES-MAML preset (``algo: es_maml``) gives its iteration-0 checkpoint the same way: the
warm start adapted, by ``evaluate_policy`` and the table, with that preset's ES step::

    .venv/bin/python scripts/tensegrity_maml_warmstart.py --preset tensegrity_locomotion_es \
        --init results/tensegrity_locomotion/meta/warmstart_context.safetensors \
        --out results/tensegrity_locomotion/meta/warmstart_es.safetensors

``--random-basis SEED`` (a ``gait_context`` preset, no ``--init``) builds the protocol's
random-init row: the preset's own initialisation (seeded by ``SEED``; the gait residual's output
layer at zero, so its gait is the scripted one), ``context`` at 0 and each ``context_basis``
column a random direction of the 50-d action space (normal, seeded by ``SEED``) scaled to
``--basis-norm`` (default 4.692, the length of the warm start's line ``warmstart_context``): the
same inner step, on a line nothing chose::

    .venv/bin/python scripts/tensegrity_maml_warmstart.py --preset tensegrity_locomotion_es \
        --random-basis 0 --out results/tensegrity_locomotion/meta/random_es.safetensors
"""
import argparse
import sys
import tempfile

import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
from aedist_ros.learn.config import ConfigError, load_preset, parse_overrides
from aedist_ros.learn.train import Trainer


def _require_context(policy, flag: str) -> None:
    """ValueError unless ``policy`` is a ``gait_context`` policy (what ``flag`` needs)."""
    if getattr(policy, "policy_class", None) != "gait_context":
        raise ValueError(f"{flag} needs a preset with policy_class: gait_context, this one "
                         f"builds {getattr(policy, 'policy_class', 'gaussian_mlp')}")


def set_context_line(policy, init: str, towards, starts) -> None:
    """Load ``init`` into the context policy's own tensors and put its context on the line(s)
    towards the ``towards`` gaits (ValueError / CheckpointError for what does not fit)."""
    _require_context(policy, "--toward")
    if len(towards) != len(starts) or len(towards) != policy.context_dim:
        raise ValueError(f"give one --start per --toward and as many as the policy's "
                         f"context_dim ({policy.context_dim}); got {len(towards)} --toward, "
                         f"{len(starts)} --start")
    base = load_checkpoint(init)
    own = policy.params()
    with torch.no_grad():
        for n, v in base.params.items():
            if n not in own or tuple(own[n].shape) != tuple(v.shape):
                raise CheckpointError(f"--init {init!r}: tensor {n!r} {tuple(v.shape)} does "
                                      "not fit the preset's policy")
            own[n].copy_(v.to(own[n].dtype))
        for j, (path, t) in enumerate(zip(towards, starts)):
            bias = load_checkpoint(path).params.get("mu.bias")
            if bias is None or tuple(bias.shape) != tuple(own["mu.bias"].shape):
                raise CheckpointError(f"--toward {path!r} has no output bias of shape "
                                      f"{tuple(own['mu.bias'].shape)}")
            own["context_basis"][:, j] = bias.to(own["mu.bias"].dtype) - own["mu.bias"]
            own["context"][j] = float(t)


#: ``--basis-norm``'s default: |context_basis| of ``meta/warmstart_context`` (its line's length).
WARMSTART_BASIS_NORM = 4.692


def set_random_basis(policy, seed: int, norm: float = WARMSTART_BASIS_NORM) -> None:
    """Context at 0 and every ``context_basis`` column a random direction of length ``norm``
    (a normal draw of ``torch.Generator`` seeded by ``seed``); ValueError for what does not
    fit."""
    _require_context(policy, "--random-basis")
    if not norm > 0.0:
        raise ValueError(f"--basis-norm must be a positive number, got {norm!r}")
    own = policy.params()
    gen = torch.Generator().manual_seed(int(seed))
    with torch.no_grad():
        basis = torch.randn(tuple(own["context_basis"].shape), generator=gen,
                            dtype=torch.float64)
        basis *= float(norm) / basis.norm(dim=0, keepdim=True)
        own["context_basis"].copy_(basis.to(own["context_basis"].dtype))
        own["context"].zero_()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", required=True)
    p.add_argument("--init", help="warm-start checkpoint (init_checkpoint); required unless "
                   "--random-basis")
    p.add_argument("--out", required=True, help="checkpoint to write (.safetensors)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a config key (YAML value); repeatable")
    p.add_argument("--toward", action="append", default=[], metavar="CKPT",
                   help="gait_context presets: a gait the context's line leads to (repeatable)")
    p.add_argument("--start", action="append", default=[], type=float, metavar="T",
                   help="the context's start on each --toward line (0: --init, 1: --toward)")
    p.add_argument("--random-basis", type=int, metavar="SEED",
                   help="gait_context presets: the random-init row (no --init; see above)")
    p.add_argument("--basis-norm", type=float, default=WARMSTART_BASIS_NORM, metavar="N",
                   help="--random-basis: each basis column's length (default %(default)s)")
    a = p.parse_args(argv)
    if a.random_basis is not None and (a.init or a.toward):
        p.error("--random-basis builds the policy from the preset alone: drop --init and "
                "--toward")
    if a.random_basis is None and not a.init:
        p.error("give --init CKPT (the warm start) or --random-basis SEED")
    if a.random_basis is not None and a.random_basis < 0:
        p.error(f"--random-basis must be a seed >= 0, got {a.random_basis}")
    try:
        over = parse_overrides(a.overrides)
        init = "" if a.toward or a.random_basis is not None else a.init
        extra = {} if a.random_basis is None else {"seed": a.random_basis}
        cfg = load_preset(a.preset, {**over, **extra, "init_checkpoint": init,
                                     "num_workers": 1})
        with tempfile.TemporaryDirectory() as tmp:
            if cfg.algo == "es_maml":
                from aedist_ros.learn.es_maml import ESMAMLTrainer
                tr = ESMAMLTrainer(cfg, tmp)
            else:
                tr = Trainer(cfg, tmp)
            if a.toward:
                set_context_line(tr.policy, a.init, a.toward, a.start)
            elif a.random_basis is not None:
                set_random_basis(tr.policy, a.random_basis, a.basis_norm)
            path = tr.save("last")
            data = path.read_bytes()
    except (ConfigError, CheckpointError, ValueError, OSError) as exc:
        print(f"tensegrity_maml_warmstart: error: {exc}", file=sys.stderr)
        return 2
    with open(a.out, "wb") as f:
        f.write(data)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
