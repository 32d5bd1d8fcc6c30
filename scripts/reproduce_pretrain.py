#!/usr/bin/env python3
"""Train, ahead of (or beside) a `reproduce` run, the meta-policies and experts it will need,
exactly as `reproduce` would train them, into the same --work and expert cache, so that a
second core does the long trainings while `reproduce` runs the parts that need none of them.

`reproduce` then finds each item done: a MAML run in ``<work>/runs/<group>_vanilla_s<seed>``
whose config it can continue is loaded (``train_meta``), a cached expert is loaded
(``ExpertLibrary``). Items are trained one after the other in the order given; never point
this and a `reproduce` process at the same item at the same time.

  python scripts/reproduce_pretrain.py --preset report --work runs/reproduce_report \\
      --experts runs/experts --meta ant:2 --experts-for many_tasks --meta tensegrity:0

--meta GROUP:SEED_INDEX (repeatable) and --experts-for SECTION (many_tasks, incline_study or
tables: the experts of every target of that section) may be mixed; they run in the order
given.
"""
import argparse
import os
import sys
import time
from pathlib import Path


class _InOrder(argparse.Action):
    """Append (option, value) to ``namespace.order``: --meta and --experts-for run in the
    order they are given."""

    def __call__(self, parser, namespace, values, option_string=None):
        order = list(getattr(namespace, "order", None) or [])
        order.append((self.dest, values))
        namespace.order = order


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.set_defaults(order=[])
    p.add_argument("--preset", required=True, help="reproduce preset name or YAML path")
    p.add_argument("--work", required=True, help="the reproduce run's --work directory")
    p.add_argument("--experts", default=None, help="the reproduce run's --experts cache")
    p.add_argument("--checkpoints", type=int, default=0,
                   help="Ant checkpoints the reproduce run is given (their seeds train none)")
    p.add_argument("--meta", action=_InOrder, metavar="GROUP:SEED_INDEX",
                   help="train the meta-policy of group 'ant' or 'tensegrity' for study seed "
                        "number SEED_INDEX (0-based into the preset's seeds)")
    p.add_argument("--experts-for", action=_InOrder, metavar="SECTION",
                   choices=["many_tasks", "incline_study", "tables"],
                   help="train the experts of every target task of a section")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch
    from aedist_ros.experiments.reproduce import (GROUP_FAMILIES, load_reproduce_config,
                                                  meta_run_dir, section_tasks, train_meta)
    from aedist_ros.learn.experts import ExpertLibrary
    cfg = load_reproduce_config(a.preset)
    torch.set_num_threads(cfg.torch_threads)
    work = Path(a.work)
    cache = Path(a.experts or cfg.experts.cache or work / "experts")
    for dest, value in a.order:
        kind = "--meta" if dest == "meta" else "--experts-for"
        t0 = time.perf_counter()
        if kind == "--meta":
            group, _, idx = value.partition(":")
            if group not in GROUP_FAMILIES or not idx.isdigit():
                print(f"--meta wants ant:N or tensegrity:N, got {value!r}", file=sys.stderr)
                return 2
            si = int(idx)
            if group == "ant" and si < a.checkpoints:
                print(f"ant seed index {si} comes from a checkpoint; nothing to train")
                continue
            section = cfg.ant if group == "ant" else cfg.tensegrity
            mcfg = section.maml_config(cfg.seeds[si], group)
            run_dir = meta_run_dir(work, group, cfg.seeds[si])
            print(f"{group} seed {cfg.seeds[si]}: {mcfg.num_iterations} iterations into "
                  f"{run_dir}", flush=True)
            mp = train_meta(mcfg, run_dir)
            print(f"{group} seed {cfg.seeds[si]}: {mp.source}, {mp.env_steps} env steps",
                  flush=True)
        else:
            tasks = section_tasks(cfg, value)
            libs = {}
            for t in tasks:
                if t.family not in libs:
                    libs[t.family] = ExpertLibrary(t.family, cache,
                                                   cfg.experts.expert_config(t.family),
                                                   train_missing=True)
                lib = libs[t.family]
                cached = lib.is_cached(t)
                t1 = time.perf_counter()
                lib.get(t)
                lib.expert_return_info(t)
                print(f"expert {lib.resolve(t).name}: "
                      f"{'cached' if cached else 'trained'} ({time.perf_counter() - t1:.0f} s)",
                      flush=True)
            for lib in libs.values():
                lib.close()
        print(f"{kind} {value}: done in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
