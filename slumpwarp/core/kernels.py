"""Warp kernels over (member, cell): they index arrays and call the physics.

Scheme (per member, on its own time step): finite volumes, MUSCL (generalized minmod)
reconstruction of h and u, HLL fluxes (pressure-only flux between two resting
cells), Heun (SSP-RK2) in time, gravity as an explicit source and Coulomb
friction as a bounded impulse applied after each stage (exact arrest).

Two launch shapes share every @wp.func below:

* ``advance_members_serial`` -- one thread per member looping over its cells
  and over many steps per launch (one sweep per stage with a sliding window of
  cells: every face flux computed once). Fastest on
  the single-threaded CPU backend (see TOOLCHAIN.md, and docs/performance.md).
* ``fused_stage_one_kernel`` / ``fused_stage_two_kernel`` / ``finish_step_kernel``
  -- one thread per cell, each computing its own two interface fluxes (shape
  "cell"); three launches a step, no host synchronisation, recordable in a
  CUDA graph. For CUDA.
* ``interface_flux_kernel`` + ``stage_one_kernel`` / ``stage_two_kernel`` --
  the same with fluxes computed once per interface and stored (shape
  "cell_split"); kept to measure what the fusion gains.

Per-member reductions (largest wave speed, largest |q|, last wet cell) use
atomic max/min, whose result does not depend on thread order, each skipped where
a plain read shows it cannot change the value (record_cell_update).
"""

from __future__ import annotations

from typing import Any

import warp as wp

from .physics import (coulomb_friction, friction_threshold, gravity_impulse,
                      hll_flux_shaped, hysteresis_friction, limited_slope, mu_i_friction,
                      pouliquen_friction, rest_flux, shaped_wave_speed, velocity, wave_speed)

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
REASON_NO_MASS_MOVING = wp.constant(8)  # 7 (part of the mass left) is set on the host

# Friction laws (see rheology.FRICTION_LAW_CODES).
LAW_COULOMB = wp.constant(0)
LAW_STATIC_DYNAMIC = wp.constant(1)
LAW_MU_I = wp.constant(2)
LAW_POULIQUEN = wp.constant(3)
LAW_HYSTERESIS = wp.constant(4)
# Refailure bookkeeping: state of a cell (Members.cell_state).
CELL_UNTOUCHED = wp.constant(0)  # has not moved yet (e.g. the lock before the rarefaction)
CELL_FLOWING = wp.constant(1)  # moving in the first failure
CELL_DEPOSITED = wp.constant(2)  # came to rest after moving
CELL_REMOBILISED = wp.constant(3)  # moving again after at least refailure_min_rest at rest
NO_CELL = wp.constant(2147483647)
# The event in progress (Members.in_refailure).
NO_EVENT = wp.constant(0)
REFAILURE_EVENT = wp.constant(1)
SURGE_EVENT = wp.constant(2)
# Values per slip event in Members.slip_events: start, end, x_low, x_high, friction drop.
SLIP_VALUES = wp.constant(5)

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
    depth_changed: wp.array(dtype=wp.int32)  # per step: did any cell's depth change
    depth_steady_since: wp.array(dtype=wp.float64)  # end of the last step that changed a depth
    # reductions over the cells of the step in progress
    speed_next: wp.array(dtype=wp.float64)
    q_abs_max: wp.array(dtype=wp.float64)
    h_min: wp.array(dtype=wp.float64)
    wet_next: wp.array(dtype=wp.int32)
    # closure parameters (rheology.ClosureParameters), shape (member,)
    static_increment: wp.array(dtype=wp.float64)
    friction_increment: wp.array(dtype=wp.float64)
    inertial_scale: wp.array(dtype=wp.float64)
    inertial_number_0: wp.array(dtype=wp.float64)
    froude_scale: wp.array(dtype=wp.float64)
    flow_rule_beta: wp.array(dtype=wp.float64)
    stop_length: wp.array(dtype=wp.float64)
    hysteresis_exponent: wp.array(dtype=wp.float64)
    collapse_time: wp.array(dtype=wp.float64)
    hold_until: wp.array(dtype=wp.float64)  # no arrest before (collapse source, slip events)
    # bed friction: increment of the friction number per cell (member, cell), or (member, 1)
    # unused when StepConstants.has_field == 0; slip events (member, SLIP_VALUES * events)
    friction_field: wp.array2d(dtype=wp.float64)
    slip_events: wp.array2d(dtype=wp.float64)
    # refailure bookkeeping (StepConstants.track_refailure); cell arrays (member, cell)
    cell_state: wp.array2d(dtype=wp.int32)
    rest_start: wp.array2d(dtype=wp.float64)
    remob_new: wp.array(dtype=wp.int32)  # per step: cells remobilised this step
    remob_new_min: wp.array(dtype=wp.int32)
    remob_new_max: wp.array(dtype=wp.int32)
    remob_moving: wp.array(dtype=wp.int32)  # per step: remobilised cells still moving
    front_next: wp.array(dtype=wp.int32)  # per step: last cell deeper than runout_threshold
    moving_end: wp.array(dtype=wp.int32)  # per step: last wet cell (h > h_dry) that moves
    refailure_count: wp.array(dtype=wp.int32)  # events after the front's first arrest
    surge_count: wp.array(dtype=wp.int32)  # events before it
    in_refailure: wp.array(dtype=wp.int32)  # NO_EVENT, REFAILURE_EVENT or SURGE_EVENT
    t_refailure: wp.array(dtype=wp.float64)  # start of the first event
    refailure_start_cell: wp.array(dtype=wp.int32)  # where it started (first cell remobilised)
    refailure_min_cell: wp.array(dtype=wp.int32)  # extent of every remobilised cell
    refailure_max_cell: wp.array(dtype=wp.int32)
    t_refailure_end: wp.array(dtype=wp.float64)  # end of the last event
    front_rest_cell: wp.array(dtype=wp.int32)  # front cell while it is at rest, else -1
    front_rest_since: wp.array(dtype=wp.float64)
    front_arrest_cell: wp.array(dtype=wp.int32)  # front cell at its first arrest, -1 before
    t_front_arrest: wp.array(dtype=wp.float64)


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
    friction_law: wp.int32  # LAW_*
    shape_factor: wp.float64  # beta of int u^2 dz = beta u^2 h (1: plug flow)
    limiter_theta: wp.float64  # generalized minmod parameter (1: minmod), physics.limited_slope
    has_field: wp.int32  # 1: add Members.friction_field to every cell's friction number
    n_slip_max: wp.int32  # slip events per member (columns of slip_events / SLIP_VALUES)
    track_refailure: wp.int32
    refailure_min_rest: wp.float64
    runout_threshold: wp.float64
    collapse_cells: wp.int32  # cells of the lock fed by the collapse source
    mu_i_cutoff: wp.float64  # I / (I0 + I) below which mu(I) = mu_s (see physics.mu_i_friction)
    steady_depth_time: wp.float64  # no depth change for this long: arrested (0: off)


