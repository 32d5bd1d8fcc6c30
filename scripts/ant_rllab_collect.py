"""Copy the rllab-Ant long runs' small resumable state and curves into results/, with a table.

Reads what ``scripts/ant_rllab_evidence.sh`` writes under ``runs/ant_rllab/`` and writes
``results/maml_ant_direction_rllab/`` (``--family velocity``: ``results/maml_ant_velocity_rllab/``,
from the velocity runs):

* ``oracles/<task>.*``: each grid task's expert (finished) or its partial run (policy, best
  parameters, sampler RNG, iteration and curve: what ``train_experts`` resumes from), and
  ``oracles/curve.png``;
* ``maml_mb<M>_s<S>/`` (and ``pretrain_mb<M>_s<S>/``, the pretrained baseline, alike):
  ``checkpoints/last.safetensors`` (parameters, RNG streams, iteration:
  what ``train_maml --resume`` continues from), ``checkpoints/best.safetensors``,
  ``config.json``, ``curve.csv``, ``curve.png``, ``eval.csv`` when evaluated;
* ``summary.json`` (``protocol``, ``budget``, ``seeds``; ``null`` where nothing is measured yet)
  and ``README.md`` with the table beside the reference's rows.

To resume in a new checkout, copy the directories back (``--restore``) and rerun the evidence
script. Usage::

    .venv/bin/python scripts/ant_rllab_collect.py [--family velocity] [--runs runs/ant_rllab]
        [--restore]
"""
import argparse
import csv
import json
import shutil
from pathlib import Path
from typing import Optional

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: per family: its results directory, the reference's rows (cbfinn/maml_rl icml results,
#: ../shared/reference/maml-rl.md) and issue 14's figures (none are set for velocity)
FAMILIES = {
    "direction": {"family": "ant_direction_rllab", "title": "forward/backward",
                  "ref": {"maml": [8.7, 499.2, 500.7, 499.1], "pretrained": [3.2, 1.3, 6.5, 6.9],
                          "random": [3.1, 9.3, 16.0, 26.1], "oracle": 524.8},
                  "targets": {"oracle": 450.0, "maml_step1": 400.0, "maml_step0_max": 20.0},
                  "pace": (100, 150, 300, 400, 500)},
    "velocity": {"family": "ant_velocity_rllab", "title": "target velocity",
                 "ref": {"maml": [30.6, 96.7, 100.1, 101.4], "pretrained": [-1.8, 6.1, 8.5, 9.5],
                         "random": [-78.6, -62.8, -48.6, -35.6], "oracle": 107.9},
                 "targets": {"oracle": 95.0, "maml_step1": 80.0},
                 "pace": (0, 25, 50, 75, 100)},
}


def select(name: str) -> None:
    """Point the module at one family (``FAMILIES``): OUT, REF, TARGETS, FAMILY, RUN_KINDS."""
    global NAME, FAMILY, OUT, REF, TARGETS, RUN_KINDS, PACE_LEVELS
    f = FAMILIES[name]
    NAME, FAMILY, REF, TARGETS = name, f["family"], f["ref"], f["targets"]
    PACE_LEVELS = f["pace"]
    OUT = ROOT / "results" / f"maml_{FAMILY[:-len('_rllab')]}_rllab"
    #: run directories under runs/ant_rllab and their names under results/ (MAML and the
    #: 'pretrained' baseline: multi-task TRPO on the same tasks, no inner step)
    RUN_KINDS = {"maml": (f"maml_{name}_", "maml_"), "pretrain": (f"pretrain_{name}_",
                                                                  "pretrain_"),
                 # the preset with outer_direction 'gradient' (the step the reference's
                 # optimizer takes in effect): an ablation, not averaged into the MAML row
                 "gradient": (f"gradient_{name}_", "gradient_")}


NAME = FAMILY = ""
OUT = ROOT
REF: dict = {}
TARGETS: dict = {}
RUN_KINDS: dict = {}
#: training-return levels at which the pace of learning is read off the curves (per family)
PACE_LEVELS: tuple = ()
select("direction")
RUN_FILES = ("config.json", "curve.csv", "curve.json", "eval.csv", "eval.json")


def _rel(p: Path) -> str:
    return str(p.resolve().relative_to(ROOT))


def collect_oracles(runs: Path) -> list[dict]:
    """Copy each grid task's expert or partial run; return one row per task."""
    dst = OUT / "oracles"
    dst.mkdir(parents=True, exist_ok=True)
    rows = []
    for hash_dir in sorted((runs / "experts" / FAMILY).glob("*")):
        for cfg in hash_dir.glob("config.json"):
            shutil.copy2(cfg, dst / "config.json")
        (dst / "cache.json").write_text(json.dumps({"config_hash": hash_dir.name}) + "\n")
        slugs = {_slug(p.name) for p in hash_dir.glob("*.safetensors")}
        for slug in sorted(slugs):
            done = hash_dir / f"{slug}.safetensors"
            files = [done, *hash_dir.glob(f"{slug}.returns.json")] if done.is_file() \
                else sorted(hash_dir.glob(f"{slug}.partial*"))
            for f in files:
                shutil.copy2(f, dst / f.name)
            rows.append(_oracle_row(hash_dir, slug, done.is_file()))
    _plot_oracles(rows, dst / "curve.png")
    return rows


#: the contextual oracle's run under runs/ant_rllab (velocity: one TRPO policy with v_goal in
#: its observation, params/maml/ant_velocity_rllab_oracle.yaml) and its evaluation protocol
CONTEXT_ORACLE_RUN = {"velocity": "oracle_velocity"}
ORACLE_EVAL_TASKS, ORACLE_EVAL_TRAJS = 40, 20


