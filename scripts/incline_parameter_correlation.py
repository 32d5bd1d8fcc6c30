#!/usr/bin/env python3
"""How far the incline study's matrices follow the incline difference itself: Spearman rho
(bootstrap 95 % interval over the off-diagonal pairs, as in the report) of the seed-mean AEDist
matrix and of the seed-mean transfer matrix against |incline_a - incline_b|, read from a
reproduce report.json (default results/reproduce_report/report.json). Prints one JSON object.
"""
import json
import sys

from aedist_ros.experiments.reproduce import spearman_bootstrap


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = argv[0] if argv else "results/reproduce_report/report.json"
    ic = json.load(open(path))["incline_study"]
    inc = ic["inclines"]
    pairs = [(a, b) for a in range(len(inc)) for b in range(len(inc)) if a != b]
    gap = [abs(inc[a] - inc[b]) for a, b in pairs]
    out = {"report": path, "n_pairs": len(pairs)}
    for key in ("mean_aedist", "mean_relative_k"):
        vals = [ic[key][a][b] for a, b in pairs]
        out[f"{key}_vs_incline_gap"] = spearman_bootstrap(gap, vals, 2000, 0)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
