"""Reproduce the seed paper's results end to end, and go beyond them (``reproduce``).

One command runs every experiment of the seed paper's section 3 and the future work of its
section 4 on the project's own code (ROS-free cores; bags are written with the project's
:class:`~aedist_ros.bag.writer.BagWriter`):

1. **Vanilla AEDist after MAML** (seed section 3.2, Tables 1-2, Figure 2). A MAML meta-policy
   on ``ant_direction`` (trained here, or loaded with ``--checkpoint``). For the two target
   tasks (direction +1 and -1): AEDist from :func:`~aedist_ros.learn.algorithm1.vanilla_aedist`
   (an autoencoder trained on meta-policy rollouts ``D`` over p(T), scored on each task's
   ``D_i``: the expert's rollouts, or the adapted meta-policy's with
   ``aedist.score_on: adapted``); learning curves with transfer (fine-tuning the meta-policy,
   K vanilla policy-gradient steps with fresh rollouts each,
   :func:`~aedist_ros.learn.adapt.adaptation_returns`) and without (a random initialisation
   of the same architecture, same budget, same rollout noise); the Taylor & Stone metrics per
   task (:func:`~aedist_ros.learn.transfer.compare`) and between the two tasks
   (:func:`~aedist_ros.learn.transfer.compare_pair`, task a = the lower AEDist); Figure 2.
2. **AEDist guided by empirical transfer metrics** (3.3, Tables 3-4, Figure 3): the same with
   the autoencoder of a ``guided_ae`` training run (Algorithm 1 lines 4, 11, 13, 14 via
   :func:`~aedist_ros.learn.algorithm1.make_hooks`; ``R_expert`` from the expert library).
3. **AEDist-guided MAML and mutual guidance** (3.4-3.5, Figures 4-5): one-shot (1-step)
   post-adaptation returns over meta-iterations, from the trainers' curve rows, for vanilla
   MAML, ``aedist_guided_maml`` and ``mutual`` at the same budget and seed.
4. **Beyond the paper**:

   * *many tasks*: AEDist (and RBMDist, VAEDist, recurrent AEDist on the same pairs) from the
     meta-policy to N target tasks (Ant directions and velocities from the Ant meta-policy;
     tensegrity inclines from a tensegrity meta-policy), against each task's transfer metrics
     (jumpstart, asymptotic performance, total-reward difference, transfer ratio, transfer
     loss); Spearman rank correlations with a seeded bootstrap 95 % interval over tasks, per
     seed and on the seed-averaged values;
   * *tensegrity incline study* (the seed's section 4): a transfer matrix over an incline
     sweep (the expert trained on incline a, adapted for ``eval_steps`` steps on incline b,
     minus b's own expert after the same steps), the AEDist matrix
     (:func:`~aedist_ros.experiments.sanity.cross_matrix`: AE on held-in episodes of a,
     scored on held-out episodes of b), their correlation, task clusters and a dendrogram;
   * *bags*: the rollouts behind every result as rosbag2 (MCAP) bags, transitions in the
     codec layout on ``/aedist/transition`` (task id and policy tag in the label), so
     ``score_bag`` can rescore them.

Outputs (``--out DIR``): ``report.json`` (every number), ``REPORT.md`` (tables, figure links,
the exact command, seeds, budgets, machine, comparison with the seed), PNG figures. Heavy
artefacts (training runs with checkpoints, the expert cache, bags) go to ``--work DIR``
(default ``<out>/work``).

Presets: ``params/reproduce/<name>.yaml`` (``yaml.safe_load``; every key is a field of the
section dataclasses below, unknown keys are errors). ``smoke`` runs the whole pipeline with
tiny budgets in minutes (its numbers are not evidence); ``full`` holds the report-scale
settings. See ``docs/reproduce.md``.

Command line::

    reproduce --preset smoke --out results/reproduce_smoke
    reproduce --preset full --out results/reproduce_full --work runs/reproduce_full \\
        --experts runs/experts \\
        --checkpoint runs/ant_direction_mb10_s0/checkpoints/best.safetensors \\
        --checkpoint runs/ant_direction_mb10_s1/checkpoints/best.safetensors
    reproduce ... --resume    # continue: keep finished parts, resume MAML runs
    # options: --work DIR, --experts DIR, --tensegrity-checkpoint P (repeatable),
    #          --seeds 0 1 2, --parts vanilla guided_ae ..., --set section.key=value
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import shlex
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np
import yaml

#: the parts of a run, in execution order
PARTS = ("vanilla", "guided_ae", "guided_maml", "many_tasks", "incline_study")
#: where each target task's AEDist target data D_i comes from
SCORE_ON = ("expert", "adapted")
#: which fine-tuning rollouts of each learner go into the bags
LEARNER_STEPS = ("ends", "all", "none")
#: transfer metrics correlated with the distance metrics, and the sign the seed's
#: hypothesis predicts (lower AEDist -> better transfer)
TRANSFER_METRICS = OrderedDict([
    ("jumpstart", -1), ("asymptotic_performance", -1), ("total_reward_difference", -1),
    ("transfer_ratio", -1), ("transfer_loss", +1)])
#: metric kinds compared in the many-task study
METRIC_KINDS = ("ae", "vae", "recurrent", "rbm")
#: ``format`` of report.json
REPORT_FORMAT = "aedist_ros.reproduce/1"

#: the seed paper's numbers (Tables 1-4): rows are the lower- and the higher-AEDist task
SEED_TABLES = {
    "table1": {"rows": [{"aedist": 1.135, "jumpstart": 14.72, "asymptotic": 82.86,
                         "total_reward": 11067.9},
                        {"aedist": 1.442, "jumpstart": -6.76, "asymptotic": 93.87,
                         "total_reward": 10655.0}]},
    "table2": {"jumpstart_delta": 345.96, "asymptotic_delta": 213.86,
               "total_reward_delta": 106107.0, "transfer_ratio": 5.03},
    "table3": {"rows": [{"aedist": 1.135, "jumpstart": 72.58, "asymptotic": 197.33,
                         "total_reward": 88522.4},
                        {"aedist": 1.442, "jumpstart": -232.27, "asymptotic": -16.53,
                         "total_reward": -17584.2}]},
    "table4": {"jumpstart_delta": 22.86, "asymptotic_delta": -11.00,
               "total_reward_delta": 412.93, "transfer_ratio": 1.04},
}


class ReproduceConfigError(ValueError):
    """An invalid reproduce preset, section, key or value (the message says what is allowed)."""


class ReproduceConfigTypeError(ReproduceConfigError, TypeError):
    """A reproduce preset value of the wrong type."""


# =============================================================================== config
def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)) and math.isfinite(float(v))


def _int(where: str, v: Any, low: int, allow_none: bool = False) -> Optional[int]:
    if v is None and allow_none:
        return None
    if not _is_int(v) or v < low:
        extra = " or null" if allow_none else ""
        raise ReproduceConfigError(f"{where} must be an integer >= {low}{extra}, got {v!r}")
    return int(v)


def _bool(where: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ReproduceConfigTypeError(f"{where} must be true or false, got {v!r}")
    return v


def _str(where: str, v: Any, allowed: Optional[Sequence[str]] = None) -> str:
    if not isinstance(v, str):
        raise ReproduceConfigTypeError(f"{where} must be a string, got {v!r}")
    if allowed is not None and v not in allowed:
        raise ReproduceConfigError(f"unknown {where} {v!r}; allowed: {', '.join(allowed)}")
    return v


def _mapping(where: str, v: Any) -> dict:
    if v is None:
        return {}
    if not isinstance(v, Mapping) or any(not isinstance(k, str) for k in v):
        raise ReproduceConfigTypeError(f"{where} must be a mapping with string keys, got {v!r}")
    return dict(v)


def _numbers(where: str, v: Any, low: float = -math.inf, high: float = math.inf,
             min_len: int = 0) -> list:
    if not isinstance(v, (list, tuple)) or not all(_is_num(x) for x in v):
        raise ReproduceConfigTypeError(f"{where} must be a list of numbers, got {v!r}")
    if len(v) < min_len:
        raise ReproduceConfigError(f"{where} needs at least {min_len} entries, got {list(v)}")
    bad = [x for x in v if not low <= float(x) <= high]
    if bad:
        raise ReproduceConfigError(f"{where} entries must be in [{low:g}, {high:g}], got {bad}")
    return [float(x) for x in v]


@dataclass
class MetaSection:
    """Where a meta-policy comes from when no checkpoint is given: a MAML preset."""

    preset: str = "ant_direction"
    """``params/maml`` preset name (or YAML path) of the meta-training run."""
    overrides: dict = field(default_factory=dict)
    """MAMLConfig keys applied on top of the preset (e.g. ``num_iterations``); the seed comes
    from the reproduce config's ``seeds`` and may not be set here."""

    def validate(self, where: str, family: str) -> None:
        """Check the preset loads with the overrides and trains ``family``."""
        self.preset = _str(f"{where}.preset", self.preset)
        self.overrides = _mapping(f"{where}.overrides", self.overrides)
        if "seed" in self.overrides:
            raise ReproduceConfigError(f"{where}.overrides may not set 'seed'; the study seeds "
                                       "come from the top-level 'seeds' list")
        cfg = self.maml_config(0, where)
        if cfg.family != family:
            raise ReproduceConfigError(f"{where}: the MAML preset trains family {cfg.family!r}; "
                                       f"this section needs {family!r}")

    def maml_config(self, seed: int, where: str = "meta section"):
        """The MAMLConfig for study seed ``seed``."""
        from aedist_ros.learn.config import ConfigError, load_preset
        try:
            return load_preset(self.preset, {**self.overrides, "seed": int(seed)})
        except (ConfigError, FileNotFoundError) as exc:
            raise ReproduceConfigError(f"{where}: {exc}") from None


@dataclass
class ExpertsSection:
    """Per-task experts (``R_expert`` and the expert rollouts ``D_i``)."""

    cache: Optional[str] = None
    """Expert cache directory (``train_experts --cache``); null: ``<work>/experts``. Missing
    experts are trained into it."""
    families: dict = field(default_factory=dict)
    """Per family, ExpertConfig keys applied on top of ``params/experts/<family>.yaml`` (e.g.
    ``{ant_direction: {iterations: 2, horizon: 50}}``). A tiny ``iterations`` makes the
    'experts' a cheap proxy: the report says so."""

    def validate(self, where: str) -> None:
        """Check the cache path type and every family's expert config."""
        if self.cache is not None:
            self.cache = _str(f"{where}.cache", self.cache)
        self.families = _mapping(f"{where}.families", self.families)
        for fam, ov in self.families.items():
            self.expert_config(fam, f"{where}.families")
            _mapping(f"{where}.families.{fam}", ov)

    def expert_config(self, family: str, where: str = "experts.families"):
        """The ExpertConfig of ``family``."""
        from aedist_ros.learn.experts import load_expert_config
        try:
            return load_expert_config(None, _mapping(f"{where}.{family}",
                                                     self.families.get(family)), family)
        except (ValueError, FileNotFoundError) as exc:
            raise ReproduceConfigError(f"{where}.{family}: {exc}") from None


@dataclass
class TransferSection:
    """The fine-tuning learning curves (with and without transfer)."""

    steps: int = 20
    """Fine-tuning (VPG) steps K of each learner; the curve has K + 1 points."""
    trajs_per_task: int = 20
    """Trajectories per task and step."""
    step_sizes: list = field(default_factory=lambda: [0.1, 0.05])
    """VPG step sizes (the last one repeats), as in the MAML evaluation."""
    horizon: Optional[int] = None
    """Episode length; null: the meta-policy's training horizon."""
    k_end: Optional[int] = None
    """Points averaged for the asymptotic performance; null: the last 10 % (at least 1)."""
    ratio_rule: str = "shift"
    """Transfer ratio offset rule of aedist_ros.learn.transfer: 'shift' or 'raw'."""

    def validate(self, where: str) -> None:
        """Check every field."""
        from aedist_ros.learn.transfer import RATIO_RULES
        self.steps = _int(f"{where}.steps", self.steps, 1)
        self.trajs_per_task = _int(f"{where}.trajs_per_task", self.trajs_per_task, 1)
        self.step_sizes = _numbers(f"{where}.step_sizes", self.step_sizes, 0.0, min_len=1)
        self.horizon = _int(f"{where}.horizon", self.horizon, 1, allow_none=True)
        self.k_end = _int(f"{where}.k_end", self.k_end, 1, allow_none=True)
        if self.k_end is not None and self.k_end > self.steps + 1:
            raise ReproduceConfigError(f"{where}.k_end ({self.k_end}) exceeds the curve length "
                                       f"steps + 1 = {self.steps + 1}")
        self.ratio_rule = _str(f"{where}.ratio_rule", self.ratio_rule, RATIO_RULES)


@dataclass
class AEDistSection:
    """The vanilla AEDist (section 2.4) and the settings every AE shares."""

    score_on: str = "expert"
    """Target data D_i: 'expert' (the expert's rollouts, the seed's definition) or 'adapted'
    (the meta-policy's rollouts after the K fine-tuning steps)."""
    source_trajs_per_task: int = 10
    """Meta-policy trajectories per source task in D (Algorithm1Config.vanilla_num_tasks
    source tasks are drawn from p(T))."""
    algorithm1: dict = field(default_factory=dict)
    """Algorithm1Config keys shared by every mode (metric_config, vanilla_num_tasks,
    vanilla_epochs, ae_epochs, max_samples, ...); mode and seed are set per run."""

    def validate(self, where: str) -> None:
        """Check every field and that the Algorithm 1 settings build."""
        self.score_on = _str(f"{where}.score_on", self.score_on, SCORE_ON)
        self.source_trajs_per_task = _int(f"{where}.source_trajs_per_task",
                                          self.source_trajs_per_task, 1)
        self.algorithm1 = _mapping(f"{where}.algorithm1", self.algorithm1)
        for key in ("mode", "seed"):
            if key in self.algorithm1:
                raise ReproduceConfigError(f"{where}.algorithm1 may not set {key!r}; it is set "
                                           "per run (mode by the part, seed by the study seed)")
        a1_config(self.algorithm1, {}, "vanilla", 0, where)


@dataclass
class GuidedSection:
    """The Algorithm 1 training runs (guided_ae, aedist_guided_maml, mutual)."""

    iterations: Optional[int] = None
    """Meta-iterations of every guided run and of its vanilla baseline; null: the vanilla
    meta-policy's num_iterations."""
    algorithm1: dict = field(default_factory=dict)
    """Algorithm1Config keys for the guided modes, on top of aedist.algorithm1 (c, b,
    normalisation, score_on, ...)."""

    def validate(self, where: str, shared: Mapping[str, Any]) -> None:
        """Check every field and that each guided mode's settings build."""
        self.iterations = _int(f"{where}.iterations", self.iterations, 1, allow_none=True)
        self.algorithm1 = _mapping(f"{where}.algorithm1", self.algorithm1)
        for key in ("mode", "seed"):
            if key in self.algorithm1:
                raise ReproduceConfigError(f"{where}.algorithm1 may not set {key!r}")
        for mode in ("guided_ae", "aedist_guided_maml", "mutual"):
            a1_config(shared, self.algorithm1, mode, 0, where)


