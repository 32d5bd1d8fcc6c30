#!/usr/bin/env bash
# The incline curriculum of the gait search (issue 15): each incline's search starts from the
# previous incline's result (aedist_ros.learn.gait_search --init), steeper in small steps, with
# more generations than scripts/tensegrity_locomotion.sh's 12. The chain as it was run:
#   15 (from results/tensegrity_locomotion/search/gait_10, sd 0.2, 12 generations)
#   17.5 (from 15, sd 0.2, 30) -> 20c (from 17.5, sd 0.2, 30) -> 20d (from 20c, sd 0.15, 25)
#   -> 22 (from 20d, sd 0.2, 25) -> 24c (from 22, sd 0.2, 25); and 20e (from 20d, sd 0.1,
#   30 generations of 24 candidates)
# then evaluates every result on its own incline and the next steeper ones
# (scripts/tensegrity_curriculum_eval.py: evaluate_policy's code, deterministic mean action,
# 30 s episodes, reset seeds 0-4) into results/tensegrity_locomotion/curriculum/, and
# fine-tunes the best gait of each incline of the expert grid (gait_15, gait_20e, gait_24c; the
# expert preset's grid has no 17.5 or 22, and an expert task snaps to its nearest grid incline)
# into a TRPO expert exactly as scripts/tensegrity_locomotion.sh does for 0 and 10 degrees
# (train_experts, params/experts/tensegrity_locomotion.yaml, 15 iterations of 12 episodes,
# std 0.1, init_checkpoint = the gait), cached in results/tensegrity_locomotion/experts/.
# Usage: bash scripts/tensegrity_curriculum.sh   (long: scripts/background.sh; each step
# skips a checkpoint or expert that exists; RUNS=... puts the checkpoints elsewhere;
# EXPERTS=0 skips the TRPO step, EVAL=0 the evaluation)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
S=${RUNS:-results/tensegrity_locomotion/curriculum}
mkdir -p "$S"
search() {   # search <incline> <out name> <init checkpoint> <init sd> <generations> [popsize]
  [ -f "$S/$2.safetensors" ] || "$PY" -m aedist_ros.learn.gait_search --incline "$1" \
    --out "$S/$2.safetensors" --init "$3" --init-sd "$4" --generations "$5" \
    --popsize "${6:-16}"
}
search 15 gait_15 results/tensegrity_locomotion/search/gait_10.safetensors 0.2 12
search 17.5 gait_17.5 "$S/gait_15.safetensors" 0.2 30
search 20 gait_20c "$S/gait_17.5.safetensors" 0.2 30
search 20 gait_20d "$S/gait_20c.safetensors" 0.15 25
search 22 gait_22 "$S/gait_20d.safetensors" 0.2 25
search 24 gait_24c "$S/gait_22.safetensors" 0.2 25
search 20 gait_20e "$S/gait_20d.safetensors" 0.1 30 24
if [ "${EXPERTS:-1}" = 1 ]; then
  for pair in 20:gait_20e 24:gait_24c 15:gait_15; do
    "$PY" -m aedist_ros.learn.experts --family tensegrity_incline \
      --cache results/tensegrity_locomotion/experts \
      --preset params/experts/tensegrity_locomotion.yaml --no-progress \
      --tasks "tensegrity_incline[incline=${pair%%:*},heading=0.0]" --set iterations=15 \
      --set init_std=0.1 --set "init_checkpoint=$S/${pair#*:}.safetensors"
  done
fi
if [ "${EVAL:-1}" = 1 ]; then
  "$PY" scripts/tensegrity_curriculum_eval.py --dir "$S"
fi
