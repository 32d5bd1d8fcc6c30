"""The reproduce presets: the section specs, :class:`ReproduceConfig` and the
``params/reproduce`` loader (all on the config spine, :mod:`aedist_ros.spec`), plus what each
part targets (:func:`section_tasks`).
"""
from __future__ import annotations

import math
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping, Optional, Sequence, Union

from aedist_ros.sim.families import family as family_record
from aedist_ros.spec import Spec, SpecError, SpecTypeError, jsonable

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


#: study group -> the task family of its meta-policy
GROUP_FAMILIES = {"ant": "ant_direction", "tensegrity": "tensegrity_incline"}


class ReproduceConfigError(SpecError):
    """An invalid reproduce preset, section, key or value (the message says what is allowed)."""


class ReproduceConfigTypeError(ReproduceConfigError, SpecTypeError):
    """A reproduce preset value of the wrong type."""


# -- checks (types are the spine's; these are the ranges) -----------------------------------
def _at_least(name: str, v: Optional[int], low: int, allow_none: bool = False) -> None:
    if (v is None and not allow_none) or (v is not None and v < low):
        extra = " or null" if allow_none else ""
        raise ReproduceConfigError(f"{name} must be an integer >= {low}{extra}, got {v!r}")


def _one_of(name: str, v: str, allowed: Sequence[str]) -> None:
    if v not in allowed:
        raise ReproduceConfigError(f"unknown {name} {v!r}; allowed: {', '.join(allowed)}")


def _in_range(name: str, values: Sequence[float], low: float = -math.inf,
              high: float = math.inf, min_len: int = 0) -> None:
    if len(values) < min_len:
        raise ReproduceConfigError(f"{name} needs at least {min_len} entries, got {list(values)}")
    bad = [x for x in values if not (math.isfinite(x) and low <= x <= high)]
    if bad:
        raise ReproduceConfigError(f"{name} entries must be in [{low:g}, {high:g}], got {bad}")


def _range_of(fam: str, param: str) -> tuple[float, float]:
    return family_record(fam).param_ranges()[param]


def _no_mode_or_seed(name: str, algorithm1: Mapping[str, Any]) -> None:
    for key in ("mode", "seed"):
        if key in algorithm1:
            raise ReproduceConfigError(f"{name} may not set {key!r}; it is set per run (mode "
                                       "by the part, seed by the study seed)")


@dataclass
class Section(Spec):
    """Base of the reproduce sections: their errors and how messages name them."""

    error: ClassVar[type] = ReproduceConfigError
    type_error: ClassVar[type] = ReproduceConfigTypeError
    what: ClassVar[str] = "reproduce config"


@dataclass
class MetaSection(Section):
    """Where a meta-policy comes from when no checkpoint is given: a MAML preset."""

    preset: str = "ant_direction"
    """``params/maml`` preset name (or YAML path) of the meta-training run."""
    overrides: dict = field(default_factory=dict)
    """MAMLConfig keys applied on top of the preset (e.g. ``num_iterations``); the seed comes
    from the reproduce config's ``seeds`` and may not be set here."""

    def check(self, where: str = "") -> None:
        """The overrides may not set the seed."""
        if "seed" in self.overrides:
            raise ReproduceConfigError(f"{where}overrides may not set 'seed'; the study seeds "
                                       "come from the top-level 'seeds' list")

    def check_family(self, where: str, family: str) -> None:
        """Check the preset loads with the overrides and trains ``family``."""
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
class ExpertsSection(Section):
    """Per-task experts (``R_expert`` and the expert rollouts ``D_i``)."""

    cache: Optional[str] = None
    """Expert cache directory (``train_experts --cache``); null: ``<work>/experts``. Missing
    experts are trained into it."""
    families: dict = field(default_factory=dict)
    """Per family, ExpertConfig keys applied on top of ``params/experts/<family>.yaml`` (e.g.
    ``{ant_direction: {iterations: 2, horizon: 50}}``). A tiny ``iterations`` makes the
    'experts' a cheap proxy: the report says so."""

    def check(self, where: str = "") -> None:
        """Check every family's expert config."""
        for fam in self.families:
            self.expert_config(fam, f"{where}families")

    def expert_config(self, family: str, where: str = "experts.families"):
        """The ExpertConfig of ``family``."""
        from aedist_ros.learn.experts import load_expert_config
        overrides = self.families.get(family)
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ReproduceConfigTypeError(f"{where}.{family} must be a mapping with string "
                                           f"keys, got {overrides!r}")
        try:
            return load_expert_config(None, dict(overrides or {}), family)
        except (ValueError, FileNotFoundError) as exc:
            raise ReproduceConfigError(f"{where}.{family}: {exc}") from None


