"""The sanity run: its budget, and :func:`run_sanity`, which collects the data, computes
every figure and records every check.
"""
from __future__ import annotations

import dataclasses
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from aedist_ros.metric import TransitionSet, metric_kinds
from aedist_ros.seeding import make_rng
from aedist_ros.spec import jsonable as _jsonable
from aedist_ros.experiments.sanity.policies import (AntGaitPolicy, ExpertPolicy,
                                                    TensegrityGaitPolicy, UniformPolicy, _describe)
from aedist_ros.experiments.sanity.collect import (_check_pos_int, ant_task, collect, derive_seed,
                                                   drop_obs_dims, mean_speed, tensegrity_task)
from aedist_ros.experiments.sanity.metrics import (DEFAULT_METRIC_CONFIGS, QUICK_METRIC_CONFIGS,
                                                   _spearman, cross_matrix, fit_metric,
                                                   is_increasing, order_independence,
                                                   source_order_independence)

SCHEMA = "aedist_ros.sanity/1"


# --------------------------------------------------------------------------- budgets
@dataclass
class SanityBudget:
    """Data and metric budget of a sanity run (the full run's defaults; see :meth:`quick`)."""

    inclines: tuple = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
    """Tensegrity inclines (degrees) of the sweep matrix; must contain 0 and 30."""
    tensegrity_policies: tuple = ("uniform", "gait")
    """Behaviours collected on every incline: 'uniform' random actions, the scripted 'gait'."""
    tensegrity_train_episodes: int = 12
    """Tensegrity episodes per incline the metric is trained on."""
    tensegrity_eval_episodes: int = 6
    """Independent tensegrity episodes per incline that are scored (held out)."""
    tensegrity_horizon: int = 150
    """Steps per tensegrity episode (150 x 50 ms = 7.5 s, three gait flips)."""
    gait_noise: float = 0.05
    """Std of the Gaussian action noise added to the tensegrity gait."""
    ant_train_episodes: int = 16
    """Ant episodes per direction the metric is trained on."""
    ant_eval_episodes: int = 8
    """Independent Ant episodes per direction that are scored."""
    ant_horizon: int = 200
    """Steps per Ant episode (200 x 50 ms = 10 s, MAML's Ant horizon)."""
    matrix_kinds: tuple = ("ae",)
    """Metric kinds computed on the full incline source x target matrix."""
    row_kinds: tuple = ("ae", "vae", "recurrent", "rbm")
    """Metric kinds computed on the 0-degree source row and on the Ant 2x2 matrices."""
    extra_metric_seeds: int = 2
    """Extra metric seeds for the ae 0-degree row (its spread over seeds is reported)."""
    metric_configs: dict = field(default_factory=lambda: {k: dict(v) for k, v in
                                                          DEFAULT_METRIC_CONFIGS.items()})
    """Hyperparameters per metric kind (see :data:`DEFAULT_METRIC_CONFIGS`)."""

    @classmethod
    def quick(cls) -> "SanityBudget":
        """The ``--quick`` budget: inclines 0..30, fewer and shorter episodes, fewer epochs."""
        return cls(inclines=(0.0, 10.0, 20.0, 30.0), tensegrity_train_episodes=8,
                   tensegrity_eval_episodes=4, tensegrity_horizon=100, ant_train_episodes=8,
                   ant_eval_episodes=4, ant_horizon=150,
                   metric_configs={k: dict(v) for k, v in QUICK_METRIC_CONFIGS.items()})

    def __post_init__(self) -> None:
        self.inclines = tuple(float(v) for v in self.inclines)
        if 0.0 not in self.inclines or 30.0 not in self.inclines:
            raise ValueError(f"inclines must contain 0 and 30 (the sanity pair), got "
                             f"{list(self.inclines)}")
        bad = [p for p in self.tensegrity_policies if p not in ("uniform", "gait")]
        if bad or not self.tensegrity_policies:
            raise ValueError(f"tensegrity_policies must be a non-empty subset of "
                             f"['uniform', 'gait'], got {list(self.tensegrity_policies)}")
        if isinstance(self.extra_metric_seeds, bool) or not isinstance(
                self.extra_metric_seeds, (int, np.integer)) or self.extra_metric_seeds < 0:
            raise ValueError(f"extra_metric_seeds must be an integer >= 0, got "
                             f"{self.extra_metric_seeds!r}")
        for name in ("tensegrity_train_episodes", "tensegrity_eval_episodes",
                     "tensegrity_horizon", "ant_train_episodes", "ant_eval_episodes",
                     "ant_horizon"):
            _check_pos_int(name, getattr(self, name))
        for name in ("matrix_kinds", "row_kinds"):
            bad = [k for k in getattr(self, name) if k not in metric_kinds()]
            if bad:
                raise ValueError(f"{name} has unknown metric kinds {bad}; allowed: "
                                 f"{metric_kinds()}")
        if "ae" not in self.matrix_kinds or "ae" not in self.row_kinds:
            raise ValueError("matrix_kinds and row_kinds must include 'ae'")


