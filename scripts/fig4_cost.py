"""What Fig. 4 costs on the CPU, and what bounds it (issue 26).

    python scripts/fig4_cost.py work [--every 256]     # member-cell updates of Fig. 4
    python scripts/fig4_cost.py rate                   # Warp vs numba, resting film vs moving cells
    python scripts/fig4_cost.py grid [--every 128]     # h_inf, runout and cost against the grid
    python scripts/fig4_cost.py start [--every 128]    # the same with the refined start

``work``: every K-th member of ensembles/fig4.toml (sampled as `slumpwarp run` samples it)
solved step by step, summing each step's active cells (kernels.active_cells: the wet end
plus the margin): the ensemble's member-cell updates, scaled to all members.
``rate``: member-cell updates per thread-CPU second of the member kernel, the lane kernel
(kernels.lanes) and the numba loop (slumpwarp.bench.numba_baseline, the same scheme) on the bench's steps workload (a
resting film ahead of a lock: most cells rest) and on the same layer with friction below
gravity (every cell moves), one core, best of 3, both precisions. ``grid``: the same
sampled members at 10/20/40/80 cells per lock: the relative differences of h_inf and
runout from 80 cells per lock, and the thread-CPU time of each grid.
``start``: the same sampled members at (cells/lock, Numerics.start_refinement) = (20, 1),
(20, 4), (20, 8), (40, 1), (40, 8), (80, 1) against (80, 8): h_inf, runout and runout_mass99
differences and thread-CPU time (the refined start's fine run included; best of two solves,
after a solve that loads the kernels).
Thread-CPU time (time.thread_time) rather than wall time: the machine is shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import warp as wp

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.kernels.codes import RUNNING, WET_MARGIN
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.ensemble.runner import solve_inputs
from slumpwarp.ensemble.sampling import sample_members
from slumpwarp.ensemble.spec import load_spec
from slumpwarp.ensemble.storage import input_values

FIG4 = Path(__file__).resolve().parents[1] / "ensembles" / "fig4.toml"


def sampled_members(every: int):
    """(spec, MemberParameters, solver keyword arguments) of every ``every``-th member."""
    spec = load_spec(FIG4)
    picked = np.arange(0, spec.n_members, every)
    inputs = input_values(spec, sample_members(spec, picked))
    solver_in = solve_inputs(spec, inputs, picked, t_max=spec.numerics.numerics.t_max)
    return spec, solver_in.members, solver_in.kwargs()


def work(every: int) -> None:
    spec, members, kwargs = sampled_members(every)
    solver = SlumpSolver(members, spec.numerics.numerics, "cpu", **kwargs)
    n_cells = solver.member_state.n_cells.numpy()
    updates = np.zeros(n_cells.size)
    steps = np.zeros(n_cells.size, dtype=np.int64)
    while True:
        running = solver.member_state.status.numpy() == RUNNING
        if not running.any():
            break
        active = np.minimum(n_cells, solver.member_state.wet_end.numpy() + WET_MARGIN)
        updates[running] += active[running]
        steps[running] += 1
        solver.advance(1)
    print(f"{n_cells.size} of {spec.n_members} members (every {every}th), "
          f"{spec.numerics.numerics.cells_per_lock} cells/lock, {spec.numerics.numerics.precision}")
    print(f"steps per member: mean {steps.mean():.0f}, max {steps.max()}")
    print(f"active cells per step: mean {(updates / steps).mean():.0f} (cells per member: mean "
          f"{n_cells.mean():.0f})")
    print(f"member-cell updates: {updates.sum():.3g} sampled, {updates.sum() * every:.3g} for "
          f"the ensemble")


def rate() -> None:
    from slumpwarp.bench import numba_baseline
    from slumpwarp.bench.workloads import CELLS_PER_LOCK

    n_members, n_cells, steps = 32, 1024, 200
    x = (np.arange(n_cells) + 0.5) / CELLS_PER_LOCK
    h0 = np.where(x < 1.0, 1.0, 0.05)
    print("| precision | workload | moving cells | member kernel | lane kernel | numba loop | "
          "member / numba | lanes / numba |")
    print("|---|---|---|---|---|---|---|---|")
    for precision in ("float64", "float32"):
        dtype = np.float64 if precision == "float64" else np.float32
        for label, friction in (("resting film (steps workload)", 0.2), ("every cell moving", 0.05)):
            members = MemberParameters(np.full(n_members, 0.1), np.full(n_members, friction),
                                       n_cells / CELLS_PER_LOCK, 1e9)
            rates = {}
            for shape in ("member", "lanes"):
                numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision,
                                    kernel_shape=shape, steps_per_sync=steps)
                solver = SlumpSolver(members, numerics, "cpu", initial_depth=h0)
                solver.advance(steps)  # compile, warm up
                wp.synchronize()
                best = np.inf
                for _ in range(3):
                    t0 = time.thread_time()
                    solver.advance(steps)
                    wp.synchronize()
                    best = min(best, time.thread_time() - t0)
                rates[shape] = n_members * n_cells * steps / best
            moving = float((solver.q.numpy() != 0).mean())
            args = (members.gravity_term, members.friction_term, numerics.dx, numerics.cfl,
                    dtype(numerics.dry_depth))
            h = np.broadcast_to(h0.astype(dtype), (n_members, n_cells)).copy()
            q = np.zeros_like(h)
            numba_baseline.advance(h, q, *args, steps)
            best_numba = np.inf
            for _ in range(3):
                t0 = time.thread_time()
                numba_baseline.advance(h, q, *args, steps)
                best_numba = min(best_numba, time.thread_time() - t0)
            numba_rate = n_members * n_cells * steps / best_numba
            print(f"| {precision} | {label} | {moving:.2f} | {rates['member']:.3g} | "
                  f"{rates['lanes']:.3g} | {numba_rate:.3g} | {rates['member'] / numba_rate:.2f} | "
                  f"{rates['lanes'] / numba_rate:.2f} |", flush=True)


def grid(every: int) -> None:
    spec, members, kwargs = sampled_members(every)
    results, seconds = {}, {}
    for cells in (10, 20, 40, 80):
        numerics = dataclasses.replace(spec.numerics.numerics, cells_per_lock=cells)
        t0 = time.thread_time()
        results[cells] = SlumpSolver(members, numerics, "cpu", **kwargs).run()
        seconds[cells] = time.thread_time() - t0
    print(f"{members.n_members} members (every {every}th of {FIG4.name}), "
          f"{spec.numerics.numerics.precision}, relative difference from 80 cells/lock:")
    print("| cells/lock | thread-CPU s | h_inf median / 90% / max | runout median / 90% / max |")
    print("|---|---|---|---|")
    finest = results[80]
    for cells in (10, 20, 40, 80):
        cols = []
        for name in ("h_inf", "runout"):
            a, b = np.asarray(getattr(results[cells], name)), np.asarray(getattr(finest, name))
            ok = np.isfinite(a) & np.isfinite(b) & (b != 0)
            d = np.abs(a[ok] / b[ok] - 1.0)
            cols.append(f"{np.median(d):.1e} / {np.quantile(d, 0.9):.1e} / {d.max():.1e}"
                        if cells != 80 else "–")
        print(f"| {cells} | {seconds[cells]:.2f} | {cols[0]} | {cols[1]} |")
    h_inf = np.asarray(finest.h_inf)
    print(f"spread of h_inf over these members (std / mean): {np.nanstd(h_inf) / np.nanmean(h_inf):.2f}")


START_GRIDS = ((20, 1), (20, 4), (20, 8), (40, 1), (40, 8), (80, 1), (80, 8))


def start(every: int) -> None:
    spec, members, kwargs = sampled_members(every)
    results, seconds, started = {}, {}, {}
    SlumpSolver(members, dataclasses.replace(spec.numerics.numerics, cells_per_lock=8,
                                             start_refinement=2), "cpu", **kwargs).run()
    for cells, r in START_GRIDS:  # (the kernels loaded above; the best of two solves)
        numerics = dataclasses.replace(spec.numerics.numerics, cells_per_lock=cells, start_refinement=r)
        seconds[cells, r] = np.inf
        for _ in range(2):
            t0 = time.thread_time()
            solver = SlumpSolver(members, numerics, "cpu", **kwargs)
            results[cells, r] = solver.run()
            seconds[cells, r] = min(seconds[cells, r], time.thread_time() - t0)
        started[cells, r] = int(solver.started.sum())
    finest = results[START_GRIDS[-1]]
    print(f"{members.n_members} members (every {every}th of {FIG4.name}), "
          f"{spec.numerics.numerics.precision}, relative difference from 80 cells/lock with the "
          "8x start:")
    print("| cells/lock | start_refinement | members started | thread-CPU s | h_inf median / 90% / max "
          "| runout median / 90% / max | runout_mass99 median / 90% / max |")
    print("|---|---|---|---|---|---|---|")
    for key in START_GRIDS:
        cols = []
        for name in ("h_inf", "runout", "runout_mass99"):
            a, b = np.asarray(getattr(results[key], name)), np.asarray(getattr(finest, name))
            ok = np.isfinite(a) & np.isfinite(b) & (b != 0)
            d = np.abs(a[ok] / b[ok] - 1.0)
            cols.append(f"{np.median(d):.1e} / {np.quantile(d, 0.9):.1e} / {d.max():.1e}"
                        if key != START_GRIDS[-1] else "–")
        print(f"| {key[0]} | {key[1]} | {started[key]} | {seconds[key]:.2f} | " + " | ".join(cols) + " |",
              flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("work", "rate", "grid", "start"))
    ap.add_argument("--every", type=int, default=None,
                    help="every K-th member of fig4.toml (default 256 for work, 128 for grid)")
    args = ap.parse_args(argv)
    if args.what == "work":
        work(args.every or 256)
    elif args.what == "rate":
        rate()
    elif args.what == "start":
        start(args.every or 128)
    else:
        grid(args.every or 128)


if __name__ == "__main__":
    main()
