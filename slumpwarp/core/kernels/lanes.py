"""Launch shape "lanes": L members per CPU thread, stepped together so that clang's loop
vectorizer runs one member per SIMD lane (docs/performance.md, "The lane kernel").

The member shape (kernels.member) sweeps one member's cells with a sliding window of scalars:
every operation is a scalar instruction. Here one thread takes a group of L members
(``lane_members``: L member indices per group, -1 for an empty lane; 8 in float64, 16 in
float32, one 512-bit register) and every step of the group is one sweep per Heun stage over
the cells of the group's widest active range. The window holds a vector of L values per
quantity, and each cell of a sweep is a loop over the lanes that calls the member shape's
physics and scheme functions on the lane's components. The loop has no array access and no
call out of line, so the loop vectorizer (the module keeps it a loop: ``max_unroll = 0``) runs
it on packed registers and if-converts the functions' branches: a branch becomes a select
between values computed by the same operations in the same order, so every lane gets the
member shape's bits.

For a launch (up to steps_per_sync steps) the group's rows of the (member, cell) arrays are
copied into lane rows, (group, cell) arrays of L-vectors, and back at its end: the state, the
causality record, the refailure state and the bed field. The sweeps then load and store whole
vectors (a gather of L rows inside the lane loop keeps it scalar: docs/performance.md). The
stage state and each cell's disturbance at the step's start (computed once a stage, carried
in the window; stage two reads stage one's) have lane rows of their own. The host, the store
and every other shape keep the (member, cell) arrays.

A step is the member shape's: the resting prefix at the wall (member.resting_prefix; the
group's shortest over its live lanes: any shorter prefix is one too) stepped on
pressure-only faces in lane form, then a sweep per stage over the cells after it, every face
face_flux's. Lanes are masked where their member has stopped, beyond its active cells (its
window slides on, on values no store uses; its stage state stays as it was, which the
member shape reads beyond the active cells) and beyond its own chute end, whose open-end
ghost it forms from its window.

What it covers (``lanes_supported``; other solves take the member shape, with the same bits):
planar solves with the Coulomb or static_dynamic law (with or without a bed field; no slip
events), inviscid, no collapse source, a wall at x = 0 and an open chute end; snapshots,
causality and refailure tracking on or off; the refined start. ``auto`` takes it where it
covers the solve and the bed is smooth (on a rough bed it is no faster: core.solver).

Measured in docs/performance.md (issue 26)."""


from functools import lru_cache
from typing import Any

import numpy as np
import warp as wp

from ..physics import limited_slope, motion_crossing_time, rest_flux, velocity
from .bookkeeping import (active_cells, finish_member_step, fold_resting_speed, reduce_cell,
                          store_member_reductions, wall_cell_changed)
from .boundaries import boundary_mass_flux
from .causality import crossed_by, motion_start
from .closures import cell_at_rest
from .codes import (BOUNDARY_WALL, CELL_DEPOSITED, CELL_FLOWING, CELL_REMOBILISED, CELL_UNTOUCHED,
                    LAW_STATIC_DYNAMIC, MOVING_BEFORE_START, NOT_MOVING, RUNNING)
from .member import step_member, window_slopes
from .refailure import remobilising, store_refailure_reductions
from .scheme import (face_flux, outlet_area, stage_one_update, stage_two_friction,
                     stage_two_impulses, stage_two_update)
from .structs import Members, StepConstants

#: members per thread: one 512-bit register of the precision (AVX-512; on a narrower ISA the
#: compiler splits each packed operation, which stays correct)
LANES = {"float64": 8, "float32": 16}


@wp.func
def cell_disturbance(valid: int, h_window: Any, h_start: Any, q_start: Any,
                     moving_since: wp.float64, start_depth: wp.float64, dx: wp.float64,
                     h_dry: Any, beta: Any):
    """causality.disturbance (stage one) of a cell from its state at the step's start
    (h_start, q_start) and its causality state (``valid``: causality.state_cell >= 0, i.e. the
    rule is on and the cell is a real one; else a ghost crossed long ago, with the window's
    depth ``h_window``). In stage one the window is the start state; in stage two this is
    causality.start_disturbance."""
    if valid == 0:
        return MOVING_BEFORE_START, h_window
    if q_start == type(q_start)(0.0):
        return NOT_MOVING, h_start
    return (motion_crossing_time(moving_since, h_start, q_start, dx, h_dry, beta),
            type(h_start)(start_depth))


@wp.func
def open_end_cell(i: int, n: int, h_loaded: Any, q_loaded: Any, h_last: Any, q_last: Any):
    """Cell i of a chute of n cells with an open end, from the value loaded at i and the
    window's cell i - 1 (h_last, q_last): the loaded cell inside the chute; beyond it the open
    end's ghost (boundaries.end_ghost: the last cell, carrying nothing in). Both ghosts equal
    the last cell's: ghost n + 1 is taken from ghost n, and max(max(q, 0), 0) = max(q, 0)."""
    if i >= n:
        return h_last, wp.max(q_last, type(q_last)(0.0))
    return h_loaded, q_loaded


@wp.func
def lane_face(c: StepConstants, i: int, n: int, h_c: Any, q_c: Any, u_c: Any, s_h_c: Any,
              s_u_c: Any, h_d: Any, q_d: Any, u_d: Any, dh_cd: Any, du_cd: Any, h_e_in: Any,
              q_e_in: Any, x_c: wp.float64, before_c: Any, x_d: wp.float64, before_d: Any,
              t_end: wp.float64, h_dry: Any, beta: Any, theta: Any):
    """One lane's face between cells i (c) and i + 1 (d) of a sweep (member.slide_window):
    cell i + 2 (e: loaded, or the open end's ghost), d's slopes, and the flux (mass through
    the face, momentum felt by c, by d) from the cells' disturbances (x, before). Returns
    the flux, then e and d's slopes and differences for the window to move on."""
    h_e, q_e = open_end_cell(i + 2, n, h_e_in, q_e_in, h_d, q_d)
    u_e = velocity(h_e, q_e, h_dry)
    dh_de = h_e - h_d
    du_de = u_e - u_d
    s_h_d = limited_slope(dh_cd, dh_de, theta)
    s_u_d = limited_slope(du_cd, du_de, theta)
    f_mass, f_mom_c, f_mom_d = face_flux(h_c, q_c, h_d, q_d, u_c, u_d, s_h_c, s_u_c, s_h_d, s_u_d,
                                         h_dry, beta, crossed_by(x_c, t_end), crossed_by(x_d, t_end),
                                         before_c, before_d)
    return (boundary_mass_flux(f_mass, i + 1, n, c, BOUNDARY_WALL), f_mom_c, f_mom_d, h_e, q_e,
            u_e, s_h_d, s_u_d, dh_de, du_de)


