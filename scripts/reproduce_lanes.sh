#!/usr/bin/env bash
# A reproduce preset (default `report`) on two cores, started or continued:
#   setsid nohup bash scripts/reproduce_lanes.sh [PRESET] >> runs/reproduce_PRESET.log 2>&1 \
#     < /dev/null &
# Output results/reproduce_PRESET, work runs/reproduce_PRESET, experts runs/experts, the Ant
# meta-policies of seeds 0 and 1 from the issue-evidence runs (runs/ant_direction_mb10_s{0,1}).
# Lane A runs the Ant parts that need only the seed-0 checkpoint and the Ant direction experts
# (vanilla, guided_ae, guided_maml) while lane B trains, exactly as reproduce would, what the
# other parts need (seed 2's Ant meta-policy, the many-task and incline experts, two tensegrity
# meta-policies; scripts/reproduce_pretrain.py); lane A then trains the third tensegrity
# meta-policy, waits for lane B and finishes with `reproduce --resume` (every part; the
# finished ones are kept, the pretrained runs and experts are loaded). Rerun to continue after
# an interruption: every step resumes or loads what is done (an expert cut off mid-training
# starts again). Finish (or stop) the evidence trainings first: --resume refuses checkpoints
# whose files changed since the run began.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
export OMP_NUM_THREADS=1
preset=${1:-report}
out=results/reproduce_$preset
work=runs/reproduce_$preset
mkdir -p "$work"
args=(--preset "$preset" --out "$out" --work "$work" --experts runs/experts)
for s in 0 1; do
  args+=(--checkpoint "runs/ant_direction_mb10_s$s/checkpoints/best.safetensors")
done
pre=("$venv/bin/python" scripts/reproduce_pretrain.py --preset "$preset" --work "$work"
     --experts runs/experts --checkpoints 2)
resume=()
if [ -f "$out/report.json" ]; then resume=(--resume); fi
( "${pre[@]}" --meta ant:2 --experts-for many_tasks --experts-for incline_study \
    --meta tensegrity:1 --meta tensegrity:2 \
    >> "$work/lane_b.log" 2>&1; echo $? > "$work/lane_b.rc" ) &
lane_b=$!
# a failed part (exit 1) is rerun by the final --resume; bad input (exit 2) stops here
rc=0
"$venv/bin/reproduce" "${args[@]}" "${resume[@]}" --parts vanilla guided_ae guided_maml || rc=$?
if [ "$rc" -ne 0 ] && [ "$rc" -ne 1 ]; then wait "$lane_b" || true; exit "$rc"; fi
"${pre[@]}" --meta tensegrity:0
wait "$lane_b"
echo "lane B exit status $(cat "$work/lane_b.rc")"
exec "$venv/bin/reproduce" "${args[@]}" --resume
