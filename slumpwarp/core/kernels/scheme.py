"""The finite-volume scheme as Warp functions: cells with their ghosts (kernels.boundaries),
MUSCL (generalized minmod) reconstruction and face fluxes, cell geometry and the two Heun
stages' cell updates. Every launch shape calls these, so all shapes give the same bits."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import (coulomb_friction, friction_threshold, gravity_impulse, hll_flux_shaped,
                       limited_slope, rest_flux, resting_face_flux, static_friction, velocity)
from .boundaries import back_ghost, boundary_mass_flux, end_ghost
from .causality import crossed_by, disturbance
from .structs import Members, StepConstants


@wp.func
def load_cell(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
              h_dry: Any, c: StepConstants, left: int):
    """(h, q) of cell i, ghost cells included: behind x = 0 those of the step's left boundary
    ``left`` (boundaries.left_in_effect), beyond the chute end those of the right one."""
    if i < 0:
        return back_ghost(h, q, m, i, n, h_dry, c, left)
    if i >= n:
        return end_ghost(h, q, m, i, n, h_dry, c)
    return h[m, i], q[m, i]


@wp.func
def interface_flux(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
                   h_dry: Any, beta: Any, theta: Any, c: StepConstants, left: int,
                   members: Members, t_end: wp.float64, stage: int):
    """Numerical flux through interface i, between cells i-1 and i: (mass, momentum flux felt
    by cell i-1, by cell i); see face_flux (``stage``, 1 or 2, and ``t_end``, the step's end,
    for the cells' disturbances: causality.disturbance; ``left``: the step's left boundary,
    boundaries.left_in_effect)."""
    dx = c.dx
    h_a, q_a = load_cell(h, q, m, i - 2, n, h_dry, c, left)
    h_b, q_b = load_cell(h, q, m, i - 1, n, h_dry, c, left)
    h_c, q_c = load_cell(h, q, m, i, n, h_dry, c, left)
    h_d, q_d = load_cell(h, q, m, i + 1, n, h_dry, c, left)
    u_a = velocity(h_a, q_a, h_dry)
    u_b = velocity(h_b, q_b, h_dry)
    u_c = velocity(h_c, q_c, h_dry)
    u_d = velocity(h_d, q_d, h_dry)
    crossing_b, before_b = disturbance(members, c, m, i - 1, n, h_b, q_b, dx, h_dry, beta, stage)
    crossing_c, before_c = disturbance(members, c, m, i, n, h_c, q_c, dx, h_dry, beta, stage)
    f_mass, f_mom_b, f_mom_c = face_flux(h_b, q_b, h_c, q_c, u_b, u_c,
                                         limited_slope(h_b - h_a, h_c - h_b, theta),
                                         limited_slope(u_b - u_a, u_c - u_b, theta),
                                         limited_slope(h_c - h_b, h_d - h_c, theta),
                                         limited_slope(u_c - u_b, u_d - u_c, theta),
                                         h_dry, beta, crossed_by(crossing_b, t_end),
                                         crossed_by(crossing_c, t_end), before_b, before_c)
    return boundary_mass_flux(f_mass, i, n, c, left), f_mom_b, f_mom_c


@wp.func
def face_flux(h_b: Any, q_b: Any, h_c: Any, q_c: Any, u_b: Any, u_c: Any, s_h_b: Any,
              s_u_b: Any, s_h_c: Any, s_u_c: Any, h_dry: Any, beta: Any, crossed_b: int,
              crossed_c: int, h_before_b: Any, h_before_c: Any):
    """Flux between cells b and c from their values and limited slopes s_*: (mass, momentum
    flux felt by b, by c). Between two resting cells (q = 0; a dry cell has q = 0) pressure
    only (rest_flux); between a resting wet cell and a moving one, no mass out of the
    resting cell (resting_face_flux; ``crossed_*``, ``h_before_*``: each cell's disturbance,
    causality.disturbance); else HLL of
    the reconstructed face states, the same momentum flux on both sides. interface_flux loads
    the cells for it; advance_members_serial carries the values and slopes in a sliding
    window, so both give the same bits."""
    half = type(h_b)(0.5)
    zero = type(h_b)(0.0)
    if q_b == zero and q_c == zero:
        return rest_flux(h_b, h_c)
    if (q_b == zero and h_b > h_dry) or (q_c == zero and h_c > h_dry):
        return resting_face_flux(q_b, h_b, u_b, h_c, u_c, beta, crossed_b, crossed_c, h_before_b,
                                 h_before_c)
    h_face_b, u_face_b = wet_face_state(h_b, u_b, h_b + half * s_h_b, u_b + half * s_u_b, h_dry)
    h_face_c, u_face_c = wet_face_state(h_c, u_c, h_c - half * s_h_c, u_c - half * s_u_c, h_dry)
    f_mass, f_mom = hll_flux_shaped(h_face_b, u_face_b, h_face_c, u_face_c, h_dry, beta)
    return f_mass, f_mom, f_mom


@wp.func
def wet_face_state(h_cell: Any, u_cell: Any, h_face: Any, u_face: Any, h_dry: Any):
    """The reconstructed face state, or the cell's own where the reconstruction would make a
    wet cell's face dry: HLL carries nothing between two dry face values, so a film just
    deeper than h_dry between such faces could neither drain nor stop (with q != 0 on a
    patch weaker than the slope, it would accelerate for ever without changing depth)."""
    if h_cell > h_dry and h_face <= h_dry:
        return h_cell, u_cell
    return h_face, u_face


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
    if h_stage <= h_dry or (q == type(h)(0.0) and h > h_dry):
        # A cell at rest at the step's start stays at rest through stage one: whether it fails
        # is decided once, by the step's Heun-averaged impulse (stage two). Otherwise a
        # marginal deposit (drive = friction, to round-off) fails by 1e-18 in stage one, its
        # faces turn to HLL for stage two only, and stage two's HLL can return exactly the
        # mass the moving neighbour's upwind flux took in stage one: a step that changes
        # nothing, repeated for ever.
        q_stage = type(h)(0.0)
    return h_stage, q_stage, drive


@wp.func
def stage_two_impulses(h: Any, q: Any, h_stage: Any, drive_stage_one: Any, f_mass_left: Any,
                       f_mom_left: Any, f_mass_right: Any, f_mom_right: Any, dt: Any, dx: Any,
                       i: int, axisymmetric: int, gravity_term: Any, friction_term: Any,
                       source: Any):
    """Heun's second stage before friction: (h_new, the momentum driven by the average of both
    stages' impulses, the friction impulse bound with the average depth) (``friction_term``: the
    friction number of the average state). stage_two_update applies the friction; with viscosity
    the viscous step does, after the viscous impulse (kernels.viscosity)."""
    half = type(h)(0.5)
    d_mass, d_mom = conservative_increments(h_stage, f_mass_left, f_mom_left, f_mass_right,
                                            f_mom_right, dt, dx, i, axisymmetric)
    h_new = half * (h + h_stage + d_mass)
    if source != type(h)(0.0):
        h_new = half * (h + h_stage + d_mass + source)
    drive = d_mom + gravity_impulse(h_stage, gravity_term, dt)
    return (h_new, q + half * (drive_stage_one + drive),
            friction_threshold(half * (h + h_stage), friction_term, dt))


@wp.func
def stage_two_friction(h_new: Any, q_driven: Any, threshold: Any, h_dry: Any, h: Any, q: Any):
    """The friction of Heun's second stage: the bounded impulse, with the static margin for a
    wet cell at rest at the step's start (``h``, ``q``: its state then; physics.static_friction),
    and no momentum in a dry cell."""
    q_new = coulomb_friction(q_driven, threshold)
    if q == type(q)(0.0) and h > h_dry:
        q_new = static_friction(q_driven, threshold)
    if h_new <= h_dry:
        q_new = type(h_new)(0.0)
    return q_new


@wp.func
def stage_two_update(h: Any, q: Any, h_stage: Any, drive_stage_one: Any, f_mass_left: Any,
                     f_mom_left: Any, f_mass_right: Any, f_mom_right: Any, dt: Any, dx: Any,
                     i: int, axisymmetric: int, gravity_term: Any, friction_term: Any, h_dry: Any,
                     source: Any):
    """Heun's second stage: the average of both stages' impulses, friction with the average depth
    (``friction_term``: the friction number of the average state)."""
    h_new, q_driven, threshold = stage_two_impulses(h, q, h_stage, drive_stage_one, f_mass_left,
                                                    f_mom_left, f_mass_right, f_mom_right, dt, dx,
                                                    i, axisymmetric, gravity_term, friction_term,
                                                    source)
    return h_new, stage_two_friction(h_new, q_driven, threshold, h_dry, h, q)


@wp.func
def outlet_area(n: int, dx: Any, axisymmetric: int):
    area_left, area_right, volume = cell_geometry(n - 1, dx, axisymmetric)
    return area_right
