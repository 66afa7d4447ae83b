#!/usr/bin/env bash
# Second device-tool call (machine still warm): sweeps, a 100M-vehicle batch, CPU scaling.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
python3 -m warp_terrain.cli sweep --routes 1000000 --steps 500 --record-every 0 --no-png \
  --no-progress --device cuda:0 --out "$OUT/s1m" 2>&1 | tee "$OUT/sweep_1m.txt"
python3 -m warp_terrain.cli sweep --device cuda:0 --no-progress --no-png --out "$OUT/sdef" 2>&1 | tee "$OUT/sweep_default.txt"
timeout 200 python3 - <<'PY' 2>&1 | tee "$OUT/evaluate_100m.txt"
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
timeout 240 python3 -m benchmarks.cpu_scaling --workers 1 4 16 --vehicles 1000000 --routes 8000 --steps 200 2>&1 | tee "$OUT/cpu_scaling.txt"
