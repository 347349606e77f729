#!/usr/bin/env bash
# Every GPU job of blindjax, as stages of one call on a lent machine (the repo is the cwd, .whl
# carried; see the device tool's README):
#   bash experiments/device/run.sh DEADLINE_S STAGE...
# DEADLINE_S counts from the script's start; each stage has its own cap within it, a stage that
# cannot start with 30 s left is skipped, and what finished comes back (give the call a limit
# of DEADLINE_S + 30 s: the packing comes after it). Stages run in the order given:
#   benchmarks (JSON under results/bench/ naming the device)
#     world plan step shard cpf mjx-step mjx-iteration
#     predictors            the predictors at the training defaults' architecture (--fresh)
#     trained-predictors    the predictors on the shipped checkpoints
#   sweep:DOMAIN/PLANNER[@TAG:KEY=V,KEY=V]
#                           an `experiment=table1` job of N scenes (env N, default 200) at BATCH
#                           (default 200) into results/device/sweep/DOMAIN-PLANNER[-TAG];
#                           a failed job stops the stages after it; a job directory carried back
#                           in resumes (finished trials are skipped)
#   stale:DIR               the jobs of DIR (e.g. results/tables/table1_sweep) that
#                           `experiment=table1` would now run differently
#                           (experiments.stale_jobs), as sweep: jobs of N scenes: the others side
#                           by side at BATCH, then the diffusion ones one at a time at DIFF_BATCH
#                           (50)
#   table1:JOBS             all of `experiment=table1` (T_DOMAINS pipes,shelf x T_PLANNERS
#                           chs,cmax,wunknown x PREDICTORS none) at N scenes, BATCH, JOBS of them
#                           side by side (hydra/launcher=joblib) into
#                           results/device/sweep/DOMAIN-PLANNER-PREDICTOR-pJOBS; then
#                           results/bench/table1_<device>.json (the run's wall time, each job's,
#                           lane utilization); a failed job is named and the others kept; the
#                           diffusion jobs run after the others, DIFF_JOBS (1) at a time
#   mjx:DOMAIN/PLANNER/CONTACT
#                           a backend=mjx job of ROW_N (100) scenes at BATCH into
#                           results/device/sweep/DOMAIN-PLANNER-mjx-CONTACT; MJX_LOOP: its loop
#                           settings (default: the 5 s clock at pop_batch 256; Table I's budget:
#                           "loop.plan_max_expansions=40000 loop.pop_batch=64 loop.capacity=524288")
#   accuracy                contact_eval source=mjx: CONTACTS (300) per domain (ACC_DOMAINS) at
#                           ACC_BATCH (200); ACC_VARIANTS, ACC_ESTIMATORS subsets
#   calibrate               the calibration jobs (experiments/calibrate.py, CAL_N = 100 scenes
#                           each) not yet complete, the pick (results/device/calibration.json),
#                           then the rows (PLANNERS, default chs,cmax) on ROW_N (200) scenes
#                           with each domain's choice (ROWS=0: none); EXTRA: overrides for all
#   scene-stats             scene_stats of each domain's chosen calibration setting
#   autotune:DOMAIN/PLANNER an AT_SCENES (8) job with XLA's autotuner back on
#                           (--xla_gpu_autotune_level=4), no cache, into results/device/autotune/,
#                           to compare scene by scene with the default's first 8
#   autotune-predictors     the predictor benchmark per AT_RUNS (default "4:none 0:none 0:4",
#                           XLA_FLAGS' level:the networks' level, none: XLA_FLAGS'; PRED_EXTRA)
#   data:DOMAIN:N:SECONDS   gen_data with N training samples (val/test N/16), cut at SECONDS;
#                           N=auto: a probe (PROBE_S, 300 s) measures samples/s and N is what
#                           fits 85 % of SECONDS (whole shards of 2048, DATA_MIN..DATA_MAX);
#                           GEN_BATCH (256); shards already there are kept (carry data/ to resume)
#                           DOMAIN,DOMAIN: the domains side by side (a fixed N only);
#                           DATA_BACK=0: the data sets are not sent back (they stay on the machine)
#   cnn:DOMAIN:MINUTES, diffusion:DOMAIN:MINUTES
#                           experiments.train for MINUTES (EXTRA_TRAIN: key=value settings),
#                           resuming from results/device/train on a warm machine
#   train:KINDS:DOMAINS:MINUTES
#                           one experiments.train per kind x domain (e.g.
#                           cnn,diffusion:pipes,shelf), all side by side, each for MINUTES (auto: what the deadline leaves
#                           after TRAIN_RESERVE_S, 120, for loading and testing); logs in
#                           results/device/train_logs/; each epoch's rate is in its history;
#                           the first one on a machine keeps the checkpoints it found (the
#                           shipped ones) in $SHIPPED, beside the training state; the trained
#                           ones are kept in $TRAINED and put back in results/checkpoints by
#                           every later call (which returns them)
#   compare:KINDS:DOMAINS   experiments.compare_predictors: $SHIPPED against the trained
#                           results/checkpoints on the same COMPARE_N (128) test scenes, into
#                           results/device/same_split.json, and the test split to commit in
#                           results/device/test_split/DOMAIN/
# At the end: each sweep job's compile record (compile.json) into
# results/bench/cold_start_<device>.json, Table I of the sweep jobs (TABLE=0: not), and the
# packing: bench and contact JSON loose in $OUT as they are written, results.tgz (what it wrote of bench,
# device, contact and predictor results), jax_cache.tgz, and ckpt_KIND_DOMAIN.tgz and
# data_DOMAIN.tgz bundled in archives-N.tar (at most 8 files come back from a call).
# Back here: bash experiments/device/unpack.sh FILES_AT. A CPU dry run of the exact stages:
# SKIP_WHEELS=1 OUT=/tmp/dry N=2 BATCH=2 bash experiments/device/run.sh 600 sweep:pipes/chs
set -uo pipefail
DEADLINE=${1:?usage: run.sh DEADLINE_S STAGE...}
shift
HERE=$(dirname "$0")
. "$HERE/lib.sh"
SWEEP=results/device/sweep
SHIPPED=results/device/train/shipped_checkpoints  # kept between calls, not packed
TRAINED=results/device/train/trained  # this machine's trained checkpoints, kept between calls
# Each call's copy of the checkout brings the committed results/checkpoints back: put what an
# earlier call trained over them again (and pack it), so compare and the benchmark see it.
for d in "$TRAINED"/*/*/; do
  [ -f "$d/model.json" ] || continue
  k=$(basename "$(dirname "$d")"); dom=$(basename "$d")
  rm -rf "results/checkpoints/$k/$dom" && mkdir -p "results/checkpoints/$k" \
    && cp -r "${d%/}" "results/checkpoints/$k/$dom" && made+=("$k:$dom")
