#!/usr/bin/env bash
# Everything in one device-tool call (after .device/b/install.sh, PYTHONPATH=/tmp/site), most
# wanted first, each step under its own time limit so the whole fits the call's 600 s; logs and
# JSON under $OUT. Steps: evaluate variants (gpu_diagnose), CPU scaling on the host's cores, a
# 100 M-vehicle batch, the CUDA tests, the 1 M-route sweep, the benchmark table.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
nproc | tee -a "$OUT/gpu.txt"
lscpu | grep -E "Model name|Thread|Core|Socket" | tee -a "$OUT/gpu.txt"
timeout 75 python3 -m benchmarks.gpu_diagnose --device cuda:0 --out "$OUT" 2>&1 | tee "$OUT/diagnose.txt"
timeout 200 python3 -m benchmarks.cpu_scaling --workers 1 4 16 --vehicles 1000000 --routes 8000 --compare --ceiling \
  --steps 200 --repeats 2 2>&1 | tee "$OUT/cpu_scaling.txt"
timeout 70 python3 - <<'PY' 2>&1 | tee "$OUT/evaluate_100m.txt"
import time, warp as wp
wp.config.log_level = wp.LOG_WARNING
import warp_terrain as wt
from warp_terrain import bench
s = wt.Scene.load("proving_ground")
f = bench.random_fleet(s, 100_000_000)
for rep in range(2):
    t = time.perf_counter(); r = wt.evaluate(s, f, device="cuda:0"); dt = time.perf_counter() - t
    print(f"100M vehicles on cuda:0 (host arrays, 16M chunks): {dt:.2f} s = {1e8 / dt / 1e6:.1f} M/s", r.counts()["status"])
PY
timeout 100 python3 -m pytest -q -p no:cacheprovider -x -k cuda tests/test_evaluate.py \
  tests/test_tables_hand.py tests/test_rays.py tests/test_sweep.py tests/test_sweep_devices.py \
  tests/test_oracle_examples.py 2>&1 | tail -15 | tee "$OUT/tests.txt"
timeout 30 python3 -m warp_terrain.cli sweep --routes 1000000 --steps 500 --record-every 0 --no-png \
  --no-progress --device cuda:0 --out "$OUT/s1m" 2>&1 | tail -12 | tee "$OUT/sweep_1m.txt"
timeout 60 python3 -m benchmarks.run_benchmarks --device cuda:0 --rays 16000000 --bvh cubql \
  --vehicles 1000000 --repeats 5 --out "$OUT/bench_cuda.json" 2>&1 | tee "$OUT/bench_cuda.md"
