"""The seed paper's Algorithm 1 (AEDist inside MAML) as trainer hooks, one ``mode`` per section.

Modes (``Algorithm1Config.mode``; see ``docs/algorithm1.md`` for the paper mapping):

* ``'vanilla'`` (section 2.4): MAML trains as usual (the hook changes nothing during training).
  Afterwards :func:`vanilla_aedist` samples meta-policy rollouts ``D`` over the task
  distribution, trains the autoencoder on ``D`` and scores it on every evaluation task's expert
  rollouts ``D_i``: ``AEDist(meta -> T_i)`` with full :class:`DistanceResult` details.
  :class:`VanillaAEDistHook` runs it in ``on_train_end`` when it has expert rollouts.
* ``'guided_ae'`` (2.5; Algorithm 1 lines 4, 11, 13, 14): each meta-iteration
  ``D = U_i D_Ti`` (pre-adaptation rollouts, line 11), ``t(T -> T_i) = R_expert(T_i) -
  R_adapted(T_i)`` from the post-adaptation returns (line 13) and the AE trains on ``D``
  (warm-started from the previous iteration) with every sample's loss scaled by
  ``c * t(T -> T_i)`` of its task (line 14, :func:`~aedist_ros.metric.weights.
  transfer_loss_weights`). The meta-update is untouched.
* ``'aedist_guided_maml'`` (2.6; lines 4, 11, 14, 16): the AE trains on ``D`` with the plain
  loss, ``AEDist_i`` is its score on task i's POST-adaptation rollouts ``D'_i`` (by default;
  never on the tuples it just trained on) and the hook returns the meta-loss weights
  ``b * (1 - AEDist_i)`` normalised by :func:`~aedist_ros.metric.weights.aedist_task_weights`
  (default ``'ratio'``: non-negative and decreasing in AEDist even when AEDist > 1).
* ``'mutual'`` (2.7; lines 4, 11, 13, 14, 16): both, in the paper's order (weighted AE
  training first, then the AEDist weights of the same iteration).

Experts are a small protocol, so anything can supply them (tests use fakes):
``expert_return(task) -> float`` (the expert's mean undiscounted episode return on the task,
same horizon as training) and ``expert_rollouts(task) -> TransitionSet`` (an
:class:`~aedist_ros.learn.sampler.EpisodeBatch` is accepted too). :func:`expert_protocol`
adapts an ``ExpertLibrary``-like object (``expert_return(task)``,
``rollouts(task, n_trajs, seed)``).

Per iteration the guided hook writes what it did into the trainer's ``stats`` dict (and into
the learning-curve row ``trainer.history[-1]``, so it lands in ``curve.json``): ``a1_*`` keys
with the AEDist per task, the transfer losses, the AE sample-weight factors, the meta-loss
weights, the AE losses and the time spent; ``stats['algorithm1']`` holds the same as one dict.
"""
from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar, Mapping, Optional, Sequence, Union

import numpy as np

from aedist_ros.learn.config import ConfigError, ConfigTypeError
from aedist_ros.spec import Spec, is_number
from aedist_ros.learn.hooks import MetaHook
from aedist_ros.learn.sampler import BatchSampler, EpisodeBatch
from aedist_ros.learn.transfer import transfer_loss
from aedist_ros.metric.base import (DistanceResult, check_int, load_metric, make_metric,
                                    metric_kinds)
from aedist_ros.metric.data import TransitionSet
from aedist_ros.metric.weights import (AEDIST_NORMALISATIONS, TRANSFER_RULES, RunningReference,
                                       aedist_task_weights, sample_weights_for,
                                       transfer_loss_weights)
from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.sim.parallel import resolve_num_workers

__all__ = ["MODES", "SCORE_ON", "RATIO_REFERENCES", "Algorithm1Config", "Algorithm1Hook",
           "VanillaAEDistHook", "VanillaAEDistResult", "make_hooks", "vanilla_aedist",
           "load_algorithm1_config", "expert_protocol", "episodes_to_transitions",
           "cap_samples", "STATE_DIR"]

#: the four schemes of the seed paper's sections 2.4-2.7
MODES = ("vanilla", "guided_ae", "aedist_guided_maml", "mutual")
#: which rollouts of task i the AE scores to get AEDist_i during training
SCORE_ON = ("post", "heldout", "expert")
#: reference of the 'ratio' normalisation: this batch's mean AEDist or a running mean
RATIO_REFERENCES = ("batch", "running")
#: sub-directory of the run directory where the hooks keep their files
STATE_DIR = "algorithm1"

ExpertReturn = Callable[[Any], float]
ExpertRollouts = Callable[[Any], Union[TransitionSet, EpisodeBatch]]


# --------------------------------------------------------------------------- configuration
_num = is_number   # the spine's type test


def _choice(name: str, v: Any, allowed: Sequence[str]) -> None:
    if v not in allowed:
        raise ConfigError(f"unknown {name} {v!r}; allowed: {', '.join(allowed)}")


def _positive(name: str, v: Any, why: str = "") -> None:
    if not (_num(v) and math.isfinite(float(v)) and v > 0):
        extra = f" ({why})" if why else ""
        raise ConfigError(f"{name} must be a finite number > 0, got {v!r}{extra}")