done
keep_trained() {  # KIND DOMAIN
  [ -f "results/checkpoints/$1/$2/model.json" ] || return 0
  rm -rf "${TRAINED:?}/$1/$2" && mkdir -p "$TRAINED/$1" \
    && cp -r "results/checkpoints/$1/$2" "$TRAINED/$1/$2"
}

stage() {  # NAME CAP_S COMMAND...: one capped command, its tail and its time
  local name=$1 c t0; c=$(cap "$2"); shift 2
  if [ "$c" -lt 30 ]; then echo "skip $name: $(left) s left"; return 0; fi
  t0=$(date +%s)
  timeout "$c" "$@" 2>&1 | quiet "${TAIL:-12}"
  local rc=${PIPESTATUS[0]}
  echo "== $name: rc $rc, $(($(date +%s) - t0)) s"
  return "$rc"
}

job() {  # NAME DIR N OVERRIDES...: one experiments.run job, its wall time in sweep_wall.txt
  local name=$1 dir=$2 n=$3 t0 rc; shift 3
  if [ "$(left)" -lt 30 ]; then echo "skip $name: $(left) s left"; return 0; fi
  t0=$(date +%s)
  TAIL=6 stage "$name" "$(left)" python3 -m experiments.run hydra.mode=RUN n_scenes="$n" \
    batch_size="${BATCH:-200}" "$@" hydra.run.dir="$dir" hydra/job_logging=disabled
  rc=$?
  echo "$name n_scenes=$n batch=${BATCH:-200} rc=$rc wall_s=$(($(date +%s) - t0))" \
    >> results/device/sweep_wall.txt
  return "$rc"
}

