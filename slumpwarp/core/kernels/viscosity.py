"""The viscous term d/dx (nu h^(3/2) du/dx) of the momentum equation (Gray & Edwards 2014;
core/viscosity.py) as Warp functions, and the kernel that applies it in the "cell" shapes.

Splitting. Heun's second stage gives each cell its new depth h* and the momentum p driven by
every impulse but friction, with the stage's friction impulse bound T
(scheme.stage_two_impulses). For a member with nu > 0 the step then ends with the viscous term
and the friction together, at fixed h*, integrated by the two-stage, second-order, L-stable
SDIRK of Alexander (1977) (gamma = 1 - 1/sqrt(2), SDIRK_GAMMA), with V(u)_i = (1 / dx^2)
[D_{i+1/2} (u_{i+1} - u_i) - D_{i-1/2} (u_i - u_{i-1})] (plus the boundaries' terms):

    stage one:  h*_i U_i = p_i + gamma dt V(U)_i - f_i,
    stage two:  h*_i u_i = p_i + (1 - gamma) dt V(U)_i + gamma dt V(u)_i - g_i,
    |f_i|, |g_i| <= T_i, f_i = T_i sgn(U_i) where U_i != 0, g_i = T_i sgn(u_i) where u_i != 0,

D = nu h_f^(3/2) at a face with h_f the harmonic mean of its two cells' depths, D = 0 at a face
with a dry side (h <= h_dry: no viscous flux, u = 0 in the dry cell). The new momentum is h* u.
Each stage is the minimum of a strictly convex function (sum of h* u^2 / 2 - b u + T |u| and
gamma dt D (du)^2 / (2 dx^2), b its drive: p, then p + (1 - gamma) dt V(U)), so it has one
solution, found by the same active-set solve. Mass is untouched, and the viscous fluxes cancel
between neighbours in both stages (each face's explicit flux is computed once for both cells:
add_explicit_impulse); momentum changes only at a wall, by friction and by the inflow.

Friction. Both stages carry the whole step's friction bound T, once (the friction is not a rate
spread over the stages): stage one is the backward-Euler step of the viscous term with gamma dt,
friction included, and stage two the convex problem with the drive p plus stage one's explicit
viscous impulse. So a cell stays exactly at rest (u = 0) whenever its net impulse -- p, the
explicit (1 - gamma) dt V(U) of stage one and the implicit viscous impulse of its neighbours --
is within its bound, and stage one's U is 0 wherever its own net impulse is: a layer at rest
(|p| <= T everywhere, nothing dragged) has no free cell in stage one, costs one sweep, touches
nothing and stays at rest bit for bit, as with backward Euler (and stage two is then not
started). Where every cell moves one way, f = g = T sgn, and the two stages are exactly the
SDIRK of the viscous term applied to the friction-clamped momentum p - T sgn(p): the viscous
part is second order in dt. (Friction spread over the stages as a force, gamma T in stage one,
would let a stopping cell's stage two friction reverse it; and an explicit trapezoid of V at
the step's start (Crank-Nicolson, TR-BDF2) would diffuse the virtual velocities p / h* of cells
held by friction, pushing deposits over their bound.) nu = 0 members never come here.

Why SDIRK2. nu dt / dx^2 reaches 10-100 at the hyperbolic CFL step: the amplification of a mode
of viscous rate z = nu h^(1/2) lambda dt is R(z) = (1 - (1 - 2 gamma) z) / (1 + gamma z)^2 =
exp(-z) + O(z^3), -0.21 < R <= 1, R -> 0 as z grows (L-stable; Crank-Nicolson's (1 - z/2) / (1
+ z/2) -> -1 leaves grid-scale modes undamped; backward Euler's 1 / (1 + z) is first order).
Both stages solve with the same weight gamma dt, and neither evaluates V at the step's start.
Price: two active-set solves per step instead of one; and the step is not monotone where z >> 1
(R < 0 for z > 2.4: a grid-scale bump can come back inverted by up to 21%; with friction a
driven cell can end at rest while the neighbours it dragged move) -- no second-order step can
be positive at every dt (Bolley & Crouzeix 1978), backward Euler is. The whole step is the
viscous stage after Heun (a Lie splitting); its propagator is conjugate (by half a viscous step)
to the symmetric Strang splitting's, so rates of growth and decay are second order in dt, while
the state at a given time carries a non-accumulating O(dt) offset (docs/refailure.md, linear
growth).

Solution: a primal-dual active set (semi-smooth Newton) iteration. Each cell is fixed (u = 0:
at rest or dry) or free with the sign s of its friction; one tridiagonal (Thomas) solve of the
free cells' rows, fixed cells as u = 0 (cyclic, Sherman-Morrison, on a periodic chute whose
end cells are both free); a free cell whose u has not the sign s becomes fixed, a fixed cell
whose net impulse exceeds its bound (by more than round-off: ROUND_OFF_MARGIN) becomes free
with that impulse's sign; repeat until no cell changes (at most VISCOUS_ITERATIONS per stage).
Each stage starts from today's clamp of its drive (free where |b| > T, s = sgn b): a layer at
rest (every cell fixed, none dragged) costs one sweep and stays at rest bit for bit; a layer
moving one way costs one solve per stage.

Boundaries (for the cells 0 .. n_solve - 1 of the step, kernels.bookkeeping.active_cells): a
wall is u = 0 at its face (the mirrored ghost, gradient 2 u / dx); an open end has no viscous
flux (a copied ghost); an inflow is u = u_in in its ghost (D of the harmonic mean of its and
the cell's depth); a periodic chute couples cells n - 1 and 0. Beyond the last active cell the
chute is dry.

The rows of Members.viscous_work (member, VISCOUS_ROWS, cell), in float64 (a float32 value
stored there and read back is the same value: every operation is made in the solver's
precision) hold each cell's h*, p (stage two's drive after add_explicit_impulse), T, the Thomas
factors, the solution (U, then u), the Sherman-Morrison vector and the active set (-1, 0,
1)."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..physics import velocity
from .bookkeeping import active_cells, record_cell_update
from .causality import record_motion_start
from .boundaries import is_periodic, left_in_effect
from .codes import BOUNDARY_INFLOW, BOUNDARY_PERIODIC, BOUNDARY_WALL, RUNNING
from .structs import Members, StepConstants

#: rows of Members.viscous_work
VISCOUS_ROWS = 7
ROW_DEPTH = wp.constant(0)  # h*, the depth after the step (fixed in the viscous step)
#: p, the momentum before the viscous impulse and friction (stage two: p + (1 - gamma) dt V(U))
ROW_DRIVEN = wp.constant(1)
ROW_THRESHOLD = wp.constant(2)  # T, the friction impulse bound
ROW_FACTOR = wp.constant(3)  # the Thomas algorithm's modified upper diagonal
ROW_VELOCITY = wp.constant(4)  # the stage's solution U or u (the eliminated right-hand side before)
ROW_CYCLIC = wp.constant(5)  # Sherman-Morrison's second solution (periodic chute)
ROW_STATE = wp.constant(6)  # 0: fixed (u = 0); -1, 1: free, the sign of its motion
#: active-set iterations at most per step (a step that needs more keeps the last iterate, with
#: no free cell moving against its friction)
VISCOUS_ITERATIONS = wp.constant(40)
#: a cell moves (is free) only where its impulse exceeds its friction bound T by more than this
#: many round-offs of T (StepConstants.round_off, the precision's machine epsilon): a stiction of
#: 3.6e-15 T in float64, 1.9e-6 T in float32. Without it a cell whose drive exceeds friction by an
#: ulp (deposits form at the friction slope) was a fixed point of the viscous step: the drag of
#: its resting neighbours took each step's ulp of impulse away again, and it crept at q ~ 1e-19
#: for ever, moving no mass (docs/numerics.md, "Viscosity")
ROUND_OFF_MARGIN = wp.constant(wp.float64(16.0))
#: gamma = 1 - 1/sqrt(2) of the two-stage L-stable SDIRK (Alexander 1977): both stages implicit
#: with the weight gamma dt, the second adding (1 - gamma) dt times the first's viscous term
SDIRK_GAMMA = wp.constant(wp.float64(1.0 - 0.5 ** 0.5))


@wp.func
def viscous_member(members: Members, c: StepConstants, m: int):
    """1 if member m takes the viscous step (nu > 0), else 0."""
    if c.viscous != 0:
        if members.viscosity[m] > wp.float64(0.0):
            return 1
    return 0


@wp.func
def store_viscous_cell(members: Members, m: int, i: int, h_new: Any, q_driven: Any,
                       threshold: Any):
    """Stage two of a viscous member: cell i's h*, p and T, for viscous_update."""
    members.viscous_work[m, ROW_DEPTH, i] = wp.float64(h_new)
    members.viscous_work[m, ROW_DRIVEN, i] = wp.float64(q_driven)
    members.viscous_work[m, ROW_THRESHOLD, i] = wp.float64(threshold)