# --------------------------------------------------------------------------- grid functions


@wp.func
def wall_ghost(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int,
               h_dry: Any, axisymmetric: int):
    """(h, q) of the ghost cell i = -1 or -2 behind the back wall x = 0.

    Velocity: reversed (u = -u of the mirrored cell -1 - i), so that u(0) = 0.
    Depth, planar: extrapolated linearly from cells 0 and 1 (h0 + |i| (h0 - h1), >= 0).
    A moving Coulomb layer at a wall has h_x(0) = S_g - S_f, not 0: a mirrored depth
    imposes h_x(0) = 0, under-estimates the pressure on the wall face by O(h S_f dx), an
    O(1) error in the wall cell's force balance, and brings the wall to rest early
    (docs/numerics.md). The extrapolated ghost also gives a linear deposit exactly the
    force s h in the wall cell, as in every interior cell.
    Depth, axisymmetric: mirrored; r = 0 is a symmetry point of the radial slump, where
    a smooth depth has h_r = 0 and u = 0."""
    j = -1 - i
    h_mirror = h[m, j]
    q_mirror = q[m, j]
    if axisymmetric != 0:
        return h_mirror, -q_mirror
    h_wall = h[m, 0]
    h_ghost = wp.max(h_wall + type(h_wall)(-i) * (h_wall - h[m, 1]), type(h_wall)(0.0))
    return h_ghost, -(velocity(h_mirror, q_mirror, h_dry) * h_ghost)


@wp.func
def load_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
              h_dry: Any, axisymmetric: int):
    """(h, q) of cell i, ghost cells included: a reflecting wall at x = 0 (wall_ghost) and
    an open chute end (copy, no inflow)."""
    if i < 0:
        return wall_ghost(h, q, m, i, h_dry, axisymmetric)
    if i >= n:
        return h[m, n - 1], wp.max(q[m, n - 1], type(q[m, n - 1])(0.0))
    return h[m, i], q[m, i]


@wp.func
def interface_flux(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
                   h_dry: Any, beta: Any, theta: Any, axisymmetric: int):
    """Numerical flux (mass, momentum) through interface i, between cells i-1 and i."""
    h_a, q_a = load_cell(h, q, m, i - 2, n, h_dry, axisymmetric)
    h_b, q_b = load_cell(h, q, m, i - 1, n, h_dry, axisymmetric)
    h_c, q_c = load_cell(h, q, m, i, n, h_dry, axisymmetric)
    h_d, q_d = load_cell(h, q, m, i + 1, n, h_dry, axisymmetric)
    u_a = velocity(h_a, q_a, h_dry)
    u_b = velocity(h_b, q_b, h_dry)
    u_c = velocity(h_c, q_c, h_dry)
    u_d = velocity(h_d, q_d, h_dry)
    f_mass, f_mom = face_flux(h_b, q_b, h_c, q_c, u_b, u_c,
                              limited_slope(h_b - h_a, h_c - h_b, theta),
                              limited_slope(u_b - u_a, u_c - u_b, theta),
                              limited_slope(h_c - h_b, h_d - h_c, theta),
                              limited_slope(u_c - u_b, u_d - u_c, theta),
                              h_dry, beta)
    if i == 0:
        f_mass = type(h_a)(0.0)  # the back wall: no mass crosses it, exactly
    return f_mass, f_mom


