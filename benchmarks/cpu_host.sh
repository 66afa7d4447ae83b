#!/usr/bin/env bash
# The CPU measurements of a device-tool call (after .device/b/install.sh, PYTHONPATH=/tmp/site):
# CPU scaling on the GPU host's cores with the arithmetic ceiling and TILES extra tile counts,
# then one traced 16-thread evaluate, and the CUDA tests of the evaluate paths; logs in $OUT.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/cpu_host}
mkdir -p "$OUT"
timeout 240 python3 -m benchmarks.cpu_scaling --workers 1 4 16 --vehicles 1000000 --routes 8000 \
  --steps 200 --repeats 3 --ceiling --tiles ${TILES:-} 2>&1 | tee "$OUT/cpu_scaling.txt"
timeout 60 python3 -m benchmarks.cpu_timeline --workers 16 --repeats 3 2>&1 | tee "$OUT/cpu_timeline.txt"
timeout 60 python3 -m pytest -q -p no:cacheprovider -k cuda tests/test_evaluate.py 2>&1 | tail -3 \
  | tee "$OUT/tests.txt"
