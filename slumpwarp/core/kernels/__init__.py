"""Warp kernels over (member, cell): they index arrays and call the physics.

Scheme (per member, on its own time step): finite volumes, MUSCL (generalized minmod)
reconstruction of h and u, HLL fluxes (pressure-only flux between two resting
cells), Heun (SSP-RK2) in time, gravity as an explicit source and Coulomb
friction as a bounded impulse applied after each stage (exact arrest).

Modules, in the order they build on each other:

* ``codes`` -- integer codes (status, reason and friction law derived from the Python
  enums; cell states, events); ``structs`` -- ``Members`` and ``StepConstants``;
* ``boundaries`` -- the chute's ends: ghost cells of each boundary (wall, open, periodic,
  inflow), the mass flux a boundary prescribes, whether an inflow feeds a step;
* ``scheme`` -- cells with their ghosts, reconstruction, face fluxes, cell geometry, the stage
  updates;
* ``closures`` -- friction number per cell (laws, bed field, slip drops), collapse source;
* ``refailure``, ``bookkeeping`` -- per-cell records and, after a step, the member's
  clock, status and next dt;
* ``viscosity`` -- the viscous term (nu > 0): its implicit step with the friction, per member
  (a tridiagonal solve in an active-set iteration), called by the member shape at the end of
  stage two and launched by the cell shapes as ``viscous_step_kernel`` (only when some member
  has nu > 0);
* one module per launch shape, sharing every @wp.func above:

  * ``member``: ``advance_members_serial`` -- one thread per member looping over its cells
    and over many steps per launch (one sweep per stage with a sliding window of
    cells: every face flux computed once). The CPU's for what the lane kernel does not
    cover (see docs/toolchain.md and docs/performance.md).
  * ``lanes``: ``lane_kernel(precision)`` -- L members per thread in SIMD lanes (the CPU's
    default where ``lanes_supported``), the member shape's bits; built in a module of its own
    on first use (docs/performance.md, "The lane kernel").
  * ``cell``: ``fused_stage_one_kernel`` / ``fused_stage_two_kernel`` / ``finish_step_kernel``
    -- one thread per cell, each computing its own two interface fluxes; three launches a
    step, no host synchronisation, recordable in a CUDA graph. For CUDA.
  * ``cell_split``: ``interface_flux_kernel`` + ``stage_one_kernel`` / ``stage_two_kernel``
    -- the same with fluxes computed once per interface and stored; kept to measure what
    the fusion gains.

* ``overloads`` -- the explicit float32/float64 overloads of every kernel.

Per-member reductions (largest wave speed, largest |q|, last wet cell) use
atomic max/min, whose result does not depend on thread order, each skipped where
a plain read shows it cannot change the value (record_cell_update).

Every name of these modules is re-exported here: ``from slumpwarp.core import kernels;
kernels.X``. Warp builds one module per Python module that defines kernels: the three
launch shapes' and ``viscosity``'s, which ``load(device)`` builds (or loads from the kernel
cache) at once.
"""

from __future__ import annotations

import warp as wp

from . import cell, cell_split, member, viscosity
from .bookkeeping import (active_cells, advance_member_clock, blend_snapshot_cell,
                          fault_or_limit_status, finish_member_step, next_time_step,
                          record_cell_update, record_wall_arrest, reset_member_reductions,
                          rest_status, save_snapshot_start_cell, wall_cell_changed)
from .boundaries import (back_ghost, boundary_mass_flux, counts_outflow_at_end, end_ghost,
                         end_wall_ghost, has_wall, inflow_on, is_periodic, left_in_effect,
                         outflow_through_back, periodic_cell, wall_ghost)
from .causality import crossed_by, disturbance, record_motion_start, store_disturbance
from .cell import (cell_fluxes, cell_is_idle, finish_step_kernel, fused_stage_one_kernel,
                   fused_stage_two_kernel, snapshot_kernel, snapshot_start_kernel,
                   stage_one_cell, stage_two_cell)
from .cell_split import interface_flux_kernel, stage_one_kernel, stage_two_kernel
from .closures import (cell_at_rest, cell_friction_term, collapse_source, slip_drop,
                       stage_two_friction_term)
from .codes import (ARRESTED, BOUNDARY_INFLOW, BOUNDARY_OPEN, BOUNDARY_PERIODIC, BOUNDARY_WALL,
                    CELL_DEPOSITED, CELL_FLOWING, CELL_REMOBILISED, CELL_UNTOUCHED,
                    FAILED, LAW_COULOMB, LAW_HYSTERESIS, LAW_MU_I, LAW_POULIQUEN,
                    LAW_STATIC_DYNAMIC, LEFT_CHUTE, LIMIT_REACHED, MOVING_BEFORE_START,
                    NO_CELL, NO_EVENT, NOT_MOVING,
                    REASON_ALL_MASS_LEFT, REASON_NEGATIVE_DEPTH, REASON_NO_MASS_MOVING,
                    REASON_NONE, REASON_NOT_FINITE, REASON_PART_OF_MASS_LEFT, REASON_STEP_LIMIT,
                    REASON_TIME_LIMIT, REASON_VELOCITY_BLOWUP, REFAILURE_EVENT, RUNNING,
                    SLIP_VALUES, SURGE_EVENT, WET_MARGIN)
from .member import (advance_members_serial, lock_source, resting_prefix, serial_resting_prefix,
                     serial_stage_one, serial_stage_two, serial_step, slide_window, window_at)
from .overloads import overload_kernels
from .refailure import finish_refailure_step, record_refailure_cell
from .scheme import (cell_geometry, conservative_increments, face_flux, interface_flux,
                     load_cell, outlet_area, stage_one_update, stage_two_friction,
                     stage_two_impulses, stage_two_update)
from .structs import Members, StepConstants
from .viscosity import (VISCOUS_ITERATIONS, VISCOUS_ROWS, face_coefficient, store_viscous_cell,
                        viscous_cell_result, viscous_member, viscous_step_kernel, viscous_update)


LAUNCH_MODULES = (member, cell, cell_split, viscosity)


def load(device: str) -> None:
    """Build (or load) the launch shapes' kernel modules on ``device`` without launching any."""
    for module in LAUNCH_MODULES:
        wp.load_module(module, device=device)
