#!/usr/bin/env bash
# Issue 26's device run (contact on physics), resumable over calls on one warm machine:
#   bash experiments/device_contact.sh DEADLINE_S STAGE...      (repo is the cwd, .whl carried)
# Stages:
#   cpf        the filter's update at B = 1, 256, 4096          (experiments.bench cpf)
#   step       MJX steps/s and control lane-steps/s at B = 1, 200, 1024 (experiments.bench mjx)
#   iteration  one plan–execute iteration with backend=mjx at B = 200     (experiments.bench mjx)
#   accuracy   contact_eval --source mjx, CONTACTS (default 300) per domain at batch ACC_BATCH
#              (200), one run per domain (ACC_DOMAINS), ACC_VARIANTS a subset of the refinements
#   DOMAIN/PLANNER/CONTACT   a backend=mjx job (PARALLEL=1: all such jobs at once) of ROW_N (default 100) scenes at BATCH (default
#              100) into results/device/sweep/DOMAIN-PLANNER-mjx-CONTACT (resumes: finished
#              batches are skipped)
# Sizes (env): CPF_BATCHES, STEP_BATCHES, ITER_BATCH, CONTACTS, ACC_BATCH, ROW_N, BATCH; a CPU
# dry run: SKIP_WHEELS=1 OUT=/tmp/dry and tiny sizes. ACC_ESTIMATORS=cpf leaves out the exhaustive
# posterior (93 s a variant for 150 contacts on an H100). Give the device call a limit of at least
# DEADLINE + 40 s: the deadline counts from the script's start, and the tar comes after it.
# Bench JSON come back loose in $OUT as they are written; the rest in $OUT/results.tgz.
set -uo pipefail
DEADLINE=${1:-540}
shift || true
. "$(dirname "$0")/device_env.sh"
export JAX_COMPILATION_CACHE_DIR=$PWD/results/device/jax_cache
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=2
SWEEP=results/device/sweep
mkdir -p results/bench results/contact "$SWEEP" "$JAX_COMPILATION_CACHE_DIR"
stamp=$(mktemp)
fresh() { find results/bench results/contact -name '*.json' -newer "$stamp" -exec cp {} "$OUT/" \; ; }
( while sleep 5; do fresh; done ) &
copier=$!
quiet() { tr '\r' '\n' | grep -vE "^\s*$|Warning|warn\(" | tail -"$1"; }
row() {  # DOMAIN/PLANNER/CONTACT CAP_S: one backend=mjx job
  local d p k t0; IFS=/ read -r d p k <<< "$1"; t0=$(date +%s)
  timeout "$2" python3 -m experiments.run '~experiment' hydra.mode=RUN backend=mjx \
    domain="$d" planner="$p" contact="$k" n_scenes="${ROW_N:-100}" batch_size="${BATCH:-100}" \
    loop.pop_batch=256 loop.capacity=524288 hydra.run.dir="$SWEEP/$d-$p-mjx-$k" \
    hydra/job_logging=disabled 2>&1 | quiet 8
  echo "$1 n_scenes=${ROW_N:-100} batch=${BATCH:-100} rc=${PIPESTATUS[0]} wall_s=$(($(date +%s) - t0))" \
    | tee -a results/device/sweep_wall.txt
}
rows=()  # PARALLEL=1: the row jobs run as concurrent processes on the one GPU
for st in "$@"; do
  c=$(cap 600)
  if [ "$c" -lt 30 ]; then echo "skip $st: $(left) s left"; continue; fi
  t0=$(date +%s)
  case $st in
    cpf) timeout "$(cap 150)" python3 -m experiments.bench cpf --batches "${CPF_BATCHES:-1,256,4096}" 2>&1 | quiet 20 ;;
    step) timeout "$(cap 150)" python3 -m experiments.bench mjx step --batches "${STEP_BATCHES:-1,200,1024}" 2>&1 | quiet 20 ;;
    iteration) timeout "$(cap 240)" python3 -m experiments.bench mjx loop --batch "${ITER_BATCH:-200}" --iters 1 \
                 2>&1 | quiet 20 ;;
    accuracy)  # one run per domain, so a deadline keeps the domains already done
      for d in ${ACC_DOMAINS:-pipes shelf}; do
        if [ "$(left)" -lt 60 ]; then echo "skip accuracy $d: $(left) s left"; continue; fi
        timeout "$(cap 600)" python3 -m experiments.contact_eval source=mjx domain="$d" \
          contacts="${CONTACTS:-300}" batch="${ACC_BATCH:-200}" out=results/contact \
          hydra.run.dir="results/device/contact_eval/$d" \
          ${ACC_VARIANTS:+"variants=[$ACC_VARIANTS]"} ${ACC_ESTIMATORS:+"estimators=[$ACC_ESTIMATORS]"} 2>&1 | quiet 25
      done ;;
    */*/*)
      if [ "${PARALLEL:-0}" = 1 ]; then row "$st" "$c" >"/tmp/row-${st//\//-}.log" 2>&1 &
        rows+=($!); echo "$st started"; continue
      fi
      row "$st" "$c" ;;
    *) echo "unknown stage $st" ;;
  esac
  echo "== $st: $(($(date +%s) - t0)) s"
done
if [ "${#rows[@]}" -gt 0 ]; then wait "${rows[@]}"; cat /tmp/row-*.log; fi
kill "$copier" 2>/dev/null
fresh
tar czf "$OUT/results.tgz" --exclude=results/device/jax_cache results/bench results/contact \
  results/device 2>/dev/null
ls -la "$OUT"
