"""Regenerate results/tensegrity_locomotion/ (table JSON/Markdown, curves) from checkpoints.

Every learned row is :func:`aedist_ros.learn.evaluate.evaluate` -- the code of the
``evaluate_policy`` console script -- on the committed checkpoints, deterministic mean action,
30 s episodes, reset seeds 0..N-1; the scripted gait rows are
:func:`aedist_ros.sim.gait.gait_speed` (open loop, the same seeds). Usage (from the repository
root)::

    python scripts/tensegrity_locomotion_table.py [--out results/tensegrity_locomotion]
        [--episodes 3] [--inclines 0 5 10 15 17.5 20 22 24 25 30] [--only-meta STEM ...]

``--only-meta maml_bias_s0`` evaluates only those meta-policies of ``meta/`` (0-3 steps at
each incline) and merges their columns into the existing ``table.json`` (every other number
kept as it is); the summaries of every meta-policy are recomputed from the merged rows.
``--adapt-seeds N`` adapts each of them with N sampler seeds per incline: the columns hold the
seed means and each seed's run, the summary the one-step share per seed with its 95 % interval;
``--first-seed S`` starts the seeds at S (fresh seeds for an inner step tuned on 0, 1000, ...).
An ES-MAML meta-policy (``algo: es_maml``) is adapted with its own ES step (evaluate_policy's
default for it), every other with VPG steps. ``--paired A B`` records the per-seed difference
of two such columns' one-step shares (same seeds) with its 95 % interval under ``paired`` in
table.json (and in table.md): for example a meta-policy against its own warm start.

Rows: ``scripted`` (the open-loop tuned gait of ``tensegrity_demo``), ``landing_zero`` (the
gait-residual policy at initialisation: the scripted pattern and timing under landing control,
i.e. with support-face tracking), ``search`` (the gait-search result of the nearest searched
incline, ``search/`` and, superseding it where both searched an incline, the best gait of each
incline of the curriculum, ``curriculum/curriculum.json``), ``expert`` (the cached TRPO expert
of the nearest trained incline, ``experts/``; where several were trained for one incline, the
one warm-started from that incline's ``search`` checkpoint), and, for every meta-policy in
``meta/`` (MAML, pretrained), ``meta:<name>`` with the speeds before and after 1-3 adaptation
steps (evaluate_policy ``--adapt-steps``: VPG steps on sampled episodes of the incline).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from aedist_ros.learn.checkpoint import load_checkpoint
from aedist_ros.experiments.study.graph import write_json_atomic
from aedist_ros.learn.es_step import es_step_of
from aedist_ros.learn.evaluate import evaluate, evaluate_steps, mean_row
from aedist_ros.sim.gait import gait_speed

ENV = "aedist_ros/TensegrityLocomotion-v0"
KWARGS = {"control": "landing", "episode_seconds": 30.0}
BAR = 1.5
#: The issue's figures: incline -> minimum uphill speed (bar lengths/s) of a learned expert.
TARGETS = {0.0: 0.40, 10.0: 0.25, 20.0: 0.10, 24.0: 0.0}


def by_incline(root: Path, pattern: str) -> dict[float, list[Path]]:
    """incline -> checkpoints, for the checkpoints matching ``pattern`` under ``root``."""
    out: dict[float, list[Path]] = {}
    for path in sorted(root.glob(pattern)):
        st = load_checkpoint(path).state
        out.setdefault(float(st["task"]["params"]["incline"]), []).append(path)
    return out


def searched_gaits(out: Path) -> dict[float, Path]:
    """incline -> the gait-search checkpoint of the table: ``search/``, superseded by the
    curriculum's best gait on its own incline (``curriculum/curriculum.json``)."""
    found = {inc: paths[-1] for inc, paths in by_incline(out / "search", "*.safetensors").items()}
    cur = out / "curriculum" / "curriculum.json"
    if cur.is_file():
        best: dict[float, tuple[float, str]] = {}
        for r in json.loads(cur.read_text())["rows"]:
            if r["incline"] == r["searched_on"] and (
                    r["searched_on"] not in best or r["speed_bar_lengths_s"] >
                    best[r["searched_on"]][0]):
                best[r["searched_on"]] = (r["speed_bar_lengths_s"], r["checkpoint"])
        found.update({inc: out / "curriculum" / name for inc, (_, name) in best.items()})
    return found