@wp.func
def face_flux(h_b: Any, q_b: Any, h_c: Any, q_c: Any, u_b: Any, u_c: Any, s_h_b: Any,
              s_u_b: Any, s_h_c: Any, s_u_c: Any, h_dry: Any, beta: Any):
    """Flux (mass, momentum) between cells b and c from their values and limited slopes s_*:
    pressure only between two resting cells (rest_flux), else HLL of the reconstructed face
    states. interface_flux loads the cells for it; advance_members_serial carries the
    values and slopes in a sliding window, so both give the same bits."""
    half = type(h_b)(0.5)
    zero = type(h_b)(0.0)
    if q_b == zero and q_c == zero:
        return rest_flux(h_b, h_c)
    return hll_flux_shaped(h_b + half * s_h_b, u_b + half * s_u_b, h_c - half * s_h_c,
                           u_c - half * s_u_c, h_dry, beta)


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
                     gravity_term: Any, friction_term: Any, h_dry: Any, source: Any):
    """Forward-Euler stage: returns (h1, q1, drive), drive = the frictionless momentum impulse.
    ``friction_term``: the friction number of this stage's state; ``source``: depth added at
    rest over the step (initial-collapse model, 0 otherwise)."""
    d_mass, d_mom = conservative_increments(h, f_mass_left, f_mom_left, f_mass_right, f_mom_right,
                                            dt, dx, i, axisymmetric)
    h_stage = h + d_mass
    if source != type(h)(0.0):
        h_stage = h_stage + source
    drive = d_mom + gravity_impulse(h, gravity_term, dt)
    q_stage = coulomb_friction(q + drive, friction_threshold(h, friction_term, dt))
    if h_stage <= h_dry:
        q_stage = type(h)(0.0)
    return h_stage, q_stage, drive


@wp.func
def stage_two_update(h: Any, q: Any, h_stage: Any, drive_stage_one: Any, f_mass_left: Any,
                     f_mom_left: Any, f_mass_right: Any, f_mom_right: Any, dt: Any, dx: Any,
                     i: int, axisymmetric: int, gravity_term: Any, friction_term: Any, h_dry: Any,
                     source: Any):
    """Heun's second stage: the average of both stages' impulses, friction with the average depth
    (``friction_term``: the friction number of the average state)."""
    half = type(h)(0.5)
    d_mass, d_mom = conservative_increments(h_stage, f_mass_left, f_mom_left, f_mass_right,
                                            f_mom_right, dt, dx, i, axisymmetric)
    h_new = half * (h + h_stage + d_mass)
    if source != type(h)(0.0):
        h_new = half * (h + h_stage + d_mass + source)
    drive = d_mom + gravity_impulse(h_stage, gravity_term, dt)
    q_new = coulomb_friction(q + half * (drive_stage_one + drive),
                             friction_threshold(half * (h + h_stage), friction_term, dt))
    if h_new <= h_dry:
        q_new = type(h)(0.0)
    return h_new, q_new


@wp.func
def slip_drop(members: Members, c: StepConstants, m: int, x: Any, t: wp.float64):
    """Sum of the friction-number drops of the slip events active at (x, t)."""
    drop = x - x
    for k in range(c.n_slip_max):
        base = k * SLIP_VALUES
        if members.slip_events[m, base] <= t and t < members.slip_events[m, base + 1]:
            xx = wp.float64(x)
            if members.slip_events[m, base + 2] <= xx and xx < members.slip_events[m, base + 3]:
                drop = drop + type(x)(members.slip_events[m, base + 4])
    return drop


@wp.func
def cell_friction_term(members: Members, c: StepConstants, m: int, i: int, h: Any, q: Any,
                       at_rest: int, t: wp.float64, h_dry: Any):
    """Friction number F = x0 mu / (K h0) of cell i in the state (h, q), for the member's law.

    ``at_rest``: the cell was exactly at rest at the start of the step (static thresholds).
    The base value is the member's friction_term plus its bed field and slip drops."""
    f = type(h)(members.friction_term[m])
    if c.has_field != 0:
        f = f + type(h)(members.friction_field[m, i])
    if c.n_slip_max > 0:
        x = (type(h)(i) + type(h)(0.5)) * type(h)(c.dx)
        f = wp.max(f - slip_drop(members, c, m, x, t), type(h)(0.0))
    law = c.friction_law
    if law == LAW_COULOMB:
        return f
    if law == LAW_STATIC_DYNAMIC:
        if at_rest == 1:
            return f + type(h)(members.static_increment[m])
        return f
    u = velocity(h, q, h_dry)
    if law == LAW_MU_I:
        return mu_i_friction(f, type(h)(members.friction_increment[m]), h, u,
                             type(h)(members.inertial_scale[m]), type(h)(members.inertial_number_0[m]),
                             type(h)(c.mu_i_cutoff))
    if law == LAW_POULIQUEN:
        return pouliquen_friction(f, type(h)(members.friction_increment[m]), h, u,
                                  type(h)(members.froude_scale[m]), type(h)(members.flow_rule_beta[m]),
                                  type(h)(members.stop_length[m]))
    return hysteresis_friction(f, type(h)(members.friction_increment[m]),
                               type(h)(members.static_increment[m]), h, u,
                               type(h)(members.froude_scale[m]), type(h)(members.flow_rule_beta[m]),
                               type(h)(members.stop_length[m]),
                               type(h)(members.hysteresis_exponent[m]))


@wp.func
def cell_at_rest(h: Any, q: Any, h_dry: Any):
    if q == type(h)(0.0) and h > h_dry:
        return 1
    return 0


@wp.func
def collapse_source(members: Members, c: StepConstants, m: int, i: int, dt: Any):
    """Depth added at rest to cell i over the step (initial-collapse model): the lock's unit
    depth spread uniformly over [0, collapse_time]; 0 for the dam break."""
    zero = dt - dt
    t_c = members.collapse_time[m]
    if t_c <= wp.float64(0.0) or i >= c.collapse_cells:
        return zero
    t = members.t[m]
    if t >= t_c:
        return zero
    fed = wp.min(t + wp.float64(dt), t_c) - t
    return type(dt)(fed / t_c)


