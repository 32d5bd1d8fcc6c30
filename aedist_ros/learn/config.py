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
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import yaml

#: algorithms the trainer runs
ALGOS = ("maml", "pretrain")
#: hidden activations of the policy
ACTIVATION_NAMES = ("relu", "tanh")
#: KL Hessian-vector product methods (both exact; see MAMLTRPO.kl_hvp)
HVP_METHOD_NAMES = ("fisher", "autograd")


class ConfigError(ValueError):
    """An invalid configuration value, key or preset."""


class ConfigTypeError(ConfigError, TypeError):
    """A configuration value of the wrong type."""


@dataclass
class MAMLConfig:
    """Every setting of a MAML-TRPO (or multi-task 'pretrain' TRPO) run."""

    # -- bookkeeping ------------------------------------------------------------------------
    preset: str = ""
    """Name of the preset this config came from (informational)."""
    description: str = ""
    """Free text describing the run (informational)."""
    algo: str = "maml"
    """'maml' (MAML-TRPO) or 'pretrain' (plain multi-task TRPO on the pre-adaptation loss of
    the same task distribution: the 'pretrained' baseline)."""

    # -- tasks and sampling -----------------------------------------------------------------
    family: str = "point_goal"
    """Task family (aedist_ros.sim.FAMILIES): point_goal, ant_direction, ant_velocity,
    ant_goal, tensegrity_incline."""
    env_kwargs: dict = field(default_factory=dict)
    """Extra keyword arguments for the environment constructor."""
    meta_batch_size: int = 20
    """Tasks per meta-iteration (M; 'meta_batch_size' in the reference)."""
    trajs_per_task: int = 20
    """Trajectories sampled per task and adaptation step (K; 'fast_batch_size')."""
    horizon: int = 100
    """Maximum steps per trajectory (also passed to the env when it takes 'horizon')."""
    max_envs: Optional[int] = None
    """At most this many environments are stepped together (None: all M * K at once)."""

    # -- meta-training ----------------------------------------------------------------------
    num_iterations: int = 100
    """Meta-iterations (outer steps) in total; resuming continues up to this number."""
    fast_lr: float = 0.1
    """Inner VPG step size alpha (on all parameters, log-std included)."""
    num_inner_steps: int = 1
    """Inner VPG steps per task, each on freshly sampled trajectories (>= 1 for 'maml')."""
    first_order: bool = False
    """First-order MAML (inner gradients treated as constants) instead of second order."""

    # -- returns and advantages -------------------------------------------------------------
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 1.0
    """GAE lambda (1.0: Monte-Carlo returns minus the baseline)."""
    baseline_reg: float = 1e-5
    """Ridge coefficient of the per-task linear feature baseline."""
    normalize_advantages: bool = True
    """Centre and scale advantages per task."""

    # -- TRPO outer step --------------------------------------------------------------------
    max_kl: float = 0.01
    """Trust-region bound on the mean KL between old and new post-adaptation policies."""
    cg_iters: int = 10
    """Conjugate-gradient iterations."""
    cg_damping: float = 1e-5
    """Damping added to the KL Hessian in conjugate gradient."""
    ls_backtrack_ratio: float = 0.8
    """Backtracking line search: step shrink factor per try."""
    ls_max_steps: int = 15
    """Backtracking line search: maximum tries."""
    hvp_method: str = "fisher"
    """KL Hessian-vector products: 'fisher' (exact J^T F J form, faster) or 'autograd'."""

    # -- policy -----------------------------------------------------------------------------
    hidden_sizes: tuple = (100, 100)
    """Hidden layer widths of the Gaussian MLP policy."""
    activation: str = "relu"
    """Hidden activation: 'relu' or 'tanh'."""
    init_std: float = 1.0
    """Initial action standard deviation (learned, state-independent log-std)."""

    # -- reproducibility and resources ------------------------------------------------------
    seed: int = 0
    """Master seed: policy init, task sampling, rollout noise and evaluation streams."""
    torch_threads: int = 1
    """torch.set_num_threads for training (the trainer sets it process-wide)."""
    num_workers: Optional[int] = None  # sampler workers, 1..cores (None: all); results don't vary
    """Sampler worker processes (this one included), 1..cores; None: every core."""

    # -- evaluation -------------------------------------------------------------------------
    eval_interval: int = 0
    """Evaluate every this many iterations (and at the end); 0 disables evaluation."""
    eval_num_tasks: int = 40
    """Fixed test tasks (drawn once from the seed) for evaluation."""
    eval_trajs_per_task: int = 20
    """Trajectories per test task and adaptation step during evaluation."""
    eval_inner_steps: int = 3
    """Evaluation reports returns after 0..eval_inner_steps VPG steps."""
    eval_step_sizes: tuple = (0.1, 0.05)
    """Step sizes of the evaluation VPG steps (the last one repeats)."""

    # -- checkpoints ------------------------------------------------------------------------
    checkpoint_interval: int = 10
    """Save checkpoints/iter_NNNNNN every this many iterations (0: only 'best' and 'last';
    'last' is written every iteration, 'best' whenever the training return improves)."""

    def __post_init__(self) -> None:
        self.validate()

    # -- validation -------------------------------------------------------------------------
    def validate(self) -> "MAMLConfig":
        """Check every field; raise :class:`ConfigError` saying what is wrong and allowed."""
        from aedist_ros.sim import FAMILIES  # local import: keep config importable cheaply

        for f in fields(self):
            setattr(self, f.name, _coerce(f.name, getattr(self, f.name)))
        _choice("algo", self.algo, ALGOS)
        _choice("family", self.family, tuple(sorted(FAMILIES)))
        _choice("activation", self.activation, ACTIVATION_NAMES)
        _choice("hvp_method", self.hvp_method, HVP_METHOD_NAMES)
        if any(not isinstance(k, str) for k in self.env_kwargs):
            raise ConfigTypeError(f"env_kwargs keys must be strings, got {list(self.env_kwargs)}")
        _at_least("meta_batch_size", self.meta_batch_size, 1,
                  "a meta-batch needs at least one task")
        for name in ("trajs_per_task", "horizon", "cg_iters", "ls_max_steps", "torch_threads",
                     "eval_num_tasks", "eval_trajs_per_task"):
            _at_least(name, getattr(self, name), 1)
        for name in ("num_iterations", "num_inner_steps", "seed", "eval_interval",
                     "eval_inner_steps", "checkpoint_interval"):
            _at_least(name, getattr(self, name), 0)
        if self.max_envs is not None:
            _at_least("max_envs", self.max_envs, 1)
        _num_workers(self.num_workers)
        if self.algo == "maml" and self.num_inner_steps < 1:
            raise ConfigError("num_inner_steps must be >= 1 for algo 'maml' (use algo "
                              "'pretrain' for training without adaptation)")
        _interval("fast_lr", self.fast_lr, 0.0, math.inf, "the inner step size must be >= 0")
        _interval("gamma", self.gamma, 0.0, 1.0)
        _interval("gae_lambda", self.gae_lambda, 0.0, 1.0)
        _interval("cg_damping", self.cg_damping, 0.0, math.inf)
        for name in ("baseline_reg", "max_kl", "init_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive finite number, got {v!r}")
        if not 0.0 < self.ls_backtrack_ratio < 1.0:
            raise ConfigError(f"ls_backtrack_ratio must be in (0, 1), got "
                              f"{self.ls_backtrack_ratio!r}")
        if any(h < 1 for h in self.hidden_sizes):
            raise ConfigError(f"hidden_sizes must be positive integers, got "
                              f"{list(self.hidden_sizes)}")
        if not self.eval_step_sizes:
            raise ConfigError("eval_step_sizes needs at least one step size")
        for v in self.eval_step_sizes:
            _interval("eval_step_sizes entry", v, 0.0, math.inf)
        return self

    # -- conversion -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-friendly dict (tuples become lists)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "MAMLConfig":
        """Build from a dict; unknown keys raise :class:`ConfigError` listing allowed keys."""
        if not isinstance(d, Mapping):
            raise ConfigTypeError(f"a MAML config must be a mapping of settings, got "
                                  f"{type(d).__name__}")
        unknown = sorted(set(d) - set(field_names()))
        if unknown:
            raise ConfigError(f"unknown config key(s) {unknown}; allowed: "
                              f"{', '.join(field_names())}")
        return cls(**dict(d))

    def replace(self, **changes: Any) -> "MAMLConfig":
        """A validated copy with ``changes`` applied (same key checks as :meth:`from_dict`)."""
        return MAMLConfig.from_dict(apply_overrides(self.to_dict(), changes))


