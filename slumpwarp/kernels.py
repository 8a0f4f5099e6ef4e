"""Warp kernels over (member, cell): they index arrays and call the physics.

Scheme (per member, on its own time step): finite volumes, MUSCL (minmod)
reconstruction of h and u, HLL fluxes (pressure-only flux between two resting
cells), Heun (SSP-RK2) in time, gravity as an explicit source and Coulomb
friction as a bounded impulse applied after each stage (exact arrest).

Two launch shapes share every @wp.func below:

* ``advance_members_serial`` -- one thread per member looping over its cells
  and over many steps per launch (fluxes carried from cell to cell). Fastest on
  the single-threaded CPU backend (see TOOLCHAIN.md, and docs/performance.md).
* ``fused_stage_one_kernel`` / ``fused_stage_two_kernel`` / ``finish_step_kernel``
  -- one thread per cell, each computing its own two interface fluxes (shape
  "cell"); three launches a step, no host synchronisation, recordable in a
  CUDA graph. For CUDA.
* ``interface_flux_kernel`` + ``stage_one_kernel`` / ``stage_two_kernel`` --
  the same with fluxes computed once per interface and stored (shape
  "cell_split"); kept to measure what the fusion gains.

Per-member reductions (largest wave speed, largest |q|, last wet cell) use
atomic max/min, whose result does not depend on thread order.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from .physics import (coulomb_friction, friction_threshold, gravity_impulse, hll_flux,
                      minmod, rest_flux, velocity, wave_speed)

# Member status codes (stored in the zarr store; see solver.Status).
RUNNING = wp.constant(0)
ARRESTED = wp.constant(1)
LEFT_CHUTE = wp.constant(2)
LIMIT_REACHED = wp.constant(3)
FAILED = wp.constant(4)
# Reasons (see solver.Reason).
REASON_NONE = wp.constant(0)
REASON_TIME_LIMIT = wp.constant(1)
REASON_STEP_LIMIT = wp.constant(2)
REASON_NOT_FINITE = wp.constant(3)
REASON_NEGATIVE_DEPTH = wp.constant(4)
REASON_VELOCITY_BLOWUP = wp.constant(5)
REASON_ALL_MASS_LEFT = wp.constant(6)

# Cells a step can wet beyond the last wet one: one per Heun stage (CFL < 1),
# plus the cell whose flux reads it.
WET_MARGIN = 3


@wp.struct
class Members:
    """Per-member parameters, clocks and bookkeeping; every array has shape (member,)."""

    gravity_term: wp.array(dtype=wp.float64)
    friction_term: wp.array(dtype=wp.float64)
    n_cells: wp.array(dtype=wp.int32)  # cells between the back wall and the chute end
    t_max: wp.array(dtype=wp.float64)
    lock_mass: wp.array(dtype=wp.float64)
    t: wp.array(dtype=wp.float64)
    dt: wp.array(dtype=wp.float64)
    step: wp.array(dtype=wp.int32)
    status: wp.array(dtype=wp.int32)
    reason: wp.array(dtype=wp.int32)
    wet_end: wp.array(dtype=wp.int32)  # index of the last cell deeper than h_dry
    mass_out: wp.array(dtype=wp.float64)  # mass that has left through the chute end
    outflow_step: wp.array(dtype=wp.float64)  # mass out this step (stage-one flux until stage two)
    next_snapshot: wp.array(dtype=wp.int32)  # index of the next snapshot time to land on
    landing: wp.array(dtype=wp.int32)  # 1 while the step in progress ends on a snapshot time
    snapshot_pending: wp.array(dtype=wp.int32)  # snapshot just landed on, or -1
    was_at_rest: wp.array(dtype=wp.int32)
    rest_since: wp.array(dtype=wp.float64)
    wall_moving: wp.array(dtype=wp.int32)
    wall_changed: wp.array(dtype=wp.int32)  # did the back-wall cell's h or q change this step
    t_wall_arrest: wp.array(dtype=wp.float64)
    t_stop: wp.array(dtype=wp.float64)
    # reductions over the cells of the step in progress
    speed_next: wp.array(dtype=wp.float64)
    q_abs_max: wp.array(dtype=wp.float64)
    h_min: wp.array(dtype=wp.float64)
    wet_next: wp.array(dtype=wp.int32)


@wp.struct
class StepConstants:
    """Scalars shared by all members of a solve (dimensionless)."""

    dx: wp.float64
    cfl: wp.float64
    h_dry: wp.float64
    max_steps: wp.int32
    velocity_blowup: wp.float64
    axisymmetric: wp.int32  # 0: planar slump; 1: radial slump over a horizontal plane (eq. 2.21)
    n_snapshots: wp.int32
    snapshot_times: wp.array(dtype=wp.float64)  # sorted, > 0


# --------------------------------------------------------------------------- grid functions


@wp.func
def load_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int):
    """(h, q) of cell i, ghost cells included: a reflecting wall at x = 0 (mirror
    image, velocity reversed) and an open chute end (copy, no inflow)."""
    if i < 0:
        j = -1 - i
        return h[m, j], -q[m, j]
    if i >= n:
        return h[m, n - 1], wp.max(q[m, n - 1], type(q[m, n - 1])(0.0))
    return h[m, i], q[m, i]


@wp.func
def interface_flux(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
                   h_dry: Any):
    """Numerical flux (mass, momentum) through interface i, between cells i-1 and i."""
    h_a, q_a = load_cell(h, q, m, i - 2, n)
    h_b, q_b = load_cell(h, q, m, i - 1, n)
    h_c, q_c = load_cell(h, q, m, i, n)
    h_d, q_d = load_cell(h, q, m, i + 1, n)
    u_a = velocity(h_a, q_a, h_dry)
    u_b = velocity(h_b, q_b, h_dry)
    u_c = velocity(h_c, q_c, h_dry)
    u_d = velocity(h_d, q_d, h_dry)
    half = type(h_a)(0.5)
    h_left = h_b + half * minmod(h_b - h_a, h_c - h_b)
    u_left = u_b + half * minmod(u_b - u_a, u_c - u_b)
    h_right = h_c - half * minmod(h_c - h_b, h_d - h_c)
    u_right = u_c - half * minmod(u_c - u_b, u_d - u_c)
    zero = type(h_a)(0.0)
    f_mass = zero
    f_mom = zero
    if q_b == zero and q_c == zero:
        f_mass, f_mom = rest_flux(h_b, h_c)
    else:
        f_mass, f_mom = hll_flux(h_left, u_left, h_right, u_right, h_dry)
    if i == 0:
        f_mass = zero  # the back wall: no mass crosses it, exactly
    return f_mass, f_mom


@wp.func
def cell_geometry(i: int, dx: Any, axisymmetric: int):
    """(area of the left face, area of the right face, cell volume / dx) of cell i.

    Planar: 1, 1, 1. Axisymmetric (r = x, per radian): r_{i-1/2}, r_{i+1/2}, r_i.
    The pressure acting on the face-area difference is the hoop source h^2/(2r),
    which is exactly zero in planar geometry."""
    one = type(dx)(1.0)
    if axisymmetric == 0:
        return one, one, one
    r_left = type(dx)(i) * dx
    return r_left, r_left + dx, r_left + type(dx)(0.5) * dx


@wp.func
def conservative_increments(h: Any, f_mass_left: Any, f_mom_left: Any, f_mass_right: Any,
                            f_mom_right: Any, dt: Any, dx: Any, i: int, axisymmetric: int):
    """(mass increment, frictionless momentum increment from fluxes and geometry) over dt."""
    area_left, area_right, volume = cell_geometry(i, dx, axisymmetric)
    ratio = dt / (dx * volume)
    d_mass = -ratio * (area_right * f_mass_right - area_left * f_mass_left)
    d_mom = -ratio * (area_right * f_mom_right - area_left * f_mom_left
                      - (area_right - area_left) * type(h)(0.5) * h * h)
    return d_mass, d_mom


@wp.func
def stage_one_update(h: Any, q: Any, f_mass_left: Any, f_mom_left: Any, f_mass_right: Any,
                     f_mom_right: Any, dt: Any, dx: Any, i: int, axisymmetric: int,
                     gravity_term: Any, friction_term: Any, h_dry: Any):
    """Forward-Euler stage: returns (h1, q1, drive), drive = the frictionless momentum impulse."""
    d_mass, d_mom = conservative_increments(h, f_mass_left, f_mom_left, f_mass_right, f_mom_right,
                                            dt, dx, i, axisymmetric)
    h_stage = h + d_mass
    drive = d_mom + gravity_impulse(h, gravity_term, dt)
    q_stage = coulomb_friction(q + drive, friction_threshold(h, friction_term, dt))
    if h_stage <= h_dry:
        q_stage = type(h)(0.0)
    return h_stage, q_stage, drive


@wp.func
def stage_two_update(h: Any, q: Any, h_stage: Any, drive_stage_one: Any, f_mass_left: Any,
                     f_mom_left: Any, f_mass_right: Any, f_mom_right: Any, dt: Any, dx: Any,
                     i: int, axisymmetric: int, gravity_term: Any, friction_term: Any, h_dry: Any):
    """Heun's second stage: the average of both stages' impulses, friction with the average depth."""
    half = type(h)(0.5)
    d_mass, d_mom = conservative_increments(h_stage, f_mass_left, f_mom_left, f_mass_right,
                                            f_mom_right, dt, dx, i, axisymmetric)
    h_new = half * (h + h_stage + d_mass)
    drive = d_mom + gravity_impulse(h_stage, gravity_term, dt)
    q_new = coulomb_friction(q + half * (drive_stage_one + drive),
                             friction_threshold(half * (h + h_stage), friction_term, dt))
    if h_new <= h_dry:
        q_new = type(h)(0.0)
    return h_new, q_new


@wp.func
def outlet_area(n: int, dx: Any, axisymmetric: int):
    area_left, area_right, volume = cell_geometry(n - 1, dx, axisymmetric)
    return area_right


@wp.func
def wall_cell_changed(h_old: Any, h_new: Any, q_new: Any):
    if h_new != h_old or q_new != type(h_new)(0.0):
        return 1
    return 0


@wp.func
def active_cells(members: Members, m: int):
    """Cells this step can change: up to WET_MARGIN beyond the last wet cell."""
    return wp.min(members.n_cells[m], members.wet_end[m] + WET_MARGIN)


@wp.func
def finish_member_step(members: Members, m: int, c: StepConstants):
    """After a step: advance the clock, classify the member, choose its next dt."""
    dt = members.dt[m]
    t = members.t[m] + dt
    members.snapshot_pending[m] = -1
    if members.landing[m] == 1:
        # the step was shortened to land on a snapshot time: land exactly on it
        k = members.next_snapshot[m]
        t = c.snapshot_times[k]
        members.snapshot_pending[m] = k
        members.next_snapshot[m] = k + 1
        members.landing[m] = 0
    members.t[m] = t
    step = members.step[m] + 1
    members.step[m] = step
    speed = members.speed_next[m]
    members.mass_out[m] = members.mass_out[m] + members.outflow_step[m]
    status = RUNNING
    reason = REASON_NONE
    # Wall: the end of the last step in which the back-wall cell changed. Its
    # velocity alone is not enough: a cell with q = 0 still drains into a moving
    # neighbour, so the wall depth is final only once h stops changing too.
    zero = wp.float64(0.0)
    if members.wall_changed[m] == 1:
        members.wall_moving[m] = 1
    elif members.wall_moving[m] == 1:
        members.wall_moving[m] = 0
        members.t_wall_arrest[m] = t
    # A step that starts and ends with every cell exactly at rest leaves the
    # state unchanged (no mass moves between resting cells): arrested for good.
    if members.q_abs_max[m] == zero:
        if members.was_at_rest[m] == 1:
            status = ARRESTED
            members.t_stop[m] = members.rest_since[m]
        else:
            members.rest_since[m] = t
        members.was_at_rest[m] = 1
    else:
        members.was_at_rest[m] = 0
    if not wp.isfinite(speed) or not wp.isfinite(members.h_min[m]):
        status = FAILED
        reason = REASON_NOT_FINITE
    elif members.h_min[m] < -c.h_dry:
        status = FAILED
        reason = REASON_NEGATIVE_DEPTH
    elif speed > c.velocity_blowup:
        status = FAILED
        reason = REASON_VELOCITY_BLOWUP
    elif status == RUNNING:
        if members.mass_out[m] >= members.lock_mass[m] * wp.float64(1.0 - 1.0e-9):
            status = LEFT_CHUTE
            reason = REASON_ALL_MASS_LEFT
            members.t_stop[m] = t
        elif t >= members.t_max[m] * wp.float64(1.0 - 1.0e-12):
            status = LIMIT_REACHED
            reason = REASON_TIME_LIMIT
        elif step >= c.max_steps:
            status = LIMIT_REACHED
            reason = REASON_STEP_LIMIT
    members.status[m] = status
    members.reason[m] = reason
    members.wet_end[m] = members.wet_next[m]
    dt_next = wp.min(c.cfl * c.dx / wp.max(speed, wp.float64(1.0e-30)), members.t_max[m] - t)
    k = members.next_snapshot[m]
    if k < c.n_snapshots:
        if t + dt_next >= c.snapshot_times[k]:
            dt_next = c.snapshot_times[k] - t
            members.landing[m] = 1
    members.dt[m] = dt_next
    members.speed_next[m] = zero
    members.q_abs_max[m] = zero
    members.h_min[m] = zero
    members.wet_next[m] = 0
    members.outflow_step[m] = zero


@wp.func
def record_cell_update(members: Members, m: int, i: int, n: int, h_old: Any, h_new: Any,
                       q_new: Any, h_dry: Any, outflow_step: Any):
    """Per-member reductions of a stage-two cell update (order-independent atomics).
    ``outflow_step``: the mass that left through the chute end this step (last cell only)."""
    wp.atomic_max(members.speed_next, m, wp.float64(wave_speed(h_new, q_new, h_dry)))
    wp.atomic_max(members.q_abs_max, m, wp.float64(wp.abs(q_new)))
    if h_new < type(h_new)(0.0) or not wp.isfinite(h_new):
        wp.atomic_min(members.h_min, m, wp.float64(h_new))
    if h_new > h_dry:
        wp.atomic_max(members.wet_next, m, i)
    if i == 0:
        members.wall_changed[m] = wall_cell_changed(h_old, h_new, q_new)
    if i == n - 1:
        members.outflow_step[m] = wp.float64(outflow_step)  # one thread per member: no race


@wp.func
def copy_snapshot_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                       snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                       members: Members, m: int, i: int):
    k = members.snapshot_pending[m]
    if k >= 0 and i < members.n_cells[m]:
        snapshot_h[m, k, i] = h[m, i]
        snapshot_q[m, k, i] = q[m, i]


# --------------------------------------------------------------------------- one thread per member


@wp.kernel(enable_backward=False)
def advance_members_serial(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any),
                           snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                           members: Members, c: StepConstants, n_steps: int):
    """Up to n_steps Heun steps of one member (thread = member); stops with the member.
    Each interface flux is computed once and carried to the next cell."""
    m = wp.tid()
    zero = h[m, 0] - h[m, 0]
    half = type(zero)(0.5)
    h_dry = type(zero)(c.h_dry)
    dx = type(zero)(c.dx)
    gravity_term = type(zero)(members.gravity_term[m])
    friction_term = type(zero)(members.friction_term[m])
    n = members.n_cells[m]
    for _step in range(n_steps):
        if members.status[m] != RUNNING:
            break
        dt = type(zero)(members.dt[m])
        n_active = active_cells(members, m)
        f_mass_left, f_mom_left = interface_flux(h, q, m, 0, n, h_dry)
        outflow = zero
        for i in range(n_active):
            f_mass_right, f_mom_right = interface_flux(h, q, m, i + 1, n, h_dry)
            h1, q1, drive = stage_one_update(h[m, i], q[m, i], f_mass_left, f_mom_left,
                                             f_mass_right, f_mom_right, dt, dx, i, c.axisymmetric,
                                             gravity_term, friction_term, h_dry)
            h_stage[m, i] = h1
            q_stage[m, i] = q1
            drive_stage[m, i] = drive
            f_mass_left = f_mass_right
            f_mom_left = f_mom_right
            if i == n - 1:
                outflow = f_mass_right
        f_mass_left, f_mom_left = interface_flux(h_stage, q_stage, m, 0, n, h_dry)
        for i in range(n_active):
            f_mass_right, f_mom_right = interface_flux(h_stage, q_stage, m, i + 1, n, h_dry)
            h_new, q_new = stage_two_update(h[m, i], q[m, i], h_stage[m, i], drive_stage[m, i],
                                            f_mass_left, f_mom_left, f_mass_right, f_mom_right,
                                            dt, dx, i, c.axisymmetric, gravity_term,
                                            friction_term, h_dry)
            if i == n - 1:
                outflow = half * dt * (outflow + f_mass_right) * outlet_area(n, dx, c.axisymmetric)
            record_cell_update(members, m, i, n, h[m, i], h_new, q_new, h_dry, outflow)
            h[m, i] = h_new
            q[m, i] = q_new
            f_mass_left = f_mass_right
            f_mom_left = f_mom_right
        finish_member_step(members, m, c)
        if members.snapshot_pending[m] >= 0:
            for i in range(n):
                copy_snapshot_cell(h, q, snapshot_h, snapshot_q, members, m, i)


# --------------------------------------------------------------------------- one thread per cell


@wp.func
def cell_is_idle(members: Members, m: int, i: int):
    return members.status[m] != RUNNING or i >= active_cells(members, m)


@wp.func
def stage_one_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                   h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                   drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                   m: int, i: int, f_mass_left: Any, f_mom_left: Any, f_mass_right: Any,
                   f_mom_right: Any):
    zero = h[m, i] - h[m, i]
    h1, q1, drive = stage_one_update(h[m, i], q[m, i], f_mass_left, f_mom_left, f_mass_right,
                                     f_mom_right, type(zero)(members.dt[m]), type(zero)(c.dx), i,
                                     c.axisymmetric, type(zero)(members.gravity_term[m]),
                                     type(zero)(members.friction_term[m]), type(zero)(c.h_dry))
    h_stage[m, i] = h1
    q_stage[m, i] = q1
    drive_stage[m, i] = drive
    if i == members.n_cells[m] - 1:
        members.outflow_step[m] = wp.float64(f_mass_right)  # completed in stage two


@wp.func
def stage_two_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                   h_stage: wp.array2d(dtype=Any), drive_stage: wp.array2d(dtype=Any),
                   members: Members, c: StepConstants, m: int, i: int, f_mass_left: Any,
                   f_mom_left: Any, f_mass_right: Any, f_mom_right: Any):
    """Writes h, q of its own cell only (neighbours come from the stage arrays): safe in place."""
    zero = h[m, i] - h[m, i]
    h_dry = type(zero)(c.h_dry)
    dx = type(zero)(c.dx)
    dt = type(zero)(members.dt[m])
    n = members.n_cells[m]
    h_new, q_new = stage_two_update(h[m, i], q[m, i], h_stage[m, i], drive_stage[m, i],
                                    f_mass_left, f_mom_left, f_mass_right, f_mom_right, dt, dx, i,
                                    c.axisymmetric, type(zero)(members.gravity_term[m]),
                                    type(zero)(members.friction_term[m]), h_dry)
    outflow = zero
    if i == n - 1:
        outflow = type(zero)(0.5) * dt * (type(zero)(members.outflow_step[m]) + f_mass_right) \
            * outlet_area(n, dx, c.axisymmetric)
    record_cell_update(members, m, i, n, h[m, i], h_new, q_new, h_dry, outflow)
    h[m, i] = h_new
    q[m, i] = q_new


@wp.kernel(enable_backward=False)
def fused_stage_one_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    """Stage one, each cell computing its own two interface fluxes (every interface is
    computed twice, by its two cells): no flux arrays in global memory."""
    m, i = wp.tid()
    if cell_is_idle(members, m, i):
        return
    h_dry = type(h[m, i])(c.h_dry)
    n = members.n_cells[m]
    f_mass_left, f_mom_left = interface_flux(h, q, m, i, n, h_dry)
    f_mass_right, f_mom_right = interface_flux(h, q, m, i + 1, n, h_dry)
    stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass_left, f_mom_left, f_mass_right, f_mom_right)


@wp.kernel(enable_backward=False)
def fused_stage_two_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, m, i):
        return
    h_dry = type(h[m, i])(c.h_dry)
    n = members.n_cells[m]
    f_mass_left, f_mom_left = interface_flux(h_stage, q_stage, m, i, n, h_dry)
    f_mass_right, f_mom_right = interface_flux(h_stage, q_stage, m, i + 1, n, h_dry)
    stage_two_cell(h, q, h_stage, drive_stage, members, c, m, i,
                   f_mass_left, f_mom_left, f_mass_right, f_mom_right)


@wp.kernel(enable_backward=False)
def interface_flux_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                          f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                          members: Members, c: StepConstants):
    """Shape "cell_split": fluxes through every interface 0..n_active, stored."""
    m, i = wp.tid()
    if members.status[m] != RUNNING or i > active_cells(members, m):
        return
    fm, fq = interface_flux(h, q, m, i, members.n_cells[m], type(h[m, 0])(c.h_dry))
    f_mass[m, i] = fm
    f_mom[m, i] = fq


@wp.kernel(enable_backward=False)
def stage_one_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, m, i):
        return
    stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass[m, i], f_mom[m, i], f_mass[m, i + 1], f_mom[m, i + 1])


@wp.kernel(enable_backward=False)
def stage_two_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), drive_stage: wp.array2d(dtype=Any),
                     f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                     members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, m, i):
        return
    stage_two_cell(h, q, h_stage, drive_stage, members, c, m, i,
                   f_mass[m, i], f_mom[m, i], f_mass[m, i + 1], f_mom[m, i + 1])


@wp.kernel(enable_backward=False)
def finish_step_kernel(members: Members, c: StepConstants):
    m = wp.tid()
    if members.status[m] != RUNNING:
        return
    finish_member_step(members, m, c)


@wp.kernel(enable_backward=False)
def snapshot_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                    snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                    members: Members):
    """Copy the profiles of members that have just landed on a snapshot time."""
    m, i = wp.tid()
    copy_snapshot_cell(h, q, snapshot_h, snapshot_q, members, m, i)


def overload_kernels() -> None:
    """Explicit float32/float64 overloads: a launch with mixed dtypes would otherwise
    create an implicit overload that fails to build and breaks the whole module."""
    for dtype in (wp.float32, wp.float64):
        a2, a3 = wp.array2d(dtype=dtype), wp.array3d(dtype=dtype)
        wp.overload(advance_members_serial, {"h": a2, "q": a2, "h_stage": a2, "q_stage": a2,
                                             "drive_stage": a2, "snapshot_h": a3, "snapshot_q": a3,
                                             "members": Members, "c": StepConstants, "n_steps": int})
        for fused in (fused_stage_one_kernel, fused_stage_two_kernel):
            wp.overload(fused, {"h": a2, "q": a2, "h_stage": a2, "q_stage": a2,
                                "drive_stage": a2, "members": Members, "c": StepConstants})
        wp.overload(interface_flux_kernel, {"h": a2, "q": a2, "f_mass": a2, "f_mom": a2,
                                            "members": Members, "c": StepConstants})
        wp.overload(stage_one_kernel, {"h": a2, "q": a2, "f_mass": a2, "f_mom": a2,
                                       "h_stage": a2, "q_stage": a2, "drive_stage": a2,
                                       "members": Members, "c": StepConstants})
        wp.overload(stage_two_kernel, {"h": a2, "q": a2, "h_stage": a2, "drive_stage": a2,
                                       "f_mass": a2, "f_mom": a2, "members": Members,
                                       "c": StepConstants})
        wp.overload(snapshot_kernel, {"h": a2, "q": a2, "snapshot_h": a3, "snapshot_q": a3,
                                      "members": Members})


overload_kernels()
