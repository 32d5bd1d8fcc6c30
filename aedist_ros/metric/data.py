"""Transition data for the transfer metrics: :class:`TransitionSet` and :class:`Standardizer`.

A :class:`TransitionSet` holds ``N`` transition tuples ``<s, a, s'>`` of one or more tasks,
with the task id, episode index and step index of every row (the recurrent metric builds its
windows from ``episode``/``step``; the held-out split used for early stopping is drawn by
episode). Its ``tuples()`` are the rows ``[s, a, s_next]`` of width ``2*ds + da`` that every
metric reconstructs.

Standardisation (the convention every metric in this package follows)
---------------------------------------------------------------------
A metric fits one :class:`Standardizer` on its SOURCE tuples only (mean and standard deviation
per tuple dimension) and applies those same source statistics to every target it scores. A
target's reconstruction error is therefore measured in units of the source's spread, so errors
of different targets scored by the same source model are directly comparable (re-standardising
each target by its own statistics would hide exactly the shift in the state distribution the
metric should see).

Dimensions that are (numerically) constant in the source, ``std <= const_tol * max(1, |mean|)``,
are only centred (scale 1.0, in raw units) instead of being divided by a near-zero std: a
contact force that is always 0 in the source would otherwise turn any non-zero target value
into an error of order ``1e12`` and swamp every other dimension. :attr:`Standardizer.constant`
lists them.

Bad input raises :class:`ValueError` / :class:`TypeError` saying what was wrong and what is
allowed; rows with NaN or inf are rejected with their count (see
:meth:`TransitionSet.drop_nonfinite`).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from aedist_ros.seeding import make_rng

__all__ = ["TransitionSet", "Standardizer", "as_rng"]

RngLike = Union[None, int, np.integer, np.random.Generator]

_NPZ_REQUIRED = ("s", "a", "s_next", "task_id", "episode", "step")


def as_rng(rng: RngLike) -> np.random.Generator:
    """Return a numpy Generator from a Generator, a non-negative int seed or None (seed 0)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return make_rng(0)
    if isinstance(rng, (bool, np.bool_)) or not isinstance(rng, (int, np.integer)):
        raise TypeError(
            f"rng must be a numpy Generator, a non-negative int seed or None, got {type(rng)!r}")
    return make_rng(int(rng))


def _float2d(name: str, x: Any) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (N, dim), got shape {arr.shape}")
    if arr.dtype.kind != "f":
        arr = arr.astype(np.float64)
    return np.ascontiguousarray(arr)


def _int1d(name: str, x: Any, n: int) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n},) to match s, got shape {arr.shape}")
    if arr.dtype.kind in "iu":
        return arr.astype(np.int64)
    if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
        return arr.astype(np.int64)
    if arr.dtype.kind == "b" or n == 0:
        return arr.astype(np.int64)
    raise TypeError(f"{name} must hold integers, got dtype {arr.dtype}")


