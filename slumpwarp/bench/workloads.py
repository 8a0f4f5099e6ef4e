"""Benchmark workloads: how fast the solver is, and how close to the memory-bandwidth limit.

Workload "steps" (a): every member-cell of a (member, cell) grid is wet and
active (a resting film ahead of the lock) and the batch advances a fixed number
of Heun steps. Sizes: CUDA 4096 members x 2048 cells, 100 steps; CPU 128 x 1024,
40 steps (documented so numbers can be compared across runs).

Workload "fig4" (b): the ensembles/fig4.toml ensemble end to end (sampling,
solving, zarr writes) through the runner, in-process on one device.

Throughput is counted in member-cell updates per second: one update = one cell
advanced by one whole time step (both Heun stages, all launches).
"""

from __future__ import annotations

import logging
import os
import platform
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import warp as wp

from ..core.parameters import MemberParameters, Numerics, ParameterError
from ..core.rheology import Rheology
from ..core.solver import SlumpSolver, init_warp, resolve_device
from . import jax_baseline, numba_baseline, numpy_baseline

log = logging.getLogger(__name__)

STEPS_SIZES = {"cuda": (4096, 2048, 100), "cpu": (128, 1024, 40)}
CELLS_PER_LOCK = 64

# Words of global memory each member-cell update moves at least (reads + writes of
# the state, stage and flux arrays; neighbours assumed cached), per kernel shape.
# "cell"/"member": stage one reads h, q and writes h1, q1, drive (5); stage two reads
# h1, q1, h, q, drive and writes h, q (7); "lanes" the same (its stage state in lane rows).
# "cell_split" adds the two flux arrays, written and read back in each stage (23 in all).
WORDS_PER_UPDATE = {"cell": 12, "member": 12, "lanes": 12, "cell_split": 23}


@dataclass
class Measurement:
    name: str
    device: str
    precision: str
    workload: str
    member_cell_updates_per_s: float
    members_per_s: float
    wall_s: float
    bytes_per_update: float | None = None
    fraction_of_bandwidth_limit: float | None = None
    # the CPU run's NumPy baseline on the same workload (one core each)
    numpy_member_cell_updates_per_s: float | None = None
    speedup_vs_numpy_per_core: float | None = None
    extra: dict = field(default_factory=dict)


def steps_members(n_members: int, n_cells: int) -> tuple[MemberParameters, np.ndarray]:
    rng = np.random.default_rng(1)
    eps = rng.uniform(0.2, 0.5, n_members)  # t_s = 1.28/eps^2 > 5: no member arrests in the run
    members = MemberParameters(np.full(n_members, 0.1), eps ** 3 + 0.1, n_cells / CELLS_PER_LOCK, 1e9)
    x = (np.arange(n_cells) + 0.5) / CELLS_PER_LOCK
    return members, np.where(x < 1.0, 1.0, 0.05)  # a resting film keeps every cell active


def copy_bandwidth(device: str, n_bytes: int) -> float:
    """Device copy bandwidth in bytes/s (read + write counted)."""
    n = n_bytes // 4
    src = wp.zeros(n, dtype=wp.float32, device=device)
    dst = wp.zeros(n, dtype=wp.float32, device=device)
    wp.copy(dst, src)
    wp.synchronize_device(device)
    repeats = 20 if device.startswith("cuda") else 3
    t0 = time.perf_counter()
    for _ in range(repeats):
        wp.copy(dst, src)
    wp.synchronize_device(device)
    return 2.0 * n * 4 * repeats / (time.perf_counter() - t0)


def time_solver_steps(device: str, shape: str, precision: str, sizes, use_graph: bool = True,
                      threads: int = 1, repeats: int = 3,
                      track_refailure: bool = True) -> tuple[float, list[SlumpSolver]]:
    """Best wall time of ``steps`` steps of the steps workload over ``repeats`` runs (after a
    warm-up), and the solvers (which have then made (1 + repeats) * steps steps)."""
    n_members, n_cells, steps = sizes
    members, h0 = steps_members(n_members, n_cells)
    parts = np.array_split(np.arange(n_members), threads)
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision, kernel_shape=shape,
                        steps_per_sync=steps if use_graph else steps + 1)
    rheology = Rheology(track_refailure=track_refailure)
    solvers = [SlumpSolver(members.subset(p), numerics, device, initial_depth=h0, rheology=rheology)
               for p in parts]
    for s in solvers:
        s.advance(steps)  # warm-up: compile, load, record the graph
    wp.synchronize_device(device)

    def advance(s):
        s.advance(steps)

    walls = []
    for _ in range(repeats):  # the best of a few: other load on the machine only slows a run
        t0 = time.perf_counter()
        if threads == 1:
            advance(solvers[0])
        else:  # CPU launches release the GIL: one thread per slice of members
            pool = [threading.Thread(target=advance, args=(s,)) for s in solvers]
            for th in pool:
                th.start()
            for th in pool:
                th.join()
        wp.synchronize_device(device)
        walls.append(time.perf_counter() - t0)
    for s in solvers:
        if not np.all(s.member_state.step.numpy() == (1 + repeats) * steps):
            raise RuntimeError("a member stopped during the throughput run")
    return min(walls), solvers