# -- field typing -----------------------------------------------------------------------------
_INT = {"meta_batch_size", "trajs_per_task", "horizon", "num_iterations", "num_inner_steps",
        "cg_iters", "ls_max_steps", "seed", "torch_threads", "eval_interval", "eval_num_tasks",
        "eval_trajs_per_task", "eval_inner_steps", "checkpoint_interval"}
_OPT_INT = {"max_envs", "num_workers"}
_FLOAT = {"fast_lr", "gamma", "gae_lambda", "baseline_reg", "max_kl", "cg_damping",
          "ls_backtrack_ratio", "init_std"}
_BOOL = {"first_order", "normalize_advantages"}
_STR = {"preset", "description", "algo", "family", "activation", "hvp_method"}
_DICT = {"env_kwargs"}
_INT_TUPLE = {"hidden_sizes"}
_FLOAT_TUPLE = {"eval_step_sizes"}


def field_names() -> list[str]:
    """All config keys, in declaration order."""
    return [f.name for f in fields(MAMLConfig)]


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _coerce(name: str, v: Any) -> Any:
    if name in _INT:
        if not _is_int(v):
            raise ConfigTypeError(f"{name} must be an integer, got {v!r} "
                                  f"({type(v).__name__})")
        return v
    if name in _OPT_INT:
        if v is not None and not _is_int(v):
            raise ConfigTypeError(f"{name} must be an integer or null, got {v!r}")
        return v
    if name in _FLOAT:
        if not _is_num(v):
            raise ConfigTypeError(f"{name} must be a number, got {v!r} ({type(v).__name__})")
        if not math.isfinite(float(v)):
            raise ConfigError(f"{name} must be finite, got {v!r}")
        return float(v)
    if name in _BOOL:
        if not isinstance(v, bool):
            raise ConfigTypeError(f"{name} must be true or false, got {v!r}")
        return v
    if name in _STR:
        if not isinstance(v, str):
            raise ConfigTypeError(f"{name} must be a string, got {v!r} ({type(v).__name__})")
        return v
    if name in _DICT:
        if v is None:
            return {}
        if not isinstance(v, Mapping):
            raise ConfigTypeError(f"{name} must be a mapping, got {v!r}")
        return dict(v)
    if name in _INT_TUPLE:
        if not isinstance(v, (list, tuple)) or not all(_is_int(x) for x in v):
            raise ConfigTypeError(f"{name} must be a list of integers, got {v!r}")
        return tuple(v)
    if name in _FLOAT_TUPLE:
        if not isinstance(v, (list, tuple)) or not all(_is_num(x) for x in v):
            raise ConfigTypeError(f"{name} must be a list of numbers, got {v!r}")
        return tuple(float(x) for x in v)
    raise ConfigError(f"internal: no type rule for config field {name!r}")  # pragma: no cover