def experts_by_incline(out: Path, found: dict[float, Path]) -> dict[float, Path]:
    """incline -> cached TRPO expert; of several, the one warm-started from ``found``'s gait."""
    def warm_start(path: Path) -> tuple[str, ...]:
        return Path(load_checkpoint(path).config.get("init_checkpoint", "")).parts[-2:]

    chosen = {}
    for inc, paths in by_incline(out / "experts", "*/*/*.safetensors").items():
        gait = found[inc].parts[-2:] if inc in found else None
        chosen[inc] = ([p for p in paths if warm_start(p) == gait] or paths)[-1]
    return chosen


def speed_row(res: dict) -> dict:
    m = res["mean"]
    return {"speed_bar_lengths_s": m["speed_bar_lengths_s"], "speed_m_s": m["speed_m_s"],
            "distance_m": m["distance_m"], "return": m["return"], "nan": m["nan"],
            "sampled_return": res.get("sampled", {}).get("mean", {}).get("return"),
            "sampled_speed_bar_lengths_s":
                res.get("sampled", {}).get("mean", {}).get("speed_bar_lengths_s")}


def incline_row(inc, out, ex, found, init, metas, episodes) -> dict:
    """The table row of one incline."""
    task = f"tensegrity_incline:incline={inc:g}"
    sc = [gait_speed(inc, 30.0, s)["bar_lengths_per_s"] for s in range(episodes)]
    row = {"incline_deg": inc, "scripted_bar_lengths_s": float(np.mean(sc))}
    if init.is_file():
        row["landing_zero"] = speed_row(evaluate(str(init), ENV, task, KWARGS, 0,
                                                 episodes))
    if found:
        src = min(found, key=lambda k: (abs(k - inc), -k))
        res = evaluate(str(found[src]), ENV, task, KWARGS, 0, episodes)
        row["search"] = {"trained_incline_deg": src, **speed_row(res),
                         "checkpoint": str(found[src].relative_to(out))}
    if ex:
        src = min(ex, key=lambda k: (abs(k - inc), -k))
        res = evaluate(str(ex[src]), ENV, task, KWARGS, 0, episodes)
        row["expert"] = {"trained_incline_deg": src, **speed_row(res),
                         "checkpoint": str(ex[src].relative_to(out))}
    if inc in TARGETS:
        row["target_bar_lengths_s"] = TARGETS[inc]
        for key in ("search", "expert"):
            if key in row:
                v = row[key]["speed_bar_lengths_s"]
                row[key]["target_met"] = bool(v >= TARGETS[inc] if inc != 24.0 else v > 0)
    for meta in metas:
        row[f"meta:{meta.stem}"] = {
            str(k): speed_row(evaluate(str(meta), ENV, task, KWARGS, k, episodes))
            for k in range(4)}
    print(json.dumps(row), file=sys.stderr, flush=True)
    return row


#: Adaptation seed j of ``--adapt-seeds`` is ``ADAPT_SEED_STRIDE * j``: seed 0 is the one
#: every earlier column used, and the evaluation episodes' reset seeds (seed .. seed +
#: episodes - 1) of different adaptation seeds do not overlap.
ADAPT_SEED_STRIDE = 1000


def checkpoint_digest(meta: Path) -> str:
    """The first 16 hex digits of the checkpoint file's SHA-256: what names its runs."""
    return hashlib.sha256(meta.read_bytes()).hexdigest()[:16]


def adapt_key(inc, meta: Path, episodes, seed) -> str:
    """The cache file name of one adaptation run: the checkpoint's content, incline, seed and
    episodes (not the code: clear the cache when the evaluation changes)."""
    return f"{meta.stem}-{checkpoint_digest(meta)}-inc{inc:g}-seed{seed}-ep{episodes}.json"