@wp.func
def stage_two_friction_term(members: Members, c: StepConstants, m: int, i: int, h: Any, q: Any,
                            h_stage: Any, q_stage: Any, t: wp.float64, h_dry: Any):
    """Friction number for Heun's second stage: the law at the average of the step-start
    and stage-one states (a constant coefficient is unaffected), static thresholds from
    the step-start state."""
    if c.friction_law == LAW_COULOMB or c.friction_law == LAW_STATIC_DYNAMIC:
        return cell_friction_term(members, c, m, i, h, q, cell_at_rest(h, q, h_dry), t, h_dry)
    half = type(h)(0.5)
    return cell_friction_term(members, c, m, i, half * (h + h_stage), half * (q + q_stage),
                              cell_at_rest(h, q, h_dry), t, h_dry)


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
def active_cells(members: Members, m: int, c: StepConstants):
    """Cells this step can change: up to WET_MARGIN beyond the last wet cell (and the lock
    while the collapse source feeds it)."""
    n_active = wp.min(members.n_cells[m], members.wet_end[m] + WET_MARGIN)
    if members.t[m] < members.collapse_time[m]:
        n_active = wp.max(n_active, wp.min(members.n_cells[m], c.collapse_cells + WET_MARGIN))
    return n_active


@wp.func
def finish_refailure_step(members: Members, m: int, c: StepConstants, t: wp.float64):
    """Refailure events and the front's first arrest, from this step's cell reductions.

    An event starts on a step in which a deposited cell (at rest for at least
    refailure_min_rest after moving) moves again, and ends on the first step in which no
    remobilised cell moves. As the paper means it, a refailure is such an event after the
    front's first arrest; one before it (tail material pausing and moving on during the
    primary slump) is a surge, counted apart (issue 16: every first "refailure" checked had
    come before the front's first arrest). The front's first arrest: the first time the last cell deeper
    than runout_threshold has stayed the same for refailure_min_rest with no wet cell at or
    beyond it moving. A moving film thinner than the threshold beyond a resting front cell
    would still drain it (HLL moves mass between a resting and a moving cell; only between
    two resting cells is the flux pressure-only), so the front would later retreat below
    its 'arrested' position: the film must be at rest too."""
    if members.remob_new[m] > 0:
        if members.in_refailure[m] == NO_EVENT:
            if members.front_arrest_cell[m] >= 0:
                members.refailure_count[m] = members.refailure_count[m] + 1
                members.in_refailure[m] = REFAILURE_EVENT
                if members.refailure_count[m] == 1:
                    members.t_refailure[m] = t
                    members.refailure_start_cell[m] = members.remob_new_min[m]
            else:
                members.surge_count[m] = members.surge_count[m] + 1
                members.in_refailure[m] = SURGE_EVENT
        if members.in_refailure[m] == REFAILURE_EVENT:
            members.refailure_min_cell[m] = wp.min(members.refailure_min_cell[m], members.remob_new_min[m])
            members.refailure_max_cell[m] = wp.max(members.refailure_max_cell[m], members.remob_new_max[m])
    if members.in_refailure[m] != NO_EVENT and members.remob_moving[m] == 0:
        if members.in_refailure[m] == REFAILURE_EVENT:
            members.t_refailure_end[m] = t
        members.in_refailure[m] = NO_EVENT
    front = members.front_next[m]
    if members.front_arrest_cell[m] < 0:
        if front >= 0 and members.moving_end[m] < front:
            if members.front_rest_cell[m] != front:
                members.front_rest_cell[m] = front
                members.front_rest_since[m] = t
            elif t - members.front_rest_since[m] >= c.refailure_min_rest:
                members.front_arrest_cell[m] = front
                members.t_front_arrest[m] = members.front_rest_since[m]
        else:
            members.front_rest_cell[m] = -1
    members.remob_new[m] = 0
    members.remob_new_min[m] = NO_CELL
    members.remob_new_max[m] = -1
    members.remob_moving[m] = 0
    members.front_next[m] = -1
    members.moving_end[m] = -1


@wp.func
def finish_member_step(members: Members, m: int, c: StepConstants):
    """After a step: advance the clock, classify the member, choose its next dt."""
    t, step = advance_member_clock(members, m, c)
    members.mass_out[m] = members.mass_out[m] + members.outflow_step[m]
    record_wall_arrest(members, m, t)
    if c.track_refailure != 0:
        finish_refailure_step(members, m, c, t)
    status, reason = rest_status(members, m, c, t)
    status, reason = fault_or_limit_status(members, m, c, t, step, status, reason)
    if c.track_refailure != 0 and status == ARRESTED and members.front_arrest_cell[m] < 0:
        if members.front_rest_cell[m] >= 0:  # the front came to rest with the whole layer
            members.front_arrest_cell[m] = members.front_rest_cell[m]
            members.t_front_arrest[m] = members.front_rest_since[m]
    members.status[m] = status
    members.reason[m] = reason
    members.wet_end[m] = members.wet_next[m]
    members.dt[m] = next_time_step(members, m, c, t)
    reset_member_reductions(members, m)


@wp.func
def advance_member_clock(members: Members, m: int, c: StepConstants):
    """The time and step count at the end of the step (landing exactly on a snapshot time
    where the step was shortened to reach it)."""
    t = members.t[m] + members.dt[m]
    members.snapshot_pending[m] = -1
    if members.landing[m] == 1:
        k = members.next_snapshot[m]
        t = c.snapshot_times[k]
        members.snapshot_pending[m] = k
        members.next_snapshot[m] = k + 1
        members.landing[m] = 0
    members.t[m] = t
    step = members.step[m] + 1
    members.step[m] = step
    return t, step


