# Sourced by the device scripts (device_run.sh, device_bench.sh) after they set DEADLINE:
# the deadline helpers `left` (seconds left) and `cap N` (N or what is left, the smaller, at
# least 1),
# the carried wheels installed into /tmp/site, the environment, and the GPU named.
start=$(date +%s)
left() { echo $((DEADLINE - ($(date +%s) - start))); }
# never 0: `timeout 0` means no limit at all (an unbounded stage killed issue 26's call)
cap() { local l; l=$(left); l=$((l < $1 ? l : $1)); echo $((l < 1 ? 1 : l)); }

# SKIP_WHEELS=1: no install (a CPU dry run in an environment that has the packages).
if [ "${SKIP_WHEELS:-0}" != 1 ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
    .whl/*.whl .whl/*.tar.gz >/dev/null 2>&1 || { echo "wheel install failed"; exit 1; }
fi
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
