#!/usr/bin/env bash
# Issue 23's device run, resumable over several calls on one warm machine (results/device is
# git-ignored, so it stays between calls):
#   bash experiments/device_calibrate.sh DEADLINE_S [PLANNERS] [STATS]
# 1. calibration: CHS on 100 scenes per domain and setting (experiments/calibrate.py SETTINGS),
#    skipping the jobs already complete;
# 2. once every setting is complete: the rows (PLANNERS, default chs,cmax) on 200 scenes with
#    each domain's chosen setting, into results/device/sweep/DOMAIN-PLANNER-paper;
# (ROWS=0: calibration only.)
# 3. STATS=1: scene_stats of the chosen settings on 100 scenes per domain.
# Every job runs at BATCH (default 100) scenes per batched loop call; PARALLEL=1 runs the jobs
# of a step as concurrent processes on the one GPU. Measured on an H100 (2026-12-22): six
# concurrent 48-scene CHS jobs took 3.5 min to reach their first plan (the import, scene choice
# and compiles of six processes at once) and three of them died in JAX; one job at a time is the
# default for that reason.
# What was made comes back in $OUT/results.tgz, with results/device/calibration.json.
set -uo pipefail
DEADLINE=${1:-570}
PLANNERS=${2:-chs,cmax}
STATS=${3:-0}
export BATCH=${BATCH:-100}
. "$(dirname "$0")/device_env.sh"   # the wheels, once: the jobs below skip the install
export SKIP_WHEELS=1 TABLE=0
CAL_N=${CAL_N:-100}   # scenes per calibration job
ROW_N=${ROW_N:-200}   # scenes per row
t_start=$(date +%s)
remaining() { echo $((DEADLINE - ($(date +%s) - t_start))); }
SWEEP=results/device/sweep
mkdir -p "$SWEEP"
N_ARGS=(--calibration-scenes "$CAL_N" --row-scenes "$ROW_N")
[ -z "${EXTRA:-}" ] || N_ARGS+=(--extra "$EXTRA")  # overrides for every job, e.g. a budget
jobs() {  # N STAGE...: device_run.sh over the stages, one after another or (PARALLEL=1) at once
  local n=$1; shift
  if [ "${PARALLEL:-0}" != 1 ]; then bash experiments/device_run.sh "$n" "$(remaining)" "$@"; return; fi
  local i=0 pids=()
  for st in "$@"; do
    i=$((i + 1)); mkdir -p "/tmp/job$i"
    OUT=/tmp/job$i bash experiments/device_run.sh "$n" "$(remaining)" "$st" >"/tmp/job$i/log" 2>&1 &
    pids+=($!)
  done
  wait "${pids[@]}"
  mkdir -p results/device/logs   # each job's whole log travels back in results.tgz
  for j in $(seq 1 "$i"); do
    cp "/tmp/job$j/log" "results/device/logs/job$j.log"
    grep -vE "^(jax|-rw|total|drw)" "/tmp/job$j/log" | tail -4
  done
}
cal=$(python3 -m experiments.calibrate todo "$SWEEP" calibration "${N_ARGS[@]}")
if [ -n "$cal" ]; then
  # shellcheck disable=SC2086
  jobs "$CAL_N" $cal
fi
python3 -m experiments.calibrate pick "$SWEEP" --scenes "$CAL_N" --out results/device/calibration.json
rows=$(python3 -m experiments.calibrate todo "$SWEEP" rows --planners "$PLANNERS" "${N_ARGS[@]}")
if [ "${ROWS:-1}" = 1 ] && [ -n "$rows" ] && [ "$(remaining)" -gt 60 ]; then
  # shellcheck disable=SC2086
  jobs "$ROW_N" $rows
fi
if [ "$STATS" = 1 ]; then
  for d in pipes shelf; do
    o=$(python3 -m experiments.calibrate pick "$SWEEP" --scenes "$CAL_N" --chosen "$d") || continue
    IFS=',' read -r -a knobs <<< "$o"   # domain.KEY=VALUE,...
    [ "$(remaining)" -gt 60 ] || { echo "skip scene_stats $d: $(remaining) s left"; continue; }
    PYTHONPATH=/tmp/site:$PWD timeout "$(remaining)" python3 -m experiments.scene_stats \
      domain="$d" scenes="$CAL_N" plan_timeout_s=5 "${knobs[@]}" \
      out=results/device/scene_stats hydra.run.dir="results/device/scene_stats/$d-run" \
      2>&1 | tr '\r' '\n' | grep -v "^\s*$" | tail -15
  done
fi
tar czf "$OUT/results.tgz" --exclude=results/device/jax_cache results/bench results/device 2>/dev/null
cp results/device/calibration.json "$OUT/" 2>/dev/null
ls -la "$OUT"