@dataclass
class TransferSection(Section):
    """The fine-tuning learning curves (with and without transfer)."""

    steps: int = 20
    """Fine-tuning (VPG) steps K of each learner; the curve has K + 1 points."""
    trajs_per_task: int = 20
    """Trajectories per task and step."""
    step_sizes: list[float] = field(default_factory=lambda: [0.1, 0.05])
    """VPG step sizes (the last one repeats), as in the MAML evaluation."""
    horizon: Optional[int] = None
    """Episode length; null: the meta-policy's training horizon."""
    k_end: Optional[int] = None
    """Points averaged for the asymptotic performance; null: the last 10 % (at least 1)."""
    ratio_rule: str = "shift"
    """Transfer ratio offset rule of aedist_ros.learn.transfer: 'shift' or 'raw'."""

    def check(self, where: str = "") -> None:
        """Check every range."""
        from aedist_ros.learn.transfer import RATIO_RULES
        _at_least(f"{where}steps", self.steps, 1)
        _at_least(f"{where}trajs_per_task", self.trajs_per_task, 1)
        _in_range(f"{where}step_sizes", self.step_sizes, 0.0, min_len=1)
        _at_least(f"{where}horizon", self.horizon, 1, allow_none=True)
        _at_least(f"{where}k_end", self.k_end, 1, allow_none=True)
        if self.k_end is not None and self.k_end > self.steps + 1:
            raise ReproduceConfigError(f"{where}k_end ({self.k_end}) exceeds the curve length "
                                       f"steps + 1 = {self.steps + 1}")
        _one_of(f"{where}ratio_rule", self.ratio_rule, RATIO_RULES)


@dataclass
class AEDistSection(Section):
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

    def check(self, where: str = "") -> None:
        """Check every field and that the Algorithm 1 settings build."""
        _one_of(f"{where}score_on", self.score_on, SCORE_ON)
        _at_least(f"{where}source_trajs_per_task", self.source_trajs_per_task, 1)
        _no_mode_or_seed(f"{where}algorithm1", self.algorithm1)
        a1_config(self.algorithm1, {}, "vanilla", 0, where.rstrip("."))


@dataclass
class GuidedSection(Section):
    """The Algorithm 1 training runs (guided_ae, aedist_guided_maml, mutual)."""

    iterations: Optional[int] = None
    """Meta-iterations of every guided run and of its vanilla baseline; null: the vanilla
    meta-policy's num_iterations."""
    algorithm1: dict = field(default_factory=dict)
    """Algorithm1Config keys for the guided modes, on top of aedist.algorithm1 (c, b,
    normalisation, score_on, ...)."""

    def check(self, where: str = "") -> None:
        """Check the iterations and that the modes are not set here."""
        _at_least(f"{where}iterations", self.iterations, 1, allow_none=True)
        _no_mode_or_seed(f"{where}algorithm1", self.algorithm1)

    def check_modes(self, where: str, shared: Mapping[str, Any]) -> None:
        """Check that each guided mode's settings build on top of ``shared``."""
        for mode in ("guided_ae", "aedist_guided_maml", "mutual"):
            a1_config(shared, self.algorithm1, mode, 0, where)