sweep() {  # DOMAIN/PLANNER[@TAG:KEY=V,...] N
  local spec=$1 d rest p tag="" extra=()
  d=${spec%%/*}; rest=${spec#*/}; p=${rest%%@*}
  if [ "$rest" != "$p" ]; then
    local knobs=${rest#*@}; tag=-${knobs%%:*}
    [ "$knobs" = "${knobs#*:}" ] || IFS=',' read -r -a extra <<< "${knobs#*:}"
  fi
  job "$spec" "$SWEEP/$d-$p$tag" "$2" experiment=table1 domain="$d" planner="$p" "${extra[@]}"
}

stale() {  # DIR: the jobs of DIR that experiment=table1 would now run differently, run again
  # (experiments.stale_jobs): the others side by side at BATCH, then the diffusion jobs one at
  # a time at DIFF_BATCH (50; their compute-bound sampler starves planners beside it)
  local out rc=0 spec pids=() diff=() p
  out=$(python3 -m experiments.stale_jobs "$1"/*/ --specs) || rc=$?
  if [ "$rc" -ne 0 ] && { [ "$rc" -ne 1 ] || [ -z "$out" ]; }; then
    echo "stale:$1: experiments.stale_jobs failed (exit $rc)"; return 1
  fi
  [ -n "$out" ] || { echo "stale:$1: every job is current"; return 0; }
  echo "stale:$1: $(echo "$out" | tr '\n' ' ')"
  while read -r spec; do
    case $spec in
      *predictor=diffusion*) diff+=("$spec,batch_size=${DIFF_BATCH:-50}") ;;
      *) sweep "$spec" "${N:-200}" & pids+=("$!") ;;
    esac
  done <<< "$out"
  rc=0
  for p in "${pids[@]}"; do wait "$p" || rc=1; done
  for spec in "${diff[@]}"; do sweep "$spec" "${N:-200}" || rc=1; done
  return "$rc"
}

calibrate() {
  local n_args=(--calibration-scenes "${CAL_N:-100}" --row-scenes "${ROW_N:-200}") spec
  [ -z "${EXTRA:-}" ] || n_args+=(--extra "$EXTRA")
  for spec in $(python3 -m experiments.calibrate todo "$SWEEP" calibration "${n_args[@]}"); do
    sweep "$spec" "${CAL_N:-100}" || return 1
  done
  python3 -m experiments.calibrate pick "$SWEEP" --scenes "${CAL_N:-100}" \
    --out results/device/calibration.json || return 1
  [ "${ROWS:-1}" = 1 ] || return 0
  for spec in $(python3 -m experiments.calibrate todo "$SWEEP" rows \
                  --planners "${PLANNERS:-chs,cmax}" "${n_args[@]}"); do
    sweep "$spec" "${ROW_N:-200}" || return 1
  done
}

table1_jobs() {  # LABEL N_JOBS PREDICTORS: one Hydra sweep of the table's jobs, N_JOBS at a time
  TAIL=${TAIL:-20} stage "table1:$1 ($3, $2 at a time)" "$(left)" python3 -m experiments.run \
    experiment=table1 domain="${T_DOMAINS:-pipes,shelf}" planner="${T_PLANNERS:-chs,cmax,wunknown}" \
    predictor="$3" n_scenes="${N:-200}" batch_size="${BATCH:-200}" \
    hydra/launcher=joblib hydra.launcher.n_jobs="$2" hydra.sweep.dir="$SWEEP" \
    "hydra.sweep.subdir=\${domain.name}-\${planner.name}-\${predictor.name}-p$1"
}

table1() {  # JOBS: the whole table, JOBS jobs at a time, and its record
  # The diffusion jobs run apart, DIFF_JOBS (1) at a time: their sampler is compute-bound and,
  # beside the planners' jobs, stretched one plan call 0.12 s -> 112 s (H200, 2026-12-24).
  local nj=$1 t0 wall dirs=() d p rest=() diff=0
  IFS=, read -r -a preds <<< "${PREDICTORS:-none}"
  for p in "${preds[@]}"; do if [ "$p" = diffusion ]; then diff=1; else rest+=("$p"); fi; done
  t0=$(date +%s)
  [ "${#rest[@]}" -eq 0 ] || table1_jobs "$nj" "$nj" "$(IFS=,; echo "${rest[*]}")"
  [ "$diff" = 0 ] || table1_jobs "$nj" "${DIFF_JOBS:-1}" diffusion
  wall=$(($(date +%s) - t0))
  echo "table1:$nj domains=${T_DOMAINS:-pipes,shelf} planners=${T_PLANNERS:-chs,cmax,wunknown}" \
    "predictors=${PREDICTORS:-none} n_scenes=${N:-200} batch=${BATCH:-200} wall_s=$wall" \
    >> results/device/sweep_wall.txt
  for d in "$SWEEP"/*-p"$nj"/; do [ -f "$d/trials.parquet" ] && dirs+=("${d%/}"); done
  [ "${#dirs[@]}" -gt 0 ] || { echo "table1:$nj: no job finished"; return 1; }
  python3 -m experiments.bench breakdown --from-trials "${dirs[@]}" --table-wall-s "$wall" \
    --parallel-jobs "$nj"
}

scene_stats() {
  local d o knobs
  for d in pipes shelf; do
    o=$(python3 -m experiments.calibrate pick "$SWEEP" --scenes "${CAL_N:-100}" --chosen "$d") \
      || continue
    IFS=',' read -r -a knobs <<< "$o"   # domain.KEY=VALUE,...
    TAIL=15 stage "scene-stats $d" 600 python3 -m experiments.scene_stats domain="$d" \
      scenes="${CAL_N:-100}" plan_timeout_s=5 "${knobs[@]}" out=results/device/scene_stats \
      hydra.run.dir="results/device/scene_stats/$d-run"
  done
}

accuracy() {  # one run per domain, so a deadline keeps the domains already done
  local d
  for d in ${ACC_DOMAINS:-pipes shelf}; do
    TAIL=25 stage "accuracy $d" 600 python3 -m experiments.contact_eval source=mjx domain="$d" \
      contacts="${CONTACTS:-300}" batch="${ACC_BATCH:-200}" out=results/contact \
      hydra.run.dir="results/device/contact_eval/$d" \
      ${ACC_VARIANTS:+"variants=[$ACC_VARIANTS]"} ${ACC_ESTIMATORS:+"estimators=[$ACC_ESTIMATORS]"}
  done
}

gen_data() {  # DOMAIN N SECONDS
  local dom=$1 n=$2 secs=$3 gb=${GEN_BATCH:-256} t0 rest
  t0=$(date +%s)
  if [ "$n" = auto ]; then
    rm -rf "/tmp/probe_data_$dom"  # a probe resumed from old shards would time nothing
    timeout "$(cap "${PROBE_S:-300}")" python3 -m experiments.gen_data domain="$dom" n=$((3 * gb)) \
      val="$gb" test="$gb" batch="$gb" shard=2048 out="/tmp/probe_data_$dom" \
      hydra.run.dir="results/device/gen_data/probe_$dom" 2>&1 | grep -E "^\{" > "/tmp/probe_$dom.json"
    n=$(python3 - "$secs" "${DATA_MAX:-65536}" "${DATA_MIN:-2048}" "/tmp/probe_$dom.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[4]))
rate = r["samples_per_s_after_first_call"] or r["samples_per_s"]
n = int(rate * 0.85 * int(sys.argv[1]) / (1 + 2 / 16)) // 2048 * 2048
print(min(max(n, int(sys.argv[3])), int(sys.argv[2])))
EOF
    ) || { echo "the probe of $dom failed within PROBE_S: $(cat "/tmp/probe_$dom.json")"; return 1; }
    echo "probe $dom: $(cat "/tmp/probe_$dom.json") -> n=$n"
    t0=$(date +%s)  # SECONDS are the generation's own (its compile is cached by the probe)
  fi
  rest=$(( secs - ($(date +%s) - t0) ))
  made+=("data:$dom")
  stage "data $dom" "$rest" python3 -m experiments.gen_data domain="$dom" n="$n" batch="$gb" \
    shard=2048 out=data/predictors hydra.run.dir="results/device/gen_data/$dom" | tee "/tmp/gen_$dom.log"
  # a resumed generation with nothing left to make prints no rate: keep the last one
  if grep -E "^\{" "/tmp/gen_$dom.log" > "/tmp/gen_$dom.json"; then
    mv "/tmp/gen_$dom.json" "results/bench/gen_data_$dom.json"
  fi
}

data_side_by_side() {  # DOMAINS N SECONDS: gen_data of each domain at once
  local dom pids=() doms=() i rc=0
  for dom in ${1//,/ }; do
    made+=("data:$dom"); doms+=("$dom")  # gen_data's own made+= stays in its subshell
    gen_data "$dom" "$2" "$3" > "/tmp/data_side_$dom.out" 2>&1 &
    pids+=($!)
  done
  for i in "${!pids[@]}"; do
    wait "${pids[$i]}" || rc=1
    cat "/tmp/data_side_${doms[$i]}.out"
  done
  return $rc
}

train_side_by_side() {  # KINDS DOMAINS MINUTES: one experiments.train per kind x domain, at once
  local minutes=$3 k d pids=() names=() i r rc=0 t0 logs=results/device/train_logs
  if [ "$minutes" = auto ]; then
    minutes=$(( ($(left) - ${TRAIN_RESERVE_S:-120}) / 6 ))  # tenths of a minute
    [ "$minutes" -ge 3 ] || { echo "skip train $1:$2: $(left) s left"; return 0; }
    minutes=$((minutes / 10)).$((minutes % 10))
  fi
  mkdir -p "$logs"
  if [ ! -d "$SHIPPED" ]; then
    mkdir -p "$(dirname "$SHIPPED")" && cp -r results/checkpoints "$SHIPPED"
  fi
  t0=$(date +%s)
  for k in ${1//,/ }; do
    for d in ${2//,/ }; do
      made+=("$k:$d"); names+=("$k-$d")
      # shellcheck disable=SC2086
      timeout "$(cap "$(left)")" python3 -m experiments.train predictor="$k" domain="$d" \
        max_minutes="$minutes" out=results/checkpoints results=results test_limit=128 \
        ${EXTRA_TRAIN:-} >> "$logs/$k-$d.log" 2>&1 &
      pids+=($!)
    done
  done
  echo "train $1:$2: ${#pids[@]} side by side, $minutes min each"
  for i in "${!pids[@]}"; do
    wait "${pids[$i]}"; r=$?
    quiet "${TAIL:-6}" < "$logs/${names[$i]}.log"
    echo "== train ${names[$i]} (${#pids[@]} side by side, $minutes min): rc $r, $(($(date +%s) - t0)) s"
    [ "$r" = 0 ] && keep_trained "${names[$i]%%-*}" "${names[$i]#*-}" || rc=1
  done
  return $rc
}

ok=1
for st in "$@"; do
  [ "$ok" = 1 ] || { echo "skip $st: an earlier stage failed"; continue; }
  case $st in
    world) stage world 240 python3 -m experiments.bench world --batches 1,1000,100000 \
             --max-scenes 8192 --scene-calls "${SCENE_CALLS:-1024}" ;;
    plan) stage plan 300 python3 -m experiments.bench plan --scenes "${PLAN_SCENES:-8}" \
            --batch 200 --single-pop-batch 256 --kappas 0,5,15 --pop-batch 256 ;;
    step) stage step 90 python3 -m experiments.bench step --batch 200 --kappas 0,5,15 ;;
    shard) stage shard 120 python3 -m experiments.bench shard ;;
    cpf) stage cpf 150 python3 -m experiments.bench cpf --batches "${CPF_BATCHES:-1,256,4096}" ;;
    mjx-step) stage mjx-step "${MJX_STEP_S:-150}" python3 -m experiments.bench mjx step \
                --batches "${STEP_BATCHES:-1,200,1024}" ;;
    mjx-iteration) stage mjx-iteration 240 python3 -m experiments.bench mjx loop \
                     --batch "${ITER_BATCH:-200}" --iters 1 ;;
    predictors) stage predictors 150 python3 -m experiments.bench predictors --fresh --repeats 3 ;;
    trained-predictors) TAIL=25 stage trained-predictors "${BENCH_S:-300}" \
                          python3 -m experiments.bench predictors --domain pipes --repeats 3 ;;
    sweep:*) sweep "${st#sweep:}" "${N:-200}" || ok=0 ;;
    stale:*) stale "${st#stale:}" || ok=0 ;;
    table1:*) table1 "${st#table1:}" || ok=0 ;;
    mjx:*/*/*)
      IFS=/ read -r d p k <<< "${st#mjx:}"
      # shellcheck disable=SC2086
      job "$st" "$SWEEP/$d-$p-mjx-$k" "${ROW_N:-100}" '~experiment' backend=mjx domain="$d" \
        planner="$p" contact="$k" ${MJX_LOOP:-loop.pop_batch=256 loop.capacity=524288} || ok=0 ;;
    accuracy) accuracy ;;
    calibrate) calibrate || ok=0 ;;
    scene-stats) scene_stats ;;
    autotune:*/*)
      spec=${st#autotune:}; d=${spec%%/*}; p=${spec#*/}
      stage "$st" 240 env -u JAX_COMPILATION_CACHE_DIR XLA_FLAGS=--xla_gpu_autotune_level=4 \
        python3 -m experiments.run experiment=table1 hydra.mode=RUN domain="$d" planner="$p" \
        n_scenes="${AT_SCENES:-8}" batch_size="${AT_SCENES:-8}" \
        hydra.run.dir="results/device/autotune/$d-$p" hydra/job_logging=disabled ;;
    autotune-predictors)
      for run in ${AT_RUNS:-4:none 0:none 0:4}; do  # XLA_FLAGS level : the networks' level
        # shellcheck disable=SC2086
        stage "predictors autotune $run" 150 env -u JAX_COMPILATION_CACHE_DIR \
          XLA_FLAGS=--xla_gpu_autotune_level=${run%%:*} python3 -m experiments.bench predictors \
          --batches 1,200 --diffusion-batches 1 --repeats 3 --network-autotune-level "${run#*:}" \
          --out "results/device/autotune/at${run/:/-net}" ${PRED_EXTRA:-}
      done ;;
    data:*,*:*:*) IFS=: read -r _ dom n secs <<< "$st"
                  data_side_by_side "$dom" "$n" "$(cap "$secs")" || ok=0 ;;
    data:*:*:*) IFS=: read -r _ dom n secs <<< "$st"; gen_data "$dom" "$n" "$(cap "$secs")" || ok=0 ;;
    train:*:*:*) IFS=: read -r _ kinds doms minutes <<< "$st"
                 train_side_by_side "$kinds" "$doms" "$minutes" || ok=0 ;;
    compare:*:*)
      IFS=: read -r _ kinds doms <<< "$st"
      if [ ! -d "$SHIPPED" ]; then echo "compare: no $SHIPPED (a train stage keeps it)"; ok=0
      else TAIL=12 stage "$st" "$(left)" python3 -m experiments.compare_predictors \
             --old "$SHIPPED" --new results/checkpoints --kinds "$kinds" --domains "$doms" \
             --limit "${COMPARE_N:-128}" --out results/device/same_split.json \
             --split-out results/device/test_split || ok=0; fi ;;
    cnn:*:*|diffusion:*:*)
      IFS=: read -r kind dom minutes <<< "$st"; made+=("$kind:$dom")
      # shellcheck disable=SC2086
      TAIL=20 stage "$st" "$(left)" python3 -m experiments.train predictor="$kind" domain="$dom" \
        max_minutes="$minutes" out=results/checkpoints results=results test_limit=128 \
        ${EXTRA_TRAIN:-} && keep_trained "$kind" "$dom" || ok=0 ;;
    *) echo "unknown stage $st (see the list at the top of experiments/device/run.sh)"; ok=0 ;;
  esac
done

# The first job on a fresh machine (an empty results/device/jax_cache) is the cold-start measurement.
jobs=$(find "$SWEEP" -name compile.json -newer "$stamp" -printf '%h\n' | sort)
[ -z "$jobs" ] || python3 -m experiments.bench cold-start --from-job $jobs 2>&1 | tail -12
if [ "${TABLE:-1}" != 0 ] && find "$SWEEP" -name store_meta.json -newer "$stamp" | grep -q .; then
  python3 -m experiments.tables "$SWEEP" --out results/device/table1 --paper 2>&1 | tail -30
fi
pack
[ "$ok" = 1 ]  # the exit status says whether every stage that ran succeeded
