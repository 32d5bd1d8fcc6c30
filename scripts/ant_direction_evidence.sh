#!/usr/bin/env bash
# Issue evidence for MAML on Ant forward/backward: train (or resume) a MAML preset for two
# seeds, then run the adaptation protocol (0 and 1 VPG steps, 20 held-out test tasks,
# random-init row) on each seed's best checkpoint and write results/maml_ant_direction/.
# Usage: scripts/ant_direction_evidence.sh [ITERATIONS] [PRESET]
#   ITERATIONS: meta-iterations per seed (default 500); PRESET: params/maml preset
#   (default ant_direction_mb10). Resumable: rerun it and both seeds continue from
#   runs/<PRESET>_s<seed>/checkpoints/last.safetensors (saved every 5 iterations).
# Each seed runs in the background as its own process (one torch thread each).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
iters=${1:-500}
preset=${2:-ant_direction_mb10}
export OMP_NUM_THREADS=1
mkdir -p runs
for s in 0 1; do
  run=runs/${preset}_s$s
  if [ -f "$run/checkpoints/last.safetensors" ]; then resume=--resume; else resume=; fi
  "$venv/bin/train_maml" --preset "$preset" --out "$run" --seed "$s" $resume \
      --iterations "$iters" --set checkpoint_interval=5 --no-progress >> "$run.log" 2>&1 &
done
wait
"$venv/bin/python" scripts/ant_direction_report.py --preset "$preset"
