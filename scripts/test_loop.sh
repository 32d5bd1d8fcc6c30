#!/usr/bin/env bash
# Repeat the test suite (or the DDS test files) N times in this checkout and tally the runs:
#   bash scripts/test_loop.sh [N] [all|dds] [OUT.tsv]       (default: 10 dds loop.tsv)
# One line per run in OUT.tsv: run, exit status, seconds, pytest's summary line, load average
# at the start. The virtualenv is scripts/setup_env.sh's (AEDIST_VENV selects it), set up once.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
n=${1:-10}
which=${2:-dds}
out=${3:-loop.tsv}
#: the files that start nodes over DDS (rclpy in process or node executables)
DDS=(test/test_graph_e2e.py test/test_graph_namespaces.py test/test_graph_nodes.py
     test/test_graph_recorder.py test/test_graph_replay.py test/test_bad_input.py
     test/test_ant_rllab_serving.py test/test_params_rcl.py test/test_bag_qos.py
     test/test_graph_locomotion.py)
case "$which" in
  all) files=() ;;
  dds) files=("${DDS[@]}") ;;
  *) echo "test_loop.sh: second argument must be 'all' or 'dds', got '$which'" >&2; exit 2 ;;
esac
if ! [[ "$n" =~ ^[1-9][0-9]*$ ]]; then
  echo "test_loop.sh: N must be a positive integer, got '$n'" >&2; exit 2
fi
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
printf 'run\trc\tseconds\tsummary\tload_start\n' > "$out"
fails=0
for i in $(seq 1 "$n"); do
  load=$(cut -d' ' -f1 /proc/loadavg)
  t0=$(date +%s)
  log=$(mktemp)
  if [ "$which" = all ]; then
    bash scripts/test.sh > "$log" 2>&1; rc=$?
  else
    "$venv/bin/python" -m pytest -q -p no:cacheprovider "${files[@]}" > "$log" 2>&1; rc=$?
  fi
  summary=$(grep -E "passed|failed|error" "$log" | tail -n 1)
  printf '%s\t%s\t%s\t%s\t%s\n' "$i" "$rc" "$(( $(date +%s) - t0 ))" "$summary" "$load" >> "$out"
  [ "$rc" -eq 0 ] || { fails=$((fails + 1)); cp "$log" "$out.run$i.log"; }
  rm -f "$log"
done
echo "$n runs of '$which': $((n - fails)) passed, $fails failed (tally in $out)"
[ "$fails" -eq 0 ]
