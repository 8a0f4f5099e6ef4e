"""Members in SIMD lanes on Warp's CPU backend: a standalone probe (issue 26).

    python scripts/simd_probe.py kernels [--members 1024] [--cells 1024] [--repeats 5]
        [--lanes 8,4,16] [--variants scalar,vec,lane_where,lane_branch,lane_loop,lane_branch_loop]
        [--flags default,deep_slp] [--precisions float64,float32] [--workloads moving,half_rest]
        [--cache DIR] [--json FILE]
    python scripts/simd_probe.py groups [--block 64] [--blocks 5] [--group-lanes 4,8,16]
        [--save FILE.npz | --load FILE.npz]

``groups`` (see lane_groups) measures Fig. 4's loss from members of different active ranges
in one lane group; ``kernels`` the following.

One first-order (forward-Euler, Heun-free) step of the project's scheme per launch: the
MUSCL (generalized minmod, physics.limited_slope) face values with their dry fallbacks, the
HLL flux with dry-front speeds (physics.hll_flux), the pressure-only face between two
resting cells and the no-mass-out face between a resting and a moving cell
(physics.rest_flux, resting_face_flux without its causality clause), gravity minus the
bounded Coulomb impulse (physics.coulomb_friction), and the new state's CFL speed reduced
over the cells. The operation order is that of slumpwarp.bench.numba_baseline's ``face``
and ``stage``; a wall (mirror ghosts) at x = 0, a transmissive end.

Variants, each in its own Warp module (the kernel cache holds each one's generated .cpp):

- ``scalar``: the reference, one thread per member over its cells (a sliding window and a
  ``while`` counter, ../shared/TOOLCHAIN.md), the branches as in physics.py; state
  (member, cell).
- ``vec``: L members per thread (L = 8 in float64 and in float32, or --lanes), every
  quantity a ``wp.vector(length=L)``: componentwise vector arithmetic (+, -, scalar *,
  wp.cw_mul, wp.cw_div, wp.min/max/abs), the branches turned into selects (wp.where per
  component in an unrolled loop); state (member group, cell) of vectors, so the L members
  of a cell are contiguous.
- ``lane_where``: the same layout; per cell an unrolled loop over the L lanes calling
  branch-free scalar wp.funcs (wp.where selects), reading and writing the lanes of the
  vector window: L isomorphic scalar chains for clang's SLP vectorizer.
- ``lane_loop``: ``lane_where`` with the module's max_unroll = 0, so that the lane loop stays
  a loop (over vector components by a run-time index) for clang's loop vectorizer.
- ``lane_branch``: the same lane loop calling the reference's scalar wp.funcs with their
  branches (does clang if-convert them?); ``lane_branch_loop`` that with max_unroll = 0;
  ``lane_physics`` that with slumpwarp.core.physics's own functions (limited_slope,
  hll_flux, rest_flux, resting_pressures, coulomb_friction, velocity, wave_speed).

Flag sets (the module option cpu_compiler_flags): ``default`` is Warp's CPU flags
(wp.config.cpu_compiler_flags: -march=native, inlining thresholds,
-slp-recursion-max-depth=4); ``slp6``, ``slp8`` that depth 6, 8; ``deep_slp`` LLVM's
default depth (12); ``wide`` deep_slp plus -mprefer-vector-width=512 (the same code on
this Zen 4: -march=native already uses 512-bit registers; -mno-avx512f is refused).

Every lane variant is checked bitwise (state and CFL speed, after several steps of a state
with dry cells, resting cells, both signs of velocity, and of the all-moving workload)
against the scalar reference. Timing: members x cells updates per thread-CPU second of a
synchronous launch (time.thread_time; the machine is shared), best of --repeats, on a layer
whose every cell moves (gravity above friction, u > 0).
"""


import argparse
import json
import os
import time

import numpy as np

DEFAULT_CACHE = "/tmp/simd_probe_cache"
H_DRY = 1.0e-6
THETA = 1.3  # parameters.DEFAULT_LIMITER_THETA
DX = 1.0 / 40.0
BASE_FLAGS = ("-march=native -mllvm=-inline-threshold=9000 "
              "-mllvm=-inline-cold-callsite-threshold=3000 -mllvm=-undef-reg-clearance=4294967295")
FLAG_SETS = {
    "default": None,  # Warp's own (wp.config.cpu_compiler_flags)
    "slp6": BASE_FLAGS + " -mllvm=-slp-recursion-max-depth=6",
    "slp8": BASE_FLAGS + " -mllvm=-slp-recursion-max-depth=8",
    "deep_slp": BASE_FLAGS,  # LLVM's default depth, 12
    "wide": BASE_FLAGS + " -mprefer-vector-width=512",
}


