#!/usr/bin/env bash
# What XLA's fast-compile default (experiments.runner.compiling) changes on a GPU, in one short call:
#   bash experiments/device_autotune.sh DEADLINE_S [JOB...]     (the repo is the cwd, .whl carried)
# JOB: DOMAIN/PLANNER (default pipes/cmax pipes/chs): an 8-scene `experiment=table1` job run
# with the autotuner back on (XLA_FLAGS=--xla_gpu_autotune_level=4), into
# results/device/autotune/DOMAIN-PLANNER: its trials compare, scene by scene, with the first 8
# of the same job at the default (its first 8 scenes: the plan budget makes a trial independent
# of its batch), and its compile.json with that job's. Then the predictor benchmark both ways
# (CNN B = 1 and 200, diffusion B = 1, training throughput) into results/device/autotune/at4
# and at0. No persistent compilation cache: every compile is paid, as on a cold machine.
# Everything comes back in $OUT/autotune.tgz (written after every stage). A CPU dry run:
# SKIP_WHEELS=1 AT_SCENES=2 PRED_EXTRA="--n-samples 2 --batches 1" (smaller, same commands).
set -uo pipefail
DEADLINE=${1:-300}
shift || true
JOBS=${*:-pipes/cmax pipes/chs}
. "$(dirname "$0")/device_env.sh"
unset JAX_COMPILATION_CACHE_DIR
AT=results/device/autotune
mkdir -p "$AT"
pack() { tar czf "$OUT/autotune.tgz" "$AT" 2>/dev/null; }
run() {  # NAME CAP_S COMMAND...
  local name=$1 c; c=$(cap "$2"); shift 2
  if [ "$c" -lt 30 ]; then echo "skip $name: $(left) s left"; return; fi
  local t0; t0=$(date +%s)
  timeout "$c" "$@" 2>&1 | tr '\r' '\n' | grep -vE "^\s*$|Warning|warn\(" | tail -4
  echo "== $name: rc ${PIPESTATUS[0]}, $(($(date +%s) - t0)) s"
  pack
}
for job in $JOBS; do
  d=${job%%/*}; p=${job#*/}
  run "$job autotune 4" 240 env XLA_FLAGS=--xla_gpu_autotune_level=4 python3 -m experiments.run \
    experiment=table1 hydra.mode=RUN domain="$d" planner="$p" n_scenes="${AT_SCENES:-8}" \
    batch_size="${AT_SCENES:-8}" \
    hydra.run.dir="$AT/$d-$p" hydra/job_logging=disabled
done
for level in 4 0; do
  run "predictors autotune $level" 150 env XLA_FLAGS=--xla_gpu_autotune_level=$level \
    python3 -m experiments.bench predictors --batches 1,200 --diffusion-batches 1 --repeats 3 \
    --out "$AT/at$level" ${PRED_EXTRA:-}
done
pack
ls -la "$OUT"
