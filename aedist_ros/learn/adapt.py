"""Few-shot adaptation protocol: 0..K VPG steps on held-out test tasks (the MAML evaluation).

Protocol (Finn et al. 2017 / cbfinn/maml_rl; ``shared/reference/maml-rl.md``)
    From a starting policy, on each held-out test task: sample ``trajs_per_task``
    trajectories, record their mean return (step 0), take one vanilla policy-gradient step on
    those trajectories (REINFORCE with the per-task linear baseline, on the parameters the main
    checkpoint's ``inner_params`` names: all by default, the same for every row), sample
    fresh trajectories with the adapted policy (step 1), and so on up to ``num_steps`` steps.
    Step ``k`` uses ``step_sizes[k]`` (the last entry repeats; default 0.1 first, 0.05 after).
    Gradient steps are first order (nothing differentiates through them here). This is exactly
    :func:`aedist_ros.learn.maml.evaluate_adaptation`, run with per-trajectory statistics and
    env-step counts kept; the inner step itself is :func:`~aedist_ros.learn.maml.adapt_stacked`.

Starting points (rows of the table)
    * ``maml``: the meta-policy checkpoint (``train_maml``); a checkpoint trained with
      ``--algo pretrain`` given as the main checkpoint becomes the ``pretrained`` row instead;
    * ``pretrained``: a multi-task TRPO policy (``train_maml --algo pretrain``);
    * ``random``: a fresh policy of the main checkpoint's architecture, seeded from ``seed``;
    * ``oracle``: per-task experts (:class:`~aedist_ros.learn.experts.ExpertLibrary`),
      evaluated at 0 steps only by default (``oracle_steps``), as in the reference table.
    All rows share the tasks, the sampler settings (taken from the main checkpoint's config:
    horizon, env kwargs, discount, baseline, advantage normalisation) and the rollout noise:
    every row starts from the same rollout seed (common random numbers).

Held-out test tasks
    Drawn with a dedicated generator ``numpy.random.SeedSequence([TEST_TASK_STREAM, seed])``
    (:func:`held_out_tasks`). Training draws its tasks from ``SeedSequence(config.seed)``
    children (``aedist_ros.seeding.spawn_seeds``), a different entropy pool, so the test tasks
    are a separate stream from every training and in-training evaluation stream (for continuous
    families a repeat of a training task has probability zero). ``ant_direction`` has only two
    tasks: its test set alternates +1 / -1 (``num_tasks`` must be even, so both directions
    count equally).

Outputs (:meth:`ProtocolResult.save`): ``adapt.json`` (settings, tasks, per-task and mean
returns, stds, env steps, transfer loss when an oracle is present), ``adapt.md`` (the reference
table: rows = method, columns = 0..K steps, mean +- std over tasks, then per-task rows) and
``curves.json`` (per task and method, :class:`~aedist_ros.learn.transfer.LearningCurve` dicts
with x = adaptation steps or x = cumulative env steps, y = mean return).

Command line (``adapt_maml``)::

    adapt_maml --checkpoint runs/x/checkpoints/best.safetensors [--pretrained P] [--random]
               [--experts DIR [--train-experts] [--expert-preset P]] [--tasks 40]
               [--steps 3] [--trajs 20] [--seed 0]
               [--step-sizes 0.1 0.05] [--family F] [--horizon H] [--out results/adapt_x]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.gait_policy import policy_from_spec
from aedist_ros.learn.maml import (adapt_stacked, check_inner_params, inner_param_names,
                                   step_size_at)
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.seeding import make_rng
from aedist_ros.sim import FAMILIES, Task
from aedist_ros.sim.parallel import resolve_num_workers
# the held-out test tasks are the family record's (re-exported here: the protocol's tasks)
from aedist_ros.sim.families import TEST_TASK_STREAM, held_out_tasks  # noqa: F401

#: entropy word of the protocol's rollout stream (ASCII "ROLL")
ROLLOUT_STREAM = 0x524F4C4C
#: entropy word of the random-initialisation seed (ASCII "RAND")
RANDOM_INIT_STREAM = 0x52414E44
#: row order and display names of the methods
METHOD_LABELS = OrderedDict([("maml", "MAML"), ("pretrained", "pretrained (multi-task)"),
                             ("random", "random init"), ("oracle", "oracle")])
#: x axes of the learning curves
CURVE_AXES = ("steps", "env_steps")
#: ``format`` entry of adapt.json
RESULT_FORMAT = "aedist_ros.learn.adapt"


class FamilyMismatchError(ValueError):
    """A checkpoint (or expert library) of another task family than the one requested."""


def _stream_seed(word: int, seed: int) -> int:
    return int(np.random.SeedSequence([word, int(seed)]).generate_state(1)[0])


def _check_int(name: str, v: Any, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    return int(v)


# -- results ---------------------------------------------------------------------------------
@dataclass
class MethodResult:
    """Returns of one starting point over the test tasks and adaptation steps.

    Arrays are ``(S, N)``: ``S = steps evaluated + 1`` rows (step 0 = before adaptation),
    ``N`` tasks in the protocol's task order.
    """

    name: str
    """Row key: 'maml', 'pretrained', 'random' or 'oracle'."""
    source: str
    """Where the policy came from (checkpoint path, 'random init (seed ...)', expert cache)."""
    returns: np.ndarray
    """Mean undiscounted return per step and task."""
    return_std: np.ndarray
    """Standard deviation of the episode returns within each (step, task)."""
    env_steps: np.ndarray
    """Cumulative environment steps the adaptation had used before the rollouts of step k
    (0 at step 0; step k adds the valid steps of the rollouts of step k - 1)."""
    expert_tasks: Optional[list] = None
    """Oracle only: name of the (grid) task each test task's expert was trained on."""
    info: dict = field(default_factory=dict)
    """Free-form provenance (checkpoint state, algo, ...)."""

    @property
    def num_steps(self) -> int:
        """Adaptation steps evaluated (``S - 1``)."""
        return int(self.returns.shape[0]) - 1

    def mean(self) -> np.ndarray:
        """Mean over tasks per step, ``(S,)``."""
        return self.returns.mean(axis=1)

    def std(self) -> np.ndarray:
        """Standard deviation over tasks per step, ``(S,)``."""
        return self.returns.std(axis=1)

    def to_dict(self) -> dict:
        """JSON-friendly dict."""
        return {"name": self.name, "label": METHOD_LABELS.get(self.name, self.name),
                "source": self.source, "mean": self.mean().tolist(),
                "std": self.std().tolist(), "returns": self.returns.tolist(),
                "return_std": self.return_std.tolist(), "env_steps": self.env_steps.tolist(),
                "expert_tasks": self.expert_tasks, "info": self.info}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "MethodResult":
        """Inverse of :meth:`to_dict`."""
        return cls(name=d["name"], source=d["source"],
                   returns=np.asarray(d["returns"], dtype=np.float64),
                   return_std=np.asarray(d["return_std"], dtype=np.float64),
                   env_steps=np.asarray(d["env_steps"], dtype=np.float64),
                   expert_tasks=d.get("expert_tasks"), info=dict(d.get("info") or {}))


