"""A short run of the steps workload for a profiler (Nsight Compute): no graph replay, so that
each kernel launch is seen on its own.

    ncu --kernel-name regex:fused --launch-skip 6 --launch-count 2 python scripts/profile_steps.py
"""

from __future__ import annotations

import argparse

import warp as wp

from slumpwarp.bench.workloads import CELLS_PER_LOCK, STEPS_SIZES, steps_members
from slumpwarp.core.parameters import Numerics
from slumpwarp.core.solver import SlumpSolver, init_warp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shape", default="cell")
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--steps", type=int, default=6)
    args = ap.parse_args()
    init_warp()
    n_members, n_cells, _ = STEPS_SIZES["cuda"]
    members, h0 = steps_members(n_members, n_cells)
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=args.precision,
                        kernel_shape=args.shape, steps_per_sync=10_000)  # never a graph
    solver = SlumpSolver(members, numerics, "cuda:0", initial_depth=h0)
    solver.advance(args.steps)
    wp.synchronize_device("cuda:0")


if __name__ == "__main__":
    main()
