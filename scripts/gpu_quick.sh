#!/usr/bin/env bash
# The shortest useful GPU lease: CPU/CUDA agreement and the float32 steps benchmark.
#   bash scripts/gpu_quick.sh OUTDIR      (scripts/gpu_session.sh does everything)
set -uo pipefail
out=${1:-$OUT}
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache
nvidia-smi --query-gpu=name,memory.total --format=csv > "$out/card.txt" 2>&1
timeout 80 python3 scripts/gpu_check.py --out "$out" > "$out/gpu_check.log" 2>&1
timeout 80 python3 -m slumpwarp.cli bench --device cuda --workload steps --precision float32 --json > "$out/bench_cuda.json" 2> "$out/bench_cuda.err"
cat "$out/card.txt"; tail -c 1500 "$out/gpu_check.json"; tail -3 "$out/bench_cuda.err"; head -c 2500 "$out/bench_cuda.json"