def collect_context_oracle(runs: Path) -> list[dict]:
    """Copy the contextual oracle's resumable state and curve to ``OUT/oracle``; evaluate its
    last policy on the 40 held-out tasks (20 trajectories each, sampled and mean action),
    re-evaluated only when the checkpoint changed. One row in collect_oracles' format."""
    name = CONTEXT_ORACLE_RUN.get(NAME)
    run = runs / name if name else None
    if run is None or not (run / "curve.csv").is_file():
        return []
    dst = OUT / "oracle"
    rows = copy_run(run, dst)
    curve, last = [_num(r["pre_return"]) for r in rows], rows[-1]
    cfg = json.loads((run / "config.json").read_text())
    # the last policy, not the best training iteration's: each iteration's return is over 10
    # random target velocities, so the 'best' one is mostly the luckiest draw
    last_ck = dst / "checkpoints" / "last.safetensors"
    ev = _evaluate_context_oracle(last_ck, dst / "eval_oracle.json") \
        if last_ck.is_file() else {}
    _plot_oracles([{"task": f"{FAMILY}, v_goal in the observation", "curve": curve}],
                  dst / "curve.png")
    return [{"task": f"{FAMILY} (one policy, v_goal in its observation)",
             "finished": len(curve) >= int(cfg["num_iterations"]), "iterations": len(curve),
             "env_steps": int(float(last["env_steps"])), "wall_s": float(last["wall_time"]),
             "best_training_return": float(max(curve)) if curve else None,
             "last10_training_return": float(np.mean(curve[-10:])) if curve else None,
             "expert_return": ev.get("sampled"), "expert_return_mean_action":
             ev.get("mean_action"), "expert_return_trainer": None,
             "eval_episodes": ev.get("episodes"), "curve": [round(c, 3) for c in curve]}]


def _evaluate_context_oracle(checkpoint: Path, record: Path) -> dict:
    """The oracle row: mean return over the held-out tasks (``held_out_tasks(family, 40)``,
    as the protocol's), ``ORACLE_EVAL_TRAJS`` trajectories each, sampled and mean action;
    cached in ``record`` by the checkpoint's SHA-256."""
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.experts import file_sha256
    from aedist_ros.learn.sampler import BatchSampler
    from aedist_ros.sim.families import held_out_tasks
    sha = file_sha256(checkpoint)
    if record.is_file():
        old = json.loads(record.read_text())
        if old.get("sha256") == sha:
            return old
    ckpt = load_checkpoint(checkpoint)
    policy, env_kwargs = ckpt.make_policy(), dict(ckpt.config.get("env_kwargs") or {})
    sampler = BatchSampler(FAMILY, ORACLE_EVAL_TRAJS, int(ckpt.config["horizon"]), env_kwargs,
                           seed=0)
    try:
        tasks = held_out_tasks(FAMILY, ORACLE_EVAL_TASKS, 0, sampler.env)
        out = {"sha256": sha, "checkpoint": _rel(checkpoint), "tasks": ORACLE_EVAL_TASKS,
               "episodes": ORACLE_EVAL_TRAJS}
        for key, det in (("sampled", False), ("mean_action", True)):
            eps = sampler.sample(policy, tasks, deterministic=det)
            out[key] = float(np.mean([e.episode_returns().mean() for e in eps]))
    finally:
        sampler.close()
    record.write_text(json.dumps(out, indent=1) + "\n")
    return out


def _slug(name: str) -> str:
    for suffix in (".partial.best.safetensors", ".partial.safetensors", ".safetensors"):
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return name


def _oracle_row(hash_dir: Path, slug: str, done: bool) -> dict:
    from aedist_ros.learn.checkpoint import load_checkpoint
    if done:
        st = load_checkpoint(hash_dir / f"{slug}.safetensors").state
        rj = hash_dir / f"{slug}.returns.json"
        r_expert = None
        if rj.is_file():
            vals = [v["mean"] for v in json.loads(rj.read_text()).get("returns", {}).values()]
            r_expert = vals[0] if vals else None
    else:
        st = json.loads((hash_dir / f"{slug}.partial.json").read_text())
        r_expert = None
    curve = st["curve"]
    best = hash_dir / (f"{slug}.safetensors" if done else f"{slug}.partial.best.safetensors")
    ev = _evaluate_oracle(best, st.get("task_name", slug)) if best.is_file() else {}
    trainer_r = r_expert       # the expert trainer's own evaluation (finished runs only)
    if ev:
        r_expert = ev["sampled"]
    return {"task": st.get("task_name", slug), "finished": done, "iterations": len(curve),
            "env_steps": int(st["env_steps"][-1]) if st["env_steps"] else 0,
            "best_training_return": float(max(curve)) if curve else None,
            "last10_training_return": float(np.mean(curve[-10:])) if curve else None,
            "expert_return": r_expert, "expert_return_mean_action": ev.get("mean_action"),
            "expert_return_trainer": trainer_r,
            "eval_episodes": ev.get("episodes"), "curve": [round(c, 3) for c in curve]}


#: episodes of the oracles' evaluation (seed 0; sampled actions, as the reference's returns,
#: and the deterministic mean action)
EVAL_EPISODES = 20


def _evaluate_oracle(checkpoint: Path, task_name: str) -> dict:
    """R_expert of a direction's best policy: mean return over EVAL_EPISODES episodes of
    evaluate_policy (seed 0), sampled and mean-action."""
    from aedist_ros.learn.evaluate import evaluate
    from aedist_ros.sim.grammar import format_task, parse_task
    res = evaluate(str(checkpoint), "aedist_ros/AntRllab-v0", format_task(parse_task(task_name)),
                   episodes=EVAL_EPISODES, seed=0)
    return {"sampled": float(res["sampled"]["mean"]["return"]),
            "mean_action": float(res["mean"]["return"]), "episodes": EVAL_EPISODES}


