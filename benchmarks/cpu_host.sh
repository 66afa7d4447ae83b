#!/usr/bin/env bash
# The CPU measurements of a device-tool call (after .device/b/install.sh, PYTHONPATH=/tmp/site):
# CPU scaling on the GPU host's cores with the arithmetic ceiling (CPU_COMPARE=1 adds the other
# splits, TILES="4 6" other tile counts), then one traced 16-thread evaluate; logs in $OUT.
# benchmarks/gpu_quick.sh runs it when CPU_SCALING=1.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/cpu_host}
mkdir -p "$OUT"
timeout 240 python3 -m benchmarks.cpu_scaling --workers 1 4 16 --vehicles 1000000 --routes 8000 \
  --steps 200 --repeats 3 --ceiling ${CPU_COMPARE:+--compare} --tiles ${TILES:-} 2>&1 \
  | tee "$OUT/cpu_scaling.txt"
timeout 60 python3 -m benchmarks.cpu_timeline --workers 16 --repeats 3 2>&1 | tee "$OUT/cpu_timeline.txt"
