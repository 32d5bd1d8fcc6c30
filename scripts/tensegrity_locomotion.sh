#!/usr/bin/env bash
# The tensegrity rolling experts of results/tensegrity_locomotion (issue 15), end to end:
#   1. gait search per incline (aedist_ros.learn.gait_search: cross-entropy search over the
#      gait-residual policy's mean, 12 generations x 16 candidates x 2 seeds of 30 s);
#      from the scripted gait (--start zero) below 20 deg, from a holding pattern (--start hold)
#      from 20 deg on (START_<deg>=zero|hold|quick and SD_<deg>=0.4 override; <deg> with
#      '-' as 'm' and '.' as '_': START_m10, SD_17_5);
#      INIT_<deg>=CKPT warm-starts an incline from another's result instead;
#   2. TRPO experts warm-started from it (train_experts, params/experts/tensegrity_locomotion.yaml,
#      --set init_checkpoint=..., 15 iterations of 12 episodes, std 0.1), cached like every
#      expert (ExpertLibrary layout: <cache>/tensegrity_incline/<config hash>/<task>.safetensors);
#   3. the table and curves (scripts/tensegrity_locomotion_table.py, evaluate_policy's code).
# Usage: bash scripts/tensegrity_locomotion.sh [INCLINE ...]   (default: 0 10 20 24;
# TABLE=0 skips step 3)
# Long: run it in the background (bash scripts/background.sh 15 LOG bash ...). Each step skips
# what exists.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
RUNS=${RUNS:-runs/tensegrity_locomotion}
OUT=${OUT:-results/tensegrity_locomotion}
PRESET_FILE=params/experts/tensegrity_locomotion.yaml
INCLINES=("$@")
[ ${#INCLINES[@]} -eq 0 ] && INCLINES=(0 10 20 24)
mkdir -p "$RUNS/search" "$RUNS/logs" "$OUT/search"
for inc in "${INCLINES[@]}"; do
  ck="$RUNS/search/gait_$inc.safetensors"
  key=${inc//-/m}; key=${key//./_}   # a variable-name form of the incline: -7.5 -> m7_5
  init_var="INIT_$key"
  init=${!init_var:-}
  start=zero
  if [ "${inc%.*}" -ge 20 ]; then start=hold; fi
  start_var="START_$key"
  start=${!start_var:-$start}
  sd_var="SD_$key"
  if [ ! -f "$ck" ]; then
    $PY -m aedist_ros.learn.gait_search --incline "$inc" --out "$ck" --start "$start" \
      --init-sd "${!sd_var:-0.4}" ${init:+--init "$init"}
  fi
  cp "$ck" "$OUT/search/"
  # an incline off the preset's grid is trained as itself (lookup exact), not as the
  # nearest grid incline (the preset's lookup: nearest, which serves tasks, would otherwise
  # train that grid incline from this incline's gait)
  lookup=()
  $PY -c "import sys, yaml; g = yaml.safe_load(open('$PRESET_FILE'))['grid']['incline']; \
sys.exit(0 if float('$inc') in [float(x) for x in g] else 1)" || lookup=(--set lookup=exact)
  $PY -m aedist_ros.learn.experts --family tensegrity_incline --cache "$OUT/experts" \
    --preset "$PRESET_FILE" --no-progress "${lookup[@]}" \
    --tasks "tensegrity_incline[incline=$inc,heading=0.0]" \
    --set iterations=15 --set init_std=0.1 --set "init_checkpoint=$OUT/search/gait_$inc.safetensors"
done
if [ "${TABLE:-1}" = 1 ]; then
  $PY scripts/tensegrity_locomotion_table.py --out "$OUT"
fi