@dataclass
class ManyTasksSection(Section):
    """AEDist and its variants against transfer metrics over many target tasks."""

    enabled: bool = True
    """Run this part."""
    ant_directions: list[float] = field(default_factory=lambda: [1.0, -1.0])
    """ant_direction targets (+1 / -1) of the Ant meta-policy."""
    ant_velocities: list[float] = field(default_factory=lambda: [0.5 * i for i in range(7)])
    """ant_velocity targets (m/s, in the family's velocity range [0, 3]) of the Ant
    meta-policy (out of its training distribution when it was meta-trained on directions)."""
    tensegrity_inclines: list[float] = field(default_factory=lambda: [5.0 * i for i in range(7)])
    """tensegrity_incline targets (degrees, in the family's range [-30, 30]) of the
    tensegrity meta-policy."""
    steps: Optional[int] = None
    """Fine-tuning steps of the learning curves; null: transfer.steps."""
    trajs_per_task: Optional[int] = None
    """Trajectories per task and fine-tuning step; null: transfer.trajs_per_task."""
    metrics: list[str] = field(default_factory=lambda: list(METRIC_KINDS))
    """Distance metrics compared (kinds of aedist_ros.metric: ae, vae, recurrent, rbm)."""
    metric_configs: dict = field(default_factory=dict)
    """Per kind, metric hyperparameters ('ae' defaults to aedist.algorithm1.metric_config)."""
    bootstrap: int = 1000
    """Bootstrap resamples (over tasks) of each Spearman correlation."""
    ci: float = 0.95
    """Coverage of the bootstrap percentile interval."""

    def check(self, where: str = "") -> None:
        """Check every range and every metric config."""
        _in_range(f"{where}ant_directions", self.ant_directions, -1, 1)
        if any(d not in (-1.0, 1.0) for d in self.ant_directions):
            raise ReproduceConfigError(f"{where}ant_directions entries must be -1 or +1, got "
                                       f"{self.ant_directions}")
        _in_range(f"{where}ant_velocities", self.ant_velocities,
                  *_range_of("ant_velocity", "velocity"))
        _in_range(f"{where}tensegrity_inclines", self.tensegrity_inclines,
                  *_range_of("tensegrity_incline", "incline"))
        n = len(self.ant_directions) + len(self.ant_velocities) + len(self.tensegrity_inclines)
        if self.enabled and n < 3:
            raise ReproduceConfigError(f"{where.rstrip('.')} needs at least 3 target tasks for "
                                       f"a rank correlation, got {n}")
        _at_least(f"{where}steps", self.steps, 1, allow_none=True)
        _at_least(f"{where}trajs_per_task", self.trajs_per_task, 1, allow_none=True)
        if not self.metrics:
            raise ReproduceConfigTypeError(f"{where}metrics must be a non-empty list of "
                                           f"metric kinds ({', '.join(METRIC_KINDS)})")
        for k in self.metrics:
            _one_of(f"{where}metrics entry", k, METRIC_KINDS)
        self.metrics = list(dict.fromkeys(self.metrics))
        for k, cfg in self.metric_configs.items():
            _one_of(f"{where}metric_configs key", k, METRIC_KINDS)
            _metric_builds(f"{where}metric_configs.{k}", k, cfg)
        _at_least(f"{where}bootstrap", self.bootstrap, 0)
        if not 0 < self.ci < 1:
            raise ReproduceConfigError(f"{where}ci must be a number in (0, 1), got {self.ci!r}")


def _metric_builds(name: str, kind: str, cfg: Any) -> None:
    from aedist_ros.metric import make_metric
    if cfg is not None and not isinstance(cfg, Mapping):
        raise ReproduceConfigTypeError(f"{name} must be a mapping with string keys, got {cfg!r}")
    try:
        make_metric(kind, **dict(cfg or {}))
    except (TypeError, ValueError) as exc:
        raise ReproduceConfigError(f"{name}: {exc}") from None


@dataclass
class InclineSection(Section):
    """The tensegrity incline study (transfer matrix vs AEDist matrix, clusters)."""

    enabled: bool = True
    """Run this part."""
    inclines: list[float] = field(default_factory=lambda: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0,
                                                           30.0])
    """The incline sweep in degrees (at least 2, in the family's range [-30, 30])."""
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

    def check(self, where: str = "") -> None:
        """Check every range."""
        _in_range(f"{where}inclines", self.inclines, *_range_of("tensegrity_incline", "incline"),
                  min_len=2)
        if len(set(self.inclines)) != len(self.inclines):
            raise ReproduceConfigError(f"{where}inclines has repeats: {self.inclines}")
        _at_least(f"{where}eval_steps", self.eval_steps, 0)
        _at_least(f"{where}trajs_per_task", self.trajs_per_task, 1)
        _at_least(f"{where}horizon", self.horizon, 1, allow_none=True)
        _at_least(f"{where}train_episodes", self.train_episodes, 1)
        _at_least(f"{where}eval_episodes", self.eval_episodes, 1)
        _one_of(f"{where}metric", self.metric, METRIC_KINDS)
        _metric_builds(f"{where}metric_config", self.metric, self.metric_config)
        _at_least(f"{where}n_clusters", self.n_clusters, 1)
        if self.n_clusters > len(self.inclines):
            raise ReproduceConfigError(f"{where}n_clusters ({self.n_clusters}) exceeds the "
                                       f"number of inclines ({len(self.inclines)})")


