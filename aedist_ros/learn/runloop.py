"""The run loop the meta-trainers share (:class:`RunLoop`) and their run directory's files.

:class:`~aedist_ros.learn.train.Trainer` (MAML-TRPO) and
:class:`~aedist_ros.learn.es_maml.ESMAMLTrainer` (ES-MAML) both run :meth:`RunLoop.train`: per
iteration the best score, evaluation every ``eval_interval`` iterations, and with an
``out_dir`` the curves (``curve.csv`` / ``curve.json``, ``eval.csv`` / ``eval.json``, written
atomically), ``curve.png`` and the ``best`` / ``iter_NNNNNN`` / ``last`` checkpoints; on resume
:meth:`RunLoop._restore_run` checks that the config may continue the saved run
(:func:`unresumable_differences`) and restores its RNG streams, counters and curve rows.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any, Optional, Sequence, Union

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, restore_rng
from aedist_ros.learn.config import MAMLConfig

#: columns of the learning curve (curve.csv / curve.json), in order
CURVE_COLUMNS = ("iteration", "env_steps", "wall_time", "pre_return", "post_return", "kl",
                 "surrogate_improvement", "loss_before", "loss_after", "accepted", "ls_steps",
                 "grad_norm", "weight_mean", "time_sample", "time_inner", "time_outer")
#: config fields that may differ between a run and its resumption
RESUMABLE_FIELDS = ("num_iterations", "checkpoint_interval", "eval_interval", "torch_threads",
                    "description", "max_envs", "num_workers")


def unresumable_differences(config: MAMLConfig, saved: MAMLConfig) -> list[str]:
    """Fields outside :data:`RESUMABLE_FIELDS` in which ``config`` differs from the ``saved``
    config of a run (empty: ``config`` may resume that run)."""
    old = saved.to_dict()
    return [k for k, v in config.to_dict().items()
            if k not in RESUMABLE_FIELDS and old.get(k) != v]


class RunLoop:
    """What a meta-trainer's run directory needs, shared by :class:`Trainer` and
    :class:`~aedist_ros.learn.es_maml.ESMAMLTrainer`: the training loop (best score, periodic
    evaluation, curves and checkpoints), the checkpoint folder, the curve files and the curve
    rows a resumed run keeps. A subclass provides ``config``, ``out_dir``, ``progress``,
    ``iteration``, ``history``, ``eval_history``, ``best_return``, ``best_iteration``,
    :meth:`run_iteration`, :meth:`evaluate`, :meth:`save` and :meth:`plot`."""

    #: curve.csv columns, in order (others found in the rows follow)
    curve_columns: Sequence[str] = CURVE_COLUMNS
    #: (column, label) pairs of the plot's lower panel
    plot_lower: Sequence[tuple] = (("kl", "mean KL"),
                                   ("surrogate_improvement", "surrogate improvement"))
    #: the label of ``pre_return`` in the plot
    pre_label = "pre-adaptation"

    def _score(self, row: dict) -> float:
        """The number ``best`` checkpoints are chosen by."""
        return row["post_return"]

    def _postfix(self, row: dict) -> dict:
        """The progress bar's figures for ``row``."""
        return {"pre": f"{row['pre_return']:.2f}", "post": f"{row['post_return']:.2f}"}

    def _train_start(self) -> None:
        """Called before the first iteration of :meth:`train`."""

    def _train_end(self) -> None:
        """Called when :meth:`train` has finished (not after an exception)."""

    def _train_finally(self) -> None:
        """Called when :meth:`train` returns or raises."""

    def train(self, num_iterations: Optional[int] = None) -> list[dict]:
        """Run until ``num_iterations`` iterations are complete in total (default: the
        config's); writes curves and checkpoints when ``out_dir`` is set. Returns the
        learning curve."""
        total = self.config.num_iterations if num_iterations is None else int(num_iterations)
        cfg = self.config
        self._train_start()
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            (self.out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
        from tqdm import tqdm
        bar = tqdm(total=total, initial=min(self.iteration, total), file=sys.stderr,
                   disable=not self.progress, desc=f"{cfg.algo}:{cfg.family}", unit="it",
                   dynamic_ncols=True)
        try:
            while self.iteration < total:
                row = self.run_iteration()
                score = self._score(row)
                improved = score > self.best_return
                if improved:
                    self.best_return, self.best_iteration = score, row["iteration"]
                if cfg.eval_interval and (self.iteration % cfg.eval_interval == 0
                                          or self.iteration == total):
                    self.evaluate()
                if self.out_dir is not None:
                    self._write_curves()
                    if improved:
                        self.save("best")
                    if cfg.checkpoint_interval and self.iteration % cfg.checkpoint_interval == 0:
                        self.save(f"iter_{self.iteration:06d}")
                        self.plot()
                    self.save("last")
                bar.update(1)
                bar.set_postfix(**self._postfix(row))
        finally:
            bar.close()
            self._train_finally()
        if self.out_dir is not None:
            self._write_curves()
            self.plot()
        self._train_end()
        return self.history

    @property
    def checkpoint_dir(self) -> Path:
        """``out_dir / 'checkpoints'``."""
        if self.out_dir is None:
            raise ValueError("this trainer has no out_dir")
        return self.out_dir / "checkpoints"

    def _write_curves(self) -> None:
        assert self.out_dir is not None
        extra = [k for r in self.history for k in r if k not in self.curve_columns]
        _write_rows(self.out_dir / "curve", self.history,
                    list(self.curve_columns) + list(dict.fromkeys(extra)))
        if self.eval_history:
            cols = list(self.eval_history[-1].keys())
            _write_rows(self.out_dir / "eval", self.eval_history, cols)

    def plot(self, path: Union[str, Path, None] = None) -> Optional[Path]:
        """Plot the learning curve to a PNG: returns above (pre- and, with an inner step,
        post-adaptation; evaluations), :attr:`plot_lower` columns below."""
        if not self.history:
            return None
        if path is None:
            if self.out_dir is None:
                raise ValueError("plot needs a path when the trainer has no out_dir")
            path = self.out_dir / "curve.png"
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        it = [r["iteration"] for r in self.history]
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        ax1.plot(it, [r["pre_return"] for r in self.history], label=self.pre_label)
        if any(math.isfinite(r["post_return"]) for r in self.history):
            ax1.plot(it, [r["post_return"] for r in self.history], label="post-adaptation")
        for r_key in sorted({k for r in self.eval_history for k in r if k.startswith("return")}):
            ax1.plot([r["iteration"] - 1 for r in self.eval_history],
                     [r[r_key] for r in self.eval_history], "o--", ms=3,
                     label=f"eval {r_key.replace('return_', '')}")
        ax1.set_ylabel("mean return")
        ax1.set_title(f"{self.config.algo} on {self.config.family}")
        ax1.legend(fontsize=8)
        ax1.grid(alpha=0.3)
        for key, label in self.plot_lower:
            ax2.plot(it, [r[key] for r in self.history], label=label)
        ax2.set_xlabel("meta-iteration")
        ax2.legend(fontsize=8)
        ax2.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return Path(path)

    def _reset_counters(self) -> None:
        """A fresh run's loop counters and curves (:meth:`_restore_run` sets them on
        resume)."""
        self.iteration = 0
        self.env_steps = 0
        self.wall_time = 0.0
        self.best_return = -math.inf
        self.best_iteration = -1
        self.history: list[dict] = []
        self.eval_history: list[dict] = []

    def _restore_run(self, rngs: dict):
        """On resume: read ``checkpoints/last.safetensors``, check that the config may resume
        it (:func:`unresumable_differences`), restore the ``rngs`` streams (name ->
        generator), the loop's counters and the curve rows up to the saved iteration; returns
        the checkpoint (the subclass restores its own parameters and state from it)."""
        path = self.checkpoint_dir / "last.safetensors"
        ckpt = load_checkpoint(path)
        diff = unresumable_differences(self.config, ckpt.typed_config())
        if diff:
            raise CheckpointError(
                f"cannot resume {str(path)!r} with a different config: {diff} differ "
                f"(only {', '.join(RESUMABLE_FIELDS)} may change on resume)")
        for name, gen in rngs.items():
            if name not in ckpt.rng_states:
                raise CheckpointError(f"checkpoint {str(path)!r} lacks the rng state {name!r}")
            restore_rng(gen, ckpt.rng_states[name])
        st = ckpt.state
        try:
            self.iteration = int(st["iteration"])
            self.env_steps = int(st["env_steps"])
            self.wall_time = float(st["wall_time"])
            self.best_return = float(st["best_return"])
            self.best_iteration = int(st["best_iteration"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {str(path)!r} has an incomplete trainer state "
                                  f"({exc!r})") from None
        self._read_curves()
        return ckpt

    def _read_curves(self) -> None:
        """On resume: the saved curve rows up to :attr:`iteration`."""
        self.history = [r for r in _read_json_rows(self.out_dir / "curve.json")
                        if r.get("iteration", math.inf) < self.iteration]
        self.eval_history = [r for r in _read_json_rows(self.out_dir / "eval.json")
                             if r.get("iteration", math.inf) <= self.iteration]


def _clean(v: Any) -> Any:
    """Non-finite floats -> None (strict JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _csv_value(v: Any) -> Any:
    """A CSV cell: lists and dicts (e.g. per-task hook values) as JSON text."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, allow_nan=False)
    return _clean(v)


def _write_rows(stem: Path, rows: list[dict], columns: Sequence[str]) -> None:
    tmp = stem.with_suffix(".json.tmp")
    tmp.write_text(json.dumps([{k: _clean(v) for k, v in r.items()} for r in rows], indent=1,
                              allow_nan=False))
    tmp.replace(stem.with_suffix(".json"))
    tmp = stem.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        w.writerows([{k: _csv_value(v) for k, v in r.items()} for r in rows])
    tmp.replace(stem.with_suffix(".csv"))


def _read_json_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    try:
        rows = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{str(path)!r} is not valid JSON ({exc}); cannot continue its "
                              "learning curve") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise CheckpointError(f"{str(path)!r} must hold a JSON list of row objects")
    return rows
