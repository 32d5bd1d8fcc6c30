"""Common interface of the transfer metrics: :class:`TransferMetric` and :class:`DistanceResult`.

A metric is trained on the tuples of a SOURCE task (``fit``) and scores a TARGET task (``score``):
the distance source -> target is the mean per-sample reconstruction error of the target's tuples,
standardised with the source statistics (see :mod:`aedist_ros.metric.data`). Lower means the
target looks more like the source.

Conventions shared by every metric:
  * scoring units are tuples (``ae``, ``vae``, ``rbm``) or windows of consecutive tuples
    (``recurrent``); a target with fewer than ``config.min_samples`` units gives
    ``status='insufficient_data'`` and ``value=None`` (never a NaN);
  * scoring is batched (``config.score_batch_size``) and independent of row order (the mean is
    an exactly rounded ``math.fsum``);
  * ``fit(sample_weight=w)`` scales each sample's loss by ``w_i`` (Algorithm 1, line 14 of the
    seed paper: ``L_AE = c * t(T->T_i) * L_AE`` for the samples of task ``i``); the minibatch loss
    is ``sum_i w_i * l_i / batch_size``;
  * ``fit(warm_start=True)`` continues training the existing model (and keeps its source
    standardiser, so scores stay comparable between the trainer's meta-iterations);
  * one seed (``config.seed`` or the ``seed``/``rng`` argument of ``fit``) fixes initialisation,
    the held-out split, shuffling and sampling: the same seed gives identical results. Global RNG
    state (torch, numpy) is neither used nor changed;
  * ``save``/``load`` use safetensors for tensors and a JSON document (config, standardiser,
    history, RNG state) stored in the safetensors header and copied to a ``<path>.json`` sidecar
    for reading; nothing is pickled.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Any, ClassVar, Dict, Optional, Union

import numpy as np
import torch
from torch import nn

from aedist_ros.seeding import spawn_seeds
from aedist_ros.spec import Spec, is_int, is_number
from aedist_ros.metric.data import RngLike, Standardizer, TransitionSet

__all__ = ["TransferMetric", "DistanceResult", "MetricConfig", "NotFittedError",
           "TrainingDivergedError", "FitInterrupted", "make_metric", "load_metric", "metric_kinds",
           "register_metric", "FORMAT"]

FORMAT = "aedist_ros.metric/1"
_META_KEY = "aedist_ros_metric"
_REGISTRY: Dict[str, type] = {}


class NotFittedError(ValueError, RuntimeError):
    """A metric was used (score, save, ...) before ``fit`` or ``load``."""


class TrainingDivergedError(FloatingPointError):
    """The training loss became NaN or inf (lower ``lr`` or check the data scale)."""


class FitInterrupted(RuntimeError):
    """``fit(stop=...)``: ``stop()`` returned True before an epoch (the fit is abandoned)."""


# --------------------------------------------------------------------------- results
@dataclass
class DistanceResult:
    """The distance from a metric's source to one target.

    Fields:
      value:     mean per-sample reconstruction error (float), or None when
                 ``status == 'insufficient_data'``.
      per_dim:   (D,) mean squared reconstruction error per tuple dimension (standardised
                 units), or None when insufficient.
      dim_names: name of every tuple dimension (``s.x``, ``a[0]``, ``s_next.x`` ...).
      n:         number of scoring units (tuples, or windows for the recurrent metric).
      status:    'ok' or 'insufficient_data'.
      message:   human-readable explanation ('' when ok).
      std:       standard deviation of the per-sample errors (None when insufficient).
      kind:      metric kind that produced the result ('ae', 'vae', 'recurrent', 'rbm').
    """

    value: Optional[float]
    per_dim: Optional[np.ndarray]
    dim_names: list
    n: int
    status: str = "ok"
    message: str = ""
    std: Optional[float] = None
    kind: str = ""

    @property
    def ok(self) -> bool:
        """True when a distance was computed."""
        return self.status == "ok"

    def top_dims(self, k: int = 5) -> list:
        """The ``k`` tuple dimensions with the largest error as ``[(name, error), ...]``."""
        if self.per_dim is None:
            return []
        order = np.argsort(-self.per_dim, kind="stable")[:k]
        return [(self.dim_names[i], float(self.per_dim[i])) for i in order]

    def to_dict(self) -> dict:
        """JSON-ready dict (per_dim as a list, or None)."""
        return {"value": self.value, "n": self.n, "status": self.status,
                "message": self.message, "std": self.std, "kind": self.kind,
                "per_dim": None if self.per_dim is None else [float(v) for v in self.per_dim],
                "dim_names": list(self.dim_names)}


# --------------------------------------------------------------------------- configs
_is_int, _is_num = is_int, is_number   # the spine's type tests


def check_int(name: str, v: Any, lo: int, allow_none: bool = False, error: type = ValueError,
              none_word: str = "None") -> None:
    """Raise ``error`` unless ``v`` is an int >= ``lo`` (or None when allowed)."""
    if v is None and allow_none:
        return
    if not _is_int(v) or v < lo:
        extra = f" or {none_word}" if allow_none else ""
        raise error(f"{name} must be an integer >= {lo}{extra}, got {v!r}")


def check_float(name: str, v: Any, lo: float, hi: float = math.inf,
                lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise unless ``v`` is a finite number in the given interval."""
    ok = _is_num(v) and math.isfinite(float(v))
    if ok:
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must be a finite number in {lb}{lo}, {hi}{rb}, got {v!r}")


