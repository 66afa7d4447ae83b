#!/usr/bin/env bash
# One device-tool call: CUDA tests + every GPU benchmark, logs and JSON under $OUT.
# Run after .device/b/install.sh with PYTHONPATH=/tmp/site (see README "Benchmarks").
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import warp_terrain, warp; print('warp_terrain', warp_terrain.__file__, 'warp', warp.__version__)"
# 1. correctness on CUDA (tests parametrise over cpu and cuda:0)
timeout 300 python3 -m pytest -q -p no:cacheprovider -x ${TESTS:-tests/test_evaluate.py tests/test_tables_hand.py tests/test_rays.py tests/test_sweep.py tests/test_sweep_devices.py tests/test_oracle_examples.py} 2>&1 | tail -25 | tee "$OUT/tests.txt"
# 2. throughput
timeout 240 python3 -m benchmarks.run_benchmarks --device cuda:0 --rays ${RAYS:-16000000} \
  --vehicles ${VEHICLES:-1000000} --repeats 10 --out "$OUT/bench_cuda.json" 2>&1 | tee "$OUT/bench_cuda.md"
if [[ -n ${EXTRA:-} ]]; then eval "$EXTRA" 2>&1 | tee "$OUT/extra.txt"; fi
