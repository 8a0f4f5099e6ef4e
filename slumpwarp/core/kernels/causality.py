"""Causality at resting/moving faces as Warp functions: what a resting cell may know of a moving
neighbour (physics.resting_face_flux).

A moving cell's motion began at ``Members.moving_since``, from the depth ``Members.start_depth``.
Until that motion has crossed the cell at its fastest wave speed (its crossing time) a resting
neighbour feels the face as it was before the cell moved; else a failure front could outrun the
characteristic (docs/numerics.md, retrogressive failure). Stage two writes moving_since and
start_depth, so in the cell shapes stage one stores what stage two's fluxes read of them
(``crossing_time`` and ``depth_before``): no kernel reads what another of its threads writes.
The member kernel's single thread per member stores nothing: it computes a cell's disturbance
only at a face between a resting and a moving cell, in stage two from the start state its
sweep has not yet overwritten (``start_disturbance``, ``record_motion_start_in_sweep``)."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import motion_crossing_time
from .boundaries import is_periodic, periodic_cell
from .codes import MOVING_BEFORE_START, NOT_MOVING
from .structs import Members, StepConstants


@wp.func
def state_cell(c: StepConstants, i: int, n: int):
    """The real cell whose causality state cell i has: i itself, the cell a ghost of a periodic
    chute copies (it shares faces with cells other than that one), or -1 for any other ghost,
    whose motion has crossed it long ago (a wall's or an open end's ghost has its mirror's
    motion, and the only real cell it shares a face with is its mirror; an inflow has moved
    since before the start). -1 for every cell without the rule (Numerics(causality=False))."""
    if c.causality == 0:
        return -1
    if i < 0 or i >= n:
        if is_periodic(c):
            return periodic_cell(i, n)
        return -1
    return i


@wp.func
def disturbance(members: Members, c: StepConstants, m: int, i: int, n: int, h_cell: Any,
                q_cell: Any, dx: wp.float64, h_dry: Any, beta: Any, stage: int):
    """(crossing time, depth before it moved) of cell i for the step in progress: in stage one
    from the start state (h_cell, q_cell), in stage two what stage one stored. A resting cell:
    never crossed, its own depth; a cell without a state of its own (state_cell): crossed long
    ago."""
    j = state_cell(c, i, n)
    if j < 0:
        return MOVING_BEFORE_START, h_cell
    if stage == 2:
        return members.crossing_time[m, j], type(h_cell)(members.depth_before[m, j])
    if q_cell == type(q_cell)(0.0):
        return NOT_MOVING, h_cell
    return (motion_crossing_time(members.moving_since[m, j], h_cell, q_cell, dx, h_dry, beta),
            type(h_cell)(members.start_depth[m, j]))


@wp.func
def stored_crossing(members: Members, c: StepConstants, m: int, i: int, n: int):
    """Stage two: cell i's crossing time as stage one stored it (disturbance's, stage 2)."""
    j = state_cell(c, i, n)
    if j < 0:
        return MOVING_BEFORE_START
    return members.crossing_time[m, j]


@wp.func
def store_disturbance(members: Members, m: int, i: int, crossing: wp.float64, depth_before: Any):
    """Stage one: cell i's disturbance (from the step's start state), for stage two."""
    members.crossing_time[m, i] = crossing
    members.depth_before[m, i] = wp.float64(depth_before)


@wp.func
def crossed_by(crossing: wp.float64, t_end: wp.float64):
    """1 if a cell's motion has crossed it by the step's end t_end."""
    if crossing <= t_end:
        return int(1)
    return int(0)


@wp.func
def start_disturbance(members: Members, c: StepConstants, m: int, i: int, n: int,
                      h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), h_cell: Any,
                      dx: wp.float64, h_dry: Any, beta: Any, crossing_wrap: wp.float64,
                      before_wrap: Any):
    """disturbance(stage 1) of cell i from the step's start state in the arrays (h, q), for a
    sweep that updates them in place (advance_members_serial's stage two, whose window holds
    stage one's state): cell i must not have been updated yet. ``h_cell``: the cell's value in
    the sweep's window (what a ghost without a state of its own returns); ``crossing_wrap``,
    ``before_wrap``: cell 0's, taken before the sweep updated it, for the ghost beyond a
    periodic chute's end that copies it."""
    j = state_cell(c, i, n)
    if j < 0:
        return MOVING_BEFORE_START, h_cell
    if i >= n:
        return crossing_wrap, before_wrap
    return disturbance(members, c, m, j, n, h[m, j], q[m, j], dx, h_dry, beta, 1)


@wp.func
def motion_start(t: wp.float64, t_end: wp.float64, crossing_left: wp.float64,
                 crossing_right: wp.float64):
    """When a cell set moving in the step [t, t_end] began to move: t, or later, the latest of
    its neighbours' crossing times that fell inside the step (record_motion_start)."""
    start = t
    if crossing_left <= t_end and crossing_left > start:
        start = crossing_left
    if crossing_right <= t_end and crossing_right > start:
        start = crossing_right
    return start


@wp.func
def record_motion_start(members: Members, c: StepConstants, m: int, i: int, n: int, h_old: Any,
                        q_old: Any, q_new: Any, t: wp.float64, t_end: wp.float64):
    """After the step [t, t_end] (in stage two): when and from what depth (h_old) the cell began
    to move, NOT_MOVING once it rests; written only when that changes. A cell set moving in
    this step began at t, or later, at the latest crossing time of a neighbour's motion that
    fell inside the step: the time the disturbance reached it. Recording that time, not the
    step's start, keeps the step's granularity from accumulating along a failure front (which
    ran at about 0.92 of the wave speed, a fraction set by the CFL number). The neighbours'
    crossing times are read only then, from stage one's copy."""
    zero = type(q_old)(0.0)
    if q_new == zero:
        if q_old != zero:
            members.moving_since[m, i] = NOT_MOVING
    elif q_old == zero:
        members.moving_since[m, i] = motion_start(t, t_end, stored_crossing(members, c, m, i - 1, n),
                                                  stored_crossing(members, c, m, i + 1, n))
        members.start_depth[m, i] = wp.float64(h_old)


@wp.func
def record_motion_start_in_sweep(members: Members, c: StepConstants, m: int, i: int, n: int,
                                 h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                                 h_old: Any, q_old: Any, q_new: Any, t: wp.float64,
                                 t_end: wp.float64, crossing_left: wp.float64, dx: wp.float64,
                                 h_dry: Any, beta: Any, crossing_wrap: wp.float64):
    """record_motion_start for a sweep that updates (h, q) in place cell by cell
    (advance_members_serial's stage two) and keeps no stored crossing times: the left
    neighbour's crossing time comes in (``crossing_left``: the sweep took it from cell i - 1's
    start state before updating it), the right neighbour's is computed from its start state,
    still in (h, q) (start_disturbance; ``crossing_wrap``: cell 0's, for a periodic chute).
    The same values as stage one's stored copy."""
    zero = type(q_old)(0.0)
    if q_new == zero:
        if q_old != zero:
            members.moving_since[m, i] = NOT_MOVING
    elif q_old == zero:
        crossing_right, unused = start_disturbance(members, c, m, i + 1, n, h, q, h_old, dx, h_dry,
                                                   beta, crossing_wrap, h_old)
        members.moving_since[m, i] = motion_start(t, t_end, crossing_left, crossing_right)
        members.start_depth[m, i] = wp.float64(h_old)