def _label(incline: float) -> str:
    return f"{incline:g}deg"


def _tensegrity_policy(name: str, budget: SanityBudget):
    return UniformPolicy() if name == "uniform" else TensegrityGaitPolicy(noise=budget.gait_noise)


# --------------------------------------------------------------------------- the run
def _machine() -> dict:
    import mujoco
    import torch
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"machine": platform.machine(), "system": platform.system(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "mujoco": mujoco.__version__,
            "torch_threads": torch.get_num_threads(),
            "loadavg_start": None if load is None else [round(v, 2) for v in load]}


def _result_summary(res: Any, k: int = 5) -> dict:
    return {"value": res.value, "std": res.std, "n": res.n, "status": res.status,
            "top_dims": [[nm, round(v, 6)] for nm, v in res.top_dims(k)]}


def _matrix_entry(sources, targets, m, results, fit_seconds) -> dict:
    return {"sources": sources, "targets": targets,
            "matrix": [[None if not np.isfinite(v) else float(v) for v in row] for row in m],
            "cells": {s: {t: _result_summary(results[s][t]) for t in targets} for s in sources},
            "fit_seconds": {s: round(v, 3) for s, v in fit_seconds.items()}}


def _collect_stats(ts: TransitionSet, velocity_name: str) -> dict:
    md = ts.metadata
    return {"task": md["task_name"], "policy": md["policy"], "seed": md["seed"],
            "n_episodes": md["n_episodes"], "horizon": md["horizon"],
            "n_transitions": len(ts), "env_steps": md["env_steps"],
            "n_terminated": md["n_terminated"], "n_diverged": md["n_diverged"],
            "reset_seeds": md["reset_seeds"], "speed": mean_speed(ts, velocity_name)}


#: the Ant's travel directions by name
_ANT_NAMES = {1: "fwd", -1: "bwd"}


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


class _Checks:
    """The report's list of checks: ``checks(name, claim, passed, required, **values)``."""

    def __init__(self, out: list) -> None:
        self.out = out

    def __call__(self, name: str, claim: str, passed: bool, /, required: bool = True,
                 **values: Any) -> None:   # positional-only: a value may be called 'self'
        self.out.append({"name": name, "claim": claim, "passed": bool(passed),
                         "required": bool(required), "values": _jsonable(values)})


def _tensegrity_sets(report: dict, budget: SanityBudget, seed: int, pname: str) -> tuple:
    """Train and eval tuple sets of behaviour ``pname`` on every incline."""
    train, evals = {}, {}
    for inc in budget.inclines:
        lab = _label(inc)
        for split, n_ep, store in (("train", budget.tensegrity_train_episodes, train),
                                   ("eval", budget.tensegrity_eval_episodes, evals)):
            s = derive_seed(seed, "tensegrity", pname, lab, split)
            ts = collect("tensegrity_incline", tensegrity_task(inc),
                         _tensegrity_policy(pname, budget), n_ep,
                         budget.tensegrity_horizon, s, task_id=lab)
            store[lab] = ts
            report["collections"][f"tensegrity/{pname}/{lab}/{split}"] = \
                _collect_stats(ts, "com_vx")
    return train, evals


