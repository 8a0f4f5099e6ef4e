"""Per-member bookkeeping as Warp functions: the reductions of a cell update
(record_cell_update, order-independent atomics; reduce_cell, the same in one thread), the cells a step can change, and after a
step (finish_member_step) the clock, the wall arrest, the rest, fault and limit status and
the next time step; the snapshot copy."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import shaped_wave_speed, wave_speed
from .boundaries import has_wall, inflow_on, is_periodic, left_in_effect
from .codes import (ARRESTED, BOUNDARY_INFLOW, BOUNDARY_OPEN, FAILED, LEFT_CHUTE, LIMIT_REACHED,
                    REASON_ALL_MASS_LEFT, REASON_NEGATIVE_DEPTH, REASON_NO_MASS_MOVING, REASON_NONE,
                    REASON_NOT_FINITE, REASON_STEP_LIMIT, REASON_TIME_LIMIT, REASON_VELOCITY_BLOWUP,
                    RUNNING, WET_MARGIN)
from .refailure import finish_refailure_step, record_refailure_cell
from .structs import Members, StepConstants


@wp.func
def wall_cell_changed(h_old: Any, h_new: Any, q_new: Any):
    if h_new != h_old or q_new != type(h_new)(0.0):
        return 1
    return 0


@wp.func
def active_cells(members: Members, m: int, c: StepConstants):
    """Cells this step can change: up to WET_MARGIN beyond the last wet cell (and the lock
    while the collapse source feeds it); every cell of a periodic chute, whose wet end is
    also behind its back. (An inflow wets cells from x = 0 on: within the same margin.)"""
    if is_periodic(c):
        return members.n_cells[m]
    n_active = wp.min(members.n_cells[m], members.wet_end[m] + WET_MARGIN)
    if members.t[m] < members.collapse_time[m]:
        n_active = wp.max(n_active, wp.min(members.n_cells[m], c.collapse_cells + WET_MARGIN))
    return n_active


@wp.func
def finish_member_step(members: Members, m: int, c: StepConstants):
    """After a step: advance the clock, classify the member, choose its next dt."""
    left = left_in_effect(c, members.t[m])  # the step's
    if left == BOUNDARY_INFLOW:  # the step's mass in: the prescribed flux over the whole step
        members.mass_inflow[m] = members.mass_inflow[m] + members.dt[m] * c.inflow_discharge
    t, step = advance_member_clock(members, m, c)
    members.mass_out[m] = members.mass_out[m] + members.outflow_step[m]
    if left == BOUNDARY_OPEN:
        members.mass_out[m] = members.mass_out[m] + members.outflow_back_step[m]
    record_wall_arrest(members, m, t)
    record_bulk_motion(members, m, c, t)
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
    """The time and step count at the end of the step. Where the step passed snapshot
    times, snapshots [snapshot_pending, next_snapshot) are to be interpolated inside it
    (blend_snapshot_cell): steps are never shortened to land on a snapshot time, so
    recording changes no result."""
    t_start = members.t[m]
    t = t_start + members.dt[m]
    members.snapshot_pending[m] = -1
    if members.crossing[m] == 1:
        k = members.next_snapshot[m]
        members.snapshot_pending[m] = k
        while k < c.n_snapshots and c.snapshot_times[k] <= t:
            k = k + 1
        members.next_snapshot[m] = k
        members.t_step_start[m] = t_start
        members.crossing[m] = 0
    members.t[m] = t
    step = members.step[m] + 1
    members.step[m] = step
    return t, step


@wp.func
def record_wall_arrest(members: Members, m: int, t: wp.float64):
    """Wall: the time the back-wall cell came to rest for the last time, once a step leaves
    it unchanged. Its velocity alone is not enough: a cell with q = 0 still drains into a
    moving neighbour, so the wall depth is final only once h stops changing too
    (docs/numerics.md). Friction stops the cell inside a step (q is clipped to 0 at the
    step's end), so where the last step that changed it brought a decelerating q to 0, the
    rest time is where q, continued at the step before's rate, reaches 0 within that step:
    the end of a step would put a jitter of one step (O(dx)) on the grid-convergence of
    t_wall_arrest (docs/validation.md)."""
    q_end = members.wall_discharge[m]
    q_start = members.wall_discharge_last[m]
    if members.wall_changed[m] == 1:
        members.wall_moving[m] = 1
        dt = members.dt[m]
        rest_time = t
        rate = members.wall_discharge_rate[m]
        if q_end == wp.float64(0.0) and q_start * rate < wp.float64(0.0):
            rest_time = wp.min(t, t - dt - q_start / rate)
        members.wall_rest_time[m] = rest_time
        members.wall_discharge_rate[m] = (q_end - q_start) / dt
    elif members.wall_moving[m] == 1:
        members.wall_moving[m] = 0
        members.t_wall_arrest[m] = members.wall_rest_time[m]
    members.wall_discharge_last[m] = q_end


@wp.func
def record_bulk_motion(members: Members, m: int, c: StepConstants, t: wp.float64):
    """t_bulk_stop: the end of the last step in which some cell's discharge |q| exceeded
    stop_discharge, from the step's largest |q| (the reduction rest_status reads). Exact rest
    (t_stop) asks for |q| = 0, which a rate law's deposit reaches only as the steady-depth
    tolerance allows (it creeps towards rest exponentially), so t_stop depends on the grid
    there; a discharge threshold ends that tail where it carries no mass to speak of
    (docs/calibration.md, "A grid-converged stop time")."""
    if members.q_abs_max[m] > c.stop_discharge:
        members.t_bulk_stop[m] = t


@wp.func
def rest_status(members: Members, m: int, c: StepConstants, t: wp.float64):
    """(status, reason) from rest: ARRESTED once a step starts and ends with every cell
    exactly at rest (no mass moves between resting cells: the state is final), or once no
    depth has changed for steady_depth_time (REASON_NO_MASS_MOVING); else RUNNING. Never
    while an inflow still feeds the chute (it will move what rests)."""
    zero = wp.float64(0.0)
    status = RUNNING
    reason = REASON_NONE
    may_stop = t >= members.hold_until[m] and not inflow_on(c, t)
    if members.q_abs_max[m] == zero and may_stop:
        if members.was_at_rest[m] == 1:
            status = ARRESTED
            members.t_stop[m] = members.rest_since[m]
        else:
            members.rest_since[m] = t
        members.was_at_rest[m] = 1
    else:
        members.was_at_rest[m] = 0
    # No mass moves: with no flux through the back wall, a step that leaves every depth
    # unchanged had (to round-off) zero mass flux through every face, so the deposit is
    # static and has arrested, even with q != 0 somewhere. A counted diagnostic: before
    # issue 24 HLL between resting and moving cells could hold such a state for ever on a
    # patch where gravity beats friction; the resting-face flux no longer does. It needs a
    # wall at one end (has_wall): a steady flow through a periodic chute, or from an inflow
    # to an open end, changes no depth either, and moves mass through every face.
    if members.depth_changed[m] == 1 or not may_stop:
        members.depth_steady_since[m] = t
    elif status == RUNNING and c.steady_depth_time > zero and has_wall(c, left_in_effect(c, t)):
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
    (the initial layer's and what an inflow brought, once the inflow is off) through the open
    ends or reached its time or step limit (a periodic flow that never stops: the time limit)."""
    speed = members.speed_next[m]
    if not wp.isfinite(speed) or not wp.isfinite(members.h_min[m]):
        return FAILED, REASON_NOT_FINITE
    if members.h_min[m] < -c.h_dry:
        return FAILED, REASON_NEGATIVE_DEPTH
    if speed > c.velocity_blowup:
        return FAILED, REASON_VELOCITY_BLOWUP
    if status == RUNNING:
        supplied = members.lock_mass[m] + members.mass_inflow[m]
        if members.mass_out[m] >= supplied * wp.float64(1.0 - 1.0e-9) and not inflow_on(c, t):
            members.t_stop[m] = t
            return LEFT_CHUTE, REASON_ALL_MASS_LEFT
        if t >= members.t_max[m] * wp.float64(1.0 - 1.0e-12):
            return LIMIT_REACHED, REASON_TIME_LIMIT
        if step >= c.max_steps:
            return LIMIT_REACHED, REASON_STEP_LIMIT
    return status, reason


@wp.func
def next_time_step(members: Members, m: int, c: StepConstants, t: wp.float64):
    """The member's CFL step from this step's largest wave speed, not past t_max; a step
    that will pass the next snapshot time is flagged in members.crossing. While an inflow
    feeds the chute its state's speed counts too (it enters the first cell), and no step
    passes the time it shuts off: an inflow feeds a whole step or none of it."""
    speed = members.speed_next[m]
    feeding = inflow_on(c, t)
    if feeding:
        speed = wp.max(speed, cell_wave_speed(c.inflow_depth, c.inflow_discharge, c.h_dry,
                                              c.shape_factor))
    dt_next = wp.min(c.cfl * c.dx / wp.max(speed, wp.float64(1.0e-30)), members.t_max[m] - t)
    if feeding:
        dt_next = wp.min(dt_next, c.inflow_until - t)
    if t < members.collapse_time[m]:
        # the source adds depth the CFL speed of this state does not see: bound the step by
        # the speed of the full lock (|u| + sqrt(h) <= 3 for h <= 1, u <= 2)
        dt_next = wp.min(dt_next, c.cfl * c.dx / wp.float64(3.0))
    k = members.next_snapshot[m]
    if k < c.n_snapshots:
        if t + dt_next >= c.snapshot_times[k]:
            members.crossing[m] = 1
    return dt_next


@wp.func
def reset_member_reductions(members: Members, m: int):
    zero = wp.float64(0.0)
    members.speed_next[m] = zero
    members.q_abs_max[m] = zero
    members.h_min[m] = zero
    members.wet_next[m] = 0
    members.outflow_step[m] = zero
    members.outflow_back_step[m] = zero


@wp.func
def cell_wave_speed(h: Any, q: Any, h_dry: Any, beta: Any):
    """The CFL speed of a cell (float64), for the step's largest wave speed."""
    if beta == type(h)(1.0):
        return wp.float64(wave_speed(h, q, h_dry))
    return wp.float64(shaped_wave_speed(h, q, h_dry, beta))


@wp.func
def is_finite(x: Any):
    """wp.isfinite(x) without a call: x - x is exactly 0 for every finite x and NaN for an
    infinity or a NaN. On the CPU wp.isfinite is a call into Warp's runtime (crt.h's
    _wp_isfinite, floats widened to double): in a loop over cells the compiler then keeps
    no floating-point value in a register across it (every vector register is caller-saved),
    and the member kernel spent a fifth of its instructions on the calls and the spills
    around them (docs/performance.md, issue 26)."""
    return x - x == type(x)(0.0)


@wp.func
def sticky_speed(speed: wp.float64):
    """A cell's wave speed for the step's maximum: +inf where it is not finite. A NaN would be
    lost in a max (max(x, NaN) keeps x in Warp's CPU max and atomic_max) and the member would
    run on with NaN depths; +inf stays the maximum whatever else is reduced with it, and
    fault_or_limit_status reads it as REASON_NOT_FINITE."""
    if is_finite(speed):
        return speed
    return wp.float64(wp.inf)


@wp.func
def sticky_depth(h: Any):
    """A cell's depth for the step's minimum h_min (0 where it is >= 0, which cannot lower the
    minimum, reset to 0 each step): -inf where it is not finite, which stays the minimum
    (sticky_speed's reason) and reads as REASON_NOT_FINITE, not as a negative depth."""
    if not is_finite(h):
        return wp.float64(-wp.inf)
    if h < type(h)(0.0):
        return wp.float64(h)
    return wp.float64(0.0)


@wp.func
def depth_moved(h_old: Any, h_new: Any, depth_tolerance: wp.float64):
    """1 if a cell's depth changed in a step by more than depth_tolerance (the steady-depth
    rate times the step; 0: any change), for rest_status's steady-depth diagnostic. A NaN
    is no change here: fault_or_limit_status ends such a member."""
    if wp.float64(wp.abs(h_new - h_old)) > depth_tolerance:
        return int(1)
    return int(0)


@wp.func
def record_cell_update(members: Members, c: StepConstants, m: int, i: int, n: int, h_old: Any,
                       h_new: Any, q_new: Any, h_dry: Any, outflow_step: Any):
    """Per-member reductions of a stage-two cell update (order-independent atomics).
    ``outflow_step``: the mass that left through the chute end this step (last cell only).

    Each atomic is skipped where a plain read shows it cannot change the value: within a
    step the reductions only grow, so a stale read can cost an atomic but never lose one,
    and the thousands of cells of one member no longer queue on one address (on CUDA the
    stage-two kernel took 12x the time of stage one, ncu: docs/gpu)."""
    speed = sticky_speed(cell_wave_speed(h_new, q_new, h_dry, type(h_new)(c.shape_factor)))
    if speed > members.speed_next[m]:
        wp.atomic_max(members.speed_next, m, speed)
    q_abs = wp.float64(wp.abs(q_new))
    if q_abs > members.q_abs_max[m] or not is_finite(q_abs):
        wp.atomic_max(members.q_abs_max, m, q_abs)
    h_low = sticky_depth(h_new)
    if h_low < members.h_min[m]:
        wp.atomic_min(members.h_min, m, h_low)
    if h_new > h_dry and i > members.wet_next[m]:
        wp.atomic_max(members.wet_next, m, i)
    if i == 0:
        members.wall_changed[m] = wall_cell_changed(h_old, h_new, q_new)
        members.wall_discharge[m] = wp.float64(q_new)
    if members.depth_changed[m] == 0 and depth_moved(h_old, h_new,
                                                     c.steady_depth_rate * members.dt[m]):
        members.depth_changed[m] = 1  # every writer writes 1: no race on the value
    if i == n - 1:
        members.outflow_step[m] = wp.float64(outflow_step)  # one thread per member: no race
    if c.track_refailure != 0:
        record_refailure_cell(members, c, m, i, h_new, q_new, h_dry)


@wp.func
def reduce_cell(speed_max: wp.float64, q_abs_max: wp.float64, h_min: wp.float64, wet_last: int,
                depth_changed: int, h_rest_max: Any, i: int, h_old: Any, h_new: Any, q_new: Any,
                h_dry: Any, beta: Any, depth_tolerance: wp.float64):
    """bookkeeping.record_cell_update's per-member reductions, kept in the member's thread:
    the same comparisons and the same max/min (Warp's CPU atomic_max/min store max/min of
    the old value and the new one; non-finite values enter as sticky_speed's and
    sticky_depth's infinities), so the same values, without a
    read-modify-write of the member arrays for every cell.

    A cell at rest (q = 0) with a finite depth h >= 0 adds nothing to |q| and h_min, and its
    CFL speed is sqrt(h), which grows with h: it only raises ``h_rest_max`` (the state's
    precision), whose speed fold_resting_speed takes once after the sweep, the same maximum
    without a square root and a division for every resting cell."""
    zero = type(h_new)(0.0)
    if q_new == zero and is_finite(h_new) and h_new >= zero:
        if h_new > h_rest_max:
            h_rest_max = h_new
    else:
        speed = sticky_speed(cell_wave_speed(h_new, q_new, h_dry, beta))
        if speed > speed_max:
            speed_max = wp.max(speed_max, speed)
        q_abs = wp.float64(wp.abs(q_new))
        if q_abs > q_abs_max or not is_finite(q_abs):
            q_abs_max = wp.max(q_abs_max, q_abs)
        h_low = sticky_depth(h_new)
        if h_low < h_min:
            h_min = wp.min(h_min, h_low)
    if h_new > h_dry and i > wet_last:
        wet_last = i
    if depth_moved(h_old, h_new, depth_tolerance) == 1:
        depth_changed = 1
    return speed_max, q_abs_max, h_min, wet_last, depth_changed, h_rest_max


@wp.func
def fold_resting_speed(speed_max: wp.float64, h_rest_max: Any, h_dry: Any, beta: Any):
    """The step's largest CFL speed with that of its deepest resting cell (reduce_cell): the
    speed of the state (h_rest_max, 0), as reduce_cell would have reduced it."""
    speed = sticky_speed(cell_wave_speed(h_rest_max, type(h_rest_max)(0.0), h_dry, beta))
    if speed > speed_max:
        speed_max = wp.max(speed_max, speed)
    return speed_max


@wp.func
def store_member_reductions(members: Members, m: int, speed_max: wp.float64,
                            q_abs_max: wp.float64, h_min: wp.float64, wet_last: int,
                            depth_changed: int):
    members.speed_next[m] = speed_max
    members.q_abs_max[m] = q_abs_max
    members.h_min[m] = h_min
    members.wet_next[m] = wet_last
    members.depth_changed[m] = depth_changed


@wp.func
def save_snapshot_start_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                             snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                             members: Members, c: StepConstants, m: int, i: int):
    """Before a step that passes snapshot times: cell i's state at the step's start, into
    every snapshot the step passes (blend_snapshot_cell completes them after the step)."""
    if members.crossing[m] == 1 and i < members.n_cells[m]:
        t_end = members.t[m] + members.dt[m]
        k = members.next_snapshot[m]
        while k < c.n_snapshots and c.snapshot_times[k] <= t_end:
            snapshot_h[m, k, i] = h[m, i]
            snapshot_q[m, k, i] = q[m, i]
            k = k + 1


@wp.func
def blend_snapshot_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                        snapshot_h: wp.array3d(dtype=Any), snapshot_q: wp.array3d(dtype=Any),
                        members: Members, c: StepConstants, m: int, i: int):
    """After a step that passed snapshot times t_k: the state at t_k, linear in time between
    the step's start (saved in the snapshot) and its end (second order, as Heun's step)."""
    k = members.snapshot_pending[m]
    if k >= 0 and i < members.n_cells[m]:
        t_start = members.t_step_start[m]
        t_end = members.t[m]
        while k < members.next_snapshot[m]:
            w = type(h[m, i])((c.snapshot_times[k] - t_start) / (t_end - t_start))
            h_start = snapshot_h[m, k, i]
            q_start = snapshot_q[m, k, i]
            snapshot_h[m, k, i] = h_start + w * (h[m, i] - h_start)
            snapshot_q[m, k, i] = q_start + w * (q[m, i] - q_start)
            k = k + 1
