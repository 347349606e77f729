#!/usr/bin/env bash
# Unpack what experiments/device/run.sh sent back into the places we ship it from:
#   bash experiments/device/unpack.sh FILES_AT
# FILES_AT: the folder holding results.tgz and the other archives (the device call's files_at;
# the checkpoint and data archives come bundled in archives-N.tar, opened first).
# A checkpoint (ckpt_KIND_DOMAIN.tgz) replaces results/checkpoints/KIND/DOMAIN whole (orbax
# names its files by content, so old and new ones must not mix); data_DOMAIN.tgz brings the data
# set; results.tgz the training metrics and figures (results/predictors, results/figures),
# the contact study's GPU results (results/contact) and the rest below (an older call's
# predictors.tgz is unpacked as it is). Sweep jobs with trials go to
# results/tables/table1_sweep/DOMAIN-PLANNER/ (trials.parquet, store_meta.json, config.yaml),
# their wall times are appended to its sweep_wall.txt, GPU bench JSON goes to results/bench/ and
# the compilation cache to results/device/jax_cache (carry it next time). Then re-render with
#   python -m experiments.tables results/tables/table1_sweep --out results/tables/table1 --paper
# A run cut short by its limit sends only the bench JSON written so far; that is copied. A
# job cut short has only the store's part files: it is skipped here; carry
# results/device/sweep back in the next run to resume it.
set -euo pipefail
src=${1:?usage: unpack.sh FILES_AT}
if ls "$src"/archives-*.tar >/dev/null 2>&1; then  # the checkpoints and data sets, bundled
  open=$(mktemp -d)
  cp "$src"/* "$open/" 2>/dev/null || true
  for a in "$open"/archives-*.tar; do tar xf "$a" -C "$open" && rm "$a"; done
  src=$open
fi
gpu_json() {  # copy the non-CPU JSON of folder $1 to folder $2 (default results/bench)
  local to=${2:-results/bench} f
  mkdir -p "$to"
  for f in "$1"/*.json; do
    [ -f "$f" ] || continue
    case $(basename "$f") in *cpu-*) ;; *) cp "$f" "$to/" && echo "$to/$(basename "$f")" ;; esac
  done
}
trained=0
for f in "$src"/ckpt_*.tgz; do
  [ -f "$f" ] || continue
  name=${f##*/ckpt_}; name=${name%.tgz}; kind=${name%%_*}; dom=${name#*_}
  rm -rf "results/checkpoints/$kind/$dom"
  tar xzf "$f"
  [ -f "results/checkpoints/$kind/$dom/model.json" ] || { echo "$f holds no $kind/$dom checkpoint" >&2; exit 1; }
  echo "checkpoint $kind/$dom -> results/checkpoints/$kind/$dom"; trained=1
done
for f in "$src"/predictors.tgz "$src"/data_*.tgz; do
  [ -f "$f" ] || continue
  tar xzf "$f" && echo "$(basename "$f") unpacked"; trained=1
done
if [ ! -f "$src/results.tgz" ]; then  # cut short: only the bench JSON copied so far
  ls "$src"/*.json >/dev/null 2>&1 || [ "$trained" = 1 ] \
    || { echo "no results.tgz, training archive or bench JSON in $src" >&2; exit 1; }
  gpu_json "$src"
  exit 0
fi
tmp=$(mktemp -d)
tar xzf "$src/results.tgz" -C "$tmp"
[ -f "$src/jax_cache.tgz" ] && tar xzf "$src/jax_cache.tgz" -C "$tmp"
for j in "$tmp"/results/device/sweep/*/; do
  [ -d "$j" ] || continue
  n=$(basename "$j")
  if [ ! -f "$j/trials.parquet" ]; then echo "skip $n: no trials.parquet"; continue; fi
  mkdir -p "results/tables/table1_sweep/$n"
  cp "$j/trials.parquet" "$j/store_meta.json" "results/tables/table1_sweep/$n/"
  [ -f "$j/.hydra/config.yaml" ] && cp "$j/.hydra/config.yaml" "results/tables/table1_sweep/$n/config.yaml"
  [ -f "$j/compile.json" ] && cp "$j/compile.json" "results/tables/table1_sweep/$n/"
  echo "sweep job $n -> results/tables/table1_sweep/$n"
done
if [ -f "$tmp/results/device/sweep_wall.txt" ]; then
  cat "$tmp/results/device/sweep_wall.txt" >> results/tables/table1_sweep/sweep_wall.txt
fi
gpu_json "$tmp/results/bench"
gpu_json "$tmp/results/contact" results/contact
for d in results/predictors results/figures; do
  [ -d "$tmp/$d" ] || continue
  mkdir -p "$d" && cp -r "$tmp/$d/." "$d/" && echo "$d unpacked"
done
if [ -d "$tmp/results/device/jax_cache" ]; then
  mkdir -p results/device/jax_cache && cp -r "$tmp/results/device/jax_cache/." results/device/jax_cache/
fi
rm -rf "$tmp"
