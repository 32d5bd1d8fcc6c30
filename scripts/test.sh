#!/usr/bin/env bash
# Set up the environment and run the whole test suite (the README's test command).
# Usage: scripts/test.sh [pytest args...]     (AEDIST_VENV selects the virtualenv)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$("$root/scripts/setup_env.sh" | tail -n 1)
cd "$root"
# torch on 2 cores: one intra-op thread per process keeps parallel node processes fast
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider "$@" test