@wp.func
def lane_friction(c: StepConstants, friction_member: Any, field: Any, static_increment: Any,
                  h: Any, q: Any, h_dry: Any):
    """closures.cell_friction_term of the laws the lanes cover (Coulomb, static_dynamic; no
    slip events): the member's friction number, plus the cell's bed field, plus the static
    increment where the cell rests at the step's start (h, q: that state; the same number in
    both stages, closures.stage_two_friction_term)."""
    f = friction_member
    if c.has_field != 0:
        f = f + field
    if c.friction_law == LAW_STATIC_DYNAMIC:
        if cell_at_rest(h, q, h_dry) == 1:
            return f + static_increment
    return f


@wp.func
def lane_refailure_cell(c: StepConstants, i: int, h_new: Any, q_new: Any, h_dry: Any,
                        runout_threshold: Any, t_end: wp.float64, state: int,
                        rest_start: wp.float64, remob_new: int, remob_min: int, remob_max: int,
                        remob_moving: int, moving_end: int, front_next: int):
    """refailure.refailure_cell and next_cell_state on values: the cell's new (state,
    rest_start) and the member's step reductions (the counts and extents the atomics build,
    the last moving cell and the last cell deeper than runout_threshold)."""
    wet = h_new > h_dry
    moving = wet and q_new != type(h_new)(0.0)
    if wet:  # a dry cell's state stays
        if moving:
            if state == CELL_DEPOSITED:
                if not remobilising(q_new, c):
                    state = CELL_DEPOSITED  # creep below refailure_min_discharge
                elif t_end - rest_start >= c.refailure_min_rest:
                    state = CELL_REMOBILISED
                    remob_new = remob_new + 1
                    remob_min = wp.min(remob_min, i)
                    remob_max = wp.max(remob_max, i)
                else:
                    state = CELL_FLOWING  # flicker at the edge of the moving region
            elif state == CELL_UNTOUCHED:
                state = CELL_FLOWING
            if state == CELL_REMOBILISED:
                remob_moving = remob_moving + 1
        elif state == CELL_FLOWING or state == CELL_REMOBILISED:
            state = CELL_DEPOSITED
            rest_start = t_end
    if moving and i > moving_end:
        moving_end = i
    if h_new > runout_threshold and i > front_next:
        front_next = i
    return state, rest_start, remob_new, remob_min, remob_max, remob_moving, moving_end, front_next


@wp.func
def lane_motion_start(q_old: Any, q_new: Any, h_old: Any, since: wp.float64, depth: wp.float64,
                      t: wp.float64, t_end: wp.float64, crossing_left: wp.float64,
                      crossing_right: wp.float64):
    """causality.record_motion_start_in_sweep on values: the cell's new (moving_since,
    start_depth) (``crossing_right``: the right neighbour's crossing time at the step's
    start, used only when the cell was set moving)."""
    zero = type(q_old)(0.0)
    if q_new == zero:
        if q_old != zero:
            since = NOT_MOVING
    elif q_old == zero:
        since = motion_start(t, t_end, crossing_left, crossing_right)
        depth = wp.float64(h_old)
    return since, depth


def lanes_supported(numerics, rheology, constants, viscous: bool, collapsing: np.ndarray,
                    n_cells: np.ndarray) -> bool:
    """Can the lane kernel step this solve (module docstring)? Else the member shape does."""
    b = numerics.boundaries
    return (numerics.geometry == "planar" and rheology.law in ("coulomb", "static_dynamic")
            and constants.n_slip_max == 0 and not viscous
            and not np.any(collapsing) and b.left == "wall" and b.right == "open"
            and int(np.min(n_cells)) >= 4)


