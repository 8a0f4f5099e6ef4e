"""Launch shape "member": one thread per member looping over its cells and over many steps
per launch (``advance_members_serial``), the CPU default.

A step (``serial_step``) first takes the resting prefix at the back wall (``resting_prefix``:
the cells whose stencil, two cells each side, rests at the step's start) in one pass for both
stages (``serial_resting_prefix``: every face there is the pressure-only flux between resting
cells, the same in both stages), then makes each Heun stage one sweep over the cells after it
with a sliding window in local variables (``window_at``, ``slide_window``, shared by both
stages): every cell is loaded, its velocity, one-sided differences and limited slopes
computed, and every interface flux computed once (the operations of scheme.interface_flux, in
its order: bitwise equal to the "cell" shapes). Causality (kernels.causality) is evaluated
only at faces between a resting and a moving cell (``face_disturbances``), from the step's
start state; nothing is stored between the stages. Planar and axisymmetric members get
their own loops (the geometry a literal: its division per cell becomes one per sweep). A
viscous member (kernels.viscosity, nu > 0) has no resting prefix: its stage two
(``viscous_stage_two``, one out-of-line copy for both geometries) stores each cell's h*, p
and T in the sweep, takes the viscous step with the friction after it, and then records and
writes every cell (``finish_cell``, as the inviscid sweep does).

Measured per change in docs/performance.md (issue 26)."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import limited_slope, rest_flux, velocity
from .bookkeeping import (active_cells, blend_snapshot_cell, finish_member_step, fold_resting_speed,
                          reduce_cell,
                          save_snapshot_start_cell, store_member_reductions,
                          wall_cell_changed)
from .refailure import refailure_cell, store_refailure_reductions
from .closures import cell_at_rest, cell_friction_term, collapse_source, stage_two_friction_term
from .boundaries import (boundary_mass_flux, counts_outflow_at_end, is_periodic, left_in_effect,
                         outflow_through_back)
from .causality import (crossed_by, disturbance, record_motion_start_in_sweep,
                        start_disturbance)
from .codes import (BOUNDARY_OPEN, BOUNDARY_WALL, LAW_COULOMB, MOVING_BEFORE_START, NOT_MOVING,
                    RUNNING)
from .scheme import (face_flux, load_cell, outlet_area, stage_one_update, stage_two_friction,
                     stage_two_impulses, stage_two_update)
from .structs import Members, StepConstants
from .viscosity import store_viscous_cell, viscous_cell_result, viscous_member, viscous_update


@wp.func
def face_disturbances(members: Members, c: StepConstants, m: int, i: int, n: int,
                      h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), h_b: Any, q_b: Any,
                      h_c: Any, q_c: Any, h_dry: Any, beta: Any, t_end: wp.float64, stage: int,
                      crossing_wrap: wp.float64, before_wrap: Any):
    """face_flux's causality arguments for the face between cells i - 1 (b) and i (c), whose
    values in the sweep's window are (h_b, q_b), (h_c, q_c): (crossed_b, crossed_c,
    before_b, before_c) from each cell's disturbance at the step's start
    (causality.disturbance: in stage one the window is that state; in stage two it is
    stage one's, and the start state is still in (h, q): causality.start_disturbance).

    Computed only where exactly one of the two cells has q = 0: face_flux reads them only in
    resting_face_flux (one cell at rest, the other moving); elsewhere it ignores them, and
    this returns (crossed, the window's depth). No cell's disturbance is stored between the
    stages, and a moving cell's crossing time (a square root and two divisions) is computed
    only beside a resting or dry one."""
    zero = type(h_b)(0.0)
    crossed_b = int(1)
    crossed_c = int(1)
    before_b = h_b
    before_c = h_c
    one_rests = q_c != zero
    if q_b != zero:
        one_rests = q_c == zero
    if one_rests:
        dx = c.dx
        x_b = MOVING_BEFORE_START
        x_c = MOVING_BEFORE_START
        if stage == 1:
            x_b, before_b = disturbance(members, c, m, i - 1, n, h_b, q_b, dx, h_dry, beta, 1)
            x_c, before_c = disturbance(members, c, m, i, n, h_c, q_c, dx, h_dry, beta, 1)
        else:
            x_b, before_b = start_disturbance(members, c, m, i - 1, n, h, q, h_b, dx, h_dry, beta,
                                              crossing_wrap, before_wrap)
            x_c, before_c = start_disturbance(members, c, m, i, n, h, q, h_c, dx, h_dry, beta,
                                              crossing_wrap, before_wrap)
        crossed_b = crossed_by(x_b, t_end)
        crossed_c = crossed_by(x_c, t_end)
    return crossed_b, crossed_c, before_b, before_c


@wp.func
def window_slopes(h_a: Any, q_a: Any, h_b: Any, q_b: Any, h_c: Any, q_c: Any, h_d: Any, q_d: Any,
                  h_dry: Any, theta: Any):
    """The start of a sweep's window from cells a, b, c, d (i0 - 2 ... i0 + 1): the velocities
    of b, c and d, the differences d - c, and the limited slopes of b and c."""
    u_a = velocity(h_a, q_a, h_dry)
    u_b = velocity(h_b, q_b, h_dry)
    u_c = velocity(h_c, q_c, h_dry)
    u_d = velocity(h_d, q_d, h_dry)
    dh_bc = h_c - h_b
    du_bc = u_c - u_b
    dh_cd = h_d - h_c
    du_cd = u_d - u_c
    return (u_b, u_c, u_d, dh_cd, du_cd, limited_slope(h_b - h_a, dh_bc, theta),
            limited_slope(u_b - u_a, du_bc, theta), limited_slope(dh_bc, dh_cd, theta),
            limited_slope(du_bc, du_cd, theta))


@wp.func
def window_at(h_w: wp.array2d(dtype=Any), q_w: wp.array2d(dtype=Any),
              h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i0: int, n: int,
              h_dry: Any, beta: Any, theta: Any, c: StepConstants, left: int, members: Members,
              t_end: wp.float64, stage: int, crossing_wrap: wp.float64, before_wrap: Any):
    """The sliding window of a sweep over the state (h_w, q_w) that starts at cell i0 ((h, q):
    the step's start state, the same arrays in stage one): cells i0 (c) and i0 + 1 (d) with
    their velocities, cell i0's limited slopes, the differences d - c, the flux through the
    face between i0 - 1 and i0 (the same operations as interface_flux at i0, the boundary's
    mass flux included; ghosts behind x = 0 for i0 < 2). A sweep from any i0 computes the same
    values as one from 0 that has reached i0."""
    h_a, q_a = load_cell(h_w, q_w, m, i0 - 2, n, h_dry, c, left)
    h_b, q_b = load_cell(h_w, q_w, m, i0 - 1, n, h_dry, c, left)
    h_c, q_c = load_cell(h_w, q_w, m, i0, n, h_dry, c, left)
    h_d, q_d = load_cell(h_w, q_w, m, i0 + 1, n, h_dry, c, left)
    u_b, u_c, u_d, dh_cd, du_cd, s_h_b, s_u_b, s_h_c, s_u_c = window_slopes(
        h_a, q_a, h_b, q_b, h_c, q_c, h_d, q_d, h_dry, theta)
    crossed_b, crossed_c, before_b, before_c = face_disturbances(
        members, c, m, i0, n, h, q, h_b, q_b, h_c, q_c, h_dry, beta, t_end, stage, crossing_wrap,
        before_wrap)
    f_mass_back, f_mom_b, f_mom_c = face_flux(h_b, q_b, h_c, q_c, u_b, u_c, s_h_b, s_u_b, s_h_c,
                                              s_u_c, h_dry, beta, crossed_b, crossed_c, before_b,
                                              before_c)
    return (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd,
            boundary_mass_flux(f_mass_back, i0, n, c, left), f_mom_c)


@wp.func
def slide_window(h_w: wp.array2d(dtype=Any), q_w: wp.array2d(dtype=Any),
                 h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
                 h_dry: Any, beta: Any, theta: Any, c: StepConstants, left: int,
                 members: Members, t_end: wp.float64, stage: int, crossing_wrap: wp.float64,
                 before_wrap: Any, h_c: Any, q_c: Any, u_c: Any, s_h_c: Any, s_u_c: Any,
                 h_d: Any, q_d: Any, u_d: Any, dh_cd: Any, du_cd: Any):
    """One cell of a sweep over (h_w, q_w). The window holds cell i (c: values, velocity,
    limited slopes) and i + 1 (d: values, velocity, differences d - c); this loads i + 2 (e),
    completes d's slopes and returns the flux through the face between c and d (mass,
    momentum felt by c, by d), then the window moved on by one cell (d and e in the places
    of c and d)."""
    h_e, q_e = load_cell(h_w, q_w, m, i + 2, n, h_dry, c, left)
    u_e = velocity(h_e, q_e, h_dry)
    dh_de = h_e - h_d
    du_de = u_e - u_d
    s_h_d = limited_slope(dh_cd, dh_de, theta)
    s_u_d = limited_slope(du_cd, du_de, theta)
    crossed_c, crossed_d, before_c, before_d = face_disturbances(
        members, c, m, i + 1, n, h, q, h_c, q_c, h_d, q_d, h_dry, beta, t_end, stage,
        crossing_wrap, before_wrap)
    f_mass, f_mom_c, f_mom_d = face_flux(h_c, q_c, h_d, q_d, u_c, u_d, s_h_c, s_u_c, s_h_d,
                                         s_u_d, h_dry, beta, crossed_c, crossed_d, before_c,
                                         before_d)
    return (boundary_mass_flux(f_mass, i + 1, n, c, left), f_mom_c, f_mom_d, h_d, q_d, u_d,
            s_h_d, s_u_d, h_e, q_e, u_e, dh_de, du_de)


@wp.func
def lock_source(c: StepConstants, i: int, source_lock: Any):
    """The collapse source of cell i: the lock's (the same for each of its cells), else 0."""
    if i < c.collapse_cells:
        return source_lock
    return type(source_lock)(0.0)


@wp.func
def sweep_scalars(members: Members, c: StepConstants, m: int, dt: Any):
    """(h_dry, shape factor, limiter theta, gravity term) of member m in the sweep's precision."""
    return (type(dt)(c.h_dry), type(dt)(c.shape_factor), type(dt)(c.limiter_theta),
            type(dt)(members.gravity_term[m]))


@wp.func
def stage_one_friction_number(members: Members, c: StepConstants, m: int, i: int, h: Any, q: Any,
                       t: wp.float64, h_dry: Any, uniform_friction: int, friction_member: Any):
    """Stage one's friction number of cell i in the step-start state (h, q)."""
    if uniform_friction == 0:
        return cell_friction_term(members, c, m, i, h, q, cell_at_rest(h, q, h_dry), t, h_dry)
    return friction_member


@wp.func
def stage_two_friction_number(members: Members, c: StepConstants, m: int, i: int, h: Any, q: Any,
                       h_stage: Any, q_stage: Any, t: wp.float64, h_dry: Any,
                       uniform_friction: int, friction_member: Any):
    """Stage two's friction number of cell i (closures.stage_two_friction_term)."""
    if uniform_friction == 0:
        return stage_two_friction_term(members, c, m, i, h, q, h_stage, q_stage, t, h_dry)
    return friction_member


@wp.func
def resting_prefix(q: wp.array2d(dtype=Any), m: int, n_active: int, left: int,
                   source_lock: Any):
    """How many cells from the back wall have their whole stencil, two cells on each side, at
    rest (q = 0) at the step's start: 0 unless x = 0 is a wall (whose ghosts rest with cells 0
    and 1) and no collapse source feeds the lock this step; at most n_active - 2, so that the
    stencils are real cells of the sweep. For those cells every face of the step is the
    pressure-only flux between resting cells, so stage one leaves (h, q) as it was (h + 0, q
    held at 0) and stage two sees the start state: serial_resting_prefix computes them both
    at once."""
    if left != BOUNDARY_WALL or source_lock != type(source_lock)(0.0):
        return int(0)
    zero = type(source_lock)(0.0)
    j = int(0)
    while j < n_active:
        if q[m, j] != zero:
            break
        j = j + 1
    return wp.max(wp.min(j - 2, n_active - 2), 0)


@wp.func(inline=True)
def record_cell(members: Members, c: StepConstants, m: int, i: int, h_old: Any, h_new: Any,
                q_new: Any, t_end: wp.float64, h_dry: Any, beta: Any,
                depth_tolerance: wp.float64, runout_threshold: Any, speed_max: wp.float64,
                q_abs_max: wp.float64, h_min: wp.float64, wet_last: int, depth_changed: int,
                h_rest_max: Any, moving_end: int, front_next: int):
    """Cell i's update h_old -> (h_new, q_new) in the step's records: the wall cell's change,
    the reductions in the thread's registers (reduce_cell) and the refailure bookkeeping
    (refailure_cell); returns the reductions."""
    if i == 0:
        members.wall_changed[m] = wall_cell_changed(h_old, h_new, q_new)
        members.wall_discharge[m] = wp.float64(q_new)
    (speed_max, q_abs_max, h_min, wet_last, depth_changed,
     h_rest_max) = reduce_cell(speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max,
                               i, h_old, h_new, q_new, h_dry, beta, depth_tolerance)
    if c.track_refailure != 0:
        moving_end, front_next = refailure_cell(members, c, m, i, h_new, q_new, h_dry,
                                                runout_threshold, t_end, moving_end, front_next)
    return speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end, front_next


@wp.func(inline=True)
def serial_resting_prefix(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                          h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                          members: Members, c: StepConstants, m: int, n: int, n_active: int,
                          n_rest: int, dt: Any, t: wp.float64, source_lock: Any,
                          uniform_friction: int, friction_member: Any, axisymmetric: int,
                          speed_max: wp.float64, q_abs_max: wp.float64, h_min: wp.float64,
                          wet_last: int, depth_changed: int, h_rest_max: Any, moving_end: int,
                          front_next: int):
    """Both Heun stages of cells [0, n_rest) (resting_prefix: their stencils rest): the same
    functions as the sweeps on the same values, so the same bits, without the sweeps' window.
    Every face is physics.rest_flux (what face_flux returns between two resting cells), the
    same in both stages, since stage one leaves these cells and their neighbours as they were.

    Runs before the sweeps of [n_rest, n_active), which read the start state of cells
    n_rest - 2 and n_rest - 1: their new (h, q) are returned (cell n_rest - 2, then
    n_rest - 1) for the caller to store after the sweeps, and their stage-one state is stored
    for stage two's window. Also returns the step's reductions (reduce_cell, refailure_cell)."""
    h_dry, beta, theta, gravity_term = sweep_scalars(members, c, m, dt)
    dx = type(dt)(c.dx)
    dx64 = c.dx
    t_end = t + members.dt[m]
    left = BOUNDARY_WALL
    depth_tolerance = c.steady_depth_rate * members.dt[m]
    runout_threshold = type(dt)(c.runout_threshold)
    h_keep_a = dt - dt
    q_keep_a = dt - dt
    h_keep_b = dt - dt
    q_keep_b = dt - dt
    # the face at x = 0 with the wall's ghost, and cell 0
    h_ghost, q_ghost = load_cell(h, q, m, -1, n, h_dry, c, left)
    h_i = h[m, 0]
    f_mass_wall, f_mom_ghost, f_mom_left = rest_flux(h_ghost, h_i)
    f_mass_left = boundary_mass_flux(f_mass_wall, 0, n, c, left)
    # the crossing time of the cell behind the one being updated (record_motion_start_in_sweep)
    crossing_prev, unused = start_disturbance(members, c, m, -1, n, h, q, h_dry, dx64, h_dry, beta,
                                              MOVING_BEFORE_START, h_dry)
    i = int(0)
    while i < n_rest:
        q_i = q[m, i]
        h_right = h[m, i + 1]
        f_mass, f_mom_right, f_mom_next = rest_flux(h_i, h_right)
        f_mass_right = boundary_mass_flux(f_mass, i + 1, n, c, left)
        source = lock_source(c, i, source_lock)
        h1, q1, drive = stage_one_update(h_i, q_i, f_mass_left, f_mom_left, f_mass_right,
                                         f_mom_right, dt, dx, i, axisymmetric, gravity_term,
                                         stage_one_friction_number(members, c, m, i, h_i, q_i, t, h_dry,
                                                            uniform_friction, friction_member),
                                         h_dry, source)
        h_new, q_new = stage_two_update(h_i, q_i, h1, drive, f_mass_left, f_mom_left,
                                        f_mass_right, f_mom_right, dt, dx, i, axisymmetric,
                                        gravity_term,
                                        stage_two_friction_number(members, c, m, i, h_i, q_i, h1, q1, t,
                                                           h_dry, uniform_friction,
                                                           friction_member),
                                        h_dry, source)
        (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
         front_next) = record_cell(members, c, m, i, h_i, h_new, q_new, t_end, h_dry, beta,
                                   depth_tolerance, runout_threshold, speed_max, q_abs_max, h_min,
                                   wet_last, depth_changed, h_rest_max, moving_end, front_next)
        crossing_here, unused = disturbance(members, c, m, i, n, h_i, q_i, dx64, h_dry, beta, 1)
        record_motion_start_in_sweep(members, c, m, i, n, h, q, h_i, q_i, q_new, t, t_end,
                                     crossing_prev, dx64, h_dry, beta, MOVING_BEFORE_START)
        crossing_prev = crossing_here
        if i < n_rest - 2:
            h[m, i] = h_new
            q[m, i] = q_new
        else:  # read by the sweeps: their window's stage-one state, and stored after them
            h_stage[m, i] = h1
            q_stage[m, i] = q1
            if i == n_rest - 2:
                h_keep_a = h_new
                q_keep_a = q_new
            else:
                h_keep_b = h_new
                q_keep_b = q_new
        f_mass_left = f_mass_right
        f_mom_left = f_mom_next  # the next cell's view of the face
        h_i = h_right
        i = i + 1
    return (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
            front_next, h_keep_a, q_keep_a, h_keep_b, q_keep_b)


@wp.func(inline=True)
def serial_stage_one(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                     m: int, n: int, i0: int, n_active: int, dt: Any, t: wp.float64,
                     source_lock: Any, uniform_friction: int, friction_member: Any,
                     axisymmetric: int):
    """Stage one of advance_members_serial: one sweep of cells [i0, n_active) from (h, q) to
    (h_stage, q_stage); returns the stage-one mass fluxes through the chute end and through
    x = 0 (i0 = 0)."""
    h_dry, beta, theta, gravity_term = sweep_scalars(members, c, m, dt)
    t_end = t + members.dt[m]
    left = left_in_effect(c, t)
    (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, f_mass_left,
     f_mom_left) = window_at(h, q, h, q, m, i0, n, h_dry, beta, theta, c, left, members, t_end, 1,
                             NOT_MOVING, h_dry)
    flux_back = f_mass_left
    outflow = dt - dt
    i = i0
    while i < n_active:
        h_i = h_c
        q_i = q_c
        (f_mass_right, f_mom_right, f_mom_next, h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd,
         du_cd) = slide_window(h, q, h, q, m, i, n, h_dry, beta, theta, c, left, members, t_end, 1,
                               NOT_MOVING, h_dry, h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d,
                               dh_cd, du_cd)
        h1, q1, drive = stage_one_update(h_i, q_i, f_mass_left, f_mom_left, f_mass_right,
                                         f_mom_right, dt, type(dt)(c.dx), i, axisymmetric,
                                         gravity_term,
                                         stage_one_friction_number(members, c, m, i, h_i, q_i, t, h_dry,
                                                            uniform_friction, friction_member),
                                         h_dry, lock_source(c, i, source_lock))
        h_stage[m, i] = h1
        q_stage[m, i] = q1
        drive_stage[m, i] = drive
        if i == n - 1 and counts_outflow_at_end(c):
            outflow = f_mass_right
        f_mass_left = f_mass_right
        f_mom_left = f_mom_next  # the next cell's view of the face
        i = i + 1
    return outflow, flux_back


@wp.func(inline=True)
def finish_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), members: Members,
                c: StepConstants, m: int, i: int, n: int, n_active: int, h_old: Any, q_old: Any,
                h_new: Any, q_new: Any, t: wp.float64, t_end: wp.float64, h_dry: Any,
                beta: Any, dx64: wp.float64, depth_tolerance: wp.float64,
                runout_threshold: Any, crossing_wrap: wp.float64, crossing_prev: wp.float64,
                speed_max: wp.float64, q_abs_max: wp.float64, h_min: wp.float64,
                wet_last: int, depth_changed: int, h_rest_max: Any, moving_end: int,
                front_next: int):
    """Cell i's update (h_old, q_old) -> (h_new, q_new) at the end of a step, in a sweep of
    increasing i: recorded (record_cell, and the motion-start record) and written. ``crossing_prev``: cell i - 1's crossing
    time at the step's start; returns the reductions and cell i's, for the next cell."""
    (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
     front_next) = record_cell(members, c, m, i, h_old, h_new, q_new, t_end, h_dry, beta,
                               depth_tolerance, runout_threshold, speed_max, q_abs_max, h_min,
                               wet_last, depth_changed, h_rest_max, moving_end, front_next)
    # this cell's crossing time at the step's start, for the next cell's
    # record_motion_start_in_sweep, taken before it is updated: needed only if the next cell
    # rests at the start (only such a cell can be set moving)
    crossing_here = MOVING_BEFORE_START
    if i + 1 < n_active:
        if q[m, i + 1] == type(h_new)(0.0):
            crossing_here, unused = disturbance(members, c, m, i, n, h_old, q_old, dx64, h_dry,
                                                beta, 1)
    record_motion_start_in_sweep(members, c, m, i, n, h, q, h_old, q_old, q_new, t, t_end,
                                 crossing_prev, dx64, h_dry, beta, crossing_wrap)
    h[m, i] = h_new
    q[m, i] = q_new
    return (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
            front_next, crossing_here)


