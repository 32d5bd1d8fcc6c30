"""The state of one reproduce run: the :class:`Run` (budgets, experts, bags, logs), the
meta-policies (trained, resumed or loaded), run directories and their tags, and what an
earlier run left to resume.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Optional, Sequence, Union

from aedist_ros.sim.families import task_id as _task_id, task_label
from aedist_ros.experiments.reproduce.presets import (GROUP_FAMILIES,
                                                      ReproduceConfig, ReproduceConfigError,
                                                      _jsonable)

if TYPE_CHECKING:  # the bag writer is ROS-side; only its type is named here
    from aedist_ros.ros.episode_bag import BagRecorder


def meta_run_dir(work: Union[str, Path], group: str, seed: int) -> Path:
    """``<work>/runs/<group>_vanilla_s<seed>``: where the vanilla meta-policy of ``group``
    ('ant' or 'tensegrity') for study seed ``seed`` trains (its ``meta/`` job, see
    :mod:`.jobs`) and where the parts load it from."""
    return Path(work) / "runs" / f"{group}_vanilla_s{int(seed)}"


def guided_run_dir(work: Union[str, Path], mode: str, seed: int,
                   iterations: Optional[int] = None) -> Path:
    """``<work>/runs/ant_<mode>_s<seed>`` of a guided run (Algorithm 1 ``mode``), or
    ``ant_vanilla_<N>it_s<seed>`` for the vanilla baseline retrained at ``iterations``."""
    if mode == "vanilla":
        return Path(work) / "runs" / f"ant_vanilla_{int(iterations)}it_s{int(seed)}"
    return Path(work) / "runs" / f"ant_{mode}_s{int(seed)}"


def derive_seed(seed: int, *labels: Any) -> int:
    """Independent 31-bit seed for one purpose (see sanity.derive_seed)."""
    from aedist_ros.experiments.sanity import derive_seed as _derive
    return _derive(int(seed), *labels)


#: a task's codec id and its short label: the family record's (aedist_ros.sim.families)
task_id = _task_id


_label = task_label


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
    resumed_at: Optional[int] = None
    """Trained here: the iteration an earlier session had reached (None: from scratch)."""


def trained_source(rel: str, resumed_at: Optional[int]) -> str:
    """The ``source`` of a meta-policy trained in ``rel`` (resumed at an iteration or not)."""
    if resumed_at is None:
        return f"trained here ({rel})"
    return f"trained here ({rel}, resumed at iteration {resumed_at})"


def with_workers(cfg: Any, workers: Optional[int]) -> Any:
    """``cfg`` with ``num_workers=workers`` when it leaves the sampler workers open (None)
    and ``workers`` is given: a job runs as many sampler workers as the CPUs it declared
    (results do not depend on the number, see :mod:`aedist_ros.sim.parallel`)."""
    if workers is None or getattr(cfg, "num_workers", 0) is not None:
        return cfg
    return cfg.replace(num_workers=int(workers))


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
        self.workers: Optional[int] = None
        """Sampler workers where a config leaves them open (None: every core)."""
        self.job_metas: dict = {}
        """(group, seed index) -> result of the ``meta/`` job that trained it (:mod:`.jobs`);
        such a meta-policy is loaded from its run directory, not trained here."""
        self.owned_metas: set = set()
        """The (group, seed index) whose training steps this part's budget counts (the first
        part in PARTS order that uses it, as when the parts ran one after the other)."""
        self.job_experts: dict = {}
        """(family, expert task name) -> result of the ``expert/`` job that trained it."""
        self.vanilla_elsewhere = False
        """The vanilla part runs in another job of this run: guided_ae recomputes its
        transfer curves uncounted (its budget has them)."""

    # -- bookkeeping -------------------------------------------------------------------------
    def log(self, msg: str) -> None:
        """A progress line on stderr."""
        if self.progress:
            t = time.perf_counter() - self._t0
            print(f"reproduce: {t:7.1f}s [{self.section}] {msg}", file=sys.stderr, flush=True)

    def count(self, n: int) -> None:
        """Add ``n`` environment steps to the current section's budget."""
        self.env_steps[self.section] = self.env_steps.get(self.section, 0) + int(n)

    @contextmanager
    def uncounted(self) -> Iterator[None]:
        """Steps sampled inside are left out of the budget (work another part counts)."""
        section, self.section = self.section, "_uncounted"
        try:
            yield
        finally:
            self.env_steps.pop("_uncounted", None)
            self.section = section

    def rel(self, p: Union[str, Path]) -> str:
        """``p`` relative to the output directory when inside it."""
        return rel_to(self.out, p)

    def tap(self, family: str, meta_cfg: Any, trajs: int, horizon: int) -> TapSampler:
        """A counting sampler of ``family`` with the meta-policy's sampler settings."""
        from aedist_ros.learn.sampler import BatchSampler
        from aedist_ros.sim.parallel import resolve_num_workers
        inner = BatchSampler(family, int(trajs), int(horizon), meta_cfg.env_kwargs,
                             gamma=meta_cfg.gamma, gae_lambda=meta_cfg.gae_lambda,
                             baseline_reg=meta_cfg.baseline_reg,
                             normalize_advantages=meta_cfg.normalize_advantages,
                             max_envs=meta_cfg.max_envs, fill_steps=meta_cfg.fill_steps,
                             num_workers=resolve_num_workers(
                                 with_workers(meta_cfg, self.workers).num_workers))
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
        family = GROUP_FAMILIES[group]
        if seed_index < len(ckpts):
            mp = load_meta_checkpoint(ckpts[seed_index], family)
            self.log(f"{group} meta-policy (seed {seed}) from {mp.source}")
        elif key in self.job_metas:
            mp = self._meta_from_job(group, seed_index, section.maml_config(seed, group))
        else:
            cfg = section.maml_config(seed, group)
            run_dir = meta_run_dir(self.work, group, seed)
            self.log(f"training the {group} meta-policy: MAML on {cfg.family}, "
                     f"{cfg.num_iterations} iterations, seed {seed}")
            mp = train_meta(cfg, run_dir, self, workers=self.workers)
        self._metas[key] = mp
        return mp

    def _meta_from_job(self, group: str, seed_index: int, cfg: Any) -> MetaPolicy:
        """The meta-policy its ``meta/`` job trained, read from the run directory; its
        source and training steps are the job's (counted when this part owns them)."""
        job = self.job_metas[(group, seed_index)]
        run_dir = meta_run_dir(self.work, group, self.cfg.seeds[seed_index])
        mp = load_trained_run(cfg, run_dir)
        mp.env_steps = int(job["env_steps"])
        mp.resumed_at = job.get("resumed_at")
        mp.source = trained_source(self.rel(run_dir), mp.resumed_at)
        if (group, seed_index) in self.owned_metas:
            self.count(mp.env_steps)
        self.log(f"{group} meta-policy (seed {self.cfg.seeds[seed_index]}) from its job: "
                 f"{mp.source}")
        return mp

    # -- experts -----------------------------------------------------------------------------
    def library(self, family: str):
        """The expert library of ``family`` (trains missing experts into the cache)."""
        if family not in self._libraries:
            from aedist_ros.learn.experts import ExpertLibrary
            cfg = with_workers(self.cfg.experts.expert_config(family), self.workers)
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
        job = self.job_experts.get((family, target.name))
        if job is not None and job["trained_here"]:
            cached = False   # its job trained it for this run
        used[target.name] = {"trained_here": not cached, "training_env_steps": steps,
                             "cache": self.rel(lib.root)}
        if not cached:
            self.count(steps)
            self.log(f"trained expert {target.name} ({lib.config.iterations} TRPO iterations)")

    def seed_used(self, family: str, results: Sequence[Mapping[str, Any]]) -> None:
        """Mark the experts of ``results`` (``expert/`` job results) as used by an earlier
        part: they are listed, and their training counted there, not here."""
        lib = self.library(family)
        used = self.used_experts.setdefault(family, OrderedDict())
        for r in results:
            used.setdefault(r["expert"], {"trained_here": bool(r["trained_here"]),
                                          "training_env_steps": int(r["training_env_steps"]),
                                          "cache": self.rel(lib.root)})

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
        info = {"family": family, "config_hash": lib.config_hash, "iterations": c.iterations,
                "trajs_per_task": c.trajs_per_task, "horizon": c.horizon,
                "hidden_sizes": list(c.hidden_sizes), "lookup": c.lookup,
                "cache": self.rel(lib.root), "proxy": bool(self.cfg.smoke)}
        return with_used(info, self.used_experts.get(family, {}))

    def meta_rows(self) -> dict:
        """The budget's rows of the meta-policies this run used (trained or loaded)."""
        return {f"{g}_seed{self.cfg.seeds[i]}": {
                    "source": m.source, "training_env_steps": m.env_steps,
                    **({"checkpoint_training": m.earlier} if m.earlier else {})}
                for (g, i), m in self._metas.items()}

    # -- bags --------------------------------------------------------------------------------
    def bag(self, name: str, dt: float = 0.05) -> Optional[BagRecorder]:
        """A new bag ``<work>/bags/<name>`` (None when bags are off)."""
        if not self.cfg.bags.enabled:
            return None
        path = self.work / "bags" / name
        if path.exists():
            import shutil
            shutil.rmtree(path)
        from aedist_ros.ros.episode_bag import BagRecorder as recorder   # ROS side, lazily
        return recorder(path, dt, self.cfg.bags.trajs_per_batch)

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