def lane_order(gravity_term, friction_term, domain_length) -> np.ndarray:
    """The order in which members fill the lanes: by their expected work, stop time times
    the cells they span (the model of ensemble.cost: max(2/eps^3, 1.3/eps^2), the front's and
    the back wall's arrest, and the runout 1 + 2/eps^3 within the chute; sliding off the chute
    where eps^3 <= 0; a weight, not a prediction, as in parameters.default_t_max), so that a group's
    members step over about as many cells for about as many steps: lanes step together, a
    group sweeps its widest range and idles its stopped lanes. Measured on Fig. 4's members
    (docs/performance.md): 0.80 of the lane work useful, against 0.67 ordered by eps^3."""
    eps3 = np.asarray(friction_term, float) - np.asarray(gravity_term, float)
    length = np.asarray(domain_length, float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        arrest = np.maximum(2.0 / eps3, 1.3 / np.cbrt(eps3) ** 2)
        slide_off = np.sqrt(2.0 * length / np.abs(eps3))
        runout = np.minimum(1.0 + 2.0 / eps3, length)
    work = np.where(eps3 > 0, arrest * runout, slide_off * length)
    work = np.where(np.isfinite(work), work, np.inf)
    return np.argsort(work, kind="stable")


def lane_rows(n_groups: int, n_cells: int, precision: str, has_field: bool, device: str) -> list:
    """The lane kernel's lane rows, (group, cell) arrays of L-vectors, in its arguments' order:
    the stage state (h, q, drive), each cell's disturbance at the step's start (crossing time,
    depth before), and for a launch the state (h, q), causality record (moving_since,
    start_depth), refailure state (cell state, rest start) and bed field (only with a field:
    else a placeholder the kernel never reads)."""
    kernel, width, vec, vec64 = lane_kernel(precision)
    vec_int = wp.types.vector(length=width, dtype=wp.int32)
    shape = (n_groups, n_cells)
    rows = [wp.zeros(shape, dtype=dtype, device=device)
            for dtype in (vec, vec, vec, vec64, vec, vec, vec, vec64, vec64, vec_int, vec64)]
    rows.append(wp.zeros(shape if has_field else (1, 1), dtype=vec, device=device))
    return rows


def lane_groups(order: np.ndarray, lanes: int) -> np.ndarray:
    """``order`` (member indices in the order to group them) padded with -1 to whole groups
    of ``lanes``: the lane kernel's lane_members, shape (groups * lanes,)."""
    n_groups = -(-order.size // lanes)
    out = np.full(n_groups * lanes, -1, dtype=np.int32)
    out[:order.size] = order
    return out


@wp.func
def lane_window_cell(idx: int, h_at: Any, q_at: Any, h_0: Any, q_0: Any, h_1: Any, q_1: Any,
                     h_dry: Any):
    """Cell idx of the window's start: the gathered cell (h_at, q_at) for idx >= 0, else the
    back wall's ghost from cells 0 and 1 (boundaries.wall_ghost, planar: depth extrapolated,
    velocity reversed)."""
    if idx >= 0:
        return h_at, q_at
    h_mirror = h_0
    q_mirror = q_0
    if idx == -2:
        h_mirror = h_1
        q_mirror = q_1
    h_ghost = wp.max(h_0 + type(h_0)(-idx) * (h_0 - h_1), type(h_0)(0.0))
    return h_ghost, -(velocity(h_mirror, q_mirror, h_dry) * h_ghost)


@lru_cache(maxsize=None)
def lane_kernel(precision: str):
    """The lane kernel of ``precision`` ("float32"/"float64"), built in its own Warp module
    (``max_unroll = 0``: its lane loops stay loops, for the loop vectorizer); returns
    (kernel, lanes)."""
    T = wp.float64 if precision == "float64" else wp.float32
    L = LANES[precision]
    V = wp.types.vector(length=L, dtype=T)
    V64 = wp.types.vector(length=L, dtype=wp.float64)
    VI = wp.types.vector(length=L, dtype=wp.int32)
    module = f"slumpwarp_lanes_{precision}"
    wp.set_module_options({"enable_backward": False, "max_unroll": 0}, module=module)
    # below this many running members a group steps them one by one (the member shape's loop):
    # a lane loop costs about what 2.5 scalar members do (docs/performance.md)
    MIN_RUNNING = L // 3 + 1

    @wp.func(module=module)
    def window_start(c: StepConstants, n_cells: VI, i0: int, causal: int, t_end: V64,
                     a_h: V, a_q: V, b_h: V, b_q: V, c_h: V, c_q: V, d_h: V, d_q: V,
                     cell0_h: V, cell0_q: V, cell1_h: V, cell1_q: V,
                     x_b: V64, before_b: V, x_c: V64, before_c: V, x_d: V64, before_d: V):
        """The sweep's window at cell i0 for every lane (member.window_at), from the state of
        cells i0 - 2 ... i0 + 1 (a, b, c, d; cells 0 and 1 for the wall's ghosts) and the
        disturbances of b, c and d (crossing time and depth before): cells c and d with
        velocities, c's slopes, the differences d - c, and the flux through face i0 (mass,
        momentum felt by c). A disturbance of a cell without a causality state (a ghost, or
        the rule off) is recomputed: crossed long ago, with the window's depth."""
        h_dry = T(c.h_dry)
        beta = T(c.shape_factor)
        theta = T(c.limiter_theta)
        h_c = V()
        q_c = V()
        u_c = V()
        s_h_c = V()
        s_u_c = V()
        h_d = V()
        q_d = V()
        u_d = V()
        dh_cd = V()
        du_cd = V()
        f_mass_left = V()
        f_mom_left = V()
        x_c_out = V64()
        before_c_out = V()
        x_d_out = V64()
        before_d_out = V()
        for k in range(L):
            n = n_cells[k]
            h_a, q_a = lane_window_cell(i0 - 2, a_h[k], a_q[k], cell0_h[k], cell0_q[k],
                                        cell1_h[k], cell1_q[k], h_dry)
            h_b, q_b = lane_window_cell(i0 - 1, b_h[k], b_q[k], cell0_h[k], cell0_q[k],
                                        cell1_h[k], cell1_q[k], h_dry)
            h_ck = c_h[k]
            q_ck = c_q[k]
            h_dk = d_h[k]
            q_dk = d_q[k]
            u_b, u_ck, u_dk, dh, du, s_h_b, s_u_b, s_h, s_u = window_slopes(
                h_a, q_a, h_b, q_b, h_ck, q_ck, h_dk, q_dk, h_dry, theta)
            xb = x_b[k]
            bb = before_b[k]
            if i0 < 1 or causal == 0:
                xb = MOVING_BEFORE_START
                bb = h_b
            xc = x_c[k]
            bc = before_c[k]
            xd = x_d[k]
            bd = before_d[k]
            if causal == 0:
                xc = MOVING_BEFORE_START
                bc = h_ck
            if causal == 0 or i0 + 1 >= n:
                xd = MOVING_BEFORE_START
                bd = h_dk
            f_mass, f_mom_b, f_mom_ck = face_flux(h_b, q_b, h_ck, q_ck, u_b, u_ck, s_h_b, s_u_b,
                                                  s_h, s_u, h_dry, beta,
                                                  crossed_by(xb, t_end[k]),
                                                  crossed_by(xc, t_end[k]), bb, bc)
            h_c[k] = h_ck
            q_c[k] = q_ck
            u_c[k] = u_ck
            s_h_c[k] = s_h
            s_u_c[k] = s_u
            h_d[k] = h_dk
            q_d[k] = q_dk
            u_d[k] = u_dk
            dh_cd[k] = dh
            du_cd[k] = du
            x_c_out[k] = xc
            before_c_out[k] = bc
            x_d_out[k] = xd
            before_d_out[k] = bd
            f_mass_left[k] = boundary_mass_flux(f_mass, i0, n, c, BOUNDARY_WALL)
            f_mom_left[k] = f_mom_ck
        return (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, x_c_out, before_c_out,
                x_d_out, before_d_out, f_mass_left, f_mom_left)

    @wp.func(module=module)
    def start_disturbances(lane_state_h: wp.array2d(dtype=V), lane_state_q: wp.array2d(dtype=V),
                           lane_since: wp.array2d(dtype=V64), lane_depth: wp.array2d(dtype=V64),
                           c: StepConstants, g: int, i: int, causal: int):
        """causality.disturbance (stage one) of cell i >= 0 of every lane from the step's
        start state: (crossing, before)."""
        h_dry = T(c.h_dry)
        beta = T(c.shape_factor)
        h_i = lane_state_h[g, i]
        q_i = lane_state_q[g, i]
        since = lane_since[g, i]
        depth = lane_depth[g, i]
        x = V64()
        before = V()
        for k in range(L):
            xk, bk = cell_disturbance(causal, h_i[k], h_i[k], q_i[k], since[k], depth[k], c.dx,
                                      h_dry, beta)
            x[k] = xk
            before[k] = bk
        return x, before

    @wp.func(module=module)
    def lane_resting_prefix(lane_state_q: wp.array2d(dtype=V), k: int, g: int, n_active: int):
        """member.resting_prefix of lane k from the lane rows (a wall at x = 0 and no collapse
        source: lanes_supported)."""
        j = int(0)
        while j < n_active:
            if lane_state_q[g, j][k] != T(0.0):
                break
            j = j + 1
        return wp.max(wp.min(j - 2, n_active - 2), 0)

    @wp.func(module=module)
    def lane_snapshot_start(lane_state_h: wp.array2d(dtype=V), lane_state_q: wp.array2d(dtype=V),
                            snapshot_h: wp.array3d(dtype=T), snapshot_q: wp.array3d(dtype=T),
                            members: Members, c: StepConstants, g: int, k: int, m: int):
        """bookkeeping.save_snapshot_start_cell of lane k's member m, every cell, from the
        lane rows: before a step that passes snapshot times, its start state into each."""
        t_end = members.t[m] + members.dt[m]
        i = int(0)
        while i < members.n_cells[m]:
            j = members.next_snapshot[m]
            while j < c.n_snapshots and c.snapshot_times[j] <= t_end:
                snapshot_h[m, j, i] = lane_state_h[g, i][k]
                snapshot_q[m, j, i] = lane_state_q[g, i][k]
                j = j + 1
            i = i + 1

    @wp.func(module=module)
    def lane_snapshot_blend(lane_state_h: wp.array2d(dtype=V), lane_state_q: wp.array2d(dtype=V),
                            snapshot_h: wp.array3d(dtype=T), snapshot_q: wp.array3d(dtype=T),
                            members: Members, c: StepConstants, g: int, k: int, m: int):
        """bookkeeping.blend_snapshot_cell of lane k's member m, every cell, from the lane rows:
        after a step that passed snapshot times, the state at each, linear in time."""
        t_start = members.t_step_start[m]
        t_end = members.t[m]
        i = int(0)
        while i < members.n_cells[m]:
            j = members.snapshot_pending[m]
            while j < members.next_snapshot[m]:
                w = T((c.snapshot_times[j] - t_start) / (t_end - t_start))
                h_start = snapshot_h[m, j, i]
                q_start = snapshot_q[m, j, i]
                snapshot_h[m, j, i] = h_start + w * (lane_state_h[g, i][k] - h_start)
                snapshot_q[m, j, i] = q_start + w * (lane_state_q[g, i][k] - q_start)
                j = j + 1
            i = i + 1

    @wp.kernel(module=module)
    def advance_member_lanes(h: wp.array2d(dtype=T), q: wp.array2d(dtype=T),
                             h_stage: wp.array2d(dtype=T), q_stage: wp.array2d(dtype=T),
                             drive_stage: wp.array2d(dtype=T), snapshot_h: wp.array3d(dtype=T),
                             snapshot_q: wp.array3d(dtype=T), group_serial: wp.array(dtype=wp.int32),
                             lane_members: wp.array(dtype=wp.int32),
                             lane_h: wp.array2d(dtype=V), lane_q: wp.array2d(dtype=V),
                             lane_drive: wp.array2d(dtype=V), lane_x: wp.array2d(dtype=V64),
                             lane_before: wp.array2d(dtype=V), lane_state_h: wp.array2d(dtype=V),
                             lane_state_q: wp.array2d(dtype=V), lane_since: wp.array2d(dtype=V64),
                             lane_depth: wp.array2d(dtype=V64), lane_cell_state: wp.array2d(dtype=VI),
                             lane_rest_start: wp.array2d(dtype=V64),
                             lane_field: wp.array2d(dtype=V), members: Members,
                             c: StepConstants, n_steps: int):
        g = wp.tid()
        zero = T(0.0)
        n_row = h.shape[1]
        h_dry = T(c.h_dry)
        beta = T(c.shape_factor)
        theta = T(c.limiter_theta)
        dx = T(c.dx)
        dx64 = c.dx
        runout_threshold = T(c.runout_threshold)
        track = c.track_refailure
        causal = int(0)
        if c.causality != 0:
            causal = int(1)
        member = VI()
        n_cells = VI()
        gravity = V()
        friction = V()
        static_increment = V()
        n_running = int(0)
        for k in range(L):
            m = lane_members[g * L + k]
            member[k] = m
            if m >= 0:
                n_cells[k] = members.n_cells[m]
                gravity[k] = T(members.gravity_term[m])
                friction[k] = T(members.friction_term[m])
                static_increment[k] = T(members.static_increment[m])
                if members.status[m] == RUNNING:
                    n_running = n_running + 1
        if n_running == 0:
            return
        if n_running < MIN_RUNNING or group_serial[g] != 0:
            # too few lanes left to pay for the lanes' full width: the member shape's loop for
            # each running member (the same bits), from now on; the stage state it reads
            # beyond the active cells moves to the member rows once
            if group_serial[g] == 0:
                group_serial[g] = 1
                i = int(0)
                while i < n_row:
                    row_h = lane_h[g, i]
                    row_q = lane_q[g, i]
                    row_drive = lane_drive[g, i]
                    for k in range(L):
                        m = member[k]
                        if m >= 0:
                            h_stage[m, i] = row_h[k]
                            q_stage[m, i] = row_q[k]
                            drive_stage[m, i] = row_drive[k]
                    i = i + 1
            for k in range(L):
                m = member[k]
                if m >= 0:
                    step_member(h, q, h_stage, q_stage, drive_stage, snapshot_h, snapshot_q,
                                members, c, m, n_steps)
            return
        # the group's cells in lane rows for the launch: state, causality record, refailure state
        i = int(0)
        while i < n_row:
            row_h = V()
            row_q = V()
            row_since = V64()
            row_depth = V64()
            row_state = VI()
            row_rest = V64()
            row_field = V()
            for k in range(L):
                m = member[k]
                if m >= 0:
                    row_h[k] = h[m, i]
                    row_q[k] = q[m, i]
                    row_since[k] = members.moving_since[m, i]
                    row_depth[k] = members.start_depth[m, i]
                    if track != 0:
                        row_state[k] = members.cell_state[m, i]
                        row_rest[k] = members.rest_start[m, i]
                    if c.has_field != 0:
                        row_field[k] = T(members.friction_field[m, i])
            if c.has_field != 0:
                lane_field[g, i] = row_field
            lane_state_h[g, i] = row_h
            lane_state_q[g, i] = row_q
            lane_since[g, i] = row_since
            lane_depth[g, i] = row_depth
            lane_cell_state[g, i] = row_state
            lane_rest_start[g, i] = row_rest
            i = i + 1
        field_i = V()  # a cell's bed field, per lane (c.has_field)
        step_count = int(0)
        while step_count < n_steps:
            step_count = step_count + 1
            # ------------------------------------------------ per lane: the step's constants
            live = VI()
            n_active = VI()
            dt = V()
            t = V64()
            t_end = V64()
            depth_tolerance = V64()
            speed_max = V64()
            q_abs_max = V64()
            h_min = V64()
            wet_last = VI()
            depth_changed = VI()
            moving_end = VI()
            front_next = VI()
            remob_new = VI()
            remob_min = VI()
            remob_max = VI()
            remob_moving = VI()
            i_end = int(0)
            i0 = n_row
            for k in range(L):
                m = member[k]
                if m >= 0:
                    if members.status[m] == RUNNING:
                        live[k] = 1
                        na = active_cells(members, m, c)
                        n_active[k] = na
                        i_end = wp.max(i_end, na)
                        i0 = wp.min(i0, lane_resting_prefix(lane_state_q, k, g, na))
                        dt[k] = T(members.dt[m])
                        t[k] = members.t[m]
                        t_end[k] = members.t[m] + members.dt[m]
                        depth_tolerance[k] = c.steady_depth_rate * members.dt[m]
                        speed_max[k] = members.speed_next[m]
                        q_abs_max[k] = members.q_abs_max[m]
                        h_min[k] = members.h_min[m]
                        wet_last[k] = members.wet_next[m]
                        depth_changed[k] = members.depth_changed[m]
                        moving_end[k] = members.moving_end[m]
                        front_next[k] = members.front_next[m]
                        remob_new[k] = members.remob_new[m]
                        remob_min[k] = members.remob_new_min[m]
                        remob_max[k] = members.remob_new_max[m]
                        remob_moving[k] = members.remob_moving[m]
            if i_end == 0:
                break
            if c.n_snapshots > 0:  # a step that passes snapshot times: its start state
                for k in range(L):
                    if live[k] != 0:
                        m = member[k]
                        if members.crossing[m] == 1:
                            lane_snapshot_start(lane_state_h, lane_state_q, snapshot_h, snapshot_q,
                                                members, c, g, k, m)
            h_rest_max = V()
            wall_changed = VI()
            wall_discharge = V64()
            outflow = V()
            outflow_step = V64()
            reached_end = VI()
            keep_h_a = V()
            keep_q_a = V()
            keep_h_b = V()
            keep_q_b = V()
            # ------------------------------------------------ the resting prefix [0, i0)
            # shared by the live lanes (member.resting_prefix: any shorter prefix is one too):
            # both stages at once on pressure-only faces (member.serial_resting_prefix)
            if i0 > 0:
                h_row = lane_state_h[g, 0]
                ghost_q = lane_state_q[g, 0]
                h_one = lane_state_h[g, 1]
                f_mass_left = V()
                f_mom_left = V()
                crossing_prev = V64()
                for k in range(L):
                    h_ghost, q_ghost = lane_window_cell(-1, zero, zero, h_row[k], ghost_q[k], h_one[k],
                                                        zero, h_dry)
                    f_mass_wall, f_mom_ghost, f_mom_0 = rest_flux(h_ghost, h_row[k])
                    f_mass_left[k] = boundary_mass_flux(f_mass_wall, 0, n_cells[k], c,
                                                        BOUNDARY_WALL)
                    f_mom_left[k] = f_mom_0
                    crossing_prev[k] = MOVING_BEFORE_START
                h_next = V()
                q_next = V()
                stage_h_out = V()
                stage_q_out = V()
                since_out = V64()
                depth_out = V64()
                state_out = VI()
                rest_out = V64()
                i = int(0)
                while i < i0:
                    q_row = lane_state_q[g, i]
                    h_right = lane_state_h[g, i + 1]
                    q_right = lane_state_q[g, i + 1]
                    since_i = lane_since[g, i]
                    depth_i = lane_depth[g, i]
                    since_r = lane_since[g, i + 1]
                    depth_r = lane_depth[g, i + 1]
                    state_i = lane_cell_state[g, i]
                    rest_i = lane_rest_start[g, i]
                    if c.has_field != 0:
                        field_i = lane_field[g, i]
                    old_stage_h = lane_h[g, i]
                    old_stage_q = lane_q[g, i]
                    for k in range(L):
                        n = n_cells[k]
                        active = live[k] != 0
                        hk = h_row[k]
                        qk = q_row[k]
                        f_mass, f_mom_right, f_mom_next = rest_flux(hk, h_right[k])
                        f_mass_right = boundary_mass_flux(f_mass, i + 1, n, c, BOUNDARY_WALL)
                        f_cell = lane_friction(c, friction[k], field_i[k], static_increment[k], hk,
                                               qk, h_dry)
                        h1, q1, drive = stage_one_update(hk, qk, f_mass_left[k], f_mom_left[k],
                                                         f_mass_right, f_mom_right, dt[k], dx, i,
                                                         0, gravity[k], f_cell, h_dry, zero)
                        h_new, q_new = stage_two_update(hk, qk, h1, drive, f_mass_left[k],
                                                        f_mom_left[k], f_mass_right, f_mom_right,
                                                        dt[k], dx, i, 0, gravity[k], f_cell,
                                                        h_dry, zero)
                        state_out[k] = state_i[k]
                        rest_out[k] = rest_i[k]
                        if active:
                            if i == 0:
                                wall_changed[k] = wall_cell_changed(hk, h_new, q_new)
                                wall_discharge[k] = wp.float64(q_new)
                            (sm, qm, hm, wl, dc, hr) = reduce_cell(
                                speed_max[k], q_abs_max[k], h_min[k], wet_last[k],
                                depth_changed[k], h_rest_max[k], i, hk, h_new, q_new, h_dry, beta,
                                depth_tolerance[k])
                            speed_max[k] = sm
                            q_abs_max[k] = qm
                            h_min[k] = hm
                            wet_last[k] = wl
                            depth_changed[k] = dc
                            h_rest_max[k] = hr
                            if track != 0:
                                (st, rs, rn, rmin, rmax, rmov, me,
                                 fn) = lane_refailure_cell(c, i, h_new, q_new, h_dry,
                                                           runout_threshold, t_end[k], state_i[k],
                                                           rest_i[k], remob_new[k], remob_min[k],
                                                           remob_max[k], remob_moving[k],
                                                           moving_end[k], front_next[k])
                                state_out[k] = st
                                rest_out[k] = rs
                                remob_new[k] = rn
                                remob_min[k] = rmin
                                remob_max[k] = rmax
                                remob_moving[k] = rmov
                                moving_end[k] = me
                                front_next[k] = fn
                        crossing_here, unused = cell_disturbance(causal, hk, hk, qk, since_i[k],
                                                                 depth_i[k], dx64, h_dry, beta)
                        valid_r = int(0)
                        if i + 1 < n:
                            valid_r = causal
                        crossing_right, unused_r = cell_disturbance(valid_r, hk, h_right[k],
                                                                    q_right[k], since_r[k],
                                                                    depth_r[k], dx64, h_dry, beta)
                        since, depth = lane_motion_start(qk, q_new, hk, since_i[k], depth_i[k],
                                                         t[k], t_end[k], crossing_prev[k],
                                                         crossing_right)
                        since_out[k] = since_i[k]
                        depth_out[k] = depth_i[k]
                        h_next[k] = hk
                        q_next[k] = qk
                        stage_h_out[k] = old_stage_h[k]
                        stage_q_out[k] = old_stage_q[k]
                        if active:
                            since_out[k] = since
                            depth_out[k] = depth
                            if i < i0 - 2:
                                h_next[k] = h_new
                                q_next[k] = q_new
                            else:  # read by the sweeps: their window's stage state; kept
                                stage_h_out[k] = h1
                                stage_q_out[k] = q1
                                if i == i0 - 2:
                                    keep_h_a[k] = h_new
                                    keep_q_a[k] = q_new
                                else:
                                    keep_h_b[k] = h_new
                                    keep_q_b[k] = q_new
                        crossing_prev[k] = crossing_here
                        f_mass_left[k] = f_mass_right
                        f_mom_left[k] = f_mom_next  # the next cell's view of the face
                    lane_state_h[g, i] = h_next
                    lane_state_q[g, i] = q_next
                    lane_h[g, i] = stage_h_out
                    lane_q[g, i] = stage_q_out
                    lane_since[g, i] = since_out
                    lane_depth[g, i] = depth_out
                    if track != 0:
                        lane_cell_state[g, i] = state_out
                        lane_rest_start[g, i] = rest_out
                    h_row = h_right
                    i = i + 1
            # ------------------------------------------------ stage one: (h, q) -> stage
            # the window at i0 from the start state (its disturbances too); cells i0 and
            # i0 + 1's disturbances are kept for stage two
            ia = wp.max(i0 - 2, 0)
            ib = wp.max(i0 - 1, 0)
            x_b, before_b = start_disturbances(lane_state_h, lane_state_q, lane_since, lane_depth,
                                               c, g, ib, causal)
            x_c, before_c = start_disturbances(lane_state_h, lane_state_q, lane_since, lane_depth,
                                               c, g, i0, causal)
            x_d, before_d = start_disturbances(lane_state_h, lane_state_q, lane_since, lane_depth,
                                               c, g, i0 + 1, causal)
            # cell i0 - 1's crossing time, for stage two's motion-start records (a ghost's: long ago)
            crossing_prev = x_b
            if i0 == 0:
                for k in range(L):
                    crossing_prev[k] = MOVING_BEFORE_START
            lane_x[g, i0] = x_c
            lane_before[g, i0] = before_c
            lane_x[g, i0 + 1] = x_d
            lane_before[g, i0 + 1] = before_d
            (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, x_c, before_c, x_d,
             before_d, f_mass_left, f_mom_left) = window_start(
                c, n_cells, i0, causal, t_end, lane_state_h[g, ia], lane_state_q[g, ia],
                lane_state_h[g, ib], lane_state_q[g, ib], lane_state_h[g, i0], lane_state_q[g, i0],
                lane_state_h[g, i0 + 1], lane_state_q[g, i0 + 1], lane_state_h[g, 0],
                lane_state_q[g, 0], lane_state_h[g, 1], lane_state_q[g, 1], x_b, before_b, x_c,
                before_c, x_d, before_d)
            h_out = V()
            q_out = V()
            drive_out = V()
            x_out = V64()
            before_out = V()
            i = i0
            while i < i_end:
                j = wp.min(i + 2, n_row - 1)
                h_e_in = lane_state_h[g, j]
                q_e_in = lane_state_q[g, j]
                since_e = lane_since[g, j]
                depth_e = lane_depth[g, j]
                stage_h_old = lane_h[g, i]
                stage_q_old = lane_q[g, i]
                drive_old = lane_drive[g, i]
                if c.has_field != 0:
                    field_i = lane_field[g, i]
                for k in range(L):
                    n = n_cells[k]
                    h_i = h_c[k]
                    q_i = q_c[k]
                    h_dk = h_d[k]
                    q_dk = q_d[k]
                    u_dk = u_d[k]
                    (f_mass_right, f_mom_c, f_mom_d, h_e, q_e, u_e, s_h_d, s_u_d, dh_de,
                     du_de) = lane_face(c, i, n, h_i, q_i, u_c[k], s_h_c[k], s_u_c[k], h_dk, q_dk,
                                        u_dk, dh_cd[k], du_cd[k], h_e_in[k], q_e_in[k], x_c[k],
                                        before_c[k], x_d[k], before_d[k], t_end[k], h_dry, beta,
                                        theta)
                    valid_e = int(0)
                    if i + 2 < n:
                        valid_e = causal
                    x_e, before_e = cell_disturbance(valid_e, h_e, h_e, q_e, since_e[k],
                                                     depth_e[k], dx64, h_dry, beta)
                    f_cell = lane_friction(c, friction[k], field_i[k], static_increment[k], h_i,
                                           q_i, h_dry)
                    h1, q1, drive = stage_one_update(h_i, q_i, f_mass_left[k], f_mom_left[k],
                                                     f_mass_right, f_mom_c, dt[k], dx, i, 0,
                                                     gravity[k], f_cell, h_dry, zero)
                    # the stage state of a lane outside its active cells stays as it was: the
                    # member shape leaves it, and reads it beyond the active cells
                    h_out[k] = stage_h_old[k]
                    q_out[k] = stage_q_old[k]
                    drive_out[k] = drive_old[k]
                    if live[k] != 0 and i < n_active[k]:
                        h_out[k] = h1
                        q_out[k] = q1
                        drive_out[k] = drive
                    if i == n - 1:
                        outflow[k] = f_mass_right
                    x_out[k] = x_e
                    before_out[k] = before_e
                    f_mass_left[k] = f_mass_right
                    f_mom_left[k] = f_mom_d  # the next cell's view of the face
                    h_c[k] = h_dk
                    q_c[k] = q_dk
                    u_c[k] = u_dk
                    s_h_c[k] = s_h_d
                    s_u_c[k] = s_u_d
                    x_c[k] = x_d[k]
                    before_c[k] = before_d[k]
                    h_d[k] = h_e
                    q_d[k] = q_e
                    u_d[k] = u_e
                    dh_cd[k] = dh_de
                    du_cd[k] = du_de
                    x_d[k] = x_e
                    before_d[k] = before_e
                lane_h[g, i] = h_out
                lane_q[g, i] = q_out
                lane_drive[g, i] = drive_out
                if i + 2 < n_row:  # cell i + 2's disturbance, for stage two
                    lane_x[g, i + 2] = x_out
                    lane_before[g, i + 2] = before_out
                i = i + 1
            # ------------------------------------------------ stage two: stage -> (h, q)
            (h_c, q_c, u_c, s_h_c, s_u_c, h_d, q_d, u_d, dh_cd, du_cd, x_c, before_c, x_d,
             before_d, f_mass_left, f_mom_left) = window_start(
                c, n_cells, i0, causal, t_end, lane_h[g, ia], lane_q[g, ia], lane_h[g, ib],
                lane_q[g, ib], lane_h[g, i0], lane_q[g, i0], lane_h[g, i0 + 1], lane_q[g, i0 + 1],
                lane_h[g, 0], lane_q[g, 0], lane_h[g, 1], lane_q[g, 1], x_b, before_b,
                lane_x[g, i0], lane_before[g, i0], lane_x[g, i0 + 1], lane_before[g, i0 + 1])
            since_out = V64()
            depth_out = V64()
            state_out = VI()
            rest_out = V64()
            i = i0
            while i < i_end:
                j = wp.min(i + 2, n_row - 1)
                start_h = lane_state_h[g, i]
                start_q = lane_state_q[g, i]
                since_in = lane_since[g, i]
                depth_in = lane_depth[g, i]
                state_in = lane_cell_state[g, i]
                rest_in = lane_rest_start[g, i]
                h_e_in = lane_h[g, j]
                q_e_in = lane_q[g, j]
                x_e_in = lane_x[g, j]
                before_e_in = lane_before[g, j]
                drive_in = lane_drive[g, i]
                if c.has_field != 0:
                    field_i = lane_field[g, i]
                for k in range(L):
                    n = n_cells[k]
                    active = live[k] != 0 and i < n_active[k]
                    h_i = h_c[k]  # stage one's state of cell i
                    q_i = q_c[k]
                    h_dk = h_d[k]
                    q_dk = q_d[k]
                    u_dk = u_d[k]
                    (f_mass_right, f_mom_c, f_mom_d, h_e, q_e, u_e, s_h_d, s_u_d, dh_de,
                     du_de) = lane_face(c, i, n, h_i, q_i, u_c[k], s_h_c[k], s_u_c[k], h_dk, q_dk,
                                        u_dk, dh_cd[k], du_cd[k], h_e_in[k], q_e_in[k], x_c[k],
                                        before_c[k], x_d[k], before_d[k], t_end[k], h_dry, beta,
                                        theta)
                    # cell i + 2's disturbance from the step's start (stage one's); a cell
                    # without a causality state has the window's depth
                    x_e = x_e_in[k]
                    before_e = before_e_in[k]
                    if causal == 0 or i + 2 >= n:
                        x_e = MOVING_BEFORE_START
                        before_e = h_e
                    h_old = start_h[k]
                    q_old = start_q[k]
                    f_cell = lane_friction(c, friction[k], field_i[k], static_increment[k], h_old,
                                           q_old, h_dry)
                    h_new, q_driven, threshold = stage_two_impulses(
                        h_old, q_old, h_i, drive_in[k], f_mass_left[k], f_mom_left[k],
                        f_mass_right, f_mom_c, dt[k], dx, i, 0, gravity[k], f_cell, zero)
                    if i == n - 1:
                        end_flux = T(0.5) * dt[k] * (outflow[k] + f_mass_right) * outlet_area(
                            n, dx, 0)
                        outflow_step[k] = wp.float64(end_flux)
                        if active:
                            reached_end[k] = 1
                    q_new = stage_two_friction(h_new, q_driven, threshold, h_dry, h_old, q_old)
                    state_out[k] = state_in[k]
                    rest_out[k] = rest_in[k]
                    # member.finish_cell: the records, the motion start, the new state
                    if active:
                        if i == 0:
                            wall_changed[k] = wall_cell_changed(h_old, h_new, q_new)
                            wall_discharge[k] = wp.float64(q_new)
                        (sm, qm, hm, wl, dc, hr) = reduce_cell(
                            speed_max[k], q_abs_max[k], h_min[k], wet_last[k], depth_changed[k],
                            h_rest_max[k], i, h_old, h_new, q_new, h_dry, beta,
                            depth_tolerance[k])
                        speed_max[k] = sm
                        q_abs_max[k] = qm
                        h_min[k] = hm
                        wet_last[k] = wl
                        depth_changed[k] = dc
                        h_rest_max[k] = hr
                        if track != 0:
                            (st, rs, rn, rmin, rmax, rmov, me,
                             fn) = lane_refailure_cell(c, i, h_new, q_new, h_dry, runout_threshold,
                                                       t_end[k], state_in[k], rest_in[k],
                                                       remob_new[k], remob_min[k], remob_max[k],
                                                       remob_moving[k], moving_end[k],
                                                       front_next[k])
                            state_out[k] = st
                            rest_out[k] = rs
                            remob_new[k] = rn
                            remob_min[k] = rmin
                            remob_max[k] = rmax
                            remob_moving[k] = rmov
                            moving_end[k] = me
                            front_next[k] = fn
                    # the neighbours' crossing times at the step's start: cell i - 1's (carried)
                    # and cell i + 1's (the window's d), as record_motion_start_in_sweep takes them
                    since, depth = lane_motion_start(q_old, q_new, h_old, since_in[k], depth_in[k],
                                                     t[k], t_end[k], crossing_prev[k], x_d[k])
                    since_out[k] = since_in[k]
                    depth_out[k] = depth_in[k]
                    h_out[k] = h_old
                    q_out[k] = q_old
                    if active:
                        since_out[k] = since
                        depth_out[k] = depth
                        h_out[k] = h_new
                        q_out[k] = q_new
                    crossing_prev[k] = x_c[k]
                    f_mass_left[k] = f_mass_right
                    f_mom_left[k] = f_mom_d
                    h_c[k] = h_dk
                    q_c[k] = q_dk
                    u_c[k] = u_dk
                    s_h_c[k] = s_h_d
                    s_u_c[k] = s_u_d
                    x_c[k] = x_d[k]
                    before_c[k] = before_d[k]
                    h_d[k] = h_e
                    q_d[k] = q_e
                    u_d[k] = u_e
                    dh_cd[k] = dh_de
                    du_cd[k] = du_de
                    x_d[k] = x_e
                    before_d[k] = before_e
                lane_state_h[g, i] = h_out
                lane_state_q[g, i] = q_out
                lane_since[g, i] = since_out
                lane_depth[g, i] = depth_out
                if track != 0:
                    lane_cell_state[g, i] = state_out
                    lane_rest_start[g, i] = rest_out
                i = i + 1
            # ------------------------------------------------ per lane: the step's records
            if i0 >= 1:  # the prefix's last two cells, read by the sweeps, now
                row_h = lane_state_h[g, i0 - 1]
                row_q = lane_state_q[g, i0 - 1]
                for k in range(L):
                    if live[k] != 0:
                        row_h[k] = keep_h_b[k]
                        row_q[k] = keep_q_b[k]
                lane_state_h[g, i0 - 1] = row_h
                lane_state_q[g, i0 - 1] = row_q
            if i0 >= 2:
                row_h = lane_state_h[g, i0 - 2]
                row_q = lane_state_q[g, i0 - 2]
                for k in range(L):
                    if live[k] != 0:
                        row_h[k] = keep_h_a[k]
                        row_q[k] = keep_q_a[k]
                lane_state_h[g, i0 - 2] = row_h
                lane_state_q[g, i0 - 2] = row_q
            for k in range(L):
                if live[k] != 0:
                    m = member[k]
                    members.wall_changed[m] = wall_changed[k]
                    members.wall_discharge[m] = wall_discharge[k]
                    if reached_end[k] != 0:
                        members.outflow_step[m] = outflow_step[k]
                    speed = fold_resting_speed(speed_max[k], h_rest_max[k], h_dry, beta)
                    store_member_reductions(members, m, speed, q_abs_max[k], h_min[k], wet_last[k],
                                            depth_changed[k])
                    if track != 0:
                        store_refailure_reductions(members, m, moving_end[k], front_next[k])
                        members.remob_new[m] = remob_new[k]
                        members.remob_new_min[m] = remob_min[k]
                        members.remob_new_max[m] = remob_max[k]
                        members.remob_moving[m] = remob_moving[k]
                    finish_member_step(members, m, c)
                    if members.snapshot_pending[m] >= 0:
                        lane_snapshot_blend(lane_state_h, lane_state_q, snapshot_h, snapshot_q,
                                            members, c, g, k, m)
        # the lane rows back into the members' rows
        i = int(0)
        while i < n_row:
            row_h = lane_state_h[g, i]
            row_q = lane_state_q[g, i]
            row_since = lane_since[g, i]
            row_depth = lane_depth[g, i]
            row_state = lane_cell_state[g, i]
            row_rest = lane_rest_start[g, i]
            for k in range(L):
                m = member[k]
                if m >= 0:
                    h[m, i] = row_h[k]
                    q[m, i] = row_q[k]
                    members.moving_since[m, i] = row_since[k]
                    members.start_depth[m, i] = row_depth[k]
                    if track != 0:
                        members.cell_state[m, i] = row_state[k]
                        members.rest_start[m, i] = row_rest[k]
            i = i + 1

    return advance_member_lanes, L, V, V64


__all__ = ["LANES", "cell_disturbance", "lane_groups", "lane_order", "lane_rows", "lane_kernel",
           "lane_motion_start", "lane_refailure_cell", "lanes_supported", "open_end_cell"]
