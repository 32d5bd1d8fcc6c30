#!/usr/bin/env python3
"""Post-hoc descriptives of study arm C (not part of the pre-registered analysis).

Usage: python scripts/arm_c_reading.py [--arm-c results/study/arm_c/arm_c.json]
                                       [--jobs results/study/arm_c_cache/jobs]
                                       [--out results/study/arm_c/reading.json]

From the arm's JSON (the study's own output) and its job records:

* ``kind_agreement``: Spearman rho between the four metric kinds' pair matrices (off-diagonal
  cells), per variant: whether the kinds are four predictors or one;
* ``metric_vs_distance``: Spearman rho of each kind's matrix with ``|incline_a - incline_b|``
  (the design's amendment predicted the seed's definition to follow it closely);
* ``interval_vs_test``: the Mantel-type p beside the label-bootstrap interval of every kind
  (the decision rule reads the p; the interval is the between-incline uncertainty);
* ``budget``: the jobs' own seconds from their records (all sessions).

The results are read in results/study/arm_c/README.md, labelled post hoc.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from aedist_ros.experiments.study.stats import spearman

ROOT = Path(__file__).resolve().parents[1]


def reading(doc: dict, jobs_dir: Path) -> dict:
    s = doc["stats"]
    inc = np.asarray(s["inclines"], dtype=float)
    n = len(inc)
    off = ~np.eye(n, dtype=bool)
    dist = np.abs(np.subtract.outer(inc, inc))
    out = {"source": "results/study/arm_c/arm_c.json", "n_inclines": n,
           "n_cells": int(off.sum()), "kind_agreement": {}, "metric_vs_distance": {},
           "interval_vs_test": {}}
    for v, entry in s["variants"].items():
        mats = {k: np.asarray(r["matrix"], dtype=float) for k, r in entry["per_kind"].items()
                if r is not None}
        kinds = list(mats)
        pairs = {f"{a}~{b}": spearman(mats[a][off], mats[b][off])
                 for i, a in enumerate(kinds) for b in kinds[i + 1:]}
        out["kind_agreement"][v] = {"pairs": pairs, "min": min(pairs.values()),
                                    "max": max(pairs.values())}
        out["metric_vs_distance"][v] = {k: spearman(m[off], dist[off]) for k, m in mats.items()}
        out["interval_vs_test"][v] = {
            k: {"rho": r["rho"], "p_mantel": r["p"], "ci95_bootstrap": r["ci95"],
                "ci_spans_0": bool(r["ci95"][0] <= 0 <= r["ci95"][1])}
            for k, r in entry["per_kind"].items() if r is not None}
    secs, names = 0.0, []
    for f in sorted(jobs_dir.glob("*.json")):
        rec = json.loads(f.read_text())
        secs += float(rec.get("seconds") or 0.0)
        names.append(rec.get("name"))
    out["budget"] = {"job_records": len(names), "job_seconds": round(secs, 1),
                     "pairs_jobs": sum(1 for x in names if str(x).startswith("pairs/")),
                     "random_jobs": sum(1 for x in names if str(x).startswith("random/"))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm-c", default=str(ROOT / "results" / "study" / "arm_c" / "arm_c.json"))
    ap.add_argument("--jobs", default=str(ROOT / "results" / "study" / "arm_c_cache" / "jobs"))
    ap.add_argument("--out", default=str(ROOT / "results" / "study" / "arm_c" / "reading.json"))
    args = ap.parse_args()
    try:
        doc = json.loads(Path(args.arm_c).read_text())
        doc["stats"]["variants"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"arm_c_reading: {args.arm_c}: not an arm_c.json ({exc.__class__.__name__})",
              file=sys.stderr)
        return 2
    if not Path(args.jobs).is_dir():
        print(f"arm_c_reading: no job records folder {args.jobs}", file=sys.stderr)
        return 2
    out = reading(doc, Path(args.jobs))
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({v: [round(a["min"], 3), round(a["max"], 3)]
                      for v, a in out["kind_agreement"].items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