@wp.func
def work(members: Members, m: int, row: int, i: int, like: Any):
    """Row ``row`` of cell i in the precision of ``like``."""
    return type(like)(members.viscous_work[m, row, i])


@wp.func
def set_work(members: Members, m: int, row: int, i: int, value: Any):
    members.viscous_work[m, row, i] = wp.float64(value)


@wp.func
def face_coefficient(nu: Any, h_left: Any, h_right: Any, h_dry: Any):
    """D = nu h_f^(3/2) of a face, h_f the harmonic mean 2 h_l h_r / (h_l + h_r) of the two
    cells' depths; 0 at a dry face. For a smooth profile h_f is the face's depth to O(dx^2), as
    the arithmetic mean; beside a deep cell a thin one is coupled by the stress its own depth
    can carry (h_f < 2 h_thin), and D falls to 0 continuously as it dries. (With the arithmetic
    mean a film on a patch weaker than the slope, held by the viscous stress of its deep
    resting neighbours, crept at u ~ h for ever: docs/numerics.md, "Viscosity".)"""
    if h_left <= h_dry or h_right <= h_dry:
        return nu - nu
    h_face = type(nu)(2.0) * h_left * h_right / (h_left + h_right)
    return nu * h_face * wp.sqrt(h_face)


@wp.func
def boundary_coefficients(members: Members, c: StepConstants, m: int, n_solve: int, n: int,
                          nu: Any, h_dry: Any, left: int):
    """The boundaries' terms, without the factor dt / dx^2: (diagonal term of cell 0, its
    right-hand-side term, diagonal term of cell n_solve - 1, D of the periodic face between
    cells n - 1 and 0). A wall: 2 D of the cell's depth (u = 0 half a cell away); an inflow:
    D of the inflow's and the cell's depth, times u_in on the right-hand side;
    an open end or a dry cell beyond: nothing."""
    zero = nu - nu
    two = type(nu)(2.0)
    h_first = work(members, m, ROW_DEPTH, 0, nu)
    h_last = work(members, m, ROW_DEPTH, n_solve - 1, nu)
    diag_left = zero
    rhs_left = zero
    diag_right = zero
    cyclic = zero
    if left == BOUNDARY_WALL:
        diag_left = two * face_coefficient(nu, h_first, h_first, h_dry)
    if left == BOUNDARY_INFLOW:
        h_in = type(nu)(c.inflow_depth)
        diag_left = face_coefficient(nu, h_in, h_first, h_dry)
        rhs_left = diag_left * velocity(h_in, type(nu)(c.inflow_discharge), h_dry)
    if n_solve == n:
        if c.right_boundary == BOUNDARY_WALL:
            diag_right = two * face_coefficient(nu, h_last, h_last, h_dry)
        if c.right_boundary == BOUNDARY_PERIODIC:
            cyclic = face_coefficient(nu, h_last, h_first, h_dry)
    return diag_left, rhs_left, diag_right, cyclic


