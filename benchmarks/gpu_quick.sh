#!/usr/bin/env bash
# A short device-tool call (after .device/b/install.sh, PYTHONPATH=/tmp/site): evaluate variants
# with per-kernel GPU times, then the CUDA tests of evaluate, then a 100 M batch; logs in $OUT.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
timeout 70 python3 -m benchmarks.gpu_diagnose --device cuda:0 --repeats 7 --out "$OUT" 2>&1 | tee "$OUT/diagnose.txt"
timeout 80 python3 -m pytest -q -p no:cacheprovider -x -k cuda tests/test_evaluate.py \
  tests/test_oracle_examples.py tests/test_tables_hand.py 2>&1 | tail -6 | tee "$OUT/tests.txt"
timeout 40 python3 - <<'PY' 2>&1 | tee "$OUT/evaluate_100m.txt"
import time, warp as wp
wp.config.log_level = wp.LOG_WARNING
import warp_terrain as wt
from warp_terrain import bench
s = wt.Scene.load("proving_ground")
f = bench.random_fleet(s, 100_000_000)
t = time.perf_counter(); r = wt.evaluate(s, f, device="cuda:0"); dt = time.perf_counter() - t
print(f"100M vehicles on cuda:0 (host arrays, 16M chunks): {dt:.2f} s = {1e8 / dt / 1e6:.1f} M/s", r.counts()["status"])
PY
