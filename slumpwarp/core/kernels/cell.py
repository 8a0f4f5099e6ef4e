"""Launch shape "cell": one thread per (member, cell), each computing its own two interface
fluxes (every interface is computed twice, by its two cells); three launches a step
(``fused_stage_one_kernel``, ``fused_stage_two_kernel``, ``finish_step_kernel``), no host
synchronisation, recordable in a CUDA graph. For CUDA. The cell updates and the per-member
kernels (finish_step_kernel, snapshot_start_kernel, snapshot_kernel) serve the "cell_split" shape too.

Every kernel of these shapes takes ``active``, the members it runs: launch row k is member
``active[k]`` (launch dim (len(active), cells) or len(active)). The solver drops stopped
members from it (SlumpSolver.compact); a thread reads and writes only its own member's
entries (the per-member atomics index by the member), so no result depends on the rows
launched."""

from __future__ import annotations

from typing import Any

import warp as wp

from .bookkeeping import (active_cells, blend_snapshot_cell, finish_member_step, record_cell_update,
                          save_snapshot_start_cell)
from .boundaries import counts_outflow_at_end, left_in_effect, outflow_through_back
from .causality import disturbance, record_motion_start, store_disturbance
from .closures import cell_at_rest, cell_friction_term, collapse_source, stage_two_friction_term
from .codes import BOUNDARY_OPEN, RUNNING
from .scheme import (interface_flux, outlet_area, stage_one_update, stage_two_friction,
                     stage_two_impulses)
from .structs import Members, StepConstants
from .viscosity import store_viscous_cell, viscous_member


@wp.func
def cell_is_idle(members: Members, c: StepConstants, m: int, i: int):
    return members.status[m] != RUNNING or i >= active_cells(members, m, c)


@wp.func
def store_start_disturbance(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), members: Members,
                            c: StepConstants, m: int, i: int):
    """Stage one: causality.store_disturbance of cell i, for every cell of a running member,
    idle ones too (stage two reads the first idle cell's as a neighbour's)."""
    if members.status[m] != RUNNING or i >= members.n_cells[m]:
        return
    zero = h[m, i] - h[m, i]
    crossing, depth_before = disturbance(members, c, m, i, members.n_cells[m], h[m, i], q[m, i],
                                         c.dx, type(zero)(c.h_dry), type(zero)(c.shape_factor), 1)
    store_disturbance(members, m, i, crossing, depth_before)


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
    if i == members.n_cells[m] - 1 and counts_outflow_at_end(c):
        members.outflow_step[m] = wp.float64(f_mass_right)  # completed in stage two
    if i == 0 and left_in_effect(c, members.t[m]) == BOUNDARY_OPEN:
        members.outflow_back_step[m] = wp.float64(f_mass_left)  # completed in stage two


@wp.func
def stage_two_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                   h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                   drive_stage: wp.array2d(dtype=Any),
                   members: Members, c: StepConstants, m: int, i: int, f_mass_left: Any,
                   f_mom_left: Any, f_mass_right: Any, f_mom_right: Any):
    """Writes h, q of its own cell only (neighbours come from the stage arrays): safe in place.
    A viscous member's cell stores h*, p and T instead (kernels.viscosity)."""
    zero = h[m, i] - h[m, i]
    h_dry = type(zero)(c.h_dry)
    dx = type(zero)(c.dx)
    dt = type(zero)(members.dt[m])
    n = members.n_cells[m]
    friction_term = stage_two_friction_term(members, c, m, i, h[m, i], q[m, i], h_stage[m, i],
                                            q_stage[m, i], members.t[m], h_dry)
    h_new, q_driven, threshold = stage_two_impulses(
        h[m, i], q[m, i], h_stage[m, i], drive_stage[m, i], f_mass_left, f_mom_left,
        f_mass_right, f_mom_right, dt, dx, i, c.axisymmetric, type(zero)(members.gravity_term[m]),
        friction_term, collapse_source(members, c, m, i, dt))
    outflow = zero
    if i == n - 1 and counts_outflow_at_end(c):
        outflow = type(zero)(0.5) * dt * (type(zero)(members.outflow_step[m]) + f_mass_right) \
            * outlet_area(n, dx, c.axisymmetric)
    if i == 0 and left_in_effect(c, members.t[m]) == BOUNDARY_OPEN:
        members.outflow_back_step[m] = wp.float64(outflow_through_back(
            type(zero)(members.outflow_back_step[m]), f_mass_left, dt))
    if viscous_member(members, c, m) != 0:
        # friction comes with the viscous impulse (viscosity.viscous_step_kernel, which records
        # and writes the cell); (h, q) stay the step's start until then
        store_viscous_cell(members, m, i, h_new, q_driven, threshold)
        if i == n - 1:
            members.outflow_step[m] = wp.float64(outflow)
        return
    q_new = stage_two_friction(h_new, q_driven, threshold, h_dry, h[m, i], q[m, i])
    record_cell_update(members, c, m, i, n, h[m, i], h_new, q_new, h_dry, outflow)
    record_motion_start(members, c, m, i, n, h[m, i], q[m, i], q_new, members.t[m],
                        members.t[m] + members.dt[m])
    h[m, i] = h_new
    q[m, i] = q_new


