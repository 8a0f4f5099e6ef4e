"""Launch shape "cell_split": as "cell", with the fluxes computed once per interface and
stored (``interface_flux_kernel``, then ``stage_one_kernel`` / ``stage_two_kernel``); kept
to measure what the fusion of the "cell" shape gains. Launch row k is member ``active[k]``,
as in the "cell" shape."""

from __future__ import annotations

from typing import Any

import warp as wp

from .bookkeeping import active_cells
from .cell import cell_is_idle, stage_one_cell, stage_two_cell, store_start_disturbance
from .boundaries import left_in_effect
from .codes import RUNNING
from .scheme import interface_flux
from .structs import Members, StepConstants


@wp.kernel(enable_backward=False)
def interface_flux_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                          q: wp.array2d(dtype=Any), f_mass: wp.array2d(dtype=Any),
                          f_mom_left_cell: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                          members: Members, c: StepConstants, stage: int):
    """Shape "cell_split": fluxes through every interface 0..n_active of Heun stage ``stage``,
    stored (the momentum flux as the cells on either side feel it: f_mom_left_cell[i] by cell
    i - 1, f_mom[i] by cell i)."""
    k, i = wp.tid()
    m = active[k]
    if members.status[m] != RUNNING or i > active_cells(members, m, c):
        return
    fm, fq_left_cell, fq = interface_flux(h, q, m, i, members.n_cells[m], type(h[m, 0])(c.h_dry),
                                          type(h[m, 0])(c.shape_factor),
                                          type(h[m, 0])(c.limiter_theta), c,
                                          left_in_effect(c, members.t[m]),
                                          members, members.t[m] + members.dt[m], stage)
    f_mass[m, i] = fm
    f_mom_left_cell[m, i] = fq_left_cell
    f_mom[m, i] = fq


@wp.kernel(enable_backward=False)
def stage_one_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                     q: wp.array2d(dtype=Any), f_mass: wp.array2d(dtype=Any),
                     f_mom_left_cell: wp.array2d(dtype=Any), f_mom: wp.array2d(dtype=Any),
                     h_stage: wp.array2d(dtype=Any), q_stage: wp.array2d(dtype=Any),
                     drive_stage: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    k, i = wp.tid()
    m = active[k]
    store_start_disturbance(h, q, members, c, m, i)
    if cell_is_idle(members, c, m, i):
        return
    stage_one_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass[m, i], f_mom[m, i], f_mass[m, i + 1], f_mom_left_cell[m, i + 1])


@wp.kernel(enable_backward=False)
def stage_two_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                     q: wp.array2d(dtype=Any), h_stage: wp.array2d(dtype=Any),
                     q_stage: wp.array2d(dtype=Any), drive_stage: wp.array2d(dtype=Any),
                     f_mass: wp.array2d(dtype=Any), f_mom_left_cell: wp.array2d(dtype=Any),
                     f_mom: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    k, i = wp.tid()
    m = active[k]
    if cell_is_idle(members, c, m, i):
        return
    stage_two_cell(h, q, h_stage, q_stage, drive_stage, members, c, m, i,
                   f_mass[m, i], f_mom[m, i], f_mass[m, i + 1], f_mom_left_cell[m, i + 1])
