"""MAML-TRPO trainer: the :class:`Trainer` class (hooks plug in here) and the ``train_maml`` CLI.

One meta-iteration (Finn et al.; the seed paper's Algorithm 1 with its hooks):

1. sample ``meta_batch_size`` tasks; hooks' ``on_iteration_start``;
2. sample ``trajs_per_task`` trajectories per task with the meta-policy (``D_Ti``), take the
   inner VPG step(s) (resampling with the adapted policy before each further step);
3. sample trajectories with the adapted policies (``D'_i``);
4. hooks' ``task_weights`` -> per-task weights of the outer loss;
5. TRPO outer step; hooks' ``on_iteration_end``; learning-curve row, checkpoints.

With ``algo='pretrain'`` step 2 is skipped and the TRPO step optimises the pre-adaptation
loss of the sampled tasks (the multi-task 'pretrained' baseline).

Run directory layout (``--out``): ``config.json``, ``curve.csv`` / ``curve.json`` (one row per
iteration), ``curve.png``, ``eval.csv`` / ``eval.json`` (when evaluation is on) and
``checkpoints/{iter_NNNNNN,best,last}.safetensors``.

Command line::

    train_maml --preset smoke --out runs/x [--iterations N] [--seed S] [--algo pretrain]
               [--resume] [--set key=value ...] [--no-progress]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from aedist_ros.learn.config import (ALGOS, ConfigError, MAMLConfig, load_preset,
                                     parse_overrides)
from aedist_ros.learn.hooks import MetaHook, combine_task_weights
from aedist_ros.learn.runloop import (CURVE_COLUMNS, RESUMABLE_FIELDS, RunLoop,  # noqa: F401
                                      _clean, unresumable_differences)
from aedist_ros.learn.maml import MAMLTRPO, evaluate_adaptation
from aedist_ros.learn.gait_policy import make_policy
from aedist_ros.learn.sampler import BatchSampler, total_steps
from aedist_ros.seeding import make_rng, seed_everything, spawn_seeds
from aedist_ros.sim.parallel import WorkerError, available_cores, resolve_num_workers


class Trainer(RunLoop):
    """MAML-TRPO / multi-task TRPO trainer usable from Python.

    Parameters
    ----------
    config:
        The run's :class:`MAMLConfig`.
    out_dir:
        Run directory (curves, plots, checkpoints); None keeps everything in memory.
    hooks:
        :class:`~aedist_ros.learn.hooks.MetaHook` instances (see that module for the calls).
    resume:
        Continue the run saved in ``out_dir/checkpoints/last.safetensors`` (parameters,
        iteration, RNG streams, best return, learning curve). ``config`` may only differ from
        the saved one in :data:`RESUMABLE_FIELDS`.
    progress:
        Show a tqdm progress bar on stderr.

    Attributes: ``policy``, ``sampler``, ``maml``, ``iteration`` (completed iterations),
    ``env_steps``, ``history`` (curve rows), ``eval_history``, ``best_return``,
    ``last_stats`` (statistics of the latest iteration).
    """

    def __init__(self, config: MAMLConfig, out_dir: Union[str, Path, None] = None,
                 hooks: Sequence[MetaHook] = (), resume: bool = False,
                 progress: bool = False) -> None:
        if not isinstance(config, MAMLConfig):
            raise TypeError(f"config must be a MAMLConfig, got {type(config).__name__}")
        config.validate()
        if config.algo == "es_maml":
            raise ConfigError("algo 'es_maml' runs on aedist_ros.learn.es_maml.ESMAMLTrainer "
                              "(train_maml picks it), not on the MAML-TRPO Trainer")
        self.config = config
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.hooks: list[MetaHook] = []
        for h in hooks:
            self.add_hook(h)
        self.progress = bool(progress)
        torch.set_num_threads(config.torch_threads)
        self.num_workers = resolve_num_workers(config.num_workers)
        #: torch threads of the TRPO outer step (default: every core this process may use)
        self.outer_threads = available_cores()
        seed_everything(config.seed)
        s_task, s_sample, s_eval_tasks, s_eval = spawn_seeds(config.seed, 4)
        self.task_rng = make_rng(s_task)
        self._eval_seed = s_eval
        self.sampler = BatchSampler(
            config.family, config.trajs_per_task, config.horizon, config.env_kwargs,
            gamma=config.gamma, gae_lambda=config.gae_lambda, baseline_reg=config.baseline_reg,
            normalize_advantages=config.normalize_advantages, max_envs=config.max_envs,
            rng=make_rng(s_sample), num_workers=self.num_workers, fill_steps=config.fill_steps)
        self.policy = make_policy(config.policy_class, self.sampler.obs_dim,
                                  self.sampler.act_dim, config.hidden_sizes, config.activation,
                                  config.init_std, config.env_kwargs)
        init_lr = None
        if config.init_checkpoint:
            init = load_checkpoint(config.init_checkpoint, self.policy)
            if config.learn_inner_lr and init.inner_lr:
                init_lr = init.inner_lr     # Meta-SGD from a Meta-SGD checkpoint: its step
        self.num_inner_steps = 0 if config.algo == "pretrain" else config.num_inner_steps
        self.maml = MAMLTRPO.from_config(self.policy, config, self.num_inner_steps)
        if init_lr is not None and self.maml.inner_lr is not None:
            self._load_inner_lr(init_lr, config.init_checkpoint)
        self.eval_tasks = self.sampler.sample_tasks(config.eval_num_tasks,
                                                    make_rng(s_eval_tasks))
        self._eval_sampler: Optional[BatchSampler] = None
        self._reset_counters()
        self.last_stats: dict = {}
        if resume:
            if self.out_dir is None:
                raise ValueError("resume=True needs out_dir (the run directory to continue)")
            self._resume()

    # -- hooks -------------------------------------------------------------------------------
    def add_hook(self, hook: MetaHook) -> None:
        """Register a hook (called in registration order)."""
        if not isinstance(hook, MetaHook):
            raise TypeError(f"hooks must be MetaHook instances, got {type(hook).__name__}")
        self.hooks.append(hook)

    # -- one meta-iteration ------------------------------------------------------------------
    @contextlib.contextmanager
    def _all_cores(self):
        """torch on ``outer_threads`` threads: the sampler's workers idle during the inner and
        outer steps. The count does not follow ``num_workers``, so results do not depend on
        ``num_workers`` either."""
        torch.set_num_threads(max(self.config.torch_threads, self.outer_threads))
        try:
            yield
        finally:
            torch.set_num_threads(self.config.torch_threads)

    def run_iteration(self) -> dict:
        """Run one meta-iteration; returns its learning-curve row (also in ``history``)."""
        cfg = self.config
        it = self.iteration
        t_start = time.perf_counter()
        tasks = self.sampler.sample_tasks(cfg.meta_batch_size, self.task_rng)
        for h in self.hooks:
            h.on_iteration_start(it, tasks)
        t_sample = t_inner = 0.0
        inner_eps: list[list] = []
        adapted = None
        for k in range(self.num_inner_steps):
            t0 = time.perf_counter()
            sample_params = None if adapted is None else \
                {n: v.detach() for n, v in adapted.items()}
            eps = self.sampler.sample(self.policy, tasks, params=sample_params)
            t1 = time.perf_counter()
            inner_eps.append(eps)
            if adapted is None:
                adapted = self.policy.expand_params(len(tasks))
            # the hand-written curvature path needs the adapted values only, not their graph
            with self._all_cores():
                adapted = self.maml.adapt_step(adapted, eps,
                                               True if self.maml.uses_curvature else None)
            t_sample += t1 - t0
            t_inner += time.perf_counter() - t1
        t0 = time.perf_counter()
        valid_params = None if adapted is None else {n: v.detach() for n, v in adapted.items()}
        valid = self.sampler.sample(self.policy, tasks, params=valid_params)
        t_sample += time.perf_counter() - t0
        train = inner_eps[0] if inner_eps else valid
        weights = combine_task_weights(self.hooks, tasks, train, valid)
        t0 = time.perf_counter()
        with self._all_cores():
            stats = self.maml.step(inner_eps, valid, task_weights=weights, adapted=adapted)
        del adapted
        t_outer = time.perf_counter() - t0
        steps = total_steps(valid) + sum(total_steps(e) for e in inner_eps)
        self.env_steps += steps
        self.wall_time += time.perf_counter() - t_start
        pre = np.array([e.mean_return() for e in train])
        post = np.array([e.mean_return() for e in valid]) if inner_eps else \
            np.full(len(tasks), np.nan)
        row = {"iteration": it, "env_steps": self.env_steps,
               "wall_time": round(self.wall_time, 4),
               "pre_return": float(pre.mean()), "post_return": float(np.mean(post)),
               "kl": stats["kl"], "surrogate_improvement": stats["surrogate_improvement"],
               "loss_before": stats["loss_before"], "loss_after": stats["loss_after"],
               "accepted": bool(stats["accepted"]), "ls_steps": int(stats["ls_steps"]),
               "grad_norm": stats["grad_norm"],
               "weight_mean": float(np.mean(weights)) if weights is not None else 1.0,
               "time_sample": round(t_sample, 4), "time_inner": round(t_inner, 4),
               "time_outer": round(t_outer, 4)}
        if self.maml.inner_lr is not None:   # Meta-SGD: where the learned step size stands
            lr = torch.cat([a.detach().reshape(-1) for a in self.maml.inner_lr.values()])
            row.update(inner_lr_mean=float(lr.mean()), inner_lr_min=float(lr.min()),
                       inner_lr_max=float(lr.max()))
        stats = dict(stats)
        stats.update(row)
        stats.update(pre_returns=pre, post_returns=post, task_weights=weights,
                     inner_episodes=inner_eps, tasks=tasks)
        self.last_stats = stats
        self.iteration += 1
        self.history.append(row)
        for h in self.hooks:
            h.on_iteration_end(it, tasks, train, valid, stats)
        return row

    # -- training loop (RunLoop.train) -------------------------------------------------------
    def _score(self, row: dict) -> float:
        return row["pre_return"] if self.num_inner_steps == 0 else row["post_return"]

    def _postfix(self, row: dict) -> dict:
        return {**super()._postfix(row), "kl": f"{row['kl']:.4f}"}

    def _train_start(self) -> None:
        for h in self.hooks:
            h.on_train_start(self)

    def _train_end(self) -> None:
        for h in self.hooks:
            h.on_train_end(self)

    # -- evaluation --------------------------------------------------------------------------
    def evaluate(self, tasks: Optional[Sequence[Any]] = None,
                 num_steps: Optional[int] = None) -> np.ndarray:
        """Few-shot evaluation on the fixed test tasks (or ``tasks``): mean return after
        0..``num_steps`` VPG steps, ``(num_steps + 1, n_tasks)``. Same noise every call, so
        two evaluations differ only through the policy. Appends a row to ``eval_history``
        when run on the default tasks."""
        cfg = self.config
        if self._eval_sampler is None:
            self._eval_sampler = BatchSampler(
                cfg.family, cfg.eval_trajs_per_task, cfg.horizon, cfg.env_kwargs,
                gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, baseline_reg=cfg.baseline_reg,
                normalize_advantages=cfg.normalize_advantages, max_envs=cfg.max_envs,
                num_workers=self.num_workers, fill_steps=cfg.fill_steps)
        self._eval_sampler.rng = make_rng(self._eval_seed)
        k = cfg.eval_inner_steps if num_steps is None else int(num_steps)
        sizes = cfg.eval_step_sizes if self.maml.inner_lr is None else [self.maml.inner_lr]
        res = evaluate_adaptation(self.policy, self._eval_sampler,
                                  self.eval_tasks if tasks is None else tasks, k,
                                  sizes, inner_params=cfg.inner_params)
        if tasks is None:
            row = {"iteration": self.iteration, "env_steps": self.env_steps}
            row.update({f"return_step{j}": float(res[j].mean()) for j in range(k + 1)})
            self.eval_history.append(row)
        return res

    # -- persistence -------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """JSON trainer state saved in checkpoints."""
        return {"iteration": self.iteration, "env_steps": self.env_steps,
                "wall_time": self.wall_time, "best_return": self.best_return,
                "best_iteration": self.best_iteration, "algo": self.config.algo}

    def save(self, name: str) -> Path:
        """Write ``checkpoints/<name>.safetensors``."""
        return save_checkpoint(self.checkpoint_dir / f"{name}.safetensors", self.policy,
                               self.config, self.state_dict(),
                               {"task": self.task_rng, "sampler": self.sampler.rng},
                               inner_lr=self.maml.inner_lr)

    def _load_inner_lr(self, saved, path) -> None:
        """Copy a checkpoint's learned inner step size into :attr:`maml`'s."""
        own = self.maml.inner_lr
        if sorted(saved) != sorted(own) or any(tuple(saved[n].shape) != tuple(a.shape)
                                               for n, a in own.items()):
            raise CheckpointError(f"checkpoint {str(path)!r} has a learned inner step size "
                                  f"for {sorted(saved)}; this run adapts {sorted(own)}")
        with torch.no_grad():
            for n, a in own.items():
                a.copy_(saved[n].to(a.dtype))

    def _resume(self) -> None:
        ckpt = self._restore_run({"task": self.task_rng, "sampler": self.sampler.rng})
        path = ckpt.path
        ckpt.load_into(self.policy)
        if self.maml.inner_lr is not None:
            if not ckpt.inner_lr:
                raise CheckpointError(f"checkpoint {str(path)!r} lacks the learned inner step "
                                      "size (inner_lr.* tensors) of this Meta-SGD run")
            self._load_inner_lr(ckpt.inner_lr, path)


# -- command line -----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``train_maml``."""
    p = argparse.ArgumentParser(
        prog="train_maml",
        description="Train a MAML-TRPO meta-policy (or a multi-task 'pretrained' TRPO "
                    "policy) on an aedist_ros task family.")
    p.add_argument("--preset", help="preset name in params/maml (smoke, point_goal, "
                   "ant_direction, ...) or a YAML path; optional with --resume")
    p.add_argument("--out", required=True, help="run directory (curves, plot, checkpoints)")
    p.add_argument("--iterations", type=int, help="total meta-iterations (num_iterations)")
    p.add_argument("--seed", type=int, help="master seed")
    p.add_argument("--algo", choices=ALGOS,
                   help="maml (default), pretrain (multi-task TRPO baseline) or es_maml "
                        "(ES-MAML: ES inner and outer steps, aedist_ros.learn.es_maml)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from checkpoints/last.safetensors")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (value parsed as YAML); repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--mode", default="vanilla",
                   choices=("vanilla", "guided_ae", "aedist_guided_maml", "mutual"),
                   help="the seed paper's Algorithm 1 scheme: vanilla (plain MAML), guided_ae, "
                        "aedist_guided_maml, mutual (see docs/algorithm1.md)")
    p.add_argument("--a1-config", metavar="YAML",
                   help="YAML file of Algorithm1Config fields (aedist_ros.learn.algorithm1)")
    p.add_argument("--a1", dest="a1_overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override an Algorithm1Config key (value parsed "
                   "as YAML, e.g. c=0.5, metric_config.latent=4); repeatable")
    p.add_argument("--experts", metavar="DIR",
                   help="expert cache (train_experts) giving R_expert(T_i) and expert "
                        "rollouts; required by --mode guided_ae and mutual")
    p.add_argument("--expert-trajs", type=int, default=10,
                   help="expert rollouts per task for AEDist scoring (default 10)")
    return p