@dataclass
class ManyTasksSection:
    """AEDist and its variants against transfer metrics over many target tasks."""

    enabled: bool = True
    """Run this part."""
    ant_directions: list = field(default_factory=lambda: [1.0, -1.0])
    """ant_direction targets (+1 / -1) of the Ant meta-policy."""
    ant_velocities: list = field(default_factory=lambda: [0.5 * i for i in range(7)])
    """ant_velocity targets (m/s, in [0, 3]) of the Ant meta-policy (out of its training
    distribution when it was meta-trained on directions)."""
    tensegrity_inclines: list = field(default_factory=lambda: [5.0 * i for i in range(7)])
    """tensegrity_incline targets (degrees, in [-30, 30]) of the tensegrity meta-policy."""
    steps: Optional[int] = None
    """Fine-tuning steps of the learning curves; null: transfer.steps."""
    trajs_per_task: Optional[int] = None
    """Trajectories per task and fine-tuning step; null: transfer.trajs_per_task."""
    metrics: list = field(default_factory=lambda: list(METRIC_KINDS))
    """Distance metrics compared (kinds of aedist_ros.metric: ae, vae, recurrent, rbm)."""
    metric_configs: dict = field(default_factory=dict)
    """Per kind, metric hyperparameters ('ae' defaults to aedist.algorithm1.metric_config)."""
    bootstrap: int = 1000
    """Bootstrap resamples (over tasks) of each Spearman correlation."""
    ci: float = 0.95
    """Coverage of the bootstrap percentile interval."""

    def validate(self, where: str) -> None:
        """Check every field and every metric config."""
        from aedist_ros.metric import make_metric
        self.enabled = _bool(f"{where}.enabled", self.enabled)
        self.ant_directions = _numbers(f"{where}.ant_directions", self.ant_directions, -1, 1)
        if any(d not in (-1.0, 1.0) for d in self.ant_directions):
            raise ReproduceConfigError(f"{where}.ant_directions entries must be -1 or +1, got "
                                       f"{self.ant_directions}")
        self.ant_velocities = _numbers(f"{where}.ant_velocities", self.ant_velocities, 0, 3)
        self.tensegrity_inclines = _numbers(f"{where}.tensegrity_inclines",
                                            self.tensegrity_inclines, -30, 30)
        n = len(self.ant_directions) + len(self.ant_velocities) + len(self.tensegrity_inclines)
        if self.enabled and n < 3:
            raise ReproduceConfigError(f"{where} needs at least 3 target tasks for a rank "
                                       f"correlation, got {n}")
        self.steps = _int(f"{where}.steps", self.steps, 1, allow_none=True)
        self.trajs_per_task = _int(f"{where}.trajs_per_task", self.trajs_per_task, 1,
                                   allow_none=True)
        if not isinstance(self.metrics, (list, tuple)) or not self.metrics:
            raise ReproduceConfigTypeError(f"{where}.metrics must be a non-empty list of "
                                           f"metric kinds ({', '.join(METRIC_KINDS)})")
        for k in self.metrics:
            _str(f"{where}.metrics entry", k, METRIC_KINDS)
        self.metrics = list(dict.fromkeys(self.metrics))
        self.metric_configs = _mapping(f"{where}.metric_configs", self.metric_configs)
        for k, cfg in self.metric_configs.items():
            _str(f"{where}.metric_configs key", k, METRIC_KINDS)
            try:
                make_metric(k, **_mapping(f"{where}.metric_configs.{k}", cfg))
            except (TypeError, ValueError) as exc:
                raise ReproduceConfigError(f"{where}.metric_configs.{k}: {exc}") from None
        self.bootstrap = _int(f"{where}.bootstrap", self.bootstrap, 0)
        if not (_is_num(self.ci) and 0 < self.ci < 1):
            raise ReproduceConfigError(f"{where}.ci must be a number in (0, 1), got {self.ci!r}")
        self.ci = float(self.ci)


@dataclass
class InclineSection:
    """The tensegrity incline study (transfer matrix vs AEDist matrix, clusters)."""

    enabled: bool = True
    """Run this part."""
    inclines: list = field(default_factory=lambda: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0])
    """The incline sweep in degrees (at least 2, in [-30, 30])."""
    eval_steps: int = 1
    """VPG steps of expert_a on incline b for the transfer matrix (0: zero-shot only)."""
    trajs_per_task: int = 10
    """Trajectories per (a, b) pair and step."""
    horizon: Optional[int] = None
    """Episode length; null: the tensegrity expert config's horizon."""
    train_episodes: int = 8
    """Expert episodes per incline the AEDist matrix's metrics train on."""
    eval_episodes: int = 4
    """Independent expert episodes per incline that the AEDist matrix scores."""
    metric: str = "ae"
    """Distance metric kind of the AEDist matrix."""
    metric_config: dict = field(default_factory=dict)
    """Its hyperparameters ('ae' defaults to aedist.algorithm1.metric_config)."""
    n_clusters: int = 2
    """Clusters cut from the hierarchical clustering of each matrix."""

    def validate(self, where: str) -> None:
        """Check every field."""
        from aedist_ros.metric import make_metric
        self.enabled = _bool(f"{where}.enabled", self.enabled)
        self.inclines = _numbers(f"{where}.inclines", self.inclines, -30, 30, min_len=2)
        if len(set(self.inclines)) != len(self.inclines):
            raise ReproduceConfigError(f"{where}.inclines has repeats: {self.inclines}")
        self.eval_steps = _int(f"{where}.eval_steps", self.eval_steps, 0)
        self.trajs_per_task = _int(f"{where}.trajs_per_task", self.trajs_per_task, 1)
        self.horizon = _int(f"{where}.horizon", self.horizon, 1, allow_none=True)
        self.train_episodes = _int(f"{where}.train_episodes", self.train_episodes, 1)
        self.eval_episodes = _int(f"{where}.eval_episodes", self.eval_episodes, 1)
        self.metric = _str(f"{where}.metric", self.metric, METRIC_KINDS)
        self.metric_config = _mapping(f"{where}.metric_config", self.metric_config)
        try:
            make_metric(self.metric, **self.metric_config)
        except (TypeError, ValueError) as exc:
            raise ReproduceConfigError(f"{where}.metric_config: {exc}") from None
        self.n_clusters = _int(f"{where}.n_clusters", self.n_clusters, 1)
        if self.n_clusters > len(self.inclines):
            raise ReproduceConfigError(f"{where}.n_clusters ({self.n_clusters}) exceeds the "
                                       f"number of inclines ({len(self.inclines)})")


@dataclass
class BagsSection:
    """Recording the rollouts behind each result as rosbag2 (MCAP) bags."""

    enabled: bool = True
    """Write the bags."""
    learner_steps: str = "ends"
    """Fine-tuning rollouts recorded per learner: 'ends' (step 0 and step K), 'all' (every
    step; large) or 'none' (only D and D_i)."""
    trajs_per_batch: Optional[int] = None
    """At most this many trajectories of every recorded batch (the first ones); null: all."""

    def validate(self, where: str) -> None:
        """Check every field."""
        self.enabled = _bool(f"{where}.enabled", self.enabled)
        self.learner_steps = _str(f"{where}.learner_steps", self.learner_steps, LEARNER_STEPS)
        self.trajs_per_batch = _int(f"{where}.trajs_per_batch", self.trajs_per_batch, 1,
                                    allow_none=True)


#: top-level section name -> dataclass
SECTIONS = OrderedDict([
    ("ant", MetaSection), ("tensegrity", MetaSection), ("experts", ExpertsSection),
    ("transfer", TransferSection), ("aedist", AEDistSection), ("guided", GuidedSection),
    ("many_tasks", ManyTasksSection), ("incline_study", InclineSection),
    ("bags", BagsSection)])


@dataclass
class ReproduceConfig:
    """Every setting of a reproduce run (sections documented in their dataclasses)."""

    preset: str = ""
    """Name of the preset (informational)."""
    description: str = ""
    """Free text (informational)."""
    smoke: bool = False
    """A smoke configuration: tiny budgets whose numbers are NOT evidence (REPORT.md says so
    in its first lines)."""
    expected_wall_time: str = ""
    """Expected wall time of the whole run, as documented for the preset (informational)."""
    seeds: list = field(default_factory=lambda: [0])
    """Study seeds; the first drives parts 1-3, every seed the beyond-the-paper parts. Seed i
    uses the i-th ``--checkpoint`` when given, otherwise trains its own meta-policy."""
    parts: list = field(default_factory=lambda: list(PARTS))
    """Parts to run (vanilla, guided_ae, guided_maml, many_tasks, incline_study)."""
    torch_threads: int = 1
    """torch.set_num_threads for the whole run."""
    ant: MetaSection = field(default_factory=MetaSection)
    """The Ant meta-policy (ant_direction MAML)."""
    tensegrity: MetaSection = field(default_factory=lambda: MetaSection(
        preset="tensegrity_incline"))
    """The tensegrity meta-policy (tensegrity_incline MAML), for the many-task study."""
    experts: ExpertsSection = field(default_factory=ExpertsSection)
    """Per-task experts."""
    transfer: TransferSection = field(default_factory=TransferSection)
    """Learning curves with and without transfer."""
    aedist: AEDistSection = field(default_factory=AEDistSection)
    """Vanilla AEDist and shared AE settings."""
    guided: GuidedSection = field(default_factory=GuidedSection)
    """Algorithm 1 training runs."""
    many_tasks: ManyTasksSection = field(default_factory=ManyTasksSection)
    """The many-task correlation study."""
    incline_study: InclineSection = field(default_factory=InclineSection)
    """The tensegrity incline study."""
    bags: BagsSection = field(default_factory=BagsSection)
    """Bag recording."""

    def validate(self) -> "ReproduceConfig":
        """Check every field of every section (ReproduceConfigError says what is allowed)."""
        self.preset = _str("preset", self.preset)
        self.description = _str("description", self.description)
        self.smoke = _bool("smoke", self.smoke)
        self.expected_wall_time = _str("expected_wall_time", self.expected_wall_time)
        if not isinstance(self.seeds, (list, tuple)) or not self.seeds:
            raise ReproduceConfigTypeError(f"seeds must be a non-empty list of integers >= 0, "
                                           f"got {self.seeds!r}")
        self.seeds = [_int("seeds entry", s, 0) for s in self.seeds]
        if len(set(self.seeds)) != len(self.seeds):
            raise ReproduceConfigError(f"seeds has repeats: {self.seeds}")
        if not isinstance(self.parts, (list, tuple)) or not self.parts:
            raise ReproduceConfigTypeError(f"parts must be a non-empty list of "
                                           f"{', '.join(PARTS)}, got {self.parts!r}")
        for p in self.parts:
            _str("parts entry", p, PARTS)
        self.parts = [p for p in PARTS if p in self.parts]
        self.torch_threads = _int("torch_threads", self.torch_threads, 1)
        self.ant.validate("ant", "ant_direction")
        self.tensegrity.validate("tensegrity", "tensegrity_incline")
        self.experts.validate("experts")
        self.transfer.validate("transfer")
        self.aedist.validate("aedist")
        self.guided.validate("guided", self.aedist.algorithm1)
        self.many_tasks.validate("many_tasks")
        self.incline_study.validate("incline_study")
        self.bags.validate("bags")
        return self

    def to_dict(self) -> dict:
        """Plain JSON/YAML-friendly dict."""
        return _jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ReproduceConfig":
        """Build and validate; unknown sections or keys raise ReproduceConfigError."""
        if not isinstance(data, Mapping):
            raise ReproduceConfigTypeError(f"a reproduce config must be a mapping, got "
                                           f"{type(data).__name__}")
        allowed = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(map(str, data)) - set(allowed))
        if unknown:
            raise ReproduceConfigError(f"unknown reproduce config key(s) {unknown}; allowed: "
                                       f"{', '.join(allowed)}")
        kwargs = {}
        for k, v in data.items():
            if k in SECTIONS:
                sec_cls = SECTIONS[k]
                v = _mapping(k, v)
                sec_allowed = [f.name for f in dataclasses.fields(sec_cls)]
                bad = sorted(set(v) - set(sec_allowed))
                if bad:
                    raise ReproduceConfigError(f"unknown key(s) {bad} in section {k!r}; "
                                               f"allowed: {', '.join(sec_allowed)}")
                base = cls().__getattribute__(k)
                v = dataclasses.replace(base, **v)
            kwargs[k] = v
        return cls(**kwargs).validate()