def rel_to(out: Union[str, Path], p: Union[str, Path]) -> str:
    """``p`` relative to ``out`` when inside it, else as given."""
    p = Path(p)
    try:
        return str(p.resolve().relative_to(Path(out).resolve()))
    except ValueError:
        return str(p)


def with_used(info: Mapping[str, Any], used: Mapping[str, Any]) -> dict:
    """An expert family's report entry ``info`` with the experts in ``used`` that come from
    its cache, and their counts."""
    used = {k: v for k, v in used.items() if v.get("cache") == info["cache"]}
    return {**info, "used": used, "n_used": len(used),
            "n_trained_here": sum(1 for v in used.values() if v["trained_here"]),
            "training_env_steps_used": int(sum(v["training_env_steps"]
                                               for v in used.values()))}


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


def load_trained_run(cfg: Any, run_dir: Path) -> MetaPolicy:
    """The finished run in ``run_dir`` (its last checkpoint and curve), read only: what
    :func:`train_meta` returns for it, without a trainer that rewrites its files."""
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    last = Path(run_dir) / "checkpoints" / "last.safetensors"
    if not _resumable(cfg, Path(run_dir)):
        raise CheckpointError(f"{str(last)!r} is not a finished run of this config (was the "
                              "run directory removed after its job finished? then remove "
                              "the job cache <work>/jobs too)")
    ckpt = load_checkpoint(last)
    done = int(ckpt.state.get("iteration", -1))
    if done != cfg.num_iterations:
        raise CheckpointError(f"{str(last)!r} stopped at iteration {done} of "
                              f"{cfg.num_iterations}")
    rows = json.loads((Path(run_dir) / "curve.json").read_text())
    history = [r for r in rows if r.get("iteration", math.inf) < done]
    return MetaPolicy(ckpt.make_policy(), cfg, trained_source(str(run_dir), None), history,
                      int(ckpt.state.get("env_steps", 0)), str(last))