@wp.func
def exceeds_bound(impulse: Any, threshold: Any, margin: Any):
    """Is the impulse beyond the friction bound, by more than round-off (``margin``: 1 +
    ROUND_OFF_MARGIN round_off)?"""
    return wp.abs(impulse) > threshold * margin


@wp.func
def round_off_margin(c: StepConstants, like: Any):
    return type(like)(1.0) + type(like)(ROUND_OFF_MARGIN * c.round_off)


@wp.func
def initial_states(members: Members, m: int, n_solve: int, h_dry: Any, margin: Any):
    """The active set of today's friction clamp: free with s = sgn p where |p| > T (by more than
    round-off: exceeds_bound) in a wet cell, else fixed. Returns (the number of free cells, the
    first and the last of them; n_solve, -1 without any)."""
    zero = h_dry - h_dry
    one = type(h_dry)(1.0)
    free = int(0)
    first = n_solve
    last = int(-1)
    i = int(0)
    while i < n_solve:
        p = work(members, m, ROW_DRIVEN, i, h_dry)
        state = zero
        if work(members, m, ROW_DEPTH, i, h_dry) > h_dry:
            if exceeds_bound(p, work(members, m, ROW_THRESHOLD, i, h_dry), margin):
                state = one
                if p < zero:
                    state = -one
                free = free + 1
                first = wp.min(first, i)
                last = i
        set_work(members, m, ROW_STATE, i, state)
        i = i + 1
    return free, first, last