def adapt_run(inc, meta, episodes, seed, cache=None) -> dict:
    """One 3-step adaptation of ``meta`` at incline ``inc`` with sampler seed ``seed``: the
    mean-action speeds of ``evaluate_policy --adapt-steps K`` for K = 0..3
    (:func:`~aedist_ros.learn.evaluate.evaluate_steps`; no sampled episodes). With ``cache``
    (a directory), a run found there is read instead, and a new one written there at once."""
    path = Path(cache) / adapt_key(inc, meta, episodes, seed) if cache else None
    if path is not None and path.is_file():
        return json.loads(path.read_text())["row"]
    task = f"tensegrity_incline:incline={inc:g}"
    res = evaluate_steps(str(meta), ENV, task, KWARGS, 3, episodes, seed=seed)
    row = {str(k): speed_row(r) for k, r in enumerate(res)}
    print(json.dumps({"incline_deg": inc, "meta": meta.stem, "seed": seed, **row}),
          file=sys.stderr, flush=True)
    if path is not None:
        write_json_atomic(path, {"incline_deg": inc, "meta": meta.stem, "seed": seed,
                                 "episodes": episodes, "row": row})
    return row


def meta_column(runs: list[dict], seeds: list[int], digest: str | None = None) -> dict:
    """The ``meta:<stem>`` column of one incline from its adaptation runs, one per seed: the
    seed-averaged speeds under "0".."3" and, with several seeds, each run under "by_seed";
    ``digest`` (:func:`checkpoint_digest`) records which checkpoint the runs adapted."""
    col = {str(k): mean_row([r[str(k)] for r in runs], keys=list(runs[0][str(k)]))
           for k in range(4)}
    if len(runs) > 1 or list(seeds) != [0]:
        col["adapt_seeds"] = seeds
        col["by_seed"] = runs
    if digest is not None:
        col["checkpoint_sha256_16"] = digest
    return col


def runs_in_table(col: dict | None, digest: str) -> dict[int, dict]:
    """seed -> adaptation run already in table column ``col``, when the column records the
    same checkpoint ``digest`` (the runs are deterministic given checkpoint, incline and seed,
    so a later ``--adapt-seeds N`` computes only the seeds the column lacks)."""
    if not col or col.get("checkpoint_sha256_16") != digest:
        return {}
    if "by_seed" in col:
        return dict(zip(col["adapt_seeds"], col["by_seed"]))
    return {0: {str(k): col[str(k)] for k in range(4)}}


def record_pairs(out: Path, pairs) -> int:
    """``--paired``: the paired comparisons into table.json (and table.md)."""
    path = out / "table.json"
    table = json.loads(path.read_text())
    try:
        got = {f"{a} - {b}": paired_share(table.get("meta_summary", {}), a, b)
               for a, b in pairs}
    except ValueError as exc:
        print(f"tensegrity_locomotion_table: {exc}", file=sys.stderr)
        return 2
    table["paired"] = {**table.get("paired", {}), **got}
    path.write_text(json.dumps(table, indent=2) + "\n")
    write_markdown(out, table)
    return 0