@wp.func(inline=True)
def serial_stage_two(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                     m: int, n: int, i0: int, n_active: int, dt: Any, t: wp.float64,
                     source_lock: Any, uniform_friction: int, friction_member: Any, outflow: Any,
                     flux_back: Any, axisymmetric: int, speed_max: wp.float64,
                     q_abs_max: wp.float64, h_min: wp.float64, wet_last: int,
                     depth_changed: int, h_rest_max: Any, moving_end: int, front_next: int,
                     viscous: int):
    """Stage two of advance_members_serial: fluxes from (h_stage, q_stage), (h, q) of cells
    [i0, n_active) updated in place and recorded (``outflow``, ``flux_back``: stage one's mass
    fluxes through the chute end and through x = 0); returns the step's reductions, which
    come in from the cells before i0. A viscous member (``viscous`` = 1, kernels.viscosity;
    i0 = 0) stores each cell's h*, p and T in the sweep and takes the viscous step with the
    friction after it; ``viscous`` is a literal at each call, so the inviscid copy has no
    branch of it."""
    h_dry, beta, theta, gravity_term = sweep_scalars(members, c, m, dt)
    dx = type(dt)(c.dx)
    t_end = t + members.dt[m]
    left = left_in_effect(c, t)
    dx64 = c.dx
    # cell 0's disturbance at the step's start, for the periodic ghost beyond the end that copies
    # it (the sweep updates cell 0 first)
    crossing_wrap = MOVING_BEFORE_START
    before_wrap = h_dry
    if is_periodic(c):
        crossing_wrap, before_wrap = disturbance(members, c, m, 0, n, h[m, 0], q[m, 0], dx64, h_dry,
                                                 beta, 1)
    (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, f_mass_left,
     f_mom_left) = window_at(h_stage, q_stage, h, q, m, i0, n, h_dry, beta, theta, c, left,
                             members, t_end, 2, crossing_wrap, before_wrap)
    # the crossing time of the cell behind the one being updated (record_motion_start_in_sweep)
    crossing_prev, unused = start_disturbance(members, c, m, i0 - 1, n, h, q, h_dry, dx64, h_dry,
                                              beta, crossing_wrap, before_wrap)
    if left == BOUNDARY_OPEN:
        members.outflow_back_step[m] = wp.float64(outflow_through_back(flux_back, f_mass_left,
                                                                       dt))
    depth_tolerance = c.steady_depth_rate * members.dt[m]
    runout_threshold = type(dt)(c.runout_threshold)
    i = i0
    while i < n_active:
        h_i = h_c  # stage one's state of cell i
        q_i = q_c
        (f_mass_right, f_mom_right, f_mom_next, h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd,
         du_cd) = slide_window(h_stage, q_stage, h, q, m, i, n, h_dry, beta, theta, c, left,
                               members, t_end, 2, crossing_wrap, before_wrap, h_c, q_c, u_c,
                               s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd)
        h_old = h[m, i]
        q_old = q[m, i]
        h_new, q_driven, threshold = stage_two_impulses(
            h_old, q_old, h_i, drive_stage[m, i], f_mass_left, f_mom_left, f_mass_right,
            f_mom_right, dt, dx, i, axisymmetric, gravity_term,
            stage_two_friction_number(members, c, m, i, h_old, q_old, h_i, q_i, t, h_dry,
                                      uniform_friction, friction_member),
            lock_source(c, i, source_lock))
        if i == n - 1 and counts_outflow_at_end(c):
            outflow = type(dt)(0.5) * dt * (outflow + f_mass_right) * outlet_area(
                n, dx, axisymmetric)
            members.outflow_step[m] = wp.float64(outflow)
        if viscous == 0:
            q_new = stage_two_friction(h_new, q_driven, threshold, h_dry, h_old, q_old)
            (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
             front_next, crossing_prev) = finish_cell(
                h, q, members, c, m, i, n, n_active, h_old, q_old, h_new, q_new, t, t_end, h_dry,
                beta, dx64, depth_tolerance, runout_threshold, crossing_wrap, crossing_prev,
                speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
                front_next)
        else:  # friction comes with the viscous impulse, after the sweep
            store_viscous_cell(members, m, i, h_new, q_driven, threshold)
        f_mass_left = f_mass_right
        f_mom_left = f_mom_next  # the next cell's view of the face
        i = i + 1
    if viscous != 0:
        viscous_update(members, c, m, n_active, n, dt, t)
        i = i0
        while i < n_active:
            h_new, q_new = viscous_cell_result(members, m, i, h_dry)
            (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
             front_next, crossing_prev) = finish_cell(
                h, q, members, c, m, i, n, n_active, h[m, i], q[m, i], h_new, q_new, t, t_end,
                h_dry, beta, dx64, depth_tolerance, runout_threshold, crossing_wrap,
                crossing_prev, speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max,
                moving_end, front_next)
            i = i + 1
    return (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
            front_next)


