# The device driver's helpers (sourced by experiments/device/run.sh after it sets DEADLINE):
# deadlines, the environment, quiet output, and what comes back in $OUT.
start=$(date +%s)
left() { echo $((DEADLINE - ($(date +%s) - start))); }
# never 0: `timeout 0` means no limit at all (an unbounded stage killed issue 26's call)
cap() { local l; l=$(left); l=$((l < $1 ? l : $1)); echo $((l < 1 ? 1 : l)); }
quiet() { tr '\r' '\n' | grep -vE "^\s*$|Warning|warn\(" | tail -"$1"; }

# SKIP_WHEELS=1: no install (a CPU dry run in an environment that has the packages).
if [ "${SKIP_WHEELS:-0}" != 1 ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
    .whl/*.whl .whl/*.tar.gz >/dev/null 2>&1 || { echo "wheel install failed"; exit 1; }
fi
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
# The XLA compilation cache lives in results/device/jax_cache: carrying it back in saves compiles.
export JAX_COMPILATION_CACHE_DIR=$PWD/results/device/jax_cache
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=2
mkdir -p results/bench results/contact results/predictors results/device/sweep data/predictors \
  "$JAX_COMPILATION_CACHE_DIR"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null \
  || echo "no GPU (a CPU dry run)"
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"

# A call cut short by its limit still returns the JSON written so far: they are copied loose
# into $OUT as they appear (only what this call wrote).
stamp=$(mktemp)
fresh() { find results/bench results/contact -name '*.json' -newer "$stamp" -exec cp {} "$OUT/" \; ; }
( while sleep 10; do fresh; done ) &
copier=$!

made=()  # data:DOMAIN and KIND:DOMAIN of the data sets and checkpoints this call made
pack() {  # everything back in $OUT (files come back only under 16 MiB each)
  kill "$copier" 2>/dev/null
  fresh
  # only what this call wrote: the checkout's committed results must not travel back over newer ones
  find results/bench results/contact results/predictors results/figures -type f -newer "$stamp" \
    > "$stamp.made" 2>/dev/null
  # the training state (optimizer included, ~16 MB a model) stays on the machine for a resume
  tar czf "$OUT/results.tgz" --exclude=results/device/jax_cache --exclude=results/device/train \
    results/device \
    -T "$stamp.made" 2>/dev/null
  tar czf "$OUT/jax_cache.tgz" results/device/jax_cache 2>/dev/null
  [ "$(stat -c %s "$OUT/jax_cache.tgz")" -lt 16000000 ] \
    || { echo "jax_cache.tgz over 16 MB: left"; rm "$OUT/jax_cache.tgz"; }
  local m what dom d
  for m in "${made[@]}"; do
    IFS=: read -r what dom <<< "$m"
    case $what in
      data) d=data/predictors/$dom  # DATA_BACK=0: the data set stays on the machine
            [ "${DATA_BACK:-1}" = 1 ] && [ -f "$d/manifest.json" ] \
              && tar czf "$OUT/data_$dom.tgz" "$d" ;;
      *) d=results/checkpoints/$what/$dom
         [ -f "$d/model.json" ] && tar czf "$OUT/ckpt_${what}_$dom.tgz" "$d" ;;
    esac
  done
  bundle
  ls -la "$OUT"
}

# At most 8 files come back from $OUT (16 MiB each): four checkpoints, two data sets, the
# results, the cache and the loose JSON were more, and results.tgz stayed behind (2026-12-25).
# So the checkpoint and data archives travel as archives-N.tar, each under 15 MiB;
# unpack.sh opens them.
bundle() {
  local f size n=1 used=0 limit=$((15 * 1024 * 1024))
  for f in "$OUT"/ckpt_*.tgz "$OUT"/data_*.tgz; do
    [ -f "$f" ] || continue
    size=$(stat -c %s "$f")
    if [ "$used" -gt 0 ] && [ $((used + size)) -gt "$limit" ]; then n=$((n + 1)); used=0; fi
    tar rf "$OUT/archives-$n.tar" -C "$OUT" "$(basename "$f")" && rm "$f"
    used=$((used + size))
  done
}
