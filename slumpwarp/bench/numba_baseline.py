"""The compiled loop a user would write: the solver's scheme as a numba loop (optional).

Used only by the benchmark (``slumpwarp bench --device cpu``) as the per-core speed a
plain compiled loop reaches; the solver never calls it. The same scheme and the same order
of operations as ``numpy_baseline`` (so the results are bitwise equal to it, and to the
solver on the steps workload): generalized-minmod MUSCL on h and u, HLL with dry-front
speeds, a pressure-only flux between resting cells and no mass out of a resting cell
beside a moving one, the wall's extrapolated depth ghost, Heun stages with Coulomb friction
as a bounded impulse (a cell at rest at the step's start stays so through stage one and fails
only beyond its static bound, physics.static_friction). One member at a time; each stage
one sweep over the interfaces, every face flux computed once.

Every constant is passed in the state's dtype: a Python float literal would promote a
float32 loop to float64 and change the bits. Install with ``pip install slumpwarp[bench]``.
"""

from __future__ import annotations

import numpy as np

from ..core.parameters import DEFAULT_LIMITER_THETA
from .numpy_baseline import (MOVING_BEFORE_START, NOT_MOVING,  # kernels.codes' values
                             STATIC_FRICTION_FACTOR)


def available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


_COMPILED = {}


