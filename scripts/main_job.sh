#!/usr/bin/env bash
# Set up the environment and run the main job (README command 1).
# Usage: scripts/main_job.sh [main_job args...]     (AEDIST_VENV selects the virtualenv)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
exec "$venv/bin/main_job" "$@"