@wp.func
def record_wall_arrest(members: Members, m: int, t: wp.float64):
    """Wall: the end of the last step in which the back-wall cell changed. Its velocity
    alone is not enough: a cell with q = 0 still drains into a moving neighbour, so the
    wall depth is final only once h stops changing too (docs/numerics.md)."""
    if members.wall_changed[m] == 1:
        members.wall_moving[m] = 1
    elif members.wall_moving[m] == 1:
        members.wall_moving[m] = 0
        members.t_wall_arrest[m] = t


@wp.func
def rest_status(members: Members, m: int, c: StepConstants, t: wp.float64):
    """(status, reason) from rest: ARRESTED once a step starts and ends with every cell
    exactly at rest (no mass moves between resting cells: the state is final), or once no
    depth has changed for steady_depth_time (REASON_NO_MASS_MOVING); else RUNNING."""
    zero = wp.float64(0.0)
    status = RUNNING
    reason = REASON_NONE
    if members.q_abs_max[m] == zero and t >= members.hold_until[m]:
        if members.was_at_rest[m] == 1:
            status = ARRESTED
            members.t_stop[m] = members.rest_since[m]
        else:
            members.rest_since[m] = t
        members.was_at_rest[m] = 1
    else:
        members.was_at_rest[m] = 0
    # No mass moves: with no flux through the back wall, a step that leaves every depth
    # unchanged had (to round-off) zero mass flux through every face. Cells on a patch
    # where gravity beats friction can keep q != 0 for ever in such a state (HLL's
    # numerical viscosity against resting neighbours balancing the excess of gravity,
    # its mass diffusion balancing the advection): the deposit is static, so it has arrested.
    if members.depth_changed[m] == 1 or t < members.hold_until[m]:
        members.depth_steady_since[m] = t
    elif status == RUNNING and c.steady_depth_time > zero:
        if t - members.depth_steady_since[m] >= c.steady_depth_time:
            status = ARRESTED
            reason = REASON_NO_MASS_MOVING
            members.t_stop[m] = members.depth_steady_since[m]
    members.depth_changed[m] = 0
    return status, reason


@wp.func
def fault_or_limit_status(members: Members, m: int, c: StepConstants, t: wp.float64, step: int,
                          status: int, reason: int):
    """A numerical fault overrides everything; a running member may have lost all its mass
    through the chute end or reached its time or step limit."""
    speed = members.speed_next[m]
    if not wp.isfinite(speed) or not wp.isfinite(members.h_min[m]):
        return FAILED, REASON_NOT_FINITE
    if members.h_min[m] < -c.h_dry:
        return FAILED, REASON_NEGATIVE_DEPTH
    if speed > c.velocity_blowup:
        return FAILED, REASON_VELOCITY_BLOWUP
    if status == RUNNING:
        if members.mass_out[m] >= members.lock_mass[m] * wp.float64(1.0 - 1.0e-9):
            members.t_stop[m] = t
            return LEFT_CHUTE, REASON_ALL_MASS_LEFT
        if t >= members.t_max[m] * wp.float64(1.0 - 1.0e-12):
            return LIMIT_REACHED, REASON_TIME_LIMIT
        if step >= c.max_steps:
            return LIMIT_REACHED, REASON_STEP_LIMIT
    return status, reason


@wp.func
def next_time_step(members: Members, m: int, c: StepConstants, t: wp.float64):
    """The member's CFL step from this step's largest wave speed, shortened to land on the
    next snapshot time (flagged in members.landing) and not past t_max."""
    dt_next = wp.min(c.cfl * c.dx / wp.max(members.speed_next[m], wp.float64(1.0e-30)),
                     members.t_max[m] - t)
    if t < members.collapse_time[m]:
        # the source adds depth the CFL speed of this state does not see: bound the step by
        # the speed of the full lock (|u| + sqrt(h) <= 3 for h <= 1, u <= 2)
        dt_next = wp.min(dt_next, c.cfl * c.dx / wp.float64(3.0))
    k = members.next_snapshot[m]
    if k < c.n_snapshots:
        if t + dt_next >= c.snapshot_times[k]:
            dt_next = c.snapshot_times[k] - t
            members.landing[m] = 1
    return dt_next


@wp.func
def reset_member_reductions(members: Members, m: int):
    zero = wp.float64(0.0)
    members.speed_next[m] = zero
    members.q_abs_max[m] = zero
    members.h_min[m] = zero
    members.wet_next[m] = 0
    members.outflow_step[m] = zero


@wp.func
def record_cell_update(members: Members, c: StepConstants, m: int, i: int, n: int, h_old: Any,
                       h_new: Any, q_new: Any, h_dry: Any, outflow_step: Any):
    """Per-member reductions of a stage-two cell update (order-independent atomics).
    ``outflow_step``: the mass that left through the chute end this step (last cell only).

    Each atomic is skipped where a plain read shows it cannot change the value: within a
    step the reductions only grow, so a stale read can cost an atomic but never lose one,
    and the thousands of cells of one member no longer queue on one address (on CUDA the
    stage-two kernel took 12x the time of stage one, ncu: docs/gpu)."""
    beta = type(h_new)(c.shape_factor)
    speed = wp.float64(0.0)
    if beta == type(h_new)(1.0):
        speed = wp.float64(wave_speed(h_new, q_new, h_dry))
    else:
        speed = wp.float64(shaped_wave_speed(h_new, q_new, h_dry, beta))
    if speed > members.speed_next[m] or not wp.isfinite(speed):
        wp.atomic_max(members.speed_next, m, speed)
    q_abs = wp.float64(wp.abs(q_new))
    if q_abs > members.q_abs_max[m] or not wp.isfinite(q_abs):
        wp.atomic_max(members.q_abs_max, m, q_abs)
    if h_new < type(h_new)(0.0) or not wp.isfinite(h_new):
        wp.atomic_min(members.h_min, m, wp.float64(h_new))
    if h_new > h_dry and i > members.wet_next[m]:
        wp.atomic_max(members.wet_next, m, i)
    if i == 0:
        members.wall_changed[m] = wall_cell_changed(h_old, h_new, q_new)
    if h_new != h_old and members.depth_changed[m] == 0:
        members.depth_changed[m] = 1  # every writer writes 1: no race on the value
    if i == n - 1:
        members.outflow_step[m] = wp.float64(outflow_step)  # one thread per member: no race
    if c.track_refailure != 0:
        record_refailure_cell(members, c, m, i, h_new, q_new, h_dry)


