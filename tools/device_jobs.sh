#!/usr/bin/env bash
# Measurement jobs inside one device call (the GPU host keeps nothing and returns at most 8 files from $OUT).
#
#   source tools/device_jobs.sh
#   job NAME SECONDS 'COMMAND'        # COMMAND runs under bash with $JOB set to its own folder
#   job a 500 'python ... --out $JOB' & job b 500 '...' & wait     # concurrent jobs (share the GPU)
#
# Each job gets /tmp/jobs/NAME, its output goes to NAME/log.txt, it is stopped (SIGTERM, then SIGKILL) after
# SECONDS, and the folder, less any orbax checkpoints, is packed into $OUT/NAME.tgz even when it was stopped, so
# whatever finished (metrics.jsonl streams per chunk, the benchmark JSON per case) comes back.
set -u
job() {
  local name=$1 secs=$2 rc
  shift 2
  local dir=/tmp/jobs/$name
  mkdir -p "$dir"
  echo "== $name (limit ${secs} s) starts $(date -u +%T)"
  JOB=$dir timeout -s TERM -k 15 "$secs" bash -c "$*" >"$dir/log.txt" 2>&1
  rc=$?
  echo "== $name rc=$rc ends $(date -u +%T)"
  grep -v '^\s*$' "$dir/log.txt" | tail -n 12
  tar czf "$OUT/$name.tgz" --exclude=checkpoints -C /tmp/jobs "$name"
  return $rc
}
