"""The baseline a user would write: the solver's scheme as whole-array NumPy.

Used only by the benchmark (``slumpwarp bench``) to time what slumpwarp is
compared against and to check that both give the same numbers; the solver
never calls it. Same scheme as slumpwarp.kernels: MUSCL (generalized minmod, theta) on h and u,
HLL with dry-front speeds, a pressure-only flux between resting cells and no mass out of
a resting cell beside a moving one (which feels the face as it was before the moving cell moved
until that cell's motion has crossed it), Heun stages with Coulomb friction as a bounded impulse
(a cell at rest at the step's start stays so through stage one, and fails in stage two only
beyond its static bound, physics.static_friction), reflecting wall, open end.
Every member takes its own CFL step; all cells are updated every step.

The functions take the array namespace ``xp`` (NumPy by default), so that
``jax_baseline`` runs the same lines under ``jax.jit``: no in-place updates.
"""

from __future__ import annotations

import numpy as np

from ..core.parameters import DEFAULT_LIMITER_THETA
from ..core.physics import STATIC_FRICTION_MARGIN

#: physics.STATIC_FRICTION_FACTOR: a resting cell's static bound over its Coulomb bound
STATIC_FRICTION_FACTOR = 1.0 + STATIC_FRICTION_MARGIN

# kernels.codes.NOT_MOVING and MOVING_BEFORE_START (moving_since of a resting cell, of one
# moving since before the start; also the crossing times "never" and "long ago")
NOT_MOVING = 1.0e30
MOVING_BEFORE_START = -1.0e30


def _limited_slope(a, b, theta, xp=np):
    """Generalized minmod, in physics.limited_slope's order of operations."""
    theta = a.dtype.type(theta)
    slope = a.dtype.type(0.5) * (a + b)
    slope = xp.where(xp.abs(theta * a) < xp.abs(slope), theta * a, slope)
    slope = xp.where(xp.abs(theta * b) < xp.abs(slope), theta * b, slope)
    return xp.where(a * b <= 0, 0.0, slope).astype(a.dtype)


def _with_ghosts(h, q, h_dry, xp=np):
    """Two ghost cells each side. At the wall: depth extrapolated linearly from cells 0
    and 1 (h0 + k (h0 - h1), >= 0, for ghost -k), velocity reversed (ghost q = -u h_ghost
    with u of the mirrored cell); at the end: copy (no inflow)."""
    zero = h.dtype.type(0)
    wall_step = h[:, :1] - h[:, 1:2]
    h_ghost = xp.concatenate([xp.maximum(h[:, :1] + h.dtype.type(2) * wall_step, zero),
                              xp.maximum(h[:, :1] + h.dtype.type(1) * wall_step, zero)], axis=1)
    u_mirror = _velocity(h[:, 1::-1], q[:, 1::-1], h_dry, xp)
    h_g = xp.concatenate([h_ghost, h, h[:, -1:], h[:, -1:]], axis=1)
    q_end = xp.maximum(q[:, -1:], 0)
    q_g = xp.concatenate([-(u_mirror * h_ghost), q, q_end, q_end], axis=1)
    return h_g, q_g


def _velocity(h, q, h_dry, xp=np):
    return xp.where(h > h_dry, q / xp.where(h > h_dry, h, 1), 0).astype(h.dtype)


def _pressure_seen(h_mean, h_cell, xp=np):
    """physics.pressure_seen: the mean depth's pressure, of no more than 2 h_cell."""
    h_face = xp.minimum(h_mean, h_cell.dtype.type(2) * h_cell)
    return h_cell.dtype.type(0.5) * h_face * h_face


def _wet_face(h_cell, u_cell, h_face, u_face, h_dry, xp=np):
    """scheme.wet_face_state: the cell's own state where the reconstruction dries a wet cell."""
    own = (h_cell > h_dry) & (h_face <= h_dry)
    return xp.where(own, h_cell, h_face), xp.where(own, u_cell, u_face)


def _hll(hl, ul, hr, ur, h_dry, xp=np):
    """physics.hll_flux (shape factor 1): (mass, momentum) fluxes."""
    half = hl.dtype.type(0.5)
    zero = hl.dtype.type(0)
    cl, cr = xp.sqrt(xp.maximum(hl, zero)), xp.sqrt(xp.maximum(hr, zero))
    sl = xp.minimum(ul - cl, ur - cr)
    sr = xp.maximum(ul + cl, ur + cr)
    sl = xp.where(hl <= h_dry, ur - 2 * cr, sl)
    sr = xp.where(hr <= h_dry, ul + 2 * cl, sr)
    fml, fql = hl * ul, hl * ul * ul + half * hl * hl
    fmr, fqr = hr * ur, hr * ur * ur + half * hr * hr
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1 / (sr - sl)
        fm = xp.where(sl >= 0, fml, xp.where(sr <= 0, fmr, (sr * fml - sl * fmr + sl * sr * (hr - hl)) * inv))
        fq = xp.where(sl >= 0, fql, xp.where(sr <= 0, fqr,
                                             (sr * fql - sl * fqr + sl * sr * (hr * ur - hl * ul)) * inv))
    dry = (hl <= h_dry) & (hr <= h_dry)
    return xp.where(dry, zero, fm), xp.where(dry, zero, fq)