def _plot_oracles(rows: list[dict], path: Path) -> None:
    if not rows:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for r in rows:
        ax.plot(r["curve"], label=r["task"])
    ax.axhline(REF["oracle"], color="k", ls="--", lw=0.8,
               label=f"reference oracle {REF['oracle']}")
    ax.set_xlabel("TRPO iteration (20 000 steps)")
    ax.set_ylabel("mean training return")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_maml(curve: list[dict], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    it = [int(r["iteration"]) for r in curve]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(it, [float(r["pre_return"]) for r in curve], "o-", ms=3, label="pre-update")
    post = [_num(r["post_return"]) for r in curve]
    if any(v is not None for v in post):
        ax.plot(it, [float("nan") if v is None else v for v in post], "o-", ms=3,
                label="after one step")
    ax.axhline(REF["maml"][1], color="k", ls="--", lw=0.8, label="reference after one step")
    ax.set_xlabel("meta-iteration")
    ax.set_ylabel("mean training return")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def copy_run(run: Path, dst: Path) -> list[dict]:
    """Copy a train_maml run's small files (RUN_FILES, the last and best checkpoints) from
    ``run`` to ``dst``; return its curve.csv rows."""
    (dst / "checkpoints").mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if (run / name).is_file():
            shutil.copy2(run / name, dst / name)
    for name in ("last.safetensors", "best.safetensors"):
        if (run / "checkpoints" / name).is_file():
            shutil.copy2(run / "checkpoints" / name, dst / "checkpoints" / name)
    with open(run / "curve.csv") as f:
        return list(csv.DictReader(f))


def collect_maml(runs: Path, kind: str = "maml") -> list[dict]:
    """Copy every run's (MAML, or with kind 'pretrain' the pretrained baseline's) resumable
    state and curves; one row per run."""
    rows = []
    src_prefix, dst_prefix = RUN_KINDS[kind]
    for run in sorted(runs.glob(f"{src_prefix}mb*_s*")):
        if not run.is_dir() or not (run / "curve.csv").is_file():
            continue
        dst = OUT / run.name.replace(src_prefix, dst_prefix)
        curve = copy_run(run, dst)
        _plot_maml(curve, dst / "curve.png", run.name)
        cfg = json.loads((run / "config.json").read_text())
        evals = []
        if (run / "eval.csv").is_file():
            with open(run / "eval.csv") as f:
                evals = list(csv.DictReader(f))
        evals = [{"iteration": int(e["iteration"]),
                  "returns": [float(e[f"return_step{j}"]) for j in range(4)
                              if f"return_step{j}" in e]} for e in evals]
        last = evals[-1] if evals else None
        work = [sum(float(c[k]) for k in PHASES) for c in curve
                if all(c.get(k) not in (None, "") for k in PHASES)]
        rows.append({"run": _rel(dst), "seed": cfg["seed"],
                     "meta_batch_size": cfg["meta_batch_size"],
                     "trajs_per_task": cfg["trajs_per_task"],
                     "fill_steps": bool(cfg.get("fill_steps", False)),
                     "outer_direction": cfg.get("outer_direction", "natural"),
                     "iterations": len(curve),
                     "env_steps": int(float(curve[-1]["env_steps"])) if curve else 0,
                     "wall_s": float(curve[-1]["wall_time"]) if curve else 0.0,
                     "pre_return_first": _num(curve[0]["pre_return"]) if curve else None,
                     "post_return_first": _num(curve[0]["post_return"]) if curve else None,
                     "pre_return_last": _num(curve[-1]["pre_return"]) if curve else None,
                     "post_return_last": _num(curve[-1]["post_return"]) if curve else None,
                     "eval_iteration": last["iteration"] if last else None,
                     "eval_returns": last["returns"] if last else None,
                     "stalled": _stalled(curve), "evals": evals,
                     "median_iteration_s": float(np.median(work)) if work else None,
                     "post_return_first_reaching": first_reaching(
                         [_num(c["post_return"]) for c in curve])})
    return rows


PACE_WINDOW = 10
#: curve.csv's phase timings of one meta-iteration (sampling, inner step, outer step)
PHASES = ("time_sample", "time_inner", "time_outer")


def outer_step_ablation(maml: list[dict], gradient: list[dict]) -> list[dict]:
    """Each ``gradient_*`` run beside the MAML run of the same seed, meta-batch, trajectories
    and batch unit: both evaluations at every iteration both reached, and each run's median
    seconds per meta-iteration (sampling + inner + outer step, from curve.csv)."""
    out = []
    for g in gradient:
        same = [m for m in maml if all(m[k] == g[k] for k in (
            "seed", "meta_batch_size", "trajs_per_task", "fill_steps"))]
        if not same:
            continue
        m = same[0]
        nat = {e["iteration"]: e["returns"] for e in m.get("evals", [])}
        rows = [{"iteration": e["iteration"], "natural": nat[e["iteration"]],
                 "gradient": e["returns"]}
                for e in g.get("evals", []) if e["iteration"] in nat]
        out.append({"natural_run": m["run"], "gradient_run": g["run"],
                    "natural_median_iteration_s": m.get("median_iteration_s"),
                    "gradient_median_iteration_s": g.get("median_iteration_s"),
                    "natural_iterations": m["iterations"], "gradient_iterations": g["iterations"],
                    "evaluations": rows})
    return out


def _targets_text(s: dict) -> str:
    """Issue 14's figures for this family, each with the measured value and by how much it
    falls short (or 'met')."""
    p = s["protocol"]
    have = {"oracle": p.get("oracle"), "maml_step1": p["maml"][1]}
    parts = []
    for key, what in (("oracle", "oracle"), ("maml_step1", "MAML after one step")):
        if key not in TARGETS:
            continue
        t, v = TARGETS[key], have[key]
        state = "not measured" if v is None else (
            "met" if v >= t else f"{t - v:.1f} short")
        parts.append(f"{what} >= {t:g} ({_f(v)}: {state})")
    if "maml_step0_max" in TARGETS:
        v, t = p["maml"][0], TARGETS["maml_step0_max"]
        state = "not measured" if v is None else ("met" if v <= t else f"{v - t:.1f} over")
        parts.append(f"with 0 steps <= {t:g} ({_f(v)}: {state})")
    return "Targets (issue 14): " + "; ".join(parts) + "."


def _ablation_lines(ab: list[dict]) -> list[str]:
    lines = []
    for a in ab:
        lines += ["## The outer step: TRPO's natural step against the reference's effective "
                  "step (ablation)", "",
                  f"`{a['natural_run']}` (natural, {a['natural_iterations']} iterations) and "
                  f"`{a['gradient_run']}` (gradient, {a['gradient_iterations']} iterations): "
                  "the same seed, tasks per iteration, batch unit and evaluation (40 held-out "
                  "tasks, 20 trajectories' steps, step sizes 0.1 then 0.05).", "",
                  "| iteration | natural: 0 / 1 / 2 / 3 steps | gradient: 0 / 1 / 2 / 3 steps "
                  "| natural minus gradient, 1 step |", "|---|---|---|---|"]
        for r in a["evaluations"]:
            n, g = r["natural"], r["gradient"]
            lines.append(f"| {r['iteration']} | {' / '.join(_f(x) for x in n)} | "
                         f"{' / '.join(_f(x) for x in g)} | {_f(n[1] - g[1])} |")
        tn, tg = a["natural_median_iteration_s"], a["gradient_median_iteration_s"]
        if tn and tg:
            lines += ["", f"Median seconds per meta-iteration (sampling + inner + outer step, "
                      f"both runs beside another lane on the 2 cores): natural {tn:.1f}, "
                      f"gradient {tg:.1f} (ratio {tg / tn:.2f})."]
        lines.append("")
    return lines


def first_reaching(curve, levels=None, window: int = PACE_WINDOW) -> dict:
    """For each level (default: the family's PACE_LEVELS), the first iteration (0-based)
    whose running mean over the last ``window`` iterations reaches it (None: never): the
    KL-bounded climb's pace."""
    x = np.asarray([np.nan if v is None else float(v) for v in curve], dtype=float)
    out = {}
    for level in PACE_LEVELS if levels is None else levels:
        hit = None
        for i in range(window - 1, len(x)):
            w = x[i - window + 1:i + 1]
            if np.isfinite(w).all() and w.mean() >= level:
                hit = i
                break
        out[str(level)] = hit
    return out


def _num(x) -> Optional[float]:
    """A curve.csv cell as a float (None when empty: the pretrained run has no post-update
    return)."""
    return float(x) if x not in (None, "") else None


def _stalled(curve: list[dict]) -> list[dict]:
    """Iterations with a phase over 10x its median and over 10 minutes: the process was
    paused (SIGSTOP, for a quiet benchmark); their seconds count in the training wall time."""
    out = []
    for key in ("time_sample", "time_inner", "time_outer"):
        vals = np.array([float(r[key]) for r in curve])
        if len(vals) < 3:
            continue
        med = float(np.median(vals))
        out += [{"iteration": int(r["iteration"]), "phase": key, "seconds": float(r[key]),
                 "median": med} for r in curve if float(r[key]) > max(10 * med, 600.0)]
    return sorted(out, key=lambda d: d["iteration"])


def summary(oracles: list[dict], maml: list[dict], checks: dict,
            pretrain: Optional[list[dict]] = None,
            gradient: Optional[list[dict]] = None) -> dict:
    def mean(xs):
        xs = [x for x in xs if x is not None]
        return float(np.mean(xs)) if xs else None

    def furthest(rows):
        """The runs evaluated at the furthest iteration any reached (a run still early in
        its training is not averaged with a finished one)."""
        done = [r for r in rows if r["eval_returns"]]
        if not done:
            return []
        it = max(r["eval_iteration"] for r in done)
        return [r for r in done if r["eval_iteration"] == it]

    def protocol_row(runs):
        evals = [r["eval_returns"] for r in runs]
        return [mean(e[j] for e in evals) for j in range(4)] if evals else [None] * 4
    pretrain = pretrain or []
    gradient = gradient or []
    averaged = {"maml": furthest(maml), "pretrained": furthest(pretrain)}
    rand0 = (checks.get("random_init") or {}).get("sampled", {}).get("mean_return")
    random = [rand0, None, None, None]
    proto = OUT / "protocol" / "adapt.json"
    random_note = "random step 0: checks.json (40 tasks x 20 trajectories)"
    if proto.is_file():   # adapt_maml --random (see README): the random-init row, 0-3 steps
        rows = {r["method"]: r["mean"] for r in json.loads(proto.read_text())["table"]}
        if "random" in rows:
            random = [float(x) for x in rows["random"]]
            random_note = ("random: protocol/adapt.json (adapt_maml --random, 40 held-out "
                           "tasks x 20 trajectories, step sizes 0.1 then 0.05)")
    ref_proto = reference_protocol(OUT / "protocol_reference" / "adapt.json")
    if ref_proto and "random" in ref_proto["rows"]:   # measured as the reference measured it
        random = ref_proto["rows"]["random"]
        random_note = ("random: protocol_reference/adapt.json (adapt_maml --random "
                       "--reference-protocol: the reference's test protocol, random init "
                       f"step sizes {ref_proto['row_step_sizes'].get('random')}, "
                       f"{ref_proto['trajs']} trajectories)")
    oracle = mean(r["expert_return"] for r in oracles) if oracles and all(
        r["expert_return"] is not None for r in oracles) else None
    return {
        "protocol_runs": {k: [{"seed": r["seed"], "iteration": r["eval_iteration"]}
                              for r in runs] for k, runs in averaged.items()},
        "per_seed": [{"run": r["run"], "seed": r["seed"], "iteration": r["eval_iteration"],
                      "returns": r["eval_returns"]} for r in maml + pretrain + gradient
                     if r["eval_returns"]],
        "protocol": {"maml": protocol_row(averaged["maml"]),
                     "pretrained": protocol_row(averaged["pretrained"]),
                     "random": random, "oracle": oracle},
        "protocol_note": "maml and pretrained: the trainer's periodic evaluation (eval.csv, 40 "
                         "held-out tasks, 20 trajectories, step sizes 0.1 then 0.05) of the "
                         "furthest evaluated iteration, averaged over the seeds that reached "
                         "it (protocol_runs; every seed's latest in per_seed); "
                         f"{random_note}; null: not measured yet",
        "oracle_training": [{**{k: v for k, v in r.items() if k != "curve"},
                             "first_reaching": first_reaching(r["curve"])} for r in oracles],
        "budget": {"meta_iterations": sum(r["iterations"] for r in maml),
                   "env_steps": sum(r["env_steps"] for r in maml),
                   "wall_s": round(sum(r["wall_s"] for r in maml), 1),
                   "oracle_env_steps": sum(r["env_steps"] for r in oracles)},
        "seeds": maml,
        "pretrained_runs": pretrain,
        "gradient_runs": gradient,
        "outer_step_ablation": outer_step_ablation(maml, gradient),
        "pretrained_budget": {"iterations": sum(r["iterations"] for r in pretrain),
                              "env_steps": sum(r["env_steps"] for r in pretrain),
                              "wall_s": round(sum(r["wall_s"] for r in pretrain), 1)},
        "reference": REF, "targets": TARGETS, "protocol_reference": ref_proto,
    }


def reference_protocol(path: Path) -> Optional[dict]:
    """An ``adapt_maml --reference-protocol`` run (its adapt.json): rows, checkpoint iteration,
    trajectories and per-row step sizes; None when not run."""
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    st = (doc["methods"].get("maml") or {}).get("info", {}).get("state", {})
    return {"source": _rel(path), "iteration": st.get("iteration"),
            "trajs": doc["trajs_per_task"], "num_tasks": doc["num_tasks"],
            "row_step_sizes": doc["settings"].get("method_step_sizes", {}),
            # absent: measured before the protocol sampled rllab's batch unit
            "fill_steps": bool(doc["settings"].get("fill_steps", False)),
            "rows": {r["method"]: [float(x) for x in r["mean"]] for r in doc["table"]}}


def _stalled_text(seeds: list[dict]) -> str:
    st = [(r["seed"], d) for r in seeds for d in r.get("stalled", [])]
    if not st:
        return ""
    total = sum(d["seconds"] - d["median"] for _, d in st)
    return ("; about " f"{total:.0f} s of it paused for quiet benchmarks or starved by other "
            "runs (a phase over 10x its median and 10 minutes: "
            + ", ".join(f"seed {sd} iteration {d['iteration']} {d['phase'][5:]} "
                        f"{d['seconds']:.0f} s" for sd, d in st) + ")")


def _f(x, nd=1):
    return "-" if x is None else f"{x:.{nd}f}"


def per_direction(path: Path) -> Optional[dict]:
    """Mean return per direction and step of an ``adapt_maml`` run (``path``: its adapt.json):
    whether the one-step gain is shared by both directions or made by one."""
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    dirs = np.array([t["params"]["direction"] for t in doc["tasks"]])
    out = {"source": _rel(path), "checkpoint": doc["settings"]["checkpoint"],
           "num_tasks": doc["num_tasks"], "trajs_per_task": doc["trajs_per_task"],
           "step_sizes": doc["step_sizes"], "methods": {}}
    for name, m in doc["methods"].items():
        r = np.asarray(m["returns"], dtype=float)          # (steps + 1, tasks)
        out["methods"][name] = {
            f"direction={d:+g}": {"n_tasks": int((dirs == d).sum()),
                                  "mean": [float(x) for x in r[:, dirs == d].mean(axis=1)],
                                  "min": [float(x) for x in r[:, dirs == d].min(axis=1)],
                                  "max": [float(x) for x in r[:, dirs == d].max(axis=1)]}
            for d in sorted(set(dirs.tolist()), reverse=True)}
    return out


def _pace_lines(s: dict) -> list[str]:
    rows = [(f"oracle TRPO, {r['task']} (100 trajectories)", r.get("first_reaching"))
            for r in s["oracle_training"]]
    rows += [(f"MAML post-update, {r['run']} (meta-batch {r['meta_batch_size']} x "
              f"{r['trajs_per_task']} trajectories)", r.get("post_return_first_reaching"))
             for r in s["seeds"]]
    rows = [(n, fr) for n, fr in rows if fr]
    if not rows:
        return []
    lines = ["## Pace of the KL-bounded climb", "",
             f"First iteration whose {PACE_WINDOW}-iteration running mean of the training "
             "return reaches each level ('-': not reached); every iteration is one TRPO step "
             "of mean KL <= 0.01.", "",
             "| curve | " + " | ".join(f">= {x}" for x in PACE_LEVELS) + " |",
             "|---|" + "---|" * len(PACE_LEVELS)]
    for name, fr in rows:
        lines.append(f"| {name} | " + " | ".join(
            "-" if fr.get(str(x)) is None else str(fr[str(x)]) for x in PACE_LEVELS) + " |")
    return lines + [""]


def _snr_lines(d: Optional[dict]) -> list[str]:
    """The meta-gradient's signal and noise (scripts/ant_rllab_gradient_snr.py), if run."""
    if not d:
        return []
    lines = [f"## Signal and noise of the meta-gradient (`{d['source']}`)", "",
             f"`{d['command']}`: {d['n_tasks']} tasks (half each direction) x "
             f"{d['trajs_per_task']} trajectories before and after the inner step, from the "
             f"checkpoint of iteration {d['iteration']}; every task's own second-order "
             "meta-gradient (plain gradient, not the natural step).", "",
             "| | tasks | unbiased squared norm of the mean gradient | spread per task "
             "(mean squared distance of g_i to the mean) | signal / noise per task |",
             "|---|---|---|---|---|"]
    for name, v in d["per_direction"].items():
        lines.append(f"| {name} | {v['n_tasks']} | {v['mean_grad_norm2_unbiased']:.4f} | "
                     f"{v['within_spread']:.3f} | {v['signal_to_noise_per_task']:.4f} |")
    lines.append(f"| both (the meta-gradient) | {d['n_tasks']} | "
                 f"{d['mean_grad_norm2_unbiased']:.4f} | {d['total_spread']:.3f} | "
                 f"{d['signal_to_noise_per_task']:.4f} |")
    pa = d["predicted_alignment"]
    cos = ", ".join(f"meta-batch {m}: " + ("not measurable" if v["cos"] is None
                                           else f"{v['cos']:.2f}") for m, v in pa.items())
    lines += ["", f"cos(g_+, g_-) of the two directions' mean gradients: "
              f"{d['cos_between_directions']:+.3f}; predicted alignment of a meta-batch's "
              f"gradient with the true meta-gradient: {cos} (noise floor of the "
              f"{d['n_tasks']}-task mean: {d['noise_floor_of_the_mean']:.4f}).", ""]
    return lines


def _per_direction_lines(pd: Optional[dict]) -> list[str]:
    if not pd:
        return []
    lines = ["## Per direction (`" + pd["source"] + "`)", "",
             f"`adapt_maml` on the last MAML checkpoint ({pd['num_tasks']} held-out tasks x "
             f"{pd['trajs_per_task']} trajectories, step size {pd['step_sizes'][0]}; command "
             "in Notes): mean return over the tasks of each direction, [min, max] over tasks.",
             "", "| method, direction | tasks | 0 steps | 1 step |", "|---|---|---|---|"]
    for name, per in pd["methods"].items():
        for d, v in per.items():
            cells = " | ".join(f"{_f(m)} [{_f(lo)}, {_f(hi)}]"
                               for m, lo, hi in zip(v["mean"], v["min"], v["max"]))
            lines.append(f"| {name}, {d} | {v['n_tasks']} | {cells} |")
    return lines + [""]


def readme(s: dict, checks: Optional[dict] = None, snr: Optional[dict] = None) -> str:
    p, b = s["protocol"], s["budget"]
    lines = [
        f"# MAML on rllab's Ant {FAMILIES[NAME]['title']} ({FAMILY})",
        "",
        "rllab's Ant (`aedist_ros/AntRllab-v0`, the reference's conventions; see "
        f"`aedist_ros/sim/ant_rllab.py`), preset `params/maml/{FAMILY}.yaml` with "
        "the meta-batch given below. Runs: `scripts/ant_rllab_evidence.sh` (background, "
        f"resumable); this directory: `scripts/ant_rllab_collect.py{_flag()}`. "
        "Runs still in progress: every number is the state at collection time.",
        "",
        "| row | 0 steps | 1 step | 2 steps | 3 steps |",
        "|---|---|---|---|---|",
    ]
    for key, name in (("maml", "MAML"), ("pretrained", "pretrained"), ("random", "random init")):
        ref = REF[key]
        lines.append(f"| reference {name} | " + " | ".join(_f(x) for x in ref) + " |")
        lines.append(f"| ours {name} | " + " | ".join(_f(x) for x in p[key]) + " |")
    lines.append(f"| reference oracle | {_f(REF['oracle'])} | | | |")
    lines.append(f"| ours oracle | {_f(p['oracle'])} | | | |")
    rp = s.get("protocol_reference")
    if rp:
        for key, name in (("maml", "MAML"), ("pretrained", "pretrained")):
            if key in rp["rows"]:
                when = "" if rp["fill_steps"] else \
                    f" (trajectory batches; iteration {rp['iteration']} of that run)"
                lines.append(f"| ours {name}, the reference's test protocol{when} | "
                             + " | ".join(_f(x) for x in rp["rows"][key]) + " |")
    pr = s.get("protocol_runs", {})
    lines += [""] if not any(pr.values()) else ["", "Ours MAML / pretrained: " + "; ".join(
        f"{k} seed(s) {', '.join(str(r['seed']) for r in v)} at iteration "
        f"{v[0]['iteration']}" for k, v in pr.items() if v) + " (the furthest evaluated "
        "iteration; a run still early in its training is listed below, not averaged in)."]
    for r in s.get("per_seed", []):
        lines.append(f"- {r['run']}, latest evaluation (iteration {r['iteration']}): "
                     + " / ".join(_f(x) for x in r["returns"]))
    for d in sorted(OUT.glob("trajectory_batches_*")):
        with open(d / "curve.csv") as f:
            n_its = sum(1 for _ in csv.DictReader(f))
        ev = []
        if (d / "eval.csv").is_file():
            with open(d / "eval.csv") as f:
                ev = list(csv.DictReader(f))
        lines.append(f"- {_rel(d)} (stopped, not averaged in): the same preset with "
                     f"trajectory batches, {n_its} meta-iterations; its evaluations " + "; ".join(
                         f"{int(e['iteration'])}: " + " / ".join(
                             _f(float(e[f'return_step{j}'])) for j in range(4)) for e in ev))
    if rp:
        lines += ["", f"The reference's test protocol (`{rp['source']}`; cbfinn/maml_rl "
                  "test_maml_ant*.py, `adapt_maml --reference-protocol`): "
                  f"{rp['num_tasks']} held-out tasks, {rp['trajs']} trajectories per step, "
                  "per row the step sizes " + "; ".join(
                      f"{k} {', '.join(f'{x:g}' for x in v)}"
                      for k, v in rp["row_step_sizes"].items())
                  + f" (first, then later steps); the MAML checkpoint of iteration "
                  f"{rp['iteration']}" + ("" if rp["fill_steps"] else
                                          ", sampled as trajectory batches (before the "
                                          "protocol had rllab's batch unit)")
                  + ". Our trainer's evaluation (the 'ours MAML' row) steps "
                  "every row with 0.1 then 0.05 and 20 trajectories; the reference stepped "
                  "its random init with 1.0 and its pretrained policy with 0.2, so the "
                  "'ours random init' row is the reference protocol's."]
    lines += ["", _targets_text(s) + " '-': not measured yet.", "",
              "## Budget so far", "",
              f"- MAML: {b['meta_iterations']} meta-iterations, {b['env_steps']:,} env steps, "
              f"{b['wall_s']:.0f} s of training wall time (reference: 500-800 meta-iterations, "
              "meta-batch 40)" + _stalled_text(s["seeds"]),
              f"- oracles: {b['oracle_env_steps']:,} env steps (reference: 40 M)", ""]
    pb = s.get("pretrained_budget") or {}
    if pb.get("iterations"):
        lines.insert(-1, f"- pretrained baseline (multi-task TRPO on the same tasks, no inner "
                     f"step; `train_maml --algo pretrain`): {pb['iterations']} iterations, "
                     f"{pb['env_steps']:,} env steps, {pb['wall_s']:.0f} s")
    lines += ["## MAML runs", "", "Batch unit: 'steps' is rllab's (`fill_steps`: trajs/task x "
              "horizon env steps per task in whole episodes, as the reference's sampler); "
              "'trajectories' (runs started before the port had it) is trajs/task episodes "
              "however short, about 60-90 % of those steps. Outer step: 'natural' is TRPO's "
              "(conjugate gradient on the exact KL Hessian); 'gradient' the plain "
              "meta-gradient scaled to the KL bound, the step the reference's optimizer takes "
              "in effect (its finite-difference Hessian product underflows: `hvp_probe/`); "
              "gradient_* runs are that ablation, not averaged into the MAML row.", "",
              "| run | meta-batch | trajs/task | batch unit | outer step | iterations | env steps "
              "| pre / post return, first iteration | last iteration |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in s["seeds"] + s.get("pretrained_runs", []) + s.get("gradient_runs", []):
        unit = "steps" if r.get("fill_steps") else "trajectories"
        lines.append(f"| {r['run']} | {r['meta_batch_size']} | {r['trajs_per_task']} | {unit} | "
                     f"{r.get('outer_direction', 'natural')} | "
                     f"{r['iterations']} | {r['env_steps']:,} | {_f(r['pre_return_first'])} / "
                     f"{_f(r['post_return_first'])} | {_f(r['pre_return_last'])} / "
                     f"{_f(r['post_return_last'])} |")
    lines += ["", f"## Oracles ({ORACLE_UNIT[NAME]}, 100 trajectories per iteration)",
              "", "| task | finished | iterations | env steps | best training return | "
              "mean of last 10 | R_expert sampled | R_expert mean action |",
              "|---|---|---|---|---|---|---|---|"]
    for r in s["oracle_training"]:
        lines.append(f"| {r['task']} | {r['finished']} | {r['iterations']} | "
                     f"{r['env_steps']:,} | {_f(r['best_training_return'])} | "
                     f"{_f(r['last10_training_return'])} | {_f(r['expert_return'])} | "
                     f"{_f(r.get('expert_return_mean_action'))} |")
    lines += ["", ORACLE_EVAL_TEXT[NAME]]
    lines += ["", "Curves: `oracles/curve.png`, `maml_*/curve.png`, `pretrain_*/curve.png`.",
              ""]
    lines += (_checks_lines if NAME == "direction" else _velocity_checks_lines)(checks or {})
    lines += _pace_lines(s)
    lines += _ablation_lines(s.get("outer_step_ablation") or [])
    lines += _per_direction_lines(s.get("per_direction"))
    lines += _snr_lines(snr)
    if NAME == "velocity":
        return "\n".join(lines + VELOCITY_NOTES)
    lines += ["## Notes", "",
              "- Meta-batch 20, not the reference's 40: one meta-batch-20 iteration (about "
              "230 000 env steps with early terminations) took 600-750 s on this 2-core "
              "machine at load averages of 20-30 (seven sessions shared it); 40 doubles "
              "that. Every MAML number above is at meta-batch 20 (`META_BATCH=40` is the "
              "script's first argument).",
              "- The oracles are single-task TRPO per direction (1000 iterations of 100 "
              "trajectories each planned, the reference's 40 M steps for the pair); the "
              "reference's oracle is one policy with the direction in its observation.",
              "- MuJoCo >= 2 cannot reproduce the reference's MuJoCo 1.31 contacts exactly "
              "(`mjcf/ant_rllab.xml` documents the approximation).",
              "- Random-init row: `adapt_maml --checkpoint <MAML last.safetensors> --random "
              "--family ant_direction_rllab --tasks 40 --trajs 20 --steps 3 --step-sizes 0.1 "
              "0.05 --out <dir>`, its adapt.json and adapt.md in `protocol/` (the same command "
              "measured the MAML rows of the checkpoint it was given: `protocol/adapt.md`).",
              "- Pretrained row: `PRETRAIN=1 bash scripts/ant_rllab_evidence.sh` (lane C: "
              "`train_maml --algo pretrain`, the same preset, meta-batch and tasks, TRPO on "
              "the pre-update returns of all tasks, no inner step), evaluated by the trainer "
              "with the same protocol as the MAML row (0-3 VPG steps from the pretrained "
              "policy).",
              "- Per-direction table: `adapt_maml --checkpoint "
              "results/maml_ant_direction_rllab/maml_mb20_s0/checkpoints/last.safetensors "
              "--family ant_direction_rllab --tasks 40 --trajs 20 --steps 1 --step-sizes 0.1 "
              "--out <dir>`, its adapt.json and adapt.md in `protocol_last/`.",
              "- Resume in a fresh checkout: `.venv/bin/python scripts/ant_rllab_collect.py "
              "--restore`, then `bash scripts/ant_rllab_evidence.sh`.", ""]
    return "\n".join(lines)


#: what one oracle is trained on, per family
ORACLE_UNIT = {"direction": "single-task TRPO per direction",
               "velocity": "one TRPO policy with v_goal in its observation, trained on "
                           "U(0, 3) m/s"}
ORACLE_EVAL_TEXT = {
    "direction": f"R_expert: the best-so-far policy of each task (the partial run's best "
                 f"iteration while unfinished), {EVAL_EPISODES} episodes of `evaluate_policy` "
                 "(seed 0), sampled actions (as the reference's returns; the 'ours oracle' "
                 "row) and the deterministic mean action.",
    "velocity": f"R_expert: the last policy (`oracle/checkpoints/last.safetensors`; each "
                "iteration's training return is over 10 random target velocities, so the "
                "best iteration's is mostly the luckiest draw) on the "
                f"{ORACLE_EVAL_TASKS} held-out tasks of the "
                f"protocol, {ORACLE_EVAL_TRAJS} trajectories each (`oracle/eval_oracle.json`), "
                "sampled actions (as the reference's returns; the 'ours oracle' row) and the "
                "deterministic mean action. Training return: the mean over the iteration's "
                "10 target velocities x 10 trajectories."}
VELOCITY_NOTES = [
    "## Notes", "",
    "- Meta-batch 40 with 20 trajectories per task, the reference's settings (the same env "
    "steps per iteration as the direction runs' meta-batch 20 with 40 trajectories).",
    "- The oracle is the reference's: one TRPO policy with the target velocity appended to "
    "its observation (`task_in_observation`, as AntEnvOracle), trained over U(0, 3) m/s, "
    "20 000 steps per iteration, 2000 iterations planned (`train_maml --preset "
    "ant_velocity_rllab_oracle --out runs/ant_rllab/oracle_velocity`: multi-task TRPO with "
    "no inner step, 10 velocities x 10 trajectories per iteration). It serves every target "
    "velocity exactly, also study arm B's. (`params/experts/ant_velocity_rllab.yaml`, "
    "single-task TRPO on a 0.25 m/s grid, is the per-task alternative; not run.)",
    "- MuJoCo >= 2 cannot reproduce the reference's MuJoCo 1.31 contacts exactly "
    "(`mjcf/ant_rllab.xml` documents the approximation).",
    "- Random-init row: `adapt_maml --checkpoint <MAML checkpoint> --random --family "
    "ant_velocity_rllab --tasks 40 --trajs 20 --steps 3 --step-sizes 0.1 0.05 --out <dir>`, "
    "its adapt.json and adapt.md in `protocol/` (the same command measured the MAML rows of "
    "the checkpoint it was given, `protocol/adapt.md`; the table's MAML row is the trainer's "
    "own evaluation).",
    "- Runs: `bash scripts/ant_rllab_evidence.sh 40 SEED velocity` (`ORACLES=0` leaves the "
    "oracle lane alone). Resume in a fresh checkout: `.venv/bin/python "
    "scripts/ant_rllab_collect.py --family velocity --restore`, then the same command.", ""]


def _flag() -> str:
    return "" if NAME == "direction" else f" --family {NAME}"


def _velocity_checks_lines(c: dict) -> list[str]:
    """The velocity family's cheap checks (checks.json) as README lines."""
    if not c:
        return []
    ri, z = c["random_init"], c["zero_action"]
    return ["## Cheap checks (`checks.json`, `scripts/ant_rllab_checks.py --family velocity`)",
            "",
            f"- Random init (std 1) at step 0, each step's -|v_x - v_goal| averaged over v_goal "
            f"~ U(0, 3): {ri['paired_mean']:.2f} (spread {ri['paired_std_over_seeds']:.2f} over "
            f"{len(ri['paired'])} policy seeds of {ri['paired'][0]['episodes']} episodes); the "
            f"reference's protocol ({ri['sampled']['tasks']} tasks x "
            f"{ri['sampled']['trajs_per_task']} trajectories, seed {ri['sampled']['seed']}): "
            f"{ri['sampled']['mean_return']:.2f} (standard error "
            f"{ri['sampled']['std_over_tasks'] / np.sqrt(ri['sampled']['tasks']):.1f}); "
            f"reference {c['reference']['random_init_step0']}.",
            f"- Zero action (v_goal 1.5): episodes of {sorted(set(z['lengths']))} steps, return "
            f"{z['mean_return']:.2f}.", ""]


def _checks_lines(c: dict) -> list[str]:
    """The cheap checks of checks.json as README lines."""
    if not c:
        return []
    ri, out = c["random_init"], ["## Cheap checks (`checks.json`, `scripts/ant_rllab_checks.py`)",
                                 ""]
    out.append(f"- Random init (std 1) at step 0, averaged over both directions: "
               f"{ri['paired_mean']:.2f} (spread {ri['paired_std_over_seeds']:.2f} over "
               f"{len(ri['paired'])} policy seeds of {ri['paired'][0]['episodes']} episodes, "
               f"each episode scored under +1 and -1); the reference's protocol (40 tasks x 20 "
               f"trajectories, seed 0): {ri['sampled']['mean_return']:.2f} (standard error "
               f"{ri['sampled']['std_over_tasks'] / np.sqrt(ri['sampled']['tasks']):.1f}: the "
               f"forward term does not cancel); reference 3.1.")
    z = c["zero_action"]
    out.append(f"- Zero action: episodes of {sorted(set(z['lengths']))} steps, return "
               f"{z['mean_return']:.2f}.")
    t = c.get("trpo")
    if t and "per_seed" in t:
        for r in t["per_seed"]:
            a, b = r["rllab"], r["torque_preset"]
            out.append(f"- 20 TRPO iterations on direction +1 ({a['trajs_per_iteration']} "
                       f"trajectories each), seed {r['seed']}: rllab's Ant slope "
                       f"{a['slope']:.2f} per iteration (first 5 {a['first5_mean']:.1f} -> last "
                       f"5 {a['last5_mean']:.1f}), the torque preset {b['slope']:.2f} "
                       f"({b['first5_mean']:.1f} -> {b['last5_mean']:.1f}).")
        out.append(f"- rllab's Ant rises faster on every seed: {t['rllab_rises_faster']}. "
                   "`checks_v1.json`: the first version of the check (seed 0, rise = last-5 "
                   "mean minus the first iteration) gave a tie, 11.4 against 11.6, because "
                   "rllab's first iteration happened to score 20.0.")
    return out + [""]


def restore(runs: Path) -> None:
    """Put the committed resumable state back under ``runs`` (a fresh checkout)."""
    for src_prefix, dst_prefix in RUN_KINDS.values():
        for d in OUT.glob(f"{dst_prefix}mb*_s*"):
            dst = runs / d.name.replace(dst_prefix, src_prefix, 1)
            shutil.copytree(d, dst, dirs_exist_ok=True)
    name = CONTEXT_ORACLE_RUN.get(NAME)
    if name and (OUT / "oracle").is_dir():
        shutil.copytree(OUT / "oracle", runs / name, dirs_exist_ok=True)
    cache = OUT / "oracles" / "cache.json"
    if cache.is_file():
        h = json.loads(cache.read_text())["config_hash"]
        dst = runs / "experts" / FAMILY / h
        dst.mkdir(parents=True, exist_ok=True)
        for f in (OUT / "oracles").glob("*.safetensors"):
            shutil.copy2(f, dst / f.name)
        for f in [*(OUT / "oracles").glob("*.partial.json"), OUT / "oracles" / "config.json"]:
            if f.is_file():
                shutil.copy2(f, dst / f.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(ROOT / "runs" / "ant_rllab"))
    ap.add_argument("--family", choices=sorted(FAMILIES), default="direction",
                    help="which family's runs (default direction)")
    ap.add_argument("--restore", action="store_true",
                    help="copy the committed state back into --runs instead")
    args = ap.parse_args()
    select(args.family)
    runs = Path(args.runs)
    if args.restore:
        restore(runs)
        return
    OUT.mkdir(parents=True, exist_ok=True)
    checks_path = OUT / "checks.json"
    checks = json.loads(checks_path.read_text()) if checks_path.is_file() else {}
    s = summary(collect_oracles(runs) + collect_context_oracle(runs), collect_maml(runs),
                checks, collect_maml(runs, "pretrain"), collect_maml(runs, "gradient"))
    if NAME == "direction":
        s["per_direction"] = per_direction(OUT / "protocol_last" / "adapt.json")
    (OUT / "summary.json").write_text(json.dumps(s, indent=1) + "\n")
    snr_path = OUT / "gradient_snr" / "it500.json"   # scripts/ant_rllab_gradient_snr.py
    snr = {"source": _rel(snr_path), **json.loads(snr_path.read_text())} \
        if snr_path.is_file() else None
    (OUT / "README.md").write_text(readme(s, checks, snr))
    print(json.dumps(s["budget"]))


if __name__ == "__main__":
    main()