@wp.func
def range_start(members: Members, m: int, start: int, r: Any, nu: Any, h_dry: Any):
    """(h of the range's first cell, D of its face with the cell before the range: 0 at x = 0)
    for the sweeps of solve_rows and update_states."""
    h_i = work(members, m, ROW_DEPTH, start, r)
    d_left = r - r
    if start > 0:
        d_left = face_coefficient(nu, work(members, m, ROW_DEPTH, start - 1, r), h_i, h_dry)
    return h_i, d_left


@wp.func
def next_in_range(members: Members, m: int, i: int, end: int, last: int, row: int, r: Any,
                  nu: Any, h_i: Any, h_dry: Any):
    """What a sweep over start .. end - 1 reads of cell i + 1: (its depth, D of the face
    between i and i + 1, its value in ``row`` (0 beyond the range)); zeros past the last cell."""
    zero = r - r
    h_next = zero
    d_right = zero
    value_next = zero
    if i < last:
        h_next = work(members, m, ROW_DEPTH, i + 1, r)
        d_right = face_coefficient(nu, h_i, h_next, h_dry)
        if i + 1 < end:
            value_next = work(members, m, row, i + 1, r)
    return h_next, d_right, value_next


@wp.func
def solve_rows(members: Members, m: int, start: int, end: int, n_solve: int, r: Any, nu: Any,
               h_dry: Any, diag_left: Any, rhs_left: Any, diag_right: Any, cyclic: Any,
               corner: int):
    """u of the active set in ROW_STATE into ROW_VELOCITY, on the cells start .. end - 1 (every
    free cell among them, and the cells just outside the range fixed): the Thomas algorithm
    (forward elimination, back substitution) on the free cells' rows, a fixed cell's row u = 0
    (its neighbours' coefficients of it dropped: they multiply 0; the face to it stays in their
    diagonals). A fixed row restarts the elimination, so a range that starts or ends at a fixed
    cell solves its free cells as the whole chute would, to the bit. ``r``: dt / dx^2. The
    boundaries' terms (boundary_coefficients) where the range reaches cell 0 or n_solve - 1.
    ``corner`` = 1 (a periodic chute, the whole range): the periodic face couples cells
    n_solve - 1 and 0, both free: Sherman-Morrison (Numerical Recipes' ``cyclic``) with a second
    right-hand side in ROW_CYCLIC, solved in the same sweeps."""
    zero = r - r
    one = zero + type(r)(1.0)
    corner_coefficient = -r * cyclic  # A[0, n - 1] = A[n - 1, 0]
    gamma = zero
    factor_prev = zero
    rhs_prev = zero
    cyclic_prev = zero
    state_prev = zero
    state_i = work(members, m, ROW_STATE, start, r)
    # D of the face with the previous cell (fixed, before the range)
    h_i, d_left = range_start(members, m, start, r, nu, h_dry)
    last = n_solve - 1
    i = start
    while i < end:
        h_next, d_right, state_next = next_in_range(members, m, i, end, last, ROW_STATE, r, nu,
                                                    h_i, h_dry)
        factor_i = zero
        rhs_i = zero
        cyclic_i = zero
        if state_i != zero:
            b = h_i + r * (d_left + d_right)
            rhs = work(members, m, ROW_DRIVEN, i, r) - work(members, m, ROW_THRESHOLD, i, r) * state_i
            z = zero
            if i == 0:
                b = b + r * (diag_left + cyclic)
                rhs = rhs + r * rhs_left
            if i == last:
                b = b + r * (diag_right + cyclic)
            if corner != 0:
                if i == 0:
                    gamma = -b
                    b = b - gamma
                    z = gamma
                if i == last:
                    b = b - corner_coefficient * corner_coefficient / gamma
                    z = corner_coefficient
            a = zero
            if state_prev != zero:
                a = -r * d_left
            upper = zero
            if state_next != zero:
                upper = -r * d_right
            denominator = b - a * factor_prev
            factor_i = upper / denominator
            rhs_i = (rhs - a * rhs_prev) / denominator
            cyclic_i = (z - a * cyclic_prev) / denominator
        set_work(members, m, ROW_FACTOR, i, factor_i)
        set_work(members, m, ROW_VELOCITY, i, rhs_i)
        if corner != 0:
            set_work(members, m, ROW_CYCLIC, i, cyclic_i)
        factor_prev = factor_i
        rhs_prev = rhs_i
        cyclic_prev = cyclic_i
        state_prev = state_i
        h_i = h_next
        state_i = state_next
        d_left = d_right
        i = i + 1
    u_next = zero
    z_next = zero
    i = end - 1
    while i >= start:
        factor_i = work(members, m, ROW_FACTOR, i, r)
        u_i = work(members, m, ROW_VELOCITY, i, r) - factor_i * u_next
        set_work(members, m, ROW_VELOCITY, i, u_i)
        if corner != 0:
            z_i = work(members, m, ROW_CYCLIC, i, r) - factor_i * z_next
            set_work(members, m, ROW_CYCLIC, i, z_i)
            z_next = z_i
        u_next = u_i
        i = i - 1
    if corner != 0:
        u_first = work(members, m, ROW_VELOCITY, 0, r)
        u_last = work(members, m, ROW_VELOCITY, last, r)
        z_first = work(members, m, ROW_CYCLIC, 0, r)
        z_last = work(members, m, ROW_CYCLIC, last, r)
        fact = (u_first + corner_coefficient * u_last / gamma) / (
            one + z_first + corner_coefficient * z_last / gamma)
        i = int(0)
        while i < n_solve:
            set_work(members, m, ROW_VELOCITY, i, work(members, m, ROW_VELOCITY, i, r)
                     - fact * work(members, m, ROW_CYCLIC, i, r))
            i = i + 1