def build(wp, variant: str, np_dtype, lanes: int, flag_set: str):
    """The kernel of ``variant`` in precision ``np_dtype`` with ``lanes`` members per thread."""
    T = wp.float64 if np_dtype == np.float64 else wp.float32
    L = lanes
    V = wp.types.vector(length=L, dtype=T)
    module = f"simd_probe_{variant}_{np.dtype(np_dtype).name}_{L}_{flag_set}"
    options = {"enable_backward": False}
    if variant in ("lane_loop", "lane_branch_loop", "lane_physics"):  # kept a loop, for the loop vectorizer
        options["max_unroll"] = 0
    if FLAG_SETS[flag_set] is not None:
        options["cpu_compiler_flags"] = FLAG_SETS[flag_set]
    wp.set_module_options(options, module=module)

    # ------------------------------------------------------------ scalar, with branches
    @wp.func(module=module)
    def slope_b(a: T, b: T, theta: T) -> T:
        if a * b <= T(0.0):
            return T(0.0)
        s = T(0.5) * (a + b)
        ta = theta * a
        if wp.abs(ta) < wp.abs(s):
            s = ta
        tb = theta * b
        if wp.abs(tb) < wp.abs(s):
            s = tb
        return s

    @wp.func(module=module)
    def velocity_b(h: T, q: T, h_dry: T) -> T:
        if h > h_dry:
            return q / h
        return T(0.0)

    @wp.func(module=module)
    def seen(h_mean: T, h_cell: T) -> T:
        h_face = wp.min(h_mean, T(2.0) * h_cell)
        return T(0.5) * h_face * h_face

    @wp.func(module=module)
    def face_b(ha: T, hb: T, hc: T, hd: T, qb: T, qc: T, ua: T, ub: T, uc: T, ud: T,
               h_dry: T, theta: T):
        """(mass, momentum flux felt by b, by c) through the face between b and c."""
        zero = T(0.0)
        half = T(0.5)
        if qb == zero and qc == zero:
            hm = half * (hb + hc)
            return zero, seen(hm, hb), seen(hm, hc)
        if (qb == zero and hb > h_dry) or (qc == zero and hc > h_dry):
            fm = zero
            um = ub
            if qb == zero:
                um = uc
                if uc < zero:
                    fm = hc * uc
            elif ub > zero:
                fm = hb * ub
            adv = fm * um
            hm = half * (hb + hc)
            return fm, adv + seen(hm, hb), adv + seen(hm, hc)
        hl = hb + half * slope_b(hb - ha, hc - hb, theta)
        ul = ub + half * slope_b(ub - ua, uc - ub, theta)
        hr = hc - half * slope_b(hc - hb, hd - hc, theta)
        ur = uc - half * slope_b(uc - ub, ud - uc, theta)
        if hb > h_dry and hl <= h_dry:
            hl = hb
            ul = ub
        if hc > h_dry and hr <= h_dry:
            hr = hc
            ur = uc
        if hl <= h_dry and hr <= h_dry:
            return zero, zero, zero
        cl = wp.sqrt(wp.max(hl, zero))
        cr = wp.sqrt(wp.max(hr, zero))
        sl = wp.min(ul - cl, ur - cr)
        sr = wp.max(ul + cl, ur + cr)
        if hl <= h_dry:
            sl = ur - T(2.0) * cr
        if hr <= h_dry:
            sr = ul + T(2.0) * cl
        fml = hl * ul
        fql = hl * ul * ul + half * hl * hl
        fmr = hr * ur
        fqr = hr * ur * ur + half * hr * hr
        if sl >= zero:
            return fml, fql, fql
        if sr <= zero:
            return fmr, fqr, fqr
        inv = T(1.0) / (sr - sl)
        fm = (sr * fml - sl * fmr + sl * sr * (hr - hl)) * inv
        fq = (sr * fql - sl * fqr + sl * sr * (hr * ur - hl * ul)) * inv
        return fm, fq, fq

    @wp.func(module=module)
    def friction_b(q_driven: T, impulse: T) -> T:
        if wp.abs(q_driven) <= impulse:
            return T(0.0)
        if q_driven > T(0.0):
            return q_driven - impulse
        return q_driven + impulse

    @wp.func(module=module)
    def update_b(h_c: T, q_c: T, fm_left: T, fm_right: T, fq_left: T, fq_right: T, r: T,
                 dt_g: T, dt_f: T, h_dry: T):
        """(h, q, CFL speed) of a cell after the step."""
        h_new = h_c - r * (fm_right - fm_left)
        d = -r * (fq_right - fq_left) + dt_g * h_c
        q_new = friction_b(q_c + d, dt_f * h_c)
        if h_new <= h_dry:
            q_new = T(0.0)
        speed = wp.abs(velocity_b(h_new, q_new, h_dry)) + wp.sqrt(wp.max(h_new, T(0.0)))
        return h_new, q_new, speed

    # ------------------------------------------------------------ scalar, branch-free
    @wp.func(module=module)
    def slope_w(a: T, b: T, theta: T) -> T:
        s = T(0.5) * (a + b)
        ta = theta * a
        s = wp.where(wp.abs(ta) < wp.abs(s), ta, s)
        tb = theta * b
        s = wp.where(wp.abs(tb) < wp.abs(s), tb, s)
        return wp.where(a * b <= T(0.0), T(0.0), s)

    @wp.func(module=module)
    def velocity_w(h: T, q: T, h_dry: T) -> T:
        return wp.where(h > h_dry, q / h, T(0.0))

    @wp.func(module=module)
    def face_w(ha: T, hb: T, hc: T, hd: T, qb: T, qc: T, ua: T, ub: T, uc: T, ud: T,
               h_dry: T, theta: T):
        zero = T(0.0)
        half = T(0.5)
        both_rest = qb == zero and qc == zero
        one_rest = (qb == zero and hb > h_dry) or (qc == zero and hc > h_dry)
        hm = half * (hb + hc)
        pb = seen(hm, hb)
        pc = seen(hm, hc)
        # one cell at rest
        fm_r = wp.where(qb == zero, wp.where(uc < zero, hc * uc, zero),
                        wp.where(ub > zero, hb * ub, zero))
        um = wp.where(qb == zero, uc, ub)
        adv = fm_r * um
        # HLL of the limited face values
        hl = hb + half * slope_w(hb - ha, hc - hb, theta)
        ul = ub + half * slope_w(ub - ua, uc - ub, theta)
        hr = hc - half * slope_w(hc - hb, hd - hc, theta)
        ur = uc - half * slope_w(uc - ub, ud - uc, theta)
        back_l = hb > h_dry and hl <= h_dry
        hl = wp.where(back_l, hb, hl)
        ul = wp.where(back_l, ub, ul)
        back_r = hc > h_dry and hr <= h_dry
        hr = wp.where(back_r, hc, hr)
        ur = wp.where(back_r, uc, ur)
        cl = wp.sqrt(wp.max(hl, zero))
        cr = wp.sqrt(wp.max(hr, zero))
        sl = wp.where(hl <= h_dry, ur - T(2.0) * cr, wp.min(ul - cl, ur - cr))
        sr = wp.where(hr <= h_dry, ul + T(2.0) * cl, wp.max(ul + cl, ur + cr))
        fml = hl * ul
        fql = hl * ul * ul + half * hl * hl
        fmr = hr * ur
        fqr = hr * ur * ur + half * hr * hr
        inv = T(1.0) / (sr - sl)
        fm = (sr * fml - sl * fmr + sl * sr * (hr - hl)) * inv
        fq = (sr * fql - sl * fqr + sl * sr * (hr * ur - hl * ul)) * inv
        fm = wp.where(sr <= zero, fmr, fm)
        fq = wp.where(sr <= zero, fqr, fq)
        fm = wp.where(sl >= zero, fml, fm)
        fq = wp.where(sl >= zero, fql, fq)
        dry = hl <= h_dry and hr <= h_dry
        fm = wp.where(dry, zero, fm)
        fq = wp.where(dry, zero, fq)
        # the branches' order: both at rest, one at rest, HLL
        fm = wp.where(one_rest, fm_r, fm)
        fqb = wp.where(one_rest, adv + pb, fq)
        fqc = wp.where(one_rest, adv + pc, fq)
        fm = wp.where(both_rest, zero, fm)
        fqb = wp.where(both_rest, pb, fqb)
        fqc = wp.where(both_rest, pc, fqc)
        return fm, fqb, fqc

    @wp.func(module=module)
    def update_w(h_c: T, q_c: T, fm_left: T, fm_right: T, fq_left: T, fq_right: T, r: T,
                 dt_g: T, dt_f: T, h_dry: T):
        h_new = h_c - r * (fm_right - fm_left)
        d = -r * (fq_right - fq_left) + dt_g * h_c
        qd = q_c + d
        imp = dt_f * h_c
        q_new = wp.where(qd > T(0.0), qd - imp, qd + imp)
        q_new = wp.where(wp.abs(qd) <= imp, T(0.0), q_new)
        q_new = wp.where(h_new <= h_dry, T(0.0), q_new)
        speed = wp.abs(velocity_w(h_new, q_new, h_dry)) + wp.sqrt(wp.max(h_new, T(0.0)))
        return h_new, q_new, speed

    # ------------------------------------------------------------ vector helpers
    @wp.func(module=module)
    def v_sqrt(x: V) -> V:
        r = V()
        for k in range(L):
            r[k] = wp.sqrt(x[k])
        return r

    @wp.func(module=module)
    def v_slope(a: V, b: V, theta: T) -> V:
        s = T(0.5) * (a + b)
        ta = theta * a
        tb = theta * b
        p = wp.cw_mul(a, b)
        aa = wp.abs(ta)
        ab = wp.abs(tb)
        for k in range(L):
            s[k] = wp.where(aa[k] < wp.abs(s[k]), ta[k], s[k])
        for k in range(L):
            s[k] = wp.where(ab[k] < wp.abs(s[k]), tb[k], s[k])
        for k in range(L):
            s[k] = wp.where(p[k] <= T(0.0), T(0.0), s[k])
        return s

    @wp.func(module=module)
    def v_velocity(h: V, q: V, h_dry: T) -> V:
        u = wp.cw_div(q, h)
        for k in range(L):
            u[k] = wp.where(h[k] > h_dry, u[k], T(0.0))
        return u

    @wp.func(module=module)
    def v_seen(h_mean: V, h_cell: V) -> V:
        h_face = wp.min(h_mean, T(2.0) * h_cell)
        return T(0.5) * wp.cw_mul(h_face, h_face)

    @wp.func(module=module)
    def v_face(ha: V, hb: V, hc: V, hd: V, qb: V, qc: V, ua: V, ub: V, uc: V, ud: V,
               h_dry: T, theta: T):
        zero = T(0.0)
        half = T(0.5)
        hm = half * (hb + hc)
        pb = v_seen(hm, hb)
        pc = v_seen(hm, hc)
        hcuc = wp.cw_mul(hc, uc)
        hbub = wp.cw_mul(hb, ub)
        fm_r = V()
        um = V()
        for k in range(L):
            fm_r[k] = wp.where(qb[k] == zero, wp.where(uc[k] < zero, hcuc[k], zero),
                               wp.where(ub[k] > zero, hbub[k], zero))
            um[k] = wp.where(qb[k] == zero, uc[k], ub[k])
        adv = wp.cw_mul(fm_r, um)
        hl = hb + half * v_slope(hb - ha, hc - hb, theta)
        ul = ub + half * v_slope(ub - ua, uc - ub, theta)
        hr = hc - half * v_slope(hc - hb, hd - hc, theta)
        ur = uc - half * v_slope(uc - ub, ud - uc, theta)
        for k in range(L):
            back_l = hb[k] > h_dry and hl[k] <= h_dry
            hl[k] = wp.where(back_l, hb[k], hl[k])
            ul[k] = wp.where(back_l, ub[k], ul[k])
            back_r = hc[k] > h_dry and hr[k] <= h_dry
            hr[k] = wp.where(back_r, hc[k], hr[k])
            ur[k] = wp.where(back_r, uc[k], ur[k])
        cl = v_sqrt(wp.max(hl, V(zero)))
        cr = v_sqrt(wp.max(hr, V(zero)))
        sl = wp.min(ul - cl, ur - cr)
        sr = wp.max(ul + cl, ur + cr)
        sl_dry = ur - T(2.0) * cr
        sr_dry = ul + T(2.0) * cl
        for k in range(L):
            sl[k] = wp.where(hl[k] <= h_dry, sl_dry[k], sl[k])
            sr[k] = wp.where(hr[k] <= h_dry, sr_dry[k], sr[k])
        fml = wp.cw_mul(hl, ul)
        fql = wp.cw_mul(fml, ul) + wp.cw_mul(half * hl, hl)
        fmr = wp.cw_mul(hr, ur)
        fqr = wp.cw_mul(fmr, ur) + wp.cw_mul(half * hr, hr)
        inv = wp.cw_div(V(T(1.0)), sr - sl)
        product = wp.cw_mul(sl, sr)
        fm = wp.cw_mul(wp.cw_mul(sr, fml) - wp.cw_mul(sl, fmr) + wp.cw_mul(product, hr - hl), inv)
        fq = wp.cw_mul(wp.cw_mul(sr, fql) - wp.cw_mul(sl, fqr)
                       + wp.cw_mul(product, wp.cw_mul(hr, ur) - wp.cw_mul(hl, ul)), inv)
        fqb = V()
        fqc = V()
        for k in range(L):
            m = fm[k]
            f = fq[k]
            m = wp.where(sr[k] <= zero, fmr[k], m)
            f = wp.where(sr[k] <= zero, fqr[k], f)
            m = wp.where(sl[k] >= zero, fml[k], m)
            f = wp.where(sl[k] >= zero, fql[k], f)
            dry = hl[k] <= h_dry and hr[k] <= h_dry
            m = wp.where(dry, zero, m)
            f = wp.where(dry, zero, f)
            one_rest = (qb[k] == zero and hb[k] > h_dry) or (qc[k] == zero and hc[k] > h_dry)
            both_rest = qb[k] == zero and qc[k] == zero
            fb = wp.where(one_rest, adv[k] + pb[k], f)
            fc = wp.where(one_rest, adv[k] + pc[k], f)
            m = wp.where(one_rest, fm_r[k], m)
            fm[k] = wp.where(both_rest, zero, m)
            fqb[k] = wp.where(both_rest, pb[k], fb)
            fqc[k] = wp.where(both_rest, pc[k], fc)
        return fm, fqb, fqc

    @wp.func(module=module)
    def v_update(h_c: V, q_c: V, fm_left: V, fm_right: V, fq_left: V, fq_right: V, r: V,
                 dt_g: V, dt_f: V, h_dry: T):
        zero = T(0.0)
        h_new = h_c - wp.cw_mul(r, fm_right - fm_left)
        d = wp.cw_mul(-r, fq_right - fq_left) + wp.cw_mul(dt_g, h_c)
        qd = q_c + d
        imp = wp.cw_mul(dt_f, h_c)
        down = qd - imp
        up = qd + imp
        aqd = wp.abs(qd)
        q_new = V()
        for k in range(L):
            qn = wp.where(qd[k] > zero, down[k], up[k])
            qn = wp.where(aqd[k] <= imp[k], zero, qn)
            q_new[k] = wp.where(h_new[k] <= h_dry, zero, qn)
        speed = wp.abs(v_velocity(h_new, q_new, h_dry)) + v_sqrt(wp.max(h_new, V(zero)))
        return h_new, q_new, speed

    # ------------------------------------------------------------ kernels
    if variant == "scalar":

        @wp.kernel(module=module)
        def step(h: wp.array2d(dtype=T), q: wp.array2d(dtype=T), gravity: wp.array(dtype=T),
                 friction: wp.array(dtype=T), dt: wp.array(dtype=T), dx: T, h_dry: T, theta: T,
                 h_out: wp.array2d(dtype=T), q_out: wp.array2d(dtype=T),
                 speed_out: wp.array(dtype=T)):
            m = wp.tid()
            n = h.shape[1]
            r = dt[m] / dx
            dt_g = dt[m] * gravity[m]
            dt_f = dt[m] * friction[m]
            # mirror ghosts at the wall: cells -2, -1 are cells 1, 0 with q reversed
            h_a = h[m, 1]
            q_a = -q[m, 1]
            h_b = h[m, 0]
            q_b = -q[m, 0]
            h_c = h[m, 0]
            q_c = q[m, 0]
            h_d = h[m, 1]
            q_d = q[m, 1]
            u_a = velocity_b(h_a, q_a, h_dry)
            u_b = velocity_b(h_b, q_b, h_dry)
            u_c = velocity_b(h_c, q_c, h_dry)
            u_d = velocity_b(h_d, q_d, h_dry)
            fm_left, fq_ghost, fq_left = face_b(h_a, h_b, h_c, h_d, q_b, q_c, u_a, u_b, u_c, u_d,
                                                h_dry, theta)
            fm_left = T(0.0)  # the wall
            speed = T(0.0)
            i = int(0)
            while i < n:
                j = wp.min(i + 2, n - 1)  # a transmissive end
                h_e = h[m, j]
                q_e = q[m, j]
                u_e = velocity_b(h_e, q_e, h_dry)
                fm_right, fq_right, fq_next = face_b(h_b, h_c, h_d, h_e, q_c, q_d,
                                                     u_b, u_c, u_d, u_e, h_dry, theta)
                h_new, q_new, s = update_b(h_c, q_c, fm_left, fm_right, fq_left, fq_right,
                                           r, dt_g, dt_f, h_dry)
                h_out[m, i] = h_new
                q_out[m, i] = q_new
                speed = wp.max(speed, s)
                fm_left = fm_right
                fq_left = fq_next
                h_b = h_c
                q_b = q_c
                u_b = u_c
                h_c = h_d
                q_c = q_d
                u_c = u_d
                h_d = h_e
                q_d = q_e
                u_d = u_e
                i = i + 1
            speed_out[m] = speed

        return step

    if variant == "vec":

        @wp.kernel(module=module)
        def step(h: wp.array2d(dtype=V), q: wp.array2d(dtype=V), gravity: wp.array(dtype=V),
                 friction: wp.array(dtype=V), dt: wp.array(dtype=V), dx: T, h_dry: T, theta: T,
                 h_out: wp.array2d(dtype=V), q_out: wp.array2d(dtype=V),
                 speed_out: wp.array(dtype=V)):
            g = wp.tid()
            n = h.shape[1]
            r = dt[g] / dx
            dt_g = wp.cw_mul(dt[g], gravity[g])
            dt_f = wp.cw_mul(dt[g], friction[g])
            h_a = h[g, 1]
            q_a = -q[g, 1]
            h_b = h[g, 0]
            q_b = -q[g, 0]
            h_c = h[g, 0]
            q_c = q[g, 0]
            h_d = h[g, 1]
            q_d = q[g, 1]
            u_a = v_velocity(h_a, q_a, h_dry)
            u_b = v_velocity(h_b, q_b, h_dry)
            u_c = v_velocity(h_c, q_c, h_dry)
            u_d = v_velocity(h_d, q_d, h_dry)
            fm_left, fq_ghost, fq_left = v_face(h_a, h_b, h_c, h_d, q_b, q_c, u_a, u_b, u_c, u_d,
                                                h_dry, theta)
            fm_left = V(T(0.0))
            speed = V(T(0.0))
            i = int(0)
            while i < n:
                j = wp.min(i + 2, n - 1)
                h_e = h[g, j]
                q_e = q[g, j]
                u_e = v_velocity(h_e, q_e, h_dry)
                fm_right, fq_right, fq_next = v_face(h_b, h_c, h_d, h_e, q_c, q_d,
                                                     u_b, u_c, u_d, u_e, h_dry, theta)
                h_new, q_new, s = v_update(h_c, q_c, fm_left, fm_right, fq_left, fq_right,
                                           r, dt_g, dt_f, h_dry)
                h_out[g, i] = h_new
                q_out[g, i] = q_new
                speed = wp.max(speed, s)
                fm_left = fm_right
                fq_left = fq_next
                h_b = h_c
                q_b = q_c
                u_b = u_c
                h_c = h_d
                q_c = q_d
                u_c = u_d
                h_d = h_e
                q_d = q_e
                u_d = u_e
                i = i + 1
            speed_out[g] = speed

        return step

    branch_free = variant in ("lane_where", "lane_loop")
    face_s = face_w if branch_free else face_b
    update_s = update_w if branch_free else update_b
    velocity_s = velocity_w if branch_free else velocity_b
    if variant == "lane_physics":
        from slumpwarp.core import physics

        @wp.func(module=module)
        def face_p(ha: T, hb: T, hc: T, hd: T, qb: T, qc: T, ua: T, ub: T, uc: T, ud: T,
                   h_dry: T, theta: T):
            """face_b from slumpwarp.core.physics's own functions (generic, with branches)."""
            zero = T(0.0)
            half = T(0.5)
            if qb == zero and qc == zero:
                return physics.rest_flux(hb, hc)
            if (qb == zero and hb > h_dry) or (qc == zero and hc > h_dry):
                fm = zero
                um = ub
                if qb == zero:
                    um = uc
                    if uc < zero:
                        fm = hc * uc
                elif ub > zero:
                    fm = hb * ub
                adv = fm * um
                pb, pc = physics.resting_pressures(hb, hc)
                return fm, adv + pb, adv + pc
            hl = hb + half * physics.limited_slope(hb - ha, hc - hb, theta)
            ul = ub + half * physics.limited_slope(ub - ua, uc - ub, theta)
            hr = hc - half * physics.limited_slope(hc - hb, hd - hc, theta)
            ur = uc - half * physics.limited_slope(uc - ub, ud - uc, theta)
            if hb > h_dry and hl <= h_dry:
                hl = hb
                ul = ub
            if hc > h_dry and hr <= h_dry:
                hr = hc
                ur = uc
            fm, fq = physics.hll_flux(hl, ul, hr, ur, h_dry)
            return fm, fq, fq

        @wp.func(module=module)
        def update_p(h_c: T, q_c: T, fm_left: T, fm_right: T, fq_left: T, fq_right: T, r: T,
                     dt_g: T, dt_f: T, h_dry: T):
            h_new = h_c - r * (fm_right - fm_left)
            d = -r * (fq_right - fq_left) + dt_g * h_c
            q_new = physics.coulomb_friction(q_c + d, dt_f * h_c)
            if h_new <= h_dry:
                q_new = T(0.0)
            return h_new, q_new, physics.wave_speed(h_new, q_new, h_dry)

        face_s, update_s, velocity_s = face_p, update_p, physics.velocity

    @wp.kernel(module=module)
    def step(h: wp.array2d(dtype=V), q: wp.array2d(dtype=V), gravity: wp.array(dtype=V),
             friction: wp.array(dtype=V), dt: wp.array(dtype=V), dx: T, h_dry: T, theta: T,
             h_out: wp.array2d(dtype=V), q_out: wp.array2d(dtype=V),
             speed_out: wp.array(dtype=V)):
        g = wp.tid()
        n = h.shape[1]
        r = dt[g] / dx
        dt_g = wp.cw_mul(dt[g], gravity[g])
        dt_f = wp.cw_mul(dt[g], friction[g])
        h_a = h[g, 1]
        q_a = -q[g, 1]
        h_b = h[g, 0]
        q_b = -q[g, 0]
        h_c = h[g, 0]
        q_c = q[g, 0]
        h_d = h[g, 1]
        q_d = q[g, 1]
        u_a = V()
        u_b = V()
        u_c = V()
        u_d = V()
        fm_left = V()
        fq_left = V()
        for k in range(L):
            u_a[k] = velocity_s(h_a[k], q_a[k], h_dry)
            u_b[k] = velocity_s(h_b[k], q_b[k], h_dry)
            u_c[k] = velocity_s(h_c[k], q_c[k], h_dry)
            u_d[k] = velocity_s(h_d[k], q_d[k], h_dry)
            fm0, fq_ghost, fq0 = face_s(h_a[k], h_b[k], h_c[k], h_d[k], q_b[k], q_c[k],
                                        u_a[k], u_b[k], u_c[k], u_d[k], h_dry, theta)
            fq_left[k] = fq0
        speed = V()
        h_new = V()
        q_new = V()
        u_e = V()
        fm_right = V()
        fq_next = V()
        i = int(0)
        while i < n:
            j = wp.min(i + 2, n - 1)
            h_e = h[g, j]
            q_e = q[g, j]
            for k in range(L):
                u_e[k] = velocity_s(h_e[k], q_e[k], h_dry)
                fmr, fqr, fqn = face_s(h_b[k], h_c[k], h_d[k], h_e[k], q_c[k], q_d[k],
                                       u_b[k], u_c[k], u_d[k], u_e[k], h_dry, theta)
                hn, qn, s = update_s(h_c[k], q_c[k], fm_left[k], fmr, fq_left[k], fqr,
                                     r[k], dt_g[k], dt_f[k], h_dry)
                h_new[k] = hn
                q_new[k] = qn
                speed[k] = wp.max(speed[k], s)
                fm_right[k] = fmr
                fq_next[k] = fqn
            h_out[g, i] = h_new
            q_out[g, i] = q_new
            fm_left = fm_right
            fq_left = fq_next
            h_b = h_c
            q_b = q_c
            u_b = u_c
            h_c = h_d
            q_c = q_d
            u_c = u_d
            h_d = h_e
            q_d = q_e
            u_d = u_e
            i = i + 1
        speed_out[g] = speed

    return step