def check_choice(name: str, v: Any, allowed: tuple) -> None:
    """Raise unless ``v`` is one of ``allowed``."""
    if v not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {v!r}")


@dataclass
class MetricConfig(Spec):
    """Hyperparameters shared by every metric (subclasses add their own)."""

    what: ClassVar[str] = "metric config"
    strict_types: ClassVar[bool] = False   # check() names type and range in one message

    epochs: int = 100
    """Maximum training epochs per ``fit`` call (early stopping may end sooner)."""
    batch_size: int = 256
    """Training minibatch size, in scoring units (tuples, or windows for 'recurrent')."""
    lr: float = 1e-3
    """Learning rate (Adam; for 'rbm' the contrastive-divergence step size)."""
    weight_decay: float = 0.0
    """L2 penalty (Adam ``weight_decay``; for 'rbm' the decay on the weight matrix)."""
    val_fraction: float = 0.1
    """Fraction of each task's source episodes held out for early stopping (0 disables)."""
    patience: int = 10
    """Epochs without a relative val improvement > ``min_delta`` before stopping (0 = never)."""
    min_delta: float = 1e-4
    """Relative improvement of the held-out loss that resets the patience counter."""
    restore_best: bool = True
    """After training, restore the parameters with the lowest held-out loss."""
    min_samples: int = 32
    """A target with fewer scoring units than this gets ``status='insufficient_data'``."""
    score_batch_size: int = 8192
    """Scoring units per forward pass in ``score`` / ``per_sample`` (memory vs speed)."""
    seed: int = 0
    """Seed of initialisation, held-out split, shuffling and sampling (``fit`` may override)."""
    device: str = "cpu"
    """Torch device for training and scoring ('cpu', 'cuda', 'cuda:0', ...)."""

    def check(self, where: str = "") -> None:
        """Check every field (ValueError naming the field and what is allowed)."""
        check_int("epochs", self.epochs, 1)
        check_int("batch_size", self.batch_size, 1)
        check_float("lr", self.lr, 0.0, lo_open=True)
        check_float("weight_decay", self.weight_decay, 0.0)
        check_float("val_fraction", self.val_fraction, 0.0, 1.0, hi_open=True)
        check_int("patience", self.patience, 0)
        check_float("min_delta", self.min_delta, 0.0, 1.0, hi_open=True)
        if not isinstance(self.restore_best, (bool, np.bool_)):
            raise ValueError(f"restore_best must be true or false, got {self.restore_best!r}")
        check_int("min_samples", self.min_samples, 1)
        check_int("score_batch_size", self.score_batch_size, 1)
        check_int("seed", self.seed, 0)
        if not isinstance(self.device, str):
            raise ValueError(f"device must be a torch device string like 'cpu' or 'cuda', "
                             f"got {self.device!r}")
        try:
            torch.device(self.device)
        except (RuntimeError, ValueError):
            raise ValueError(f"device must be a torch device string like 'cpu' or 'cuda', "
                             f"got {self.device!r}") from None


