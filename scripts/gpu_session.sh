#!/usr/bin/env bash
# Every GPU check and timing in one go (device tool: run after the wheels are installed).
#   bash scripts/gpu_session.sh OUTDIR        (SHORT=1: without gpu_check and ncu, for a short lease;
#                                              SHORT=2: the CUDA tests, gpu_agreement.py and
#                                              calibration_devices.py only)
# Writes OUTDIR/gpu_session.tar.gz (the card, the CUDA tests, CPU/CUDA agreement (gpu_check's
# lock and scripts/gpu_agreement.py's features, every shape), the same calibration on both
# devices (scripts/calibration_devices.py), the benchmark
# JSON with the JAX baseline, the Fig. 4 run end to end through the CLI, an Nsight Compute
# profile of the fused stage kernels) and prints a digest.
set -uo pipefail
out=${1:-$OUT}
w=$(mktemp -d)
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache XLA_PYTHON_CLIENT_PREALLOCATE=false
# ONLY="a b": run only the steps named (e.g. ONLY="bench_steps fig4_cli" for a second lease)
step() { local name=$1 limit=$2; shift 2; local t0=$(date +%s.%N)
  [[ -z "${ONLY:-}" || " $ONLY " == *" $name "* ]] || return 0
  timeout "$limit" "$@" > "$w/$name.out" 2> "$w/$name.err"; local rc=$?
  echo "$name rc=$rc wall_s=$(python3 -c "import time; print(round(time.time() - $t0, 1))")" | tee -a "$w/steps.txt"; }
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,clocks.max.sm --format=csv > "$w/card.txt" 2>&1
python3 -c "import jax; print(jax.__version__, jax.devices())" > "$w/jax.txt" 2>&1
step pytest_cuda 150 python3 -m pytest -q -x tests -k cuda -p no:cacheprovider
step agreement 150 python3 scripts/gpu_agreement.py --out "$w"
step calibration_devices 150 python3 scripts/calibration_devices.py --members 200 --rounds 2
step rough_bed 120 python3 scripts/gpu_rough_bed.py --device cuda
[[ -n "${SHORT:-}" ]] || step gpu_check 150 python3 scripts/gpu_check.py --out "$w"
if [[ "${SHORT:-}" != 2 ]]; then  # SHORT=2: the CUDA tests and the agreement only
step bench_steps 150 python3 -m slumpwarp.cli bench --device cuda --workload steps --json ${BENCH_ARGS:-}
step fig4_cli 120 python3 -m slumpwarp.cli run ensembles/fig4.toml --out /tmp/fig4.zarr --device cuda --overwrite
step fig4_summary 20 python3 -m slumpwarp.cli summarize /tmp/fig4.zarr
fi
NCU=$(command -v ncu || ls /usr/local/cuda*/bin/ncu /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
if [[ -n "$NCU" && -z "${SHORT:-}" ]]; then
  step ncu 70 "$NCU" --kernel-name regex:fused_stage --launch-skip 4 --launch-count 2 \
    --section SpeedOfLight --section Occupancy --section MemoryWorkloadAnalysis --section LaunchStats \
    python3 scripts/profile_steps.py --shape cell --precision float32
else echo "ncu not found" > "$w/ncu.out"; fi
tar -czf "$out/gpu_session.tar.gz" -C "$w" .
cat "$w/card.txt" "$w/jax.txt" "$w/steps.txt"; tail -3 "$w/pytest_cuda.out"
grep "^|" "$w/agreement.out" | grep -v "yes/yes/yes | 0.0e+00 | 0.0e+00 | 0.0e+00" | head -40
grep -h '"name"\|member_cell_updates_per_s"\|speedup\|jax' "$w/bench_steps.out" | head -60
cat "$w/calibration_devices.out"; tail -3 "$w/calibration_devices.err"
grep "max_rel\|field_" "$w/rough_bed.out"; tail -3 "$w/rough_bed.err"
tail -5 "$w/fig4_cli.err"; grep -i "throughput\|dram\|occupancy\|duration" "$w/ncu.out" | head -30