@wp.func
def update_states(members: Members, m: int, start: int, end: int, n_solve: int, r: Any, nu: Any,
                  h_dry: Any, rhs_left: Any, cyclic: Any, margin: Any, first: int, last_free: int):
    """The active set from the solution u on the cells start .. end - 1 (solve_rows' range;
    the cells outside it are fixed, u = 0): a free cell whose u has not its sign s becomes
    fixed; a fixed wet cell whose impulse with u = 0, p + (dt / dx^2) sum D u_neighbour (+ the
    inflow's), exceeds its bound T becomes free with that impulse's sign (only a neighbour of a
    free cell can). Returns (the number of cells that changed, the range of the free cells, as
    initial_states, widened by those freed)."""
    zero = r - r
    one = zero + type(r)(1.0)
    last = n_solve - 1
    u_first = work(members, m, ROW_VELOCITY, 0, r)
    u_last = work(members, m, ROW_VELOCITY, last, r)
    changed = int(0)
    u_prev = zero
    u_i = work(members, m, ROW_VELOCITY, start, r)
    h_i, d_left = range_start(members, m, start, r, nu, h_dry)
    i = start
    while i < end:
        h_next, d_right, u_next = next_in_range(members, m, i, end, last, ROW_VELOCITY, r, nu,
                                                h_i, h_dry)
        if h_i > h_dry:
            state = work(members, m, ROW_STATE, i, r)
            if state != zero:
                if u_i * state <= zero:
                    set_work(members, m, ROW_STATE, i, zero)
                    changed = changed + 1
            else:
                impulse = work(members, m, ROW_DRIVEN, i, r) + r * (d_left * u_prev + d_right * u_next)
                if i == 0:
                    impulse = impulse + r * (rhs_left + cyclic * u_last)
                if i == last:
                    impulse = impulse + r * cyclic * u_first
                if exceeds_bound(impulse, work(members, m, ROW_THRESHOLD, i, r), margin):
                    state = one
                    if impulse < zero:
                        state = -one
                    set_work(members, m, ROW_STATE, i, state)
                    changed = changed + 1
                    first = wp.min(first, i)
                    last_free = wp.max(last_free, i)
        u_prev = u_i
        u_i = u_next
        h_i = h_next
        d_left = d_right
        i = i + 1
    return changed, first, last_free