def states(n_members: int, n_cells: int, np_dtype, kind: str, seed: int = 1):
    """(h, q, G, F, dt) of a workload, shape (member, cell) / (member,).

    ``moving``: a layer deepening towards the wall, u > 0 in every cell, gravity above
    friction (every cell moves and stays wet). ``mixed``: dry cells, resting cells and both
    signs of velocity, for the bitwise checks of every branch."""
    rng = np.random.default_rng(seed)
    x = (np.arange(n_cells) + 0.5) / n_cells
    if kind in ("moving", "half_rest"):
        depth = 0.6 + 0.4 * rng.random((n_members, 1))
        h = depth * (1.2 - x)[None, :] * (1.0 + 0.05 * np.sin(7.0 * x[None, :]
                                                              + rng.random((n_members, 1))))
        u = 0.2 + 0.3 * x[None, :] + 0.05 * rng.random((n_members, n_cells))
        q = h * u
        G = 0.4 + 0.1 * rng.random(n_members)
        F = 0.1 + 0.1 * rng.random(n_members)
        if kind == "half_rest":  # the far half of every layer at rest
            q[:, n_cells // 2:] = 0.0
    else:
        h = rng.random((n_members, n_cells)) * (rng.random((n_members, n_cells)) > 0.2)
        h[:, ::7] = 0.3 * H_DRY  # a damp film below the dry depth
        q = h * rng.normal(0.0, 0.5, (n_members, n_cells))
        q[rng.random((n_members, n_cells)) < 0.3] = 0.0
        G = 0.3 * rng.random(n_members)
        F = 0.3 * rng.random(n_members)
    speed = np.max(np.abs(np.where(h > H_DRY, q / np.maximum(h, H_DRY), 0.0))
                   + np.sqrt(h), axis=1)
    dt = 0.4 * DX / speed
    cast = lambda a: np.ascontiguousarray(a, dtype=np_dtype)  # noqa: E731
    return cast(h), cast(q), cast(G), cast(F), cast(dt)


def to_lanes(a: np.ndarray, lanes: int) -> np.ndarray:
    """(member, ...) -> (member group, ..., lane): the members of a group contiguous."""
    g = a.shape[0] // lanes
    b = a.reshape((g, lanes) + a.shape[1:])
    return np.ascontiguousarray(np.moveaxis(b, 1, -1))


def from_lanes(a: np.ndarray) -> np.ndarray:
    b = np.moveaxis(a, -1, 1)
    return np.ascontiguousarray(b.reshape((-1,) + b.shape[2:]))


class Runner:
    """Arrays and one launch of a variant on a workload."""

    def __init__(self, wp, kernel, variant, lanes, np_dtype, data):
        self.wp = wp
        self.kernel = kernel
        T = wp.float64 if np_dtype == np.float64 else wp.float32
        h, q, G, F, dt = data
        self.lanes = 1 if variant == "scalar" else lanes
        if variant == "scalar":
            arr = lambda a: wp.array(a, dtype=T, device="cpu")  # noqa: E731
        else:
            V = wp.types.vector(length=lanes, dtype=T)
            arr = lambda a: wp.array(to_lanes(a, lanes), dtype=V, device="cpu")  # noqa: E731
        self.h, self.q = arr(h), arr(q)
        self.h2, self.q2 = arr(h), arr(q)
        self.G, self.F, self.dt = arr(G), arr(F), arr(dt)
        self.speed = arr(np.zeros(h.shape[0], dtype=np_dtype))
        self.T = T
        self.dim = h.shape[0] // self.lanes

    def launch(self, flip: bool = False):
        src, dst = ((self.h, self.q), (self.h2, self.q2))[:: -1 if flip else 1]
        T = self.T
        self.wp.launch(self.kernel, dim=self.dim, device="cpu",
                       inputs=[src[0], src[1], self.G, self.F, self.dt, T(DX), T(H_DRY),
                               T(THETA), dst[0], dst[1], self.speed])

    def result(self, steps: int):
        """(h, q, speed) as (member, cell) / (member,) after ``steps`` launches from start."""
        for s in range(steps):
            self.launch(flip=bool(s % 2))
        h, q = (self.h2, self.q2) if steps % 2 else (self.h, self.q)
        out = [h.numpy(), q.numpy(), self.speed.numpy()]
        if self.lanes > 1:
            out = [from_lanes(a) for a in out]
        return out

    def best_rate(self, repeats: int, launches: int) -> float:
        """Member-cell updates per thread-CPU second, best of ``repeats`` (each the mean of
        ``launches`` synchronous launches from the same start state)."""
        best = np.inf
        for _ in range(repeats):
            t0 = time.thread_time()
            for _ in range(launches):
                self.launch()
            best = min(best, (time.thread_time() - t0) / launches)
        n_updates = self.h.shape[0] * self.h.shape[1] * self.lanes
        return n_updates / best


def census(cache: str, module_name: str) -> dict:
    """Instruction counts of the module's object file (objdump): packed double/single
    arithmetic by register width, scalar arithmetic, packed and scalar div/sqrt."""
    import glob
    import re
    import subprocess

    objects = glob.glob(os.path.join(cache, "*", f"wp_{module_name}_*", "*.o"))
    if not objects:
        return {}
    obj = max(objects, key=os.path.getmtime)
    try:
        text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", obj], check=True,
                              capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    lines = [ln.split("\t", 1)[-1] for ln in text.splitlines() if re.match(r"^\s+[0-9a-f]+:", ln)]
    count = lambda pattern: sum(1 for ln in lines if re.search(pattern, ln))  # noqa: E731
    packed = r"^v(add|sub|mul|div|sqrt|min|max|cmp|blendm|and|xor|or)[a-z]*p[sd]\s"
    return {"instructions": len(lines),
            "packed_zmm": count(packed + r".*zmm"), "packed_ymm": count(packed + r".*ymm"),
            "packed_xmm": count(packed + r".*xmm"),
            "scalar": count(r"^v(add|sub|mul|div|sqrt|min|max|cmp|ucomi)[a-z]*s[sd]\s"),
            "div_sqrt_packed": count(r"^v(div|sqrt)p[sd]\s"),
            "div_sqrt_scalar": count(r"^v(div|sqrt)s[sd]\s")}


def kernels(args) -> None:
    os.environ.setdefault("WARP_CACHE_PATH", args.cache)
    import warp as wp

    wp.config.kernel_cache_dir = args.cache
    wp.init()
    rows = []
    for precision in args.precisions.split(","):
        np_dtype = np.dtype(precision).type
        workloads = {w: states(args.members, args.cells, np_dtype, w) for w in args.workloads.split(",")}
        mixed = states(args.members, min(args.cells, 256), np_dtype, "mixed", seed=2)
        checks = {"moving": workloads.get("moving") or states(args.members, args.cells, np_dtype,
                                                               "moving"), "mixed": mixed}
        reference = {}
        base = {}
        for flag_set in args.flags.split(","):
            for lanes in [int(v) for v in args.lanes.split(",")]:
                for variant in args.variants.split(","):
                    if variant == "scalar" and lanes != int(args.lanes.split(",")[0]):
                        continue
                    try:
                        kernel = build(wp, variant, np_dtype, lanes, flag_set)
                        t0 = time.perf_counter()
                        wp.load_module(kernel.module, device="cpu")
                        load_s = time.perf_counter() - t0
                    except Exception as error:  # a flag set this clang does not take
                        print(f"{precision} {variant} {flag_set} L={lanes}: {error}")
                        continue
                    equal = []
                    for label, data in checks.items():
                        out = Runner(wp, kernel, variant, lanes, np_dtype, data).result(
                            args.check_steps)
                        if variant == "scalar" and label not in reference:
                            reference[label] = out
                        equal.append(all(np.array_equal(a.view(np.uint8), b.view(np.uint8))
                                         for a, b in zip(out, reference[label])))
                    for workload, data in workloads.items():
                        runner = Runner(wp, kernel, variant, lanes, np_dtype, data)
                        runner.launch()
                        rate = runner.best_rate(args.repeats, args.launches)
                        base.setdefault(workload, rate)  # the first row: scalar, first flag set
                        row = {"precision": precision, "variant": variant, "flags": flag_set,
                               "lanes": 1 if variant == "scalar" else lanes,
                               "workload": workload, "updates_per_s": rate,
                               "speedup": rate / base[workload], "bitwise_equal": all(equal),
                               "module": kernel.module.name, "load_s": load_s,
                               **census(args.cache, kernel.module.name)}
                        rows.append(row)
                        print(f"{precision:8s} {variant:12s} {flag_set:9s} L={row['lanes']:<2d} "
                              f"{workload:9s} {rate:9.3g} updates/s  x{row['speedup']:5.2f}  "
                              f"bitwise={row['bitwise_equal']}  load {load_s:.1f} s  "
                              f"zmm/ymm/xmm/scalar {row.get('packed_zmm')}/{row.get('packed_ymm')}/"
                              f"{row.get('packed_xmm')}/{row.get('scalar')}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "members": args.members, "cells": args.cells,
                       "repeats": args.repeats, "launches": args.launches,
                       "load_average": os.getloadavg()}, f, indent=1)


