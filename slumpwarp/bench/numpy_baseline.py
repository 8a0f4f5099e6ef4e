"""The baseline a user would write: the solver's scheme as whole-array NumPy.

Used only by the benchmark (``slumpwarp bench``) to time what slumpwarp is
compared against and to check that both give the same numbers; the solver
never calls it. Same scheme as slumpwarp.kernels: MUSCL (minmod) on h and u,
HLL with dry-front speeds, a pressure-only flux between resting cells, Heun
stages with Coulomb friction as a bounded impulse, reflecting wall, open end.
Every member takes its own CFL step; all cells are updated every step.
"""

from __future__ import annotations

import numpy as np


def _minmod(a, b):
    return np.where(a * b <= 0, 0.0, np.where(np.abs(a) < np.abs(b), a, b)).astype(a.dtype)


def _with_ghosts(h, q):
    """Two ghost cells each side: mirror at the wall, copy (no inflow) at the end."""
    h_g = np.concatenate([h[:, 1::-1], h, h[:, -1:], h[:, -1:]], axis=1)
    q_end = np.maximum(q[:, -1:], 0)
    q_g = np.concatenate([-q[:, 1::-1], q, q_end, q_end], axis=1)
    return h_g, q_g


def _velocity(h, q, h_dry):
    return np.where(h > h_dry, q / np.where(h > h_dry, h, 1), 0).astype(h.dtype)


def interface_fluxes(h, q, h_dry):
    """Mass and momentum fluxes through the n + 1 interfaces of every member, (member, n + 1)."""
    h_g, q_g = _with_ghosts(h, q)
    u_g = _velocity(h_g, q_g, h_dry)
    half = h.dtype.type(0.5)
    # interface i sits between ghosted cells b = i + 1 and c = i + 2
    ha, hb, hc, hd = (h_g[:, k:k + h.shape[1] + 1] for k in range(4))
    ua, ub, uc, ud = (u_g[:, k:k + h.shape[1] + 1] for k in range(4))
    qb, qc = q_g[:, 1:h.shape[1] + 2], q_g[:, 2:h.shape[1] + 3]
    hl = hb + half * _minmod(hb - ha, hc - hb)
    ul = ub + half * _minmod(ub - ua, uc - ub)
    hr = hc - half * _minmod(hc - hb, hd - hc)
    ur = uc - half * _minmod(uc - ub, ud - uc)
    zero = h.dtype.type(0)
    cl, cr = np.sqrt(np.maximum(hl, zero)), np.sqrt(np.maximum(hr, zero))
    sl = np.minimum(ul - cl, ur - cr)
    sr = np.maximum(ul + cl, ur + cr)
    sl = np.where(hl <= h_dry, ur - 2 * cr, sl)
    sr = np.where(hr <= h_dry, ul + 2 * cl, sr)
    fml, fql = hl * ul, hl * ul * ul + half * hl * hl
    fmr, fqr = hr * ur, hr * ur * ur + half * hr * hr
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1 / (sr - sl)
        fm = np.where(sl >= 0, fml, np.where(sr <= 0, fmr, (sr * fml - sl * fmr + sl * sr * (hr - hl)) * inv))
        fq = np.where(sl >= 0, fql, np.where(sr <= 0, fqr,
                                             (sr * fql - sl * fqr + sl * sr * (hr * ur - hl * ul)) * inv))
    dry = (hl <= h_dry) & (hr <= h_dry)
    fm = np.where(dry, zero, fm)
    fq = np.where(dry, zero, fq)
    rest = (qb == 0) & (qc == 0)
    h_face = half * (hb + hc)
    fm = np.where(rest, zero, fm)
    fq = np.where(rest, half * h_face * h_face, fq)
    fm[:, 0] = zero
    return fm.astype(h.dtype), fq.astype(h.dtype)


def _friction(q_driven, impulse):
    return np.where(np.abs(q_driven) <= impulse, 0, q_driven - np.sign(q_driven) * impulse).astype(q_driven.dtype)


def advance(h, q, gravity_term, friction_term, dx, cfl, h_dry, n_steps):
    """n_steps Heun steps of every member in place; returns the members' elapsed time."""
    dtype = h.dtype.type
    G = gravity_term.astype(h.dtype)[:, None]
    F = friction_term.astype(h.dtype)[:, None]
    half = dtype(0.5)
    t = np.zeros(h.shape[0])
    for _ in range(n_steps):
        speed = (np.abs(_velocity(h, q, h_dry)) + np.sqrt(np.maximum(h, 0))).max(axis=1).astype(np.float64)
        dt64 = cfl * dx / speed
        dt = dt64.astype(h.dtype)[:, None]
        ratio = dt / dtype(dx)
        fm, fq = interface_fluxes(h, q, h_dry)
        h1 = h - ratio * (fm[:, 1:] - fm[:, :-1])
        drive0 = -ratio * (fq[:, 1:] - fq[:, :-1]) + dt * G * h
        q1 = _friction(q + drive0, dt * F * h)
        q1 = np.where(h1 <= h_dry, 0, q1).astype(h.dtype)
        fm, fq = interface_fluxes(h1, q1, h_dry)
        h_new = half * (h + h1 - ratio * (fm[:, 1:] - fm[:, :-1]))
        drive1 = -ratio * (fq[:, 1:] - fq[:, :-1]) + dt * G * h1
        q_new = _friction(q + half * (drive0 + drive1), dt * F * (half * (h + h1)))
        q[:] = np.where(h_new <= h_dry, 0, q_new)
        h[:] = h_new
        t += dt64
    return t