@dataclass
class BagsSection(Section):
    """Recording the rollouts behind each result as rosbag2 (MCAP) bags."""

    enabled: bool = True
    """Write the bags."""
    learner_steps: str = "ends"
    """Fine-tuning rollouts recorded per learner: 'ends' (step 0 and step K), 'all' (every
    step; large) or 'none' (only D and D_i)."""
    trajs_per_batch: Optional[int] = None
    """At most this many trajectories of every recorded batch (the first ones); null: all."""

    def check(self, where: str = "") -> None:
        """Check every field."""
        _one_of(f"{where}learner_steps", self.learner_steps, LEARNER_STEPS)
        _at_least(f"{where}trajs_per_batch", self.trajs_per_batch, 1, allow_none=True)


@dataclass
class ReproduceConfig(Section):
    """Every setting of a reproduce run (sections documented in their specs)."""

    preset_dir: ClassVar[str] = "reproduce"
    preset_kind: ClassVar[str] = "reproduce"

    preset: str = ""
    """Name of the preset (informational)."""
    description: str = ""
    """Free text (informational)."""
    smoke: bool = False
    """A smoke configuration: tiny budgets whose numbers are NOT evidence (REPORT.md says so
    in its first lines)."""
    expected_wall_time: str = ""
    """Expected wall time of the whole run, as documented for the preset (informational)."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """Study seeds; the first drives parts 1-3, every seed the beyond-the-paper parts. Seed i
    uses the i-th ``--checkpoint`` when given, otherwise trains its own meta-policy."""
    parts: list[str] = field(default_factory=lambda: list(PARTS))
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

    def check(self, where: str = "") -> None:
        """Check the top-level fields and what needs more than one section."""
        if not self.seeds or any(s < 0 for s in self.seeds):
            raise ReproduceConfigTypeError(f"seeds must be a non-empty list of integers >= 0, "
                                           f"got {self.seeds!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ReproduceConfigError(f"seeds has repeats: {self.seeds}")
        if not self.parts:
            raise ReproduceConfigTypeError(f"parts must be a non-empty list of "
                                           f"{', '.join(PARTS)}, got {self.parts!r}")
        for p in self.parts:
            _one_of("parts entry", p, PARTS)
        self.parts = [p for p in PARTS if p in self.parts]
        _at_least("torch_threads", self.torch_threads, 1)
        for group, fam in GROUP_FAMILIES.items():
            getattr(self, group).check_family(group, fam)
        self.guided.check_modes("guided", self.aedist.algorithm1)


#: top-level section name -> its spec
SECTIONS = OrderedDict((name, tp) for name, tp in ReproduceConfig.field_types().items()
                       if isinstance(tp, type) and issubclass(tp, Section))


#: strict-JSON form of a value (the spine's, :func:`aedist_ros.spec.jsonable`)
_jsonable = jsonable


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


def available_presets() -> list[str]:
    """Names of the reproduce presets in ``params/reproduce``."""
    return ReproduceConfig.available_presets()


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """``data`` with dotted overrides applied (``transfer.steps``, ``ant.overrides.horizon``)."""
    return ReproduceConfig.apply_overrides(data, overrides)


def load_reproduce_config(name_or_path: Union[str, os.PathLike],
                          overrides: Optional[Mapping[str, Any]] = None) -> ReproduceConfig:
    """Load a preset (a name in ``params/reproduce`` or a YAML path), apply dotted
    ``overrides`` and validate. Unknown presets, sections and keys raise
    :class:`ReproduceConfigError`; a missing YAML path raises FileNotFoundError."""
    path = ReproduceConfig.preset_path(name_or_path)
    try:
        return ReproduceConfig.load(path, overrides)
    except ReproduceConfigError as exc:
        if str(exc).startswith(("reproduce preset", "preset")):
            raise
        raise type(exc)(f"preset {path!r}: {exc}") from None


def guided_maml_config(cfg: ReproduceConfig, seed: int):
    """MAMLConfig of the Algorithm 1 training runs: the preset's ``ant`` config (not a given
    checkpoint's, so the preset fixes their budget) with ``guided.iterations``."""
    base = cfg.ant.maml_config(seed, "ant")
    return base.replace(num_iterations=cfg.guided.iterations or base.num_iterations)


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
