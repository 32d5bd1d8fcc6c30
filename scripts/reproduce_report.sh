#!/usr/bin/env bash
# The session-sized report (`reproduce --preset report`, params/reproduce/report.yaml) on two
# cores: lane A runs the Ant parts that need only the seed-0 evidence checkpoint and the Ant
# direction experts (vanilla, guided_ae, guided_maml) while lane B trains, exactly as reproduce
# would, what the other parts need (seed 2's Ant meta-policy, the many-task experts, two
# tensegrity meta-policies; scripts/reproduce_pretrain.py); lane A then trains the third
# tensegrity meta-policy, waits for lane B and finishes with `reproduce --resume` (every part;
# the finished ones are kept, the pretrained runs and experts are loaded). Rerun to continue
# after an interruption: every step resumes or loads what is done.
#   setsid nohup bash scripts/reproduce_report.sh >> runs/reproduce_report.log 2>&1 < /dev/null &
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
export OMP_NUM_THREADS=1
out=results/reproduce_report
work=runs/reproduce_report
mkdir -p "$work"
args=(--preset report --out "$out" --work "$work" --experts runs/experts)
for s in 0 1; do
  args+=(--checkpoint "runs/ant_direction_mb10_s$s/checkpoints/best.safetensors")
done
pre=("$venv/bin/python" scripts/reproduce_pretrain.py --preset report --work "$work"
     --experts runs/experts --checkpoints 2)
resume=()
if [ -f "$out/report.json" ]; then resume=(--resume); fi
( "${pre[@]}" --meta ant:2 --experts-for many_tasks --meta tensegrity:1 --meta tensegrity:2 \
    > "$work/lane_b.log" 2>&1; echo $? > "$work/lane_b.rc" ) &
lane_b=$!
# a failed part (exit 1) is rerun by the final --resume; bad input (exit 2) stops here
rc=0
"$venv/bin/reproduce" "${args[@]}" "${resume[@]}" --parts vanilla guided_ae guided_maml || rc=$?
if [ "$rc" -ne 0 ] && [ "$rc" -ne 1 ]; then wait "$lane_b" || true; exit "$rc"; fi
"${pre[@]}" --meta tensegrity:0
wait "$lane_b"
echo "lane B exit status $(cat "$work/lane_b.rc")"
exec "$venv/bin/reproduce" "${args[@]}" --resume