def _tensegrity_rows(entry: dict, train: dict, evals: dict, budget: SanityBudget, seed: int,
                     metric_seed: int, pname: str, verbose: bool) -> dict:
    """The matrices and 0-degree rows of ``entry``; the ae row's spread over metric seeds."""
    cfgs, src = budget.metric_configs, entry["source"]
    for kind in budget.matrix_kinds:
        out = cross_matrix(train, evals, kind, cfgs.get(kind), metric_seed)
        entry["matrix"][kind] = _matrix_entry(*out)
        _log(verbose, f"tensegrity/{pname}: {kind} matrix done")
    for kind in budget.row_kinds:
        if kind in entry["matrix"]:
            mat = entry["matrix"][kind]
            i = mat["sources"].index(src)
            row = dict(zip(mat["targets"], mat["matrix"][i]))
            cells = mat["cells"][src]
        else:
            out = cross_matrix(train, evals, kind, cfgs.get(kind), metric_seed,
                               sources=[src])
            e = _matrix_entry(*out)
            row = dict(zip(e["targets"], e["matrix"][0]))
            cells = e["cells"][src]
        entry["row0"][kind] = {"values": row, "cells": cells}
        _log(verbose, f"tensegrity/{pname}: {kind} row done")
    # spread over metric seeds (initialisation, split, minibatches) of the ae 0-degree row
    spread = {}
    for k in range(1, budget.extra_metric_seeds + 1):
        ms = derive_seed(seed, "metric", k)
        out = cross_matrix(train, evals, "ae", cfgs.get("ae"), ms, sources=[src])
        spread[str(ms)] = dict(zip(out[1], [float(v) for v in out[2][0]]))
    spread[str(metric_seed)] = dict(entry["row0"]["ae"]["values"])
    return spread


def _tensegrity_row_checks(check: _Checks, entry: dict, spread: dict, budget: SanityBudget,
                           pname: str) -> None:
    """Checks on the 0-degree row: self below 30 degrees, the sweeps increasing."""
    src = entry["source"]
    sweep = [_label(v) for v in sorted(v for v in budget.inclines if v >= 0)]
    down = [_label(v) for v in sorted((v for v in budget.inclines if v <= 0), reverse=True)]
    for ms, vals in spread.items():
        check(f"tensegrity/{pname}/ae/sweep_increasing/metric_seed_{ms}",
              f"ae: AEDist(0->{{{', '.join(s[:-3] for s in sweep)}}}) strictly increasing "
              f"with metric seed {ms}, {pname} behaviour",
              is_increasing([vals[s] for s in sweep]), values=[vals[s] for s in sweep])
    for kind, r in entry["row0"].items():
        vals = r["values"]
        check(f"tensegrity/{pname}/{kind}/self_below_30",
              f"{kind}: AEDist(0->0, held out) < AEDist(0->30), {pname} behaviour",
              vals[src] < vals[_label(30.0)], self=vals[src], cross_30=vals[_label(30.0)])
        check(f"tensegrity/{pname}/{kind}/sweep_increasing",
              f"{kind}: AEDist(0->{{{', '.join(s[:-3] for s in sweep)}}}) strictly "
              f"increasing, {pname} behaviour",
              is_increasing([vals[s] for s in sweep]), values=[vals[s] for s in sweep])
        if len(down) > 1:
            check(f"tensegrity/{pname}/{kind}/sweep_increasing_downhill",
                  f"{kind}: AEDist(0->{{{', '.join(s[:-3] for s in down)}}}) strictly "
                  f"increasing, {pname} behaviour",
                  is_increasing([vals[s] for s in down]), values=[vals[s] for s in down])