def only_meta(out: Path, args, all_metas: list[Path]) -> int:
    """``--only-meta``: new meta-policy columns merged into the existing table.json."""
    table_path = out / "table.json"
    if not table_path.is_file():
        print(f"tensegrity_locomotion_table: --only-meta needs an existing {table_path}",
              file=sys.stderr)
        return 2
    by_stem = {m.stem: m for m in all_metas}
    missing = [s for s in args.only_meta if s not in by_stem]
    if missing:
        print(f"tensegrity_locomotion_table: --only-meta {', '.join(missing)}: not in "
              f"{out / 'meta'} (there: {', '.join(sorted(by_stem)) or 'none'})",
              file=sys.stderr)
        return 2
    metas = [by_stem[s] for s in args.only_meta]
    table = json.loads(table_path.read_text())
    rows = {r["incline_deg"]: r for r in table["rows"]}
    unknown = [inc for inc in args.inclines if inc not in rows]
    if unknown:
        print(f"tensegrity_locomotion_table: --only-meta: inclines {unknown} have no row in "
              f"{table_path}", file=sys.stderr)
        return 2
    seeds = [args.first_seed + ADAPT_SEED_STRIDE * j for j in range(args.adapt_seeds)]
    if args.cache:
        Path(args.cache).mkdir(parents=True, exist_ok=True)
    digests = {m.stem: checkpoint_digest(m) for m in metas}
    done = {(inc, m.stem): runs_in_table(rows[inc].get(f"meta:{m.stem}"), digests[m.stem])
            for inc in args.inclines for m in metas}
    jobs = [(inc, meta, table["episodes"], seed, args.cache)
            for inc in args.inclines for meta in metas for seed in seeds
            if seed not in done[(inc, meta.stem)]]
    print(f"tensegrity_locomotion_table: {len(jobs)} adaptation runs to do "
          f"({sum(len(d) for d in done.values())} already in {table_path})", file=sys.stderr)
    if args.jobs > 1:
        from multiprocessing import Pool
        with Pool(args.jobs) as pool:
            runs = pool.starmap(adapt_run, jobs, chunksize=1)
    else:
        runs = [adapt_run(*j) for j in jobs]
    for (inc, meta, _, seed, _), run in zip(jobs, runs):
        done[(inc, meta.stem)][seed] = run
    for (inc, stem), got in done.items():
        rows[inc][f"meta:{stem}"] = meta_column([got[s] for s in seeds], seeds, digests[stem])
    present = [m for m in all_metas if any(f"meta:{m.stem}" in r for r in table["rows"])]
    table["meta_summary"] = {m.stem: meta_summary(table["rows"], m) for m in present}
    table_path.write_text(json.dumps(table, indent=2) + "\n")
    write_markdown(out, table)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/tensegrity_locomotion")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--jobs", type=int, default=1, help="inclines evaluated in parallel")
    p.add_argument("--merge", action="store_true",
                   help="keep the rows of table.json for inclines not given in --inclines")
    p.add_argument("--inclines", type=float, nargs="+",
                   default=[0.0, 5.0, 10.0, 15.0, 17.5, 20.0, 22.0, 24.0, 25.0, 30.0])
    p.add_argument("--only-meta", nargs="+", metavar="STEM",
                   help="evaluate only these meta-policies of meta/ and merge them into the "
                        "existing table.json")
    p.add_argument("--adapt-seeds", type=int, default=1, metavar="N",
                   help="with --only-meta: adapt each meta-policy with N sampler seeds (0, "
                        f"{ADAPT_SEED_STRIDE}, ...) per incline and average (default 1: seed 0)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S",
                   help="with --only-meta: the adaptation seeds start here (S, S + "
                        f"{ADAPT_SEED_STRIDE}, ...; default 0): fresh seeds for an inner step "
                        "whose settings were chosen on seeds 0, 1000, ...")
    p.add_argument("--cache", metavar="DIR",
                   help="with --only-meta: keep each adaptation run in DIR as it finishes and "
                        "reuse the ones there (an interrupted evaluation resumes)")
    p.add_argument("--paired", nargs=2, action="append", default=[], metavar=("A", "B"),
                   help="record in table.json the per-seed difference of the one-step shares "
                        "of meta-policies A and B (columns over the same adaptation seeds), "
                        "after --only-meta or alone (repeatable)")
    p.add_argument("--markdown", action="store_true",
                   help="only rewrite table.md from the existing table.json")
    args = p.parse_args(argv)
    if args.adapt_seeds < 1:
        p.error(f"--adapt-seeds must be >= 1, got {args.adapt_seeds}")
    if args.first_seed < 0:
        p.error(f"--first-seed must be >= 0, got {args.first_seed}")
    out = Path(args.out)
    if args.paired and not args.only_meta:
        if not (out / "table.json").is_file():
            p.error(f"--paired needs an existing {out / 'table.json'}")
        return record_pairs(out, args.paired)
    if args.markdown:
        if not (out / "table.json").is_file():
            p.error(f"--markdown needs an existing {out / 'table.json'}")
        write_markdown(out, json.loads((out / "table.json").read_text()))
        return 0
    if args.only_meta:
        metas = sorted((out / "meta").glob("*.safetensors")) if (out / "meta").is_dir() else []
        rc = only_meta(out, args, metas)
        return record_pairs(out, args.paired) if rc == 0 and args.paired else rc
    found = searched_gaits(out)
    ex = experts_by_incline(out, found)
    init = out / "checkpoints" / "init_gait_residual.safetensors"
    metas = sorted((out / "meta").glob("*.safetensors")) if (out / "meta").is_dir() else []
    job = (out, ex, found, init, metas, args.episodes)
    if args.jobs > 1:
        from multiprocessing import Pool
        with Pool(args.jobs) as pool:
            rows = pool.starmap(incline_row, [(inc,) + job for inc in args.inclines])
    else:
        rows = [incline_row(inc, *job) for inc in args.inclines]
    if args.merge and (out / "table.json").is_file():
        old = json.loads((out / "table.json").read_text())["rows"]
        rows += [r for r in old if r["incline_deg"] not in args.inclines]
        rows.sort(key=lambda r: r["incline_deg"])
    table = {"env": ENV, "env_kwargs": KWARGS, "episodes": args.episodes,
             "episode_seconds": 30.0, "bar_length_m": BAR, "rows": rows,
             "meta_summary": {m.stem: meta_summary(rows, m) for m in metas}}
    (out / "table.json").write_text(json.dumps(table, indent=2) + "\n")
    write_markdown(out, table)
    plot_curves(out, ex, found)
    return 0