@wp.func
def active_set_solve(members: Members, m: int, n_solve: int, r: Any, nu: Any, h_dry: Any,
                     diag_left: Any, rhs_left: Any, diag_right: Any, cyclic: Any, margin: Any,
                     first: int, last_free: int, periodic: int):
    """The active-set iteration of one implicit stage (the viscous weight ``r``, the drive in
    ROW_DRIVEN, the initial active set in ROW_STATE with its free cells in first .. last_free):
    each iteration solves and updates only the range of the free cells and one fixed cell beyond
    each end (only there can a cell change; on a periodic chute, every cell). Returns (the
    iterations taken, the range of the free cells, widened by those freed)."""
    zero = r - r
    if rhs_left != zero:
        first = 0  # the inflow drags cell 0
        last_free = wp.max(last_free, 0)
    iterations = int(0)
    while iterations < VISCOUS_ITERATIONS:
        iterations = iterations + 1
        start = wp.max(first - 1, 0)
        end = wp.min(last_free + 2, n_solve)
        corner = int(0)
        if periodic != 0:
            start = 0
            end = n_solve
            if cyclic > zero:
                if work(members, m, ROW_STATE, 0, r) != zero:
                    if work(members, m, ROW_STATE, n_solve - 1, r) != zero:
                        corner = 1
        solve_rows(members, m, start, end, n_solve, r, nu, h_dry, diag_left, rhs_left, diag_right,
                   cyclic, corner)
        changed, first, last_free = update_states(members, m, start, end, n_solve, r, nu, h_dry,
                                                  rhs_left, cyclic, margin, first, last_free)
        if changed == 0:
            break
    return iterations, first, last_free


@wp.func
def stage_velocity(members: Members, m: int, i: int, h_dry: Any):
    """u of cell i after an implicit stage, as viscous_cell_result reads it: 0 where the cell
    is fixed or dry, or where a free cell's last iterate moves against its friction."""
    zero = h_dry - h_dry
    u = zero
    state = work(members, m, ROW_STATE, i, h_dry)
    if work(members, m, ROW_DEPTH, i, h_dry) > h_dry and state != zero:
        u_i = work(members, m, ROW_VELOCITY, i, h_dry)
        if u_i * state > zero:
            u = u_i
    return u


@wp.func
def add_explicit_impulse(members: Members, m: int, n_solve: int, weight: Any, nu: Any,
                         h_dry: Any, diag_left: Any, rhs_left: Any, diag_right: Any, cyclic: Any,
                         first: int, last_free: int, periodic: int):
    """SDIRK's explicit part: ROW_DRIVEN += ``weight`` [D_{i+1/2} (U_{i+1} - U_i) - D_{i-1/2}
    (U_i - U_{i-1})] with U stage one's velocity (stage_velocity; the boundaries' terms of
    boundary_coefficients: a wall's - diag U, an inflow's rhs - diag U, the periodic face),
    ``weight`` = (1 - gamma) dt / dx^2, on the cells next to stage one's free cells first ..
    last_free (every cell on a periodic chute). Each face's flux is computed once and given to
    both its cells (they cancel to the bit); a cell whose impulse is 0 keeps its p to the bit."""
    zero = nu - nu
    last = n_solve - 1
    start = wp.max(first - 1, 0)
    end = wp.min(last_free + 2, n_solve)
    if periodic != 0:
        start = 0
        end = n_solve
    u_first = stage_velocity(members, m, 0, h_dry)
    u_last = stage_velocity(members, m, last, h_dry)
    h_i = work(members, m, ROW_DEPTH, start, nu)
    u_i = stage_velocity(members, m, start, h_dry)
    flux_left = zero  # D_{i-1/2} (U_i - U_{i-1})
    if start > 0:
        h_prev = work(members, m, ROW_DEPTH, start - 1, nu)
        flux_left = face_coefficient(nu, h_prev, h_i, h_dry) * (
            u_i - stage_velocity(members, m, start - 1, h_dry))
    i = start
    while i < end:
        flux_right = zero
        h_next = zero
        u_next = zero
        if i < last:
            h_next = work(members, m, ROW_DEPTH, i + 1, nu)
            u_next = stage_velocity(members, m, i + 1, h_dry)
            flux_right = face_coefficient(nu, h_i, h_next, h_dry) * (u_next - u_i)
        impulse = flux_right - flux_left
        if i == 0:
            impulse = impulse + rhs_left - diag_left * u_i + cyclic * (u_last - u_i)
        if i == last:
            impulse = impulse - diag_right * u_i + cyclic * (u_first - u_i)
        if impulse != zero:
            set_work(members, m, ROW_DRIVEN, i, work(members, m, ROW_DRIVEN, i, nu)
                     + weight * impulse)
        flux_left = flux_right
        h_i = h_next
        u_i = u_next
        i = i + 1