@wp.func
def viscous_stage_two(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                      h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                      drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                      m: int, n: int, n_active: int, dt: Any, t: wp.float64, source_lock: Any,
                      uniform_friction: int, friction_member: Any, outflow: Any,
                      flux_back: Any, axisymmetric: int, speed_max: wp.float64,
                      q_abs_max: wp.float64, h_min: wp.float64, wet_last: int,
                      depth_changed: int, h_rest_max: Any, moving_end: int, front_next: int):
    """serial_stage_two of a viscous member over all its cells: one function, out of line,
    for both geometries (the viscous solve dominates its cost), so that the kernel holds one
    viscous copy of the sweep beside its two inviscid ones."""
    return serial_stage_two(h, q, h_stage, q_stage, drive_stage, members, c, m, n, 0, n_active,
                            dt, t, source_lock, uniform_friction, friction_member, outflow,
                            flux_back, axisymmetric, speed_max, q_abs_max, h_min, wet_last,
                            depth_changed, h_rest_max, moving_end, front_next, 1)


@wp.func(inline=True)
def serial_step(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants, m: int,
                n: int, n_active: int, dt: Any, t: wp.float64, source_lock: Any,
                uniform_friction: int, friction_member: Any, axisymmetric: int):
    """Both Heun stages of one step of member m (``axisymmetric``: c.axisymmetric, passed as a
    literal by advance_members_serial, which inlines this at each of its two calls, so that
    each geometry gets its own loops): the resting prefix at the back wall
    (serial_resting_prefix; none for a viscous member, whose viscous step couples every cell),
    then one sweep per stage over the cells after it. The step's reductions are kept in the
    thread and stored once."""
    speed_max = members.speed_next[m]
    q_abs_max = members.q_abs_max[m]
    h_min = members.h_min[m]
    wet_last = members.wet_next[m]
    depth_changed = members.depth_changed[m]
    h_rest_max = dt - dt  # the deepest cell at rest (reduce_cell)
    moving_end = members.moving_end[m]
    front_next = members.front_next[m]
    viscous = viscous_member(members, c, m)
    n_rest = int(0)
    if viscous == 0:
        n_rest = resting_prefix(q, m, n_active, left_in_effect(c, t), source_lock)
    h_keep_a = dt - dt
    q_keep_a = dt - dt
    h_keep_b = dt - dt
    q_keep_b = dt - dt
    if n_rest > 0:
        (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end, front_next,
         h_keep_a, q_keep_a, h_keep_b, q_keep_b) = serial_resting_prefix(
            h, q, h_stage, q_stage, members, c, m, n, n_active, n_rest, dt, t, source_lock,
            uniform_friction, friction_member, axisymmetric, speed_max, q_abs_max, h_min,
            wet_last, depth_changed, h_rest_max, moving_end, front_next)
    outflow, flux_back = serial_stage_one(h, q, h_stage, q_stage, drive_stage, members, c, m, n,
                                          n_rest, n_active, dt, t, source_lock, uniform_friction,
                                          friction_member, axisymmetric)
    if viscous == 0:
        (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
         front_next) = serial_stage_two(h, q, h_stage, q_stage, drive_stage, members, c, m, n,
                                        n_rest, n_active, dt, t, source_lock, uniform_friction,
                                        friction_member, outflow, flux_back, axisymmetric,
                                        speed_max, q_abs_max, h_min, wet_last, depth_changed,
                                        h_rest_max, moving_end, front_next, 0)
    else:
        (speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max, moving_end,
         front_next) = viscous_stage_two(h, q, h_stage, q_stage, drive_stage, members, c, m, n,
                                         n_active, dt, t, source_lock, uniform_friction,
                                         friction_member, outflow, flux_back, axisymmetric,
                                         speed_max, q_abs_max, h_min, wet_last, depth_changed,
                                         h_rest_max, moving_end, front_next)
    if n_rest >= 2:
        h[m, n_rest - 2] = h_keep_a
        q[m, n_rest - 2] = q_keep_a
    if n_rest >= 1:
        h[m, n_rest - 1] = h_keep_b
        q[m, n_rest - 1] = q_keep_b
    h_dry = type(dt)(c.h_dry)
    speed_max = fold_resting_speed(speed_max, h_rest_max, h_dry, type(dt)(c.shape_factor))
    store_member_reductions(members, m, speed_max, q_abs_max, h_min, wet_last, depth_changed)
    if c.track_refailure != 0:
        store_refailure_reductions(members, m, moving_end, front_next)


