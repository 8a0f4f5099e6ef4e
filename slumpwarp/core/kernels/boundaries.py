"""The chute's ends as Warp functions: the ghost cells behind x = 0 (i = -1, -2) and beyond the
chute end (i = n, n + 1) of each kind of boundary (core/boundaries.py), the mass flux a
boundary prescribes exactly, and whether the inflow feeds a step.

A step sees one left boundary throughout (``left_in_effect``): an inflow feeds the whole step
or none of it, since a step is never longer than the time left until the inflow shuts off
(bookkeeping.next_time_step); once shut off it is a wall."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import velocity
from .codes import BOUNDARY_INFLOW, BOUNDARY_OPEN, BOUNDARY_PERIODIC, BOUNDARY_WALL
from .structs import StepConstants

#: boundaries.INFLOW_END_TOLERANCE, as a factor of inflow_until
INFLOW_END = wp.constant(wp.float64(1.0 - 1.0e-12))


@wp.func
def inflow_on(c: StepConstants, t: wp.float64):
    """Does the inflow feed the step that starts at t? (No inflow: never.)"""
    return c.left_boundary == BOUNDARY_INFLOW and t < c.inflow_until * INFLOW_END


@wp.func
def left_in_effect(c: StepConstants, t: wp.float64):
    """The left boundary (its code) of the step that starts at t: a shut inflow is a wall."""
    if c.left_boundary == BOUNDARY_INFLOW and not inflow_on(c, t):
        return BOUNDARY_WALL
    return c.left_boundary


@wp.func
def is_periodic(c: StepConstants):
    """Periodic on both sides (boundaries.Boundaries refuses one side only)."""
    return c.right_boundary == BOUNDARY_PERIODIC


@wp.func
def periodic_cell(i: int, n: int):
    """The cell a ghost of a periodic chute copies: i + n behind x = 0, i - n beyond the end."""
    if i < 0:
        return i + n
    if i >= n:
        return i - n
    return i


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
def end_wall_ghost(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
                   h_dry: Any):
    """(h, q) of the ghost cell i = n or n + 1 beyond a wall at the chute end: wall_ghost's
    planar rule mirrored (depth extrapolated from cells n - 1 and n - 2, velocity reversed),
    in both geometries: a wall at r = R is no symmetry point."""
    j = 2 * n - 1 - i
    h_mirror = h[m, j]
    q_mirror = q[m, j]
    h_wall = h[m, n - 1]
    h_ghost = wp.max(h_wall + type(h_wall)(i - n + 1) * (h_wall - h[m, n - 2]), type(h_wall)(0.0))
    return h_ghost, -(velocity(h_mirror, q_mirror, h_dry) * h_ghost)


@wp.func
def back_ghost(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
               h_dry: Any, c: StepConstants, left: int):
    """(h, q) of the ghost cell i = -1 or -2 behind x = 0, for the left boundary ``left``
    (left_in_effect): a wall (wall_ghost); the end's cells (periodic); the inflow's state
    (both ghosts: its depth and discharge, so that the reconstruction at x = 0 is flat and
    the face sees the inflow state itself); a copy of cell 0 that carries nothing in (open:
    q <= 0, as the open end's q >= 0)."""
    if left == BOUNDARY_WALL:
        return wall_ghost(h, q, m, i, h_dry, c.axisymmetric)
    if left == BOUNDARY_PERIODIC:
        return h[m, i + n], q[m, i + n]
    if left == BOUNDARY_INFLOW:
        return type(h_dry)(c.inflow_depth), type(h_dry)(c.inflow_discharge)
    return h[m, 0], wp.min(q[m, 0], type(h_dry)(0.0))


@wp.func
def end_ghost(h: wp.array2d(dtype=Any), q: wp.array2d(dtype=Any), m: int, i: int, n: int,
              h_dry: Any, c: StepConstants):
    """(h, q) of the ghost cell i = n or n + 1 beyond the chute end: a copy of the last cell
    that carries nothing in (open: q >= 0), the back's cells (periodic) or a wall."""
    if c.right_boundary == BOUNDARY_OPEN:
        return h[m, n - 1], wp.max(q[m, n - 1], type(h_dry)(0.0))
    if c.right_boundary == BOUNDARY_PERIODIC:
        return h[m, i - n], q[m, i - n]
    return end_wall_ghost(h, q, m, i, n, h_dry)


@wp.func
def boundary_mass_flux(f_mass: Any, i: int, n: int, c: StepConstants, left: int):
    """The mass flux through face i, where a boundary prescribes it exactly: none through a
    wall (x = 0 or the chute end), h_in u_in through a running inflow (whatever the Riemann
    solver makes of the inflow's ghost state, so that the mass in the chute grows at exactly
    the prescribed rate; its momentum flux stays the solver's). Else ``f_mass``."""
    if i == 0:
        if left == BOUNDARY_WALL:
            return type(f_mass)(0.0)  # the back wall: no mass crosses it, exactly
        if left == BOUNDARY_INFLOW:
            return type(f_mass)(c.inflow_discharge)
    if i == n and c.right_boundary == BOUNDARY_WALL:
        return type(f_mass)(0.0)
    return f_mass


@wp.func
def outflow_through_back(flux_stage_one: Any, flux_stage_two: Any, dt: Any):
    """The step's mass out through an open x = 0 (planar: the axisymmetric axis is a wall): Heun's
    average of both stages' fluxes, of which a flux to the left (negative) is mass out."""
    return -(type(dt)(0.5) * dt * (flux_stage_one + flux_stage_two))


@wp.func
def counts_outflow_at_end(c: StepConstants):
    """Is the mass flux through the chute end's face mass that leaves (an open end)?"""
    return c.right_boundary == BOUNDARY_OPEN


@wp.func
def has_wall(c: StepConstants, left: int):
    """Is either end of the chute a wall in this step (``left``: left_in_effect)? Then a step
    that changes no depth had no mass flux through any face (each face's flux equals its
    neighbour's, back to the wall's zero), which bookkeeping.rest_status relies on."""
    return left == BOUNDARY_WALL or c.right_boundary == BOUNDARY_WALL