def lane_groups(args) -> None:
    """Fig. 4's loss from members of different active ranges in one lane group.

    Blocks of ``--block`` consecutive members in three orders (file order; sorted by eps
    within each case; sorted by eps over the ensemble), ``--blocks`` blocks spread over each
    order, solved step by step with the member kernel (scripts/fig4_cost.py's count: a
    running member's active cells are min(n_cells, wet_end + WET_MARGIN)). A lane group of L
    members steps in lockstep (each member its own dt) until its last member stops, and each
    of its steps costs L x the largest active range among its members. Two assignments:
    ``static``, each L consecutive members of a block a group; ``refill``, L lanes over the
    block's queue in its order, a lane taking the next member when its own stops."""
    from pathlib import Path

    from slumpwarp.core.kernels.codes import RUNNING, WET_MARGIN
    from slumpwarp.core.solver import SlumpSolver
    from slumpwarp.ensemble.sampling import sample_members, solve_inputs
    from slumpwarp.ensemble.spec import load_spec
    from slumpwarp.ensemble.storage import input_values

    spec = load_spec(Path(__file__).resolve().parents[1] / "ensembles" / "fig4.toml")
    everyone = np.arange(spec.n_members)
    inputs = input_values(spec, sample_members(spec, everyone))
    all_in = solve_inputs(spec, inputs, everyone, t_max=spec.numerics.numerics.t_max)
    eps3 = np.asarray(all_in.members.friction_term) - np.asarray(all_in.members.gravity_term)
    case = spec.case_of(everyone)
    orders = {"file": everyone,
              "eps within case": np.lexsort((eps3, case)),
              "eps over ensemble": np.argsort(eps3, kind="stable")}
    starts = np.linspace(0, spec.n_members - args.block, args.blocks).astype(int)
    blocks = {name: [order[s0:s0 + args.block] for s0 in starts] for name, order in orders.items()}
    picked = np.unique(np.concatenate([b for bl in blocks.values() for b in bl]))
    t0 = time.perf_counter()
    if args.load:
        saved = np.load(args.load)
        assert np.array_equal(saved["picked"], picked), "a history of other members"
        active = saved["active"]
    else:
        solver_in = solve_inputs(spec, {k: v[picked] for k, v in inputs.items()}, picked,
                                 t_max=spec.numerics.numerics.t_max)
        solver = SlumpSolver(solver_in.members, spec.numerics.numerics, "cpu",
                             **solver_in.kwargs())
        n_cells = solver.member_state.n_cells.numpy()
        history = []
        while True:
            running = solver.member_state.status.numpy() == RUNNING
            if not running.any():
                break
            active = np.minimum(n_cells, solver.member_state.wet_end.numpy() + WET_MARGIN)
            history.append(np.where(running, active, 0).astype(np.int32))
            solver.advance(1)
        active = np.array(history)  # (step, picked member)
        if args.save:
            np.savez_compressed(args.save, picked=picked, active=active)
    position = {m: j for j, m in enumerate(picked)}
    print(f"{picked.size} members of {spec.n_members} ({len(orders)} orders x {args.blocks} blocks "
          f"of {args.block}), {active.shape[0]} steps, {time.perf_counter() - t0:.0f} s")
    print("| order | lanes | static groups: useful / lane work | refill: useful / lane work |")
    print("|---|---|---|---|")
    for L, name in [(int(v), n) for v in args.group_lanes.split(",") for n in blocks]:
        bl = blocks[name]
        useful = static = refill = 0.0
        for block in bl:
            cols = active[:, [position[m] for m in block]]
            useful += cols.sum()
            for g in range(0, len(block), L):
                static += L * cols[:, g:g + L].max(axis=1).sum()
            # refill: each lane's sequence of (member, its own steps)
            runs = [c[c > 0] for c in cols.T]
            queue = list(range(len(runs)))
            lanes = [[queue.pop(0), 0] if queue else None for _ in range(L)]
            while any(lane is not None for lane in lanes):
                step_cost = 0
                for k, lane in enumerate(lanes):
                    if lane is None:
                        continue
                    m, s = lane
                    step_cost = max(step_cost, runs[m][s])
                    lane[1] += 1
                    if lane[1] >= runs[m].size:
                        lanes[k] = [queue.pop(0), 0] if queue else None
                refill += L * step_cost
        print(f"| {name} | {L} | {useful / static:.2f} | {useful / refill:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    k = sub.add_parser("kernels", help="bitwise checks and updates/s of every variant")
    k.add_argument("--members", type=int, default=1024)
    k.add_argument("--cells", type=int, default=1024)
    k.add_argument("--repeats", type=int, default=5)
    k.add_argument("--launches", type=int, default=3)
    k.add_argument("--lanes", default="8")
    k.add_argument("--variants", default="scalar,vec,lane_where,lane_branch")
    k.add_argument("--flags", default="default,deep_slp")
    k.add_argument("--precisions", default="float64,float32")
    k.add_argument("--workloads", default="moving")
    k.add_argument("--check-steps", type=int, default=4)
    k.add_argument("--cache", default=DEFAULT_CACHE)
    k.add_argument("--json", default=None)
    g = sub.add_parser("groups", help="Fig. 4's loss from different active ranges in a lane group")
    g.add_argument("--block", type=int, default=64)
    g.add_argument("--blocks", type=int, default=4)
    g.add_argument("--group-lanes", default="4,8,16")
    g.add_argument("--save", default=None, help="write the active-cell history (.npz)")
    g.add_argument("--load", default=None, help="read it instead of solving")
    args = parser.parse_args()
    if args.command == "kernels":
        kernels(args)
    else:
        lane_groups(args)


if __name__ == "__main__":
    main()