def _int_at_least(name: str, v: Any, low: int, allow_none: bool = False) -> None:
    check_int(name, v, low, allow_none, error=ConfigError, none_word="null")


@dataclass
class Algorithm1Config(Spec):
    """Settings of the Algorithm 1 hooks (every field is checked by :meth:`validate`)."""

    error: ClassVar[type] = ConfigError
    type_error: ClassVar[type] = ConfigTypeError
    what: ClassVar[str] = "Algorithm 1 config"

    mode: str = "vanilla"
    """Which scheme of the seed paper runs: 'vanilla' (2.4, AEDist after training),
    'guided_ae' (2.5, returns guide the AE), 'aedist_guided_maml' (2.6, AEDist guides the
    meta-update) or 'mutual' (2.7, both)."""
    metric_kind: str = "ae"
    """Transfer metric trained on D: a kind of aedist_ros.metric ('ae', 'vae', 'recurrent',
    'rbm'); the paper uses the autoencoder 'ae'."""
    metric_config: dict = field(default_factory=dict)
    """Hyperparameters of the metric (keys of its config class, e.g. ``{'latent': 2,
    'hidden': [64, 32], 'lr': 1e-3}``); 'seed' defaults to this config's seed. Its 'epochs'
    only bounds vanilla training (see vanilla_epochs); per meta-iteration ae_epochs is used."""

    # -- line 13/14: returns guide the AE ------------------------------------------------
    c: float = 1.0
    """Line 14's constant: sample losses of task i are scaled by ``c * t(T -> T_i)``. The paper
    states c in [0, 1]; any finite c > 0 is accepted (with Adam only the RELATIVE weights of
    the tasks matter, so c mainly fixes the units)."""
    transfer_rule: str = "clip"
    """How negative transfer losses (adapted policy at least as good as the expert) become
    valid non-negative factors (weights.transfer_loss_weights): 'clip' -> ``c * max(t, 0)``
    (such tasks get weight 0; all t <= 0 -> weight c for every task, with a warning) or
    'shift' -> ``c * (t - min t + floor * spread)``."""
    transfer_floor: float = 0.1
    """'shift' rule only: weight of the best-transferring task as a fraction of the spread."""
    transfer_normalize: bool = False
    """Rescale the factors to mean c (t is in return units). False keeps the literal
    ``c * t``."""

    # -- line 16: AEDist guides the meta-update -------------------------------------------
    b: float = 1.0
    """Line 16's constant: task i's post-adaptation loss is weighted ``b * (1 - AEDist_i)``
    (normalised, see normalisation). The TRPO outer step scales its step to the KL bound, so a
    common factor such as b does not change the update; only relative weights do."""
    normalisation: str = "ratio"
    """How AEDist becomes a meta-loss weight (weights.aedist_task_weights): 'ratio' (default:
    ``b * (1 - clip(AEDist_i / (ratio_cap * ref), 0, 1))``, the literal formula with AEDist
    measured in units of ratio_cap times a reference AEDist), 'rank', 'softmax' or 'raw'
    (the literal ``b * (1 - AEDist_i)``, negative for AEDist > 1; warns)."""
    ratio_cap: float = 2.0
    """'ratio' only: a task at ``ratio_cap * ref`` or above gets weight 0; one at the reference
    gets ``b * (1 - 1 / ratio_cap)``."""
    ratio_reference: str = "batch"
    """'ratio' only: ref = this meta-batch's mean AEDist ('batch') or an exponential running
    mean over meta-iterations ('running', weights.RunningReference)."""
    reference_momentum: float = 0.9
    """'running' reference only: ``ref <- momentum * ref + (1 - momentum) * batch mean``."""
    softmax_tau: Optional[float] = None
    """'softmax' only: temperature; None -> the std of the batch's AEDist values."""
    score_on: str = "post"
    """Rollouts of task i the AE scores for AEDist_i during training: 'post' (the
    post-adaptation rollouts D'_i of line 9: never trained on, and the data whose loss line 16
    weights), 'heldout' (episodes of D_Ti held out of the AE's training set) or 'expert'
    (expert_rollouts(task), the definition of section 2.4; one expert rollout per task per
    iteration). With algo 'pretrain' (no adaptation, D'_i is D_Ti) 'post' becomes
    'heldout', with a warning."""
    heldout_fraction: float = 0.2
    """'heldout' only: fraction of each task's pre-adaptation episodes kept out of training."""

    # -- AE training ----------------------------------------------------------------------
    ae_epochs: int = 5
    """AE training epochs per meta-iteration (``fit(epochs=...)``; early stopping may end
    sooner)."""
    warm_start: bool = True
    """Continue training the same AE (weights, Adam state and the source standardiser of the
    first fit) from one meta-iteration to the next; False trains a fresh AE every iteration."""
    max_samples: Optional[int] = 20000
    """At most about this many tuples of D per meta-iteration (whole episodes, an equal share
    per task, at least one episode each, chosen with the seed); null keeps all of D."""

    # -- vanilla (after training) ---------------------------------------------------------
    vanilla_num_tasks: int = 20
    """Tasks drawn from p(T) whose meta-policy rollouts form D in vanilla_aedist."""
    vanilla_epochs: Optional[int] = None
    """Training epochs of the vanilla AE (trained once, to convergence with early stopping);
    null -> the metric config's 'epochs'."""

    # -- bookkeeping ----------------------------------------------------------------------
    save_state: bool = True
    """With a run directory, save the AE (safetensors) and the hook state to
    ``<out>/algorithm1/`` after every iteration and reload them when the run is resumed."""
    seed: int = 0
    """Seed of the hook's own streams (sample capping, held-out split, vanilla task draw and
    rollouts) and the default metric seed. The trainer's streams are never touched."""

    @property
    def guides_ae(self) -> bool:
        """True when line 14's return-weighted AE loss is on ('guided_ae', 'mutual')."""
        return self.mode in ("guided_ae", "mutual")

    @property
    def guides_maml(self) -> bool:
        """True when line 16's AEDist meta-loss weights are on ('aedist_guided_maml',
        'mutual')."""
        return self.mode in ("aedist_guided_maml", "mutual")

    def check(self, where: str = "") -> None:
        """Check every field; raise :class:`ConfigError` saying what is wrong and allowed."""
        _choice("mode", self.mode, MODES)
        _choice("metric_kind", self.metric_kind, tuple(metric_kinds()))
        _choice("transfer_rule", self.transfer_rule, TRANSFER_RULES)
        _choice("normalisation", self.normalisation, AEDIST_NORMALISATIONS)
        _choice("score_on", self.score_on, SCORE_ON)
        _choice("ratio_reference", self.ratio_reference, RATIO_REFERENCES)
        _positive("c", self.c, "line 14 scales sample losses by c * t")
        _positive("b", self.b, "line 16 scales task losses by b * (1 - AEDist)")
        _positive("ratio_cap", self.ratio_cap)
        if not (_num(self.transfer_floor) and math.isfinite(float(self.transfer_floor))
                and self.transfer_floor >= 0):
            raise ConfigError(f"transfer_floor must be a finite number >= 0, got "
                              f"{self.transfer_floor!r}")
        if not (_num(self.reference_momentum) and 0 <= self.reference_momentum < 1):
            raise ConfigError(f"reference_momentum must be a number in [0, 1), got "
                              f"{self.reference_momentum!r}")
        if self.softmax_tau is not None:
            _positive("softmax_tau", self.softmax_tau, "or null for the std of the AEDists")
        if not (_num(self.heldout_fraction) and 0 < self.heldout_fraction < 1):
            raise ConfigError(f"heldout_fraction must be a number in (0, 1), got "
                              f"{self.heldout_fraction!r}")
        _int_at_least("ae_epochs", self.ae_epochs, 1)
        _int_at_least("max_samples", self.max_samples, 2, allow_none=True)
        _int_at_least("vanilla_num_tasks", self.vanilla_num_tasks, 1)
        _int_at_least("vanilla_epochs", self.vanilla_epochs, 1, allow_none=True)
        _int_at_least("seed", self.seed, 0)
        try:
            self.build_metric()
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"metric_config is invalid for metric_kind "
                              f"{self.metric_kind!r}: {exc}") from None

    def build_metric(self) -> Any:
        """A new, unfitted metric of ``metric_kind`` with ``metric_config`` (seed defaulted)."""
        cfg = dict(self.metric_config)
        cfg.setdefault("seed", int(self.seed))
        return make_metric(self.metric_kind, **cfg)


