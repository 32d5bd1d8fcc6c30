"""One adaptation step on inclines nothing was chosen on: the held-out check of issue 15's figure.

The table's inclines (0, 5, ..., 25) are where the inner steps' settings were compared (the ES
step's sigma and step size included, on other seeds). This evaluates meta-policies on other
inclines of the meta-training range exactly as the table does -- per incline the expert row (the
nearest trained incline's expert, run at this incline, reset seeds 0-2) and per meta-policy and
adaptation seed the table's own adaptation run (:func:`tensegrity_locomotion_table.adapt_run`:
``evaluate_policy --adapt-steps 0..3``, each checkpoint with its own inner step) -- and writes the
same summaries: the one-step share of the gap to the experts per seed with its 95 % interval,
and paired differences between meta-policies. Usage (repository root)::

    python scripts/tensegrity_heldout.py --metas maml_es_s0 warmstart_es --adapt-seeds 10 \\
        --first-seed 10000 --paired maml_es_s0 warmstart_es --jobs 2 \\
        --cache runs/tables/cache --out results/tensegrity_locomotion/heldout.json

writes ``heldout.json`` and ``heldout.md`` (generated from it). ``--cache`` keeps each
adaptation run as it finishes (shared with the table's cache: same keys), so an interrupted run
resumes.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tensegrity_locomotion_table as tab  # noqa: E402

#: Inclines inside the meta-training range U(0, 25) that the table does not hold.
HELDOUT = (2.5, 7.5, 12.5, 16.0, 19.0, 21.0, 23.0)


def expert_row(inc: float, out: Path, ex: dict, episodes: int) -> dict:
    """The table's expert entry for incline ``inc``: of ``ex``
    (:func:`tensegrity_locomotion_table.experts_by_incline`), the nearest trained incline's."""
    src = min(ex, key=lambda k: (abs(k - inc), -k))
    res = tab.evaluate(str(ex[src]), tab.ENV, f"tensegrity_incline:incline={inc:g}",
                       tab.KWARGS, 0, episodes)
    return {"trained_incline_deg": src, **tab.speed_row(res),
            "checkpoint": str(ex[src].relative_to(out))}


FORMAT = "aedist_ros.tensegrity_heldout/1"


def written_here(path: Path) -> bool:
    """Whether ``path`` is a file this script wrote (it may replace only those)."""
    try:
        return json.loads(path.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="JSON to write (the .md beside it)")
    p.add_argument("--results", default="results/tensegrity_locomotion",
                   help="folder with meta/, experts/, search/ (default %(default)s)")
    p.add_argument("--metas", nargs="+", required=True, metavar="STEM",
                   help="meta-policies of <results>/meta/ to adapt")
    p.add_argument("--inclines", type=float, nargs="+", default=list(HELDOUT))
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--adapt-seeds", type=int, default=10, metavar="N")
    p.add_argument("--first-seed", type=int, default=10000, metavar="S")
    p.add_argument("--paired", nargs=2, action="append", default=[], metavar=("A", "B"))
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--cache", metavar="DIR")
    p.add_argument("--expert-inclines", type=float, nargs="+", metavar="DEG",
                   help="use only the experts trained at these inclines (default: every one "
                        "in <results>/experts), e.g. to compare with an earlier run's rows")
    a = p.parse_args(argv)
    res = Path(a.results)
    metas = {m: res / "meta" / f"{m}.safetensors" for m in a.metas}
    missing = [m for m, path in metas.items() if not path.is_file()]
    if missing:
        p.error(f"--metas {', '.join(missing)}: not in {res / 'meta'}")
    if a.adapt_seeds < 2 or a.first_seed < 0:
        p.error("--adapt-seeds must be >= 2 (a per-seed interval) and --first-seed >= 0")
    if Path(a.out).exists() and not written_here(Path(a.out)):
        p.error(f"--out {a.out} exists and was not written by this script; choose another")
    seeds = [a.first_seed + tab.ADAPT_SEED_STRIDE * j for j in range(a.adapt_seeds)]
    if a.cache:
        Path(a.cache).mkdir(parents=True, exist_ok=True)
    jobs = [(inc, metas[m], a.episodes, s, a.cache) for inc in a.inclines for m in metas
            for s in seeds]
    ex = tab.experts_by_incline(res, tab.searched_gaits(res))
    if a.expert_inclines:
        absent = [f"{x:g}" for x in a.expert_inclines if x not in ex]
        if absent:
            p.error(f"--expert-inclines {', '.join(absent)}: no expert trained there; trained: "
                    f"{', '.join(f'{x:g}' for x in sorted(ex))}")
        ex = {x: ex[x] for x in a.expert_inclines}
    experts = [(inc, res, ex, a.episodes) for inc in a.inclines]
    if a.jobs > 1:
        from multiprocessing import Pool
        with Pool(a.jobs) as pool:
            runs = pool.starmap(tab.adapt_run, jobs, chunksize=1)
            ex_rows = pool.starmap(expert_row, experts)
    else:
        runs = [tab.adapt_run(*j) for j in jobs]
        ex_rows = [expert_row(*e) for e in experts]
    got = dict(zip([(j[0], j[1].stem, j[3]) for j in jobs], runs))
    rows = []
    for inc, ex in zip(a.inclines, ex_rows):
        row = {"incline_deg": inc, "expert": ex}
        for m, path in metas.items():
            row[f"meta:{m}"] = tab.meta_column([got[(inc, m, s)] for s in seeds], seeds,
                                               tab.checkpoint_digest(path))
        rows.append(row)
    summary = {m: tab.meta_summary(rows, path) for m, path in metas.items()}
    try:
        paired = {f"{x} - {y}": tab.paired_share(summary, x, y) for x, y in a.paired}
    except ValueError as exc:
        p.error(str(exc))
    table = {"format": FORMAT, "command": " ".join(sys.argv), "env": tab.ENV,
             "env_kwargs": tab.KWARGS, "episodes": a.episodes, "rows": rows,
             "meta_summary": summary, "paired": paired}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tab.write_json_atomic(out, table)
    out.with_suffix(".md").write_text(
        "Held-out inclines (not the table's): one adaptation run per meta-policy, incline and "
        f"seed, as the table's.\n{tab.meta_markdown(table, [f'meta:{m}' for m in metas])}"
        + tab.paired_markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