@wp.func
def cell_fluxes(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), members: Members,
                c: StepConstants, m: int, i: int, stage: int):
    """Fluxes (mass, momentum as cell i feels it) through cell i's left and right interfaces,
    from the state (h, q) of Heun stage ``stage``."""
    h_dry = type(h[m, i])(c.h_dry)
    beta = type(h[m, i])(c.shape_factor)
    theta = type(h[m, i])(c.limiter_theta)
    n = members.n_cells[m]
    left = left_in_effect(c, members.t[m])
    f_mass_left, f_mom_of_left_cell, f_mom_left = interface_flux(
        h, q, m, i, n, h_dry, beta, theta, c, left, members, members.t[m] + members.dt[m], stage)
    f_mass_right, f_mom_right, f_mom_of_right_cell = interface_flux(
        h, q, m, i + 1, n, h_dry, beta, theta, c, left, members, members.t[m] + members.dt[m],
        stage)
    return f_mass_left, f_mom_left, f_mass_right, f_mom_right


@wp.func
def fused_cell_stage(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants,
                     m: int, i: int, stage: int):
    """Heun stage ``stage`` (1 or 2, a literal in each kernel) of cell i, computing its own two
    interface fluxes from that stage's input state."""
    if stage == 1:
        store_start_disturbance(h, q, members, c, m, i)
    if cell_is_idle(members, c, m, i):
        return
    if stage == 1:
        f_mass_left, f_mom_left, f_mass_right, f_mom_right = cell_fluxes(h, q, members, c, m, i, 1)
        stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                       f_mass_left, f_mom_left, f_mass_right, f_mom_right)
    else:
        f_mass_left, f_mom_left, f_mass_right, f_mom_right = cell_fluxes(h_stage, q_stage, members,
                                                                         c, m, i, 2)
        stage_two_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                       f_mass_left, f_mom_left, f_mass_right, f_mom_right)


@wp.kernel(enable_backward=False)
def fused_stage_one_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                           q: wp.array2d(dtype=Any), h_stage: wp.array2d(dtype=Any),
                           q_stage: wp.array2d(dtype=Any), drive_stage: wp.array2d(dtype=Any),
                           members: Members, c: StepConstants):
    """Stage one, each cell computing its own two interface fluxes (every interface is
    computed twice, by its two cells): no flux arrays in global memory."""
    k, i = wp.tid()
    m = active[k]
    fused_cell_stage(h, q, h_stage, q_stage, drive_stage, members, c, m, i, 1)


@wp.kernel(enable_backward=False)
def fused_stage_two_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                           q: wp.array2d(dtype=Any), h_stage: wp.array2d(dtype=Any),
                           q_stage: wp.array2d(dtype=Any), drive_stage: wp.array2d(dtype=Any),
                           members: Members, c: StepConstants):
    """Stage two, fluxes from the stage-one state; (h, q) updated in place."""
    k, i = wp.tid()
    m = active[k]
    fused_cell_stage(h, q, h_stage, q_stage, drive_stage, members, c, m, i, 2)


@wp.kernel(enable_backward=False)
def finish_step_kernel(active: wp.array(dtype=wp.int32), members: Members, c: StepConstants):
    """After a step: finish_member_step for each running member. A stopped member's pending
    snapshots were completed by the snapshot_kernel of the step that stopped it: cleared
    here, so that later steps of the launch do not blend them again (as the member shape
    blends once; a snapshot would otherwise depend on how long the other members run)."""
    m = active[wp.tid()]
    if members.status[m] != RUNNING:
        members.snapshot_pending[m] = -1
        return
    finish_member_step(members, m, c)


@wp.kernel(enable_backward=False)
def snapshot_start_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                          q: wp.array2d(dtype=Any), snapshot_h: wp.array3d(dtype=Any),
                          snapshot_q: wp.array3d(dtype=Any), members: Members, c: StepConstants):
    """Before a step: the profiles of members whose step passes snapshot times."""
    k, i = wp.tid()
    m = active[k]
    if members.status[m] == RUNNING:
        save_snapshot_start_cell(h, q, snapshot_h, snapshot_q, members, c, m, i)


@wp.kernel(enable_backward=False)
def snapshot_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                    q: wp.array2d(dtype=Any), snapshot_h: wp.array3d(dtype=Any),
                    snapshot_q: wp.array3d(dtype=Any), members: Members, c: StepConstants):
    """After a step: the snapshots it passed, interpolated in time inside it."""
    k, i = wp.tid()
    m = active[k]
    blend_snapshot_cell(h, q, snapshot_h, snapshot_q, members, c, m, i)
