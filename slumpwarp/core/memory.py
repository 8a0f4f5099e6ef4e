"""Device memory a batch needs, and the largest batch that fits.

The solver keeps, per member, five (cell,) state arrays (h, q and the Heun
stage's h, q and momentum impulse), two more flux arrays for the "cell_split"
kernel shape, the refailure bookkeeping (a state and a rest-start time per
cell, unless ``Rheology(track_refailure=False)``), an optional bed-friction
field, optional snapshot profiles (h and u at each requested time) and a few
dozen per-member scalars.
"""

from __future__ import annotations

import warp as wp

from .solver import init_warp, resolve_device

STATE_ARRAYS = 5
FLUX_ARRAYS = 2  # kernel shape "cell_split" only
PER_MEMBER_SCALARS = 40  # the Members struct, 4 or 8 bytes each (8 counted)


REFAILURE_BYTES_PER_CELL = 4 + 8  # cell state (int32) and rest start time (float64)
FRICTION_FIELD_BYTES_PER_CELL = 8  # a bed-friction field (float64), when one is used


def bytes_per_member(n_cells: int, precision: str = "float32", n_snapshots: int = 0,
                     kernel_shape: str = "cell", track_refailure: bool = True,
                     friction_field: bool = False) -> int:
    """Device bytes one member of a batch needs (``n_cells``: the batch's widest grid)."""
    itemsize = 4 if precision == "float32" else 8
    arrays = STATE_ARRAYS + (FLUX_ARRAYS if kernel_shape == "cell_split" else 0)
    per_cell = itemsize * (arrays + 2 * n_snapshots) + REFAILURE_BYTES_PER_CELL * track_refailure \
        + FRICTION_FIELD_BYTES_PER_CELL * friction_field
    return int(per_cell * n_cells + 8 * PER_MEMBER_SCALARS)


def free_device_bytes(device: str | None = None) -> int:
    init_warp()
    device = resolve_device(device)
    if device.startswith("cuda"):
        return int(wp.get_device(device).free_memory)
    import os

    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def max_batch_size(n_cells: int, precision: str = "float32", device: str | None = None,
                   fraction: float = 0.5, n_snapshots: int = 0, cap: int = 1 << 20) -> int:
    """Largest batch using at most ``fraction`` of the free device memory (at least 1)."""
    per = bytes_per_member(n_cells, precision, n_snapshots)
    return max(1, min(cap, int(fraction * free_device_bytes(device) // per)))