def steps_workload(device: str, precisions=("float32", "float64"), shapes=None) -> list[Measurement]:
    kind = "cuda" if device.startswith("cuda") else "cpu"
    sizes = STEPS_SIZES[kind]
    n_members, n_cells, steps = sizes
    updates = n_members * n_cells * steps
    bandwidth = copy_bandwidth(device, 1 << 30 if kind == "cuda" else 1 << 27)
    shapes = shapes or (("cell", "cell_split", "member") if kind == "cuda" else ("member", "lanes", "cell"))
    out = []
    for precision in precisions:
        itemsize = 4 if precision == "float32" else 8
        # (shape, graph replay, threads, refailure bookkeeping)
        variants = [(s, True, 1, True) for s in shapes]
        if kind == "cuda":
            variants.append(("cell", False, 1, True))  # the same launches without graph replay
        else:
            variants.append(("member", True, 2, True))  # two threads, one slice each
        variants.append((shapes[0], True, 1, False))  # without the per-cell refailure arrays
        for shape, graph, threads, track in variants:
            wall, _ = time_solver_steps(device, shape, precision, sizes, use_graph=graph, threads=threads,
                                        track_refailure=track)
            rate = updates / wall
            name = (shape + ("" if graph or kind == "cpu" else "-no-graph")
                    + (f"-{threads}threads" if threads > 1 else "") + ("" if track else "-no-refailure-tracking"))
            bytes_per = WORDS_PER_UPDATE[shape] * itemsize
            out.append(Measurement(name=name, device=device, precision=precision, workload="steps",
                                   member_cell_updates_per_s=rate, members_per_s=n_members * steps / wall / steps,
                                   wall_s=wall, bytes_per_update=bytes_per,
                                   fraction_of_bandwidth_limit=rate * bytes_per / bandwidth,
                                   extra={"members": n_members, "cells": n_cells, "steps": steps,
                                          "copy_bandwidth_bytes_per_s": bandwidth}))
            log.info("%s %s %s: %.3g member-cell updates/s", device, precision, name, rate)
        if kind == "cuda" and jax_baseline.available():
            fastest = max(out[-len(variants):], key=lambda m: m.member_cell_updates_per_s)
            out.append(jax_measurement(device, precision, sizes, fastest))
        if kind == "cpu":
            serial = out[-len(variants)]  # the one-thread member shape, first of the variants
            serial.extra.update(numpy_comparison(precision, sizes, serial))
            serial.numpy_member_cell_updates_per_s = serial.extra["numpy_member_cell_updates_per_s"]
            serial.speedup_vs_numpy_per_core = serial.extra["speedup_vs_numpy_per_core"]
            if numba_baseline.available():
                serial.extra.update(numba_comparison(precision, sizes, serial))
                numba_rate = serial.extra["numba_member_cell_updates_per_s"]
                for m in out[-len(variants):]:  # the lane kernel against the same numba loop
                    if m.name == "lanes":
                        m.extra.update({"numba_member_cell_updates_per_s": numba_rate,
                                        "speedup_vs_numba_per_core": m.member_cell_updates_per_s / numba_rate})
    return out


def numba_comparison(precision: str, sizes, warp_measurement: Measurement) -> dict:
    """Time the numba loop on the same workload (one core, best of three after a compiling
    call) and check it is bitwise equal to the NumPy baseline on the first 16 members."""
    n_members, n_cells, steps = sizes
    members, h0 = steps_members(n_members, n_cells)
    dtype = np.float32 if precision == "float32" else np.float64
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision)
    h_start = np.broadcast_to(h0.astype(dtype), (n_members, n_cells)).copy()
    args = (members.gravity_term, members.friction_term, numerics.dx, numerics.cfl,
            dtype(numerics.dry_depth))
    k = min(16, n_members)
    h_nb, q_nb = h_start[:k].copy(), np.zeros_like(h_start[:k])
    numba_baseline.advance(h_nb, q_nb, args[0][:k], args[1][:k], *args[2:], steps)
    h_np, q_np = h_start[:k].copy(), np.zeros_like(h_start[:k])
    numpy_baseline.advance(h_np, q_np, args[0][:k], args[1][:k], *args[2:], steps)
    walls = []
    for _ in range(3):
        h, q = h_start.copy(), np.zeros_like(h_start)
        t0 = time.perf_counter()
        numba_baseline.advance(h, q, *args, steps)
        walls.append(time.perf_counter() - t0)
    rate = n_members * n_cells * steps / min(walls)
    return {"numba_member_cell_updates_per_s": rate,
            "speedup_vs_numba_per_core": warp_measurement.member_cell_updates_per_s / rate,
            "numba_equal_to_numpy": bool(np.array_equal(h_nb, h_np) and np.array_equal(q_nb, q_np))}