def _choice(name: str, v: str, allowed: Sequence[str]) -> None:
    if v not in allowed:
        raise ConfigError(f"unknown {name} {v!r}; allowed: {', '.join(allowed)}")


def _at_least(name: str, v: int, low: int, why: str = "") -> None:
    if v < low:
        extra = f" ({why})" if why else ""
        raise ConfigError(f"{name} must be >= {low}, got {v!r}{extra}")


def _num_workers(v: Optional[int]) -> None:
    from aedist_ros.sim.parallel import check_num_workers  # local: config imports cheaply
    if v is not None:
        try:
            check_num_workers(v)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


def _interval(name: str, v: float, low: float, high: float, why: str = "") -> None:
    if not (math.isfinite(v) and low <= v <= high):
        extra = f" ({why})" if why else ""
        hi = "inf" if math.isinf(high) else f"{high:g}"
        raise ConfigError(f"{name} must be in [{low:g}, {hi}], got {v!r}{extra}")


# -- presets and overrides --------------------------------------------------------------------
def preset_dirs() -> list[Path]:
    """Directories searched for presets: the source tree's ``params/maml``, then the installed
    package share directory (ROS 2 ament index), when present."""
    dirs = [Path(__file__).resolve().parents[2] / "params" / "maml"]
    try:  # installed ROS 2 package: <prefix>/share/aedist_ros/params/maml
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory("aedist_ros")) / "params" / "maml")
    except Exception:  # noqa: BLE001 - not installed / no ament index: source tree only
        pass
    return [d for d in dirs if d.is_dir()]