def _tensegrity_matrix_checks(check: _Checks, entry: dict, budget: SanityBudget,
                              pname: str) -> None:
    """Whole-matrix observations: distance against |incline difference| per source row."""
    mat = entry["matrix"]["ae"]
    m = np.array(mat["matrix"], dtype=float)
    incl = np.array(budget.inclines)
    per_row = {}
    for i, s_lab in enumerate(mat["sources"]):
        d = np.abs(incl - incl[i])
        up = [m[i, j] for j in np.argsort(incl) if incl[j] >= incl[i]]
        down = [m[i, j] for j in np.argsort(-incl) if incl[j] <= incl[i]]
        per_row[s_lab] = {"spearman_abs_diff": _spearman(d, m[i]),
                          "monotone_both_sides": is_increasing(up) and is_increasing(down),
                          "diagonal_is_row_min": bool(np.argmin(m[i]) == i)}
    entry["matrix_rows"] = per_row
    check(f"tensegrity/{pname}/ae/all_rows_monotone",
          f"ae: in every source row AEDist increases strictly with the incline difference "
          f"on both sides of the source ({pname} behaviour; an observation, not a "
          f"requirement)", all(v["monotone_both_sides"] for v in per_row.values()),
          required=False, rows={k: v["monotone_both_sides"] for k, v in per_row.items()})
    check(f"tensegrity/{pname}/ae/diagonal_is_row_min",
          f"ae: every source's held-out self distance is the smallest in its row "
          f"({pname} behaviour; an observation, not a requirement)",
          all(v["diagonal_is_row_min"] for v in per_row.values()), required=False,
          rows={k: v["diagonal_is_row_min"] for k, v in per_row.items()})


def _tensegrity_part(report: dict, check: _Checks, budget: SanityBudget, seed: int,
                     metric_seed: int, verbose: bool) -> dict:
    """Every tensegrity behaviour: sets, matrices, rows, checks; the sets by behaviour."""
    report["tensegrity"] = {}
    ten_sets: dict = {}
    for pname in budget.tensegrity_policies:
        t0 = time.perf_counter()
        train, evals = _tensegrity_sets(report, budget, seed, pname)
        t_collect = time.perf_counter() - t0
        ten_sets[pname] = (train, evals)
        _log(verbose, f"tensegrity/{pname}: collected in {t_collect:.1f} s")
        entry: dict = {"labels": [_label(v) for v in budget.inclines],
                       "inclines": list(budget.inclines), "source": _label(0.0),
                       "policy": _describe(_tensegrity_policy(pname, budget)), "matrix": {},
                       "row0": {}}
        t1 = time.perf_counter()
        spread = _tensegrity_rows(entry, train, evals, budget, seed, metric_seed, pname,
                                  verbose)
        entry["ae_row0_metric_seeds"] = spread
        entry["seconds"] = {"collect": round(t_collect, 2),
                            "metrics": round(time.perf_counter() - t1, 2)}
        report["tensegrity"][pname] = entry
        _tensegrity_row_checks(check, entry, spread, budget, pname)
        _tensegrity_matrix_checks(check, entry, budget, pname)
    return ten_sets


def _ant_behaviours(report: dict, ant_experts: Optional[str]) -> dict:
    """The Ant behaviours compared: the scripted gait, and the cached experts when given."""
    behaviours = {"scripted_gait": {d: AntGaitPolicy(direction=d) for d in (1, -1)}}
    if ant_experts:
        from aedist_ros.learn.experts import ExpertLibrary
        try:
            lib = ExpertLibrary.open(ant_experts, "ant_direction", train_missing=False)
            if all(lib.is_cached(ant_task(d)) for d in (1, -1)):
                behaviours["experts"] = {d: ExpertPolicy(lib.get(ant_task(d)),
                                                         label=f"expert_{d:+d}")
                                         for d in (1, -1)}
                report["ant_experts"] = {"cache": os.fspath(ant_experts),
                                         "config_hash": lib.config_hash}
            else:
                report["ant_experts"] = {"cache": os.fspath(ant_experts),
                                         "skipped": "not both experts are cached"}
        except (FileNotFoundError, ValueError) as exc:
            report["ant_experts"] = {"cache": os.fspath(ant_experts), "skipped": str(exc)}
    return behaviours


def _ant_sets(report: dict, budget: SanityBudget, seed: int, bname: str, pols: dict) -> tuple:
    """Train and eval tuple sets of Ant behaviour ``bname``, forward and backward."""
    train, evals = {}, {}
    for d, pol in pols.items():
        for split, n_ep, store in (("train", budget.ant_train_episodes, train),
                                   ("eval", budget.ant_eval_episodes, evals)):
            s = derive_seed(seed, "ant", bname, _ANT_NAMES[d], split)
            ts = collect("ant_direction", ant_task(d), pol, n_ep, budget.ant_horizon, s,
                         task_id=_ANT_NAMES[d])
            store[_ANT_NAMES[d]] = ts
            report["collections"][f"ant/{bname}/{_ANT_NAMES[d]}/{split}"] = \
                _collect_stats(ts, "torso_vx")
    return train, evals