@dataclass(eq=False)
class TransitionSet:
    """``N`` transition tuples ``<s, a, s'>`` with task, episode and step labels per row.

    Fields:
      s:         (N, ds) states.
      a:         (N, da) actions.
      s_next:    (N, ds) next states.
      task_id:   (N,) str array, or one str broadcast to every row (default ``"task"``).
      episode:   (N,) int episode index (default: all rows in episode 0). Episodes are keyed by
                 ``(task_id, episode)``, so two tasks may both use episode 0.
      step:      (N,) int step index within the episode (default ``arange(N)``).
      reward:    optional (N,) float reward of each transition (not part of the tuples).
      metadata:  JSON-serialisable dict; ``obs_names`` (ds names) and ``act_names`` (da names)
                 are used by :attr:`dim_names`.
      allow_nonfinite: keep rows with NaN/inf instead of raising (only so that
                 :meth:`drop_nonfinite` can clean them; metrics refuse such sets).
    """

    s: np.ndarray
    a: np.ndarray
    s_next: np.ndarray
    task_id: Union[np.ndarray, str, Sequence[str]] = "task"
    episode: Optional[np.ndarray] = None
    step: Optional[np.ndarray] = None
    reward: Optional[np.ndarray] = None
    metadata: dict = field(default_factory=dict)
    allow_nonfinite: bool = False

    def __post_init__(self) -> None:
        self.s = _float2d("s", self.s)
        self.a = _float2d("a", self.a)
        self.s_next = _float2d("s_next", self.s_next)
        n = self.s.shape[0]
        if self.a.shape[0] != n:
            raise ValueError(
                f"a has {self.a.shape[0]} rows but s has {n}: shapes a {self.a.shape} and "
                f"s {self.s.shape} must share the first dimension N")
        if self.s_next.shape != self.s.shape:
            raise ValueError(
                f"s_next shape {self.s_next.shape} must equal s shape {self.s.shape}")
        if isinstance(self.task_id, (str, np.str_)):
            self.task_id = np.full(n, str(self.task_id))
        else:
            tid = np.asarray(self.task_id)
            if tid.ndim != 1 or tid.shape[0] != n:
                raise ValueError(
                    f"task_id must be one str or an array of shape ({n},), got shape {tid.shape}")
            self.task_id = tid.astype(str) if n else np.zeros(0, dtype="<U1")
        self.episode = (np.zeros(n, dtype=np.int64) if self.episode is None
                        else _int1d("episode", self.episode, n))
        self.step = (np.arange(n, dtype=np.int64) if self.step is None
                     else _int1d("step", self.step, n))
        if self.reward is not None:
            r = np.asarray(self.reward, dtype=np.float64)
            if r.shape != (n,):
                raise ValueError(f"reward must have shape ({n},), got shape {r.shape}")
            self.reward = r
        if self.metadata is None:
            self.metadata = {}
        if not isinstance(self.metadata, dict):
            raise TypeError(f"metadata must be a dict, got {type(self.metadata)!r}")
        for key, dim in (("obs_names", self.ds), ("act_names", self.da)):
            names = self.metadata.get(key)
            if names is not None and len(names) != dim:
                raise ValueError(
                    f"metadata[{key!r}] has {len(names)} names but the data has {dim} dims")
        if not self.allow_nonfinite:
            bad = self.nonfinite_rows()
            if bad.any():
                raise ValueError(
                    f"{int(bad.sum())} of {n} transition rows contain NaN or inf in s, a or "
                    f"s_next; only finite values are allowed (build the set with "
                    f"allow_nonfinite=True and call drop_nonfinite() to remove them)")

    # ----------------------------------------------------------------- basic properties
    def __len__(self) -> int:
        return int(self.s.shape[0])

    @property
    def n(self) -> int:
        """Number of transitions N."""
        return len(self)

    @property
    def ds(self) -> int:
        """State dimension."""
        return int(self.s.shape[1])

    @property
    def da(self) -> int:
        """Action dimension."""
        return int(self.a.shape[1])

    @property
    def tuple_dim(self) -> int:
        """Width of one tuple, ``2*ds + da``."""
        return 2 * self.ds + self.da

    @property
    def tuple_shape(self) -> tuple:
        """``(N, 2*ds + da)``, the shape of :meth:`tuples`."""
        return (len(self), self.tuple_dim)

    @property
    def tasks(self) -> list:
        """Distinct task ids in order of first appearance."""
        _, first = np.unique(self.task_id, return_index=True)
        return [str(self.task_id[i]) for i in sorted(first)]

    @property
    def dim_names(self) -> list:
        """A name per tuple dimension: ``s.<obs>``, ``a.<act>``, ``s_next.<obs>``.

        Uses ``metadata['obs_names']`` / ``metadata['act_names']`` when present, else the index:
        ``s[0]``, ``a[0]``, ``s_next[0]``.
        """
        obs = self.metadata.get("obs_names")
        act = self.metadata.get("act_names")

        def names(prefix, given, dim):
            if given is not None:
                return [f"{prefix}.{g}" for g in given]
            return [f"{prefix}[{i}]" for i in range(dim)]

        return names("s", obs, self.ds) + names("a", act, self.da) + names("s_next", obs, self.ds)

    def tuples(self, dtype=None) -> np.ndarray:
        """The (N, 2*ds + da) array of rows ``[s, a, s_next]``."""
        out = np.concatenate([self.s, self.a, self.s_next], axis=1)
        return out if dtype is None else out.astype(dtype, copy=False)

    def nonfinite_rows(self) -> np.ndarray:
        """(N,) bool mask of rows with a NaN or inf in s, a or s_next."""
        return ~(np.isfinite(self.s).all(1) & np.isfinite(self.a).all(1)
                 & np.isfinite(self.s_next).all(1))

    def check_finite(self, what: str = "transition set") -> None:
        """Raise ValueError with the count of rows holding NaN/inf (no-op if all finite)."""
        bad = self.nonfinite_rows()
        if bad.any():
            raise ValueError(
                f"{what}: {int(bad.sum())} of {len(self)} rows contain NaN or inf in s, a or "
                f"s_next; only finite tuples can be used (call drop_nonfinite() first)")

    def drop_nonfinite(self) -> tuple:
        """Return ``(clean_set, n_dropped)``: a copy without the rows holding NaN or inf."""
        bad = self.nonfinite_rows()
        clean = self.subset(np.flatnonzero(~bad))
        clean.allow_nonfinite = False
        return clean, int(bad.sum())

    # ----------------------------------------------------------------- selection
    def subset(self, idx: Any) -> "TransitionSet":
        """Rows ``idx`` (int index array or bool mask) as a new TransitionSet."""
        idx = np.asarray(idx)
        if idx.dtype == bool:
            if idx.shape != (len(self),):
                raise ValueError(f"bool mask must have shape ({len(self)},), got {idx.shape}")
            idx = np.flatnonzero(idx)
        idx = idx.astype(np.int64, copy=False)
        return TransitionSet(
            s=self.s[idx], a=self.a[idx], s_next=self.s_next[idx], task_id=self.task_id[idx],
            episode=self.episode[idx], step=self.step[idx],
            reward=None if self.reward is None else self.reward[idx],
            metadata=dict(self.metadata), allow_nonfinite=self.allow_nonfinite)

    def select(self, task_id: Union[str, Iterable[str]]) -> "TransitionSet":
        """Rows of one task id (str) or several (iterable of str)."""
        wanted = [task_id] if isinstance(task_id, str) else [str(t) for t in task_id]
        have = set(self.tasks)
        missing = [t for t in wanted if t not in have]
        if missing:
            raise ValueError(f"unknown task id(s) {missing}; this set holds {self.tasks}")
        return self.subset(np.isin(self.task_id, wanted))

    @staticmethod
    def concat(sets: Sequence["TransitionSet"]) -> "TransitionSet":
        """Concatenate sets with equal ``ds`` and ``da`` (metadata taken from the first)."""
        sets = list(sets)
        if not sets:
            raise ValueError("concat needs at least one TransitionSet, got an empty list")
        for i, t in enumerate(sets):
            if not isinstance(t, TransitionSet):
                raise TypeError(f"concat item {i} is {type(t)!r}, expected TransitionSet")
        ds, da = sets[0].ds, sets[0].da
        for i, t in enumerate(sets[1:], 1):
            if (t.ds, t.da) != (ds, da):
                raise ValueError(
                    f"concat item {i} has s {t.s.shape}, a {t.a.shape} but item 0 has "
                    f"s {sets[0].s.shape}, a {sets[0].a.shape}; ds and da must match")
        rewards = None
        if all(t.reward is not None for t in sets):
            rewards = np.concatenate([t.reward for t in sets])
        return TransitionSet(
            s=np.concatenate([t.s for t in sets]), a=np.concatenate([t.a for t in sets]),
            s_next=np.concatenate([t.s_next for t in sets]),
            task_id=np.concatenate([t.task_id.astype(str) for t in sets]),
            episode=np.concatenate([t.episode for t in sets]),
            step=np.concatenate([t.step for t in sets]), reward=rewards,
            metadata=dict(sets[0].metadata),
            allow_nonfinite=any(t.allow_nonfinite for t in sets))

    def split_indices(self, fraction: float, rng: RngLike = None) -> tuple:
        """Row indices ``(train, held_out)`` of a held-out split drawn by episode, per task.

        For every task with at least two episodes, ``round(fraction * n_episodes)`` whole
        episodes (at least 1, at most all but one) are held out, chosen with ``rng``. A task
        with a single episode holds out the last ``round(fraction * n_rows)`` rows by step
        (a contiguous tail, so windows of consecutive steps stay intact). ``fraction == 0``
        holds nothing out. Both index arrays are sorted.
        """
        if not isinstance(fraction, (int, float, np.floating)) or not 0.0 <= fraction < 1.0:
            raise ValueError(f"fraction must be a number in [0, 1), got {fraction!r}")
        gen = as_rng(rng)
        n = len(self)
        held = np.zeros(n, dtype=bool)
        if fraction > 0 and n > 1:
            for task in self.tasks:
                rows = np.flatnonzero(self.task_id == task)
                eps = np.unique(self.episode[rows])
                if eps.size >= 2:
                    k = int(min(eps.size - 1, max(1, round(fraction * eps.size))))
                    chosen = gen.choice(eps, size=k, replace=False)
                    held[rows[np.isin(self.episode[rows], chosen)]] = True
                elif rows.size >= 2:
                    k = int(min(rows.size - 1, max(1, round(fraction * rows.size))))
                    order = rows[np.argsort(self.step[rows], kind="stable")]
                    held[order[-k:]] = True
        return np.flatnonzero(~held), np.flatnonzero(held)

    def split(self, fraction: float, rng: RngLike = None) -> tuple:
        """``(train_set, held_out_set)`` by episode; see :meth:`split_indices`."""
        tr, ho = self.split_indices(fraction, rng)
        return self.subset(tr), self.subset(ho)

    # ----------------------------------------------------------------- construction helpers
    @classmethod
    def from_rollouts(cls, obs: Any, actions: Any, *, task_id: str = "task",
                      rewards: Any = None, mask: Any = None, episode_offset: int = 0,
                      metadata: Optional[dict] = None) -> "TransitionSet":
        """Build a set from rollouts.

        Accepted layouts (``s = obs[t]``, ``a = actions[t]``, ``s_next = obs[t + 1]``):
          * arrays ``obs (T+1, B, ds)``, ``actions (T, B, da)``: column ``b`` is episode
            ``episode_offset + b``; optional ``rewards (T, B)`` and ``mask (T, B)`` bool
            (True = keep the transition, e.g. False after an episode terminated early);
          * one episode ``obs (T+1, ds)``, ``actions (T, da)`` (``rewards``/``mask`` ``(T,)``);
          * lists of per-episode arrays ``obs[i] (T_i+1, ds)``, ``actions[i] (T_i, da)``
            (``rewards``/``mask`` lists of ``(T_i,)``).
        """
        if isinstance(obs, (list, tuple)):
            if not isinstance(actions, (list, tuple)) or len(actions) != len(obs):
                raise ValueError("with a list of observation arrays, actions must be a list "
                                 "of the same length (one array per episode)")
            parts = []
            for i, (o, a) in enumerate(zip(obs, actions)):
                r = None if rewards is None else rewards[i]
                m = None if mask is None else mask[i]
                parts.append(cls.from_rollouts(
                    np.asarray(o), np.asarray(a), task_id=task_id, rewards=r, mask=m,
                    episode_offset=episode_offset + i, metadata=metadata))
            if not parts:
                raise ValueError("from_rollouts got an empty list of episodes")
            return cls.concat(parts)
        obs = np.asarray(obs, dtype=np.float64)
        actions = np.asarray(actions, dtype=np.float64)
        if obs.ndim == 2:
            obs, actions = obs[:, None, :], (actions[:, None, :] if actions.ndim == 2
                                             else actions)
            rewards = None if rewards is None else np.asarray(rewards)[:, None]
            mask = None if mask is None else np.asarray(mask)[:, None]
        if obs.ndim != 3 or actions.ndim != 3:
            raise ValueError(
                f"obs must be (T+1, B, ds) or (T+1, ds) and actions (T, B, da) or (T, da); "
                f"got obs {obs.shape}, actions {actions.shape}")
        t1, b, ds = obs.shape
        if actions.shape[:2] != (t1 - 1, b):
            raise ValueError(
                f"actions shape {actions.shape} does not match obs shape {obs.shape}: "
                f"expected actions ({t1 - 1}, {b}, da), one action per transition")
        t = t1 - 1
        # episode-major order: all steps of episode 0, then episode 1, ...
        s = obs[:-1].transpose(1, 0, 2).reshape(b * t, ds)
        s_next = obs[1:].transpose(1, 0, 2).reshape(b * t, ds)
        a = actions.transpose(1, 0, 2).reshape(b * t, actions.shape[2])
        episode = np.repeat(np.arange(b, dtype=np.int64) + int(episode_offset), t)
        step = np.tile(np.arange(t, dtype=np.int64), b)
        rew = None
        if rewards is not None:
            rewards = np.asarray(rewards, dtype=np.float64)
            if rewards.shape != (t, b):
                raise ValueError(f"rewards shape {rewards.shape} must be ({t}, {b}) "
                                 f"to match actions {actions.shape}")
            rew = rewards.T.reshape(-1)
        out = cls(s=s, a=a, s_next=s_next, task_id=str(task_id), episode=episode, step=step,
                  reward=rew, metadata=dict(metadata or {}), allow_nonfinite=True)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (t, b):
                raise ValueError(f"mask shape {mask.shape} must be ({t}, {b}) "
                                 f"to match actions {actions.shape}")
            out = out.subset(mask.T.reshape(-1).astype(bool))
        out.check_finite("from_rollouts")
        out.allow_nonfinite = False
        return out

    # ----------------------------------------------------------------- files
    def save_npz(self, path: Union[str, os.PathLike]) -> str:
        """Write the set to a compressed ``.npz`` (no pickled objects). Returns the path."""
        try:
            meta = json.dumps(self.metadata)
        except TypeError as exc:
            raise TypeError(f"metadata must be JSON-serialisable to be saved: {exc}") from None
        arrays = dict(s=self.s, a=self.a, s_next=self.s_next,
                      task_id=self.task_id.astype(str), episode=self.episode, step=self.step,
                      metadata_json=np.array(meta))
        if self.reward is not None:
            arrays["reward"] = self.reward
        path = os.fspath(path)
        with open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load_npz(cls, path: Union[str, os.PathLike]) -> "TransitionSet":
        """Read a set written by :meth:`save_npz` (``np.load(allow_pickle=False)``)."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no TransitionSet file at {path!r}")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in _NPZ_REQUIRED if k not in z.files]
                if missing:
                    raise ValueError(
                        f"{path!r} lacks array(s) {missing}; a TransitionSet .npz needs "
                        f"{list(_NPZ_REQUIRED)} (+ optional reward, metadata_json)")
                data = {k: z[k] for k in z.files}
        except (OSError, EOFError) as exc:
            raise ValueError(f"{path!r} is not a readable .npz file: {exc}") from None
        meta = json.loads(str(data["metadata_json"])) if "metadata_json" in data else {}
        return cls(s=data["s"], a=data["a"], s_next=data["s_next"], task_id=data["task_id"],
                   episode=data["episode"], step=data["step"], reward=data.get("reward"),
                   metadata=meta)


@dataclass
class Standardizer:
    """Per-dimension affine standardisation ``(x - mean) / scale`` fitted on source tuples.

    Fields:
      mean:  (D,) source mean per dimension.
      scale: (D,) source std per dimension, or 1.0 for dimensions flagged constant.
      constant: (D,) bool, True where the source std was ``<= const_tol * max(1, |mean|)``.
      const_tol: relative tolerance that flags a dimension as constant (default 1e-6).
    """

    mean: np.ndarray
    scale: np.ndarray
    constant: np.ndarray
    const_tol: float = 1e-6

    @classmethod
    def fit(cls, x: np.ndarray, const_tol: float = 1e-6) -> "Standardizer":
        """Fit on a (N, D) array of source tuples (N >= 1, all finite)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 1:
            raise ValueError(f"Standardizer.fit needs a (N>=1, D) array, got shape {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError("Standardizer.fit got NaN or inf; only finite data is allowed")
        if not const_tol >= 0:
            raise ValueError(f"const_tol must be >= 0, got {const_tol!r}")
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        constant = std <= const_tol * np.maximum(1.0, np.abs(mean))
        scale = np.where(constant, 1.0, std)
        return cls(mean=mean, scale=scale, constant=constant, const_tol=float(const_tol))

    @property
    def dim(self) -> int:
        """Number of dimensions D."""
        return int(self.mean.shape[0])

    @property
    def inv_scale32(self) -> np.ndarray:
        """``1 / scale`` as float32 (the float32 path multiplies by it)."""
        return (1.0 / self.scale).astype(np.float32)

    def transform(self, x: np.ndarray, dtype=np.float32) -> np.ndarray:
        """Standardise a (N, D) array with the source statistics.

        float32 output (what the models see): centred in float64 (exact for large offsets),
        then cast and multiplied by ``inv_scale32``; the batched scorer does the same
        operations, so both give identical values. Other dtypes: ``(x - mean) / scale`` in
        float64.
        """
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"expected an array of shape (N, {self.dim}), got {x.shape}")
        if np.dtype(dtype) == np.float32:
            out = (x - self.mean).astype(np.float32)
            out *= self.inv_scale32
            return out
        return ((x - self.mean) / self.scale).astype(dtype, copy=False)

    def inverse_transform(self, z: np.ndarray) -> np.ndarray:
        """Map standardised values back to raw units (float64)."""
        z = np.asarray(z, dtype=np.float64)
        if z.ndim != 2 or z.shape[1] != self.dim:
            raise ValueError(f"expected an array of shape (N, {self.dim}), got {z.shape}")
        return z * self.scale + self.mean

    def to_dict(self) -> dict:
        """JSON-ready dict (Python floats round-trip float64 exactly through JSON)."""
        return {"mean": [float(v) for v in self.mean], "scale": [float(v) for v in self.scale],
                "constant": [bool(v) for v in self.constant], "const_tol": self.const_tol}

    @classmethod
    def from_dict(cls, d: dict) -> "Standardizer":
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(mean=np.asarray(d["mean"], dtype=np.float64),
                       scale=np.asarray(d["scale"], dtype=np.float64),
                       constant=np.asarray(d["constant"], dtype=bool),
                       const_tol=float(d.get("const_tol", 1e-6)))
        except KeyError as exc:
            raise ValueError(f"standardizer dict lacks key {exc}; needs mean, scale, "
                             f"constant") from None