@wp.func
def record_refailure_cell(members: Members, c: StepConstants, m: int, i: int, h_new: Any,
                          q_new: Any, h_dry: Any):
    """The cell's rest/motion state after a step; integer atomics and min/max only, so the
    per-member results do not depend on thread order."""
    t_end = members.t[m] + members.dt[m]
    state = members.cell_state[m, i]
    wet = h_new > h_dry
    moving = wet and q_new != type(h_new)(0.0)
    if moving:
        if state == CELL_DEPOSITED:
            if t_end - members.rest_start[m, i] >= c.refailure_min_rest:
                state = CELL_REMOBILISED
                wp.atomic_add(members.remob_new, m, 1)
                wp.atomic_min(members.remob_new_min, m, i)
                wp.atomic_max(members.remob_new_max, m, i)
            else:
                state = CELL_FLOWING  # flicker at the edge of the moving region
        elif state == CELL_UNTOUCHED:
            state = CELL_FLOWING
        if state == CELL_REMOBILISED:
            wp.atomic_add(members.remob_moving, m, 1)
    elif wet and (state == CELL_FLOWING or state == CELL_REMOBILISED):
        state = CELL_DEPOSITED
        members.rest_start[m, i] = t_end
    members.cell_state[m, i] = state
    if moving and i > members.moving_end[m]:  # a plain read first, as in record_cell_update
        wp.atomic_max(members.moving_end, m, i)
    if h_new > type(h_new)(c.runout_threshold) and i > members.front_next[m]:
        wp.atomic_max(members.front_next, m, i)


@wp.func
def copy_snapshot_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                       snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                       members: Members, m: int, i: int):
    k = members.snapshot_pending[m]
    if k >= 0 and i < members.n_cells[m]:
        snapshot_h[m, k, i] = h[m, i]
        snapshot_q[m, k, i] = q[m, i]


# --------------------------------------------------------------------------- one thread per member


@wp.func
def window_at_wall(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, n: int,
                   h_dry: Any, beta: Any, theta: Any, axisymmetric: int):
    """The sliding window of advance_members_serial at the back wall: cells 0 (c) and 1 (d)
    with their velocities, cell 0's limited slopes, the differences d - c, and the momentum
    flux through the wall face (the same operations as interface_flux at i = 0)."""
    h_a, q_a = load_cell(h, q, m, -2, n, h_dry, axisymmetric)
    h_b, q_b = load_cell(h, q, m, -1, n, h_dry, axisymmetric)
    h_c, q_c = load_cell(h, q, m, 0, n, h_dry, axisymmetric)
    h_d, q_d = load_cell(h, q, m, 1, n, h_dry, axisymmetric)
    u_a = velocity(h_a, q_a, h_dry)
    u_b = velocity(h_b, q_b, h_dry)
    u_c = velocity(h_c, q_c, h_dry)
    u_d = velocity(h_d, q_d, h_dry)
    dh_bc = h_c - h_b
    du_bc = u_c - u_b
    dh_cd = h_d - h_c
    du_cd = u_d - u_c
    s_h_b = limited_slope(h_b - h_a, dh_bc, theta)
    s_u_b = limited_slope(u_b - u_a, du_bc, theta)
    s_h_c = limited_slope(dh_bc, dh_cd, theta)
    s_u_c = limited_slope(du_bc, du_cd, theta)
    f_mass_wall, f_mom_wall = face_flux(h_b, q_b, h_c, q_c, u_b, u_c, s_h_b, s_u_b,
                                               s_h_c, s_u_c, h_dry, beta)
    return h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, f_mom_wall


@wp.func
def serial_stage_one(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                      h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                      drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                      m: int, n: int, n_active: int, dt: Any, t: wp.float64, source_lock: Any,
                      uniform_friction: int, friction_member: Any):
    """Stage one of advance_members_serial: one sweep from (h, q) to (h_stage, q_stage);
    returns the stage-one mass flux through the chute end."""
    zero = dt - dt
    h_dry = type(dt)(c.h_dry)
    dx = type(dt)(c.dx)
    beta = type(dt)(c.shape_factor)
    theta = type(dt)(c.limiter_theta)
    gravity_term = type(dt)(members.gravity_term[m])
    (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd,
     f_mom_left) = window_at_wall(h, q, m, n, h_dry, beta, theta, c.axisymmetric)
    f_mass_left = zero  # the back wall: no mass crosses it, exactly
    outflow = zero
    i = int(0)
    while i < n_active:
        # window: cell i (c), i + 1 (d); load i + 2 (e)
        h_e, q_e = load_cell(h, q, m, i + 2, n, h_dry, c.axisymmetric)
        u_e = velocity(h_e, q_e, h_dry)
        dh_de = h_e - h_d
        du_de = u_e - u_d
        s_h_d = limited_slope(dh_cd, dh_de, theta)
        s_u_d = limited_slope(du_cd, du_de, theta)
        f_mass_right, f_mom_right = face_flux(h_c, q_c, h_d, q_d, u_c, u_d, s_h_c,
                                                     s_u_c, s_h_d, s_u_d, h_dry, beta)
        friction_term = friction_member
        if uniform_friction == 0:
            at_rest = cell_at_rest(h_c, q_c, h_dry)
            friction_term = cell_friction_term(members, c, m, i, h_c, q_c, at_rest, t, h_dry)
        source = zero
        if i < c.collapse_cells:
            source = source_lock
        h1, q1, drive = stage_one_update(h_c, q_c, f_mass_left, f_mom_left,
                                         f_mass_right, f_mom_right, dt, dx, i, c.axisymmetric,
                                         gravity_term, friction_term, h_dry, source)
        h_stage[m, i] = h1
        q_stage[m, i] = q1
        drive_stage[m, i] = drive
        if i == n - 1:
            outflow = f_mass_right
        f_mass_left = f_mass_right
        f_mom_left = f_mom_right
        h_c = h_d
        q_c = q_d
        u_c = u_d
        s_h_c = s_h_d
        s_u_c = s_u_d
        h_d = h_e
        q_d = q_e
        u_d = u_e
        dh_cd = dh_de
        du_cd = du_de
        i = i + 1
    return outflow