def _jsonable(v: Any) -> Any:
    """Recursively: tuples -> lists, numpy scalars -> Python, non-finite floats -> None."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def a1_config(shared: Mapping[str, Any], extra: Mapping[str, Any], mode: str, seed: int,
              where: str = "algorithm1"):
    """Algorithm1Config of ``mode`` from the shared and extra overrides and ``seed``."""
    from aedist_ros.learn.algorithm1 import load_algorithm1_config
    from aedist_ros.learn.config import ConfigError
    try:
        return load_algorithm1_config(None, {**dict(shared), **dict(extra), "seed": int(seed)},
                                      mode=mode)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ReproduceConfigError(f"{where}: {exc}") from None


def preset_dirs() -> list[Path]:
    """Directories searched for reproduce presets: the source tree's ``params/reproduce``, then
    the installed package share directory (ROS 2 ament index), when present."""
    dirs = [Path(__file__).resolve().parents[2] / "params" / "reproduce"]
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory("aedist_ros")) / "params" / "reproduce")
    except Exception:  # noqa: BLE001 - not installed / no ament index: source tree only
        pass
    return [d for d in dirs if d.is_dir()]


def available_presets() -> list[str]:
    """Names of the reproduce presets found in :func:`preset_dirs`."""
    return sorted({p.stem for d in preset_dirs() for p in d.glob("*.yaml")})


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """``data`` with dotted overrides applied (``transfer.steps``, ``ant.overrides.horizon``)."""
    out = json.loads(json.dumps(dict(data), default=str))
    for key, value in (overrides or {}).items():
        parts = str(key).split(".")
        if not all(parts):
            raise ReproduceConfigError(f"override key {key!r} is not a dotted name such as "
                                       "'transfer.steps'")
        node = out
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            if not isinstance(nxt, dict):
                raise ReproduceConfigError(f"override {key!r}: {p!r} is not a section")
            node = nxt
        node[parts[-1]] = value
    return out


def load_reproduce_config(name_or_path: Union[str, os.PathLike],
                          overrides: Optional[Mapping[str, Any]] = None) -> ReproduceConfig:
    """Load a preset (a name in ``params/reproduce`` or a YAML path), apply dotted
    ``overrides`` and validate. Unknown presets, sections and keys raise
    :class:`ReproduceConfigError`; a missing YAML path raises FileNotFoundError."""
    s = str(name_or_path)
    if s.endswith((".yaml", ".yml")) or "/" in s or os.sep in s:
        path = Path(s)
        if not path.is_file():
            raise FileNotFoundError(f"reproduce preset file {s!r} does not exist")
    else:
        cands = [d / f"{s}.yaml" for d in preset_dirs() if (d / f"{s}.yaml").is_file()]
        if not cands:
            raise ReproduceConfigError(f"unknown reproduce preset {s!r}; available: "
                                       f"{', '.join(available_presets()) or '(none)'} (or a "
                                       "YAML path)")
        path = cands[0]
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ReproduceConfigError(f"reproduce preset {str(path)!r} is not valid YAML: "
                                   f"{exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ReproduceConfigError(f"reproduce preset {str(path)!r} must be a mapping of "
                                   f"sections, got {type(data).__name__}")
    data = dict(data)
    data.setdefault("preset", path.stem)
    try:
        return ReproduceConfig.from_dict(apply_overrides(data, overrides or {}))
    except ReproduceConfigError as exc:
        raise type(exc)(f"preset {str(path)!r}: {exc}") from None


# =============================================================================== helpers
def derive_seed(seed: int, *labels: Any) -> int:
    """Independent 31-bit seed for one purpose (see sanity.derive_seed)."""
    from aedist_ros.experiments.sanity import derive_seed as _derive
    return _derive(int(seed), *labels)


def _fmt_num(v: float) -> str:
    return f"{float(v):g}".replace("-", "m").replace(".", "p").replace("+", "")


def task_id(task: Any) -> str:
    """A codec task id (letter, then letters, digits, '_') naming ``task`` in bags."""
    fam, p = task.family, task.p
    if fam == "ant_direction":
        return "dir_p1" if float(p["direction"]) > 0 else "dir_m1"
    if fam == "ant_velocity":
        return f"vel_{_fmt_num(p['velocity'])}"
    if fam == "ant_goal":
        gx, gy = p["goal"]
        return f"goal_{_fmt_num(gx)}_{_fmt_num(gy)}"
    if fam == "tensegrity_incline":
        head = float(p.get("heading", 0.0))
        tail = f"_h{_fmt_num(head)}" if head else ""
        return f"incline_{_fmt_num(p['incline'])}{tail}"
    if fam == "point_goal":
        gx, gy = p["goal"]
        return f"pgoal_{_fmt_num(gx)}_{_fmt_num(gy)}"
    return "task"  # pragma: no cover - every family is listed above


def _label(task: Any) -> str:
    """Short human label of a target task for tables and plots."""
    fam, p = task.family, task.p
    if fam == "ant_direction":
        return "forward (+1)" if float(p["direction"]) > 0 else "backward (-1)"
    if fam == "ant_velocity":
        return f"velocity {float(p['velocity']):g}"
    if fam == "tensegrity_incline":
        return f"incline {float(p['incline']):g}"
    return task.name


class TapSampler:
    """A :class:`~aedist_ros.learn.sampler.BatchSampler` stand-in that counts env steps and,
    while recording, keeps every batch it samples (``adaptation_returns`` and
    ``vanilla_aedist`` only call ``sample``, ``sample_tasks`` and ``obs_names``). The random
    stream is the wrapped sampler's: set ``tap.inner.rng``."""

    def __init__(self, inner: Any, counter: Callable[[int], None]) -> None:
        self.inner = inner
        self._counter = counter
        self._calls: Optional[list] = None
        self._keep: Optional[set] = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["inner"], name)

    def sample(self, policy: Any, tasks: Sequence[Any], params: Any = None,
               deterministic: bool = False) -> list:
        """Sample like the wrapped sampler; count and (when recording) keep the batches."""
        from aedist_ros.learn.sampler import total_steps
        eps = self.inner.sample(policy, tasks, params=params, deterministic=deterministic)
        self._counter(total_steps(eps))
        if self._calls is not None:
            keep = self._keep is None or len(self._calls) in self._keep
            self._calls.append(eps if keep else None)
        return eps

    def record(self, keep: Optional[Sequence[int]] = None) -> None:
        """Start keeping sampled batches (only of the sample calls numbered in ``keep``,
        counting from 0, when given; the others are kept as None)."""
        self._calls = []
        self._keep = None if keep is None else set(int(k) for k in keep)

    def stop(self) -> list:
        """Stop recording; the batches of every sample call since :meth:`record`."""
        calls, self._calls = self._calls or [], None
        return calls


class _LastRollouts:
    """Trainer hook keeping the last meta-iteration's pre- and post-adaptation batches."""

    def __init__(self) -> None:
        from aedist_ros.learn.hooks import MetaHook
        self.hook = type("LastRolloutsHook", (MetaHook,), {
            "on_iteration_end": lambda _s, it, tasks, train, valid, stats:
                self._keep(train, valid)})()
        self.train: list = []
        self.valid: list = []

    def _keep(self, train: Sequence[Any], valid: Sequence[Any]) -> None:
        self.train, self.valid = list(train), list(valid)


# =============================================================================== bags
class BagRecorder:
    """Transitions of episode batches into one rosbag2 (MCAP) bag, codec layout.

    Every valid step of a batch becomes one ``std_msgs/msg/Float64MultiArray`` on
    ``/aedist/transition`` whose label carries the task id and the policy tag (``meta`` for
    meta-policy rollouts, ``adapted`` for fine-tuned ones, ``random`` for the learner without
    transfer, ``expert`` for expert rollouts). Episode numbers count up per task id, so every
    episode of a task id is distinct; log times advance by the control period. CDR bytes come
    from ``rclpy.serialization.serialize_message`` (imported here, lazily).
    """

    def __init__(self, bag_dir: Path, dt: float = 0.05,
                 trajs_per_batch: Optional[int] = None) -> None:
        from aedist_ros.bag.qos import QosProfile
        from aedist_ros.bag.writer import BagWriter
        from aedist_ros.ros import topics as T
        self.path = Path(bag_dir)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = BagWriter(self.path)
        self.topic = T.TRANSITION
        rel, dur, depth = T.QOS["reliable_deep"]
        self.writer.add_topic(self.topic, T.F64_ARRAY,
                              [QosProfile(depth=depth, reliability=rel, durability=dur)])
        self.dt = float(dt)
        self.trajs_per_batch = trajs_per_batch
        self._episodes: dict[str, int] = {}
        self._t_ns = 1_000_000_000
        self.count = 0
        self.task_ids: "OrderedDict[str, int]" = OrderedDict()

    def add(self, tid: str, batch: Any, policy: str) -> None:
        """Write the valid transitions of one EpisodeBatch (at most ``trajs_per_batch`` of its
        trajectories) under task id ``tid``."""
        from rclpy.serialization import serialize_message
        from aedist_ros.ros import codec
        tr = batch.to_transitions()
        valid = batch.mask.numpy().T > 0.5
        done = batch.terminated.numpy().T[valid]
        base = self._episodes.get(tid, 0)
        n_eps = int(batch.batch_size)
        rows = np.arange(len(tr["step"]))
        if self.trajs_per_batch is not None and n_eps > self.trajs_per_batch:
            n_eps = int(self.trajs_per_batch)
            rows = rows[tr["episode"] < n_eps]
        msg = None
        for i in rows:
            t = codec.Transition(task=tid, episode=base + int(tr["episode"][i]),
                                 step=int(tr["step"][i]),
                                 sim_time=float(tr["step"][i]) * self.dt,
                                 reward=float(tr["reward"][i]), done=bool(done[i]),
                                 s=tr["s"][i], a=tr["a"][i], s_next=tr["s_next"][i],
                                 policy=policy)
            label, data = codec.encode_transition(t)
            msg = codec.to_msg(label, data, msg)
            self.writer.write(self.topic, serialize_message(msg), self._t_ns)
            self._t_ns += int(self.dt * 1e9)
        self._episodes[tid] = base + n_eps
        self.count += len(rows)
        self.task_ids[tid] = self.task_ids.get(tid, 0) + len(rows)

    def close(self) -> dict:
        """Finish the bag; its summary (path, messages, task ids)."""
        self.writer.close()
        size = sum(p.stat().st_size for p in self.path.glob("*") if p.is_file())
        return {"path": str(self.path), "messages": int(self.count), "bytes": int(size),
                "task_ids": dict(self.task_ids)}


# =============================================================================== statistics
def spearman_bootstrap(x: Sequence[Any], y: Sequence[Any], n_boot: int, seed: int,
                       ci: float = 0.95) -> dict:
    """Spearman's rho of ``x`` and ``y`` (pairs with a None dropped) with a bootstrap
    percentile interval over the pairs (``n_boot`` resamples with replacement, seeded).

    Returns ``{rho, p_value, low, high, n, n_boot_valid}``; rho is None with fewer than 3
    pairs or constant data; resamples whose ranks are constant are skipped (counted out of
    ``n_boot_valid``). The resampled rho is the Pearson correlation of the average ranks,
    exactly what ``scipy.stats.spearmanr`` computes.
    """
    from scipy.stats import rankdata, spearmanr
    pairs = [(float(a), float(b)) for a, b in zip(x, y)
             if a is not None and b is not None and math.isfinite(float(a))
             and math.isfinite(float(b))]
    out = {"rho": None, "p_value": None, "low": None, "high": None, "n": len(pairs),
           "n_boot_valid": 0}
    if len(pairs) < 3:
        return out
    xa = np.array([p[0] for p in pairs])
    ya = np.array([p[1] for p in pairs])
    if np.ptp(xa) == 0 or np.ptp(ya) == 0:
        return out
    res = spearmanr(xa, ya)
    out["rho"] = float(res.statistic)
    out["p_value"] = float(res.pvalue) if np.isfinite(res.pvalue) else None
    if n_boot > 0:
        from aedist_ros.seeding import make_rng
        rng = make_rng(seed)
        idx = rng.integers(0, len(xa), size=(int(n_boot), len(xa)))
        rx = rankdata(xa[idx], axis=1)
        ry = rankdata(ya[idx], axis=1)
        rx -= rx.mean(axis=1, keepdims=True)
        ry -= ry.mean(axis=1, keepdims=True)
        den = np.sqrt((rx ** 2).sum(1) * (ry ** 2).sum(1))
        ok = den > 0
        rho = (rx * ry).sum(1)[ok] / den[ok]
        out["n_boot_valid"] = int(ok.sum())
        if rho.size:
            a = (1.0 - ci) / 2.0
            out["low"], out["high"] = (float(np.quantile(rho, a)),
                                       float(np.quantile(rho, 1.0 - a)))
    return out


def _verdict(c: Mapping[str, Any], sign: int) -> str:
    """Whether a correlation supports the seed's hypothesis (its sign ``sign``)."""
    if c.get("rho") is None:
        return "undefined"
    lo, hi = c.get("low"), c.get("high")
    if lo is not None and hi is not None:
        if (sign < 0 and hi < 0) or (sign > 0 and lo > 0):
            return "supports"
        if (sign < 0 and lo > 0) or (sign > 0 and hi < 0):
            return "contradicts"
    return "inconclusive"


