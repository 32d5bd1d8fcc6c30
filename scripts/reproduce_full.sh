#!/usr/bin/env bash
# The report-scale reproduction (`reproduce --preset full`, params/reproduce/full.yaml),
# started or continued (scripts/reproduce_report.sh with preset full: the job graph on a local
# Ray, or on the cluster at RAY_ADDRESS). It takes longer than a session on 2 cores, so run it
# in the background and rerun to continue:
#   bash scripts/background.sh 10 runs/reproduce_full.log bash scripts/reproduce_full.sh
exec bash "$(dirname "$0")/reproduce_report.sh" full