def load_algorithm1_config(path: Union[str, Path, None] = None,
                           overrides: Optional[Mapping[str, Any]] = None,
                           mode: Optional[str] = None) -> Algorithm1Config:
    """Config from an optional YAML file (``yaml.safe_load``), ``overrides`` (``{'c': 0.5,
    'metric_config.latent': 2}``) and ``mode`` (applied last, e.g. from ``--mode``)."""
    data: dict = {}
    if path is not None:
        if not Path(path).is_file():
            raise FileNotFoundError(f"Algorithm 1 config file {str(path)!r} does not exist")
        data = Algorithm1Config.read_yaml(path)
    data = Algorithm1Config.apply_overrides(Algorithm1Config().to_dict() | data, overrides)
    if mode is not None:
        data["mode"] = mode
    return Algorithm1Config.from_dict(data)


def _as_config(config: Any) -> Algorithm1Config:
    if isinstance(config, Algorithm1Config):
        return config.validate()
    if isinstance(config, str):
        return Algorithm1Config(mode=config)
    if isinstance(config, Mapping):
        return Algorithm1Config.from_dict(config)
    raise TypeError(f"config must be an Algorithm1Config, a dict of its fields or a mode name "
                    f"({', '.join(MODES)}), got {type(config).__name__}")


# --------------------------------------------------------------------------- data helpers
def _task_name(task: Any) -> str:
    name = getattr(task, "name", None)
    return str(name) if name is not None else str(task)


def _task_key(i: int, task: Any) -> str:
    """Row label of task i of a meta-batch: index + name (names may repeat in a batch)."""
    return f"{i}:{_task_name(task)}"


