"""Device memory a batch needs, and the largest batch that fits.

The solver keeps, per member, five (cell,) state arrays (h, q and the Heun
stage's h, q and momentum impulse), two more flux arrays for the "cell_split"
kernel shape, the refailure bookkeeping (a state and a rest-start time per
cell, unless ``Rheology(track_refailure=False)``), the causality times at resting/moving
faces (when and from what depth each cell began to move, and the step's copy), an optional bed-friction
field, the viscous step's rows (only with viscosity > 0: kernels/viscosity.py), optional
snapshot profiles (h and u at each requested time) and a few dozen per-member scalars.
"""

from __future__ import annotations

import warp as wp

from .parameters import ParameterError
from .kernels.structs import Members
from .solver import init_warp, resolve_device

STATE_ARRAYS = 5
FLUX_ARRAYS = 2  # kernel shape "cell_split" only
# the Members struct's per-member arrays (one value per member), 4 or 8 bytes each (8 counted)
PER_MEMBER_SCALARS = sum(1 for var in Members.vars.values() if getattr(var.type, "ndim", 0) == 1)


REFAILURE_BYTES_PER_CELL = 4 + 8  # cell state (int32) and rest start time (float64)
FRICTION_FIELD_BYTES_PER_CELL = 8  # a bed-friction field (float64), when one is used
CAUSALITY_BYTES_PER_CELL = 4 * 8  # Members.moving_since, start_depth, crossing_time, depth_before
VISCOUS_BYTES_PER_CELL = 7 * 8  # Members.viscous_work (kernels.viscosity.VISCOUS_ROWS float64), with nu > 0
# kernel shape "lanes" (the CPU's; kernels.lanes.lane_rows): its lane rows, per member and cell,
# of the stage state (h, q, drive), the step's state (h, q) and the disturbance's depth in the
# precision (and a bed field's), the crossing time, causality record (2) and rest start in
# float64, and the refailure state (int32)
LANE_ARRAYS = 6
LANE_BYTES_PER_CELL = 4 * 8 + 4


def bytes_per_member(n_cells: int, precision: str = "float32", n_snapshots: int = 0,
                     kernel_shape: str = "cell", track_refailure: bool = True,
                     friction_field: bool = False, viscous: bool = False) -> int:
    """Device bytes one member of a batch needs (``n_cells``: the batch's widest grid;
    ``viscous``: some member of the batch has viscosity > 0)."""
    itemsize = 4 if precision == "float32" else 8
    arrays = STATE_ARRAYS + (FLUX_ARRAYS if kernel_shape == "cell_split" else 0) \
        + ((LANE_ARRAYS + friction_field) if kernel_shape == "lanes" else 0)
    per_cell = itemsize * (arrays + 2 * n_snapshots) + REFAILURE_BYTES_PER_CELL * track_refailure \
        + FRICTION_FIELD_BYTES_PER_CELL * friction_field + CAUSALITY_BYTES_PER_CELL \
        + VISCOUS_BYTES_PER_CELL * viscous + LANE_BYTES_PER_CELL * (kernel_shape == "lanes")
    return int(per_cell * n_cells + 8 * PER_MEMBER_SCALARS)