def train_meta(cfg: Any, run_dir: Path, run: Optional[Run] = None, hooks: Sequence[Any] = (),
               tag: Optional[Mapping[str, Any]] = None,
               workers: Optional[int] = None) -> MetaPolicy:
    """Train a MAML run with ``hooks`` (described by ``tag``, :func:`run_tag`; default
    vanilla) into ``run_dir``.

    A ``run_dir`` whose last checkpoint (saved every iteration) ``cfg`` and ``tag`` may
    continue (see :func:`_resumable`) -- an interrupted or finished earlier ``reproduce`` with
    the same ``--work``, or its ``meta/`` job -- is resumed from it (a finished run is only
    loaded); anything else there is replaced. ``workers``: sampler workers when ``cfg``
    leaves them open (:func:`with_workers`). The budget counts the run's total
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
    trainer = Trainer(with_workers(cfg, workers), run_dir, hooks=list(hooks), resume=resume)
    rel = run.rel(run_dir) if run is not None else str(run_dir)
    resumed_at = trainer.iteration if resume else None
    source = trained_source(rel, resumed_at)
    if resume and run is not None:
        run.log(f"resuming {rel} at iteration {trainer.iteration} of {cfg.num_iterations}")
    trainer.train()
    if run is not None:
        run.count(trainer.env_steps)
    trainer.sampler.close()
    return MetaPolicy(trainer.policy, cfg, source,
                      [dict(r) for r in trainer.history], trainer.env_steps,
                      str(run_dir / "checkpoints" / "last.safetensors"), resumed_at=resumed_at)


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


#: MAMLConfig fields that may differ between two runs whose curves are compared row by row
_COMPARABLE_EXEMPT = ("num_iterations", "checkpoint_interval", "eval_interval", "description",
                      "preset", "torch_threads", "max_envs", "num_workers")


def _same_run_config(a: Any, b: Any) -> bool:
    da = {k: v for k, v in a.to_dict().items() if k not in _COMPARABLE_EXEMPT}
    db = {k: v for k, v in b.to_dict().items() if k not in _COMPARABLE_EXEMPT}
    return da == db