def meta_summary(rows: list[dict], meta: Path) -> dict:
    """Issue 15's MAML figure for one meta-policy: over the table's inclines inside its
    meta-training range, the mean speeds after 0..3 steps, the experts' mean, and the share of
    the mean gap between meta-policy and experts that one adaptation step closes (>= 0.5)."""
    config = load_checkpoint(meta).config
    dist = config["env_kwargs"]["task_config"]["incline"]
    low, high = float(dist["low"]), float(dist["high"])
    key = f"meta:{meta.stem}"
    inside = [r for r in rows if low <= r["incline_deg"] <= high and key in r and "expert" in r]
    if not inside:
        return {}
    steps = [float(np.mean([r[key][str(k)]["speed_bar_lengths_s"] for r in inside]))
             for k in range(4)]
    expert = float(np.mean([r["expert"]["speed_bar_lengths_s"] for r in inside]))
    gap = expert - steps[0]
    share = (steps[1] - steps[0]) / gap if gap > 0 else None
    out = {"inner_step": inner_step_text(config),
           "training_range_deg": [low, high], "inclines": [r["incline_deg"] for r in inside],
           "mean_speed_by_steps": steps, "mean_expert_speed": expert,
           "share_of_gap_closed_by_one_step": share, "target_share": 0.5,
           "target_met": share is not None and share >= 0.5}
    seeds = {tuple(r[key].get("adapt_seeds", ())) for r in inside}
    if len(seeds) == 1 and len(next(iter(seeds))) > 1:
        out.update(seed_spread(inside, key, expert, list(next(iter(seeds)))))
    return out


def inner_step_text(config: dict) -> str:
    """What adapts the meta-policy in its columns (evaluate_policy's default for it)."""
    if config.get("algo") == "es_maml":
        step = es_step_of(config)
        return (f"ES (sigma {step.sigma:g}, step {step.step_size:g}, {step.episodes} "
                "mean-action episodes)")
    return "VPG on sampled episodes"