def make_config(cls: type, kind: str, config: Any = None, overrides: Optional[dict] = None):
    """Build a config dataclass from an instance or dict plus keyword overrides.

    Unknown keys raise ValueError listing the allowed ones; lists become tuples for tuple fields.
    """
    values: dict = {}
    if config is not None:
        if isinstance(config, cls):
            values = config.to_dict()
        elif isinstance(config, dict):
            values = dict(config)
        else:
            raise TypeError(f"config for {kind!r} must be a {cls.__name__} or a dict, "
                            f"got {type(config)!r}")
    values.update(overrides or {})
    unknown = sorted(set(values) - set(cls.field_names()))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} for metric kind {kind!r}; "
                         f"allowed keys: {cls.field_names()}")
    return cls.from_dict(values)


# --------------------------------------------------------------------------- helpers
def init_module(module: nn.Module, gen: torch.Generator) -> None:
    """Re-initialise Linear and GRU parameters from ``gen`` (torch's default schemes)."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear):
                nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=gen)
                if m.bias is not None:
                    bound = 1.0 / math.sqrt(m.in_features) if m.in_features else 0.0
                    nn.init.uniform_(m.bias, -bound, bound, generator=gen)
            elif isinstance(m, nn.GRU):
                bound = 1.0 / math.sqrt(m.hidden_size)
                for p in m.parameters():
                    nn.init.uniform_(p, -bound, bound, generator=gen)


_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "gelu": nn.GELU,
                "silu": nn.SiLU, "leaky_relu": nn.LeakyReLU}


def activation(name: str) -> nn.Module:
    """A fresh activation module by name (see ``ACTIVATIONS``)."""
    return _ACTIVATIONS[name]()


ACTIVATIONS = tuple(_ACTIVATIONS)


def mlp(sizes: list, act: str, out_act: bool = False) -> nn.Sequential:
    """Linear layers ``sizes[0] -> ... -> sizes[-1]`` with ``act`` between them."""
    layers: list = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or out_act:
            layers.append(activation(act))
    return nn.Sequential(*layers)


def check_sample_weight(w: Any, n: int) -> Optional[np.ndarray]:
    """Validate per-sample weights: shape (n,), finite, >= 0, not all zero."""
    if w is None:
        return None
    arr = np.asarray(w)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"sample_weight must be a numeric array of shape ({n},), "
                        f"got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.shape != (n,):
        raise ValueError(f"sample_weight must have shape ({n},) (one weight per source tuple), "
                         f"got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(f"sample_weight has {int(bad.sum())} NaN/inf value(s); weights must "
                         f"be finite and >= 0")
    if (arr < 0).any():
        raise ValueError(f"sample_weight has {int((arr < 0).sum())} negative value(s) "
                         f"(min {arr.min():.4g}); weights must be finite and >= 0")
    if not (arr > 0).any():
        raise ValueError("sample_weight is all zero; at least one weight must be > 0")
    return arr


def register_metric(cls: type) -> type:
    """Class decorator adding a TransferMetric subclass to the ``make_metric`` registry."""
    _REGISTRY[cls.kind] = cls
    return cls


def metric_kinds() -> list:
    """The registered metric kinds, e.g. ``['ae', 'vae', 'recurrent', 'rbm']``."""
    return list(_REGISTRY)


def make_metric(kind: str, **config: Any) -> "TransferMetric":
    """A new, unfitted metric of ``kind`` ('ae', 'vae', 'recurrent', 'rbm') with ``config``."""
    if kind not in _REGISTRY:
        raise ValueError(f"unknown metric kind {kind!r}; allowed kinds: {metric_kinds()}")
    return _REGISTRY[kind](**config)


def load_metric(path: Union[str, os.PathLike]) -> "TransferMetric":
    """Load any metric saved with :meth:`TransferMetric.save` (dispatches on its kind)."""
    return TransferMetric.load(path)


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_ready(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


# --------------------------------------------------------------------------- the interface
class TransferMetric:
    """Base class: a reconstruction-error distance trained on source tuples.

    Subclasses set ``kind`` and ``Config`` and implement ``_resolve_arch``, ``_build_model``,
    ``_sample_losses`` (training loss per unit) and ``_batch_errors`` (scoring); the recurrent
    metric also overrides ``_make_units`` / ``_count_units``; the RBM overrides ``_train_epoch``.

    Construct with keyword hyperparameters (``AEDist(latent=8, epochs=50)``) or a config
    dataclass / dict (``AEDist(config)``); unknown keys raise ValueError.
    """

    kind: ClassVar[str] = "base"
    Config: ClassVar[type] = MetricConfig
    unit_name: ClassVar[str] = "tuple"
    _flat_units: ClassVar[bool] = True

    def __init__(self, config: Any = None, **overrides: Any) -> None:
        self._config = make_config(self.Config, self.kind, config, overrides)
        self.model: Optional[nn.Module] = None
        self.standardizer: Optional[Standardizer] = None
        self.history: list = []
        self._arch: dict = {}
        self._ds: Optional[int] = None
        self._da: Optional[int] = None
        self._dim_names: list = []
        self._source_shape: Optional[tuple] = None
        self._gen: Optional[torch.Generator] = None
        self._np_rng: Optional[np.random.Generator] = None
        self._optimizer: Optional[torch.optim.Optimizer] = None
        self._n_fits = 0
        self.train_rows_: Optional[np.ndarray] = None
        self.val_rows_: Optional[np.ndarray] = None

    # ------------------------------------------------------------------ properties
    @property
    def config(self):
        """A copy of the hyperparameter dataclass."""
        return copy.deepcopy(self._config)

    @property
    def is_fitted(self) -> bool:
        """True after ``fit`` or ``load``."""
        return self.model is not None

    @property
    def input_dim(self) -> Optional[int]:
        """Tuple dimension ``2*ds + da`` of the source (None before fitting)."""
        return None if self._ds is None else 2 * self._ds + self._da

    @property
    def dim_names(self) -> list:
        """Names of the tuple dimensions of the source."""
        return list(self._dim_names)

    @property
    def arch(self) -> dict:
        """Architecture values resolved at the first fit (e.g. a defaulted latent size)."""
        return dict(self._arch)

    @property
    def device(self) -> torch.device:
        """The torch device of the model."""
        return torch.device(self._config.device)

    def __repr__(self) -> str:
        state = f"fitted on D={self.input_dim}" if self.is_fitted else "unfitted"
        return f"{type(self).__name__}({state}, {self._config})"

    def set_scoring(self, min_samples: Optional[int] = None,
                    score_batch_size: Optional[int] = None) -> "TransferMetric":
        """Change the scoring-only settings (e.g. after ``load``); returns ``self``."""
        changes = {k: v for k, v in (("min_samples", min_samples),
                                     ("score_batch_size", score_batch_size)) if v is not None}
        self._config = dataclasses.replace(self._config, **changes)
        return self

    # ------------------------------------------------------------------ subclass hooks
    def _resolve_arch(self, input_dim: int) -> dict:
        raise NotImplementedError

    def _build_model(self, input_dim: int) -> nn.Module:
        raise NotImplementedError

    def _sample_losses(self, xb: torch.Tensor) -> torch.Tensor:
        """Training loss per unit (B,), differentiable."""
        raise NotImplementedError

    def _batch_errors(self, xb: torch.Tensor) -> tuple:
        """Scoring: ``(per_unit (B,), per_dim_sum (D,), count)`` for one batch, no grad."""
        raise NotImplementedError

    def _make_units(self, ts: TransitionSet, x: np.ndarray) -> tuple:
        """Scoring units of ``ts`` from its standardised tuples ``x``: ``(units, rows)``."""
        return x, np.arange(len(ts))

    def _count_units(self, ts: TransitionSet) -> int:
        return len(ts)

    def _make_optimizer(self) -> Optional[torch.optim.Optimizer]:
        return torch.optim.Adam(self.model.parameters(), lr=self._config.lr,
                                weight_decay=self._config.weight_decay)

    def _extra_state(self) -> dict:
        """Extra tensors to save (e.g. RBM momentum buffers)."""
        return {}

    def _load_extra_state(self, tensors: dict) -> None:
        pass

    # ------------------------------------------------------------------ seeding
    def _seed_streams(self, seed: int) -> None:
        torch_seed, np_seed = spawn_seeds(int(seed), 2)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(torch_seed)
        self._np_rng = np.random.default_rng(np_seed)

    @staticmethod
    def _resolve_seed(rng: RngLike, seed: Optional[int]) -> Optional[int]:
        if rng is not None and seed is not None:
            raise ValueError("pass either rng or seed to fit, not both")
        if seed is not None:
            check_int("seed", seed, 0)
            return int(seed)
        if rng is None:
            return None
        if isinstance(rng, np.random.Generator):
            return int(rng.integers(0, 2 ** 63 - 1))
        check_int("rng", rng, 0)
        return int(rng)

    # ------------------------------------------------------------------ fitting
    def _check_source(self, source: Any) -> None:
        if not isinstance(source, TransitionSet):
            raise TypeError(f"source must be a TransitionSet, got {type(source)!r}")
        source.check_finite("source")

    def _check_dims(self, ts: TransitionSet, what: str) -> None:
        if (ts.ds, ts.da) != (self._ds, self._da):
            raise ValueError(
                f"{what} tuples have shape {ts.tuple_shape} (s {ts.s.shape}, a {ts.a.shape}) "
                f"but the metric was fitted on source tuples of shape {self._source_shape} "
                f"(ds={self._ds}, da={self._da}); the tuple dimensions must match")

    def _units_tensor(self, ts: TransitionSet, x: np.ndarray, w: Optional[np.ndarray]) -> tuple:
        units, rows = self._make_units(ts, x)
        ut = torch.from_numpy(np.ascontiguousarray(units, dtype=np.float32)).to(self.device)
        wt = None
        if w is not None:
            uw = w[rows] if rows.ndim == 1 else w[rows].mean(axis=1)
            wt = torch.from_numpy(uw.astype(np.float32)).to(self.device)
        return ut, wt

    def fit(self, source: TransitionSet, *, sample_weight: Any = None,
            epochs: Optional[int] = None, warm_start: bool = False, rng: RngLike = None,
            seed: Optional[int] = None, stop=None) -> "TransferMetric":
        """Train on the source tuples; returns ``self``.

        Args:
          source: the source task's transitions (finite values only).
          sample_weight: optional (N,) weights >= 0, not all zero, scaling each tuple's loss
            (Algorithm 1 line 14). A window's weight is the mean of its tuples' weights.
          epochs: overrides ``config.epochs`` for this call.
          warm_start: continue training the current model (and its standardiser and Adam
            state) instead of starting afresh; on an unfitted metric it is an ordinary fit.
            With ``restore_best`` the model then never ends with a higher held-out loss (on
            this call's held-out episodes) than it started with.
          rng / seed: re-seed this call (a numpy Generator or int; not both). Default: a fresh
            fit uses ``config.seed``; a warm start continues the metric's own random streams.
          stop: optional callable checked before every epoch; when it returns True the fit
            raises :class:`FitInterrupted` (a node shutting down does not wait for training).
        """
        cfg = self._config
        self._check_source(source)
        w = check_sample_weight(sample_weight, len(source))
        if epochs is None:
            epochs = cfg.epochs
        check_int("epochs", epochs, 1)
        new_seed = self._resolve_seed(rng, seed)
        fresh = not (warm_start and self.is_fitted)
        if fresh:
            if len(source) < 2:
                raise ValueError(f"source has {len(source)} tuple(s); fitting needs at least 2")
            arch = self._resolve_arch(source.tuple_dim)  # raises before any state changes
        else:
            self._check_dims(source, "source")
        self._stop = stop
        try:
            self._fit(source, w, epochs, fresh, new_seed, arch if fresh else None)
        except BaseException:
            if fresh:  # a failed fresh fit leaves the metric unfitted, not half-built
                self.model = None
                self.standardizer = None
                self._optimizer = None
                self._ds = self._da = self._source_shape = None
                self._dim_names = []
                self.history = []
            raise
        finally:
            self._stop = None
        return self

    def _fit(self, source: TransitionSet, w: Optional[np.ndarray], epochs: int, fresh: bool,
             new_seed: Optional[int], arch: Optional[dict]) -> None:
        cfg = self._config
        raw = None
        if fresh:
            self._seed_streams(cfg.seed if new_seed is None else new_seed)
            self._ds, self._da = source.ds, source.da
            self._dim_names = source.dim_names
            self._source_shape = source.tuple_shape
            raw = source.tuples()
            self.standardizer = Standardizer.fit(raw)
            self._arch = arch
            self.model = self._new_model()
            self._optimizer = None
            self.history = []
            self._n_fits = 0
        elif new_seed is not None:
            self._seed_streams(new_seed)
        if self._optimizer is None:
            self._optimizer = self._make_optimizer()

        x = self.standardizer.transform(raw if fresh else source.tuples())
        del raw
        tr, va = source.split_indices(cfg.val_fraction, self._np_rng)
        u_tr, w_tr = self._units_tensor(source.subset(tr), x[tr], None if w is None else w[tr])
        u_va, w_va = self._units_tensor(source.subset(va), x[va], None if w is None else w[va])
        if u_tr.shape[0] < 2:
            raise ValueError(
                f"source gives {u_tr.shape[0]} training {self.unit_name}(s) after holding out "
                f"val_fraction={cfg.val_fraction}; fitting needs at least 2 (more data, or a "
                f"smaller val_fraction / window)")
        if w_tr is not None and not bool((w_tr > 0).any()):
            raise ValueError("every training sample has weight 0 after the held-out split; "
                             "at least one training weight must be > 0")
        if w_va is not None and not bool((w_va > 0).any()):
            w_va = None
        has_val = u_va.shape[0] > 0
        self.train_rows_, self.val_rows_ = tr, va

        best = math.inf
        ref = math.inf
        best_state = None
        if has_val and not fresh:
            best = ref = self._eval_loss(u_va, w_va)
            best_state = self._clone_state()
        bad = 0
        stop = getattr(self, "_stop", None)
        for _ in range(epochs):
            if stop is not None and stop():
                raise FitInterrupted(f"{self.kind} fit stopped before epoch "
                                     f"{len(self.history) + 1}")
            t_start, c_start = time.perf_counter(), time.process_time()
            tl = self._train_epoch(u_tr, w_tr)
            if not math.isfinite(tl):
                raise TrainingDivergedError(
                    f"{self.kind} training loss became {tl} at epoch {len(self.history) + 1}; "
                    f"lower lr (now {cfg.lr}) or check the data")
            vl = self._eval_loss(u_va, w_va) if has_val else None
            self.history.append({"epoch": len(self.history) + 1, "fit": self._n_fits,
                                 "train_loss": tl, "val_loss": vl,
                                 "seconds": time.perf_counter() - t_start,
                                 "cpu_seconds": time.process_time() - c_start})
            if not has_val:
                continue
            if vl < best:
                best = vl
                best_state = self._clone_state()
            if not math.isfinite(ref) or vl < ref - cfg.min_delta * abs(ref):
                ref = vl
                bad = 0
            else:
                bad += 1
                if cfg.patience and bad >= cfg.patience:
                    break
        if has_val and cfg.restore_best and best_state is not None:
            self.model.load_state_dict(best_state)
        self._n_fits += 1

    def _new_model(self) -> nn.Module:
        with torch.random.fork_rng(devices=[]):
            model = self._build_model(self.input_dim)
        init_module(model, self._gen)
        return model.to(self.device)

    def _clone_state(self) -> dict:
        return {k: v.detach().clone() for k, v in self.model.state_dict().items()}

    def _train_epoch(self, u: torch.Tensor, w: Optional[torch.Tensor]) -> float:
        """One pass of minibatch Adam; returns the (weighted) mean training loss."""
        self.model.train()
        n = u.shape[0]
        bs = self._config.batch_size
        perm = torch.randperm(n, generator=self._gen).to(self.device)
        total = 0.0
        wsum = 0.0
        for i in range(0, n, bs):
            idx = perm[i:i + bs]
            losses = self._sample_losses(u[idx])
            if w is None:
                loss = losses.mean()
                total += float(losses.detach().sum())
                wsum += losses.shape[0]
            else:
                wb = w[idx]
                loss = (losses * wb).sum() / losses.shape[0]
                total += float((losses.detach() * wb).sum())
                wsum += float(wb.sum())
            self._optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self._optimizer.step()
        return total / wsum if wsum > 0 else 0.0

    def _eval_loss(self, u: torch.Tensor, w: Optional[torch.Tensor]) -> float:
        per, _, _ = self._score_tensor(u)
        if w is None:
            return math.fsum(per.tolist()) / max(1, per.shape[0])
        wn = w.detach().cpu().double().numpy()
        return float(np.dot(per, wn) / wn.sum())

    # ------------------------------------------------------------------ scoring
    def _check_ready(self, target: Any) -> None:
        if not self.is_fitted:
            raise NotFittedError(f"{type(self).__name__} is not fitted; call fit(source) or "
                                 f"load(path) first")
        if not isinstance(target, TransitionSet):
            raise TypeError(f"target must be a TransitionSet, got {type(target)!r}")
        self._check_dims(target, "target")
        if target.allow_nonfinite:
            target.check_finite("target")

    @torch.inference_mode()
    def _score_tensor(self, u: torch.Tensor) -> tuple:
        self.model.eval()
        n = u.shape[0]
        d = self.input_dim
        per = np.empty(n, dtype=np.float64)
        dim_sum = torch.zeros(d, dtype=torch.float64, device=self.device)
        count = 0
        bs = self._config.score_batch_size
        for i in range(0, n, bs):
            p, ds_, c = self._batch_errors(u[i:i + bs])
            per[i:i + p.shape[0]] = p.cpu().numpy()
            dim_sum += ds_
            count += c
        return per, dim_sum.cpu().numpy(), count

    @torch.inference_mode()
    def _score_stream(self, ts: TransitionSet) -> tuple:
        """Flat units: standardise and score batch by batch (no full float64 copy)."""
        self.model.eval()
        n = len(ts)
        d = self.input_dim
        bs = self._config.score_batch_size
        buf = torch.empty((min(bs, n), d), dtype=torch.float32)
        per = np.empty(n, dtype=np.float64)
        dim_sum = torch.zeros(d, dtype=torch.float64, device=self.device)
        count = 0
        # centre in float64, cast, scale in float32: the values of Standardizer.transform
        mean = torch.from_numpy(self.standardizer.mean)
        inv = torch.from_numpy(self.standardizer.inv_scale32)
        cols = []
        start = 0
        for arr in (ts.s, ts.a, ts.s_next):
            cols.append((arr, slice(start, start + arr.shape[1])))
            start += arr.shape[1]
        for i in range(0, n, bs):
            j = min(n, i + bs)
            xb = buf[:j - i]
            for arr, sl in cols:
                xb[:, sl] = torch.from_numpy(arr[i:j]).sub(mean[sl])
            xb.mul_(inv)
            p, ds_, c = self._batch_errors(xb.to(self.device))
            per[i:j] = p.cpu().numpy()
            dim_sum += ds_
            count += c
        return per, dim_sum.cpu().numpy(), count

    def _score_arrays(self, target: TransitionSet) -> tuple:
        if self._flat_units:
            per, dim_sum, count = self._score_stream(target)
        else:
            x = self.standardizer.transform(target.tuples())
            u, _ = self._units_tensor(target, x, None)
            per, dim_sum, count = self._score_tensor(u)
        if not np.isfinite(per).all():
            # a NaN/inf input always gives a non-finite error (the input is in the error term)
            target.check_finite("target")
            raise FloatingPointError(
                f"{int((~np.isfinite(per)).sum())} per-sample errors overflowed to inf/NaN on "
                f"finite target tuples (values far outside the source range?)")
        return per, dim_sum, count

    def per_sample(self, target: TransitionSet) -> np.ndarray:
        """Per-unit reconstruction error of the target, (n_units,) float64.

        Units are tuples (N of them) except for the recurrent metric (one per window).
        An empty target gives an empty array.
        """
        self._check_ready(target)
        if self._count_units(target) == 0:
            return np.zeros(0)
        return self._score_arrays(target)[0]

    def score(self, target: TransitionSet) -> DistanceResult:
        """Distance source -> target: mean per-sample error over the target's units."""
        self._check_ready(target)
        n = self._count_units(target)
        cfg = self._config
        if n < cfg.min_samples:
            return DistanceResult(
                value=None, per_dim=None, dim_names=self.dim_names, n=n,
                status="insufficient_data", kind=self.kind,
                message=(f"target has {n} {self.unit_name}(s) ({len(target)} tuples), fewer "
                         f"than min_samples={cfg.min_samples}; no distance computed"))
        per, dim_sum, count = self._score_arrays(target)
        value = math.fsum(per.tolist()) / n
        std = float(np.sqrt(np.mean((per - value) ** 2)))
        return DistanceResult(value=float(value), per_dim=dim_sum / count,
                              dim_names=self.dim_names, n=n, status="ok", std=float(std),
                              kind=self.kind)

    # ------------------------------------------------------------------ persistence
    def _metadata(self) -> dict:
        state = self._np_rng.bit_generator.state if self._np_rng is not None else None
        return _json_ready({
            "format": FORMAT, "kind": self.kind, "class": type(self).__name__,
            "config": dataclasses.asdict(self._config), "arch": self._arch,
            "ds": self._ds, "da": self._da, "dim_names": self._dim_names,
            "source_shape": list(self._source_shape), "n_fits": self._n_fits,
            "standardizer": self.standardizer.to_dict(), "history": self.history,
            "numpy_rng": json.dumps(state) if state is not None else None,
            "tensor_keys": sorted(self.model.state_dict()),
        })

    def save(self, path: Union[str, os.PathLike]) -> str:
        """Write the fitted metric to ``path`` (safetensors) and ``<path>.json``; returns path."""
        from safetensors.torch import save_file
        if not self.is_fitted:
            raise NotFittedError(f"cannot save an unfitted {type(self).__name__}; fit it first")
        path = os.fspath(path)
        tensors = {f"model.{k}": v.detach().cpu().contiguous()
                   for k, v in self.model.state_dict().items()}
        for k, v in self._extra_state().items():
            tensors[f"extra.{k}"] = v.detach().cpu().contiguous()
        tensors["rng.torch"] = self._gen.get_state()
        meta = self._metadata()
        if self._optimizer is not None:
            sd = self._optimizer.state_dict()
            for pid, st in sd["state"].items():
                for name, t in st.items():
                    if torch.is_tensor(t):
                        tensors[f"optim.{pid}.{name}"] = t.detach().cpu().contiguous()
            meta["optim_param_groups"] = _json_ready(sd["param_groups"])
        text = json.dumps(meta)
        save_file(tensors, path, metadata={_META_KEY: text})
        with open(path + ".json", "w", encoding="utf-8") as fh:
            json.dump(meta, fh, indent=1)
        return path

    @classmethod
    def load(cls, path: Union[str, os.PathLike]) -> "TransferMetric":
        """Load a metric written by :meth:`save` (no pickle). ``TransferMetric.load`` returns
        whichever kind the file holds; ``AEDist.load`` insists on an 'ae' file."""
        from safetensors import SafetensorError
        from safetensors.torch import safe_open
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no saved metric at {path!r}")
        try:
            with safe_open(path, framework="pt", device="cpu") as fh:
                header = fh.metadata() or {}
                tensors = {k: fh.get_tensor(k) for k in fh.keys()}
        except (SafetensorError, OSError) as exc:
            raise ValueError(f"{path!r} is not a safetensors metric file: {exc}") from None
        if _META_KEY not in header:
            raise ValueError(f"{path!r} is a safetensors file without aedist_ros metric "
                             f"metadata (key {_META_KEY!r})")
        meta = json.loads(header[_META_KEY])
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path!r} has format {meta.get('format')!r}; this version reads "
                             f"{FORMAT!r}")
        kind = meta["kind"]
        if kind not in _REGISTRY:
            raise ValueError(f"{path!r} holds unknown metric kind {kind!r}; known kinds: "
                             f"{metric_kinds()}")
        if cls is not TransferMetric and cls.kind != kind:
            raise ValueError(f"{path!r} holds a {kind!r} metric, not {cls.kind!r}; use "
                             f"TransferMetric.load or load_metric to load any kind")
        obj = _REGISTRY[kind](**meta["config"])
        obj._ds, obj._da = int(meta["ds"]), int(meta["da"])
        obj._dim_names = list(meta["dim_names"])
        obj._source_shape = tuple(meta["source_shape"])
        obj._arch = dict(meta["arch"])
        obj._n_fits = int(meta["n_fits"])
        obj.history = list(meta["history"])
        obj.standardizer = Standardizer.from_dict(meta["standardizer"])
        obj._seed_streams(obj._config.seed)
        obj._gen.set_state(tensors["rng.torch"])
        if meta.get("numpy_rng"):
            obj._np_rng.bit_generator.state = json.loads(meta["numpy_rng"])
        with torch.random.fork_rng(devices=[]):
            model = obj._build_model(obj.input_dim)
        state = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
        model.load_state_dict(state, strict=True)
        obj.model = model.to(obj.device)
        obj._load_extra_state({k[len("extra."):]: v.to(obj.device) for k, v in tensors.items()
                               if k.startswith("extra.")})
        groups = meta.get("optim_param_groups")
        opt = obj._make_optimizer()
        if opt is not None and groups is not None:
            state: dict = {}
            for k, v in tensors.items():
                if k.startswith("optim."):
                    _, pid, name = k.split(".", 2)
                    state.setdefault(int(pid), {})[name] = v
            opt.load_state_dict({"state": state, "param_groups": groups})
            obj._optimizer = opt
        return obj