@wp.func
def serial_stage_two(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                      h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                      drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                      m: int, n: int, n_active: int, dt: Any, t: wp.float64, source_lock: Any,
                      uniform_friction: int, friction_member: Any, outflow: Any):
    """Stage two of advance_members_serial: fluxes from (h_stage, q_stage), (h, q) updated in
    place and recorded (``outflow``: stage one's mass flux through the chute end)."""
    half = type(dt)(0.5)
    zero = dt - dt
    h_dry = type(dt)(c.h_dry)
    dx = type(dt)(c.dx)
    beta = type(dt)(c.shape_factor)
    theta = type(dt)(c.limiter_theta)
    gravity_term = type(dt)(members.gravity_term[m])
    (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd,
     f_mom_left) = window_at_wall(h_stage, q_stage, m, n, h_dry, beta, theta, c.axisymmetric)
    f_mass_left = zero  # the back wall
    i = int(0)
    while i < n_active:
        h_e, q_e = load_cell(h_stage, q_stage, m, i + 2, n, h_dry, c.axisymmetric)
        u_e = velocity(h_e, q_e, h_dry)
        dh_de = h_e - h_d
        du_de = u_e - u_d
        s_h_d = limited_slope(dh_cd, dh_de, theta)
        s_u_d = limited_slope(du_cd, du_de, theta)
        f_mass_right, f_mom_right = face_flux(h_c, q_c, h_d, q_d, u_c, u_d, s_h_c,
                                                     s_u_c, s_h_d, s_u_d, h_dry, beta)
        h_old = h[m, i]
        q_old = q[m, i]
        friction_term = friction_member
        if uniform_friction == 0:
            friction_term = stage_two_friction_term(members, c, m, i, h_old, q_old,
                                                    h_c, q_c, t, h_dry)
        source = zero
        if i < c.collapse_cells:
            source = source_lock
        h_new, q_new = stage_two_update(h_old, q_old, h_c, drive_stage[m, i],
                                        f_mass_left, f_mom_left, f_mass_right, f_mom_right,
                                        dt, dx, i, c.axisymmetric, gravity_term,
                                        friction_term, h_dry, source)
        if i == n - 1:
            outflow = half * dt * (outflow + f_mass_right) * outlet_area(n, dx, c.axisymmetric)
        record_cell_update(members, c, m, i, n, h_old, h_new, q_new, h_dry, outflow)
        h[m, i] = h_new
        q[m, i] = q_new
        f_mass_left = f_mass_right
        f_mom_left = f_mom_right
        h_c = h_d
        q_c = q_d
        u_c = u_d
        s_h_c = s_h_d
        s_u_c = s_u_d
        h_d = h_e
        q_d = q_e
        u_d = u_e
        dh_cd = dh_de
        du_cd = du_de
        i = i + 1


@wp.kernel(enable_backward=False)
def advance_members_serial(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any),
                           snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                           members: Members, c: StepConstants, n_steps: int):
    """Up to n_steps Heun steps of one member (thread = member); stops with the member.

    Each stage is one sweep over the cells with a sliding window in local variables: every
    cell is loaded, its velocity, one-sided differences and limited slopes computed, and every
    interface flux computed once (the operations of interface_flux, in its order: bitwise
    equal to the "cell" shapes). ``while`` counters rather than ``range`` let the C++
    compiler treat the index as an induction variable (TOOLCHAIN.md)."""
    m = wp.tid()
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
        outflow = serial_stage_one(h, q, h_stage, q_stage, drive_stage, members, c, m, n, n_active,
                                   dt, t, source_lock, uniform_friction, friction_member)
        serial_stage_two(h, q, h_stage, q_stage, drive_stage, members, c, m, n, n_active, dt, t,
                         source_lock, uniform_friction, friction_member, outflow)
        finish_member_step(members, m, c)
        if members.snapshot_pending[m] >= 0:
            for k in range(n):
                copy_snapshot_cell(h, q, snapshot_h, snapshot_q, members, m, k)


# --------------------------------------------------------------------------- one thread per cell


@wp.func
def cell_is_idle(members: Members, c: StepConstants, m: int, i: int):
    return members.status[m] != RUNNING or i >= active_cells(members, m, c)