def _build():
    """The jitted functions (built on first use, so numba stays optional)."""
    import numba

    njit = numba.njit(cache=True, fastmath=False)

    @njit
    def slope(a, b, theta, half, zero):
        s = half * (a + b)
        ta = theta * a
        if abs(ta) < abs(s):
            s = ta
        tb = theta * b
        if abs(tb) < abs(s):
            s = tb
        if a * b <= zero:
            return zero
        return s

    @njit
    def velocity(h, q, h_dry, zero):
        if h > h_dry:
            return q / h
        return zero

    @njit
    def cell(h, q, i, n, h_dry, zero, one, two):
        """(h, q) of cell i with the ghosts of numpy_baseline._with_ghosts."""
        if i < 0:
            step = h[0] - h[1]
            k = one if i == -1 else two
            h_ghost = max(h[0] + k * step, zero)
            j = -1 - i
            return h_ghost, -(velocity(h[j], q[j], h_dry, zero) * h_ghost)
        if i >= n:
            return h[n - 1], max(q[n - 1], zero)
        return h[i], q[i]

    @njit
    def seen(h_mean, h_cell, half, two):
        h_face = min(h_mean, two * h_cell)
        return half * h_face * h_face

    @njit
    def resting_pressures(hb, hc, half, two):
        h_mean = half * (hb + hc)
        return seen(h_mean, hb, half, two), seen(h_mean, hc, half, two)

    @njit
    def face(ha, hb, hc, hd, qb, qc, ua, ub, uc, ud, crossed_b, crossed_c, before_b, before_c,
             h_dry, theta, half, zero, one, two):
        """(mass, momentum flux felt by b, by c) through the face between b and c."""
        if qb == zero and qc == zero:
            pb, pc = resting_pressures(hb, hc, half, two)
            return zero, pb, pc
        if (qb == zero and hb > h_dry) or (qc == zero and hc > h_dry):
            fm = zero
            u_moving = ub
            if qb == zero:
                u_moving = uc
                if uc < zero:
                    fm = hc * uc
            elif ub > zero:
                fm = hb * ub
            advected = fm * u_moving
            pb, pc = resting_pressures(hb, hc, half, two)
            if qb == zero and not crossed_c:  # causality: the face before the mover moved
                pb = seen(half * (hb + before_c), hb, half, two)
            if qb != zero and not crossed_b:
                pc = seen(half * (before_b + hc), hc, half, two)
            return fm, advected + pb, advected + pc
        hl = hb + half * slope(hb - ha, hc - hb, theta, half, zero)
        ul = ub + half * slope(ub - ua, uc - ub, theta, half, zero)
        hr = hc - half * slope(hc - hb, hd - hc, theta, half, zero)
        ur = uc - half * slope(uc - ub, ud - uc, theta, half, zero)
        if hb > h_dry and hl <= h_dry:
            hl, ul = hb, ub
        if hc > h_dry and hr <= h_dry:
            hr, ur = hc, uc
        if hl <= h_dry and hr <= h_dry:
            return zero, zero, zero
        cl = np.sqrt(max(hl, zero))
        cr = np.sqrt(max(hr, zero))
        sl = min(ul - cl, ur - cr)
        sr = max(ul + cl, ur + cr)
        if hl <= h_dry:
            sl = ur - two * cr
        if hr <= h_dry:
            sr = ul + two * cl
        fml = hl * ul
        fql = hl * ul * ul + half * hl * hl
        fmr = hr * ur
        fqr = hr * ur * ur + half * hr * hr
        if sl >= zero:
            return fml, fql, fql
        if sr <= zero:
            return fmr, fqr, fqr
        inv = one / (sr - sl)
        fm = (sr * fml - sl * fmr + sl * sr * (hr - hl)) * inv
        fq = (sr * fql - sl * fqr + sl * sr * (hr * ur - hl * ul)) * inv
        return fm, fq, fq

    @njit
    def friction(q_driven, impulse, zero):
        if abs(q_driven) <= impulse:
            return zero
        if q_driven > zero:
            return q_driven - impulse
        return q_driven + impulse

    @njit
    def crossed(crossing, i, n, t_end):
        """scheme.crossed_by of cell i (a ghost: crossed)."""
        if i < 0 or i >= n:
            return True
        return crossing[i] <= t_end

    @njit
    def before(depth_before, i, n, zero):
        if i < 0 or i >= n:
            return zero
        return depth_before[i]

    @njit
    def neighbour_crossing(crossing, i, n):
        if i < 0 or i >= n:
            return MOVING_BEFORE_START
        return crossing[i]

    @njit
    def stage(h, q, h_src, q_src, out_h, out_q, drive, first, G, F, dt, ratio, h_dry, theta,
              consts, crossing, depth_before, moving_since, start_depth, t, t_end):
        """One Heun stage of one member, fluxes from (h_src, q_src); ``crossing``: the cells'
        crossing times at the step's start (numpy_baseline.disturbances)."""
        half, zero, one, two, static = consts
        n = h.shape[0]
        h_a, q_a = cell(h_src, q_src, -2, n, h_dry, zero, one, two)
        h_b, q_b = cell(h_src, q_src, -1, n, h_dry, zero, one, two)
        h_c, q_c = cell(h_src, q_src, 0, n, h_dry, zero, one, two)
        u_a = velocity(h_a, q_a, h_dry, zero)
        u_b = velocity(h_b, q_b, h_dry, zero)
        u_c = velocity(h_c, q_c, h_dry, zero)
        h_d, q_d = cell(h_src, q_src, 1, n, h_dry, zero, one, two)
        u_d = velocity(h_d, q_d, h_dry, zero)
        fm_left, fq_ghost, fq_left = face(h_a, h_b, h_c, h_d, q_b, q_c, u_a, u_b, u_c, u_d,
                                          crossed(crossing, -1, n, t_end),
                                          crossed(crossing, 0, n, t_end),
                                          before(depth_before, -1, n, zero),
                                          before(depth_before, 0, n, zero),
                                          h_dry, theta, half, zero, one, two)
        fm_left = zero  # the back wall
        i = 0
        while i < n:
            h_e, q_e = cell(h_src, q_src, i + 2, n, h_dry, zero, one, two)
            u_e = velocity(h_e, q_e, h_dry, zero)
            fm_right, fq_right, fq_next = face(h_b, h_c, h_d, h_e, q_c, q_d, u_b, u_c, u_d, u_e,
                                               crossed(crossing, i, n, t_end),
                                               crossed(crossing, i + 1, n, t_end),
                                               before(depth_before, i, n, zero),
                                               before(depth_before, i + 1, n, zero),
                                               h_dry, theta, half, zero, one, two)
            h_old = h[i]  # stage two writes (h, q) in place
            if first:
                h_new = h_old - ratio * (fm_right - fm_left)
                d = -ratio * (fq_right - fq_left) + dt * G * h_old
                drive[i] = d
                q_new = friction(q[i] + d, dt * F * h_old, zero)
                if q[i] == zero and h_old > h_dry:
                    q_new = zero  # at rest at the step's start: at rest through stage one
            else:
                h_new = half * (h_old + h_src[i] - ratio * (fm_right - fm_left))
                d = -ratio * (fq_right - fq_left) + dt * G * h_src[i]
                q_driven = q[i] + half * (drive[i] + d)
                impulse = dt * F * (half * (h_old + h_src[i]))
                q_new = friction(q_driven, impulse, zero)
                if q[i] == zero and h_old > h_dry and abs(q_driven) <= impulse * static:
                    q_new = zero  # physics.static_friction
            if h_new <= h_dry:
                q_new = zero
            if not first:  # scheme.record_moving_since
                if q_new == zero:
                    moving_since[i] = NOT_MOVING
                elif q[i] == zero:
                    start = t
                    for c_n in (neighbour_crossing(crossing, i - 1, n),
                                neighbour_crossing(crossing, i + 1, n)):
                        if c_n <= t_end and c_n > start:
                            start = c_n
                    moving_since[i] = start
                    start_depth[i] = h_old
            out_h[i] = h_new
            out_q[i] = q_new
            fm_left, fq_left = fm_right, fq_next
            h_b, q_b, u_b = h_c, q_c, u_c
            h_c, q_c, u_c = h_d, q_d, u_d
            h_d, q_d, u_d = h_e, q_e, u_e
            i += 1

    @numba.njit(cache=True, fastmath=False)
    def advance(h, q, G, F, dx, cfl, h_dry, theta, n_steps, t, consts, dx_d):
        """consts: (1/2, 0, 1, 2, the static friction factor) and dx_d: dx, in the state's
        dtype."""
        half, zero, one, two, static = consts
        n_members, n = h.shape
        h1 = np.empty(n, dtype=h.dtype)
        q1 = np.empty(n, dtype=h.dtype)
        drive = np.empty(n, dtype=h.dtype)
        dt_cast = np.empty(1, dtype=h.dtype)  # float64 -> the state's dtype, as NumPy casts
        crossing = np.empty(n)
        depth_before = np.empty(n, dtype=h.dtype)
        moving_since = np.empty(n)
        start_depth = np.empty(n)
        for m in range(n_members):
            hm = h[m]
            qm = q[m]
            for i in range(n):
                moving_since[i] = NOT_MOVING if qm[i] == zero else MOVING_BEFORE_START
                start_depth[i] = hm[i]
            for _ in range(n_steps):
                speed = zero
                for i in range(n):
                    s = abs(velocity(hm[i], qm[i], h_dry, zero)) + np.sqrt(max(hm[i], zero))
                    if s > speed:
                        speed = s
                dt64 = cfl * dx / np.float64(speed)
                dt_cast[0] = dt64
                dt = dt_cast[0]
                ratio = dt / dx_d
                t_end = t[m] + dt64
                for i in range(n):  # causality.disturbance
                    if qm[i] == zero:
                        crossing[i] = NOT_MOVING
                        depth_before[i] = hm[i]
                    else:
                        s = abs(velocity(hm[i], qm[i], h_dry, zero)) + np.sqrt(max(hm[i], zero))
                        crossing[i] = moving_since[i] + dx / np.float64(s)
                        depth_before[i] = start_depth[i]
                stage(hm, qm, hm, qm, h1, q1, drive, True, G[m], F[m], dt, ratio, h_dry, theta,
                      consts, crossing, depth_before, moving_since, start_depth, t[m], t_end)
                stage(hm, qm, h1, q1, hm, qm, drive, False, G[m], F[m], dt, ratio, h_dry, theta,
                      consts, crossing, depth_before, moving_since, start_depth, t[m], t_end)
                t[m] += dt64

    return advance


def advance(h, q, gravity_term, friction_term, dx, cfl, h_dry, n_steps,
            theta=DEFAULT_LIMITER_THETA):
    """n_steps Heun steps of every member in place (numpy_baseline.advance's signature);
    returns the members' elapsed time."""
    if "advance" not in _COMPILED:
        _COMPILED["advance"] = _build()
    dtype = h.dtype.type
    t = np.zeros(h.shape[0])
    consts = (dtype(0.5), dtype(0.0), dtype(1.0), dtype(2.0), dtype(STATIC_FRICTION_FACTOR))
    _COMPILED["advance"](h, q, np.asarray(gravity_term, dtype=h.dtype),
                         np.asarray(friction_term, dtype=h.dtype), float(dx), float(cfl),
                         dtype(h_dry), dtype(theta), int(n_steps), t, consts, dtype(dx))
    return t
