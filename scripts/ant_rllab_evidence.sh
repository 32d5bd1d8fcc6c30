#!/usr/bin/env bash
# Long runs on rllab's Ant (issue 14), started or resumed in the background:
#   lanes A+, A-: the two ant_direction_rllab oracles, single-task TRPO per direction, one
#           process each (train_experts --preset ant_direction_rllab; resumes from the
#           experts' partial checkpoints, written every 10 TRPO iterations);
#   lane B: one seed of ant_direction_rllab meta-training (train_maml; resumes from
#           checkpoints/last.safetensors, written every iteration);
#   lane C: with PRETRAIN=1, or once its run directory exists, the 'pretrained' baseline of
#           the same seed and meta-batch (train_maml --algo pretrain: multi-task TRPO on the
#           same tasks, no inner step), at a lower priority than lane B.
# Usage: scripts/ant_rllab_evidence.sh [META_BATCH] [SEED]
#   META_BATCH: tasks per meta-iteration (default 20: a meta-batch-40 iteration, 640 000 env
#   steps, takes far too long on a 2-core machine; 40 is the reference's). SEED: default 0.
# Output (git-ignored): runs/ant_rllab/experts/ (expert cache), runs/ant_rllab/oracle_dir<D>.log,
# runs/ant_rllab/maml_direction_mb<M>_s<SEED>/ and its .log (lane C:
# runs/ant_rllab/pretrain_direction_mb<M>_s<SEED>/). Rerunning the script resumes
# every lane; a lane whose process is still running is left alone.
# scripts/ant_rllab_collect.py copies the small resumable state and curves into results/.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${AEDIST_VENV:-$root/.venv}
cd "$root"
mb=${1:-20}
seed=${2:-0}
export OMP_NUM_THREADS=1
out=runs/ant_rllab
mkdir -p "$out"
running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

for d in 1 -1; do   # one process per direction, so that both oracles progress
  lane=$out/oracle_dir$d
  if running "$lane.pid"; then
    echo "oracle direction $d: already running (pid $(cat "$lane.pid"))"
    continue
  fi
  bash scripts/background.sh 15 "$lane.log" "$venv/bin/train_experts" \
      --family ant_direction_rllab --preset ant_direction_rllab --cache "$out/experts" \
      --tasks "ant_direction_rllab[direction=$d]" --no-progress > "$lane.pid"
  echo "oracle direction $d: started (pid $(cat "$lane.pid")), log $lane.log"
done

run=$out/maml_direction_mb${mb}_s$seed
if running "$run.pid"; then
  echo "maml: already running (pid $(cat "$run.pid"))"
else
  if [ -f "$run/checkpoints/last.safetensors" ]; then resume=--resume; else resume=; fi
  bash scripts/background.sh 15 "$run.log" "$venv/bin/train_maml" --preset ant_direction_rllab \
      --out "$run" --seed "$seed" --set meta_batch_size="$mb" --no-progress $resume > "$run.pid"
  echo "maml: started (pid $(cat "$run.pid")), log $run.log"
fi

pre=$out/pretrain_direction_mb${mb}_s$seed
if [ "${PRETRAIN:-0}" = 1 ] || [ -d "$pre" ]; then
  if running "$pre.pid"; then
    echo "pretrained: already running (pid $(cat "$pre.pid"))"
  else
    if [ -f "$pre/checkpoints/last.safetensors" ]; then resume=--resume; else resume=; fi
    bash scripts/background.sh 17 "$pre.log" "$venv/bin/train_maml" --preset ant_direction_rllab \
        --algo pretrain --out "$pre" --seed "$seed" --set meta_batch_size="$mb" --no-progress \
        $resume > "$pre.pid"
    echo "pretrained: started (pid $(cat "$pre.pid")), log $pre.log"
  fi
fi