def _algorithm1_hooks(args: argparse.Namespace, config: MAMLConfig) -> list:
    """The hooks of the seed's Algorithm 1 scheme ``--mode`` (with ``--experts``' returns and
    rollouts where the scheme needs them)."""
    from aedist_ros.learn.algorithm1 import (expert_protocol, load_algorithm1_config,
                                             make_hooks)
    a1_config = load_algorithm1_config(args.a1_config, parse_overrides(args.a1_overrides),
                                       mode=args.mode)
    expert_return = expert_rollouts = None
    if args.experts is not None:
        from aedist_ros.learn.experts import ExpertLibrary
        library = ExpertLibrary.open(args.experts, config.family, train_missing=False)
        expert_return, expert_rollouts = expert_protocol(
            library, n_trajs=args.expert_trajs, seed=config.seed)
    return make_hooks(a1_config, expert_return, expert_rollouts)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``train_maml``; returns the exit status (0 ok, 2 bad input, 1 a sampler
    worker failed)."""
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    from aedist_ros.outputs import output_dir_error
    if output_dir_error(out):
        print(f"train_maml: error: {output_dir_error(out)}", file=sys.stderr)
        return 2
    try:
        overrides = parse_overrides(args.overrides)
        if args.iterations is not None:
            overrides["num_iterations"] = args.iterations
        if args.seed is not None:
            overrides["seed"] = args.seed
        if args.algo is not None:
            overrides["algo"] = args.algo
        last = out / "checkpoints" / "last.safetensors"
        if args.resume:
            if args.preset is not None:
                config = load_preset(args.preset, overrides)
            else:
                saved = load_checkpoint(last).typed_config()
                config = saved.replace(**overrides)
        else:
            if args.preset is None:
                raise ConfigError("--preset is required (unless --resume)")
            if last.exists():
                raise ConfigError(f"{str(out)!r} already holds a run; pass --resume to "
                                  "continue it or choose another --out")
            config = load_preset(args.preset, overrides)
        if config.algo == "es_maml":
            if args.mode != "vanilla" or args.experts or args.a1_config or args.a1_overrides:
                raise ConfigError("--mode, --a1-config, --a1 and --experts (Algorithm 1's "
                                  "hooks) need a MAML-TRPO run; algo 'es_maml' takes none")
            from aedist_ros.learn.es_maml import ESMAMLTrainer
            trainer = ESMAMLTrainer(config, out, resume=args.resume,
                                    progress=not args.no_progress)
        else:
            trainer = Trainer(config, out, hooks=_algorithm1_hooks(args, config),
                              resume=args.resume, progress=not args.no_progress)
        trainer.train()
    except (ConfigError, CheckpointError, FileNotFoundError) as exc:
        print(f"train_maml: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except WorkerError as exc:  # a sampler worker died / its env went non-finite
        print(f"train_maml: sampling failed (resume from the last checkpoint with --resume): "
              f"{exc}", file=sys.stderr)
        return 1
    last_row = trainer.history[-1] if trainer.history else {}
    summary = {"out": str(out), "iterations": trainer.iteration,
               "env_steps": trainer.env_steps, "best_return": trainer.best_return,
               "best_iteration": trainer.best_iteration,
               "last_pre_return": last_row.get("pre_return"),
               "last_post_return": last_row.get("post_return")}
    print(json.dumps({k: _clean(v) for k, v in summary.items()}, allow_nan=False))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
