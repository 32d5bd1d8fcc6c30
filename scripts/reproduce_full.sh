#!/usr/bin/env bash
# The report-scale reproduction (`reproduce --preset full`), started or continued: with the
# Ant meta-policies of the issue-evidence runs (runs/ant_direction_mb10_s{0,1}, when present)
# and the shared expert cache runs/experts. It takes longer than a session on 2 cores, so run
# it in the background and rerun this script to continue (it passes --resume once
# results/reproduce_full/report.json exists):
#   setsid nohup bash scripts/reproduce_full.sh >> runs/reproduce_full.log 2>&1 < /dev/null &
# Finish (or stop) the evidence trainings first: --resume refuses checkpoints whose files
# changed since the run began.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
export OMP_NUM_THREADS=1
args=(--preset full --out results/reproduce_full --work runs/reproduce_full
      --experts runs/experts)
for s in 0 1; do
  ck=runs/ant_direction_mb10_s$s/checkpoints/best.safetensors
  if [ -f "$ck" ]; then args+=(--checkpoint "$ck"); fi
done
if [ -f results/reproduce_full/report.json ]; then args+=(--resume); fi
mkdir -p runs
exec "$venv/bin/reproduce" "${args[@]}"
