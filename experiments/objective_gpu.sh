#!/usr/bin/env bash
# theta's-objective table (experiments.mnse_saturation) in one GPU device call: configurations in concurrent lanes.
#
#   bash experiments/objective_gpu.sh STEPS SEEDS LIMIT_S "CONFIG ..." ["CONFIG ..." ...]
#
# Each quoted list is one lane, a job of tools/device_jobs.sh: its configurations train one after another into a
# fresh /tmp/jobs/laneI/<config>/ (metrics.jsonl streams per chunk, so a lane stopped at LIMIT_S keeps its finished
# chunks), a configuration that fails is reported ("== CONFIG failed") and the lane goes on, and the lane comes back
# as $OUT/laneI.tgz (at most 8 lanes: a call returns at most 8 files; LANE_PREFIX replaces "lane", PYTHON the
# interpreter). The lanes share the GPU (XLA_PYTHON_CLIENT_MEM_FRACTION splits its memory), so their env steps/s
# are contended: take speeds from benchmarks/ only. Run it after the wheel install line of tools/README.md; it
# writes nothing outside /tmp/jobs and $OUT.
set -u
usage='usage: objective_gpu.sh STEPS SEEDS LIMIT_S "CONFIG ..." [...]'
(($# >= 4 && $# <= 11)) || { echo "objective_gpu.sh: give 1 to 8 lanes after STEPS SEEDS LIMIT_S, got $# arguments; $usage" >&2; exit 2; }
steps=$1 seeds=$2 limit=$3
shift 3
source tools/device_jobs.sh
export PYTHONUNBUFFERED=1
XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $#, 2))")
export XLA_PYTHON_CLIENT_MEM_FRACTION
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
prefix=${LANE_PREFIX:-lane}
i=0
for lane in "$@"; do
  i=$((i + 1))
  rm -rf "/tmp/jobs/$prefix$i"
  job "$prefix$i" "$limit" "for c in $lane; do ${PYTHON:-python3} -m experiments.mnse_saturation --out \$JOB --config \$c \
--seeds $seeds --steps $steps || echo \"== \$c failed\"; done" &
done
wait
