"""MAML-TRPO configuration: one dataclass, every hyperparameter documented where declared.

Presets live as YAML in ``params/maml/<name>.yaml`` (loaded with ``yaml.safe_load``); every
key of a preset must be a field of :class:`MAMLConfig`. :func:`load_preset` reads a preset by
name or path and applies overrides (``{"fast_lr": 0.05, "env_kwargs.horizon": 50}``);
:func:`parse_overrides` turns ``key=value`` strings (the CLI's ``--set``) into such a dict.
Defaults follow Finn et al.'s 2-D navigation setting (cbfinn/maml_rl).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping, Optional, Sequence, Union

from aedist_ros.spec import Spec, SpecError, SpecTypeError, parse_set_items

#: algorithms the trainer runs
ALGOS = ("maml", "pretrain", "es_maml")
#: hidden activations of the policy
ACTIVATION_NAMES = ("relu", "tanh")
#: KL Hessian-vector product methods (all exact; see MAMLTRPO)
HVP_METHOD_NAMES = ("fisher", "fisher_autograd", "autograd")
#: TRPO step directions (see :class:`~aedist_ros.learn.maml.MAMLTRPO`)
OUTER_DIRECTION_NAMES = ("natural", "gradient")
#: parameter subsets the inner step can adapt (aedist_ros.learn.maml.INNER_PARAMS' keys)
INNER_PARAMS_NAMES = ("all", "mu_bias", "mu_bias_log_std", "context")


class ConfigError(SpecError):
    """An invalid configuration value, key or preset."""


class ConfigTypeError(ConfigError, SpecTypeError):
    """A configuration value of the wrong type."""


@dataclass
class PolicyTRPOSpec(Spec):
    """The part MAML-TRPO runs and per-task TRPO experts share: task family, sampling,
    returns and advantages, the TRPO step, the policy and resources (:class:`MAMLConfig` and
    :class:`~aedist_ros.learn.experts.ExpertConfig` are both this plus their own fields)."""

    error: ClassVar[type] = ConfigError
    type_error: ClassVar[type] = ConfigTypeError

    description: str = ""
    """Free text describing the run (informational)."""

    # -- tasks and sampling -----------------------------------------------------------------
    family: str = "point_goal"
    """Task family (aedist_ros.sim.FAMILIES): point_goal, ant_direction, ant_velocity,
    ant_goal, tensegrity_incline."""
    env_kwargs: dict = field(default_factory=dict)
    """Extra keyword arguments for the environment constructor."""
    trajs_per_task: int = 20
    """Trajectories sampled per task and adaptation step (K; 'fast_batch_size')."""
    horizon: int = 100
    """Maximum steps per trajectory (also passed to the env when it takes 'horizon')."""
    max_envs: Optional[int] = None
    """At most this many environments are stepped together (None: all M * K at once)."""
    fill_steps: bool = False
    """The batch unit. False: trajs_per_task trajectories per task, however long they last.
    True: rllab's (the MAML reference's sampler): a budget of trajs_per_task * horizon env
    steps per task, filled with whole episodes, so episodes that end early (a fall) are
    replaced by more episodes instead of leaving the task with fewer steps."""

    # -- returns and advantages -------------------------------------------------------------
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 1.0
    """GAE lambda (1.0: Monte-Carlo returns minus the baseline)."""
    baseline_reg: float = 1e-5
    """Ridge coefficient of the per-task linear feature baseline."""
    normalize_advantages: bool = True
    """Centre and scale advantages per task."""

    # -- TRPO step --------------------------------------------------------------------------
    max_kl: float = 0.01
    """Trust-region bound on the mean KL between old and new (post-adaptation) policies."""
    cg_iters: int = 10
    """Conjugate-gradient iterations."""
    cg_damping: float = 1e-5
    """Damping added to the KL Hessian in conjugate gradient."""
    ls_backtrack_ratio: float = 0.8
    """Backtracking line search: step shrink factor per try."""
    ls_max_steps: int = 15
    """Backtracking line search: maximum tries."""
    hvp_method: str = "fisher"
    """KL Hessian-vector products (all exact): 'fisher' (J^T F J by hand-written batched
    products through the inner step, fastest; policies other than the Gaussian MLP fall back
    to 'fisher_autograd'), 'fisher_autograd' (J^T F J through autograd's graph of the inner
    step, the path before) or 'autograd' (the KL gradient differentiated again)."""

    outer_direction: str = "natural"
    """TRPO step direction: 'natural' (conjugate gradient on the KL Hessian, TRPO's) or
    'gradient' (the plain gradient scaled to max_kl by the curvature along it, then the same
    line search): the step the reference's rllab optimizer takes in effect, its
    finite-difference Hessian-vector product (base_eps 1e-8, float32) being exactly zero on
    conjugate gradient's first vector at its batch sizes (scripts/ant_rllab_probe.py hvp)."""

    # -- policy -----------------------------------------------------------------------------
    hidden_sizes: tuple[int, ...] = (100, 100)
    """Hidden layer widths of the Gaussian MLP policy."""
    activation: str = "relu"
    """Hidden activation: 'relu' or 'tanh'."""
    init_std: float = 1.0
    """Initial action standard deviation (learned, state-independent log-std)."""
    policy_class: str = "gaussian_mlp"
    """Policy class (aedist_ros.learn.gait_policy.POLICY_CLASSES): gaussian_mlp or
    gait_residual (mean starts at 0: a residual on the tensegrity's scripted gait)."""
    init_checkpoint: str = ""
    """Warm start: a checkpoint of this policy class and shape whose parameters the policy
    starts from ('' = fresh initialisation; an expert config hashes it when set)."""

    # -- reproducibility and resources ------------------------------------------------------
    seed: int = 0
    """Master seed: policy init, task sampling, rollout noise and evaluation streams."""
    torch_threads: int = 1
    """torch.set_num_threads for training (the trainer sets it process-wide)."""
    num_workers: Optional[int] = None
    """Sampler worker processes, 1..cores (None: all cores); results do not depend on it."""

    def check(self, where: str = "") -> None:
        """Check the shared fields; raise :class:`ConfigError` saying what is allowed."""
        from aedist_ros.sim import FAMILIES  # local import: keep config importable cheaply

        _choice("family", self.family, tuple(sorted(FAMILIES)), self.error)
        _choice("activation", self.activation, ACTIVATION_NAMES, self.error)
        _choice("hvp_method", self.hvp_method, HVP_METHOD_NAMES, self.error)
        _choice("outer_direction", self.outer_direction, OUTER_DIRECTION_NAMES, self.error)
        from aedist_ros.learn.gait_policy import POLICY_CLASSES
        _choice("policy_class", self.policy_class, tuple(POLICY_CLASSES), self.error)
        if self.num_workers is not None:
            from aedist_ros.sim.parallel import check_num_workers  # local: cheap import
            try:
                check_num_workers(self.num_workers)
            except ValueError as exc:
                raise self.error(str(exc)) from None
        for name in ("trajs_per_task", "horizon", "cg_iters", "ls_max_steps", "torch_threads"):
            _at_least(name, getattr(self, name), 1, error=self.error)
        _at_least("seed", self.seed, 0, error=self.error)
        if self.max_envs is not None:
            _at_least("max_envs", self.max_envs, 1, error=self.error)
        _interval("gamma", self.gamma, 0.0, 1.0, error=self.error)
        _interval("gae_lambda", self.gae_lambda, 0.0, 1.0, error=self.error)
        _interval("cg_damping", self.cg_damping, 0.0, math.inf, error=self.error)
        for name in ("baseline_reg", "max_kl", "init_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise self.error(f"{name} must be a positive finite number, got {v!r}")
        if not 0.0 < self.ls_backtrack_ratio < 1.0:
            raise self.error(f"ls_backtrack_ratio must be in (0, 1), got "
                             f"{self.ls_backtrack_ratio!r}")
        if not self.hidden_sizes or any(h < 1 for h in self.hidden_sizes):
            raise self.error(f"hidden_sizes must be a non-empty list of positive integers, "
                             f"got {list(self.hidden_sizes)}")


@dataclass
class MAMLConfig(PolicyTRPOSpec):
    """Every setting of a MAML-TRPO (or multi-task 'pretrain' TRPO) run."""

    preset_dir: ClassVar[str] = "maml"

    # -- bookkeeping ------------------------------------------------------------------------
    preset: str = ""
    """Name of the preset this config came from (informational)."""
    algo: str = "maml"
    """'maml' (MAML-TRPO), 'pretrain' (plain multi-task TRPO on the pre-adaptation loss of
    the same task distribution: the 'pretrained' baseline) or 'es_maml' (ES-MAML, Song et al.
    ICLR 2020: an ES inner step and an ES outer step, no gradients at all;
    :mod:`aedist_ros.learn.es_maml` and the ``es_*`` fields below)."""
    meta_batch_size: int = 20
    """Tasks per meta-iteration (M; 'meta_batch_size' in the reference)."""

    # -- meta-training ----------------------------------------------------------------------
    num_iterations: int = 100
    """Meta-iterations (outer steps) in total; resuming continues up to this number."""
    fast_lr: float = 0.1
    """Inner VPG step size alpha (on the parameters ``inner_params`` names)."""
    num_inner_steps: int = 1
    """Inner VPG steps per task, each on freshly sampled trajectories (>= 1 for 'maml')."""
    first_order: bool = False
    """First-order MAML (inner gradients treated as constants) instead of second order."""
    inner_params: str = "all"
    """Which parameters the inner VPG step adapts (aedist_ros.learn.maml.INNER_PARAMS): 'all'
    (every parameter, log-std included), 'mu_bias' (only the policy's output bias: for the
    gait-residual policy, whose output weights start at 0, the state-independent gait) or
    'mu_bias_log_std' (output bias and log-std) or 'context' (the learned context of the
    gait_context policy class only, CAVIA-style). The outer TRPO step always updates every
    parameter; the exact 'fisher' curvature handles every choice. The adaptation protocol
    (train_maml's evaluation, adapt_maml, evaluate_policy --adapt-steps) reads it from the
    checkpoint's config, so it adapts the same parameters as training did."""
    learn_inner_lr: bool = False
    """Meta-SGD (Li et al. 2017): the inner step size is a meta-parameter with one entry per
    entry of the parameters ``inner_params`` names, initialised to ``fast_lr`` (or taken from
    ``init_checkpoint`` when that has one) and trained by the outer TRPO step together with
    the policy; checkpoints store it (``inner_lr.*`` tensors) and the adaptation protocol
    (train_maml's evaluation, adapt_maml's MAML row, evaluate_policy --adapt-steps, the online
    adapter) then steps with it instead of ``fast_lr`` / ``eval_step_sizes``. Default false:
    the fixed step ``fast_lr``."""

    # -- ES-MAML (algo 'es_maml') ------------------------------------------------------------
    es_sigma: float = 0.15
    """ES-MAML's inner step: scale of the antithetic perturbations of the ``inner_params``
    (parameter units). Its step size is ``fast_lr``, its batch ``trajs_per_task`` mean-action
    episodes (even: antithetic pairs), ``num_inner_steps`` steps; ``evaluate_policy`` and the
    table adapt an ES-MAML checkpoint with these same settings."""
    es_outer_params: tuple[str, ...] = ("context", "context_basis")
    """ES-MAML's outer step: the policy parameters it moves (by name; the others keep their
    initial or warm-start values). The default is the gait_context policy's start and basis."""
    es_outer_sigma: float = 0.05
    """ES-MAML's outer step: scale of the antithetic perturbations of ``es_outer_params``, one
    pair per meta-batch task (both members of a pair share the task, inner perturbations and
    reset seeds: common random numbers)."""
    es_outer_lr: float = 0.01
    """ES-MAML's outer step: Adam step size (ascent on the post-adaptation return)."""
    es_post_episodes: int = 1
    """ES-MAML: mean-action episodes that score each adapted outer perturbation."""

    # -- evaluation -------------------------------------------------------------------------
    eval_interval: int = 0
    """Evaluate every this many iterations (and at the end); 0 disables evaluation."""
    eval_num_tasks: int = 40
    """Fixed test tasks (drawn once from the seed) for evaluation."""
    eval_trajs_per_task: int = 20
    """Trajectories per test task and adaptation step during evaluation."""
    eval_inner_steps: int = 3
    """Evaluation reports returns after 0..eval_inner_steps VPG steps."""
    eval_step_sizes: tuple[float, ...] = (0.1, 0.05)
    """Step sizes of the evaluation VPG steps (the last one repeats)."""

    # -- checkpoints ------------------------------------------------------------------------
    checkpoint_interval: int = 10
    """Save checkpoints/iter_NNNNNN every this many iterations (0: only 'best' and 'last';
    'last' is written every iteration, 'best' whenever the training return improves)."""

    def check(self, where: str = "") -> None:
        """Check every field; raise :class:`ConfigError` saying what is wrong and allowed."""
        super().check(where)
        _choice("algo", self.algo, ALGOS)
        _choice("inner_params", self.inner_params, INNER_PARAMS_NAMES)
        _at_least("meta_batch_size", self.meta_batch_size, 1,
                  "a meta-batch needs at least one task")
        for name in ("eval_num_tasks", "eval_trajs_per_task"):
            _at_least(name, getattr(self, name), 1)
        for name in ("num_iterations", "num_inner_steps", "eval_interval",
                     "eval_inner_steps", "checkpoint_interval"):
            _at_least(name, getattr(self, name), 0)
        if self.algo == "maml" and self.num_inner_steps < 1:
            raise ConfigError("num_inner_steps must be >= 1 for algo 'maml' (use algo "
                              "'pretrain' for training without adaptation)")
        _interval("fast_lr", self.fast_lr, 0.0, math.inf, "the inner step size must be >= 0")
        if self.algo == "es_maml":
            self._check_es_maml()
        if not self.eval_step_sizes:
            raise ConfigError("eval_step_sizes needs at least one step size")
        for v in self.eval_step_sizes:
            _interval("eval_step_sizes entry", v, 0.0, math.inf)

    def _check_es_maml(self) -> None:
        """The fields ES-MAML needs (algo 'es_maml')."""
        for name in ("es_sigma", "es_outer_sigma", "es_outer_lr", "fast_lr"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive finite number for algo "
                                  f"'es_maml', got {v!r}")
        if self.trajs_per_task < 2 or self.trajs_per_task % 2:
            raise ConfigError(f"trajs_per_task must be an even integer >= 2 for algo "
                              f"'es_maml' (the ES step scores antithetic pairs), got "
                              f"{self.trajs_per_task!r}")
        _at_least("es_post_episodes", self.es_post_episodes, 1)
        if not self.es_outer_params or len(set(self.es_outer_params)) != len(
                self.es_outer_params):
            raise ConfigError(f"es_outer_params must name at least one policy parameter, "
                              f"each once, got {list(self.es_outer_params)}")
        if self.learn_inner_lr:
            raise ConfigError("learn_inner_lr (Meta-SGD) is not available with algo "
                              "'es_maml'; the outer step can learn the context basis, whose "
                              "length scales the inner step")


def field_names() -> list[str]:
    """All config keys, in declaration order."""
    return MAMLConfig.field_names()


def _choice(name: str, v: str, allowed: Sequence[str], error: type = ConfigError) -> None:
    if v not in allowed:
        raise error(f"unknown {name} {v!r}; allowed: {', '.join(allowed)}")


def _at_least(name: str, v: int, low: int, why: str = "", error: type = ConfigError) -> None:
    if v < low:
        extra = f" ({why})" if why else ""
        raise error(f"{name} must be >= {low}, got {v!r}{extra}")


def _interval(name: str, v: float, low: float, high: float, why: str = "",
              error: type = ConfigError) -> None:
    if not (math.isfinite(v) and low <= v <= high):
        extra = f" ({why})" if why else ""
        hi = "inf" if math.isinf(high) else f"{high:g}"
        raise error(f"{name} must be in [{low:g}, {hi}], got {v!r}{extra}")


# -- presets and overrides (the spine's, under the names the CLIs and tests use) ----------
def available_presets() -> list[str]:
    """Names of the presets in ``params/maml``."""
    return MAMLConfig.available_presets()


def preset_path(name_or_path: Union[str, os.PathLike]) -> Path:
    """Resolve a preset name (``'smoke'``) or a YAML path to an existing file."""
    return Path(MAMLConfig.preset_path(name_or_path))


def apply_overrides(base: Mapping[str, Any], overrides: Optional[Mapping[str, Any]]
                    ) -> dict[str, Any]:
    """``base`` updated with ``overrides``; a dotted key ``env_kwargs.x`` sets one entry of
    the ``env_kwargs`` mapping. Unknown keys raise :class:`ConfigError`."""
    return MAMLConfig.apply_overrides(base, overrides)


def load_preset(name_or_path: Union[str, os.PathLike],
                overrides: Optional[Mapping[str, Any]] = None) -> MAMLConfig:
    """Load a preset (name in ``params/maml`` or a YAML path), apply ``overrides``, validate."""
    return MAMLConfig.load(name_or_path, overrides)


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``['fast_lr=0.05', 'hidden_sizes=[64, 64]']`` -> dict; values are parsed as YAML."""
    return parse_set_items(items, ConfigError)
