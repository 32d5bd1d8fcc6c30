#!/usr/bin/env bash
# The smoke reproduction's report.json of a git revision against the working tree's:
#   bash scripts/compare_smoke.sh [REV]        (default REV: HEAD)
# Exports REV into a temporary folder, runs `reproduce --preset smoke` there and here (the
# same venv), and compares the two reports with scripts/compare_reports.py (which ignores only
# the timing fields it names). Exit 0: identical.
set -euo pipefail
cd "$(dirname "$0")/.."
REV="${1:-HEAD}"
PY="${AEDIST_VENV:-$PWD/.venv}/bin/python"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
mkdir -p "$TMP/src"
git archive "$REV" | tar -x -C "$TMP/src"
export OMP_NUM_THREADS=1
(cd "$TMP/src" && PYTHONPATH="$TMP/src" nice -n 10 "$PY" -m aedist_ros.experiments.reproduce \
    --preset smoke --out "$TMP/before" --quiet > "$TMP/before.log" 2>&1) \
    || { tail -20 "$TMP/before.log"; exit 2; }
nice -n 10 "$PY" -m aedist_ros.experiments.reproduce --preset smoke --out "$TMP/after" \
    --quiet > "$TMP/after.log" 2>&1 || { tail -20 "$TMP/after.log"; exit 2; }
"$PY" scripts/compare_reports.py "$TMP/before/report.json" "$TMP/after/report.json"
