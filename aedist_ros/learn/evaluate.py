"""``evaluate_policy``: run any checkpoint this package writes on any registered env and task.

::

    evaluate_policy --checkpoint CKPT --env ENV_ID [--task SPEC] [--env-kwargs k=v ...]
                    [--adapt-steps K [--inner-step {vpg,es} --es-sigma S --es-step-size A]]
                    --episodes N [--seed S] [--json]

* ``CKPT``: a policy checkpoint (meta-policy, expert, adapted; :mod:`aedist_ros.learn.checkpoint`;
  the ``policy_spec`` names the policy class, :mod:`aedist_ros.learn.gait_policy`).
* ``ENV_ID``: a Gymnasium id registered by :mod:`aedist_ros.sim` (``aedist_ros/Tensegrity-v0``,
  ``aedist_ros/TensegrityLocomotion-v0``, ...) or a task family name (its host env).
* ``SPEC``: the graph's task grammar (:func:`aedist_ros.graph_tasks.parse_task_spec`), e.g.
  ``tensegrity_incline:incline=12.5``; any value in the family's range. Default: the env's
  default task.
* ``--env-kwargs k=v``: constructor arguments (values parsed as YAML), e.g. ``control=landing``.
* ``--adapt-steps K``: first adapt the policy with K steps of its own kind on the task: ES
  steps for an ES-MAML checkpoint (``algo: es_maml``, below, with the settings it was
  meta-trained with), else VPG steps (sampled rollouts;
  step sizes, batch, advantages and adapted parameters from the checkpoint's config:
  ``eval_step_sizes`` or ``fast_lr``, ``trajs_per_task``, ``gamma``, ``gae_lambda``,
  ``baseline_reg``, ``normalize_advantages``, ``inner_params``), as MAML's evaluation does; 0
  (default) evaluates the checkpoint as is.
  ``--inner-step es --es-sigma S --es-step-size A [--es-episodes N]``: ES steps
  (:mod:`aedist_ros.learn.es_step`) on the same ``inner_params``: N mean-action episodes (default
  ``trajs_per_task``) at antithetic perturbations of scale S, step A along the estimate (an
  ES-MAML checkpoint's ``es_sigma`` / ``fast_lr`` where not given); ``--inner-step vpg`` takes
  VPG steps whatever trained the checkpoint.

Every episode runs the deterministic mean action; the same number of episodes with sampled
actions is reported beside them (``sampled``). Distance is the centre of mass's displacement
along the task's heading (uphill for a positive incline) where the env measures it
(``com_forward``), else null. Speeds divide by the simulated seconds. A diverged simulation ends
its episode with ``"nan": true`` (distance up to the last finite state).

JSON (``--json``)::

    {"env": ..., "env_kwargs": {...}, "task": ..., "checkpoint": ..., "policy_class": ...,
     "adapt_steps": K, "inner_step": {"kind": "vpg"} (or "es" with its settings),
     "episodes": [{"return": r, "distance_m": d, "speed_m_s": v, "speed_bar_lengths_s": v,
     "nan": false, "seconds": s}, ...], "mean": {same keys},
     "sampled": {"episodes": [...], "mean": {...}}}

Bad input (unknown env, task outside the family's range, a checkpoint that cannot be read or
whose action space does not match the env, unknown env kwargs) is one line on stderr, exit 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import sys
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch
import yaml

PROG = "evaluate_policy"
#: Episode keys (the ``mean`` row averages them; ``nan`` becomes the fraction of NaN episodes).
KEYS = ("return", "distance_m", "speed_m_s", "speed_bar_lengths_s", "nan", "seconds")
#: Upper bound on steps per episode (envs truncate far earlier; guards a misconfigured env).
MAX_STEPS = 10 ** 6


class UsageError(ValueError):
    """Bad command-line input (one line, exit 2)."""


def env_factory(env_id: str):
    """The environment class of a registered Gymnasium id or a task family name."""
    from aedist_ros.sim import FAMILIES, GYM_IDS, env_class
    if env_id in GYM_IDS:
        module, cls = GYM_IDS[env_id].split(":")
        return getattr(importlib.import_module(module), cls)
    if env_id in FAMILIES:
        return env_class(env_id)
    raise UsageError(f"unknown --env {env_id!r}; allowed: Gymnasium ids "
                     f"{', '.join(GYM_IDS)} or task families {', '.join(sorted(FAMILIES))}")


def parse_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``['control=landing', 'episode_seconds=30']`` -> dict (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--env-kwargs entry {item!r} is not key=value")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UsageError(f"--env-kwargs {key.strip()}: value {value!r} is not valid "
                             "YAML") from None
    return out


def _init_params(cls) -> tuple[list[str], bool]:
    """Constructor keywords of ``cls``, following ``**kwargs`` up the class hierarchy."""
    import inspect
    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        names += [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD
                  or p.kind is p.KEYWORD_ONLY]
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return list(dict.fromkeys(names)), False
    return list(dict.fromkeys(names)), True


def make_env(env_id: str, env_kwargs: dict[str, Any], task_spec: Optional[str], seed: int):
    """Build the env and set the task; UsageError for bad kwargs or a task it cannot host."""
    cls = env_factory(env_id)
    params, accepts_any = _init_params(cls)
    bad = sorted(k for k in env_kwargs if k not in params and not accepts_any)
    if bad or "task" in env_kwargs or "family" in env_kwargs:
        allowed = [p for p in params if p not in ("self", "task", "family")]
        raise UsageError(f"--env-kwargs {bad or ['task/family']} not accepted by {env_id}; "
                         f"allowed: {', '.join(allowed)}")
    task = None
    if task_spec is not None:
        from aedist_ros.graph_tasks import parse_task_spec
        try:
            task = parse_task_spec(task_spec)
        except ValueError as exc:
            raise UsageError(f"--task: {exc}") from None
        families = getattr(cls, "families", ())
        if task.family not in families:
            raise UsageError(f"--task {task_spec!r}: family {task.family!r} is not hosted by "
                             f"{env_id} (hosts: {', '.join(families)})")
    kwargs = dict(env_kwargs)
    if "seed" in params or accepts_any:     # point navigation's env takes no seed
        kwargs.setdefault("seed", seed)
    try:
        env = cls(family=task.family if task else None, **kwargs) if "family" in params \
            else cls(**kwargs)
        if task is not None:
            env.set_task(task)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{env_id} with --env-kwargs {env_kwargs} and --task "
                         f"{task_spec!r}: {exc}") from None
    return env


def load_policy(path: str, env):
    """Read the checkpoint and check its action space against ``env``; -> (policy, ckpt)."""
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    from aedist_ros.learn.gait_policy import check_policy_env
    try:
        ckpt = load_checkpoint(path)
        policy = ckpt.make_policy()
    except (CheckpointError, FileNotFoundError, OSError) as exc:
        raise UsageError(f"--checkpoint {path!r}: {exc}") from None
    try:
        check_policy_env(policy, env, where=f"checkpoint {path!r}")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return policy, ckpt


def adapt_params(policy, ckpt, env, steps: int, seed: int, each_step=None, es=None):
    """``steps`` first-order VPG steps on the env's task (MAML's evaluation protocol), with
    the checkpoint's learned step size where it has one (Meta-SGD), else its
    ``eval_step_sizes`` (or ``fast_lr``); with ``es`` (an
    :class:`~aedist_ros.learn.es_step.ESStep`) ES steps instead, on the same parameters
    (mean-action episodes on reset seeds ``seed + 500 + k * episodes + i``, perturbations from
    ``numpy.random.default_rng(seed)``).

    ``each_step(k, params)``, if given, is called with the parameters after ``k`` steps for
    every ``k`` in ``0..steps`` (the first ``k`` steps of a longer adaptation are the same
    steps as a ``k``-step one: same sampler seed and sequence)."""
    from aedist_ros.learn.maml import adapt, inner_param_names
    from aedist_ros.learn.policy import detach_params
    from aedist_ros.learn.sampler import BatchSampler
    params = detach_params(policy.params())
    if each_step is not None:
        each_step(0, params)
    if steps == 0:
        return params
    cfg = ckpt.config or {}
    sizes = cfg.get("eval_step_sizes") or [cfg.get("fast_lr", 0.1)]
    inner = cfg.get("inner_params", "all")
    try:
        names = inner_param_names(params.keys(), inner)
    except ValueError as exc:
        raise UsageError(f"checkpoint config: {exc}") from None
    if es is not None:
        return es_adapt_on_env(env, policy, params, names, steps, seed, as_es_step(es, cfg),
                               each_step)
    task = env.task
    kwargs = {k: getattr(env, k) for k in ("control", "episode_seconds") if hasattr(env, k)}
    kwargs = {**dict(cfg.get("env_kwargs") or {}), **kwargs}
    horizon = int(getattr(env, "horizon", cfg.get("horizon", 200)))
    sampler = BatchSampler(task.family, int(cfg.get("trajs_per_task", 10)), horizon, kwargs,
                           gamma=float(cfg.get("gamma", 0.99)),
                           gae_lambda=float(cfg.get("gae_lambda", 1.0)),
                           baseline_reg=float(cfg.get("baseline_reg", 1e-5)),
                           normalize_advantages=bool(cfg.get("normalize_advantages", True)),
                           seed=seed, fill_steps=bool(cfg.get("fill_steps", False)))
    learned = getattr(ckpt, "inner_lr", None)     # Meta-SGD: the step size it learned
    try:
        for k in range(steps):
            eps = sampler.sample(policy, [task], params=params)[0]
            lr = dict(learned) if learned else float(sizes[min(k, len(sizes) - 1)])
            params = detach_params(adapt(policy, params, eps, lr, first_order=True,
                                         inner_params=inner))
            if each_step is not None:
                each_step(k + 1, params)
    finally:
        sampler.close()
    return params


def as_es_step(es, cfg: Optional[dict] = None, inner_step: Optional[str] = None):
    """The ES step to adapt with, or None for VPG steps.

    ``inner_step``: ``"vpg"``, ``"es"`` or None (default: ``"es"`` when ``es`` is given or the
    checkpoint was trained by ES-MAML, ``algo: es_maml``, else ``"vpg"``). ``es``: an
    :class:`~aedist_ros.learn.es_step.ESStep`, or a mapping with ``sigma``, ``step_size`` and
    ``episodes`` whose missing (None) entries come from an ES-MAML checkpoint's config
    (``es_sigma``, ``fast_lr``, ``trajs_per_task``: the step it was meta-trained with);
    ``episodes`` otherwise defaults to ``trajs_per_task``, as the VPG step's batch. Bad or
    missing values are a UsageError."""
    from aedist_ros.learn.es_step import ESStep, es_step_of
    cfg = cfg or {}
    own = cfg.get("algo") == "es_maml"
    if inner_step is None:
        inner_step = "es" if es is not None or own else "vpg"
    if inner_step not in ("vpg", "es"):
        raise UsageError(f"--inner-step must be vpg or es, got {inner_step!r}")
    if inner_step == "vpg":
        if es is not None:
            raise UsageError("--es-sigma, --es-step-size and --es-episodes need "
                             "--inner-step es")
        return None
    if isinstance(es, ESStep):
        return es
    es = {k: v for k, v in dict(es or {}).items() if v is not None}
    try:
        if own:     # the step it was meta-trained with, where not given
            es = {**dataclasses.asdict(es_step_of(cfg)), **es}
    except (ValueError, KeyError) as exc:
        raise UsageError(f"--inner-step es: the checkpoint's ES settings: {exc}") from None
    es.setdefault("episodes", int(cfg.get("trajs_per_task", 10)))
    missing = [f"--es-{k.replace('_', '-')}" for k in ("sigma", "step_size") if k not in es]
    if missing:
        raise UsageError(f"--inner-step es needs {' and '.join(missing)} (the checkpoint was "
                         f"trained by algo {cfg.get('algo', 'unknown')!r}, not es_maml, so it "
                         "has no ES step of its own)")
    try:
        return ESStep(es["sigma"], es["step_size"], es["episodes"])
    except ValueError as exc:
        raise UsageError(f"--inner-step es: {exc}") from None


def es_adapt_on_env(env, policy, params: Mapping[str, torch.Tensor], names: Sequence[str],
                    steps: int, seed: int, step, each_step=None,
                    episodes: list | None = None) -> dict[str, torch.Tensor]:
    """``steps`` ES steps (``step``: an :class:`~aedist_ros.learn.es_step.ESStep`) of
    ``policy`` on ``env``'s current task: the protocol of
    ``evaluate_policy --inner-step es`` and of ES-MAML's inner loop
    (:mod:`aedist_ros.learn.es_maml`), one definition for both.

    Step ``k`` scores its perturbed policies with one mean-action episode each on reset seeds
    ``seed + ES_RESET_SEED_OFFSET + k * step.episodes + i``; the perturbations come from
    ``numpy.random.default_rng(seed)``. ``each_step(k, params)``, if given, sees the parameters
    after ``k`` steps (``k`` = 1..steps); ``episodes``, if given, receives every scored
    episode's row (:func:`run_episode`: return, nan flag, ...) in
    order. Returns the adapted parameters (new tensors for ``names``)."""
    from aedist_ros.learn.es_step import ES_RESET_SEED_OFFSET, es_adapt
    rng = np.random.default_rng(seed)
    for k in range(steps):
        first = seed + ES_RESET_SEED_OFFSET + k * step.episodes

        def score(p, i, first=first):
            row = run_episode(env, policy, p, True, first + i, np.random.default_rng(0))
            if episodes is not None:
                episodes.append(row)
            return row["return"]
        params = es_adapt(params, names, score, step, rng)
        if each_step is not None:
            each_step(k + 1, params)
    return params


def run_episode(env, policy, params, deterministic: bool, seed: int,
                rng: np.random.Generator) -> dict[str, Any]:
    """One episode; returns the :data:`KEYS` of it."""
    obs, _ = env.reset(seed=seed)
    fwd = getattr(env, "com_forward", None)
    x0 = fwd() if fwd else None
    x_last = x0
    total, steps, nan = 0.0, 0, False
    for _ in range(MAX_STEPS):
        if not np.isfinite(obs).all():
            nan = True
            break
        a = policy.act(obs, params, deterministic=deterministic, generator=rng)
        obs, r, term, trunc, info = env.step(a)
        steps += 1
        if info.get("nan") or info.get("sim_diverged") or not math.isfinite(r):
            nan = True
            break
        total += float(r)
        if fwd:
            x_last = fwd()
        if term or trunc:
            break
    # an env without a time step (point navigation) counts steps as its seconds
    seconds = env.sim_time() if hasattr(env, "sim_time") else \
        steps * float(getattr(env, "dt", 1.0))
    dist = None if x0 is None else float(x_last - x0)
    speed = None if dist is None or seconds <= 0 else dist / seconds
    bar = getattr(env, "bar_length", None)
    return {"return": total, "distance_m": dist, "speed_m_s": speed,
            "speed_bar_lengths_s": None if speed is None or not bar else speed / bar,
            "nan": nan, "seconds": float(seconds)}


def mean_row(rows: Sequence[dict], keys: Optional[Sequence[str]] = None) -> dict[str, Any]:
    """Mean of every key (None where any episode has None; ``nan``: any episode diverged);
    ``keys`` default the episode row's (``KEYS``)."""
    out: dict[str, Any] = {}
    for k in KEYS if keys is None else keys:
        vals = [r[k] for r in rows]
        if k == "nan":
            out[k] = bool(any(vals))
        elif any(v is None for v in vals):
            out[k] = None
        else:
            out[k] = float(np.mean(vals))
    return out