@wp.func
def viscous_update(members: Members, c: StepConstants, m: int, n_solve: int, n: int, dt: Any,
                   t: wp.float64):
    """The viscous step of member m over the step [t, t + dt] on its cells 0 .. n_solve - 1
    (stage two stored their h*, p, T: store_viscous_cell); the result is read by
    viscous_cell_result. Two implicit stages of the L-stable SDIRK2 (SDIRK_GAMMA = gamma), each
    the convex problem with the friction bound T: stage one with the viscous weight gamma dt,
    drive p; stage two with gamma dt, drive p + (1 - gamma) dt V(U) (U: stage one's velocity;
    add_explicit_impulse). Each starts from today's clamp. Returns the active-set iterations of
    both stages (0: every cell fixed, and nothing drags one: p is not touched and nothing
    solved)."""
    zero = dt - dt
    nu = type(dt)(members.viscosity[m])
    h_dry = type(dt)(c.h_dry)
    dx = type(dt)(c.dx)
    gamma = type(dt)(SDIRK_GAMMA)
    r = dt / (dx * dx)
    r_implicit = gamma * r
    r_explicit = (type(dt)(1.0) - gamma) * r
    margin = round_off_margin(c, dt)
    free, first, last_free = initial_states(members, m, n_solve, h_dry, margin)
    diag_left, rhs_left, diag_right, cyclic = boundary_coefficients(
        members, c, m, n_solve, n, nu, h_dry, left_in_effect(c, t))
    if free == 0 and rhs_left == zero:
        return int(0)
    periodic = int(0)
    if is_periodic(c):
        periodic = 1
    iterations, first, last_free = active_set_solve(
        members, m, n_solve, r_implicit, nu, h_dry, diag_left, rhs_left, diag_right, cyclic,
        margin, first, last_free, periodic)
    add_explicit_impulse(members, m, n_solve, r_explicit, nu, h_dry, diag_left, rhs_left,
                         diag_right, cyclic, first, last_free, periodic)
    free, first, last_free = initial_states(members, m, n_solve, h_dry, margin)
    if free == 0 and rhs_left == zero:
        return iterations
    more, first, last_free = active_set_solve(
        members, m, n_solve, r_implicit, nu, h_dry, diag_left, rhs_left, diag_right, cyclic,
        margin, first, last_free, periodic)
    return iterations + more


@wp.func
def viscous_cell_result(members: Members, m: int, i: int, h_dry: Any):
    """(h*, h* u) of cell i after viscous_update: 0 where the cell is fixed or dry (and where a
    free cell's last iterate moves against its friction)."""
    h_new = work(members, m, ROW_DEPTH, i, h_dry)
    q_new = h_dry - h_dry
    u = stage_velocity(members, m, i, h_dry)
    if u != q_new:
        q_new = h_new * u
    return h_new, q_new


@wp.kernel(enable_backward=False)
def viscous_step_kernel(active: wp.array(dtype=wp.int32), h: wp.array2d(dtype=Any),
                        q: wp.array2d(dtype=Any), members: Members, c: StepConstants):
    """The "cell" shapes' end of a step for viscous members, one thread per member (after the
    stage-two kernel, which stored h*, p, T and left (h, q) as they were; before
    finish_step_kernel): viscous_update, then each cell's update recorded as stage_two_cell
    records it (record_cell_update, record_motion_start) and written."""
    m = active[wp.tid()]
    if members.status[m] != RUNNING or viscous_member(members, c, m) == 0:
        return
    zero = h[m, 0] - h[m, 0]
    h_dry = type(zero)(c.h_dry)
    n = members.n_cells[m]
    n_active = active_cells(members, m, c)
    t = members.t[m]
    viscous_update(members, c, m, n_active, n, type(zero)(members.dt[m]), t)
    i = int(0)
    while i < n_active:
        h_old = h[m, i]
        q_old = q[m, i]
        h_new, q_new = viscous_cell_result(members, m, i, h_dry)
        outflow = zero
        if i == n - 1:
            outflow = type(zero)(members.outflow_step[m])  # stage_two_cell's
        record_cell_update(members, c, m, i, n, h_old, h_new, q_new, h_dry, outflow)
        record_motion_start(members, c, m, i, n, h_old, q_old, q_new, t, t + members.dt[m])
        h[m, i] = h_new
        q[m, i] = q_new
        i = i + 1