@dataclass
class ProtocolResult:
    """Everything one protocol run measured (see the module docstring)."""

    family: str
    tasks: list
    """The held-out test tasks (:class:`~aedist_ros.sim.base.Task`)."""
    num_steps: int
    trajs_per_task: int
    horizon: int
    step_sizes: tuple
    seed: int
    methods: "OrderedDict[str, MethodResult]"
    settings: dict = field(default_factory=dict)
    """Provenance: checkpoints, seeds of the streams, sampler settings, timings."""
    notes: list = field(default_factory=list)
    """Warnings worth reading next to the numbers (e.g. horizon mismatches)."""

    @property
    def task_names(self) -> list[str]:
        """``Task.name`` of every test task."""
        return [t.name for t in self.tasks]

    def __getitem__(self, method: str) -> MethodResult:
        if method not in self.methods:
            raise KeyError(f"no method {method!r} in this result; present: "
                           f"{', '.join(self.methods)}")
        return self.methods[method]

    def table(self) -> list[dict]:
        """Rows of the reference table: ``{method, label, mean: [S], std: [S]}``."""
        return [{"method": m.name, "label": METHOD_LABELS.get(m.name, m.name),
                 "mean": m.mean().tolist(), "std": m.std().tolist()}
                for m in self.methods.values()]

    def transfer_loss(self, method: str) -> np.ndarray:
        """Seed paper's ``t = R_expert(T_i) - R_method(T_i, k)`` per step and task, ``(S, N)``
        (needs the oracle row; its step-0 return is ``R_expert``)."""
        if "oracle" not in self.methods:
            raise ValueError("transfer loss needs the oracle row (run with experts)")
        return self.methods["oracle"].returns[0][None, :] - self[method].returns

    def curve(self, method: str, task: Union[int, str, Task], x: str = "steps"):
        """Learning curve of ``method`` on one task as a
        :class:`~aedist_ros.learn.transfer.LearningCurve` (``x``: 'steps' or 'env_steps')."""
        from aedist_ros.learn.transfer import LearningCurve
        if x not in CURVE_AXES:
            raise ValueError(f"unknown curve axis {x!r}; allowed: {', '.join(CURVE_AXES)}")
        m = self[method]
        if m.num_steps < 1:
            raise ValueError(f"method {method!r} was evaluated at 0 steps only; a learning "
                             "curve needs at least 2 points (num_steps >= 1)")
        if isinstance(task, Task):
            task = task.name
        if isinstance(task, str):
            if task not in self.task_names:
                raise KeyError(f"task {task!r} is not a test task of this result")
            i = self.task_names.index(task)
        else:
            i = _check_int("task index", task, 0)
            if i >= len(self.tasks):
                raise IndexError(f"task index {i} out of range for {len(self.tasks)} tasks")
        xs = np.arange(m.num_steps + 1, dtype=np.float64) if x == "steps" else m.env_steps[:, i]
        return LearningCurve(x=xs, y=m.returns[:, i], std=m.return_std[:, i],
                             label=f"{method}: {self.tasks[i].name}")

    def curves(self, method: str, x: str = "steps") -> "OrderedDict[str, Any]":
        """Per-task learning curves of ``method``: ``{task name: LearningCurve}``."""
        return OrderedDict((t.name, self.curve(method, i, x)) for i, t in enumerate(self.tasks))

    # -- serialisation -----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-friendly dict (``adapt.json``)."""
        d = {"format": RESULT_FORMAT, "version": 1, "family": self.family,
             "num_tasks": len(self.tasks), "num_steps": self.num_steps,
             "trajs_per_task": self.trajs_per_task, "horizon": self.horizon,
             "step_sizes": list(self.step_sizes), "seed": self.seed,
             "tasks": [t.to_dict() for t in self.tasks], "task_names": self.task_names,
             "table": self.table(),
             "methods": {k: m.to_dict() for k, m in self.methods.items()},
             "settings": self.settings, "notes": list(self.notes)}
        if "oracle" in self.methods:
            d["transfer_loss"] = {}
            for k in self.methods:
                if k == "oracle":
                    continue
                t = self.transfer_loss(k)
                d["transfer_loss"][k] = {"mean": t.mean(axis=1).tolist(),
                                         "std": t.std(axis=1).tolist(), "per_task": t.tolist()}
        return _clean(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ProtocolResult":
        """Inverse of :meth:`to_dict` (ValueError for a foreign dict)."""
        if not isinstance(d, Mapping) or d.get("format") != RESULT_FORMAT:
            raise ValueError(f"not an adaptation-protocol result (format must be "
                             f"{RESULT_FORMAT!r})")
        methods = OrderedDict((k, MethodResult.from_dict(v)) for k, v in d["methods"].items())
        return cls(family=d["family"], tasks=[Task.from_dict(t) for t in d["tasks"]],
                   num_steps=int(d["num_steps"]), trajs_per_task=int(d["trajs_per_task"]),
                   horizon=int(d["horizon"]), step_sizes=tuple(d["step_sizes"]),
                   seed=int(d["seed"]), methods=methods, settings=dict(d.get("settings") or {}),
                   notes=list(d.get("notes") or []))

    @classmethod
    def load(cls, path: Union[str, os.PathLike]) -> "ProtocolResult":
        """Read ``adapt.json`` (or a directory holding it)."""
        p = Path(path)
        if p.is_dir():
            p = p / "adapt.json"
        if not p.is_file():
            raise FileNotFoundError(f"protocol result {str(p)!r} does not exist")
        try:
            return cls.from_dict(json.loads(p.read_text()))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{str(p)!r} is not valid JSON: {exc}") from None

    def curves_dict(self) -> dict:
        """``curves.json`` content: ``{method: {axis: {task name: curve dict}}}`` for every
        method evaluated at >= 1 step, plus ``mean`` curves over tasks."""
        out: dict = {"format": RESULT_FORMAT + ".curves", "family": self.family,
                     "axes": list(CURVE_AXES), "curves": {}, "mean": {}}
        for k, m in self.methods.items():
            if m.num_steps < 1:
                continue
            out["curves"][k] = {ax: {n: c.to_dict() for n, c in self.curves(k, ax).items()}
                                for ax in CURVE_AXES}
            out["mean"][k] = {"x_steps": list(range(m.num_steps + 1)),
                              "x_env_steps": m.env_steps.mean(axis=1).tolist(),
                              "y": m.mean().tolist(), "std": m.std().tolist()}
        return _clean(out)

    def to_markdown(self) -> str:
        """The reference-shaped table, per-task rows and (with an oracle) the transfer loss."""
        s = self.num_steps
        cols = [f"{k} step{'s' if k != 1 else ''}" for k in range(s + 1)]
        head = "| task, method | " + " | ".join(cols) + " |\n|---|" + "---|" * (s + 1) + "\n"
        lines = [f"# Few-shot adaptation on {self.family}", "",
                 f"{len(self.tasks)} held-out test tasks, {self.trajs_per_task} trajectories "
                 f"per task and step, horizon {self.horizon}, step sizes "
                 f"{', '.join(f'{a:g}' for a in self.step_sizes)} (last repeats), seed "
                 f"{self.seed}. Cells: mean return over tasks +- std over tasks.", ""]
        rows = []
        for m in self.methods.values():
            cells = [f"{a:.2f} ± {b:.2f}" for a, b in zip(m.mean(), m.std())]
            cells += [""] * (s + 1 - len(cells))
            rows.append(f"| {self.family}, {METHOD_LABELS.get(m.name, m.name)} | "
                        + " | ".join(cells) + " |")
        lines.append(head + "\n".join(rows))
        if "oracle" in self.methods:
            lines += ["", "## Transfer loss t = R_expert - R_adapted (mean over tasks)", "",
                      head[:-1]]
            for k in self.methods:
                if k == "oracle":
                    continue
                t = self.transfer_loss(k)
                lines.append(f"| {self.family}, {METHOD_LABELS.get(k, k)} | "
                             + " | ".join(f"{a:.2f} ± {b:.2f}"
                                          for a, b in zip(t.mean(1), t.std(1))) + " |")
        lines += ["", "## Per task (mean return over trajectories +- std)", "", head[:-1]]
        for i, t in enumerate(self.tasks):
            for m in self.methods.values():
                cells = [f"{m.returns[k, i]:.2f} ± {m.return_std[k, i]:.2f}"
                         for k in range(m.num_steps + 1)]
                cells += [""] * (s + 1 - len(cells))
                lines.append(f"| {t.name}, {METHOD_LABELS.get(m.name, m.name)} | "
                             + " | ".join(cells) + " |")
        if self.notes:
            lines += ["", "## Notes", ""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def save(self, out_dir: Union[str, os.PathLike]) -> dict[str, Path]:
        """Write ``adapt.json``, ``adapt.md`` and ``curves.json`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"json": out / "adapt.json", "markdown": out / "adapt.md",
                 "curves": out / "curves.json"}
        paths["json"].write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
        paths["markdown"].write_text(self.to_markdown())
        paths["curves"].write_text(json.dumps(self.curves_dict(), indent=1, allow_nan=False))
        return paths


def _clean(v: Any) -> Any:
    """Non-finite floats -> None, recursively (strict JSON)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


# -- the protocol ----------------------------------------------------------------------------
def adaptation_returns(policy: GaussianMLPPolicy, sampler: BatchSampler, tasks: Sequence[Task],
                       num_steps: int, step_sizes: Sequence[float] = (0.1, 0.05),
                       params: Any = None, inner_params: str = "all"
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the protocol for one starting point; returns ``(returns, return_std, env_steps)``,
    each ``(num_steps + 1, len(tasks))`` (see :class:`MethodResult`).

    ``params``: None (the policy's own parameters for every task), one parameter dict, or a
    list of one dict per task (e.g. per-task experts). ``inner_params``: which parameters the
    steps adapt (:data:`~aedist_ros.learn.maml.INNER_PARAMS`). Same sampling and step sequence
    as :func:`~aedist_ros.learn.maml.evaluate_adaptation`.
    """
    tasks = list(tasks)
    k_max = _check_int("num_steps", num_steps, 0)
    if len(step_sizes) == 0:
        raise ValueError("step_sizes needs at least one step size")
    n = len(tasks)
    if params is None or isinstance(params, Mapping):
        p = policy.expand_params(n, params)
    else:
        p = policy.stack_params(list(params))
    p = OrderedDict((k, v.detach()) for k, v in p.items())
    rets = np.zeros((k_max + 1, n))
    stds = np.zeros((k_max + 1, n))
    steps = np.zeros((k_max + 1, n))
    used = np.zeros(n)
    for k in range(k_max + 1):
        eps = sampler.sample(policy, tasks, params=p)
        steps[k] = used
        for i, e in enumerate(eps):
            r = e.episode_returns()
            rets[k, i], stds[k, i] = float(r.mean()), float(r.std())
            used[i] += e.num_steps
        if k < k_max:
            with torch.enable_grad():
                p = adapt_stacked(policy, p, eps, step_size_at(step_sizes, k),
                                  first_order=True, inner_params=inner_params)
            p = OrderedDict((name, v.detach()) for name, v in p.items())
    return rets, stds, steps


def _load_run_checkpoint(path: Union[str, os.PathLike], role: str):
    """(policy, MAMLConfig, checkpoint) of a ``train_maml`` checkpoint; CheckpointError else."""
    ckpt = load_checkpoint(path)
    try:
        cfg = ckpt.typed_config()
    except CheckpointError as exc:
        raise CheckpointError(f"{role} {exc}; only train_maml checkpoints can be "
                              "evaluated") from None
    if not isinstance(cfg, MAMLConfig):
        raise CheckpointError(f"{role} checkpoint {str(path)!r} is not a train_maml checkpoint")
    return ckpt.make_policy(), cfg, ckpt


def _learned_mean(inner_lr) -> Optional[float]:
    """Mean entry of a learned step size (None: none)."""
    if not inner_lr:
        return None
    return float(torch.cat([a.reshape(-1) for a in inner_lr.values()]).mean())


#: The reference's test protocol (cbfinn/maml_rl maml_examples/test_maml_ant.py and
#: test_maml_ant_direc.py): trajectories per step and, per row, the first step size and the
#: later ones (rllab VPG with init_learning_rate s, then the optimizer's learning_rate: 0.5 s
#: for velocity, 0.01 s for direction). The MAML row uses 0.1, pretrained 0.2, random 1.0.
#: Its batches are rllab's step budgets (``batch_size`` = trajs x 200 steps of whole
#: episodes: ``fill_steps``), and its returns the mean over every episode of a batch.
REFERENCE_STEP_SIZES = {
    "ant_velocity_rllab": {"trajs": 20, "maml": (0.1, 0.05), "pretrained": (0.2, 0.1),
                           "random": (1.0, 0.5), "fill_steps": True},
    "ant_direction_rllab": {"trajs": 40, "maml": (0.1, 0.001), "pretrained": (0.2, 0.002),
                            "random": (1.0, 0.01), "fill_steps": True},
}


def _check_step_sizes(what: str, v) -> tuple:
    v = tuple(v)
    if not v or any(not isinstance(a, (int, float)) or isinstance(a, bool)
                    or not math.isfinite(a) or a < 0 for a in v):
        raise ValueError(f"{what} must be a non-empty list of finite numbers >= 0, got "
                         f"{list(v)!r}")
    return v


def _row_name(cfg: MAMLConfig) -> str:
    return "pretrained" if cfg.algo == "pretrain" else "maml"


def run_protocol(checkpoint: Union[str, os.PathLike], *,
                 pretrained: Union[str, os.PathLike, None] = None, random_init: bool = False,
                 experts: Any = None, family: Optional[str] = None, num_tasks: int = 40,
                 num_steps: int = 3, trajs_per_task: int = 20,
                 step_sizes: Sequence[float] = (0.1, 0.05), seed: int = 0,
                 tasks: Optional[Sequence[Task]] = None, horizon: Optional[int] = None,
                 max_envs: Optional[int] = None, oracle_steps: int = 0,
                 inner_params: Optional[str] = None, progress: bool = False,
                 method_step_sizes: Optional[Mapping[str, Sequence[float]]] = None,
                 fill_steps: Optional[bool] = None) -> ProtocolResult:
    """Run the adaptation protocol for every requested starting point.

    Parameters
    ----------
    checkpoint:
        Main checkpoint (``train_maml``); its config fixes the family, the sampler settings
        and the architecture of the random initialisation. Trained with ``algo='maml'`` it is
        the ``maml`` row, with ``algo='pretrain'`` the ``pretrained`` row.
    pretrained:
        Optional ``train_maml --algo pretrain`` checkpoint (the ``pretrained`` row).
    random_init:
        Add the ``random`` row (same architecture, seeded from ``seed``).
    experts:
        Optional :class:`~aedist_ros.learn.experts.ExpertLibrary`, or an expert cache
        directory (opened with :meth:`ExpertLibrary.open`, never training): the ``oracle``
        row. Missing experts raise :class:`~aedist_ros.learn.experts.ExpertNotFoundError`.
    family:
        Expected family; a checkpoint of another family raises :class:`FamilyMismatchError`.
    num_tasks, tasks:
        Number of held-out test tasks (:func:`held_out_tasks`), or explicit tasks.
    num_steps, step_sizes:
        Adaptation steps (>= 0) and their step sizes (the last one repeats). A main checkpoint
        that learned its step size (Meta-SGD, ``learn_inner_lr``) steps with that one in its
        row instead (settings ``main_learned_step_size_mean``); the other rows use these.
    method_step_sizes:
        Step sizes of single rows, overriding ``step_sizes`` there: ``{"random": (1.0, 0.5),
        "pretrained": (0.2, 0.1)}`` is the reference's velocity test protocol
        (:data:`REFERENCE_STEP_SIZES`); keys ``maml``, ``pretrained``, ``random``.
    trajs_per_task:
        Trajectories per task and step.
    seed:
        Seeds the test tasks, the rollouts and the random initialisation (separate streams).
    horizon, max_envs:
        Override the checkpoint's horizon / the sampler's environment batch limit.
    fill_steps:
        The batch unit of every step (:class:`~aedist_ros.learn.sampler.BatchSampler`):
        True, rllab's ``trajs_per_task * horizon`` steps of whole episodes per task (returns
        are then the mean over all of them, as the reference's); False, ``trajs_per_task``
        episodes; default None: the main checkpoint's.
    oracle_steps:
        Adaptation steps evaluated for the oracle (default 0, as in the reference table).
    inner_params:
        Which parameters every row's steps adapt (:data:`~aedist_ros.learn.maml.INNER_PARAMS`);
        default: the main checkpoint's ``inner_params`` (the inner step it was trained with).
    progress:
        Print one line per method on stderr.
    """
    from aedist_ros.learn.experts import ExpertLibrary

    num_steps = _check_int("num_steps", num_steps, 0)
    oracle_steps = _check_int("oracle_steps", oracle_steps, 0)
    trajs_per_task = _check_int("trajs_per_task", trajs_per_task, 1)
    seed = _check_int("seed", seed, 0)
    if tasks is None:
        num_tasks = _check_int("num_tasks", num_tasks, 1)
    step_sizes = _check_step_sizes("step_sizes", step_sizes)
    per_row = {}
    for k, v in (method_step_sizes or {}).items():
        if k not in ("maml", "pretrained", "random"):
            raise ValueError(f"method_step_sizes: unknown row {k!r}; allowed: maml, "
                             "pretrained, random")
        per_row[k] = _check_step_sizes(f"step sizes of row {k!r}", v)
    if family is not None and family not in FAMILIES:
        raise ValueError(f"unknown task family {family!r}; allowed: "
                         f"{', '.join(sorted(FAMILIES))}")
    t_start = time.perf_counter()
    main_policy, cfg, main_ckpt = _load_run_checkpoint(checkpoint, "main")
    if family is not None and cfg.family != family:
        raise FamilyMismatchError(f"checkpoint {str(checkpoint)!r} was trained on family "
                                  f"{cfg.family!r}, but family {family!r} was requested")
    family = cfg.family
    if fill_steps is not None and not isinstance(fill_steps, bool):
        raise ValueError(f"fill_steps must be true, false or None, got {fill_steps!r}")
    fill = cfg.fill_steps if fill_steps is None else fill_steps
    inner_params = check_inner_params(cfg.inner_params if inner_params is None
                                      else inner_params)
    inner_param_names(main_policy.param_names(), inner_params)
    starts: list[tuple[str, GaussianMLPPolicy, str, dict]] = [
        (_row_name(cfg), main_policy, str(checkpoint),
         {"algo": cfg.algo, "state": main_ckpt.state})]
    notes: list[str] = []
    if per_row:
        notes.append("per-row step sizes (the last repeats): " + "; ".join(
            f"{k} {', '.join(f'{x:g}' for x in v)}" for k, v in per_row.items())
            + f"; other rows {', '.join(f'{x:g}' for x in step_sizes)}")
    if pretrained is not None:
        p_policy, p_cfg, p_ckpt = _load_run_checkpoint(pretrained, "pretrained")
        if p_cfg.family != family:
            raise FamilyMismatchError(f"pretrained checkpoint {str(pretrained)!r} was trained "
                                      f"on family {p_cfg.family!r}, the main checkpoint on "
                                      f"{family!r}")
        if p_cfg.algo != "pretrain":
            raise ValueError(f"pretrained checkpoint {str(pretrained)!r} was trained with algo "
                             f"{p_cfg.algo!r}; expected 'pretrain' (train_maml --algo "
                             "pretrain)")
        if starts[0][0] == "pretrained":
            raise ValueError("the main checkpoint is already a 'pretrain' checkpoint; pass a "
                             "MAML checkpoint as --checkpoint or drop --pretrained")
        if p_cfg.horizon != cfg.horizon:
            notes.append(f"pretrained policy was trained with horizon {p_cfg.horizon}, the "
                         f"main checkpoint with {cfg.horizon}")
        starts.append(("pretrained", p_policy, str(pretrained),
                       {"algo": p_cfg.algo, "state": p_ckpt.state}))
    random_seed = _stream_seed(RANDOM_INIT_STREAM, seed)
    if random_init:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(random_seed)
            r_policy = policy_from_spec(main_policy.spec()).to(main_policy.dtype)
        starts.append(("random", r_policy, f"random init (torch seed {random_seed})", {}))

    h = cfg.horizon if horizon is None else _check_int("horizon", horizon, 1)
    sampler = BatchSampler(family, trajs_per_task, h, cfg.env_kwargs, gamma=cfg.gamma,
                           gae_lambda=cfg.gae_lambda, baseline_reg=cfg.baseline_reg,
                           normalize_advantages=cfg.normalize_advantages,
                           max_envs=cfg.max_envs if max_envs is None else max_envs,
                           num_workers=resolve_num_workers(cfg.num_workers),
                           fill_steps=fill)
    try:
        for name, pol, src, _ in starts:
            if (pol.obs_dim, pol.act_dim) != (sampler.obs_dim, sampler.act_dim):
                raise CheckpointError(f"{name} policy {src!r} has obs/act dims "
                                      f"{pol.obs_dim}/{pol.act_dim}; the {family} env has "
                                      f"{sampler.obs_dim}/{sampler.act_dim}")
        if tasks is None:
            tasks = held_out_tasks(family, num_tasks, seed, sampler.env)
        else:
            tasks = list(tasks)
            if not tasks:
                raise ValueError("tasks must hold at least one task")
            for t in tasks:
                if not isinstance(t, Task) or t.family != family:
                    raise FamilyMismatchError(f"test task {t!r} is not a {family} Task")
                sampler.env.set_task(t)
        library = None
        if experts is not None:
            if isinstance(experts, ExpertLibrary):
                library = experts
            else:
                library = ExpertLibrary.open(experts, family, train_missing=False)
            if library.family != family:
                raise FamilyMismatchError(f"expert library is for family {library.family!r}, "
                                          f"the checkpoint for {family!r}")
            if library.config.horizon != h:
                notes.append(f"experts were trained with horizon {library.config.horizon}, "
                             f"the protocol runs horizon {h}")
        rollout_seed = _stream_seed(ROLLOUT_STREAM, seed)
        methods: OrderedDict[str, MethodResult] = OrderedDict()
        timings = {}
        for name, pol, src, info in starts:
            t0 = time.perf_counter()
            sampler.rng = make_rng(rollout_seed)
            # a Meta-SGD checkpoint (the main one) steps with the step size it learned
            sizes = (main_ckpt.inner_lr,) if name == starts[0][0] and main_ckpt.inner_lr \
                and inner_params == cfg.inner_params else per_row.get(name, step_sizes)
            r, sd, st = adaptation_returns(pol, sampler, tasks, num_steps, sizes,
                                           inner_params=inner_params)
            methods[name] = MethodResult(name, src, r, sd, st, info=info)
            timings[name] = round(time.perf_counter() - t0, 3)
            if progress:
                print(f"adapt_maml: {name}: " + ", ".join(f"{k}: {v:.3f}" for k, v in
                                                          enumerate(methods[name].mean())),
                      file=sys.stderr, flush=True)
        if library is not None:
            t0 = time.perf_counter()
            pols = [library.get(t) for t in tasks]
            specs = {json.dumps(p.spec(), sort_keys=True) for p in pols}
            if len(specs) != 1:
                raise ValueError(f"the experts have different architectures ({sorted(specs)}); "
                                 "all experts of one library must share one")
            sampler.rng = make_rng(rollout_seed)
            r, sd, st = adaptation_returns(pols[0], sampler, tasks, oracle_steps, step_sizes,
                                           params=[library.params(t) for t in tasks],
                                           inner_params=inner_params)
            used = [library.resolve(t).name for t in tasks]
            methods["oracle"] = MethodResult(
                "oracle", f"experts {str(library.root)!r}", r, sd, st, expert_tasks=used,
                info={"config_hash": library.config_hash, "lookup": library.config.lookup,
                      "exact": sum(u == t.name for u, t in zip(used, tasks))})
            timings["oracle"] = round(time.perf_counter() - t0, 3)
            inexact = sum(u != t.name for u, t in zip(used, tasks))
            if inexact:
                notes.append(f"oracle: {inexact} of {len(tasks)} test tasks use the nearest "
                             "grid expert (an approximation of R_expert)")
            if progress:
                print(f"adapt_maml: oracle: {methods['oracle'].mean()[0]:.3f}",
                      file=sys.stderr, flush=True)
        ordered = OrderedDict((k, methods[k]) for k in METHOD_LABELS if k in methods)
    finally:
        sampler.close()
    settings = {"checkpoint": str(checkpoint),
                "pretrained": None if pretrained is None else str(pretrained),
                "experts": None if library is None else str(library.root),
                "test_task_stream": f"SeedSequence([{TEST_TASK_STREAM:#x}, {seed}])",
                "rollout_seed": rollout_seed, "random_init_seed": random_seed,
                "method_step_sizes": {k: list(v) for k, v in per_row.items()},
                "oracle_steps": oracle_steps, "fill_steps": fill, "gamma": cfg.gamma,
                "gae_lambda": cfg.gae_lambda,
                "baseline_reg": cfg.baseline_reg, "env_kwargs": cfg.env_kwargs,
                "normalize_advantages": cfg.normalize_advantages,
                "first_order_steps": True, "inner_params": inner_params, "timings_s": timings,
                "main_learned_step_size_mean": _learned_mean(main_ckpt.inner_lr)
                if inner_params == cfg.inner_params else None,
                "wall_s": round(time.perf_counter() - t_start, 3)}
    return ProtocolResult(family=family, tasks=list(tasks), num_steps=num_steps,
                          trajs_per_task=trajs_per_task, horizon=h, step_sizes=step_sizes,
                          seed=seed, methods=ordered, settings=settings, notes=notes)


# -- command line ----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``adapt_maml``."""
    p = argparse.ArgumentParser(
        prog="adapt_maml",
        description="Few-shot adaptation protocol (0..K VPG steps on held-out test tasks) for a "
                    "MAML checkpoint, a pretrained policy, a random init and per-task experts.")
    p.add_argument("--checkpoint", required=True, help="main train_maml checkpoint")
    p.add_argument("--pretrained", help="train_maml --algo pretrain checkpoint")
    p.add_argument("--random", action="store_true", help="add the random-initialisation row")
    p.add_argument("--experts", help="expert cache directory (train_experts --cache): oracle row")
    p.add_argument("--expert-config", help="config hash under <experts>/<family>/ when several "
                   "expert configs are cached")
    p.add_argument("--train-experts", action="store_true",
                   help="train missing experts into --experts (default: fail instead)")
    p.add_argument("--expert-preset", help="expert preset for --train-experts when the cache "
                   "holds no config yet (default: params/experts/<family>.yaml)")
    p.add_argument("--family", help="expected task family (checked against the checkpoint)")
    p.add_argument("--tasks", type=int, default=40, help="number of held-out test tasks")
    p.add_argument("--steps", type=int, default=3, help="adaptation steps (>= 0)")
    p.add_argument("--trajs", type=int, default=20, help="trajectories per task and step")
    p.add_argument("--step-sizes", type=float, nargs="+", default=[0.1, 0.05],
                   help="VPG step sizes (the last repeats)")
    p.add_argument("--row-step-sizes", action="append", default=[], metavar="ROW=S[,S...]",
                   help="step sizes of one row (maml, pretrained, random), overriding "
                        "--step-sizes there, e.g. random=1.0,0.5 (repeatable)")
    p.add_argument("--reference-protocol", action="store_true",
                   help="the reference's test protocol for the rllab Ant families: its "
                        "trajectories per step and per-row step sizes (MAML 0.1, pretrained "
                        "0.2, random 1.0 first; REFERENCE_STEP_SIZES)")
    p.add_argument("--fill-steps", action=argparse.BooleanOptionalAction, default=None,
                   help="batch unit: --fill-steps samples trajs x horizon steps of whole "
                        "episodes per task (rllab's), --no-fill-steps trajs episodes "
                        "(default: the checkpoint's; --reference-protocol: rllab's)")
    p.add_argument("--seed", type=int, default=0, help="protocol seed")
    p.add_argument("--horizon", type=int, help="override the checkpoint's horizon")
    p.add_argument("--max-envs", type=int, help="at most this many environments at once")
    p.add_argument("--oracle-steps", type=int, default=0,
                   help="adaptation steps evaluated for the oracle (default 0)")
    p.add_argument("--inner-params",
                   help="parameters the steps adapt (all, mu_bias, mu_bias_log_std, context; "
                        "default: the main checkpoint's inner_params, the inner step it was "
                        "trained with)")
    p.add_argument("--out", help="output directory (adapt.json, adapt.md, curves.json)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--quiet", action="store_true", help="no per-method progress lines")
    return p


def _row_step_sizes(args) -> dict:
    """``--row-step-sizes maml=0.1,0.05`` entries as ``{row: (0.1, 0.05)}``."""
    out = {}
    for item in args.row_step_sizes:
        key, sep, val = item.partition("=")
        try:
            sizes = tuple(float(x) for x in val.split(","))
        except ValueError:
            sizes = ()
        if not sep or not sizes:
            raise ValueError(f"--row-step-sizes {item!r} is not ROW=S[,S...] (for example "
                             "random=1.0,0.5)")
        out[key.strip()] = sizes
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``adapt_maml``; returns the exit status (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    from aedist_ros.learn.experts import ExpertLibrary
    try:
        _check_int("--threads", args.threads, 1)
        torch.set_num_threads(args.threads)
        experts = None
        if args.experts is not None:
            fam = args.family
            if fam is None:
                fam = _load_run_checkpoint(args.checkpoint, "main")[1].family
            cached = list((Path(args.experts) / fam).glob("*/config.json"))
            if args.train_experts and (args.expert_preset is not None or not cached):
                experts = ExpertLibrary(fam, args.experts, args.expert_preset)
            else:
                experts = ExpertLibrary.open(args.experts, fam, args.expert_config,
                                             train_missing=args.train_experts)
        rows, trajs, sizes = _row_step_sizes(args), args.trajs, args.step_sizes
        fill = args.fill_steps
        if args.reference_protocol:
            fam = args.family or _load_run_checkpoint(args.checkpoint, "main")[1].family
            if fam not in REFERENCE_STEP_SIZES:
                raise ValueError(f"--reference-protocol: no reference protocol for family "
                                 f"{fam!r}; allowed: {', '.join(REFERENCE_STEP_SIZES)}")
            ref = REFERENCE_STEP_SIZES[fam]
            trajs, sizes = ref["trajs"], list(ref["maml"])
            fill = ref["fill_steps"] if fill is None else fill
            rows = {**{k: ref[k] for k in ("maml", "pretrained", "random")}, **rows}
        res = run_protocol(args.checkpoint, pretrained=args.pretrained,
                           random_init=args.random, experts=experts, family=args.family,
                           num_tasks=args.tasks, num_steps=args.steps,
                           trajs_per_task=trajs, step_sizes=sizes, method_step_sizes=rows,
                           seed=args.seed, horizon=args.horizon, max_envs=args.max_envs,
                           oracle_steps=args.oracle_steps, inner_params=args.inner_params,
                           progress=not args.quiet, fill_steps=fill)
        paths = res.save(args.out) if args.out else {}
    except (ValueError, TypeError, FileNotFoundError, KeyError) as exc:
        msg = " ".join(str(exc).split())
        print(f"adapt_maml: error: {msg}", file=sys.stderr)
        return 2
    summary = {"family": res.family, "num_tasks": len(res.tasks), "num_steps": res.num_steps,
               "table": {r["method"]: r["mean"] for r in res.table()},
               "files": {k: str(v) for k, v in paths.items()}}
    print(json.dumps(_clean(summary)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
