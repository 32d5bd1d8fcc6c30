"""Per-task expert policies ``pi_Ti``: the seed paper's ``R_expert(T_i)`` and its data ``D_i``.

The seed paper (sections 2.2-2.5) needs, for each task ``T_i``, an *expert* policy trained on
that task alone: its return ``R_expert(T_i)`` enters the transfer loss
``t(A->B) = R_expert(B) - R_adapted(A->B)``, and its rollouts ``D_i`` are what vanilla AEDist
scores against the meta-policy's data. This module trains, caches and serves those experts.

Training
    Each expert is a fresh :class:`~aedist_ros.learn.policy.GaussianMLPPolicy` trained from
    scratch with TRPO on one fixed task, reusing the project's TRPO meta-update with no inner
    step (:class:`~aedist_ros.learn.maml.MAMLTRPO` with ``num_inner_steps=0`` is exactly
    single-task TRPO: conjugate gradient, KL-bounded step, backtracking line search) and the
    batched :class:`~aedist_ros.learn.sampler.BatchSampler` (linear feature baseline, GAE).
    TRPO rather than PPO because it is what the MAML references use for their oracles and it
    needs no new optimiser code here. Every expert's seed is derived from the config seed and
    the task name (:func:`expert_seed`), so an expert does not depend on the order in which
    experts are trained. With ``keep_best`` the parameters of the iteration with the best
    sampled return are kept (after one extra sampling of the final parameters).

Cache
    ``<cache_dir>/<family>/<config hash>/<task slug>.safetensors`` is the expert (the
    project's safetensors checkpoint format; ``state`` records the task, the config hash and
    the training curve), ``<task slug>.returns.json`` next to it caches measured returns and
    ``config.json`` holds the full :class:`ExpertConfig`. The *config hash*
    (:meth:`ExpertConfig.hash`) covers every setting that changes training (family,
    env_kwargs, iterations, batch, horizon, TRPO, policy, seed) and nothing else (grid,
    lookup, evaluation and resource settings can change without retraining). A cached expert
    that cannot be read raises :class:`ExpertCacheError`; ``retrain='corrupt'`` (CLI
    ``--retrain``) replaces it, ``retrain='all'`` (``--retrain-all``) retrains regardless.

Grid and nearest-grid approximation
    For continuous task families (``point_goal``, ``ant_velocity``, ``ant_goal``,
    ``tensegrity_incline``) experts are trained on a configured grid of tasks
    (:attr:`ExpertConfig.grid`). With ``lookup='nearest'`` a task off the grid is served by the
    expert of the nearest grid task: distance is Euclidean over the task parameters, each
    parameter divided by the span of its grid values (1 where the grid has one value), and
    ``heading`` differences wrapped to [-180, 180] degrees; ties go to the first grid task.
    This is an approximation: the stand-in expert is optimal for a neighbouring task, so
    ``R_expert`` is underestimated by up to what half a grid spacing costs (see
    :meth:`ExpertLibrary.expert_return_info`, which reports the grid task used and whether the
    match was exact). ``lookup='exact'`` trains an expert for every task asked for. For
    ``ant_direction`` the grid is the two tasks (+1 / -1), so lookup is always exact.
    Rollouts and returns of a stand-in expert are always measured on the *requested* task.

Command line (``train_experts``)::

    train_experts --family ant_direction --cache DIR [--tasks all|SPEC] [--preset P]
                  [--iterations N] [--set key=value ...] [--retrain | --retrain-all]
                  [--no-eval] [--no-progress]

``SPEC`` is ``all`` (the grid), ``heldout:N[:SEED]`` (the test tasks ``adapt_maml --tasks N
--seed SEED`` uses), a task name (``ant_velocity[velocity=1.5]``; several separated
by ``;``) or YAML: a parameter mapping (``"{velocity: 1.5}"``) or a list of them. Experts that
are already cached are skipped (resume); the experts those tasks resolve to are trained.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import re
import sys
import tempfile
import time
import zlib
from collections import OrderedDict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping, Optional, Sequence, Union

import numpy as np
import torch
import yaml

from aedist_ros.learn.checkpoint import (CONFIG_KINDS, CheckpointError, load_checkpoint,
                                         save_checkpoint)
from aedist_ros.learn.config import (ConfigError, ConfigTypeError, PolicyTRPOSpec,
                                     parse_overrides)
from aedist_ros.learn.gait_policy import make_policy, policy_from_spec
from aedist_ros.learn.maml import MAMLTRPO
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, EpisodeBatch
from aedist_ros.seeding import make_rng
from aedist_ros.sim import FAMILIES, Task
from aedist_ros.sim.families import RECORDS, held_out_tasks
from aedist_ros.sim.grammar import is_task_text, parse_task
from aedist_ros.sim.parallel import resolve_num_workers

#: ``state['kind']`` of an expert checkpoint
EXPERT_KIND = "expert"
#: layout version of the cache (directory names and JSON files)
CACHE_VERSION = 1
#: allowed values of :attr:`ExpertConfig.lookup`
LOOKUPS = ("nearest", "exact")
#: allowed values of the ``retrain`` argument of :class:`ExpertLibrary`
RETRAIN_MODES = ("none", "corrupt", "all")
#: task parameters compared as angles in degrees (wrapped) by the nearest-grid lookup
ANGLE_PARAMS = ("heading",)


class ExpertConfigError(ConfigError):
    """An invalid expert configuration value, key or preset."""


class ExpertConfigTypeError(ExpertConfigError, ConfigTypeError):
    """An expert configuration value of the wrong type."""


class ExpertCacheError(CheckpointError):
    """A cached expert that cannot be used (corrupted, truncated, foreign or mismatched)."""


class ExpertNotFoundError(FileNotFoundError):
    """No cached expert for a task and the library may not train one."""


# -- configuration ---------------------------------------------------------------------------
@dataclass
class ExpertConfig(PolicyTRPOSpec):
    """Settings of the per-task experts of one family: the policy/TRPO part MAML shares
    (:class:`~aedist_ros.learn.config.PolicyTRPOSpec`, all hashed but ``description``,
    ``max_envs`` and ``torch_threads``) plus the fields below."""

    error: ClassVar[type] = ExpertConfigError
    type_error: ClassVar[type] = ExpertConfigTypeError
    what: ClassVar[str] = "expert config"
    preset_dir: ClassVar[str] = "experts"
    preset_kind: ClassVar[str] = "expert"

    # -- training (all hashed) --------------------------------------------------------------
    iterations: int = 100
    """TRPO iterations per expert."""
    keep_best: bool = True
    """Keep the parameters of the iteration with the best sampled mean return."""

    # -- evaluation (not hashed) ------------------------------------------------------------
    eval_trajs: int = 20
    """Trajectories of the rollouts that measure R_expert."""
    eval_seed: int = 0
    """Seed of the R_expert rollouts."""

    # -- grid and lookup (not hashed) -------------------------------------------------------
    grid: dict = field(default_factory=dict)
    """Grid of tasks experts are trained on: parameter -> list of values (a value is a number
    or a list for tuple parameters such as 'goal'), or {product: [[...], [...]]} for a tuple
    parameter built from per-component axes; the grid is the Cartesian product over
    parameters. Empty: the family's default grid (:data:`DEFAULT_GRIDS`)."""
    lookup: str = "nearest"
    """'nearest': a task off the grid uses the nearest grid expert; 'exact': every task gets
    its own expert."""

    def check(self, where: str = "") -> None:
        """Check every field; raise :class:`ExpertConfigError` saying what is allowed."""
        super().check(where)
        if self.lookup not in LOOKUPS:
            raise ExpertConfigError(f"unknown lookup {self.lookup!r}; allowed: "
                                    f"{', '.join(LOOKUPS)}")
        for name in ("iterations", "eval_trajs"):
            if getattr(self, name) < 1:
                raise ExpertConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.eval_seed < 0:
            raise ExpertConfigError(f"eval_seed must be >= 0, got {self.eval_seed!r}")

    def hash(self) -> str:
        """12-hex-digit digest of the settings that change training (:data:`HASHED_FIELDS`)."""
        d = self.to_dict()
        optional = (("policy_class", "gaussian_mlp"), ("init_checkpoint", ""),
                    ("fill_steps", False), ("outer_direction", "natural"))
        keys = HASHED_FIELDS + tuple(k for k, v in optional if d[k] != v)
        blob = json.dumps({k: d[k] for k in keys}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


CONFIG_KINDS[EXPERT_KIND] = ExpertConfig   # an expert checkpoint loads back as ExpertConfig

#: fields of :class:`ExpertConfig` that enter the cache key (everything that changes training)
HASHED_FIELDS = ("family", "env_kwargs", "iterations", "trajs_per_task", "horizon", "gamma",
                 "gae_lambda", "baseline_reg", "normalize_advantages", "max_kl", "cg_iters",
                 "cg_damping", "ls_backtrack_ratio", "ls_max_steps", "hvp_method",
                 "hidden_sizes", "activation", "init_std", "seed", "keep_best")


def expert_field_names() -> list[str]:
    """All expert config keys, in declaration order."""
    return ExpertConfig.field_names()


def load_expert_config(preset: Union[str, os.PathLike, None] = None,
                       overrides: Optional[Mapping[str, Any]] = None,
                       family: Optional[str] = None) -> ExpertConfig:
    """Load an expert preset (a name in ``params/experts`` or a YAML path) and apply overrides.

    With ``preset=None`` the family's preset ``params/experts/<family>.yaml`` is used when it
    exists, otherwise the :class:`ExpertConfig` defaults for ``family``.
    """
    if preset is None and family is None:
        raise ExpertConfigError("load_expert_config needs a preset or a family")
    if family is not None and family not in FAMILIES:
        raise ExpertConfigError(f"unknown task family {family!r}; allowed: "
                                f"{', '.join(sorted(FAMILIES))}")
    data: dict[str, Any] = {}
    path: Optional[str] = None
    if preset is None:
        if family in ExpertConfig.available_presets():
            path = ExpertConfig.preset_path(family)
    else:
        path = ExpertConfig.preset_path(preset)
    if path is not None:
        data = ExpertConfig.read_yaml(path)
    if family is not None:
        if "family" in data and data["family"] != family:
            raise ExpertConfigError(f"expert preset {str(path)!r} is for family "
                                    f"{data['family']!r}, not {family!r}")
        data["family"] = family
    return ExpertConfig.from_dict(ExpertConfig.apply_overrides(data, overrides))


# -- grids and lookup ------------------------------------------------------------------------
#: default expert grid of each family (see :attr:`ExpertConfig.grid` for the syntax)
DEFAULT_GRIDS: dict[str, dict[str, Any]] = {name: dict(r.expert_grid)
                                            for name, r in RECORDS.items()}


def _grid_values(name: str, spec: Any) -> list:
    if isinstance(spec, Mapping):
        if set(spec) != {"product"} or not isinstance(spec["product"], (list, tuple)) \
                or not spec["product"]:
            raise ExpertConfigError(f"grid entry {name!r}: a mapping must be "
                                    f"{{product: [[axis values], ...]}}, got {spec!r}")
        axes = [_grid_values(f"{name}.product", ax) for ax in spec["product"]]
        return [tuple(float(x) for x in combo) for combo in itertools.product(*axes)]
    if not isinstance(spec, (list, tuple)) or not spec:
        raise ExpertConfigError(f"grid entry {name!r} must be a non-empty list of values, "
                                f"got {spec!r}")
    out = []
    for v in spec:
        if isinstance(v, (list, tuple)):
            if not v or not all(_is_num(x) for x in v):
                raise ExpertConfigError(f"grid entry {name!r}: {v!r} is not a list of numbers")
            out.append(tuple(float(x) for x in v))
        elif _is_num(v):
            out.append(float(v))
        else:
            raise ExpertConfigError(f"grid entry {name!r}: {v!r} is not a number or a list "
                                    "of numbers")
    return out


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
        and math.isfinite(float(v))


def grid_tasks(family: str, grid: Optional[Mapping[str, Any]] = None, env: Any = None
               ) -> list[Task]:
    """The tasks of an expert grid (default: :data:`DEFAULT_GRIDS`), validated by the env."""
    if family not in FAMILIES:
        raise ValueError(f"unknown task family {family!r}; allowed: "
                         f"{', '.join(sorted(FAMILIES))}")
    grid = dict(grid or DEFAULT_GRIDS[family])
    names = list(grid)
    values = [_grid_values(n, grid[n]) for n in names]
    tasks = [Task.make(family, **dict(zip(names, combo)))
             for combo in itertools.product(*values)]
    if env is not None:
        for t in tasks:
            try:
                env.set_task(t)
            except (ValueError, TypeError) as exc:
                raise ExpertConfigError(f"expert grid task {t.name} is not a valid "
                                        f"{family} task: {exc}") from None
    return list(OrderedDict((t.name, t) for t in tasks).values())


def task_distance(a: Task, b: Task, scales: Optional[Mapping[str, float]] = None) -> float:
    """Scaled Euclidean distance between two tasks of a family (see the module docstring)."""
    pa, pb = a.p, b.p
    if a.family != b.family or set(pa) != set(pb):
        raise ValueError(f"cannot compare task {a.name} with {b.name}: tasks must share the "
                         "family and the parameter names")
    total = 0.0
    for k in pa:
        va = np.atleast_1d(np.asarray(pa[k], dtype=np.float64))
        vb = np.atleast_1d(np.asarray(pb[k], dtype=np.float64))
        if va.shape != vb.shape:
            raise ValueError(f"parameter {k!r} has shapes {va.shape} and {vb.shape} in "
                             f"{a.name} and {b.name}")
        d = va - vb
        if k in ANGLE_PARAMS:
            d = (d + 180.0) % 360.0 - 180.0
        s = float((scales or {}).get(k, 1.0)) or 1.0
        total += float(np.sum((d / s) ** 2))
    return math.sqrt(total)


def grid_scales(grid: Sequence[Task]) -> dict[str, float]:
    """Per-parameter scale of a grid: the span of its values (1.0 where it is 0)."""
    out: dict[str, float] = {}
    for k in grid[0].p:
        vals = np.array([np.atleast_1d(np.asarray(t.p[k], dtype=np.float64)) for t in grid])
        span = float(np.max(vals.max(axis=0) - vals.min(axis=0)))
        out[k] = span if span > 0 else 1.0
    return out


def nearest_grid_task(task: Task, grid: Sequence[Task]) -> Task:
    """The grid task nearest to ``task`` (:func:`task_distance` with :func:`grid_scales`)."""
    if not grid:
        raise ValueError("the expert grid is empty")
    for g in grid:
        if g.name == task.name:
            return g
    if set(task.p) != set(grid[0].p):
        raise ValueError(f"task {task.name} has parameters {sorted(task.p)}, the expert grid "
                         f"has {sorted(grid[0].p)}; give the grid every task parameter")
    scales = grid_scales(grid)
    dists = [task_distance(task, g, scales) for g in grid]
    return grid[int(np.argmin(dists))]


def expert_seed(seed: int, task: Task) -> int:
    """Seed of one expert: derived from the config seed and the task name (order-free)."""
    ss = np.random.SeedSequence([int(seed), zlib.crc32(task.name.encode())])
    return int(ss.generate_state(1)[0])


def task_slug(task: Task) -> str:
    """File-name form of ``task.name`` (characters outside ``[A-Za-z0-9._,=+-]`` -> ``_``)."""
    return re.sub(r"[^A-Za-z0-9._,=+-]", "_", task.name)


# -- task specs ------------------------------------------------------------------------------
#: inverse of ``Task.name`` (the one task grammar's parser, :mod:`aedist_ros.sim.grammar`)
parse_task_name = parse_task


def parse_tasks_arg(family: str, spec: str, grid: Sequence[Task], env: Any = None
                    ) -> list[Task]:
    """Tasks named by a CLI spec: ``all``/``grid``; ``heldout:N[:SEED]`` (the adaptation
    protocol's ``N`` held-out test tasks for ``SEED``, see
    :func:`aedist_ros.sim.families.held_out_tasks`); tasks in the task grammar
    (``ant_velocity[velocity=1.5]`` or ``ant_velocity:velocity=1.5``, ``;``-separated); or YAML (a
    parameter mapping, a task dict, or a list of those). Validated by ``env`` when given."""
    s = str(spec).strip()
    if s in ("all", "grid"):
        return list(grid)
    m = re.match(r"^held_?out:(\d+)(?::(\d+))?$", s)
    if m:   # the adaptation protocol's held-out test tasks (the family record's)
        return held_out_tasks(family, int(m.group(1)), int(m.group(2) or 0), env)
    if is_task_text(s.split(";")[0]) and not s.lstrip().startswith(("{", "[")):
        tasks = [parse_task(part) for part in s.split(";") if part.strip()]
    else:
        try:
            data = yaml.safe_load(s)
        except yaml.YAMLError:
            raise ValueError(f"--tasks {spec!r} is neither 'all', a task name nor valid "
                             "YAML") from None
        items = data if isinstance(data, list) else [data]
        tasks = []
        for item in items:
            if not isinstance(item, Mapping):
                raise ValueError(f"--tasks {spec!r}: each task must be a mapping of "
                                 f"parameters, got {item!r}; allowed: all, task names, YAML")
            if "family" in item:
                tasks.append(Task.from_dict(item))
            else:
                tasks.append(Task.make(family, **{k: tuple(v) if isinstance(v, list) else v
                                                  for k, v in item.items()}))
    if not tasks:
        raise ValueError(f"--tasks {spec!r} names no task")
    for t in tasks:
        if t.family != family:
            raise ValueError(f"task {t.name} is of family {t.family!r}, not {family!r}")
        if env is not None:
            env.set_task(t)
    return tasks


# -- training --------------------------------------------------------------------------------
def _make_sampler(config: ExpertConfig, trajs: int, horizon: int,
                  seed: Optional[int] = None) -> BatchSampler:
    return BatchSampler(config.family, trajs, horizon, config.env_kwargs, gamma=config.gamma,
                        gae_lambda=config.gae_lambda, baseline_reg=config.baseline_reg,
                        normalize_advantages=config.normalize_advantages,
                        max_envs=config.max_envs, seed=seed,
                        num_workers=resolve_num_workers(config.num_workers),
                        fill_steps=config.fill_steps)


def train_expert(task: Task, config: ExpertConfig, sampler: Optional[BatchSampler] = None,
                 progress: bool = False, partial: Optional[Union[str, os.PathLike]] = None,
                 save_every: int = 10) -> tuple[GaussianMLPPolicy, dict]:
    """Train one expert on ``task`` from scratch with single-task TRPO.

    Returns ``(policy, info)``; ``info`` holds ``curve`` (mean sampled return per iteration),
    ``env_steps`` (cumulative), ``best_iteration``, ``best_return``, ``final_return``,
    ``train_seconds`` and ``seed``. ``sampler`` (its trajectories per task and horizon must
    match the config) is reused when given; its random stream is reseeded.

    ``partial``: a checkpoint path for the unfinished run, written every ``save_every``
    iterations (policy, best parameters, sampler RNG, curve, iteration; see
    :class:`_PartialRun`). When it exists and belongs to the same task and config hash,
    training resumes from it and continues exactly as an uninterrupted run would.
    """
    if task.family != config.family:
        raise ValueError(f"task {task.name} is not of the config's family {config.family!r}")
    seed = expert_seed(config.seed, task)
    if sampler is None:
        sampler = _make_sampler(config, config.trajs_per_task, config.horizon)
    sampler.rng = make_rng(seed)
    sampler.env.set_task(task)   # validates the task before any training
    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    t0 = time.perf_counter()
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            policy = make_policy(config.policy_class, sampler.obs_dim, sampler.act_dim,
                                 config.hidden_sizes, config.activation, config.init_std,
                                 config.env_kwargs)
            if config.init_checkpoint:
                load_checkpoint(config.init_checkpoint, policy)
        trpo = MAMLTRPO.from_config(policy, config, num_inner_steps=0)
        curve: list[float] = []
        steps: list[int] = []
        total = 0
        best, best_it, best_params = -math.inf, -1, None
        run = _PartialRun(partial, task, config) if partial is not None else None
        start = 0
        if run is not None and run.exists():
            start, curve, steps, best, best_it, best_params = run.load(policy, sampler)
            total = steps[-1] if steps else 0
        from tqdm import tqdm
        bar = tqdm(range(start, config.iterations), file=sys.stderr, disable=not progress,
                   desc=task.name, unit="it", dynamic_ncols=True, leave=False)
        for it in bar:
            if run is not None and it > start and it % save_every == 0:
                run.save(it, policy, sampler, curve, steps, best, best_it, best_params)
            eps = sampler.sample(policy, [task])
            ret = eps[0].mean_return()
            total += eps[0].num_steps
            curve.append(ret)
            steps.append(total)
            if config.keep_best and ret > best:
                best, best_it = ret, it
                best_params = [p.detach().clone() for p in policy.parameters()]
            trpo.step([], eps)
            bar.set_postfix(ret=f"{ret:.2f}")
        bar.close()
        final = sampler.sample(policy, [task])[0].mean_return()
        if config.keep_best and best_params is not None and best > final:
            with torch.no_grad():
                for p, v in zip(policy.parameters(), best_params):
                    p.copy_(v)
        else:
            best, best_it = final, config.iterations
    finally:
        torch.set_num_threads(old_threads)
    info = {"curve": curve, "env_steps": steps, "best_iteration": best_it,
            "best_return": float(best), "final_return": float(final),
            "train_seconds": round(time.perf_counter() - t0, 3), "seed": seed}
    if run is not None:
        run.remove()
    return policy, info


class _PartialRun:
    """The resumable state of an unfinished :func:`train_expert` run: ``<path>`` holds the
    policy, the sampler's RNG and (JSON) the iteration, curve and best return; ``<path>`` with
    ``.best`` before the suffix holds the best parameters so far; ``.json`` beside it the
    curve (for progress reports). Tens of KB."""

    KIND = "aedist_ros.expert_partial"

    def __init__(self, path: Union[str, os.PathLike], task: Task, config: ExpertConfig):
        self.path = Path(path)
        self.best_path = self.path.with_name(self.path.stem + ".best.safetensors")
        self.json_path = self.path.with_suffix(".json")
        self.task, self.config_hash = task, config.hash()

    def exists(self) -> bool:
        return self.path.is_file()

    def save(self, it, policy, sampler, curve, steps, best, best_it, best_params) -> None:
        state = {"kind": self.KIND, "task_name": self.task.name,
                 "config_hash": self.config_hash, "iteration": it, "curve": curve,
                 "env_steps": steps, "best_return": best, "best_iteration": best_it}
        if best_params is not None:
            holder = policy_from_spec(policy.spec()).to(best_params[0].dtype)
            with torch.no_grad():
                for p, v in zip(holder.parameters(), best_params):
                    p.copy_(v)
            save_checkpoint(self.best_path, holder, {}, {"kind": self.KIND})
        save_checkpoint(self.path, policy, {}, state, {"sampler": sampler.rng})
        _atomic_write(self.json_path, json.dumps(state))

    def load(self, policy, sampler):
        ckpt = load_checkpoint(self.path, policy)
        st = ckpt.state
        if st.get("kind") != self.KIND or st.get("task_name") != self.task.name \
                or st.get("config_hash") != self.config_hash:
            raise ExpertCacheError(f"partial expert run {str(self.path)!r} is for "
                                   f"{st.get('task_name')!r} (config "
                                   f"{st.get('config_hash')!r}), expected {self.task.name!r} "
                                   f"(config {self.config_hash}); remove it to start over")
        from aedist_ros.learn.checkpoint import restore_rng
        restore_rng(sampler.rng, ckpt.rng_states["sampler"])
        best_params = None
        if self.best_path.is_file():
            best_params = [p.detach().clone() for p in
                           load_checkpoint(self.best_path).make_policy().parameters()]
        return (int(st["iteration"]), list(st["curve"]), list(st["env_steps"]),
                float(st["best_return"]), int(st["best_iteration"]), best_params)

    def remove(self) -> None:
        for p in (self.path, self.best_path, self.json_path):
            if p.exists():
                p.unlink()


# -- the library -----------------------------------------------------------------------------
@dataclass
class ExpertReturn:
    """``R_expert`` of a task, measured by rollouts of the expert that serves it."""

    task: str
    """Name of the task the return was measured on (the requested task)."""
    expert_task: str
    """Name of the task the expert was trained on (a grid task under nearest lookup)."""
    exact: bool
    """True when the expert was trained on exactly this task."""
    mean: float
    """Mean undiscounted return over the rollouts (R_expert)."""
    std: float
    """Standard deviation of the episode returns."""
    n_trajs: int
    """Trajectories of the measurement."""
    horizon: int
    """Horizon of the measurement."""
    seed: int
    """Rollout seed of the measurement."""

    def to_dict(self) -> dict:
        """Plain dict."""
        return asdict(self)


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def file_sha256(path: Union[str, os.PathLike]) -> str:
    """Hex SHA-256 of a file's bytes (cached experts' identity)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ExpertLibrary:
    """Per-task experts of one family, trained on demand and cached on disk.

    Parameters
    ----------
    family:
        Task family (aedist_ros.sim.FAMILIES).
    cache_dir:
        Root of the cache (``<cache_dir>/<family>/<config hash>/...``).
    config:
        An :class:`ExpertConfig`, a mapping of its fields, a preset name/path, or None (the
        family's preset ``params/experts/<family>.yaml``).
    retrain:
        ``'none'`` (default): a corrupted cached expert raises :class:`ExpertCacheError`;
        ``'corrupt'``: such an expert is retrained; ``'all'``: every expert this library is
        asked for is retrained once (then served from the new cache file).
    train_missing:
        Train an expert that is not cached (default True); False raises
        :class:`ExpertNotFoundError` instead.
    progress:
        Show per-iteration progress bars on stderr while training.

    Attributes: ``config``, ``config_hash``, ``root`` (the cache directory of this config),
    ``stats`` (``trained`` / ``loaded`` counters: experts trained, experts read from disk).
    """

    def __init__(self, family: str, cache_dir: Union[str, os.PathLike],
                 config: Union[ExpertConfig, Mapping[str, Any], str, os.PathLike, None] = None,
                 *, retrain: str = "none", train_missing: bool = True,
                 progress: bool = False) -> None:
        if family not in FAMILIES:
            raise ValueError(f"unknown task family {family!r}; allowed: "
                             f"{', '.join(sorted(FAMILIES))}")
        if retrain not in RETRAIN_MODES:
            raise ValueError(f"retrain must be one of {', '.join(RETRAIN_MODES)}, got "
                             f"{retrain!r}")
        if config is None or isinstance(config, (str, os.PathLike)):
            config = load_expert_config(config, family=family)
        elif isinstance(config, Mapping):
            config = ExpertConfig.from_dict({"family": family, **dict(config)})
        elif isinstance(config, ExpertConfig):
            config = ExpertConfig.from_dict(config.to_dict())
        else:
            raise TypeError(f"config must be an ExpertConfig, a mapping, a preset name or None, "
                            f"got {type(config).__name__}")
        if config.family != family:
            raise ValueError(f"expert config is for family {config.family!r}, the library for "
                             f"{family!r}")
        self.family = family
        self.config = config
        self.config_hash = config.hash()
        self.cache_dir = Path(cache_dir)
        self.root = self.cache_dir / family / self.config_hash
        self.retrain = retrain
        self.train_missing = bool(train_missing)
        self.progress = bool(progress)
        self.stats = {"trained": 0, "loaded": 0}
        self._policies: dict[str, GaussianMLPPolicy] = {}
        self._retrained: set[str] = set()
        self._samplers: dict[tuple, BatchSampler] = {}
        # the training sampler's environment validates tasks (same constructor arguments)
        self._env = self._sampler(config.trajs_per_task, config.horizon).env
        self._grid = grid_tasks(family, config.grid or None, self._env)

    # -- construction helpers ----------------------------------------------------------------
    @classmethod
    def open(cls, cache_dir: Union[str, os.PathLike], family: str,
             config_hash: Optional[str] = None, **kwargs: Any) -> "ExpertLibrary":
        """The library whose ``config.json`` is in ``<cache_dir>/<family>/<hash>/``.

        ``config_hash`` may be omitted when exactly one config is cached for the family.
        """
        base = Path(cache_dir) / family
        if family not in FAMILIES:
            raise ValueError(f"unknown task family {family!r}; allowed: "
                             f"{', '.join(sorted(FAMILIES))}")
        found = sorted(p.parent.name for p in base.glob("*/config.json"))
        if config_hash is None:
            if not found:
                raise ExpertNotFoundError(f"no cached experts for {family!r} under "
                                          f"{str(cache_dir)!r}; run train_experts --family "
                                          f"{family} --cache {cache_dir} first")
            if len(found) > 1:
                raise ValueError(f"{str(base)!r} holds experts of several configs "
                                 f"({', '.join(found)}); choose one config hash")
            config_hash = found[0]
        path = base / config_hash / "config.json"
        if not path.is_file():
            raise ExpertNotFoundError(f"no expert config {config_hash!r} under {str(base)!r}; "
                                      f"cached: {', '.join(found) or '(none)'}")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ExpertCacheError(f"{str(path)!r} is not valid JSON ({exc}); retrain the "
                                   "experts or delete that directory") from None
        cfg = ExpertConfig.from_dict(data.get("config", data))
        lib = cls(family, cache_dir, cfg, **kwargs)
        if lib.config_hash != config_hash:
            raise ExpertCacheError(f"{str(path)!r} holds a config whose hash is "
                                   f"{lib.config_hash}, not its directory name {config_hash}")
        return lib

    def _sampler(self, trajs: int, horizon: int) -> BatchSampler:
        key = (int(trajs), int(horizon))
        if key not in self._samplers:
            self._samplers[key] = _make_sampler(self.config, trajs, horizon)
        return self._samplers[key]

    # -- tasks -------------------------------------------------------------------------------
    def grid(self) -> list[Task]:
        """The configured grid of expert tasks (copy)."""
        return list(self._grid)

    def check_task(self, task: Union[Task, Mapping[str, Any]]) -> Task:
        """``task`` as a validated :class:`Task` of this family (ValueError otherwise)."""
        if isinstance(task, Mapping):
            task = Task.from_dict(task)
        if not isinstance(task, Task):
            raise TypeError(f"task must be a Task or a task dict, got {type(task).__name__}")
        if task.family != self.family:
            raise ValueError(f"task {task.name} is of family {task.family!r}; this expert "
                             f"library serves {self.family!r}")
        self._env.set_task(task)
        return task

    def resolve(self, task: Union[Task, Mapping[str, Any]]) -> Task:
        """The task whose expert serves ``task`` (itself, or the nearest grid task)."""
        task = self.check_task(task)
        if self.config.lookup == "exact":
            return task
        return nearest_grid_task(task, self._grid)

    def checkpoint_path(self, task: Union[Task, Mapping[str, Any]]) -> Path:
        """Cache file of the expert serving ``task``."""
        return self.root / f"{task_slug(self.resolve(task))}.safetensors"

    def is_cached(self, task: Union[Task, Mapping[str, Any]]) -> bool:
        """Whether the expert serving ``task`` has a cache file (not checked for integrity)."""
        return self.checkpoint_path(task).is_file()

    # -- experts -----------------------------------------------------------------------------
    def get(self, task: Union[Task, Mapping[str, Any]]) -> GaussianMLPPolicy:
        """The expert policy serving ``task`` (loaded from the cache, or trained and cached)."""
        target = self.resolve(task)
        key = target.name
        if key in self._policies:
            return self._policies[key]
        path = self.root / f"{task_slug(target)}.safetensors"
        force = self.retrain == "all" and key not in self._retrained
        policy = None
        if path.is_file() and not force:
            try:
                policy = self._load(path, target)
            except ExpertCacheError:
                if self.retrain == "none":
                    raise
        if policy is None:
            if not path.is_file() and not self.train_missing and not force:
                raise ExpertNotFoundError(
                    f"no cached expert for {key} (config {self.config_hash}) under "
                    f"{str(self.cache_dir)!r}; run train_experts --family {self.family} "
                    f"--cache {self.cache_dir} first")
            policy = self._train(target, path)
        self._policies[key] = policy
        return policy

    def params(self, task: Union[Task, Mapping[str, Any]]) -> "OrderedDict[str, torch.Tensor]":
        """Detached parameters of the expert serving ``task``."""
        return OrderedDict((n, v.detach()) for n, v in self.get(task).params().items())

    def training_info(self, task: Union[Task, Mapping[str, Any]]) -> dict:
        """Training record (``state`` of the cached checkpoint) of the expert serving ``task``:
        task, config hash, ``curve`` (mean return per TRPO iteration), ``env_steps``, ..."""
        self.get(task)
        return dict(load_checkpoint(self.checkpoint_path(task)).state)

    def training_curve(self, task: Union[Task, Mapping[str, Any]]):
        """The expert's learning curve from scratch as a
        :class:`~aedist_ros.learn.transfer.LearningCurve` (x: env steps, y: sampled return)."""
        from aedist_ros.learn.transfer import LearningCurve
        st = self.training_info(task)
        return LearningCurve(x=st["env_steps"], y=st["curve"],
                             label=f"expert from scratch: {st['task_name']}")

    def _load(self, path: Path, target: Task) -> GaussianMLPPolicy:
        hint = ("; rerun train_experts with --retrain to replace it (or pass "
                "retrain='corrupt')")
        try:
            ckpt = load_checkpoint(path)
        except CheckpointError as exc:
            raise ExpertCacheError(f"cached expert for {target.name} is unusable: "
                                   f"{exc}{hint}") from None
        st = ckpt.state
        if st.get("kind") != EXPERT_KIND or st.get("task_name") != target.name \
                or st.get("config_hash") != self.config_hash:
            raise ExpertCacheError(
                f"cached expert {str(path)!r} does not belong here: it is for "
                f"{st.get('task_name')!r} (config {st.get('config_hash')!r}, kind "
                f"{st.get('kind')!r}), expected {target.name!r} (config {self.config_hash})"
                f"{hint}")
        try:
            policy = ckpt.make_policy()
        except CheckpointError as exc:
            raise ExpertCacheError(f"{exc}{hint}") from None
        dims = (int(np.prod(self._env.observation_space.shape)),
                int(np.prod(self._env.action_space.shape)))
        if (policy.obs_dim, policy.act_dim) != dims:
            raise ExpertCacheError(f"cached expert {str(path)!r} has obs/act dims "
                                   f"{policy.obs_dim}/{policy.act_dim}, the {self.family} env "
                                   f"{dims[0]}/{dims[1]}{hint}")
        self.stats["loaded"] += 1
        return policy

    def _train(self, target: Task, path: Path) -> GaussianMLPPolicy:
        cfg = self.config
        sampler = self._sampler(cfg.trajs_per_task, cfg.horizon)
        partial = path.with_name(path.name[:-len(".safetensors")] + ".partial.safetensors")
        policy, info = train_expert(target, cfg, sampler, progress=self.progress,
                                    partial=partial)
        state = {"kind": EXPERT_KIND, "task": target.to_dict(), "task_name": target.name,
                 "config_hash": self.config_hash, "iterations": cfg.iterations, **info}
        self.root.mkdir(parents=True, exist_ok=True)
        cfg_path = self.root / "config.json"
        if not cfg_path.is_file():
            _atomic_write(cfg_path, json.dumps({"cache_version": CACHE_VERSION,
                                                "config_hash": self.config_hash,
                                                "config": cfg.to_dict()}, indent=2))
        save_checkpoint(path, policy, cfg.to_dict(), state)
        rpath = path.with_name(path.name[:-len(".safetensors")] + ".returns.json")
        if rpath.exists():
            rpath.unlink()
        self._retrained.add(target.name)
        self.stats["trained"] += 1
        return policy

    # -- returns and rollouts ----------------------------------------------------------------
    def rollouts(self, task: Union[Task, Mapping[str, Any]], n_trajs: int, seed: int,
                 horizon: Optional[int] = None, deterministic: bool = False) -> EpisodeBatch:
        """``n_trajs`` trajectories of the expert serving ``task`` on ``task`` itself (the
        seed paper's ``D_i``); reproducible for a given ``seed``. ``horizon`` defaults to the
        config's."""
        if isinstance(n_trajs, bool) or not isinstance(n_trajs, (int, np.integer)) \
                or n_trajs < 1:
            raise ValueError(f"n_trajs must be a positive integer, got {n_trajs!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        task = self.check_task(task)
        policy = self.get(task)
        sampler = self._sampler(n_trajs, self.config.horizon if horizon is None else horizon)
        sampler.rng = make_rng(int(seed))
        return sampler.sample(policy, [task], deterministic=deterministic)[0]

    def expert_return_info(self, task: Union[Task, Mapping[str, Any]]) -> ExpertReturn:
        """``R_expert(task)`` with the grid task used, measured once with ``eval_trajs``
        rollouts (seed ``eval_seed``, config horizon) and cached next to the checkpoint."""
        task = self.check_task(task)
        target = self.resolve(task)
        self.get(task)
        path = self.checkpoint_path(task)
        rpath = path.with_name(path.name[:-len(".safetensors")] + ".returns.json")
        cfg = self.config
        sha = file_sha256(path)
        records: dict = {}
        if rpath.is_file():
            try:
                blob = json.loads(rpath.read_text())
                if blob.get("checkpoint_sha256") == sha:
                    records = dict(blob.get("returns") or {})
            except (json.JSONDecodeError, AttributeError):
                records = {}      # derived data: an unreadable file is measured again
        rec = records.get(task.name)
        want = {"n_trajs": cfg.eval_trajs, "horizon": cfg.horizon, "seed": cfg.eval_seed}
        keys = ExpertReturn.__dataclass_fields__
        if not (isinstance(rec, dict) and all(k in rec for k in keys)
                and all(rec.get(k) == v for k, v in want.items())):
            batch = self.rollouts(task, cfg.eval_trajs, cfg.eval_seed)
            rets = batch.episode_returns()
            rec = ExpertReturn(task=task.name, expert_task=target.name,
                               exact=target.name == task.name, mean=float(rets.mean()),
                               std=float(rets.std()), **want).to_dict()
            records[task.name] = rec
            _atomic_write(rpath, json.dumps({"checkpoint_sha256": sha,
                                             "expert_task": target.name,
                                             "returns": records}, indent=1))
        return ExpertReturn(**{k: rec[k] for k in keys})

    def expert_return(self, task: Union[Task, Mapping[str, Any]]) -> float:
        """``R_expert(task)`` (see :meth:`expert_return_info` for the grid task it used)."""
        return self.expert_return_info(task).mean

    def close(self) -> None:
        """Close the environments the library created."""
        for sampler in self._samplers.values():
            sampler.close()
        self._samplers.clear()


# -- command line ----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``train_experts``."""
    p = argparse.ArgumentParser(
        prog="train_experts",
        description="Train (or load from the cache) per-task expert policies with TRPO.")
    p.add_argument("--family", required=True, help=f"task family: {', '.join(sorted(FAMILIES))}")
    p.add_argument("--cache", required=True, help="expert cache directory")
    p.add_argument("--tasks", default="all",
                   help="'all' (the expert grid), 'heldout:N[:SEED]' (adapt_maml's test "
                        "tasks), task names separated by ';', or YAML parameters, e.g. "
                        "\"[{velocity: 0.5}, {velocity: 2.0}]\"")
    p.add_argument("--preset", help="expert preset name in params/experts or a YAML path "
                   "(default: params/experts/<family>.yaml)")
    p.add_argument("--iterations", type=int, help="TRPO iterations per expert")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override an expert config key (value parsed as YAML); repeatable")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--retrain", action="store_true",
                   help="replace cached experts that are corrupted or unreadable")
    g.add_argument("--retrain-all", action="store_true",
                   help="retrain every selected expert even when cached")
    p.add_argument("--no-eval", action="store_true", help="skip measuring R_expert")
    p.add_argument("--no-progress", action="store_true", help="no per-iteration progress bar")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``train_experts``; returns the exit status (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    from aedist_ros.outputs import output_dir_error
    if output_dir_error(args.cache, "--cache"):
        print(f"train_experts: error: {output_dir_error(args.cache, '--cache')}",
              file=sys.stderr)
        return 2
    try:
        if args.family not in FAMILIES:
            raise ValueError(f"unknown task family {args.family!r}; allowed: "
                             f"{', '.join(sorted(FAMILIES))}")
        overrides = parse_overrides(args.overrides)
        if args.iterations is not None:
            overrides["iterations"] = args.iterations
        config = load_expert_config(args.preset, overrides, family=args.family)
        retrain = "all" if args.retrain_all else ("corrupt" if args.retrain else "none")
        lib = ExpertLibrary(args.family, args.cache, config, retrain=retrain,
                            progress=not args.no_progress)
        tasks = parse_tasks_arg(args.family, args.tasks, lib.grid(), lib._env)
        targets = list(OrderedDict((lib.resolve(t).name, lib.resolve(t)) for t in tasks).values())
        print(f"train_experts: {len(tasks)} task(s) -> {len(targets)} expert(s), config "
              f"{lib.config_hash}, cache {str(lib.root)!r}", file=sys.stderr)
        for t in tasks:
            if lib.resolve(t).name != t.name:   # an off-grid task, served by the nearest
                print(f"train_experts: note: {t.name} is off the grid and served by the "
                      f"expert of {lib.resolve(t).name} (lookup: nearest); pass --set "
                      "lookup=exact to train it as itself", file=sys.stderr)
        rows = []
        for i, target in enumerate(targets, 1):
            before = lib.stats["trained"]
            t0 = time.perf_counter()
            lib.get(target)
            status = "trained" if lib.stats["trained"] > before else "cached"
            row = {"task": target.name, "status": status,
                   "seconds": round(time.perf_counter() - t0, 2)}
            if not args.no_eval:
                row["expert_return"] = lib.expert_return(target)
            rows.append(row)
            ret = f", R_expert {row['expert_return']:.3f}" if "expert_return" in row else ""
            print(f"[{i}/{len(targets)}] {target.name}: {status} ({row['seconds']} s){ret}",
                  file=sys.stderr, flush=True)
        mapping = {t.name: lib.resolve(t).name for t in tasks}
        lib.close()
    except (ValueError, TypeError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"train_experts: error: {msg}", file=sys.stderr)
        return 2
    print(json.dumps({"family": args.family, "cache": str(lib.root),
                      "config_hash": lib.config_hash, "experts": rows,
                      "trained": sum(r["status"] == "trained" for r in rows),
                      "cached": sum(r["status"] == "cached" for r in rows),
                      "task_to_expert": mapping}))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
