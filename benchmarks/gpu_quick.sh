#!/usr/bin/env bash
# A short device-tool call (after .device/b/install.sh, PYTHONPATH=/tmp/site): the evaluate
# paths with per-kernel GPU times and the bare bound, then the CUDA multipass test; logs in $OUT.
# CPU_SCALING=1 adds benchmarks/cpu_host.sh (CPU scaling on the host's cores and a traced
# 16-thread evaluate, ~1.5 min; CPU_COMPARE=1 adds the other splits).
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
timeout 60 python3 -m benchmarks.gpu_diagnose --device cuda:0 --repeats 7 --quick --out "$OUT" 2>&1 | tee "$OUT/diagnose.txt"
timeout 120 python3 -m pytest -q -p no:cacheprovider -k cuda tests/test_evaluate.py \
  tests/test_tables_hand.py tests/test_oracle_examples.py 2>&1 | tail -8 | tee "$OUT/tests.txt"
if [ "${CPU_SCALING:-0}" = 1 ]; then
  OUT="$OUT" bash benchmarks/cpu_host.sh
fi