def free_device_bytes(device: str | None = None) -> int:
    init_warp()
    device = resolve_device(device)
    if device.startswith("cuda"):
        return int(wp.get_device(device).free_memory)
    import os

    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def max_batch_size(n_cells: int, precision: str = "float32", device: str | None = None,
                   fraction: float = 0.5, n_snapshots: int = 0, cap: int = 1 << 20,
                   viscous: bool = False) -> int:
    """Largest batch using at most ``fraction`` of the free device memory (at least 1); on the
    CPU with the lane kernel's rows."""
    shape = "cell" if resolve_device(device).startswith("cuda") else "lanes"
    per = bytes_per_member(n_cells, precision, n_snapshots, kernel_shape=shape, viscous=viscous)
    return max(1, min(cap, int(fraction * free_device_bytes(device) // per)))


def host_bytes_per_member(n_cells: int, precision: str = "float32", n_snapshots: int = 0) -> int:
    """Host bytes one member of a solve needs: its initial state, grid and deposit copies
    (float64) and its snapshot profiles."""
    itemsize = 4 if precision == "float32" else 8
    return int(n_cells * (8 * HOST_ARRAYS_PER_CELL + 2 * itemsize * n_snapshots))


def max_task_members(n_cells: int, precision: str = "float32", device: str | None = None,
                     fraction: float = 0.5, n_snapshots: int = 0, n_workers: int = 1,
                     kernel_shape: str = "cell", cap: int = 1 << 20, viscous: bool = False) -> int:
    """Members one ensemble task may solve together (several batches at once, on CUDA): at
    most ``fraction`` of the device's free memory (as max_batch_size) and, with ``n_workers``
    tasks at a time on this host, their share of ``fraction`` of its available memory."""
    on_device = bytes_per_member(n_cells, precision, n_snapshots, kernel_shape, viscous=viscous)
    by_device = int(fraction * free_device_bytes(device) // on_device)
    by_host = int(fraction * available_host_bytes() / max(n_workers, 1)
                  // max(host_bytes_per_member(n_cells, precision, n_snapshots), 1))
    return max(1, min(cap, by_device, by_host))


# --------------------------------------------------------------------------- resource bounds
# (issue 19: a request that cannot fit is refused before anything is allocated)

HOST_ARRAYS_PER_CELL = 4  # host copies per member and cell: initial h and q, x, the deposit (float64)
WAVE_SPEED_BOUND = 2.0  # |u| + sqrt(h) of a dam-break lock, dimensionless: dt >= cfl dx / 2
MAX_CELL_STEPS = 1e14  # cell updates one solve may take (hours on a GPU, days on a CPU core)
MEMORY_FRACTION = 0.8  # of the memory available now


class ResourceError(ParameterError):
    """A request that cannot fit the memory, the disk or the work bound (exit status 2)."""


def gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB" if n < 2**60 else f"{n / 2**30:.3e} GiB"


def available_host_bytes() -> int:
    """Memory available to a new allocation (MemAvailable; free pages where /proc is absent)."""
    import os
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def solve_cells(members, numerics) -> "np.ndarray":
    """Cells of each member's grid, as the solver builds it (solver.build_initial_state)."""
    import numpy as np
    return np.maximum(np.rint(np.asarray(members.domain_length, dtype=float) * numerics.cells_per_lock),
                      numerics.cells_per_lock)


def check_solve_fits(members, numerics, device: str | None = None, n_snapshots: int = 0,
                     what: str = "this solve", viscous: bool = False) -> dict:
    """Refuse (ResourceError) a solve whose estimated memory exceeds MEMORY_FRACTION of what is
    available on the device (and on the host, for the host copies), or whose work bound
    (cells x time steps up to t_max at the fastest wave speed of a lock) exceeds MAX_CELL_STEPS.
    Returns the estimate. Nothing is allocated."""
    import numpy as np
    cells = solve_cells(members, numerics)
    n, n_max = int(cells.size), float(cells.max())
    per_cell = bytes_per_member(1, numerics.precision, n_snapshots, viscous=viscous) - 8 * PER_MEMBER_SCALARS
    device_bytes = n * (float(per_cell) * n_max + 8.0 * PER_MEMBER_SCALARS)
    itemsize = 4 if numerics.precision == "float32" else 8
    host_bytes = n * n_max * (8.0 * HOST_ARRAYS_PER_CELL + 2 * itemsize * n_snapshots)
    steps = np.asarray(members.t_max, dtype=float) * WAVE_SPEED_BOUND * numerics.cells_per_lock / numerics.cfl
    cell_steps = float(np.sum(cells * steps))
    on_cpu = not str(resolve_device(device)).startswith("cuda")
    host_limit = MEMORY_FRACTION * available_host_bytes()
    need_host = host_bytes + (device_bytes if on_cpu else 0.0)
    estimate = {"members": n, "cells_per_member": int(n_max), "device_bytes": device_bytes,
                "host_bytes": host_bytes, "cell_steps": cell_steps}
    if need_host > host_limit:
        raise ResourceError(f"{what} needs about {gib(need_host)} of memory ({n} member(s) x {int(n_max)} cells"
                            f"{f', {n_snapshots} snapshots' if n_snapshots else ''}); the limit is "
                            f"{gib(host_limit)} ({MEMORY_FRACTION:g} of the memory available now)")
    if not on_cpu:
        dev_limit = MEMORY_FRACTION * free_device_bytes(device)
        if device_bytes > dev_limit:
            raise ResourceError(f"{what} needs about {gib(device_bytes)} of device memory ({n} member(s) x "
                                f"{int(n_max)} cells); the limit is {gib(dev_limit)} ({MEMORY_FRACTION:g} "
                                f"of the device memory free now)")
    if cell_steps > MAX_CELL_STEPS:
        raise ResourceError(f"{what} may take up to {cell_steps:.2g} cell updates ({int(n_max)} cells x up to "
                            f"{float(steps.max()):.2g} time steps); the limit is {MAX_CELL_STEPS:.0e} "
                            f"(fewer --cells-per-lock, or a larger eps / smaller A)")
    return estimate
