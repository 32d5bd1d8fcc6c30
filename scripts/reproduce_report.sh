#!/usr/bin/env bash
# The session-sized report (`reproduce --preset report`, params/reproduce/report.yaml), or
# another preset given as the argument, started or continued. reproduce runs its job graph
# (meta-policies, experts, parts) on a local Ray over every core; RAY_ADDRESS=host:port runs it
# on a cluster instead. It wrote results/reproduce_report (~92 min on 2 cores):
#   bash scripts/background.sh 10 runs/reproduce_report.log bash scripts/reproduce_report.sh
# Output results/reproduce_PRESET, work runs/reproduce_PRESET (job cache in its jobs/), experts
# runs/experts, the Ant meta-policies of seeds 0 and 1 from the issue-evidence runs
# (runs/ant_direction_mb10_s{0,1}). Rerun to continue after an interruption: finished parts
# are kept (--resume) and finished trainings are loaded. Finish (or stop) the evidence
# trainings first: --resume refuses checkpoints whose files changed since the run began.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
export OMP_NUM_THREADS=1
preset=${1:-report}
out=results/reproduce_$preset
args=(--preset "$preset" --out "$out" --work "runs/reproduce_$preset" --experts runs/experts)
for s in 0 1; do
  args+=(--checkpoint "runs/ant_direction_mb10_s$s/checkpoints/best.safetensors")
done
if [ -f "$out/report.json" ]; then args+=(--resume); fi
exec "$venv/bin/reproduce" "${args[@]}"
