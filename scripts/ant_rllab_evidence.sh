#!/usr/bin/env bash
# Long runs on rllab's Ant (issue 14), started or resumed in the background, for one task
# family (FAMILY: direction, the default, or velocity):
#   oracle lanes: direction: single-task TRPO per direction, one process each (train_experts
#           --preset ant_direction_rllab; resumes from the experts' partial checkpoints,
#           written every 10 TRPO iterations); velocity: the reference's oracle, one TRPO
#           policy with v_goal in its observation (train_maml --preset
#           ant_velocity_rllab_oracle --out runs/ant_rllab/oracle_velocity; resumes from its
#           last checkpoint). ORACLES=0 leaves the oracle lanes alone;
#   MAML lane: one seed of ant_<FAMILY>_rllab meta-training (train_maml; resumes from
#           checkpoints/last.safetensors, written every iteration, with the run's saved
#           config: a run keeps the settings it started with when the preset changes);
#   pretrained lane: with PRETRAIN=1, or once its run directory exists, the 'pretrained'
#           baseline of the same seed and meta-batch (train_maml --algo pretrain: multi-task
#           TRPO on the same tasks, no inner step), at a lower priority than the MAML lane.
# Usage: scripts/ant_rllab_evidence.sh [META_BATCH] [SEED] [FAMILY]
#   META_BATCH: tasks per meta-iteration; default 20 for direction (a meta-batch-40 iteration
#   of 40 trajectories per task, 640 000 env steps, takes too long on a 2-core machine; 40 is
#   the reference's) and the reference's 40 for velocity (20 trajectories per task: the same
#   cost as direction at 20). SEED: default 0.
# Output (git-ignored): runs/ant_rllab/experts/ (expert cache), runs/ant_rllab/oracle_*.log,
# runs/ant_rllab/maml_<FAMILY>_mb<M>_s<SEED>/ and its .log (pretrained lane:
# runs/ant_rllab/pretrain_<FAMILY>_mb<M>_s<SEED>/). Rerunning the script resumes every lane;
# a lane whose process is still running is left alone.
# scripts/ant_rllab_collect.py [--family velocity] copies the small resumable state and curves
# into results/.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${AEDIST_VENV:-$root/.venv}
cd "$root"
family=${3:-direction}
case "$family" in
  direction) default_mb=20; oracle_tasks=("direction=1" "direction=-1") ;;
  velocity) default_mb=40; oracle_tasks=("context") ;;
  *) echo "ant_rllab_evidence.sh: unknown FAMILY '$family' (allowed: direction, velocity)" >&2
     exit 2 ;;
esac
mb=${1:-$default_mb}
seed=${2:-0}
if ! [[ "$mb" =~ ^[1-9][0-9]*$ && "$seed" =~ ^[0-9]+$ ]]; then
  echo "ant_rllab_evidence.sh: META_BATCH must be a positive integer and SEED a non-negative" \
       "integer (got '$mb', '$seed')" >&2
  exit 2
fi
fam=ant_${family}_rllab
export OMP_NUM_THREADS=1
out=runs/ant_rllab
mkdir -p "$out"
running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

if [ "${ORACLES:-1}" != 0 ]; then
  for t in "${oracle_tasks[@]}"; do   # direction: one process each, so both progress
    if [ "$t" = context ]; then lane=$out/oracle_$family; else
      lane=$out/oracle_dir${t#direction=}; fi
    if running "$lane.pid"; then
      echo "oracle $t: already running (pid $(cat "$lane.pid"))"
      continue
    fi
    if [ "$t" = context ]; then
      if [ -f "$lane/checkpoints/last.safetensors" ]; then resume=--resume; else resume=; fi
      bash scripts/background.sh 15 "$lane.log" "$venv/bin/train_maml" \
          --preset "${fam}_oracle" --out "$lane" --no-progress $resume > "$lane.pid"
    else
      bash scripts/background.sh 15 "$lane.log" "$venv/bin/train_experts" \
          --family "$fam" --preset "$fam" --cache "$out/experts" --tasks "$fam[$t]" \
          --no-progress > "$lane.pid"
    fi
    echo "oracle $t: started (pid $(cat "$lane.pid")), log $lane.log"
  done
fi

run=$out/maml_${family}_mb${mb}_s$seed
if running "$run.pid"; then
  echo "maml: already running (pid $(cat "$run.pid"))"
else
  if [ -f "$run/checkpoints/last.safetensors" ]; then   # resume as saved (not the preset now)
    bash scripts/background.sh 15 "$run.log" "$venv/bin/train_maml" --resume --out "$run" \
        --no-progress > "$run.pid"
  else
    bash scripts/background.sh 15 "$run.log" "$venv/bin/train_maml" --preset "$fam" \
        --out "$run" --seed "$seed" --set meta_batch_size="$mb" --no-progress > "$run.pid"
  fi
  echo "maml: started (pid $(cat "$run.pid")), log $run.log"
fi

pre=$out/pretrain_${family}_mb${mb}_s$seed
if [ "${PRETRAIN:-0}" = 1 ] || [ -d "$pre" ]; then
  if running "$pre.pid"; then
    echo "pretrained: already running (pid $(cat "$pre.pid"))"
  else
    if [ -f "$pre/checkpoints/last.safetensors" ]; then
      bash scripts/background.sh 17 "$pre.log" "$venv/bin/train_maml" --resume --out "$pre" \
          --no-progress > "$pre.pid"
    else
      bash scripts/background.sh 17 "$pre.log" "$venv/bin/train_maml" --preset "$fam" \
          --algo pretrain --out "$pre" --seed "$seed" --set meta_batch_size="$mb" \
          --no-progress > "$pre.pid"
    fi
    echo "pretrained: started (pid $(cat "$pre.pid")), log $pre.log"
  fi
fi