# =============================================================================== plots
def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_transfer_curves(tables: Mapping[str, Any], path: Path, title: str) -> str:
    """Learning curves with (solid) and without (dashed) transfer, one colour per task."""
    fig = _figure(7.0, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    colours = ["#c2185b", "#f9a825", "#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00"]
    for i, row in enumerate(tables["rows"]):
        c = colours[i % len(colours)]
        w, wo = row["curve_with"], row["curve_without"]
        ae = row["aedist"]
        tag = f"AEDist {ae:.3g}" if ae is not None else "AEDist n/a"
        ax.plot(w["x"], w["y"], "-o", color=c, ms=3, label=f"{row['label']}: transfer ({tag})")
        ax.plot(wo["x"], wo["y"], "--", color=c, alpha=0.7,
                label=f"{row['label']}: no transfer (random init)")
    ax.set_xlabel("fine-tuning step (VPG, fresh rollouts each)")
    ax.set_ylabel("mean return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.fspath(path), format="png")
    return str(path)


def plot_guided_curves(runs: Mapping[str, Sequence[Mapping[str, Any]]], modes: Sequence[str],
                       path: Path, title: str) -> str:
    """One-shot (1-step) post-adaptation return against meta-iteration."""
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    colours = {"vanilla": "#1565c0", "aedist_guided_maml": "#2e7d32", "mutual": "#2e7d32",
               "guided_ae": "#6a1b9a"}
    for m in modes:
        rows = runs.get(m) or []
        ax.plot([r["iteration"] for r in rows], [r["post_return"] for r in rows], "-o", ms=2,
                color=colours.get(m, None), label=m)
    ax.set_xlabel("meta-iteration")
    ax.set_ylabel("mean 1-step post-adaptation return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.fspath(path), format="png")
    return str(path)


def plot_scatter(groups: Mapping[str, Any], kind: str, metric: str, path: Path) -> str:
    """Seed-averaged ``kind`` distance against ``metric``, one marker per task."""
    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for (name, g), mk in zip(groups.items(), "os^v"):
        xs = g["mean"]["distance"].get(kind, [])
        ys = g["mean"]["transfer"].get(metric, [])
        pts = [(a, b) for a, b in zip(xs, ys) if a is not None and b is not None]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=mk, label=name)
            for (a, b), lab in zip(pts, g["labels"]):
                ax.annotate(lab, (a, b), fontsize=6)
    ax.set_xlabel(f"{kind} distance (meta-policy -> task, seed mean)")
    ax.set_ylabel(f"{metric} (seed mean)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.fspath(path), format="png")
    return str(path)


# =============================================================================== the run
@dataclass
class MetaPolicy:
    """A meta-policy and where it came from."""

    policy: Any
    config: Any
    """Its MAMLConfig."""
    source: str
    """'trained here (<run dir>)' or 'checkpoint <path>'."""
    history: Optional[list] = None
    """Curve rows of its training run (when known)."""
    env_steps: int = 0
    """Environment steps spent training it in this run (0 for a checkpoint)."""
    checkpoint: Optional[str] = None
    earlier: Optional[dict] = None
    """For a checkpoint: its training run's env steps and wall seconds up to the checkpoint
    (from the run's curve.json), None when unknown."""


class Run:
    """State of one reproduce run (caches, budgets, bags, timings)."""

    def __init__(self, config: ReproduceConfig, out: Path, work: Path,
                 checkpoints: Sequence[str] = (), tensegrity_checkpoints: Sequence[str] = (),
                 experts_dir: Optional[str] = None, progress: bool = True,
                 command: str = "") -> None:
        self.cfg = config
        self.out = Path(out)
        self.work = Path(work)
        self.checkpoints = list(checkpoints)
        self.tensegrity_checkpoints = list(tensegrity_checkpoints)
        self.experts_dir = Path(experts_dir or config.experts.cache or self.work / "experts")
        self.progress = progress
        self.command = command
        self.section = "setup"
        self._t0 = time.perf_counter()
        self.env_steps: "OrderedDict[str, int]" = OrderedDict()
        self.wall: "OrderedDict[str, float]" = OrderedDict()
        self.bags: list = []
        self.notes: list = []
        self._metas: dict = {}
        self._libraries: dict = {}
        self.used_experts: dict = {}
        """family -> {expert task name: {trained_here, training_env_steps}} of every expert
        this run used (with resume: also those of the kept parts)."""
        self.reused_meta_policies: dict = {}
        """Budget rows of the meta-policies of parts kept from an earlier run (resume)."""

    # -- bookkeeping -------------------------------------------------------------------------
    def log(self, msg: str) -> None:
        """A progress line on stderr."""
        if self.progress:
            t = time.perf_counter() - self._t0
            print(f"reproduce: {t:7.1f}s [{self.section}] {msg}", file=sys.stderr, flush=True)

    def count(self, n: int) -> None:
        """Add ``n`` environment steps to the current section's budget."""
        self.env_steps[self.section] = self.env_steps.get(self.section, 0) + int(n)

    def rel(self, p: Union[str, Path]) -> str:
        """``p`` relative to the output directory when inside it."""
        p = Path(p)
        try:
            return str(p.resolve().relative_to(self.out.resolve()))
        except ValueError:
            return str(p)

    def tap(self, family: str, meta_cfg: Any, trajs: int, horizon: int) -> TapSampler:
        """A counting sampler of ``family`` with the meta-policy's sampler settings."""
        from aedist_ros.learn.sampler import BatchSampler
        inner = BatchSampler(family, int(trajs), int(horizon), meta_cfg.env_kwargs,
                             gamma=meta_cfg.gamma, gae_lambda=meta_cfg.gae_lambda,
                             baseline_reg=meta_cfg.baseline_reg,
                             normalize_advantages=meta_cfg.normalize_advantages,
                             max_envs=meta_cfg.max_envs)
        return TapSampler(inner, self.count)

    # -- meta-policies -----------------------------------------------------------------------
    def meta(self, group: str, seed_index: int) -> MetaPolicy:
        """The meta-policy of ``group`` ('ant' or 'tensegrity') for study seed number
        ``seed_index``: the seed_index-th checkpoint when given, else trained here."""
        key = (group, seed_index)
        if key in self._metas:
            return self._metas[key]
        seed = self.cfg.seeds[seed_index]
        ckpts = self.checkpoints if group == "ant" else self.tensegrity_checkpoints
        section = self.cfg.ant if group == "ant" else self.cfg.tensegrity
        family = "ant_direction" if group == "ant" else "tensegrity_incline"
        if seed_index < len(ckpts):
            mp = load_meta_checkpoint(ckpts[seed_index], family)
            self.log(f"{group} meta-policy (seed {seed}) from {mp.source}")
        else:
            cfg = section.maml_config(seed, group)
            run_dir = self.work / "runs" / f"{group}_vanilla_s{seed}"
            self.log(f"training the {group} meta-policy: MAML on {cfg.family}, "
                     f"{cfg.num_iterations} iterations, seed {seed}")
            mp = train_meta(cfg, run_dir, self)
        self._metas[key] = mp
        return mp

    # -- experts -----------------------------------------------------------------------------
    def library(self, family: str):
        """The expert library of ``family`` (trains missing experts into the cache)."""
        if family not in self._libraries:
            from aedist_ros.learn.experts import ExpertLibrary
            cfg = self.cfg.experts.expert_config(family)
            self._libraries[family] = ExpertLibrary(family, self.experts_dir, cfg,
                                                    train_missing=True)
        return self._libraries[family]

    def _ensure_expert(self, family: str, task: Any) -> None:
        lib = self.library(family)
        target = lib.resolve(task)
        used = self.used_experts.setdefault(family, OrderedDict())
        if used.get(target.name, {}).get("cache") == self.rel(lib.root):
            return
        cached = lib.is_cached(task)
        lib.get(task)
        steps = int((lib.training_info(task).get("env_steps") or [0])[-1])
        used[target.name] = {"trained_here": not cached, "training_env_steps": steps,
                             "cache": self.rel(lib.root)}
        if not cached:
            self.count(steps)
            self.log(f"trained expert {target.name} ({lib.config.iterations} TRPO iterations)")

    def expert_params(self, family: str, task: Any):
        """The expert policy and parameters serving ``task``."""
        self._ensure_expert(family, task)
        lib = self.library(family)
        return lib.get(task), lib.params(task)

    def expert_return(self, family: str, horizon: Optional[int] = None
                      ) -> Callable[[Any], float]:
        """``task -> R_expert(task)`` (experts trained on first use). A note is added when the
        experts' evaluation horizon differs from ``horizon`` (the returns compared with)."""
        h = self.library(family).config.horizon
        if horizon is not None and h != horizon:
            self.notes.append(f"{family} experts measure R_expert with horizon {h}, the MAML "
                              f"runs with horizon {horizon}: t = R_expert - R_adapted mixes "
                              "episode lengths")

        def fn(task: Any) -> float:
            self._ensure_expert(family, task)
            info = self.library(family).expert_return_info(task)
            return float(info.mean)
        return fn

    def expert_info(self, family: str) -> dict:
        """What the report says about the experts of ``family``: their config and every
        expert used, with the env steps its training took (in this run or earlier, cached)."""
        lib = self.library(family)
        c = lib.config
        used = {k: v for k, v in self.used_experts.get(family, {}).items()
                if v.get("cache") == self.rel(lib.root)}
        return {"family": family, "config_hash": lib.config_hash, "iterations": c.iterations,
                "trajs_per_task": c.trajs_per_task, "horizon": c.horizon,
                "hidden_sizes": list(c.hidden_sizes), "lookup": c.lookup,
                "cache": self.rel(lib.root), "proxy": bool(self.cfg.smoke),
                "used": used, "n_used": len(used),
                "n_trained_here": sum(1 for v in used.values() if v["trained_here"]),
                "training_env_steps_used": int(sum(v["training_env_steps"]
                                                   for v in used.values()))}

    # -- bags --------------------------------------------------------------------------------
    def bag(self, name: str, dt: float = 0.05) -> Optional[BagRecorder]:
        """A new bag ``<work>/bags/<name>`` (None when bags are off)."""
        if not self.cfg.bags.enabled:
            return None
        path = self.work / "bags" / name
        if path.exists():
            import shutil
            shutil.rmtree(path)
        return BagRecorder(path, dt, self.cfg.bags.trajs_per_batch)

    def close_bag(self, rec: Optional[BagRecorder], section: str, source: str = "meta"
                  ) -> None:
        """Finish ``rec`` and list it in the report with its score_bag command."""
        if rec is None:
            return
        info = rec.close()
        info["section"] = section
        info["path"] = self.rel(info["path"])
        src = "" if source == "meta" else f" --source {source}"
        info["score_bag"] = f"python -m aedist_ros.tools.score_bag {info['path']}{src}"
        self.bags.append(info)

    def close(self) -> None:
        """Close every expert library's environments."""
        for lib in self._libraries.values():
            lib.close()


def load_meta_checkpoint(path: Union[str, os.PathLike], family: str) -> MetaPolicy:
    """A ``train_maml`` checkpoint as a :class:`MetaPolicy` (its run's curve when present)."""
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    from aedist_ros.learn.config import MAMLConfig
    ckpt = load_checkpoint(path)
    cfg = ckpt.typed_config()
    if not isinstance(cfg, MAMLConfig):
        raise CheckpointError(f"checkpoint {str(path)!r} is not a train_maml checkpoint")
    if cfg.family != family:
        raise ReproduceConfigError(f"checkpoint {str(path)!r} was trained on family "
                                   f"{cfg.family!r}; expected {family!r}")
    history = None
    curve = Path(path).resolve().parent.parent / "curve.json"
    if curve.is_file():
        try:
            rows = json.loads(curve.read_text())
            upto = int(ckpt.state.get("iteration", len(rows)))
            history = [r for r in rows if r.get("iteration", math.inf) < upto]
        except (json.JSONDecodeError, TypeError, ValueError):
            history = None
    earlier = None
    if history:
        last = history[-1]
        earlier = {"iterations": len(history), "env_steps": last.get("env_steps"),
                   "wall_s": last.get("wall_time")}
    return MetaPolicy(ckpt.make_policy(), cfg, f"checkpoint {path}", history, 0, str(path),
                      earlier)


#: file in a reproduce MAML run directory naming the training hooks the run was made with
RUN_TAG_FILE = "reproduce_run.json"
#: the tag of a run without hooks (also what a run directory without a tag file is taken for)
VANILLA_TAG = {"mode": "vanilla"}


def run_tag(mode: str = "vanilla", algorithm1: Optional[Mapping[str, Any]] = None) -> dict:
    """What a MAML run's hooks were: the Algorithm 1 mode and, for a guided mode, its full
    Algorithm1Config (the MAMLConfig alone does not tell a guided run from a vanilla one)."""
    if mode == "vanilla":
        return dict(VANILLA_TAG)
    return {"mode": mode, "algorithm1": _jsonable(dict(algorithm1 or {}))}


def read_run_tag(run_dir: Path) -> Optional[dict]:
    """The tag of ``run_dir`` (:func:`run_tag`); a directory without a tag file holds a plain
    (vanilla) run; None when the file is unreadable."""
    path = Path(run_dir) / RUN_TAG_FILE
    if not path.is_file():
        return dict(VANILLA_TAG)
    try:
        tag = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return tag if isinstance(tag, dict) else None


def write_run_tag(run_dir: Path, tag: Mapping[str, Any]) -> None:
    """Record ``tag`` in ``run_dir`` (before its first iteration, so a run interrupted at any
    point carries it)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / (RUN_TAG_FILE + ".tmp")
    tmp.write_text(json.dumps(_jsonable(dict(tag)), indent=1, sort_keys=True))
    os.replace(tmp, run_dir / RUN_TAG_FILE)


def _resumable(cfg: Any, run_dir: Path, tag: Optional[Mapping[str, Any]] = None) -> bool:
    """Whether ``run_dir`` holds a readable last checkpoint of ``cfg`` that ``cfg`` can
    continue: the same config but for the trainer's resumable fields, the same hooks
    (``tag``, :func:`run_tag`; default vanilla), and no more iterations done than ``cfg`` asks
    for (a longer run is never cut short and passed off as this one)."""
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    from aedist_ros.learn.config import ConfigError
    from aedist_ros.learn.train import unresumable_differences
    last = run_dir / "checkpoints" / "last.safetensors"
    if not last.is_file():
        return False
    want = _jsonable(dict(tag if tag is not None else VANILLA_TAG))
    if read_run_tag(run_dir) != want:
        return False
    try:
        ckpt = load_checkpoint(last)
        saved = ckpt.typed_config()
        done = int(ckpt.state.get("iteration", math.inf))
    except (CheckpointError, ConfigError, OSError, TypeError, ValueError, OverflowError):
        return False
    return not unresumable_differences(cfg, saved) and done <= cfg.num_iterations


def train_meta(cfg: Any, run_dir: Path, run: Optional[Run] = None, hooks: Sequence[Any] = (),
               tag: Optional[Mapping[str, Any]] = None) -> MetaPolicy:
    """Train a MAML run with ``hooks`` (described by ``tag``, :func:`run_tag`; default
    vanilla) into ``run_dir``.

    A ``run_dir`` whose last checkpoint (saved every iteration) ``cfg`` and ``tag`` may
    continue (see :func:`_resumable`) -- an interrupted or finished earlier ``reproduce`` with
    the same ``--work``, or scripts/reproduce_pretrain.py -- is resumed from it (a finished run
    is only loaded); anything else there is replaced. The budget counts the run's total
    environment steps, earlier sessions included. Hooks see only the iterations run now: a run
    resumed complete keeps no last-iteration rollouts. ``run`` None: no budget or log.
    """
    import shutil
    from aedist_ros.learn.train import Trainer
    tag = dict(tag if tag is not None else VANILLA_TAG)
    resume = _resumable(cfg, run_dir, tag)
    if not resume and run_dir.exists():
        shutil.rmtree(run_dir)
    if not resume:
        write_run_tag(run_dir, tag)
    trainer = Trainer(cfg, run_dir, hooks=list(hooks), resume=resume)
    rel = run.rel(run_dir) if run is not None else str(run_dir)
    source = f"trained here ({rel})"
    if resume:
        if run is not None:
            run.log(f"resuming {rel} at iteration {trainer.iteration} of {cfg.num_iterations}")
        source = f"trained here ({rel}, resumed at iteration {trainer.iteration})"
    trainer.train()
    if run is not None:
        run.count(trainer.env_steps)
    trainer.sampler.close()
    return MetaPolicy(trainer.policy, cfg, source,
                      [dict(r) for r in trainer.history], trainer.env_steps,
                      str(run_dir / "checkpoints" / "last.safetensors"))


# -- transfer curves ---------------------------------------------------------------------------
def transfer_block(run: Run, label: str, seed: int, meta: MetaPolicy, family: str,
                   tasks: Sequence[Any], steps: int, trajs: int, horizon: int,
                   with_oracle: bool = True) -> dict:
    """Learning curves of the meta-policy (with transfer), a random initialisation (without)
    and the experts (0 steps) on ``tasks`` of one family, with common random numbers.

    Returns ``{result: ProtocolResult, episodes: {method: [[EpisodeBatch per task] per
    step]}, dt}``; only the first and last steps' batches are kept unless the bags record
    every step (the others are None).
    """
    import torch
    from aedist_ros.learn.adapt import (MethodResult, ProtocolResult, adaptation_returns)
    from aedist_ros.learn.policy import GaussianMLPPolicy
    from aedist_ros.seeding import make_rng
    tc = run.cfg.transfer
    tasks = list(tasks)
    tap = run.tap(family, meta.config, trajs, horizon)
    rollout_seed = derive_seed(seed, label, "rollout")
    init_seed = derive_seed(seed, label, "random_init")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed)
        rnd = GaussianMLPPolicy(**meta.policy.spec()).to(meta.policy.dtype)
    keep = None if run.cfg.bags.learner_steps == "all" else [0, steps]
    methods: "OrderedDict[str, Any]" = OrderedDict()
    episodes: dict = {}
    try:
        for name, pol, src in (("maml", meta.policy, meta.source),
                               ("random", rnd, f"random init (torch seed {init_seed})")):
            tap.inner.rng = make_rng(rollout_seed)
            tap.record(keep)
            r, sd, st = adaptation_returns(pol, tap, tasks, steps, tc.step_sizes)
            episodes[name] = tap.stop()
            methods[name] = MethodResult(name, src, r, sd, st)
        if with_oracle:
            pols, params = zip(*[run.expert_params(family, t) for t in tasks])
            tap.inner.rng = make_rng(rollout_seed)
            tap.record()
            r, sd, st = adaptation_returns(pols[0], tap, tasks, 0, tc.step_sizes,
                                           params=list(params))
            episodes["oracle"] = tap.stop()
            lib = run.library(family)
            methods["oracle"] = MethodResult(
                "oracle", f"experts {run.rel(lib.root)}", r, sd, st,
                expert_tasks=[lib.resolve(t).name for t in tasks])
        dt = float(getattr(tap.inner.env, "dt", 0.05))
    finally:
        tap.inner.close()
    result = ProtocolResult(family=family, tasks=tasks, num_steps=steps,
                            trajs_per_task=trajs, horizon=horizon,
                            step_sizes=tuple(tc.step_sizes), seed=seed, methods=methods,
                            settings={"rollout_seed": rollout_seed, "random_init_seed": init_seed,
                                      "first_order_steps": True})
    return {"result": result, "episodes": episodes, "dt": dt}


def transfer_reports(run: Run, block: dict) -> list:
    """``compare`` of the with/without curves for every task of a transfer block, plus the
    seed's transfer loss (1-step and K-step) when the oracle row exists."""
    from aedist_ros.learn.transfer import compare
    res = block["result"]
    tc = run.cfg.transfer
    out = []
    for i, t in enumerate(res.tasks):
        cw = res.curve("maml", i)
        cwo = res.curve("random", i)
        k_end = tc.k_end if tc.k_end is None or tc.k_end <= len(cw) else len(cw)
        rep = compare(cw, cwo, k_end=k_end, ratio_rule=tc.ratio_rule)
        row = {"task": t.name, "task_id": task_id(t), "label": _label(t), "report": rep,
               "metrics": _jsonable(rep.to_dict()), "curve_with": cw.to_dict(),
               "curve_without": cwo.to_dict(), "expert_return": None, "transfer_loss_1": None,
               "transfer_loss_K": None}
        if "oracle" in res.methods:
            r_exp = float(res["oracle"].returns[0, i])
            m = res["maml"].returns[:, i]
            row["expert_return"] = r_exp
            row["transfer_loss_1"] = r_exp - float(m[min(1, len(m) - 1)])
            row["transfer_loss_K"] = r_exp - float(m[-1])
        out.append(row)
    return out


def _target_sets(run: Run, block: dict, tasks: Sequence[Any], obs_names: Sequence[str],
                 adapted_from: Optional[dict] = None) -> dict:
    """D_i per task name: the oracle's rollouts ('expert') or the meta-policy's after the K
    fine-tuning steps ('adapted', from ``adapted_from`` or ``block``)."""
    from aedist_ros.learn.algorithm1 import episodes_to_transitions
    meta = {"obs_names": list(obs_names)}
    if run.cfg.aedist.score_on == "expert":
        last = block["episodes"]["oracle"][-1]
    else:
        last = (adapted_from or block)["episodes"]["maml"][-1]
    return {t.name: episodes_to_transitions(e, t.name, meta) for t, e in zip(tasks, last)}


def _record_block(rec: Optional[BagRecorder], run: Run, block: dict) -> None:
    """Write a transfer block's rollouts (learner ends / all steps, expert D_i) to a bag."""
    if rec is None:
        return
    tasks = block["result"].tasks
    mode = run.cfg.bags.learner_steps
    for name, calls in block["episodes"].items():
        if name == "oracle":
            for t, e in zip(tasks, calls[0]):
                rec.add(task_id(t), e, "expert")
            continue
        if mode == "none":
            continue
        ks = range(len(calls)) if mode == "all" else sorted({0, len(calls) - 1})
        for k in ks:
            if calls[k] is None:
                continue
            tag = "random" if name == "random" else ("meta" if k == 0 else "adapted")
            for t, e in zip(tasks, calls[k]):
                rec.add(f"{name}_k{k}_{task_id(t)}", e, tag)


def vanilla_scores(run: Run, label: str, seed: int, meta: MetaPolicy,
                   targets: Sequence[Any], d_sets: Mapping[str, Any], kinds: Sequence[str],
                   metric_configs: Mapping[str, Any], rec: Optional[BagRecorder] = None
                   ) -> dict:
    """Section 2.4's distance from the meta-policy to every target, one metric kind at a time
    (:func:`vanilla_aedist`; every kind trains on the same D: same source tasks, same rollout
    stream). Returns ``{kind: VanillaAEDistResult}``."""
    from aedist_ros.learn.algorithm1 import vanilla_aedist
    from aedist_ros.metric import make_metric
    from aedist_ros.seeding import make_rng
    a1 = a1_config(run.cfg.aedist.algorithm1, {}, "vanilla", derive_seed(seed, label, "a1"))
    tap = run.tap(meta.config.family, meta.config, run.cfg.aedist.source_trajs_per_task,
                  meta.config.horizon)
    d_seed = derive_seed(seed, label, "D")
    out = {}
    try:
        for i, kind in enumerate(kinds):
            tap.inner.rng = make_rng(d_seed)
            if kind == "ae":
                metric = a1.build_metric()
            else:
                mc = dict(metric_configs.get(kind) or {})
                mc.setdefault("seed", int(a1.seed))
                metric = make_metric(kind, **mc)
            if i == 0:
                tap.record()
            res = vanilla_aedist(meta.policy, lambda t: d_sets[t.name], list(targets),
                                 config=a1, sampler=tap, metric=metric)
            if i == 0:
                calls = tap.stop()
                if rec is not None:
                    for e in (calls[0] if calls else []):
                        rec.add(f"meta_{task_id(e.task)}", e, "meta")
            out[kind] = res
    finally:
        tap.inner.close()
    return out


# -- parts 1 and 2: the tables -------------------------------------------------------------
def _table(run: Run, rows: list, aedist: Sequence[Optional[float]]) -> dict:
    """Table 1/3 rows (sorted by AEDist, lower first) and the Table 2/4 pair comparison."""
    from aedist_ros.learn.transfer import compare_pair
    for row, v in zip(rows, aedist):
        row["aedist"] = v
    order = sorted(range(len(rows)), key=lambda i: (rows[i]["aedist"] is None,
                                                    rows[i]["aedist"] or 0.0))
    rows = [rows[i] for i in order]
    pair = None
    if len(rows) == 2:
        a, b = rows[0]["report"], rows[1]["report"]
        pair = {"a": rows[0]["task"], "b": rows[1]["task"],
                "shift": _jsonable(compare_pair(a, b, ratio_rule="shift").to_dict()),
                "raw": _jsonable(compare_pair(a, b, ratio_rule="raw").to_dict())}
    public = [{k: v for k, v in r.items() if k != "report"} for r in rows]
    return {"rows": public, "pair": pair}


def part_tables(run: Run, mode: str) -> dict:
    """Part 1 (mode 'vanilla') or part 2 (mode 'guided_ae') on ant_direction +1 / -1."""
    from aedist_ros.learn.algorithm1 import make_hooks
    cfg = run.cfg
    seed = cfg.seeds[0]
    meta = run.meta("ant", 0)
    tasks = section_tasks(cfg, "tables")
    horizon = cfg.transfer.horizon or meta.config.horizon
    out: dict = {"seed": seed, "tasks": [t.name for t in tasks],
                 "experts": run.expert_info("ant_direction"),
                 "score_on": cfg.aedist.score_on, "steps": cfg.transfer.steps,
                 "trajs_per_task": cfg.transfer.trajs_per_task, "horizon": horizon}
    rec = run.bag(f"{mode}_s{seed}")
    base = run.__dict__.setdefault("_table_blocks", {})
    if mode == "vanilla" or "vanilla" not in base:
        if "vanilla" not in base:
            run.log("learning curves with / without transfer (meta-policy vs random init)")
            base["vanilla"] = transfer_block(run, "tables", seed, meta, "ant_direction", tasks,
                                             cfg.transfer.steps, cfg.transfer.trajs_per_task,
                                             horizon)
    vblock = base["vanilla"]
    if mode == "vanilla":
        out["meta_policy"] = {"source": meta.source, "iterations": meta.config.num_iterations,
                              "config": _jsonable(meta.config.to_dict()),
                              "training_env_steps": meta.env_steps}
        block = vblock
        obs_names = _obs_names("ant_direction", meta.config.env_kwargs)
        d_sets = _target_sets(run, block, tasks, obs_names)
        run.log("vanilla AEDist: AE on meta-policy rollouts D, scored on each D_i")
        res = vanilla_scores(run, "tables", seed, meta, tasks, d_sets, ["ae"], {}, rec)["ae"]
        aedist = res.values
        out["aedist_details"] = res.to_dict()
        out["n_source"] = res.n_source
    else:
        a1 = a1_config(cfg.aedist.algorithm1, cfg.guided.algorithm1, "guided_ae",
                       derive_seed(seed, "guided_ae", "a1"))
        mcfg = guided_maml_config(cfg, seed)
        hooks = make_hooks(a1, expert_return=run.expert_return("ant_direction",
                                                               mcfg.horizon))
        last = _LastRollouts()
        run.log(f"training MAML with guided_ae hooks ({mcfg.num_iterations} iterations)")
        gmeta = train_meta(mcfg, run.work / "runs" / f"ant_guided_ae_s{seed}", run,
                           hooks + [last.hook], run_tag("guided_ae", a1.to_dict()))
        run.__dict__.setdefault("_guided_runs", {})["guided_ae"] = gmeta
        same = _same_run_config(meta.config, mcfg) and \
            meta.config.num_iterations == mcfg.num_iterations and \
            _same_params(gmeta.policy, meta.policy)
        out["meta_policy"] = {"source": gmeta.source, "iterations": mcfg.num_iterations,
                              "identical_to_vanilla_meta_policy": same,
                              "training_env_steps": gmeta.env_steps,
                              "algorithm1": _jsonable(a1.to_dict())}
        if same:
            block = vblock
            out["notes"] = ["guided_ae leaves the meta-update untouched and its hook does not "
                            "touch the trainer's random streams, so with the same seed and "
                            "config its meta-policy is bitwise the vanilla one: the learning "
                            "curves are those of part 1; only the AE (and so AEDist) differs."]
        else:
            run.log("learning curves of the guided_ae meta-policy")
            block = transfer_block(run, "tables", seed, gmeta, "ant_direction", tasks,
                                   cfg.transfer.steps, cfg.transfer.trajs_per_task, horizon)
        obs_names = _obs_names("ant_direction", meta.config.env_kwargs)
        d_sets = _target_sets(run, block, tasks, obs_names)
        ae = hooks[0].metric
        results = [ae.score(d_sets[t.name]) for t in tasks]
        aedist = [r.value if r.ok else None for r in results]
        out["aedist_details"] = {"tasks": [t.name for t in tasks],
                                 "aedist": aedist, "results": [r.to_dict() for r in results]}
        hist = gmeta.history or []
        out["ae_training"] = [{"iteration": r.get("iteration"),
                               "a1_aedist_mean": r.get("a1_aedist_mean"),
                               "a1_t_mean": r.get("a1_t_mean"),
                               "a1_ae_train_loss": r.get("a1_ae_train_loss")} for r in hist]
        if rec is not None:
            for e in last.train:
                rec.add(f"guided_meta_{task_id(e.task)}", e, "meta")
            for e in last.valid:
                rec.add(f"guided_adapted_{task_id(e.task)}", e, "adapted")
    if rec is not None:
        _record_block(rec, run, block)
    out.update(_table(run, transfer_reports(run, block), aedist))
    run.close_bag(rec, mode)
    fig = run.out / ("fig2_vanilla_transfer.png" if mode == "vanilla"
                     else "fig3_guided_ae_transfer.png")
    title = ("Figure 2: transfer from the MAML meta-policy, vanilla AEDist" if mode == "vanilla"
             else "Figure 3: transfer from the MAML meta-policy, guided AEDist")
    out["figure"] = run.rel(plot_transfer_curves(out, fig, title))
    out["seed_comparison"] = seed_comparison(out, mode)
    return out


def _obs_names(family: str, env_kwargs: Optional[Mapping[str, Any]] = None) -> list:
    from aedist_ros.sim import make_env
    env = make_env(family, **dict(env_kwargs or {}))
    try:
        return list(env.obs_names)
    finally:
        env.close()


def _same_params(a: Any, b: Any) -> bool:
    import torch
    pa, pb = a.params(), b.params()
    return list(pa) == list(pb) and all(torch.equal(pa[k], pb[k]) for k in pa)


def seed_comparison(tab: Mapping[str, Any], mode: str) -> dict:
    """Our Table 1/2 (vanilla) or 3/4 (guided_ae) next to the seed's, with sign checks."""
    rows_key, pair_key = ("table1", "table2") if mode == "vanilla" else ("table3", "table4")
    seed_rows = SEED_TABLES[rows_key]["rows"]
    seed_pair = SEED_TABLES[pair_key]
    ours = []
    for r in tab["rows"]:
        m = r["metrics"]
        ours.append({"task": r["task"], "aedist": r["aedist"], "jumpstart": m["jumpstart"],
                     "asymptotic": m["asymptotic_performance"],
                     "total_reward": m["total_reward_with"],
                     "total_reward_difference": m["total_reward_difference"],
                     "transfer_ratio": m["transfer_ratio"]})
    checks = {}
    if len(ours) == 2:
        for key in ("jumpstart", "asymptotic", "total_reward"):
            s = seed_rows[0][key] > seed_rows[1][key]
            o = (ours[0][key] is not None and ours[1][key] is not None
                 and ours[0][key] > ours[1][key])
            checks[f"lower_aedist_task_has_higher_{key}"] = {
                "seed": s, "ours": bool(o), "agree": s == bool(o)}
    pair = tab.get("pair") or {}
    our_pair = None
    if pair:
        sh, raw = pair["shift"], pair["raw"]
        our_pair = {"jumpstart_delta": sh["jumpstart_delta"],
                    "asymptotic_delta": sh["asymptotic_delta"],
                    "total_reward_delta": sh["total_reward_delta"],
                    "transfer_ratio_shift": sh["transfer_ratio"],
                    "transfer_ratio_raw": raw["transfer_ratio"],
                    "ratio_note_raw": raw["ratio_note"]}
    return {"seed_rows_table": rows_key, "seed_pair_table": pair_key, "seed_rows": seed_rows,
            "seed_pair": seed_pair, "our_rows": ours, "our_pair": our_pair, "checks": checks}


# -- part 3: guided MAML curves ------------------------------------------------------------
_CURVE_KEYS = ("iteration", "env_steps", "pre_return", "post_return", "weight_mean",
               "a1_aedist_mean", "a1_t_mean", "wall_time")


def _rows(history: Optional[Sequence[Mapping[str, Any]]], n: int) -> list:
    return [{k: _jsonable(r.get(k)) for k in _CURVE_KEYS}
            for r in (history or []) if r.get("iteration", math.inf) < n]


def _curve_summary(rows: Sequence[Mapping[str, Any]]) -> dict:
    ys = [r["post_return"] for r in rows if r.get("post_return") is not None]
    if not ys:
        return {"n": 0}
    k = max(1, int(math.ceil(0.1 * len(ys))))
    x = np.arange(len(ys), dtype=float)
    area = float(np.sum(0.5 * (np.array(ys[1:]) + np.array(ys[:-1])) * np.diff(x))) \
        if len(ys) > 1 else float(ys[0])
    return {"n": len(ys), "first": float(ys[0]), "final_mean_last_10pct": float(np.mean(ys[-k:])),
            "best": float(np.max(ys)), "mean": float(np.mean(ys)), "area": area}


#: MAMLConfig fields that may differ between two runs whose curves are compared row by row
_COMPARABLE_EXEMPT = ("num_iterations", "checkpoint_interval", "eval_interval", "description",
                      "preset", "torch_threads", "max_envs")


def guided_maml_config(cfg: ReproduceConfig, seed: int):
    """MAMLConfig of the Algorithm 1 training runs: the preset's ``ant`` config (not a given
    checkpoint's, so the preset fixes their budget) with ``guided.iterations``."""
    base = cfg.ant.maml_config(seed, "ant")
    return base.replace(num_iterations=cfg.guided.iterations or base.num_iterations)


def _same_run_config(a: Any, b: Any) -> bool:
    da = {k: v for k, v in a.to_dict().items() if k not in _COMPARABLE_EXEMPT}
    db = {k: v for k, v in b.to_dict().items() if k not in _COMPARABLE_EXEMPT}
    return da == db


def part_guided_maml(run: Run) -> dict:
    """Part 3: vanilla vs aedist_guided_maml vs mutual, same config, seed and budget."""
    from aedist_ros.learn.algorithm1 import make_hooks
    cfg = run.cfg
    seed = cfg.seeds[0]
    meta = run.meta("ant", 0)
    mcfg = guided_maml_config(cfg, seed)
    n_it = mcfg.num_iterations
    runs: "OrderedDict[str, list]" = OrderedDict()
    sources = {}
    vanilla_rows = _rows(meta.history, n_it)
    if len(vanilla_rows) >= n_it and _same_run_config(meta.config, mcfg):
        runs["vanilla"] = vanilla_rows
        sources["vanilla"] = meta.source
    else:
        run.log(f"training a vanilla MAML baseline ({n_it} iterations)")
        vm = train_meta(mcfg, run.work / "runs" / f"ant_vanilla_{n_it}it_s{seed}", run)
        runs["vanilla"] = _rows(vm.history, n_it)
        sources["vanilla"] = vm.source
    rec = run.bag(f"guided_maml_s{seed}")
    a1s = {}
    for mode in ("aedist_guided_maml", "mutual"):
        a1 = a1_config(cfg.aedist.algorithm1, cfg.guided.algorithm1, mode,
                       derive_seed(seed, mode, "a1"))
        a1s[mode] = _jsonable(a1.to_dict())
        er = run.expert_return("ant_direction", mcfg.horizon) if a1.guides_ae else None
        hooks = make_hooks(a1, expert_return=er)
        last = _LastRollouts()
        run.log(f"training MAML with {mode} hooks ({n_it} iterations)")
        gm = train_meta(mcfg, run.work / "runs" / f"ant_{mode}_s{seed}", run,
                        hooks + [last.hook], run_tag(mode, a1.to_dict()))
        runs[mode] = _rows(gm.history, n_it)
        sources[mode] = gm.source
        if rec is not None:
            for e in last.train:
                rec.add(f"{mode}_meta_{task_id(e.task)}", e, "meta")
            for e in last.valid:
                rec.add(f"{mode}_adapted_{task_id(e.task)}", e, "adapted")
    run.close_bag(rec, "guided_maml")
    gae = run.__dict__.get("_guided_runs", {}).get("guided_ae")
    if gae is not None:
        runs["guided_ae"] = _rows(gae.history, n_it)
        sources["guided_ae"] = gae.source
    summary = {m: _curve_summary(r) for m, r in runs.items()}
    van = summary["vanilla"]
    deltas = {}
    for m in ("aedist_guided_maml", "mutual"):
        s = summary[m]
        if s.get("n") and van.get("n"):
            deltas[m] = {"final_minus_vanilla": s["final_mean_last_10pct"]
                         - van["final_mean_last_10pct"],
                         "area_minus_vanilla": s["area"] - van["area"],
                         "below_vanilla_at_end": s["final_mean_last_10pct"]
                         < van["final_mean_last_10pct"]}
    f4 = plot_guided_curves(runs, ["vanilla", "aedist_guided_maml"],
                            run.out / "fig4_aedist_guided_maml.png",
                            "Figure 4: vanilla MAML vs AEDist-guided MAML")
    f5 = plot_guided_curves(runs, ["vanilla", "mutual"], run.out / "fig5_mutual.png",
                            "Figure 5: vanilla MAML vs mutual guidance")
    return {"seed": seed, "iterations": n_it, "config": _jsonable(mcfg.to_dict()),
            "algorithm1": a1s, "sources": sources, "curves": runs, "summary": summary,
            "deltas": deltas, "figures": [run.rel(f4), run.rel(f5)],
            "seed_claim": "AEDist-guided MAML and mutual guidance give lower one-shot returns "
                          "than vanilla MAML (Figures 4-5)",
            "curve_definition": "mean over the meta-batch of the 1-step post-adaptation "
                                "return of each meta-iteration (curve.json post_return); the "
                                "seed plots one subtask"}


# -- part 4a: many tasks ---------------------------------------------------------------------
def section_tasks(cfg: ReproduceConfig, section: str) -> list:
    """The target tasks of a part: 'tables' (parts 1-2: ant_direction +1 and -1),
    'many_tasks' (every group of :func:`_many_targets`) or 'incline_study' (the sweep)."""
    from aedist_ros.sim import Task
    if section == "tables":
        return [Task.make("ant_direction", direction=d) for d in (1.0, -1.0)]
    if section == "many_tasks":
        return [t for ts in _many_targets(cfg).values() for t in ts]
    if section == "incline_study":
        return [Task.make("tensegrity_incline", incline=i, heading=0.0)
                for i in cfg.incline_study.inclines]
    raise ValueError(f"unknown section {section!r}; allowed: tables, many_tasks, "
                     "incline_study")


def _many_targets(cfg: ReproduceConfig) -> "OrderedDict[str, list]":
    from aedist_ros.sim import Task
    mt = cfg.many_tasks
    groups: "OrderedDict[str, list]" = OrderedDict()
    ant = [Task.make("ant_direction", direction=d) for d in mt.ant_directions]
    ant += [Task.make("ant_velocity", velocity=v) for v in mt.ant_velocities]
    if ant:
        groups["ant"] = ant
    if mt.tensegrity_inclines:
        groups["tensegrity"] = [Task.make("tensegrity_incline", incline=i, heading=0.0)
                                for i in mt.tensegrity_inclines]
    return groups


def part_many_tasks(run: Run) -> dict:
    """Part 4a: distance metrics vs transfer metrics over many targets, several seeds."""
    cfg = run.cfg
    mt = cfg.many_tasks
    steps = mt.steps or cfg.transfer.steps
    trajs = mt.trajs_per_task or cfg.transfer.trajs_per_task
    groups = _many_targets(cfg)
    mconfs = {k: dict(v or {}) for k, v in mt.metric_configs.items()}
    out: dict = {"steps": steps, "trajs_per_task": trajs,
                 "metrics": list(mt.metrics), "transfer_metrics": list(TRANSFER_METRICS),
                 "expected_sign": dict(TRANSFER_METRICS), "bootstrap": mt.bootstrap,
                 "ci": mt.ci, "seeds": list(cfg.seeds), "groups": OrderedDict()}
    for gname, targets in groups.items():
        per_seed = []
        for si, seed in enumerate(cfg.seeds):
            meta = run.meta(gname, si)
            horizon = cfg.transfer.horizon or meta.config.horizon
            rec = run.bag(f"many_tasks_{gname}_s{seed}")
            rows_by_task: dict = {}
            blocks = {}
            fams = list(OrderedDict.fromkeys(t.family for t in targets))
            for fam in fams:
                ft = [t for t in targets if t.family == fam]
                run.log(f"{gname} seed {seed}: transfer curves on {len(ft)} {fam} task(s)")
                blocks[fam] = transfer_block(run, f"many_{gname}", seed, meta, fam, ft, steps,
                                             trajs, horizon)
                _record_block(rec, run, blocks[fam])
                for row in transfer_reports(run, blocks[fam]):
                    rows_by_task[row["task"]] = row
            obs_names = _obs_names(meta.config.family, meta.config.env_kwargs)
            d_sets = {}
            for fam in fams:
                ft = [t for t in targets if t.family == fam]
                d_sets.update(_target_sets(run, blocks[fam], ft, obs_names))
            run.log(f"{gname} seed {seed}: distances ({', '.join(mt.metrics)}) meta -> targets")
            dist = vanilla_scores(run, f"many_{gname}", seed, meta, targets, d_sets, mt.metrics,
                                  mconfs, rec)
            run.close_bag(rec, f"many_tasks/{gname}")
            distances = {k: list(r.values) for k, r in dist.items()}
            transfer = _transfer_columns([rows_by_task[t.name] for t in targets])
            corr = _correlations(distances, transfer, mt,
                                 derive_seed(seed, "boot", gname))
            per_seed.append({"seed": seed, "meta_policy": meta.source,
                             "distance": distances, "transfer": transfer,
                             "correlations": corr,
                             "rows": [{k: v for k, v in rows_by_task[t.name].items()
                                       if k not in ("report", "curve_with", "curve_without")}
                                      for t in targets]})
        mean = _seed_mean(per_seed, mt.metrics)
        mean["correlations"] = _correlations(mean["distance"], mean["transfer"], mt,
                                             derive_seed(cfg.seeds[0], "boot", gname, "mean"))
        across = {}
        for k in mt.metrics:
            across[k] = {}
            for m in TRANSFER_METRICS:
                rhos = [s["correlations"][k][m]["rho"] for s in per_seed
                        if s["correlations"][k][m]["rho"] is not None]
                across[k][m] = {"mean": float(np.mean(rhos)) if rhos else None,
                                "std": float(np.std(rhos)) if rhos else None, "n_seeds": len(rhos)}
        out["groups"][gname] = {"tasks": [t.name for t in targets],
                                "labels": [_label(t) for t in targets],
                                "per_seed": per_seed, "mean": mean, "rho_across_seeds": across}
    out["pooled"] = _pooled(out["groups"], mt, derive_seed(cfg.seeds[0], "boot", "pooled"))
    out["pooled_by_family"] = _pooled(out["groups"], mt,
                                      derive_seed(cfg.seeds[0], "boot", "pooled", "family"),
                                      by="family")
    if out["groups"]:
        out["figure"] = run.rel(plot_scatter(out["groups"], mt.metrics[0], "jumpstart",
                                             run.out / "many_tasks_scatter.png"))
    return out


def _transfer_columns(rows: Sequence[Mapping[str, Any]]) -> dict:
    cols: dict = {m: [] for m in TRANSFER_METRICS}
    for r in rows:
        m = r["metrics"]
        cols["jumpstart"].append(m["jumpstart"])
        cols["asymptotic_performance"].append(m["asymptotic_performance"])
        cols["total_reward_difference"].append(m["total_reward_difference"])
        cols["transfer_ratio"].append(m["transfer_ratio"])
        cols["transfer_loss"].append(r["transfer_loss_1"])
    return cols


def _correlations(distances: Mapping[str, list], transfer: Mapping[str, list],
                  mt: ManyTasksSection, seed: int) -> dict:
    out = {}
    for k, xs in distances.items():
        out[k] = {}
        for m, sign in TRANSFER_METRICS.items():
            c = spearman_bootstrap(xs, transfer[m], mt.bootstrap, derive_seed(seed, k, m), mt.ci)
            c["verdict"] = _verdict(c, sign)
            out[k][m] = c
    return out


def _seed_mean(per_seed: Sequence[Mapping[str, Any]], kinds: Sequence[str]) -> dict:
    def avg(cols: list) -> list:
        out = []
        for vals in zip(*cols):
            ok = [v for v in vals if v is not None]
            out.append(float(np.mean(ok)) if ok else None)
        return out
    dist = {k: avg([s["distance"][k] for s in per_seed]) for k in kinds}
    tr = {m: avg([s["transfer"][m] for s in per_seed]) for m in TRANSFER_METRICS}
    return {"distance": dist, "transfer": tr}


def _zscore(v: Sequence[Optional[float]]) -> list:
    ok = np.array([x for x in v if x is not None], dtype=float)
    if ok.size < 2 or ok.std() == 0:
        return [None for _ in v]
    mu, sd = ok.mean(), ok.std()
    return [None if x is None else float((x - mu) / sd) for x in v]


def _pooled(groups: Mapping[str, Any], mt: ManyTasksSection, seed: int,
            by: str = "group") -> dict:
    """Correlations over every target task of every group, on values z-scored within each
    stratum: ``by`` 'group' (the distances of different groups come from different AEs on
    different tuples) or 'family' (also the transfer metrics of different reward functions
    within a group, e.g. Ant directions and velocities, are put on one scale)."""
    strata: "OrderedDict[tuple, list]" = OrderedDict()
    for gname, g in groups.items():
        for i, name in enumerate(g["tasks"]):
            key = (gname,) if by == "group" else (gname, str(name).split("[")[0])
            strata.setdefault(key, []).append(i)
    if len(strata) < 2:
        return {"note": f"only one {by}: the pooled correlation is the group's"}
    dist = {k: [] for k in mt.metrics}
    tr = {m: [] for m in TRANSFER_METRICS}
    for key, idx in strata.items():
        g = groups[key[0]]
        for k in mt.metrics:
            dist[k] += _zscore([g["mean"]["distance"][k][i] for i in idx])
        for m in TRANSFER_METRICS:
            tr[m] += _zscore([g["mean"]["transfer"][m][i] for i in idx])
    return {"n_tasks": sum(len(idx) for idx in strata.values()),
            "strata": ["/".join(k) for k in strata],
            "note": f"seed-averaged values z-scored within each {by}, then pooled",
            "correlations": _correlations(dist, tr, mt, seed)}


# -- part 4b: tensegrity incline study --------------------------------------------------------
def part_incline_study(run: Run) -> dict:
    """Part 4b: incline transfer matrix vs AEDist matrix, correlation and clusters."""
    from aedist_ros.experiments.sanity import cross_matrix
    from aedist_ros.learn.adapt import adaptation_returns
    from aedist_ros.learn.algorithm1 import episodes_to_transitions
    from aedist_ros.metric.matrix import cluster_tasks, plot_dendrogram, plot_matrix
    from aedist_ros.seeding import make_rng
    cfg = run.cfg
    ic = cfg.incline_study
    fam = "tensegrity_incline"
    tasks = section_tasks(cfg, "incline_study")
    names = [f"{i:g}" for i in ic.inclines]
    lib = run.library(fam)
    horizon = ic.horizon or lib.config.horizon
    mconf = dict(ic.metric_config)
    if ic.metric == "ae" and not mconf:
        mconf = dict(cfg.aedist.algorithm1.get("metric_config") or {})
    n = len(tasks)
    experts = [run.expert_params(fam, t) for t in tasks]
    pol0 = experts[0][0]
    per_seed = []
    for seed in cfg.seeds:
        rec = run.bag(f"incline_study_s{seed}")
        tap = run.tap(fam, lib.config, ic.trajs_per_task, horizon)
        try:
            pair_tasks = [b for _a in tasks for b in tasks]
            pair_params = [experts[a][1] for a in range(n) for _b in range(n)]
            tap.inner.rng = make_rng(derive_seed(seed, "incline", "pairs"))
            tap.record(None if cfg.bags.learner_steps == "all" else [0, ic.eval_steps])
            run.log(f"seed {seed}: {n}x{n} expert transfers, {ic.eval_steps} VPG step(s) each")
            r, _sd, _st = adaptation_returns(pol0, tap, pair_tasks, ic.eval_steps,
                                             cfg.transfer.step_sizes, params=pair_params)
            calls = tap.stop()
            dt = float(getattr(tap.inner.env, "dt", 0.05))
        finally:
            tap.inner.close()
        if rec is not None:
            rec.dt = dt
            ks = sorted({0, len(calls) - 1}) if cfg.bags.learner_steps != "all" else \
                range(len(calls))
            if cfg.bags.learner_steps != "none":
                for k in ks:
                    for idx, e in enumerate(calls[k] or []):
                        a, b = divmod(idx, n)
                        rec.add(f"from_{task_id(tasks[a])}_to_{task_id(tasks[b])}_k{k}", e,
                                "meta" if k == 0 else "adapted")
        raw0 = r[0].reshape(n, n)
        rawk = r[-1].reshape(n, n)
        rel0 = raw0 - np.diag(raw0)[None, :]
        relk = rawk - np.diag(rawk)[None, :]
        train_sets, eval_sets = OrderedDict(), OrderedDict()
        meta_names = {"obs_names": _obs_names(fam, lib.config.env_kwargs)}
        for t, name in zip(tasks, names):
            e_tr = lib.rollouts(t, ic.train_episodes, derive_seed(seed, "incline", "train",
                                                                  t.name), horizon=horizon)
            e_ev = lib.rollouts(t, ic.eval_episodes, derive_seed(seed, "incline", "eval",
                                                                 t.name), horizon=horizon)
            run.count(e_tr.num_steps + e_ev.num_steps)
            train_sets[name] = episodes_to_transitions(e_tr, name, meta_names)
            eval_sets[name] = episodes_to_transitions(e_ev, name, meta_names)
            if rec is not None:
                rec.add(task_id(t), e_tr, "expert")
                rec.add(task_id(t), e_ev, "expert")
        run.log(f"seed {seed}: {ic.metric} matrix (train on a, score held-out b)")
        _s, _t, dmat, _res, _fit = cross_matrix(train_sets, eval_sets, ic.metric, mconf,
                                                derive_seed(seed, "incline", "metric"))
        run.close_bag(rec, "incline_study", source=task_id(tasks[0]))
        off = ~np.eye(n, dtype=bool)
        corr = spearman_bootstrap(dmat[off].tolist(), relk[off].tolist(),
                                  cfg.many_tasks.bootstrap, derive_seed(seed, "incline", "boot"),
                                  cfg.many_tasks.ci)
        corr["verdict"] = _verdict(corr, -1)
        corr0 = spearman_bootstrap(dmat[off].tolist(), rel0[off].tolist(),
                                   cfg.many_tasks.bootstrap,
                                   derive_seed(seed, "incline", "boot0"), cfg.many_tasks.ci)
        corr0["verdict"] = _verdict(corr0, -1)
        per_seed.append({"seed": seed, "return_0": raw0, "return_k": rawk,
                         "relative_0": rel0, "relative_k": relk, "aedist": dmat,
                         "correlation_k": corr, "correlation_0": corr0})
    mean_d = np.nanmean([s["aedist"] for s in per_seed], axis=0)
    mean_rel = np.mean([s["relative_k"] for s in per_seed], axis=0)
    off = ~np.eye(n, dtype=bool)
    mean_corr = spearman_bootstrap(mean_d[off].tolist(), mean_rel[off].tolist(),
                                   cfg.many_tasks.bootstrap,
                                   derive_seed(cfg.seeds[0], "incline", "boot", "mean"),
                                   cfg.many_tasks.ci)
    mean_corr["verdict"] = _verdict(mean_corr, -1)
    clusters = {}
    figs = []
    if np.isfinite(mean_d).all():
        clusters["aedist"] = cluster_tasks(mean_d, names, n_clusters=ic.n_clusters)
        if n >= 2:
            figs.append(run.rel(plot_dendrogram(mean_d, names,
                                                run.out / "incline_dendrogram.png",
                                                title="tensegrity inclines, AEDist (excess)")))
    # transfer "distance": how much worse a's expert does on b than b's own (>= 0 is worse)
    clusters["transfer"] = cluster_tasks(np.maximum(-mean_rel, 0.0), names,
                                         n_clusters=ic.n_clusters)
    clusters["same_partition"] = _same_partition(clusters.get("aedist"), clusters["transfer"])
    figs.append(run.rel(plot_matrix(mean_d, names, run.out / "incline_aedist_matrix.png",
                                    title=f"{ic.metric} distance (source a -> target b)")))
    figs.append(run.rel(plot_matrix(mean_rel, names, run.out / "incline_transfer_matrix.png",
                                    title=f"return on b of expert a after {ic.eval_steps} "
                                          "step(s), minus b's own", cmap="viridis_r")))
    return {"inclines": list(ic.inclines), "eval_steps": ic.eval_steps,
            "n_clusters": ic.n_clusters,
            "trajs_per_task": ic.trajs_per_task, "horizon": horizon, "metric": ic.metric,
            "experts": run.expert_info(fam),
            "definition": "relative_k[a][b] = R_k(expert_a fine-tuned k steps on b) - "
                          "R_k(expert_b fine-tuned k steps on b); aedist[a][b] = AE trained "
                          "on expert_a rollouts on a, scored on held-out expert_b rollouts "
                          "on b; correlations over the off-diagonal pairs (expected sign: "
                          "negative)",
            "per_seed": _jsonable(per_seed), "mean_aedist": _jsonable(mean_d),
            "mean_relative_k": _jsonable(mean_rel), "mean_correlation": mean_corr,
            "clusters": clusters, "figures": figs}


def _same_partition(a: Optional[Mapping[str, int]], b: Mapping[str, int]) -> Optional[bool]:
    if a is None:
        return None
    keys = list(a)
    pa = {frozenset(k for k in keys if a[k] == c) for c in set(a.values())}
    pb = {frozenset(k for k in keys if b[k] == c) for c in set(b.values())}
    return pa == pb


# =============================================================================== driver
def _machine() -> dict:
    try:
        import torch
        tv = torch.__version__
    except Exception:  # noqa: BLE001
        tv = None
    try:
        import mujoco
        mv = mujoco.__version__
    except Exception:  # noqa: BLE001
        mv = None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(),
            "system": platform.system(), "torch": tv, "mujoco": mv,
            "load_average_at_start": load, "gpu": False}


def _write_report(run: Run, report: dict, t_all: float, final: bool) -> dict:
    """Fill the budget, bags and experts of ``report`` and write report.json and REPORT.md
    (after every part, so an interrupted run keeps what it finished)."""
    cfg = run.cfg
    report["complete"] = bool(final)
    report["budget"] = {"env_steps": dict(run.env_steps),
                        "env_steps_total": int(sum(run.env_steps.values())),
                        "wall_s": dict(run.wall),
                        "wall_s_total": round(time.perf_counter() - t_all + sum(
                            run.wall.get(p, 0.0) for p in report.get("resumed_parts", [])),
                            2),
                        "meta_policies": {**run.reused_meta_policies, **{
                            f"{g}_seed{cfg.seeds[i]}": {
                                "source": m.source, "training_env_steps": m.env_steps,
                                **({"checkpoint_training": m.earlier} if m.earlier else {})}
                            for (g, i), m in run._metas.items()}},
                        "notes": ["env steps count every sampled environment step (training, "
                                  "fine-tuning, AE data, expert training); the experts' "
                                  "return-evaluation rollouts are not counted"]}
    report["bags"] = list(run.bags)
    report["experts"] = {f: run.expert_info(f)
                         for f in OrderedDict.fromkeys(list(run._libraries)
                                                       + list(run.used_experts))}
    report["notes"] = list(dict.fromkeys(run.notes))
    report["work"] = run.rel(run.work)
    clean = _jsonable(report)
    tmp = run.out / "report.json.tmp"
    tmp.write_text(json.dumps(clean, indent=1, allow_nan=False))
    tmp.replace(run.out / "report.json")
    (run.out / "REPORT.md").write_text(render_markdown(clean))
    return clean


def previous_report(out: Union[str, Path], config: ReproduceConfig,
                    checkpoints: Sequence[str] = (),
                    tensegrity_checkpoints: Sequence[str] = (),
                    digests: Optional[Mapping[str, list]] = None) -> Optional[dict]:
    """The report.json an earlier run left in ``out`` when it may be resumed with
    ``config`` (None when there is none). It must come from the same preset content (every key
    but ``parts``) and the same checkpoints; otherwise :class:`ReproduceConfigError` says what
    differs (a finished part of another configuration is never passed off as this one's).
    ``digests``: :func:`_checkpoint_digests` of the checkpoints when already computed."""
    path = Path(out) / "report.json"
    if not path.is_file():
        return None
    try:
        prev = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReproduceConfigError(f"cannot resume: {str(path)!r} is not a readable report "
                                   f"({exc}); use a fresh --out or drop --resume") from None
    if not isinstance(prev, dict) or prev.get("format") != REPORT_FORMAT:
        raise ReproduceConfigError(f"cannot resume: {str(path)!r} is not a {REPORT_FORMAT} "
                                   f"report")
    old = {k: v for k, v in (prev.get("config") or {}).items() if k != "parts"}
    new = {k: v for k, v in _jsonable(config.to_dict()).items() if k != "parts"}
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if digests is None:
        digests = _checkpoint_digests(checkpoints, tensegrity_checkpoints)
    then = prev.get("checkpoint_digests") or {}
    for flag, key, paths in (("--checkpoint", "checkpoints", checkpoints),
                             ("--tensegrity-checkpoint", "tensegrity_checkpoints",
                              tensegrity_checkpoints)):
        if prev.get(key) != list(paths) or then.get(key) != digests[key]:
            diff.append(f"{flag} (paths or file contents)")
    if diff:
        raise ReproduceConfigError(f"cannot resume from {str(path)!r}: it was written with a "
                                   f"different {', '.join(diff)}; use a fresh --out or drop "
                                   f"--resume")
    return prev


def _file_digests(paths: Sequence[str]) -> list:
    """sha256 of each file (checkpoints may be rewritten while a long run goes on)."""
    import hashlib
    out = []
    for p in paths:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        out.append(h.hexdigest())
    return out


def _checkpoint_digests(checkpoints: Sequence[str],
                        tensegrity_checkpoints: Sequence[str]) -> dict:
    """The ``checkpoint_digests`` entry of a report."""
    return {"checkpoints": _file_digests(checkpoints),
            "tensegrity_checkpoints": _file_digests(tensegrity_checkpoints)}


def _finished_part(sec: Any) -> bool:
    return isinstance(sec, Mapping) and not sec.get("skipped") and "error" not in sec


def run_reproduce(config: ReproduceConfig, out: Union[str, Path],
                  work: Union[str, Path, None] = None, checkpoints: Sequence[str] = (),
                  tensegrity_checkpoints: Sequence[str] = (),
                  experts_dir: Optional[str] = None, progress: bool = True,
                  command: str = "", resume: bool = False) -> dict:
    """Run every part of ``config`` and write report.json, REPORT.md and the figures into
    ``out``; returns the report dict. A part that raises is recorded (``error``, with the
    traceback's last line) and the remaining parts still run; report.json and REPORT.md are
    rewritten after every part.

    ``resume``: keep the parts an earlier run with the same configuration finished in ``out``
    (see :func:`previous_report`), with their budgets and bags, and run only the others; MAML
    runs in ``work`` continue from their checkpoints either way (:func:`train_meta`)."""
    import torch
    import traceback
    config.validate()
    out = Path(out)
    digests = _checkpoint_digests(checkpoints, tensegrity_checkpoints)
    prev = previous_report(out, config, checkpoints, tensegrity_checkpoints,
                           digests) if resume else None
    out.mkdir(parents=True, exist_ok=True)
    work = Path(work) if work is not None else out / "work"
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.torch_threads)
    t_all = time.perf_counter()
    run = Run(config, out, work, checkpoints, tensegrity_checkpoints, experts_dir, progress,
              command)
    report: dict = {"format": REPORT_FORMAT, "preset": config.preset, "smoke": config.smoke,
                    "expected_wall_time": config.expected_wall_time,
                    "command": command, "config": config.to_dict(), "machine": _machine(),
                    "seeds": list(config.seeds), "checkpoints": list(checkpoints),
                    "tensegrity_checkpoints": list(tensegrity_checkpoints),
                    "checkpoint_digests": digests}
    funcs = {"vanilla": lambda: part_tables(run, "vanilla"),
             "guided_ae": lambda: part_tables(run, "guided_ae"),
             "guided_maml": lambda: part_guided_maml(run),
             "many_tasks": lambda: part_many_tasks(run),
             "incline_study": lambda: part_incline_study(run)}
    todo = []
    for part in PARTS:
        enabled = part in config.parts and not (
            part == "many_tasks" and not config.many_tasks.enabled) and not (
            part == "incline_study" and not config.incline_study.enabled)
        if enabled:
            todo.append(part)
            report[part] = {"skipped": True, "reason": "not run yet"}
        else:
            report[part] = {"skipped": True, "reason": "not selected in parts / disabled in "
                                                       "the preset"}
    # every part the earlier run finished is kept, selected now (--parts) or not
    reused = [p for p in PARTS if prev is not None and _finished_part(prev.get(p))]
    if reused:
        pb = prev.get("budget") or {}
        for part in reused:
            report[part] = prev[part]
            run.env_steps[part] = int((pb.get("env_steps") or {}).get(part, 0))
            run.wall[part] = float((pb.get("wall_s") or {}).get(part, 0.0))
            run.bags += [b for b in prev.get("bags", [])
                         if str(b.get("section", "")).split("/")[0] == part]
        run.notes += list(prev.get("notes", []))
        run.reused_meta_policies = dict(pb.get("meta_policies") or {})
        for fam, e in (prev.get("experts") or {}).items():
            run.used_experts.setdefault(fam, OrderedDict()).update(
                (e or {}).get("used") or {})
        report["resumed_parts"] = reused
        run.log(f"resuming: kept the finished parts {', '.join(reused)} of the earlier run")
    try:
        for part in todo:
            if part in reused:
                continue
            run.section = part
            t0 = time.perf_counter()
            run.log("start")
            try:
                report[part] = funcs[part]()
            except (KeyboardInterrupt, MemoryError):
                raise
            except Exception as exc:  # noqa: BLE001 - recorded, the other parts still run
                tb = traceback.format_exc()
                run.log(f"FAILED: {exc!r}")
                report[part] = {"skipped": True, "reason": f"failed: {exc!r}",
                                "error": repr(exc), "traceback": tb.splitlines()[-12:]}
            run.wall[part] = round(time.perf_counter() - t0, 2)
            run.log(f"done in {run.wall[part]:.1f} s")
            _write_report(run, report, t_all, final=False)
    finally:
        run.close()
    return _write_report(run, report, t_all, final=True)


def failed_parts(report: Mapping[str, Any]) -> list:
    """Names of the parts of ``report`` that raised."""
    return [p for p in PARTS if isinstance(report.get(p), Mapping) and "error" in report[p]]


# =============================================================================== markdown
def _f(v: Any, fmt: str = ".4g") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(v, fmt)
    return str(v)


def _md_tables(tab: Mapping[str, Any], mode: str) -> list:
    sc = tab["seed_comparison"]
    L = []
    rt, pt = sc["seed_rows_table"][-1], sc["seed_pair_table"][-1]
    L += [f"Meta-policy: {tab['meta_policy']['source']}; D_i = {tab['score_on']} rollouts; "
          f"{tab['steps']} fine-tuning steps, {tab['trajs_per_task']} trajectories per step, "
          f"horizon {tab['horizon']}.", "",
          f"**Table {rt}** (rows: lower AEDist first; jumpstart and asymptotic performance are "
          "with minus without transfer; total reward is the area under the with-transfer "
          "curve over fine-tuning steps)", "",
          "| task | AEDist (ours) | AEDist (seed) | jumpstart (ours) | jumpstart (seed) | "
          "asymptotic (ours) | asymptotic (seed) | total reward (ours) | total reward (seed) "
          "| total-reward difference (ours) | transfer ratio with/without (ours) |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for o, s in zip(sc["our_rows"], sc["seed_rows"]):
        L.append(f"| {o['task']} | {_f(o['aedist'])} | {s['aedist']} | {_f(o['jumpstart'])} | "
                 f"{s['jumpstart']} | {_f(o['asymptotic'])} | {s['asymptotic']} | "
                 f"{_f(o['total_reward'])} | {s['total_reward']} | "
                 f"{_f(o['total_reward_difference'])} | {_f(o['transfer_ratio'])} |")
    op, sp = sc["our_pair"], sc["seed_pair"]
    if op:
        L += ["", f"**Table {pt}** (lower-AEDist task minus higher-AEDist task; transfer ratio = "
              "total reward of the lower-AEDist task over the higher's)", "",
              "| | jumpstart delta | asymptotic delta | total reward delta | transfer ratio |",
              "|---|---|---|---|---|",
              f"| ours | {_f(op['jumpstart_delta'])} | {_f(op['asymptotic_delta'])} | "
              f"{_f(op['total_reward_delta'])} | {_f(op['transfer_ratio_raw'])} (raw), "
              f"{_f(op['transfer_ratio_shift'])} (shift) |",
              f"| seed | {sp['jumpstart_delta']} | {sp['asymptotic_delta']} | "
              f"{sp['total_reward_delta']} | {sp['transfer_ratio']} |"]
        if op.get("ratio_note_raw"):
            L += ["", f"Raw ratio note: {op['ratio_note_raw']}"]
    if sc["checks"]:
        L += ["", "| claim of the seed's table | seed | ours | agree |", "|---|---|---|---|"]
        for k, c in sc["checks"].items():
            L.append(f"| {k.replace('_', ' ')} | {_f(c['seed'])} | {_f(c['ours'])} | "
                     f"{'yes' if c['agree'] else '**no**'} |")
    for note in tab.get("notes", []):
        L += ["", f"Note: {note}"]
    L += ["", f"![{'Figure 2' if mode == 'vanilla' else 'Figure 3'}]({tab['figure']})", ""]
    return L


def _md_skipped(sec: Mapping[str, Any]) -> list:
    L = [f"Skipped: {sec['reason']}", ""]
    if sec.get("traceback"):
        L += ["```"] + list(sec["traceback"]) + ["```", ""]
    return L


def render_markdown(rep: Mapping[str, Any]) -> str:
    """REPORT.md from a report dict."""
    L = [f"# Reproduction of the seed paper: preset `{rep['preset']}`", ""]
    if rep.get("smoke"):
        L += ["> **Smoke run: these numbers are NOT evidence.** The smoke preset runs the whole "
              "pipeline with tiny budgets (a few meta-iterations, short horizons, small "
              "networks, 'experts' trained for a couple of TRPO iterations, which makes them a "
              "cheap proxy rather than experts). It checks that every part runs end to end; "
              "nothing below says anything about AEDist or MAML.", ""]
    if not rep.get("complete", True):
        L += ["> **Incomplete: the run is still going or was interrupted.** Parts marked 'not "
              "run yet' have no results.", ""]
    failed = failed_parts(rep)
    if failed:
        L += [f"> **Part(s) {', '.join(failed)} failed**; their error is below and in "
              "report.json.", ""]
    m = rep["machine"]
    b = rep["budget"]
    alt = rep["command"].replace("reproduce ", "python -m aedist_ros.experiments.reproduce ", 1)
    desc = (rep.get("config") or {}).get("description")
    L += ["## Run", ""] + ([f"- preset: {desc}"] if desc else []) + [
          f"- command: `{rep['command']}` (without the console script: `{alt}`)",
          f"- seeds: {rep['seeds']}",
          f"- machine: {m['machine']} ({m['processor'] or 'cpu'}), {m['cpus']} CPU cores, no "
          f"GPU, load average at start {m['load_average_at_start']}; python {m['python']}, "
          f"torch {m['torch']}, mujoco {m['mujoco']}",
          f"- wall time: {b['wall_s_total']:.1f} s in total; per part: "
          + ", ".join(f"{k} {v:.1f} s" for k, v in b["wall_s"].items()),
          f"- environment steps: {b['env_steps_total']} in total; per part: "
          + ", ".join(f"{k} {v}" for k, v in b["env_steps"].items()),
          "- meta-policies: " + "; ".join(
              f"{k}: {v['source']}" + (
                  f" ({v['checkpoint_training']['iterations']} iterations, "
                  f"{v['checkpoint_training']['env_steps']} env steps, "
                  f"{_f(v['checkpoint_training']['wall_s'], '.0f')} s of training before this "
                  "run)" if v.get("checkpoint_training") else "")
              for k, v in b["meta_policies"].items()),
          f"- heavy artefacts (runs, expert cache, bags): `{rep['work']}`"]
    if rep.get("expected_wall_time"):
        L.append(f"- expected wall time of this preset: {rep['expected_wall_time']}")
    L.append("")
    for fam, e in rep.get("experts", {}).items():
        used = (f"; {e['n_used']} used ({e['n_trained_here']} trained in this run), "
                f"{e['training_env_steps_used']} env steps of training in all"
                if e.get("n_used") else "")
        L.append(f"- experts {fam}: {e['iterations']} TRPO iterations x {e['trajs_per_task']} "
                 f"trajectories, horizon {e['horizon']}, hidden {e['hidden_sizes']}, lookup "
                 f"{e['lookup']}{used}"
                 + (" (**cheap proxy, not experts**)" if e["proxy"] else ""))
    if rep.get("notes"):
        L += ["", "Notes:"] + [f"- {n}" for n in rep["notes"]]
    L += ["", "## Seed tables: how they fit together", "",
          "Checking the seed's own numbers: Table 2's deltas are Table 3's rows subtracted "
          "(asymptotic 197.33 - (-16.53) = 213.86, total reward 88522.4 - (-17584.2) = "
          "106106.6, ratio 88522.4 / -17584.2 = -5.03, reported as 5.03) and Table 4's are "
          "Table 1's (82.86 - 93.87 = -11.01, 11067.9 - 10655 = 412.9, ratio 1.039); the "
          "jumpstart deltas match neither (21.48 vs 22.86, 304.85 vs 345.96). The captions of "
          "Tables 2 and 4 look swapped, and the 5.03 ratio has a negative denominator. In "
          "Table 1 the lower-AEDist task has the LOWER asymptotic performance (82.86 < 93.87), "
          "against the text's claim. The comparisons below pair our vanilla run with Tables 1 "
          "and 2 and our guided run with Tables 3 and 4, as labelled in the seed.", ""]
    for part, title in (("vanilla", "1. Vanilla AEDist after MAML (Tables 1-2, Figure 2)"),
                        ("guided_ae", "2. AEDist guided by empirical transfer metrics "
                                      "(Tables 3-4, Figure 3)")):
        L += [f"## {title}", ""]
        sec = rep.get(part, {})
        if sec.get("skipped"):
            L += _md_skipped(sec)
            continue
        L += _md_tables(sec, part)
    L += ["## 3. AEDist-guided MAML and mutual guidance (Figures 4-5)", ""]
    g = rep.get("guided_maml", {})
    if g.get("skipped"):
        L += _md_skipped(g)
    else:
        L += [f"{g['iterations']} meta-iterations each, seed {g['seed']}, same config. Curve: "
              f"{g['curve_definition']}.", "",
              "| run | first | final (mean of last 10 %) | best | mean | area | source |",
              "|---|---|---|---|---|---|---|"]
        for mode, s in g["summary"].items():
            L.append(f"| {mode} | {_f(s.get('first'))} | {_f(s.get('final_mean_last_10pct'))} | "
                     f"{_f(s.get('best'))} | {_f(s.get('mean'))} | {_f(s.get('area'))} | "
                     f"{g['sources'].get(mode, '')} |")
        L += ["", f"Seed's claim: {g['seed_claim']}."]
        for mode, d in g["deltas"].items():
            verdict = "agrees" if d["below_vanilla_at_end"] else "**disagrees**"
            L.append(f"- {mode}: final minus vanilla {_f(d['final_minus_vanilla'])}, area minus "
                     f"vanilla {_f(d['area_minus_vanilla'])}: {verdict} with the seed.")
        L += [""] + [f"![figure]({f})" for f in g["figures"]] + [""]
    L += ["## 4a. Many tasks: distance metrics vs transfer metrics", ""]
    mt = rep.get("many_tasks", {})
    if mt.get("skipped"):
        L += _md_skipped(mt)
    else:
        L += [f"Spearman rho between each distance (meta-policy -> task) and each transfer "
              f"metric, over the target tasks of a group, with a {int(mt['ci'] * 100)} % "
              f"bootstrap interval ({mt['bootstrap']} resamples over tasks); seeds "
              f"{mt['seeds']}. The seed's hypothesis predicts a negative rho for jumpstart, "
              "asymptotic performance, total-reward difference and transfer ratio, and a "
              "positive one for the transfer loss (R_expert - R after 1 step). Values below are "
              "on the seed-averaged distances and metrics; per-seed values are in report.json.",
              ""]
        for gname, gr in mt["groups"].items():
            L += [f"### group `{gname}` ({len(gr['tasks'])} tasks: "
                  + ", ".join(gr["labels"]) + ")", "",
                  "| metric | " + " | ".join(mt["transfer_metrics"]) + " |",
                  "|---|" + "---|" * len(mt["transfer_metrics"])]
            for k in mt["metrics"]:
                cells = []
                for tm in mt["transfer_metrics"]:
                    c = gr["mean"]["correlations"][k][tm]
                    acr = gr["rho_across_seeds"][k][tm]
                    cells.append(f"{_f(c['rho'], '.2f')} [{_f(c['low'], '.2f')}, "
                                 f"{_f(c['high'], '.2f')}] {c['verdict']}; seeds "
                                 f"{_f(acr['mean'], '.2f')}±{_f(acr['std'], '.2f')}")
                L.append(f"| {k} | " + " | ".join(cells) + " |")
            L.append("")
        for pooled in (mt.get("pooled", {}), mt.get("pooled_by_family", {})):
            if "correlations" not in pooled:
                continue
            L += [f"Pooled over {pooled['n_tasks']} tasks ({pooled['note']}):", "",
                  "| metric | " + " | ".join(mt["transfer_metrics"]) + " |",
                  "|---|" + "---|" * len(mt["transfer_metrics"])]
            for k in mt["metrics"]:
                cells = [f"{_f(c['rho'], '.2f')} [{_f(c['low'], '.2f')}, {_f(c['high'], '.2f')}]"
                         f" {c['verdict']}" for c in (pooled["correlations"][k][tm]
                                                      for tm in mt["transfer_metrics"])]
                L.append(f"| {k} | " + " | ".join(cells) + " |")
            L.append("")
        if mt.get("figure"):
            L += [f"![many tasks]({mt['figure']})", ""]
    L += ["## 4b. Tensegrity incline study", ""]
    ic = rep.get("incline_study", {})
    if ic.get("skipped"):
        L += _md_skipped(ic)
    else:
        names = [f"{v:g}" for v in ic["inclines"]]
        L += [f"Inclines {names} degrees; {ic['definition']}.", "",
              f"Mean over seeds, relative return after {ic['eval_steps']} step(s) "
              "(row a = source expert, column b = target incline):", "",
              "| a \\ b | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for nm, row in zip(names, ic["mean_relative_k"]):
            L.append(f"| {nm} | " + " | ".join(_f(v, ".3g") for v in row) + " |")
        L += ["", f"{ic['metric']} distance matrix (mean over seeds):", "",
              "| a \\ b | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for nm, row in zip(names, ic["mean_aedist"]):
            L.append(f"| {nm} | " + " | ".join(_f(v, ".3g") for v in row) + " |")
        c = ic["mean_correlation"]
        L += ["", f"Spearman rho (off-diagonal pairs, seed means): {_f(c['rho'], '.3f')} "
              f"[{_f(c['low'], '.3f')}, {_f(c['high'], '.3f')}], n = {c['n']}: {c['verdict']} "
              "(expected negative: larger distance, worse transfer). Per seed: "
              + "; ".join(f"seed {s['seed']}: {_f(s['correlation_k']['rho'], '.3f')} "
                          f"({s['correlation_k']['verdict']})" for s in ic["per_seed"]) + ".",
              "", f"Clusters ({ic['n_clusters']}) from the AEDist matrix: "
              f"{ic['clusters'].get('aedist')}; from the transfer matrix: "
              f"{ic['clusters']['transfer']}; same partition: "
              f"{_f(ic['clusters']['same_partition'])}.", ""]
        L += [f"![incline figure]({f})" for f in ic["figures"]] + [""]
    L += ["## Bags", "",
          "The rollouts behind each result (codec layout on `/aedist/transition`; task id and "
          "policy tag meta / adapted / random / expert in the label). Bags are not committed; "
          "rerun the command above to regenerate them, then rescore one with the listed "
          "command.", "", "| bag | section | transitions | MB | rescore |",
          "|---|---|---|---|---|"]
    for bg in rep.get("bags", []):
        L.append(f"| `{bg['path']}` | {bg['section']} | {bg['messages']} | "
                 f"{bg['bytes'] / 1e6:.2f} | `{bg['score_bag']}` |")
    L += ["", "Every number is in `report.json`."]
    return "\n".join(L) + "\n"


# =============================================================================== CLI
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``reproduce``."""
    p = argparse.ArgumentParser(
        prog="reproduce",
        description="Reproduce the seed paper's section 3 (Tables 1-4, Figures 2-5) and its "
                    "future work (many tasks, metric variants, tensegrity inclines, bags).")
    p.add_argument("--preset", required=True,
                   help="preset name in params/reproduce (smoke, full) or a YAML path")
    p.add_argument("--out", required=True, help="output directory (report.json, REPORT.md, "
                                                "figures)")
    p.add_argument("--work", help="directory for training runs, the expert cache and bags "
                                  "(default <out>/work)")
    p.add_argument("--checkpoint", action="append", default=[], metavar="PATH",
                   help="ant_direction train_maml checkpoint used as the Ant meta-policy of the "
                        "i-th seed (repeatable); seeds without one train their own")
    p.add_argument("--tensegrity-checkpoint", action="append", default=[], metavar="PATH",
                   help="tensegrity_incline train_maml checkpoint per seed (repeatable)")
    p.add_argument("--experts", help="expert cache directory (default: the preset's "
                                     "experts.cache or <work>/experts)")
    p.add_argument("--seeds", type=int, nargs="+", help="study seeds (override the preset)")
    p.add_argument("--parts", nargs="+", choices=PARTS, help="run only these parts")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a preset key, dotted (value parsed as "
                                             "YAML), e.g. transfer.steps=5; repeatable")
    p.add_argument("--resume", action="store_true",
                   help="keep the parts an earlier run with the same preset and checkpoints "
                        "finished in --out and run the rest (MAML runs in --work continue "
                        "from their checkpoints in any case)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def _parse_overrides(items: Sequence[str]) -> dict:
    out = {}
    for item in items:
        key, sep, raw = str(item).partition("=")
        if not sep or not key.strip():
            raise ReproduceConfigError(f"override {item!r} must look like section.key=value")
        try:
            out[key.strip()] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise ReproduceConfigError(f"override {item!r}: value is not valid YAML") from None
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``reproduce``; returns the exit status (0 ok, 1 a part failed, 2 bad
    input)."""
    args = build_parser().parse_args(argv)
    from aedist_ros.learn.checkpoint import CheckpointError
    from aedist_ros.learn.config import ConfigError
    words = list(sys.argv[1:] if argv is None else argv)
    command = "reproduce " + " ".join(shlex.quote(w) for w in words)
    try:
        overrides = _parse_overrides(args.overrides)
        if args.seeds is not None:
            overrides["seeds"] = list(args.seeds)
        if args.parts is not None:
            overrides["parts"] = list(args.parts)
        config = load_reproduce_config(args.preset, overrides)
        for c in list(args.checkpoint) + list(args.tensegrity_checkpoint):
            if not Path(c).is_file():
                raise FileNotFoundError(f"checkpoint {c!r} does not exist")
        rep = run_reproduce(config, args.out, args.work, args.checkpoint,
                            args.tensegrity_checkpoint, args.experts, not args.quiet, command,
                            resume=args.resume)
    except (ReproduceConfigError, ConfigError, CheckpointError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"reproduce: error: {msg}", file=sys.stderr)
        return 2
    failed = failed_parts(rep)
    print(json.dumps({"out": str(args.out), "wall_s": rep["budget"]["wall_s_total"],
                      "env_steps": rep["budget"]["env_steps_total"], "failed_parts": failed,
                      "bags": [b["path"] for b in rep["bags"]]}))
    if failed:
        print(f"reproduce: error: part(s) {', '.join(failed)} failed; see report.json",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