def episodes_to_transitions(batch: EpisodeBatch, task_id: str = "task",
                            metadata: Optional[dict] = None) -> TransitionSet:
    """The valid steps of an :class:`EpisodeBatch` as a :class:`TransitionSet` (one task id)."""
    if not isinstance(batch, EpisodeBatch):
        raise TypeError(f"batch must be an EpisodeBatch, got {type(batch).__name__}")
    tr = batch.to_transitions()
    meta = dict(metadata or {})
    names = meta.get("obs_names")
    if names is not None and len(names) != tr["s"].shape[1]:
        meta.pop("obs_names")
    return TransitionSet(s=tr["s"], a=tr["a"], s_next=tr["s_next"], task_id=str(task_id),
                         episode=tr["episode"], step=tr["step"], reward=tr["reward"],
                         metadata=meta)


def _as_transitions(x: Any, task_id: str, what: str, metadata: Optional[dict] = None
                    ) -> TransitionSet:
    """``x`` (TransitionSet or EpisodeBatch) relabelled to ``task_id``."""
    if isinstance(x, EpisodeBatch):
        return episodes_to_transitions(x, task_id, metadata)
    if isinstance(x, TransitionSet):
        return TransitionSet(s=x.s, a=x.a, s_next=x.s_next, task_id=str(task_id),
                             episode=x.episode, step=x.step, reward=x.reward,
                             metadata=dict(x.metadata))
    raise TypeError(f"{what} must return a TransitionSet or an EpisodeBatch, got "
                    f"{type(x).__name__}")