def numpy_comparison(precision: str, sizes, warp_measurement: Measurement) -> dict:
    """Time the NumPy baseline on the same workload (one core) and check it agrees."""
    n_members, n_cells, steps = sizes
    members, h0 = steps_members(n_members, n_cells)
    dtype = np.float32 if precision == "float32" else np.float64
    h = np.broadcast_to(h0.astype(dtype), (n_members, n_cells)).copy()
    q = np.zeros_like(h)
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision)
    t0 = time.perf_counter()
    numpy_baseline.advance(h, q, members.gravity_term, members.friction_term, numerics.dx, numerics.cfl,
                           dtype(numerics.dry_depth), steps)
    wall = time.perf_counter() - t0
    _, (solver,) = time_solver_steps("cpu", "member", precision, (n_members, n_cells, steps // 2),
                                     repeats=1)
    # the solver above made 2 * (steps // 2) steps: the same sequence of steps
    same = bool(np.array_equal(solver.h.numpy(), h) and np.array_equal(solver.q.numpy(), q)) \
        if steps % 2 == 0 else None
    max_diff = float(np.max(np.abs(solver.h.numpy() - h))) if steps % 2 == 0 else None
    rate = n_members * n_cells * steps / wall
    return {"numpy_member_cell_updates_per_s": rate,
            "speedup_vs_numpy_per_core": warp_measurement.member_cell_updates_per_s / rate,
            "numpy_equal_to_solver": same, "numpy_max_abs_depth_difference": max_diff}


def jax_measurement(device: str, precision: str, sizes, fastest: Measurement) -> Measurement:
    """The JAX baseline (GPU) on the steps workload, checked against the NumPy baseline on a
    slice of the members (the first 64, the same steps)."""
    n_members, n_cells, steps = sizes
    members, h0 = steps_members(n_members, n_cells)
    dtype = np.float32 if precision == "float32" else np.float64
    h_start = np.broadcast_to(h0.astype(dtype), (n_members, n_cells)).copy()
    numerics = Numerics(cells_per_lock=CELLS_PER_LOCK, precision=precision)
    args = (members.gravity_term, members.friction_term, numerics.dx, numerics.cfl,
            float(numerics.dry_depth), steps)
    wall, h_jax, _ = jax_baseline.time_advance(h_start, *args)
    k = min(64, n_members)
    h_np, q_np = h_start[:k].copy(), np.zeros_like(h_start[:k])
    numpy_baseline.advance(h_np, q_np, members.gravity_term[:k], members.friction_term[:k],
                           numerics.dx, numerics.cfl, dtype(numerics.dry_depth), steps)
    rate = n_members * n_cells * steps / wall
    return Measurement(name="jax-baseline", device=device, precision=precision, workload="steps",
                       member_cell_updates_per_s=rate, members_per_s=n_members / wall, wall_s=wall,
                       extra={"members": n_members, "cells": n_cells, "steps": steps,
                              "max_abs_depth_difference_to_numpy": float(np.max(np.abs(h_jax[:k] - h_np))),
                              "fastest_warp_variant": fastest.name,
                              "warp_speedup_vs_jax": fastest.member_cell_updates_per_s / rate})


#: the fig4 workload's ensemble: ensembles/fig4.toml of the package's repository, wherever
#: the command runs from
FIG4_ENSEMBLE = Path(__file__).resolve().parents[2] / "ensembles" / "fig4.toml"


def fig4_ensemble(ensemble: str | os.PathLike | None = None) -> Path:
    """The fig4 workload's ensemble file: ``ensemble`` (relative to the cwd) or FIG4_ENSEMBLE;
    ParameterError (one line) if it is not a file."""
    path = FIG4_ENSEMBLE if ensemble is None else Path(ensemble)
    if not path.is_file():
        given = "--ensemble" if ensemble is not None else "the fig4 workload's ensemble"
        raise ParameterError(f"{given} {str(path)!r} is not a file"
                             + ("" if ensemble is not None else
                                " (a checkout of the repository has it; name another with --ensemble PATH)"))
    return path


def check_fig4_members(members) -> None:
    """Refuse (ParameterError) a members count below 1 (None: the file's count)."""
    if members is None:
        return
    if isinstance(members, bool) or not isinstance(members, (int, np.integer)) or members < 1:
        raise ParameterError(f"--members {members} is outside the allowed range [1, inf)")


def fig4_workload(device: str, precision: str = "float32", members: int | None = None,
                  ensemble: str | os.PathLike | None = None) -> Measurement:
    """The Fig. 4 ensemble end to end (in-process, one device): sampling, solving, writing.
    ``ensemble``: its TOML file (default FIG4_ENSEMBLE); ``members``: about this many
    members instead of the file's (>= 1)."""
    from ..ensemble import load_spec  # the ensemble machinery is optional for the steps workload
    from ..ensemble.runner import run_ensemble

    check_fig4_members(members)
    spec = resized_spec(load_spec(fig4_ensemble(ensemble)), precision, members)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_ensemble(spec, Path(tmp) / "fig4.zarr", device=device, workers=0, progress="none")
        wall = time.perf_counter() - t0
    return Measurement(name="fig4-end-to-end", device=device, precision=precision, workload="fig4",
                       member_cell_updates_per_s=float("nan"), members_per_s=spec.n_members / wall,
                       wall_s=wall, extra={"members": spec.n_members, "status_counts": summary.status_counts})


def resized_spec(spec, precision: str, members: int | None):
    """The same ensemble at another precision and, optionally, with about ``members``
    members spread over its cases in proportion (a CPU-sized run of the GPU workload).

    Built from an edited copy of the file's text, not by replacing fields: a store records
    the text it was run from, and verifies its arrays against that text."""
    from ..ensemble.spec import parse_spec, spec_differences

    counts = [c.members for c in spec.cases]
    if members is not None:
        counts = [max(1, round(n * members / spec.n_members)) for n in counts]
    lines, table, case = [], "", -1
    for line in spec.text.splitlines():
        stripped = line.strip()
        if stripped.startswith("["):
            table = stripped.split("#")[0].strip()
            case += table == "[[case]]"
        key = stripped.split("=")[0].strip() if "=" in stripped else ""
        if key == "precision" and table == "[numerics]":
            line = f'precision = "{precision}"'
        elif key == "members" and table == "[[case]]":
            line = f"members = {counts[case]}"
        elif key == "members" and table == "":
            line = f"members = {sum(counts)}"
        lines.append(line)
    resized = parse_spec("\n".join(lines) + "\n", source=f"{spec.name} resized")
    if resized.numerics.numerics.precision != precision or [c.members for c in resized.cases] != counts:
        raise ValueError(f"could not resize the ensemble {spec.name!r} by editing its text "
                         f"(differences: {spec_differences(spec, resized)})")
    return resized


def host_description(device: str) -> str:
    init_warp()
    if device.startswith("cuda"):
        return wp.get_device(device).name
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def run(device: str = "auto", workload: str = "steps", precisions=("float32", "float64"),
        members: int | None = None, ensemble: str | os.PathLike | None = None) -> dict:
    """The workloads' measurements and the memory report. The fig4 workload's arguments
    (``members``, ``ensemble``) are checked before any workload runs."""
    if workload in ("fig4", "all"):
        check_fig4_members(members)
        ensemble = fig4_ensemble(ensemble)
    device = resolve_device(device)
    results = []
    if workload in ("steps", "all"):
        results += steps_workload(device, precisions)
    if workload in ("fig4", "all"):
        for precision in precisions:
            results.append(fig4_workload(device, precision, members, ensemble))
    return {"device": device, "card_or_cpu": host_description(device),
            "warp": wp.config.version, "variants": [asdict(m) for m in results],
            "memory": memory_report(device)}


def memory_report(device: str) -> dict:
    """Bytes per member for the two workloads' grids, and the batches that fit."""
    from ..core import memory

    out = {}
    for label, n_cells in (("steps_2048_cells", STEPS_SIZES["cuda"][1]), ("fig4_4157_cells", 4157)):
        for precision in ("float32", "float64"):
            per = memory.bytes_per_member(n_cells, precision)
            out[f"{label}_{precision}"] = {
                "bytes_per_member": per,
                "largest_batch_80GB": int(80e9 // per),
                "auto_batch_here": memory.max_batch_size(n_cells, precision, device)}
    return out