@wp.func
def stage_one_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                   h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                   drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                   m: int, i: int, f_mass_left: Any, f_mom_left: Any, f_mass_right: Any,
                   f_mom_right: Any):
    zero = h[m, i] - h[m, i]
    h_dry = type(zero)(c.h_dry)
    dt = type(zero)(members.dt[m])
    friction_term = cell_friction_term(members, c, m, i, h[m, i], q[m, i],
                                       cell_at_rest(h[m, i], q[m, i], h_dry), members.t[m], h_dry)
    h1, q1, drive = stage_one_update(h[m, i], q[m, i], f_mass_left, f_mom_left, f_mass_right,
                                     f_mom_right, dt, type(zero)(c.dx), i,
                                     c.axisymmetric, type(zero)(members.gravity_term[m]),
                                     friction_term, h_dry, collapse_source(members, c, m, i, dt))
    h_stage[m, i] = h1
    q_stage[m, i] = q1
    drive_stage[m, i] = drive
    if i == members.n_cells[m] - 1:
        members.outflow_step[m] = wp.float64(f_mass_right)  # completed in stage two


@wp.func
def stage_two_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                   h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                   drive_stage: wp.array2d(dtype=Any),
                   members: Members, c: StepConstants, m: int, i: int, f_mass_left: Any,
                   f_mom_left: Any, f_mass_right: Any, f_mom_right: Any):
    """Writes h, q of its own cell only (neighbours come from the stage arrays): safe in place."""
    zero = h[m, i] - h[m, i]
    h_dry = type(zero)(c.h_dry)
    dx = type(zero)(c.dx)
    dt = type(zero)(members.dt[m])
    n = members.n_cells[m]
    friction_term = stage_two_friction_term(members, c, m, i, h[m, i], q[m, i], h_stage[m, i],
                                            q_stage[m, i], members.t[m], h_dry)
    h_new, q_new = stage_two_update(h[m, i], q[m, i], h_stage[m, i], drive_stage[m, i],
                                    f_mass_left, f_mom_left, f_mass_right, f_mom_right, dt, dx, i,
                                    c.axisymmetric, type(zero)(members.gravity_term[m]),
                                    friction_term, h_dry, collapse_source(members, c, m, i, dt))
    outflow = zero
    if i == n - 1:
        outflow = type(zero)(0.5) * dt * (type(zero)(members.outflow_step[m]) + f_mass_right) \
            * outlet_area(n, dx, c.axisymmetric)
    record_cell_update(members, c, m, i, n, h[m, i], h_new, q_new, h_dry, outflow)
    h[m, i] = h_new
    q[m, i] = q_new


@wp.func
def cell_fluxes(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), members: Members,
                c: StepConstants, m: int, i: int):
    """Fluxes (mass, momentum) through cell i's left and right interfaces, from the state (h, q)."""
    h_dry = type(h[m, i])(c.h_dry)
    beta = type(h[m, i])(c.shape_factor)
    theta = type(h[m, i])(c.limiter_theta)
    n = members.n_cells[m]
    f_mass_left, f_mom_left = interface_flux(h, q, m, i, n, h_dry, beta, theta, c.axisymmetric)
    f_mass_right, f_mom_right = interface_flux(h, q, m, i + 1, n, h_dry, beta, theta,
                                               c.axisymmetric)
    return f_mass_left, f_mom_left, f_mass_right, f_mom_right


@wp.kernel(enable_backward=False)
def fused_stage_one_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    """Stage one, each cell computing its own two interface fluxes (every interface is
    computed twice, by its two cells): no flux arrays in global memory."""
    m, i = wp.tid()
    if cell_is_idle(members, c, m, i):
        return
    f_mass_left, f_mom_left, f_mass_right, f_mom_right = cell_fluxes(h, q, members, c, m, i)
    stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass_left, f_mom_left, f_mass_right, f_mom_right)


@wp.kernel(enable_backward=False)
def fused_stage_two_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                           h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                           drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, c, m, i):
        return
    f_mass_left, f_mom_left, f_mass_right, f_mom_right = cell_fluxes(h_stage, q_stage, members, c, m, i)
    stage_two_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass_left, f_mom_left, f_mass_right, f_mom_right)


@wp.kernel(enable_backward=False)
def interface_flux_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                          f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                          members: Members, c: StepConstants):
    """Shape "cell_split": fluxes through every interface 0..n_active, stored."""
    m, i = wp.tid()
    if members.status[m] != RUNNING or i > active_cells(members, m, c):
        return
    fm, fq = interface_flux(h, q, m, i, members.n_cells[m], type(h[m, 0])(c.h_dry),
                            type(h[m, 0])(c.shape_factor), type(h[m, 0])(c.limiter_theta),
                            c.axisymmetric)
    f_mass[m, i] = fm
    f_mom[m, i] = fq


@wp.kernel(enable_backward=False)
def stage_one_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, c, m, i):
        return
    stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass[m, i], f_mom[m, i], f_mass[m, i + 1], f_mom[m, i + 1])


@wp.kernel(enable_backward=False)
def stage_two_kernel(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any),
                     f_mass: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                     members: Members, c: StepConstants):
    m, i = wp.tid()
    if cell_is_idle(members, c, m, i):
        return
    stage_two_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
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
        wp.overload(stage_two_kernel, {"h": a2, "q": a2, "h_stage": a2, "q_stage": a2,
                                       "drive_stage": a2,
                                       "f_mass": a2, "f_mom": a2, "members": Members,
                                       "c": StepConstants})
        wp.overload(snapshot_kernel, {"h": a2, "q": a2, "snapshot_h": a3, "snapshot_q": a3,
                                      "members": Members})


overload_kernels()