def available_presets() -> list[str]:
    """Names of the presets found in :func:`preset_dirs`."""
    names = set()
    for d in preset_dirs():
        names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def preset_path(name_or_path: Union[str, os.PathLike]) -> Path:
    """Resolve a preset name (``'smoke'``) or a YAML path to an existing file."""
    s = str(name_or_path)
    p = Path(s)
    if p.suffix in (".yaml", ".yml") or os.sep in s or "/" in s:
        if not p.is_file():
            raise FileNotFoundError(f"preset file {s!r} does not exist")
        return p
    for d in preset_dirs():
        cand = d / f"{s}.yaml"
        if cand.is_file():
            return cand
    raise ConfigError(f"unknown preset {s!r}; available: {', '.join(available_presets())} "
                      "(or give a path to a YAML file)")


def apply_overrides(base: Mapping[str, Any], overrides: Optional[Mapping[str, Any]]
                    ) -> dict[str, Any]:
    """``base`` updated with ``overrides``; a dotted key ``env_kwargs.x`` sets one entry of
    the ``env_kwargs`` mapping. Unknown keys raise :class:`ConfigError`."""
    out = dict(base)
    allowed = field_names()
    for key, value in (overrides or {}).items():
        if not isinstance(key, str):
            raise ConfigTypeError(f"override keys must be strings, got {key!r}")
        head, _, tail = key.partition(".")
        if head not in allowed:
            raise ConfigError(f"unknown config key {head!r}; allowed: {', '.join(allowed)}")
        if tail:
            if head not in _DICT:
                raise ConfigError(f"dotted override {key!r}: only {sorted(_DICT)} take "
                                  "sub-keys")
            sub = dict(out.get(head) or {})
            sub[tail] = value
            out[head] = sub
        else:
            out[head] = value
    return out


def load_preset(name_or_path: Union[str, os.PathLike],
                overrides: Optional[Mapping[str, Any]] = None) -> MAMLConfig:
    """Load a preset (name in ``params/maml`` or a YAML path), apply ``overrides``, validate."""
    path = preset_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"preset {str(path)!r} is not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"preset {str(path)!r} must be a mapping of config keys, got "
                          f"{type(data).__name__}")
    unknown = sorted(set(data) - set(field_names()))
    if unknown:
        raise ConfigError(f"preset {str(path)!r} has unknown key(s) {unknown}; allowed: "
                          f"{', '.join(field_names())}")
    data = dict(data)
    data.setdefault("preset", path.stem)
    return MAMLConfig.from_dict(apply_overrides(data, overrides))


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``['fast_lr=0.05', 'hidden_sizes=[64, 64]']`` -> dict; values are parsed as YAML."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"override {item!r} must look like key=value")
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise ConfigError(f"override {item!r}: value is not valid YAML") from None
    return out