def initial_motion(h, q, xp=np):
    """(moving_since, start_depth) of an initial state: moving since long ago where it moves
    (never where it rests), from its initial depth."""
    return xp.where(q != 0, MOVING_BEFORE_START, NOT_MOVING), h.astype(xp.float64)


def cell_speeds(h, q, h_dry, xp=np):
    """Every cell's largest wave speed |u| + sqrt(h) (physics.wave_speed), in h's dtype."""
    return xp.abs(_velocity(h, q, h_dry, xp)) + xp.sqrt(xp.maximum(h, 0))


def disturbances(h, q, speed, moving_since, start_depth, dx, xp=np):
    """causality.disturbance of every cell from the step's start state (``speed``: its
    cell_speeds): (when its motion has crossed it at its fastest wave speed, never for a
    resting cell; its depth before it moved, the depth of a resting cell)."""
    with np.errstate(divide="ignore"):
        crossing = xp.where(q != 0, moving_since + dx / speed.astype(xp.float64), NOT_MOVING)
    return crossing, xp.where(q != 0, start_depth.astype(h.dtype), h)


def _ghosted(a, value, xp=np):
    """a with two ghost columns each side holding ``value``."""
    pad = xp.full((a.shape[0], 2), value, dtype=a.dtype)
    return xp.concatenate([pad, a, pad], axis=1)


def interface_fluxes(h, q, crossed, depth_before, h_dry, theta=DEFAULT_LIMITER_THETA, xp=np):
    """Fluxes through the n + 1 interfaces of every member, (member, n + 1) each: mass, the
    momentum flux felt by the cell left of the interface, that felt by the cell right of it.
    ``crossed``, ``depth_before``: (member, n), whether each cell's motion has crossed it by the
    step's end and its depth before it moved (causality.disturbance; ghosts: crossed)."""
    h_g, q_g = _with_ghosts(h, q, h_dry, xp)
    crossed_g = _ghosted(crossed, True, xp)
    before_g = _ghosted(depth_before, 0, xp)
    u_g = _velocity(h_g, q_g, h_dry, xp)
    half = h.dtype.type(0.5)
    zero = h.dtype.type(0)
    n = h.shape[1]
    # interface i sits between ghosted cells b = i + 1 and c = i + 2
    ha, hb, hc, hd = (h_g[:, k:k + n + 1] for k in range(4))
    ua, ub, uc, ud = (u_g[:, k:k + n + 1] for k in range(4))
    qb, qc = q_g[:, 1:n + 2], q_g[:, 2:n + 3]
    crossed_b, crossed_c = crossed_g[:, 1:n + 2], crossed_g[:, 2:n + 3]
    before_b, before_c = before_g[:, 1:n + 2], before_g[:, 2:n + 3]
    hl, ul = _wet_face(hb, ub, hb + half * _limited_slope(hb - ha, hc - hb, theta, xp),
                       ub + half * _limited_slope(ub - ua, uc - ub, theta, xp), h_dry, xp)
    hr, ur = _wet_face(hc, uc, hc - half * _limited_slope(hc - hb, hd - hc, theta, xp),
                       uc - half * _limited_slope(uc - ub, ud - uc, theta, xp), h_dry, xp)
    fm, fq = _hll(hl, ul, hr, ur, h_dry, xp)
    # a resting cell (q = 0; a dry cell too) beside a resting one: pressure only; a wet resting
    # cell beside a moving one: upwind mass into the resting cell only (physics.resting_face_flux)
    h_mean = half * (hb + hc)
    seen_b, seen_c = _pressure_seen(h_mean, hb, xp), _pressure_seen(h_mean, hc, xp)
    rest = (qb == 0) & (qc == 0)
    b_rests = (qb == 0) & (hb > h_dry)
    c_rests = (qc == 0) & (hc > h_dry)
    mixed = ~rest & (b_rests | c_rests)
    fm_mixed = xp.where(b_rests, xp.where(uc < 0, hc * uc, zero), xp.where(ub > 0, hb * ub, zero))
    advected = fm_mixed * xp.where(b_rests, uc, ub)
    # causality: until the mover's motion has crossed it, the resting cell feels the face as it
    # was before the mover moved
    mixed_b = xp.where(b_rests & ~crossed_c, _pressure_seen(half * (hb + before_c), hb, xp), seen_b)
    mixed_c = xp.where(c_rests & ~crossed_b, _pressure_seen(half * (before_b + hc), hc, xp), seen_c)
    fm = xp.where(rest, zero, xp.where(mixed, fm_mixed, fm))
    fq_b = xp.where(rest, seen_b, xp.where(mixed, advected + mixed_b, fq))
    fq_c = xp.where(rest, seen_c, xp.where(mixed, advected + mixed_c, fq))
    wall = xp.arange(n + 1)[None, :] == 0  # no mass through the back wall
    fm = xp.where(wall, zero, fm)
    return fm.astype(h.dtype), fq_b.astype(h.dtype), fq_c.astype(h.dtype)


