"""CPU speed of one kernel shape (default "member", the CPU default) on the bench's steps workload.

    python scripts/cpu_speed.py [--repeats 15] [--precision float32 float64] [--shape member]

One thread, one solver (pin it with ``taskset -c 0``). Prints one JSON object with the best
member-cell updates/s over ``repeats`` runs of the workload's steps, per precision, with and
without the refailure bookkeeping, both from wall time and from the thread's CPU time
(``time.thread_time``: what a run costs on a core even when other processes share the
machine; on an idle machine the two agree). ``slumpwarp bench --device cpu`` takes the best
wall time of 3 runs of about 0.3 s, which moves by 20-50% when other processes load a
2-core machine; this script is for before/after comparisons of a kernel change: run it
once from a checkout of the old version (``PYTHONPATH=<old checkout>``) and once from the new.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time

import numpy as np
import warp as wp

import slumpwarp
from slumpwarp.bench.workloads import CELLS_PER_LOCK, STEPS_SIZES, steps_members
from slumpwarp.core.parameters import Numerics
from slumpwarp.core.rheology import Rheology
from slumpwarp.core.solver import SlumpSolver


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or platform.machine()


def time_steps(shape: str, precision: str, track_refailure: bool, repeats: int):
    """(best wall s, best thread CPU s) of one advance of the workload's steps."""
    n_members, n_cells, steps = STEPS_SIZES["cpu"]
    members, h0 = steps_members(n_members, n_cells)
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision, kernel_shape=shape,
                        steps_per_sync=steps)
    solver = SlumpSolver(members, numerics, "cpu", initial_depth=h0,
                         rheology=Rheology(track_refailure=track_refailure))
    solver.advance(steps)  # warm-up: compile and load
    wp.synchronize_device("cpu")
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        solver.advance(steps)
        wp.synchronize_device("cpu")
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
    if not np.all(solver.member_state.step.numpy() == (1 + repeats) * steps):
        raise RuntimeError("a member stopped during the throughput run")
    return min(walls), min(cpus)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--precision", nargs="+", default=["float32", "float64"])
    ap.add_argument("--shape", default="member", choices=["member", "cell", "cell_split"])
    args = ap.parse_args()
    n_members, n_cells, steps = STEPS_SIZES["cpu"]
    updates = n_members * n_cells * steps
    wall_rates, cpu_rates = {}, {}
    for precision in args.precision:
        for track in (True, False):
            wall, cpu = time_steps(args.shape, precision, track, args.repeats)
            key = precision + ("" if track else "-no-refailure-tracking")
            wall_rates[key] = updates / wall
            cpu_rates[key] = updates / cpu
    print(json.dumps({"cpu": cpu_model(), "slumpwarp": slumpwarp.__file__, "shape": args.shape,
                      "members": n_members, "cells": n_cells, "steps": steps, "repeats": args.repeats,
                      "member_cell_updates_per_s_wall": wall_rates,
                      "member_cell_updates_per_s_cpu_time": cpu_rates}, indent=1))


if __name__ == "__main__":
    main()
