#!/usr/bin/env python3
"""Every number results/REPORT.md quotes that is not printed verbatim in the generated report,
computed from ``report.json``, and the seed comparison under both readings of its tables.

Usage: python scripts/report_checks.py [--report results/reproduce_report/report.json]
                                       [--out results/reproduce_report/report_checks.json]

The seed paper's Tables 1 and 3 print the same AEDist values (1.135 over 1.442), and the
differences of Table 1's rows are Table 4's deltas while those of Table 3's rows are Table 2's
(asymptotic and total reward exactly; the jumpstarts match neither). So either the row tables
or the delta tables carry swapped captions. Two readings are checked:

* ``as_printed``: vanilla = Tables 1-2, guided = Tables 3-4, as captioned;
* ``rows_swapped``: the row tables follow the deltas they produce, so vanilla rows = Table 3
  and guided rows = Table 1 (the text of sections 3.2 and 3.3 -- a large vanilla difference,
  no significant guided difference -- matches the delta tables as printed).

For each reading and each metric the check is the seed's direction (does the lower-AEDist task
have the higher value?) against ours.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from aedist_ros.experiments.reproduce import SEED_TABLES

#: (seed row key, our row key) of the metrics Tables 1 and 3 list
ROW_METRICS = (("jumpstart", "jumpstart"), ("asymptotic", "asymptotic"),
               ("total_reward", "total_reward"))
READINGS = {"as_printed": {"vanilla": "table1", "guided_ae": "table3"},
            "rows_swapped": {"vanilla": "table3", "guided_ae": "table1"}}


def lower_has_higher(rows, key, aedist_key="aedist"):
    """Does the row with the lower AEDist have the higher ``key``?"""
    lo, hi = sorted(rows, key=lambda r: r[aedist_key])
    return bool(lo[key] > hi[key])


def seed_readings(rep: dict) -> dict:
    """Agree/disagree of our vanilla and guided rows with the seed's, per reading."""
    out = {}
    for reading, tables in READINGS.items():
        out[reading] = {}
        for part, table in tables.items():
            ours = rep[part]["seed_comparison"]["our_rows"]
            seed = SEED_TABLES[table]["rows"]
            checks = {}
            for seed_key, our_key in ROW_METRICS:
                s = lower_has_higher(seed, seed_key)
                o = lower_has_higher(ours, our_key)
                checks[f"lower_aedist_task_has_higher_{seed_key}"] = {
                    "seed": s, "ours": o, "agree": s == o}
            out[reading][part] = {"seed_rows_table": table, "checks": checks,
                                  "n_agree": sum(c["agree"] for c in checks.values()),
                                  "n_checks": len(checks)}
    return out


def table_consistency() -> dict:
    """Which delta table the differences of each row table reproduce."""
    out = {}
    for rows_t in ("table1", "table3"):
        lo, hi = SEED_TABLES[rows_t]["rows"]
        diffs = {k: lo[k] - hi[k] for k in ("jumpstart", "asymptotic", "total_reward")}
        out[rows_t] = {"row_differences": diffs}
        for delta_t in ("table2", "table4"):
            d = SEED_TABLES[delta_t]
            out[rows_t][f"matches_{delta_t}"] = {
                k: bool(abs(diffs[k] - d[f"{k}_delta"]) <= 0.05 * max(1.0, abs(d[f"{k}_delta"])))
                for k in diffs}
    return out


def cited_numbers(rep: dict) -> dict:
    """Numbers REPORT.md quotes that the generated report does not print as such."""
    step0 = {row["label"]: row["metrics"]["initial_with"] for row in rep["vanilla"]["rows"]}
    tens = rep["many_tasks"]["groups"]["tensegrity"]
    expert = {}
    for i, task in enumerate(tens["tasks"]):
        vals = [s["rows"][i]["expert_return"] for s in tens["per_seed"]]
        expert[task] = {"mean": float(np.mean(vals)), "per_seed": vals}
    ckpt = {k: v["checkpoint_training"] for k, v in rep["budget"]["meta_policies"].items()
            if v.get("checkpoint_training")}
    return {"vanilla_step0_return_of_meta_policy": step0,
            "tensegrity_expert_return_seed_mean": expert,
            "ant_checkpoint_training": ckpt,
            "guided_vs_vanilla_iterations": {
                "tables_1_2_vanilla_meta_policy": ckpt.get("ant_seed0", {}).get("iterations"),
                "tables_3_4_guided_meta_policy": rep["guided_ae"]["meta_policy"]["iterations"]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", default="results/reproduce_report/report.json")
    ap.add_argument("--out", default="results/reproduce_report/report_checks.json")
    a = ap.parse_args(argv)
    try:
        with open(a.report, encoding="utf-8") as f:
            rep = json.load(f)
    except (OSError, ValueError) as exc:
        print(f"report_checks: cannot read --report {a.report!r}: {exc}", file=sys.stderr)
        return 2
    doc = {"source": os.path.basename(a.report), "seed_tables": table_consistency(),
           "seed_readings": seed_readings(rep), "cited": cited_numbers(rep)}
    tmp = a.out + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")
    os.replace(tmp, a.out)
    print(json.dumps(doc["seed_readings"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