def evaluate(checkpoint: str, env_id: str, task: Optional[str] = None,
             env_kwargs: Optional[dict] = None, adapt_steps: int = 0, episodes: int = 1,
             seed: int = 0, sampled: bool = True, es=None,
             inner_step: Optional[str] = None) -> dict[str, Any]:
    """The JSON object of ``evaluate_policy`` (raises UsageError for bad input); ``es`` and
    ``inner_step``: what adapts it (:func:`as_es_step`; default the checkpoint's own step)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"--episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(adapt_steps, bool) or not isinstance(adapt_steps, int) or adapt_steps < 0:
        raise UsageError(f"--adapt-steps must be an integer >= 0, got {adapt_steps!r}")
    env_kwargs = dict(env_kwargs or {})
    env = make_env(env_id, env_kwargs, task, seed)
    try:
        policy, ckpt = load_policy(checkpoint, env)
        es = as_es_step(es, ckpt.config, inner_step)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            params = adapt_params(policy, ckpt, env, adapt_steps, seed, es=es)
        rows = [run_episode(env, policy, params, True, seed + i, np.random.default_rng(0))
                for i in range(episodes)]
        out = {"env": env_id, "env_kwargs": env_kwargs,
               "task": getattr(getattr(env, "task", None), "name", None),
               "checkpoint": str(checkpoint),
               "policy_class": ckpt.policy_spec.get("policy_class", "gaussian_mlp"),
               "adapt_steps": adapt_steps, "inner_step": inner_step_row(es),
               "seed": seed, "deterministic": True, "episodes": rows, "mean": mean_row(rows)}
        if sampled:
            rng = np.random.default_rng(seed)
            srows = [run_episode(env, policy, params, False, seed + i, rng)
                     for i in range(episodes)]
            out["sampled"] = {"episodes": srows, "mean": mean_row(srows)}
        return out
    finally:
        env.close()


def inner_step_row(es) -> dict[str, Any]:
    """What adapted the policy, for the JSON: ``{"kind": "vpg"}`` or the ES settings of
    ``es`` (an :class:`~aedist_ros.learn.es_step.ESStep`)."""
    if es is None:
        return {"kind": "vpg"}
    return {"kind": "es", "sigma": es.sigma, "step_size": es.step_size,
            "episodes": es.episodes}


def evaluate_steps(checkpoint: str, env_id: str, task: Optional[str] = None,
                   env_kwargs: Optional[dict] = None, max_steps: int = 3, episodes: int = 1,
                   seed: int = 0, es=None,
                   inner_step: Optional[str] = None) -> list[dict[str, Any]]:
    """``[evaluate(..., adapt_steps=k, sampled=False) for k in 0..max_steps]`` from one
    adaptation run (each ``k``-step policy is the first ``k`` steps of the ``max_steps`` one, so
    the results are the same at about half the sampling)."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0:
        raise UsageError(f"max_steps must be an integer >= 0, got {max_steps!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"--episodes must be an integer >= 1, got {episodes!r}")
    env_kwargs = dict(env_kwargs or {})
    env = make_env(env_id, env_kwargs, task, seed)
    outs: list[dict[str, Any]] = []
    try:
        policy, ckpt = load_policy(checkpoint, env)
        es = as_es_step(es, ckpt.config, inner_step)

        def measure(k, params):
            rows = [run_episode(env, policy, params, True, seed + i, np.random.default_rng(0))
                    for i in range(episodes)]
            outs.append({"env": env_id, "env_kwargs": env_kwargs,
                         "task": getattr(getattr(env, "task", None), "name", None),
                         "checkpoint": str(checkpoint),
                         "policy_class": ckpt.policy_spec.get("policy_class", "gaussian_mlp"),
                         "adapt_steps": k, "inner_step": inner_step_row(es),
                         "seed": seed, "deterministic": True,
                         "episodes": rows, "mean": mean_row(rows)})
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            adapt_params(policy, ckpt, env, max_steps, seed, each_step=measure, es=es)
        return outs
    finally:
        env.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Run a policy checkpoint deterministically (mean action) on a "
                               "registered env and task; print returns, distance and speed.")
    p.add_argument("--checkpoint", required=True, help="policy checkpoint (.safetensors)")
    p.add_argument("--env", required=True, help="Gymnasium id (aedist_ros/...) or task family")
    p.add_argument("--task", help="task in the graph's grammar, e.g. "
                                  "tensegrity_incline:incline=12.5 (default: the env's)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V",
                   help="env constructor arguments, values as YAML (e.g. control=landing)")
    p.add_argument("--adapt-steps", type=int, default=0,
                   help="VPG adaptation steps on the task before evaluating (default 0)")
    p.add_argument("--inner-step", choices=("vpg", "es"),
                   help="what --adapt-steps takes: VPG steps as MAML's evaluation, or ES steps "
                        "on the same parameters (mean-action episodes at antithetic "
                        "perturbations; --es-sigma and --es-step-size, default an ES-MAML "
                        "checkpoint's own). Default: the checkpoint's own step (es for algo "
                        "es_maml, else vpg)")
    p.add_argument("--es-sigma", type=float,
                   help="ES perturbation scale (> 0; default an ES-MAML checkpoint's es_sigma)")
    p.add_argument("--es-step-size", type=float,
                   help="ES step size (> 0; default an ES-MAML checkpoint's fast_lr)")
    p.add_argument("--es-episodes", type=int,
                   help="ES episodes per step (even; default the checkpoint's trajs_per_task)")
    p.add_argument("--episodes", type=int, required=True, help="episodes (>= 1)")
    p.add_argument("--seed", type=int, default=0, help="reset / noise seed (default 0)")
    p.add_argument("--no-sampled", action="store_true",
                   help="skip the episodes with sampled actions")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.seed < 0:
            raise UsageError(f"--seed must be >= 0, got {args.seed}")
        es = None
        if any(v is not None for v in (args.es_sigma, args.es_step_size, args.es_episodes)):
            if args.inner_step != "es":
                raise UsageError("--es-sigma, --es-step-size and --es-episodes need "
                                 "--inner-step es")
            es = {"sigma": args.es_sigma, "step_size": args.es_step_size,
                  "episodes": args.es_episodes}
        out = evaluate(args.checkpoint, args.env, args.task, parse_env_kwargs(args.env_kwargs),
                       args.adapt_steps, args.episodes, args.seed, not args.no_sampled, es,
                       args.inner_step)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{out['env']} {out['task']} ({out['policy_class']}, adapt_steps "
          f"{out['adapt_steps']})")
    for i, r in enumerate(out["episodes"] + [out["mean"]]):
        name = "mean" if i == len(out["episodes"]) else f"ep {i}"
        print(f"{name:>6} return {r['return']:9.3f} distance {r['distance_m']} m "
              f"speed {r['speed_m_s']} m/s nan {r['nan']}")
    if "sampled" in out:
        print(f"sampled-action mean return {out['sampled']['mean']['return']:.3f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