def _ant_checks(check: _Checks, entry: dict, bname: str) -> None:
    """The scripted gait travels both ways; each direction's self distance is below cross."""
    sp = entry["speed"]
    if bname == "scripted_gait":
        check("ant/scripted_gait/travels",
              "the scripted gait moves the torso forward (+x) with direction +1 and "
              "backward (-x) with direction -1, in every eval episode",
              sp["fwd"]["episode_min"] > 0 and sp["bwd"]["episode_max"] < 0,
              fwd=sp["fwd"], bwd=sp["bwd"])
    for kind, mat in list(entry["matrix"].items()) + [("ae_no_position",
                                                       entry["no_position"]["ae"])]:
        m = np.array(mat["matrix"], dtype=float)
        i_f, i_b = mat["sources"].index("fwd"), mat["targets"].index("bwd")
        check(f"ant/{bname}/{kind}/fwd_self_below_cross",
              f"{kind}: AEDist(fwd->fwd, held out) < AEDist(fwd->bwd) ({bname})",
              m[i_f, mat["targets"].index("fwd")] < m[i_f, i_b],
              self=m[i_f, mat["targets"].index("fwd")], cross=m[i_f, i_b])
        j_b = mat["sources"].index("bwd")
        check(f"ant/{bname}/{kind}/bwd_self_below_cross",
              f"{kind}: AEDist(bwd->bwd, held out) < AEDist(bwd->fwd) ({bname})",
              m[j_b, i_b] < m[j_b, mat["targets"].index("fwd")],
              self=m[j_b, i_b], cross=m[j_b, mat["targets"].index("fwd")])


def _ant_part(report: dict, check: _Checks, budget: SanityBudget, seed: int,
              metric_seed: int, ant_experts: Optional[str], verbose: bool) -> tuple:
    """Ant forward vs backward for every behaviour; the scripted gait's (train, eval) sets."""
    t0 = time.perf_counter()
    report["ant"] = {}
    cfgs = budget.metric_configs
    behaviours = _ant_behaviours(report, ant_experts)
    for bname, pols in behaviours.items():
        train, evals = _ant_sets(report, budget, seed, bname, pols)
        entry = {"behaviour": {_ANT_NAMES[d]: _describe(p) for d, p in pols.items()},
                 "speed": {k: mean_speed(evals[k], "torso_vx") for k in ("fwd", "bwd")},
                 "matrix": {}, "no_position": {}}
        for kind in budget.row_kinds:
            entry["matrix"][kind] = _matrix_entry(*cross_matrix(train, evals, kind,
                                                                cfgs.get(kind), metric_seed))
            _log(verbose, f"ant/{bname}: {kind} matrix done")
        # the same without the absolute torso position, which drifts in opposite directions
        drop = ("torso_x", "torso_y")
        tr_np = {k: drop_obs_dims(v, drop) for k, v in train.items()}
        ev_np = {k: drop_obs_dims(v, drop) for k, v in evals.items()}
        entry["no_position"]["ae"] = _matrix_entry(*cross_matrix(tr_np, ev_np, "ae",
                                                                 cfgs.get("ae"), metric_seed))
        entry["no_position"]["dropped"] = list(drop)
        report["ant"][bname] = entry
        _ant_checks(check, entry, bname)
        if bname == "scripted_gait":
            ant_sets = (train, evals)
    report["timing"]["ant_s"] = round(time.perf_counter() - t0, 2)
    return ant_sets