def paired_share(summary: dict, a: str, b: str) -> dict:
    """The one-step share of meta-policy ``a`` minus that of ``b``, per adaptation seed (the
    same seeds: the same reset seeds and, for the same kind of step, the same perturbations or
    sampler streams), its mean and 95 % t interval; ValueError when they were not adapted
    with the same seeds."""
    sa, sb = summary.get(a, {}), summary.get(b, {})
    if "share_by_seed" not in sa or "share_by_seed" not in sb:
        raise ValueError(f"--paired {a} {b}: both need a column over several adaptation seeds "
                         "in table.json (--only-meta ... --adapt-seeds N)")
    if sa["adapt_seeds"] != sb["adapt_seeds"]:
        raise ValueError(f"--paired {a} {b}: adapted with different seeds "
                         f"({sa['adapt_seeds']} and {sb['adapt_seeds']})")
    diff = [x - y for x, y in zip(sa["share_by_seed"], sb["share_by_seed"])]
    mean, se, ci = mean_t_interval(diff)
    return {"a": a, "b": b, "adapt_seeds": sa["adapt_seeds"], "difference_by_seed": diff,
            "mean": mean, "standard_error": se, "ci95": ci}


def mean_t_interval(values) -> tuple[float, float, list[float]]:
    """Mean, standard error and 95 % t interval of ``values`` (independent seeds; NaN for the
    error and interval of a single value)."""
    from scipy import stats
    a = np.asarray(values, dtype=float)
    if a.size < 2:
        return float(a.mean()), float("nan"), [float("nan"), float("nan")]
    se = float(a.std(ddof=1) / np.sqrt(a.size))
    half = float(stats.t.ppf(0.975, a.size - 1) * se)
    return float(a.mean()), se, [float(a.mean()) - half, float(a.mean()) + half]


def seed_spread(inside: list[dict], key: str, expert: float, seeds: list[int]) -> dict:
    """The one-step share per adaptation seed (each seed's mean over the inclines), its mean,
    standard error and a 95 % t interval over the seeds: how far the figure moves with the
    sampled episodes of the adaptation alone."""
    shares = []
    for j in range(len(seeds)):
        s0 = float(np.mean([r[key]["by_seed"][j]["0"]["speed_bar_lengths_s"] for r in inside]))
        s1 = float(np.mean([r[key]["by_seed"][j]["1"]["speed_bar_lengths_s"] for r in inside]))
        shares.append((s1 - s0) / (expert - s0) if expert > s0 else float("nan"))
    mean, se, ci = mean_t_interval(shares)
    return {"adapt_seeds": seeds, "share_by_seed": shares, "share_seed_mean": mean,
            "share_seed_standard_error": se, "share_seed_ci95": ci}


