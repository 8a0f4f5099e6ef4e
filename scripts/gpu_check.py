"""CUDA check and first throughput figures: CPU and CUDA agree; which kernel shape is fast.

    python scripts/gpu_check.py --out DIR

Writes DIR/gpu_check.json. Needs a CUDA device for the CUDA part (skipped otherwise).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import warp as wp

from slumpwarp import MemberParameters, Numerics, solve
from slumpwarp.core.solver import SlumpSolver, init_warp


def agreement(eps, cells_per_lock, precision, shapes):
    members = MemberParameters.from_eps(eps)
    ref = solve(members, Numerics(cells_per_lock=cells_per_lock, precision=precision), device="cpu")
    out = {}
    for shape in shapes:
        r = solve(members, Numerics(cells_per_lock=cells_per_lock, precision=precision,
                                    kernel_shape=shape), device="cuda")
        out[shape] = {
            "max_rel_diff_h_inf": float(np.max(np.abs(r.h_inf - ref.h_inf) / ref.h_inf)),
            "max_rel_diff_runout": float(np.max(np.abs(r.runout - ref.runout) / ref.runout)),
            "max_rel_diff_runout_mass99": float(np.max(np.abs(r.runout_mass99 - ref.runout_mass99)
                                                       / ref.runout_mass99)),
            "status_equal": bool(np.array_equal(r.status, ref.status)),
            "steps_equal": bool(np.array_equal(r.steps, ref.steps)),
        }
    return out


def throughput(device, shape, precision, n_members, n_cells, n_steps, cells_per_lock=64):
    """Member-cell updates per second (whole Heun steps) with every cell wet and active."""
    rng = np.random.default_rng(1)
    eps = rng.uniform(0.2, 0.5, n_members)
    members = MemberParameters(np.zeros(n_members), eps ** 3, n_cells / cells_per_lock, 1e9)
    x = (np.arange(n_cells) + 0.5) / cells_per_lock
    h0 = np.where(x < 1.0, 1.0, 0.05)  # a resting film keeps every cell active
    numerics = Numerics(cells_per_lock=cells_per_lock, precision=precision, kernel_shape=shape,
                        steps_per_sync=n_steps)
    solver = SlumpSolver(members, numerics, device, initial_depth=h0)
    solver.advance(n_steps)  # warm-up: compile, load, record the graph
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    solver.advance(n_steps)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    steps = solver.member_state.step.numpy()
    assert np.all(steps == 2 * n_steps), "a member stopped during the throughput run"
    return {"device": device, "shape": shape, "precision": precision, "members": n_members,
            "cells": n_cells, "steps": n_steps, "wall_s": wall,
            "member_cell_updates_per_s": n_members * n_cells * n_steps / wall}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=".")
    args = ap.parse_args()
    init_warp()
    report = {"host": platform.processor() or platform.machine(), "results": {}}
    if wp.get_cuda_device_count() > 0:
        dev = wp.get_device("cuda:0")
        report["card"] = dev.name
        for precision in ("float64", "float32"):
            report["results"][f"agreement_{precision}"] = agreement(
                [0.3, 0.5, 0.7, 1.0], 50, precision, ("cell", "cell_split", "member"))
        # throughput: `slumpwarp bench --device cuda` (scripts/gpu_session.sh runs both)
    cpu = [throughput("cpu", shape, "float64", 64, 1024, 20) for shape in ("member", "cell", "cell_split")]
    report["results"]["throughput_cpu"] = cpu
    print(json.dumps(report, indent=1))
    with open(f"{args.out}/gpu_check.json", "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
