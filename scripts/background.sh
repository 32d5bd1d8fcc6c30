#!/usr/bin/env bash
# Start a long run in the background at low priority, detached from this terminal, and print
# its PID:   bash scripts/background.sh NICE LOG CMD [ARG ...]
# With autogroup scheduling (kernel.sched_autogroup_enabled = 1, as on this project's machines)
# `nice` orders processes only inside one session, and setsid starts a session of its own, so
# `setsid nohup nice -n 15 CMD` still takes a full session's share of the CPU. This lowers the
# new session's autogroup to NICE as well (/proc/self/autogroup), then runs CMD under nice NICE.
set -euo pipefail
if [ $# -lt 3 ] || ! [[ "$1" =~ ^[0-9]+$ ]] || [ "$1" -gt 19 ]; then
  echo "usage: background.sh NICE(0-19) LOG CMD [ARG ...]" >&2
  exit 2
fi
nice_value=$1
log=$2
shift 2
setsid nohup bash -c 'echo "$0" > /proc/self/autogroup 2>/dev/null || true; exec nice -n "$0" "$@"' \
  "$nice_value" "$@" >> "$log" 2>&1 < /dev/null &
echo $!