def _order_part(report: dict, check: _Checks, budget: SanityBudget, seed: int,
                metric_seed: int, ten_sets: dict, ant_sets: tuple) -> None:
    """Order independence and determinism on the real data."""
    t0 = time.perf_counter()
    cfgs = budget.metric_configs
    order: dict = {}
    ten_pol = budget.tensegrity_policies[0]
    src0 = ten_sets[ten_pol][0][_label(0.0)]
    tgt30 = ten_sets[ten_pol][1][_label(30.0)]
    for kind in budget.row_kinds:
        metric = fit_metric(kind, src0, cfgs.get(kind), metric_seed)
        order[f"tensegrity/{ten_pol}/0->30/{kind}"] = order_independence(
            metric, tgt30, derive_seed(seed, "shuffle", kind))
        # refitting gives the value of the sweep (fit_metric is deterministic for a seed)
        ref = report["tensegrity"][ten_pol]["row0"][kind]["values"][_label(30.0)]
        check(f"determinism/tensegrity/{ten_pol}/0->30/{kind}",
              f"{kind}: a refit with the same data and seed reproduces the sweep value",
              order[f"tensegrity/{ten_pol}/0->30/{kind}"]["value"] == ref, sweep=ref,
              refit=order[f"tensegrity/{ten_pol}/0->30/{kind}"]["value"])
    ant_train, ant_eval = ant_sets
    metric = fit_metric("ae", ant_train["fwd"], cfgs.get("ae"), metric_seed)
    order["ant/scripted_gait/fwd->bwd/ae"] = order_independence(
        metric, ant_eval["bwd"], derive_seed(seed, "shuffle", "ant"))
    order["source_order/tensegrity/0->30/ae"] = source_order_independence(
        "ae", src0, tgt30, cfgs.get("ae"), metric_seed)
    report["order_independence"] = order
    for key, v in order.items():
        check(f"order/{key}", "shuffling the rows gives the identical value"
              + (" (source rows, canonical_order before fitting)" if key.startswith("source")
                 else " (target rows)"), v["identical"], value=v["value"],
              shuffled=v["shuffled_value"])
    report["timing"]["order_s"] = round(time.perf_counter() - t0, 2)


def _totals(report: dict, check: _Checks) -> None:
    """Env steps per world and the independence of every collection's episodes."""
    steps = {"tensegrity": 0, "ant": 0}
    for key, c in report["collections"].items():
        steps[key.split("/")[0]] += c["env_steps"]
    report["env_steps"] = {**steps, "total": steps["tensegrity"] + steps["ant"]}
    # reset seeds of the collections never overlap (train and eval are independent episodes)
    spans = sorted(tuple(c["reset_seeds"]) for c in report["collections"].values())
    overlap = any(b[0] < a[1] for a, b in zip(spans, spans[1:]))
    check("data/independent_episodes", "no two collections share a reset seed (held-out "
          "episodes are independent of the training episodes)", not overlap,
          n_collections=len(spans))


def run_sanity(budget: Optional[SanityBudget] = None, seed: int = 0,
               ant_experts: Optional[str] = None, verbose: bool = False) -> dict:
    """Collect the data, compute every sanity figure and return the JSON-ready report.

    Args:
      budget: data/metric budget (default :class:`SanityBudget` (), the full run).
      seed: base seed; every collection and metric seed is derived from it (recorded).
      ant_experts: optional expert cache directory (:mod:`aedist_ros.learn.experts`); when it
        holds both ``ant_direction`` experts an extra Ant matrix with expert behaviour is added.
      verbose: progress lines on stderr.
    """
    import torch
    budget = SanityBudget() if budget is None else budget
    make_rng(seed)
    t_run = time.perf_counter()
    cpu_run = time.process_time()
    report: dict = {"schema": SCHEMA, "seed": int(seed),
                    "budget": _jsonable(dataclasses.asdict(budget)), "machine": _machine(),
                    "timing": {}, "collections": {}, "checks": []}
    metric_seed = derive_seed(seed, "metric")
    report["metric_seed"] = metric_seed
    check = _Checks(report["checks"])
    ten_sets = _tensegrity_part(report, check, budget, seed, metric_seed, verbose)
    ant_sets = _ant_part(report, check, budget, seed, metric_seed, ant_experts, verbose)
    _order_part(report, check, budget, seed, metric_seed, ten_sets, ant_sets)
    _totals(report, check)
    for pname, e in report["tensegrity"].items():
        report["timing"][f"tensegrity_{pname}_s"] = e["seconds"]
    report["timing"]["wall_s"] = round(time.perf_counter() - t_run, 2)
    report["timing"]["cpu_s"] = round(time.process_time() - cpu_run, 2)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    report["machine"]["loadavg_end"] = None if load is None else [round(v, 2) for v in load]
    report["machine"]["torch_threads"] = torch.get_num_threads()
    report["all_passed"] = all(c["passed"] for c in report["checks"] if c["required"])
    return report
