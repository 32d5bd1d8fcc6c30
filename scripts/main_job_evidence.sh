#!/usr/bin/env bash
# Regenerate results/main_job.json, the figures the README's "The main job" section quotes:
# the main job from scratch (meta-policy retrained) with its timings, load and score tables.
# Usage: scripts/main_job_evidence.sh     (AEDIST_VENV selects the virtualenv)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$root/results"
exec nice -n 10 bash "$root/scripts/main_job.sh" --out runs/main_job --retrain \
    --summary results/main_job.json
