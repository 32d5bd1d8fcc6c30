#!/usr/bin/env bash
# MAML-TRPO across uphill inclines for the rolling tensegrity (issue 15), started or resumed:
#   train_maml --preset tensegrity_locomotion (landing control, gait-residual policy, inclines
#   U(0, 25)), warm-started from the searched flat-to-10-degree gait
#   (results/tensegrity_locomotion/search/gait_10.safetensors: the meta-policy starts as a
#   competent roller on gentle inclines and has to adapt to the steep ones); resumes from
#   <run>/checkpoints/last.safetensors, written every iteration.
# Usage: bash scripts/tensegrity_maml.sh [SEED] [ITERATIONS]   (defaults 0, the preset's 40);
# ALGO=pretrain trains the 'pretrained' baseline instead (multi-task TRPO on the same tasks and
# warm start, no inner step) into runs/tensegrity_maml/pretrain_s<SEED>/.
# PRESET=tensegrity_locomotion_bias NAME=bias: another preset (params/maml/<PRESET>.yaml; here
# the inner step on the gait only), run under runs/tensegrity_maml/<NAME>_s<SEED>/ (pretrain:
# pretrain_<NAME>_s<SEED>/); defaults tensegrity_locomotion and no name (s<SEED>/).
# SET="k=v k=v": further config overrides (train_maml --set), e.g. SET="max_kl=0.2".
# INIT=CKPT: the warm start (default the searched 10-degree gait; a Meta-SGD preset warm-started
# from a train_maml checkpoint also takes its learned step size when it has one).
# Output (git-ignored): runs/tensegrity_maml/s<SEED>/ and s<SEED>.log; long: it starts itself in
# the background (scripts/background.sh, nice 10, NICE=N to change; 15 for pretrain) and prints
# the PID.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${AEDIST_VENV:-.venv}
seed=${1:-0}
iters=${2:-}
init=${INIT:-results/tensegrity_locomotion/search/gait_10.safetensors}
export OMP_NUM_THREADS=1
out=runs/tensegrity_maml
mkdir -p "$out"
algo=${ALGO:-}   # empty: the preset's own algo
preset=${PRESET:-tensegrity_locomotion}
name=${NAME:+${NAME}_}s$seed
run=$out/$name
nice_value=${NICE:-10}
if [ "$algo" = pretrain ]; then run=$out/pretrain_$name; nice_value=${NICE:-15}; fi
if [ -f "$run.pid" ] && kill -0 "$(cat "$run.pid")" 2>/dev/null; then
  echo "tensegrity ${algo:-$preset} seed $seed: already running (pid $(cat "$run.pid"))"
  exit 0
fi
sets=()
for kv in ${SET:-}; do sets+=(--set "$kv"); done
resume=
[ -f "$run/checkpoints/last.safetensors" ] && resume=--resume
bash scripts/background.sh $nice_value "$run.log" "$venv/bin/train_maml" \
  --preset "$preset" ${algo:+--algo "$algo"} --out "$run" --seed "$seed" \
  --set "init_checkpoint=$init" ${iters:+--set num_iterations=$iters} "${sets[@]}" --no-progress $resume > "$run.pid"
echo "tensegrity ${algo:-$preset} seed $seed: started (pid $(cat "$run.pid")), log $run.log"
