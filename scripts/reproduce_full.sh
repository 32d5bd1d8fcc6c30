#!/usr/bin/env bash
# The report-scale reproduction (`reproduce --preset full`, params/reproduce/full.yaml) on two
# cores, started or continued; see scripts/reproduce_lanes.sh. It takes longer than a session
# on 2 cores (lane B alone ~6-7 h), so run it in the background and rerun to continue:
#   setsid nohup bash scripts/reproduce_full.sh >> runs/reproduce_full.log 2>&1 < /dev/null &
exec bash "$(dirname "$0")/reproduce_lanes.sh" full
