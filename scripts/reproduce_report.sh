#!/usr/bin/env bash
# The session-sized report (`reproduce --preset report`, params/reproduce/report.yaml) on two
# cores; see scripts/reproduce_lanes.sh. It wrote results/reproduce_report (~92 min here):
#   setsid nohup bash scripts/reproduce_report.sh >> runs/reproduce_report.log 2>&1 < /dev/null &
exec bash "$(dirname "$0")/reproduce_lanes.sh" report
