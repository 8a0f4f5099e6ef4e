#!/usr/bin/env bash
# Every GPU check and timing in one go (device tool: run after the wheels are installed).
#   bash scripts/gpu_session.sh OUTDIR
# Writes: pytest log on CUDA, CPU/CUDA agreement and kernel-shape timings, the benchmark JSON.
set -uo pipefail
out=${1:-$OUT}
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory --format=csv > "$out/card.txt" 2>&1
python3 -c "import warp as wp; wp.init(); print(wp.get_device('cuda:0').name)" >> "$out/card.txt" 2>&1
timeout 200 python3 -m pytest -q -x tests/test_solver.py tests/test_physics.py -p no:cacheprovider > "$out/pytest_cuda.log" 2>&1; echo "pytest rc=$?" >> "$out/pytest_cuda.log"
timeout 120 python3 scripts/gpu_check.py --out "$out" > "$out/gpu_check.log" 2>&1
timeout 60 python3 -m slumpwarp.cli solve --eps 0.3 0.5 0.8 --device cuda --precision float32 --json --no-deposit > "$out/solve_cuda.json" 2> "$out/solve_cuda.err"
timeout 240 python3 -m slumpwarp.cli bench --device cuda --workload all --json > "$out/bench_cuda.json" 2> "$out/bench_cuda.err"
tail -3 "$out/pytest_cuda.log"; cat "$out/card.txt"; head -c 600 "$out/bench_cuda.json"