def write_markdown(out: Path, table: dict) -> None:
    lines = ["| incline (deg) | scripted gait | landing, zero residual | gait search (at) | "
             "expert (trained at) | expert sampled | target | met (search / expert) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in table["rows"]:
        lz = r.get("landing_zero", {}).get("speed_bar_lengths_s")
        e = r.get("expert", {})
        g = r.get("search", {})

        def f(v):
            return "-" if v is None else f"{v:.3f}"
        lines.append(f"| {r['incline_deg']:g} | {f(r['scripted_bar_lengths_s'])} | {f(lz)} | "
                     f"{f(g.get('speed_bar_lengths_s'))} ({g.get('trained_incline_deg', '-')}) | "
                     f"{f(e.get('speed_bar_lengths_s'))} ({e.get('trained_incline_deg', '-')}) "
                     f"| {f(e.get('sampled_speed_bar_lengths_s'))} | "
                     f"{f(r.get('target_bar_lengths_s'))} | "
                     f"{g.get('target_met', '-')} / {e.get('target_met', '-')} |")
    text = ("Uphill speed in bar lengths/s (1.5 m bars), mean over "
            f"{table['episodes']} episodes of 30 s, deterministic mean action unless marked "
            "sampled.\n\n" + "\n".join(lines) + "\n")
    metas = sorted({k for r in table["rows"] for k in r if k.startswith("meta:")})
    if metas:
        text += meta_markdown(table, metas)
    text += paired_markdown(table)
    (out / "table.md").write_text(text)


def meta_markdown(table: dict, metas: list[str]) -> str:
    """Meta-policies before and after 1-3 adaptation steps beside the expert, per incline,
    and the share of the meta-policy's gap to the expert that one step closes."""
    def f(v):
        return "-" if v is None else f"{v:.3f}"
    text = ""
    for meta in metas:
        step = table.get("meta_summary", {}).get(meta[5:], {}).get(
            "inner_step", "VPG on sampled episodes")
        lines = [f"\n## {meta[5:]}: 0-3 adaptation steps ({step} of the incline, then the "
                 "deterministic mean action)\n",
                 "| incline (deg) | 0 steps | 1 step | 2 steps | 3 steps | expert | "
                 "share of the gap closed by 1 step | adaptation seeds (mean of) |",
                 "|---|---|---|---|---|---|---|---|"]
        for r in table["rows"]:
            if meta not in r:
                continue
            v = [r[meta][str(k)]["speed_bar_lengths_s"] for k in range(4)]
            e = r.get("expert", {}).get("speed_bar_lengths_s")
            share = None if e is None or e <= v[0] else (v[1] - v[0]) / (e - v[0])
            seeds = r[meta].get("adapt_seeds", [0])
            lines.append(f"| {r['incline_deg']:g} | " + " | ".join(f(x) for x in v) +
                         f" | {f(e)} | {f(share)} | {', '.join(map(str, seeds))} |")
        m = table.get("meta_summary", {}).get(meta[5:])
        if m:
            lines.append(
                f"\nMean over the {len(m['inclines'])} inclines inside the meta-training range "
                f"{m['training_range_deg'][0]:g}-{m['training_range_deg'][1]:g} deg, after 0 / 1 "
                "/ 2 / 3 steps: " + " / ".join(f"{v:.3f}" for v in m["mean_speed_by_steps"])
                + f"; experts {m['mean_expert_speed']:.3f}; one step closes "
                f"{f(m['share_of_gap_closed_by_one_step'])} of the gap (target 0.5: "
                f"{'met' if m['target_met'] else 'not met'}).")
            if "share_by_seed" in m:
                lines.append(
                    f"Over {len(m['adapt_seeds'])} adaptation seeds (each seed's own mean): "
                    + ", ".join(f"{v:.3f}" for v in m["share_by_seed"])
                    + f"; mean {m['share_seed_mean']:.3f}, 95 % interval "
                    f"[{m['share_seed_ci95'][0]:.3f}, {m['share_seed_ci95'][1]:.3f}].")
        text += "\n".join(lines) + "\n"
    return text


def paired_markdown(table: dict) -> str:
    """The ``--paired`` comparisons of table.json as a Markdown section ('' when none)."""
    pairs = table.get("paired", {})
    if not pairs:
        return ""
    text = ("\n## Paired comparisons (one-step share of A minus B, per adaptation seed)\n\n"
            "| A | B | seeds | mean difference [95 % interval] |\n|---|---|---|---|\n")
    for c in pairs.values():
        text += (f"| {c['a']} | {c['b']} | {len(c['adapt_seeds'])} | {c['mean']:+.3f} "
                 f"[{c['ci95'][0]:+.3f}, {c['ci95'][1]:+.3f}] |\n")
    return text


def plot_curves(out: Path, ex: dict, found: dict) -> None:
    """learning_curves.png/json: gait-search objective and TRPO sampled return vs env steps."""
    if not ex and not found:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    curves: dict = {"search": {}, "expert": {}}
    for key, ax, group, ylabel in (
            ("search", axes[0], found, "objective of the mean (m: mean + 0.5 worst of 2 seeds)"),
            ("expert", axes[1], ex, "TRPO sampled return (m - 0.4 m/s x 30 s)")):
        for inc, path in sorted(group.items()):
            st = load_checkpoint(path).state
            curves[key][f"{inc:g}"] = {"env_steps": st["env_steps"], "value": st["curve"]}
            offset = 0
            if key == "expert" and f"{inc:g}" in curves["search"]:
                offset = curves["search"][f"{inc:g}"]["env_steps"][-1]
            ax.plot([x + offset for x in st["env_steps"]], st["curve"], label=f"{inc:g} deg")
        suffix = ", after the search" if key == "expert" else ""
        ax.set_xlabel("env steps (decisions = flips)" + suffix)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_title(f"{key}: landing control, gait residual", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=100)
    (out / "learning_curves.json").write_text(json.dumps(curves) + "\n")


if __name__ == "__main__":
    sys.exit(main())