@wp.func
def step_member(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                drive_stage: wp.array2d(dtype=Any), snapshot_h: wp.array3d(dtype=Any),
                snapshot_q: wp.array3d(dtype=Any), members: Members, c: StepConstants, m: int,
                n_steps: int):
    """Up to n_steps Heun steps of member m; stops with the member (advance_members_serial's
    thread, and kernels.lanes' for a group's last members).

    ``while`` counters rather than ``range`` let the C++ compiler treat the index as an
    induction variable (docs/toolchain.md)."""
    zero = h[m, 0] - h[m, 0]
    n = members.n_cells[m]
    step_count = int(0)
    while step_count < n_steps:
        step_count = step_count + 1
        if members.status[m] != RUNNING:
            break
        dt = type(zero)(members.dt[m])
        t = members.t[m]
        n_active = active_cells(members, m, c)
        # per step, the same for every cell: the collapse source of the lock's cells and, for
        # a uniform Coulomb bed, the friction number (the values cell_friction_term and
        # collapse_source would return for each cell)
        source_lock = collapse_source(members, c, m, 0, dt)
        uniform_friction = int(0)
        if c.friction_law == LAW_COULOMB and c.has_field == 0 and c.n_slip_max == 0:
            uniform_friction = 1
        friction_member = type(zero)(members.friction_term[m])
        if members.crossing[m] == 1:
            for k in range(n):
                save_snapshot_start_cell(h, q, snapshot_h, snapshot_q, members, c, m, k)
        if c.axisymmetric == 0:
            # the geometry as a constant: every cell's dt / (dx volume) is the same division,
            # which the compiler then takes once per sweep (scheme.conservative_increments)
            serial_step(h, q, h_stage, q_stage, drive_stage, members, c, m, n, n_active, dt, t,
                        source_lock, uniform_friction, friction_member, 0)
        else:
            serial_step(h, q, h_stage, q_stage, drive_stage, members, c, m, n, n_active, dt, t,
                        source_lock, uniform_friction, friction_member, 1)
        finish_member_step(members, m, c)
        if members.snapshot_pending[m] >= 0:
            for k in range(n):
                blend_snapshot_cell(h, q, snapshot_h, snapshot_q, members, c, m, k)


@wp.kernel(enable_backward=False)
def advance_members_serial(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any),
                           snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                           members: Members, c: StepConstants, n_steps: int):
    """Up to n_steps Heun steps of one member (thread = member): step_member."""
    step_member(h, q, h_stage, q_stage, drive_stage, snapshot_h, snapshot_q, members, c, wp.tid(),
                n_steps)
