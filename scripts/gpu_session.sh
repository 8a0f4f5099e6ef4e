#!/usr/bin/env bash
# Every GPU check and timing in one go (device tool: run after the wheels are installed).
#   bash scripts/gpu_session.sh OUTDIR
# Writes: the card, the solver tests on CUDA, CPU/CUDA agreement and kernel-shape timings,
# a CUDA `slumpwarp solve`, and the benchmark JSON (steps workload both precisions, fig4 float32).
set -uo pipefail
out=${1:-$OUT}
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory --format=csv > "$out/card.txt" 2>&1
timeout 120 python3 -m pytest -q -x tests/test_solver.py tests/test_physics.py -k "cuda" -p no:cacheprovider > "$out/pytest_cuda.log" 2>&1; echo "pytest rc=$?" >> "$out/pytest_cuda.log"
timeout 60 python3 scripts/gpu_check.py --out "$out" > "$out/gpu_check.log" 2>&1
timeout 40 python3 -m slumpwarp.cli solve --eps 0.3 0.5 0.8 --device cuda --precision float32 --json --no-deposit > "$out/solve_cuda.json" 2> "$out/solve_cuda.err"
timeout 100 python3 -m slumpwarp.cli bench --device cuda --workload steps --json > "$out/bench_cuda.json" 2> "$out/bench_cuda.err"
timeout 60 python3 -m slumpwarp.cli bench --device cuda --workload fig4 --precision float32 --json > "$out/bench_cuda_fig4.json" 2> "$out/bench_cuda_fig4.err"
tail -3 "$out/pytest_cuda.log"; cat "$out/card.txt"; tail -5 "$out/gpu_check.log"; tail -3 "$out/bench_cuda.err" "$out/bench_cuda_fig4.err"
