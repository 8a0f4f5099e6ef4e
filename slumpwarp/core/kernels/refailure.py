"""Refailure bookkeeping as Warp functions: each cell's rest/motion state after a step
(record_refailure_cell) and, per member, the events and the front's first arrest from the
step's reductions (finish_refailure_step). Only with StepConstants.track_refailure."""

from __future__ import annotations

from typing import Any

import warp as wp

from .codes import (CELL_DEPOSITED, CELL_FLOWING, CELL_REMOBILISED, CELL_UNTOUCHED, NO_CELL,
                    NO_EVENT, REFAILURE_EVENT, SURGE_EVENT)
from .structs import Members, StepConstants


@wp.func
def remobilising(q_new: Any, c: StepConstants):
    """May a deposited cell moving with q_new count as remobilised: |q| above
    Rheology.refailure_min_discharge (0: any q != 0)? Below it the cell creeps and stays
    deposited."""
    return wp.abs(q_new) > type(q_new)(c.refailure_min_discharge)


@wp.func
def next_cell_state(members: Members, c: StepConstants, m: int, i: int, state: int, wet: bool,
                    moving: bool, strong: bool, t_end: wp.float64):
    """The cell's rest/motion state after the step [.., t_end] from its state before
    (``state``) and whether it is wet and moving now (``strong``: fast enough to remobilise,
    remobilising); counts a remobilisation (integer atomics and min/max only: the per-member
    results do not depend on thread order) and records when a cell came to rest."""
    if moving:
        if state == CELL_DEPOSITED:
            if not strong:
                state = CELL_DEPOSITED  # creep below refailure_min_discharge: still deposited
            elif t_end - members.rest_start[m, i] >= c.refailure_min_rest:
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
    return state


@wp.func
def record_refailure_cell(members: Members, c: StepConstants, m: int, i: int, h_new: Any,
                          q_new: Any, h_dry: Any):
    """The cell's rest/motion state after a step; integer atomics and min/max only, so the
    per-member results do not depend on thread order."""
    t_end = members.t[m] + members.dt[m]
    wet = h_new > h_dry
    moving = wet and q_new != type(h_new)(0.0)
    members.cell_state[m, i] = next_cell_state(members, c, m, i, members.cell_state[m, i], wet,
                                               moving, remobilising(q_new, c), t_end)
    if moving and i > members.moving_end[m]:  # a plain read first, as in record_cell_update
        wp.atomic_max(members.moving_end, m, i)
    if h_new > type(h_new)(c.runout_threshold) and i > members.front_next[m]:
        wp.atomic_max(members.front_next, m, i)


@wp.func
def refailure_cell(members: Members, c: StepConstants, m: int, i: int, h_new: Any, q_new: Any,
                   h_dry: Any, runout_threshold: Any, t_end: wp.float64, moving_end: int,
                   front_next: int):
    """record_refailure_cell for a thread that sweeps a member's cells in order
    (advance_members_serial): the cell's state stored only where it changes, and the step's
    last moving cell and last cell deeper than ``runout_threshold`` (the state's precision)
    kept in the thread (returned; store_refailure_reductions stores them once after the
    sweep). The same values: a max over the cells whatever their order."""
    wet = h_new > h_dry
    moving = wet and q_new != type(h_new)(0.0)
    state = members.cell_state[m, i]
    if wet:  # a dry cell's state stays
        new_state = next_cell_state(members, c, m, i, state, wet, moving, remobilising(q_new, c),
                                    t_end)
        if new_state != state:
            members.cell_state[m, i] = new_state
    if moving and i > moving_end:
        moving_end = i
    if h_new > runout_threshold and i > front_next:
        front_next = i
    return moving_end, front_next


@wp.func
def store_refailure_reductions(members: Members, m: int, moving_end: int, front_next: int):
    members.moving_end[m] = moving_end
    members.front_next[m] = front_next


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