def _friction(q_driven, impulse, xp=np):
    return xp.where(xp.abs(q_driven) <= impulse, 0,
                    q_driven - xp.sign(q_driven) * impulse).astype(q_driven.dtype)


def motion_start_after(h, q, q_new, moving_since, start_depth, crossing, t, t_end, xp=np):
    """causality.record_motion_start for every cell: (moving_since, start_depth) after the step.
    moving_since is NOT_MOVING where the cell rests; a cell set moving in the step began at the
    latest of t and its neighbours' crossing times inside it, from its depth at t."""
    crossing_g = _ghosted(crossing, MOVING_BEFORE_START, xp)
    start = xp.broadcast_to(t[:, None], q.shape)
    for neighbour in (crossing_g[:, 1:-3], crossing_g[:, 3:-1]):
        start = xp.where((neighbour <= t_end[:, None]) & (neighbour > start), neighbour, start)
    starts = (q == 0) & (q_new != 0)
    return (xp.where(q_new == 0, NOT_MOVING, xp.where(starts, start, moving_since)),
            xp.where(starts, h.astype(xp.float64), start_depth))


def heun_step(h, q, motion, t, G, F, dx, cfl, h_dry, theta=DEFAULT_LIMITER_THETA, xp=np):
    """One Heun step of every member from time t: (h, q, motion, dt in float64); ``motion``:
    the pair (moving_since, start_depth), float64 (initial_motion). G, F: (member, 1) in h's
    dtype."""
    moving_since, start_depth = motion
    dtype = h.dtype.type
    half = dtype(0.5)
    speed = cell_speeds(h, q, h_dry, xp)
    dt64 = cfl * dx / speed.max(axis=1).astype(xp.float64)
    t_end = t + dt64
    crossing, depth_before = disturbances(h, q, speed, moving_since, start_depth, dx, xp)
    crossed = crossing <= t_end[:, None]
    dt = dt64.astype(h.dtype)[:, None]
    ratio = dt / dtype(dx)
    fm, fq_b, fq_c = interface_fluxes(h, q, crossed, depth_before, h_dry, theta, xp)
    h1 = h - ratio * (fm[:, 1:] - fm[:, :-1])
    drive0 = -ratio * (fq_b[:, 1:] - fq_c[:, :-1]) + dt * G * h
    q1 = _friction(q + drive0, dt * F * h, xp)
    held = (q == 0) & (h > h_dry)  # at rest at the step's start: at rest through stage one
    q1 = xp.where((h1 <= h_dry) | held, 0, q1).astype(h.dtype)
    fm, fq_b, fq_c = interface_fluxes(h1, q1, crossed, depth_before, h_dry, theta, xp)
    h_new = half * (h + h1 - ratio * (fm[:, 1:] - fm[:, :-1]))
    drive1 = -ratio * (fq_b[:, 1:] - fq_c[:, :-1]) + dt * G * h1
    q_driven = q + half * (drive0 + drive1)
    impulse = dt * F * (half * (h + h1))
    q_new = _friction(q_driven, impulse, xp)
    # a cell at rest at the step's start: the static margin (physics.static_friction)
    q_new = xp.where(held & (xp.abs(q_driven) <= impulse * dtype(STATIC_FRICTION_FACTOR)), 0,
                     q_new).astype(h.dtype)
    q_new = xp.where(h_new <= h_dry, 0, q_new).astype(h.dtype)
    motion = motion_start_after(h, q, q_new, moving_since, start_depth, crossing, t, t_end, xp)
    return h_new, q_new, motion, dt64


def advance(h, q, gravity_term, friction_term, dx, cfl, h_dry, n_steps,
            theta=DEFAULT_LIMITER_THETA):
    """n_steps Heun steps of every member in place; returns the members' elapsed time."""
    G = gravity_term.astype(h.dtype)[:, None]
    F = friction_term.astype(h.dtype)[:, None]
    t = np.zeros(h.shape[0])
    motion = initial_motion(h, q)
    for _ in range(n_steps):
        h_new, q_new, motion, dt64 = heun_step(h, q, motion, t, G, F, dx, cfl, h_dry, theta)
        h[:], q[:] = h_new, q_new
        t += dt64
    return t