def cap_samples(ts: TransitionSet, max_samples: Optional[int],
                rng: np.random.Generator) -> TransitionSet:
    """At most about ``max_samples`` rows of ``ts``: whole episodes, an equal share per task.

    Each task keeps randomly chosen whole episodes while they fit its share
    ``max(1, max_samples // n_tasks)`` and at least one episode (so a long episode may exceed
    the share). Returns ``ts`` itself when it is small enough or ``max_samples`` is None.
    """
    if max_samples is None or len(ts) <= max_samples:
        return ts
    tasks = ts.tasks
    quota = max(1, int(max_samples) // len(tasks))
    keep = []
    for t in tasks:
        rows = np.flatnonzero(ts.task_id == t)
        eps = np.unique(ts.episode[rows])
        rng.shuffle(eps)
        n = 0
        for e in eps:
            r = rows[ts.episode[rows] == e]
            if n and n + r.size > quota:
                continue
            keep.append(r)
            n += r.size
            if n >= quota:
                break
    return ts.subset(np.sort(np.concatenate(keep)))


def expert_protocol(library: Any, n_trajs: int = 10, seed: int = 0
                    ) -> tuple[ExpertReturn, ExpertRollouts]:
    """``(expert_return, expert_rollouts)`` callables from an ``ExpertLibrary``-like object.

    ``library.expert_return(task) -> float`` and ``library.rollouts(task, n_trajs, seed) ->
    EpisodeBatch`` are all that is used; rollouts come back as TransitionSets labelled with
    the task name.
    """
    for attr in ("expert_return", "rollouts"):
        if not callable(getattr(library, attr, None)):
            raise TypeError(f"library must have a callable {attr!r} (an ExpertLibrary), got "
                            f"{type(library).__name__}")
    _int_at_least("n_trajs", n_trajs, 1)
    _int_at_least("seed", seed, 0)

    def expert_return(task: Any) -> float:
        return float(library.expert_return(task))

    def expert_rollouts(task: Any) -> TransitionSet:
        return _as_transitions(library.rollouts(task, n_trajs, seed), _task_name(task),
                               "library.rollouts")
    return expert_return, expert_rollouts


def _check_callable(name: str, fn: Any) -> None:
    if fn is not None and not callable(fn):
        raise TypeError(f"{name} must be a callable taking a task, or None; got "
                        f"{type(fn).__name__}")


def _obs_metadata(trainer: Any) -> dict:
    sampler = getattr(trainer, "sampler", None)
    names = getattr(sampler, "obs_names", None)
    return {"obs_names": list(names)} if names else {}


def _json_num(v: Any) -> Optional[float]:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# --------------------------------------------------------------------------- guided hook
class Algorithm1Hook(MetaHook):
    """The guided modes of Algorithm 1 ('guided_ae', 'aedist_guided_maml', 'mutual').

    All of an iteration's work happens in :meth:`task_weights`, the one trainer call that comes
    after both samplings (``D_Ti`` with the meta-policy, ``D'_i`` with the adapted policies)
    and before the outer step (line 16):

    1. ``D = U_i D_Ti`` (line 11), capped at ``max_samples``; with ``score_on='heldout'``
       some episodes of every task are kept out of it first;
    2. if an expert is known: ``t_i = expert_return(T_i) - mean return of D'_i`` (line 13);
    3. the AE trains ``ae_epochs`` epochs on D, warm-started (line 14); in 'guided_ae' and
       'mutual' every sample of task i has weight ``c * t_i`` (``transfer_rule`` handles
       t <= 0), otherwise the loss is plain;
    4. ``AEDist_i`` = the AE's score on task i's ``score_on`` rollouts (logged in every mode);
    5. in 'aedist_guided_maml' and 'mutual' the returned weights are
       ``aedist_task_weights(AEDist, b, normalisation)`` (line 16); a task whose AEDist could
       not be computed (too few tuples) gets the mean weight of the others.

    ``on_iteration_end`` puts the iteration's log into ``stats`` and the curve row. Attributes:
    ``metric`` (the AE), ``log`` (one dict per iteration), ``last_results`` (the latest
    :class:`DistanceResult` per task), ``last_weights``.
    """

    def __init__(self, config: Algorithm1Config, expert_return: Optional[ExpertReturn] = None,
                 expert_rollouts: Optional[ExpertRollouts] = None, metric: Any = None) -> None:
        config = _as_config(config)
        if config.mode == "vanilla":
            raise ConfigError("Algorithm1Hook runs the guided modes (guided_ae, "
                              "aedist_guided_maml, mutual); for mode 'vanilla' use "
                              "VanillaAEDistHook or make_hooks")
        _check_callable("expert_return", expert_return)
        _check_callable("expert_rollouts", expert_rollouts)
        if config.guides_ae and expert_return is None:
            raise ConfigError(_needs_expert_message(config.mode))
        if config.score_on == "expert" and expert_rollouts is None:
            raise ConfigError("score_on 'expert' needs expert_rollouts (a callable task -> "
                              "TransitionSet of the expert's rollouts); or use score_on "
                              "'post' or 'heldout'")
        self.config = config
        self.expert_return = expert_return
        self.expert_rollouts = expert_rollouts
        self.metric = metric if metric is not None else config.build_metric()
        self.rng = make_rng(spawn_seeds(config.seed, 1)[0])
        self.reference = (RunningReference(config.reference_momentum)
                          if config.ratio_reference == "running" else None)
        self.trainer: Any = None
        self.log: list[dict] = []
        self.last_results: list[DistanceResult] = []
        self.last_weights: Optional[np.ndarray] = None
        self._expert_cache: dict = {}
        self._iteration: Optional[int] = None
        self._calls = 0
        self._pending: Optional[tuple] = None
        self._warned_post = False

    # -- trainer calls -----------------------------------------------------------------------
    def on_train_start(self, trainer: Any) -> None:
        """Keep the trainer (curve rows, run directory); reload saved state on resume."""
        self.trainer = trainer
        out = getattr(trainer, "out_dir", None)
        if out is None or not self.config.save_state:
            return
        d = Path(out) / STATE_DIR
        d.mkdir(parents=True, exist_ok=True)
        (d / "config.json").write_text(json.dumps(self.config.to_dict(), indent=2))
        if getattr(trainer, "iteration", 0) > 0 and (d / "state.json").is_file():
            self._load_state(d, int(trainer.iteration))

    def on_iteration_start(self, iteration: int, tasks: Sequence[Any]) -> None:
        """Remember the iteration number (the log is keyed by it)."""
        self._iteration = int(iteration)

    def task_weights(self, tasks: Sequence[Any], train_episodes: Sequence[Any],
                     valid_episodes: Sequence[Any]) -> Optional[np.ndarray]:
        """Run this iteration's lines 11-16; the line-16 weights, or None in 'guided_ae'."""
        it = self._iteration if self._iteration is not None else self._calls
        if self._pending is not None and self._pending[0] == it:
            return self._pending[2]        # asked twice in one iteration: no second AE fit
        self._calls += 1
        log, weights = self._run(it, list(tasks), list(train_episodes), list(valid_episodes))
        self._pending = (it, log, weights)
        self.log.append(log)
        self.last_weights = weights
        return weights

    def on_iteration_end(self, iteration: int, tasks: Sequence[Any],
                         train_episodes: Sequence[Any], valid_episodes: Sequence[Any],
                         stats: dict) -> None:
        """Write the iteration's log into ``stats`` and the curve row; save the AE."""
        if self._pending is None or self._pending[0] != iteration:
            return
        log = self._pending[1]
        cols = self.curve_columns(log)
        stats["algorithm1"] = log
        stats.update(cols)
        hist = getattr(self.trainer, "history", None)
        if hist and hist[-1].get("iteration") == iteration:
            hist[-1].update(cols)
        out = getattr(self.trainer, "out_dir", None)
        if out is not None and self.config.save_state:
            self._save_state(Path(out) / STATE_DIR, iteration)

    # -- the work ----------------------------------------------------------------------------
    def _run(self, it: int, tasks: list, train: list, valid: list) -> tuple[dict, Any]:
        cfg = self.config
        t0 = time.perf_counter()
        m = len(tasks)
        if not (len(train) == len(valid) == m) or m == 0:
            raise ValueError(f"task_weights needs one pre- and one post-adaptation batch per "
                             f"task; got {m} tasks, {len(train)} and {len(valid)} batches")
        keys = [_task_key(i, t) for i, t in enumerate(tasks)]
        meta = _obs_metadata(self.trainer)
        d_sets = [episodes_to_transitions(e, k, meta) for e, k in zip(train, keys)]
        d_all = TransitionSet.concat(d_sets)                                   # line 11
        score_on = cfg.score_on
        if score_on == "post" and any(v is t for v, t in zip(valid, train)):
            score_on = "heldout"
            if not self._warned_post:
                warnings.warn("the post-adaptation rollouts are the pre-adaptation ones (no "
                              "adaptation, algo 'pretrain'): scoring AEDist on held-out "
                              "episodes of D instead", UserWarning, stacklevel=3)
                self._warned_post = True
        if score_on == "heldout":
            tr_idx, ho_idx = d_all.split_indices(cfg.heldout_fraction, self.rng)
            heldout = d_all.subset(ho_idx)
            d_train = d_all.subset(tr_idx)
            score_sets = [heldout.select(k) if k in set(heldout.tasks)
                          else heldout.subset(np.zeros(0, dtype=np.int64)) for k in keys]
        elif score_on == "post":
            d_train = d_all
            score_sets = [episodes_to_transitions(e, k, meta) for e, k in zip(valid, keys)]
        else:
            d_train = d_all
            score_sets = [_as_transitions(self.expert_rollouts(t), k, "expert_rollouts", meta)
                          for t, k in zip(tasks, keys)]
        d_train = cap_samples(d_train, cfg.max_samples, self.rng)

        post_returns = [float(e.mean_return()) for e in valid]                 # line 13
        expert = t_loss = None
        if self.expert_return is not None:
            expert = [self._expert(t) for t in tasks]
            t_loss = [transfer_loss(r_e, r_a) for r_e, r_a in zip(expert, post_returns)]

        ae_factors = None                                                      # line 14
        sample_weight = None
        if cfg.guides_ae:
            ae_factors = transfer_loss_weights(dict(zip(keys, t_loss)), c=cfg.c,
                                               rule=cfg.transfer_rule,
                                               floor=cfg.transfer_floor,
                                               normalize=cfg.transfer_normalize)
            sample_weight = sample_weights_for(d_train, ae_factors)
        self.metric.fit(d_train, sample_weight=sample_weight, epochs=cfg.ae_epochs,
                        warm_start=cfg.warm_start)
        results = [self._score(s) for s in score_sets]
        self.last_results = results
        aedist = [r.value if r.ok else None for r in results]

        weights = None                                                         # line 16
        reference = None
        if cfg.guides_maml:
            weights, reference = self._meta_weights(keys, aedist)
        hist = getattr(self.metric, "history", None) or [{}]
        last = hist[-1] if isinstance(hist[-1], dict) else {}
        ok = [v for v in aedist if v is not None]
        log = {
            "iteration": it, "mode": cfg.mode, "tasks": [_task_name(t) for t in tasks],
            "score_on": score_on, "ae_samples": len(d_train), "d_samples": len(d_all),
            "ae_train_loss": _json_num(last.get("train_loss")),
            "ae_val_loss": _json_num(last.get("val_loss")),
            "aedist": [_json_num(v) for v in aedist],
            "aedist_status": [r.status for r in results],
            "aedist_mean": _json_num(np.mean(ok)) if ok else None,
            "post_return": post_returns,
            "expert_return": expert, "t_loss": t_loss,
            "t_mean": _json_num(np.mean(t_loss)) if t_loss else None,
            "ae_weights": None if ae_factors is None else [ae_factors[k] for k in keys],
            "meta_weights": None if weights is None else [float(w) for w in weights],
            "weight_min": None if weights is None else float(np.min(weights)),
            "weight_max": None if weights is None else float(np.max(weights)),
            "normalisation": cfg.normalisation if cfg.guides_maml else None,
            "reference": _json_num(reference),
            "time": round(time.perf_counter() - t0, 4),
        }
        return log, weights

    def _expert(self, task: Any) -> float:
        try:
            if task in self._expert_cache:
                return self._expert_cache[task]
        except TypeError:          # unhashable task: no caching
            pass
        v = self.expert_return(task)
        if isinstance(v, (bool, np.bool_)) or not _num(v) or not math.isfinite(float(v)):
            raise ValueError(f"expert_return({_task_name(task)}) returned {v!r}; it must "
                             f"return a finite number (the expert's mean undiscounted episode "
                             f"return on that task)")
        try:
            self._expert_cache[task] = float(v)
        except TypeError:
            pass
        return float(v)

    def _score(self, ts: TransitionSet) -> DistanceResult:
        if len(ts) == 0:
            return DistanceResult(value=None, per_dim=None, dim_names=[], n=0,
                                  status="insufficient_data",
                                  message="no rollouts of this task to score",
                                  kind=self.config.metric_kind)
        return self.metric.score(ts)

    def _meta_weights(self, keys: list, aedist: list) -> tuple[Optional[np.ndarray], Any]:
        cfg = self.config
        known = {k: v for k, v in zip(keys, aedist) if v is not None}
        if not known:
            warnings.warn("no task's AEDist could be computed (too few tuples; lower the "
                          "metric's min_samples); the meta-update is unweighted this "
                          "iteration", UserWarning, stacklevel=3)
            return None, None
        reference = None
        if cfg.normalisation == "ratio" and self.reference is not None:
            reference = self.reference.update(known)
            if not reference > 0:
                reference = None
        w = aedist_task_weights(known, b=cfg.b, normalisation=cfg.normalisation,
                                tau=cfg.softmax_tau, reference=reference,
                                ratio_cap=cfg.ratio_cap)
        fill = float(np.mean(list(w.values())))
        return np.array([w.get(k, fill) for k in keys], dtype=np.float64), reference

    # -- logging -----------------------------------------------------------------------------
    @staticmethod
    def curve_columns(log: Mapping[str, Any]) -> dict:
        """The ``a1_*`` curve-row entries of one iteration's log (scalars and per-task lists)."""
        skip = ("iteration",)
        return {f"a1_{k}": v for k, v in log.items() if k not in skip}

    # -- persistence -------------------------------------------------------------------------
    def _save_state(self, d: Path, iteration: int) -> None:
        d.mkdir(parents=True, exist_ok=True)
        if getattr(self.metric, "is_fitted", False) and hasattr(self.metric, "save"):
            self.metric.save(d / "ae.safetensors")
        state = {"iteration": int(iteration), "mode": self.config.mode,
                 "reference": None if self.reference is None else self.reference.value,
                 "rng": self.rng.bit_generator.state}
        tmp = d / "state.json.tmp"
        tmp.write_text(json.dumps(state))
        tmp.replace(d / "state.json")

    def _load_state(self, d: Path, trainer_iteration: int) -> None:
        state = json.loads((d / "state.json").read_text())
        if state.get("iteration") != trainer_iteration - 1:
            warnings.warn(f"{STATE_DIR}/state.json is from iteration {state.get('iteration')} "
                          f"but the run resumes after iteration {trainer_iteration - 1}; "
                          f"continuing with that AE", UserWarning, stacklevel=3)
        if (d / "ae.safetensors").is_file():
            self.metric = load_metric(d / "ae.safetensors")
        if self.reference is not None and state.get("reference") is not None:
            self.reference.value = float(state["reference"])
        if state.get("rng"):
            self.rng.bit_generator.state = state["rng"]


def _needs_expert_message(mode: str) -> str:
    return (f"mode {mode!r} needs expert_return (a callable task -> the expert's mean episode "
            f"return R_expert(T_i)): Algorithm 1 line 13 computes t(T -> T_i) = R_expert(T_i) - "
            f"R_adapted(T_i) from it. Modes that do without: vanilla, aedist_guided_maml")


# --------------------------------------------------------------------------- vanilla
@dataclass
class VanillaAEDistResult:
    """Section 2.4's AEDist from the meta-model 'task' to each evaluation task.

    Fields: ``tasks`` (evaluation tasks T_i), ``names`` (their names), ``results`` (one
    :class:`DistanceResult` per task: value, per-dimension errors, n, status),
    ``source_tasks`` (tasks of p(T) whose meta-policy rollouts formed D), ``n_source`` (tuples
    the AE trained on) and ``metric`` (the fitted AE, e.g. to score more tasks or save).
    """

    tasks: list
    names: list
    results: list
    source_tasks: list
    n_source: int
    metric: Any = field(repr=False, default=None)

    @property
    def values(self) -> list:
        """AEDist per evaluation task (None where the task had too few tuples)."""
        return [r.value if r.ok else None for r in self.results]

    def to_dict(self) -> dict:
        """JSON-ready summary (the metric itself left out)."""
        return {"tasks": list(self.names), "aedist": self.values,
                "results": [r.to_dict() for r in self.results],
                "source_tasks": [_task_name(t) for t in self.source_tasks],
                "n_source": int(self.n_source)}


def vanilla_aedist(trainer_or_policy: Any, expert_rollouts: ExpertRollouts,
                   tasks: Optional[Sequence[Any]] = None, *,
                   config: Optional[Algorithm1Config] = None,
                   sampler: Optional[BatchSampler] = None,
                   metric: Any = None) -> VanillaAEDistResult:
    """AEDist(meta -> T_i) after training (section 2.4).

    Args:
      trainer_or_policy: a :class:`~aedist_ros.learn.train.Trainer` (its policy; a fresh
        sampler built from its config; ``tasks`` default to its evaluation tasks) or a
        :class:`GaussianMLPPolicy` (then ``sampler`` and ``tasks`` are required).
      expert_rollouts: callable ``task -> TransitionSet`` (or EpisodeBatch): the expert's
        rollouts ``D_i`` on evaluation task ``T_i``.
      tasks: the evaluation tasks T_i.
      config: settings (metric, ``vanilla_num_tasks``, ``vanilla_epochs``, ``max_samples``,
        ``seed``); default ``Algorithm1Config(mode='vanilla')``.
      sampler: the sampler for the meta-policy rollouts (its random stream advances).
      metric: an unfitted metric to train instead of ``config.build_metric()``.

    ``vanilla_num_tasks`` tasks are drawn from p(T) with the config's seed, the meta-policy
    (no adaptation) is rolled out on them: ``D``. The metric trains on D and scores every
    ``D_i``.
    """
    cfg = Algorithm1Config(mode="vanilla") if config is None else _as_config(config)
    if not callable(expert_rollouts):
        raise TypeError(f"expert_rollouts must be a callable task -> TransitionSet, got "
                        f"{type(expert_rollouts).__name__}")
    s_tasks, s_sample = spawn_seeds(cfg.seed, 2)
    own_sampler = False
    if hasattr(trainer_or_policy, "policy") and hasattr(trainer_or_policy, "config"):
        trainer = trainer_or_policy
        policy = trainer.policy
        if sampler is None:
            tc = trainer.config
            sampler = BatchSampler(tc.family, tc.trajs_per_task, tc.horizon, tc.env_kwargs,
                                   gamma=tc.gamma, gae_lambda=tc.gae_lambda,
                                   baseline_reg=tc.baseline_reg,
                                   normalize_advantages=tc.normalize_advantages,
                                   max_envs=tc.max_envs, rng=make_rng(s_sample),
                                   num_workers=resolve_num_workers(tc.num_workers),
                                   fill_steps=tc.fill_steps)
            own_sampler = True
        if tasks is None:
            tasks = trainer.eval_tasks
    else:
        policy = trainer_or_policy
        if not (hasattr(policy, "mean_log_std_stacked") and hasattr(policy, "obs_dim")):
            raise TypeError(f"trainer_or_policy must be a Trainer or a GaussianMLPPolicy, got "
                            f"{type(policy).__name__}")
        if sampler is None or tasks is None:
            raise ValueError("with a policy (not a Trainer) vanilla_aedist needs sampler= (a "
                             "BatchSampler of the task family) and tasks= (the evaluation "
                             "tasks)")
    tasks = list(tasks)
    if not tasks:
        raise ValueError("vanilla_aedist needs at least one evaluation task")
    try:
        meta = {"obs_names": list(sampler.obs_names)}
        source_tasks = sampler.sample_tasks(cfg.vanilla_num_tasks, make_rng(s_tasks))
        eps = sampler.sample(policy, source_tasks)
    finally:
        if own_sampler:
            sampler.close()
    d = TransitionSet.concat([episodes_to_transitions(e, _task_key(i, t), meta)
                              for i, (e, t) in enumerate(zip(eps, source_tasks))])
    d = cap_samples(d, cfg.max_samples, make_rng(s_sample))
    ae = metric if metric is not None else cfg.build_metric()
    ae.fit(d, epochs=cfg.vanilla_epochs)
    results = []
    for t in tasks:
        target = _as_transitions(expert_rollouts(t), _task_name(t), "expert_rollouts", meta)
        results.append(ae.score(target))
    return VanillaAEDistResult(tasks=tasks, names=[_task_name(t) for t in tasks],
                               results=results, source_tasks=list(source_tasks),
                               n_source=len(d), metric=ae)


class VanillaAEDistHook(MetaHook):
    """Mode 'vanilla': nothing during training; :func:`vanilla_aedist` in ``on_train_end``.

    Without ``expert_rollouts`` it does nothing at all (call :func:`vanilla_aedist` later).
    With them, ``result`` holds the :class:`VanillaAEDistResult` of the evaluation ``tasks``
    (default: the trainer's evaluation tasks), also written to
    ``<out>/algorithm1/vanilla_aedist.json`` and ``trainer.last_stats['algorithm1_vanilla']``.
    """

    def __init__(self, config: Algorithm1Config,
                 expert_rollouts: Optional[ExpertRollouts] = None,
                 tasks: Optional[Sequence[Any]] = None, metric: Any = None) -> None:
        config = _as_config(config)
        if config.mode != "vanilla":
            raise ConfigError(f"VanillaAEDistHook is for mode 'vanilla', got {config.mode!r}; "
                              f"use Algorithm1Hook or make_hooks for the guided modes")
        _check_callable("expert_rollouts", expert_rollouts)
        self.config = config
        self.expert_rollouts = expert_rollouts
        self.tasks = None if tasks is None else list(tasks)
        self.metric = metric
        self.result: Optional[VanillaAEDistResult] = None

    def on_train_end(self, trainer: Any) -> None:
        """Compute the vanilla AEDist of the trained meta-policy (if experts are known)."""
        if self.expert_rollouts is None:
            return
        self.result = vanilla_aedist(trainer, self.expert_rollouts, self.tasks,
                                     config=self.config, metric=self.metric)
        summary = self.result.to_dict()
        if isinstance(getattr(trainer, "last_stats", None), dict):
            trainer.last_stats["algorithm1_vanilla"] = summary
        out = getattr(trainer, "out_dir", None)
        if out is not None:
            d = Path(out) / STATE_DIR
            d.mkdir(parents=True, exist_ok=True)
            (d / "vanilla_aedist.json").write_text(json.dumps(summary, indent=1))


# --------------------------------------------------------------------------- factory
def make_hooks(config: Union[Algorithm1Config, Mapping[str, Any], str],
               expert_return: Optional[ExpertReturn] = None,
               expert_rollouts: Optional[ExpertRollouts] = None, *, metric: Any = None,
               eval_tasks: Optional[Sequence[Any]] = None) -> list[MetaHook]:
    """The trainer hooks of ``config.mode``.

    'vanilla' -> ``[VanillaAEDistHook]`` (no effect on training; AEDist after training when
    ``expert_rollouts`` is given, on ``eval_tasks`` or the trainer's evaluation tasks); the
    guided modes -> ``[Algorithm1Hook]``. 'guided_ae' and 'mutual' need ``expert_return``,
    ``score_on='expert'`` needs ``expert_rollouts`` (ConfigError otherwise). ``metric``
    replaces the metric built from the config (e.g. a pre-trained or instrumented one).
    """
    cfg = _as_config(config)
    _check_callable("expert_return", expert_return)
    _check_callable("expert_rollouts", expert_rollouts)
    if cfg.mode == "vanilla":
        return [VanillaAEDistHook(cfg, expert_rollouts, eval_tasks, metric)]
    if cfg.guides_ae and expert_return is None:
        raise ConfigError(_needs_expert_message(cfg.mode))
    return [Algorithm1Hook(cfg, expert_return, expert_rollouts, metric)]
