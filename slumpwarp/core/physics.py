"""Physics of the depth-averaged granular layer as Warp functions (no kernels here).

Dimensionless shallow-layer equations of Hogg (2.8-2.9) in conservative form,
q = h u:

    h_t + q_x = 0,
    q_t + (q^2/h + h^2/2)_x = h (gravity_term - friction_term sgn(u)).

Gravity and Coulomb friction stay separate terms: friction is set-valued at
u = 0 and is applied as an impulse that can stop the material but never
reverse it (:func:`coulomb_friction`). Every function is generic over
float32/float64: literals are built from the argument's type.
"""

from __future__ import annotations

from typing import Any

import warp as wp


@wp.func
def limited_slope(a: Any, b: Any, theta: Any):
    """Generalized minmod slope from the one-sided differences a, b:
    minmod(theta a, (a + b) / 2, theta b), zero at extrema.

    theta = 1 is minmod (bitwise: the result is a or b); 1 < theta < 2 is less diffusive
    at smooth extrema-free slopes and still keeps the face values between the neighbours'
    (so h >= 0). theta = 2 would be the monotonized-central limiter, whose face value can
    reach a neighbour's depth exactly (0 beside a dry cell): Numerics allows [1, 2)."""
    zero = type(a)(0.0)
    if a * b <= zero:
        return zero
    slope = type(a)(0.5) * (a + b)
    theta_a = theta * a
    if wp.abs(theta_a) < wp.abs(slope):
        slope = theta_a
    theta_b = theta * b
    if wp.abs(theta_b) < wp.abs(slope):
        slope = theta_b
    return slope


@wp.func
def velocity(h: Any, q: Any, h_dry: Any):
    """Depth-averaged velocity; zero in (nearly) dry cells, where q/h is noise."""
    if h > h_dry:
        return q / h
    return type(h)(0.0)


@wp.func
def wave_speed(h: Any, q: Any, h_dry: Any):
    """Largest characteristic speed |u| + sqrt(h) of a cell (the CFL speed)."""
    return wp.abs(velocity(h, q, h_dry)) + wp.sqrt(wp.max(h, type(h)(0.0)))


@wp.func
def hll_flux(h_left: Any, u_left: Any, h_right: Any, u_right: Any, h_dry: Any):
    """HLL flux (mass, momentum) of plug flow, with the dry-front speeds u -/+ 2 sqrt(h) of
    a dry side: :func:`hll_flux_shaped` with beta = 1 (the same bits: every beta factor
    is an exact multiplication by one). With these wave-speed bounds the scheme keeps
    h >= 0 under CFL <= 1/2 (second-order reconstruction)."""
    return hll_flux_shaped(h_left, u_left, h_right, u_right, h_dry, type(h_left)(1.0))


@wp.func
def pressure_seen(h_mean: Any, h_cell: Any):
    """Pressure a cell feels through a face with a resting neighbour: that of the mean of the
    two cell depths, but of no more than 2 h_cell, the deepest face value a non-negative
    linear profile in the cell can have. For neighbours within a factor 3 of each other (every
    smooth profile, a linear deposit down to its last cell) this is the mean depth's pressure
    on both sides; a thin film beside a deep cell is not driven by a pressure it has no mass
    to carry (it would reach a velocity far beyond the step's CFL speed), while the deep cell
    keeps the support of the mean depth."""
    h_face = wp.min(h_mean, type(h_mean)(2.0) * h_cell)
    return type(h_mean)(0.5) * h_face * h_face


@wp.func
def resting_pressures(h_cell_left: Any, h_cell_right: Any):
    """The pressures the left and the right cell feel through a face with a resting cell on
    either side: pressure_seen of the mean of the two cell depths."""
    h_mean = type(h_cell_left)(0.5) * (h_cell_left + h_cell_right)
    return pressure_seen(h_mean, h_cell_left), pressure_seen(h_mean, h_cell_right)


@wp.func
def rest_flux(h_cell_left: Any, h_cell_right: Any):
    """Flux between two cells that are both exactly at rest: pressure only, no mass; returns
    (mass, momentum flux felt by the left cell, by the right cell).

    HLL's upwind term would move mass between resting cells (a static deposit
    would creep): between resting cells friction decides whether anything
    moves, through the momentum update, and no mass crosses until it does.
    The pressure uses the mean of the two *cell* depths, not limited face
    values: then a linear deposit h = s (x_e - x) feels exactly the force s h
    in every interior cell (and in the wall cell, with the wall's extrapolated ghost), so it
    stays at rest exactly when the continuum would, whatever the limiter does."""
    p_left, p_right = resting_pressures(h_cell_left, h_cell_right)
    return type(h_cell_left)(0.0), p_left, p_right


@wp.func
def resting_face_flux(q_b: Any, h_b: Any, u_b: Any, h_c: Any, u_c: Any, beta: Any,
                      crossed_b: int, crossed_c: int, h_before_b: Any, h_before_c: Any):
    """Flux between a resting cell and a moving one (exactly one of q_b, q_c is 0, both wet);
    returns (mass, momentum flux felt by b, by c). For the moving cell: ``crossed_*``, whether
    its motion has crossed it by the step's end (motion_crossing_time), and ``h_before_*``, its
    depth when it began to move.

    No mass leaves the resting cell: the mass flux is the moving cell's own h u where it
    points into the resting cell, else 0 (HLL's upwind term would drain the resting cell
    while friction holds it, the leak of issue 15), carrying the moving cell's own velocity
    (first-order upwind of cell values, so that what leaves a thin cell cannot leave it
    faster than its momentum). The pressure is rest_flux's: as the moving cell slows to rest
    the flux tends continuously to rest_flux, so the force on both cells is continuous
    through the arrest of the second one.

    Causality: until the moving cell's motion has crossed it, the resting cell feels the face
    as it was before the moving cell moved (rest_flux's pressure with the moving cell's depth
    then): the disturbance has not reached it. Else a failure front could outrun the
    characteristic (a supersonic ramp that solves the moving layer's equations and fails each
    resting cell by its neighbour's drop: docs/numerics.md, retrogressive failure)."""
    zero = type(h_b)(0.0)
    half = type(h_b)(0.5)
    f_mass = zero
    u_moving = u_b
    if q_b == zero:  # b rests, c moves: mass may only enter b, leftwards
        u_moving = u_c
        if u_c < zero:
            f_mass = h_c * u_c
    elif u_b > zero:  # c rests, b moves
        f_mass = h_b * u_b
    advected = beta * f_mass * u_moving
    p_b, p_c = resting_pressures(h_b, h_c)
    if q_b == zero and crossed_c == 0:
        p_b = pressure_seen(half * (h_b + h_before_c), h_b)
    if q_b != zero and crossed_b == 0:
        p_c = pressure_seen(half * (h_before_b + h_c), h_c)
    return f_mass, advected + p_b, advected + p_c


@wp.func
def motion_crossing_time(moving_since: wp.float64, h: Any, q: Any, dx: wp.float64, h_dry: Any,
                         beta: Any):
    """When the motion of a moving cell (q != 0), begun at ``moving_since``, has crossed the
    cell at its fastest wave speed: from then on it may set a resting neighbour moving
    (resting_face_flux; kernels.causality.disturbance gives a resting cell's: never)."""
    return moving_since + dx / wp.float64(shaped_wave_speed(h, q, h_dry, beta))


@wp.func
def coulomb_friction(q_driven: Any, friction_impulse: Any):
    """Apply a Coulomb friction impulse (>= 0) to the momentum q_driven reached without friction.

    Friction opposes motion and can at most stop it within a step: where the
    driving impulse is below the friction threshold the result is exactly 0
    (material at rest stays at rest; moving material arrests in finite time)."""
    if wp.abs(q_driven) <= friction_impulse:
        return type(q_driven)(0.0)
    if q_driven > type(q_driven)(0.0):
        return q_driven - friction_impulse
    return q_driven + friction_impulse


#: The static bound of a cell at rest is its Coulomb bound times 1 + 1e-6 (static_friction): far
#: above round-off (2.2e-16 in float64, 1.2e-7 in float32), far below any modelled difference of
#: forces (a deposit's force balance changes by O(dx^2) ~ 1e-4 of the bound at 100 cells per lock)
STATIC_FRICTION_MARGIN = 1.0e-6
STATIC_FRICTION_FACTOR = wp.constant(wp.float64(1.0 + STATIC_FRICTION_MARGIN))


@wp.func
def static_friction(q_driven: Any, friction_impulse: Any):
    """Coulomb friction of a cell at rest at the step's start: it stays at rest unless the driving
    impulse exceeds the bound by more than the relative margin STATIC_FRICTION_FACTOR - 1, and
    then moves with coulomb_friction's result (the bound itself subtracted).

    Without a margin a resting cell that a thin film pours into can fail by 1e-7 of its bound
    (the momentum the poured mass carries in), its faces turn to HLL for a step, whose
    diffusion hands the poured mass back, and the two cells repeat the same two states bit for
    bit for ever (docs/numerics.md, "Rough-bed members at the time limit", kind A)."""
    if wp.abs(q_driven) <= friction_impulse * type(friction_impulse)(STATIC_FRICTION_FACTOR):
        return type(q_driven)(0.0)
    return coulomb_friction(q_driven, friction_impulse)


@wp.func
def gravity_impulse(h: Any, gravity_term: Any, dt: Any):
    """Downslope gravity over a step, dt h tan(theta) x0/(K h0)."""
    return dt * gravity_term * h


@wp.func
def friction_threshold(h: Any, friction_term: Any, dt: Any):
    """Largest friction impulse over a step, dt h tan(delta) x0/(K h0)."""
    return dt * friction_term * h


# --------------------------------------------------------------------------- shape factor


@wp.func
def shaped_sound_speed(h: Any, u: Any, beta: Any):
    """sqrt(h + beta (beta - 1) u^2): half the gap between the characteristic speeds
    beta u -/+ c of the system with momentum flux beta h u^2 + h^2/2."""
    zero = type(h)(0.0)
    return wp.sqrt(wp.max(h, zero) + beta * (beta - type(h)(1.0)) * u * u)


@wp.func
def shaped_wave_speed(h: Any, q: Any, h_dry: Any, beta: Any):
    """CFL speed |beta u| + sqrt(h + beta (beta - 1) u^2) (= wave_speed for beta = 1)."""
    u = velocity(h, q, h_dry)
    return wp.abs(beta * u) + shaped_sound_speed(h, u, beta)


@wp.func
def hll_flux_shaped(h_left: Any, u_left: Any, h_right: Any, u_right: Any, h_dry: Any, beta: Any):
    """HLL flux with the momentum flux beta h u^2 + h^2/2 (shape factor beta >= 1).

    Wave-speed bounds beta u -/+ c, c = sqrt(h + beta (beta - 1) u^2), and at a dry side
    the dry-front bounds beta u -/+ 2 c (the beta = 1 values of hll_flux)."""
    zero = type(h_left)(0.0)
    two = type(h_left)(2.0)
    if h_left <= h_dry and h_right <= h_dry:
        return zero, zero
    c_left = shaped_sound_speed(h_left, u_left, beta)
    c_right = shaped_sound_speed(h_right, u_right, beta)
    s_left = wp.min(beta * u_left - c_left, beta * u_right - c_right)
    s_right = wp.max(beta * u_left + c_left, beta * u_right + c_right)
    if h_left <= h_dry:
        s_left = beta * u_right - two * c_right
    if h_right <= h_dry:
        s_right = beta * u_left + two * c_left
    half = type(h_left)(0.5)
    f_mass_left = h_left * u_left
    f_mom_left = beta * h_left * u_left * u_left + half * h_left * h_left
    f_mass_right = h_right * u_right
    f_mom_right = beta * h_right * u_right * u_right + half * h_right * h_right
    if s_left >= zero:
        return f_mass_left, f_mom_left
    if s_right <= zero:
        return f_mass_right, f_mom_right
    inv = type(h_left)(1.0) / (s_right - s_left)
    product = s_left * s_right
    f_mass = (s_right * f_mass_left - s_left * f_mass_right + product * (h_right - h_left)) * inv
    f_mom = (s_right * f_mom_left - s_left * f_mom_right
             + product * (h_right * u_right - h_left * u_left)) * inv
    return f_mass, f_mom


# --------------------------------------------------------------------------- friction laws
# Each returns the friction number F = x0 mu / (K h0) of a cell in the state (h, u);
# the kernels turn it into the bounded impulse dt F h of coulomb_friction. See
# slumpwarp/rheology.py for the laws and their parameters.


@wp.func
def mu_i_friction(f_static: Any, f_increment: Any, h: Any, u: Any, inertial_scale: Any,
                  inertial_number_0: Any, cutoff: Any):
    """mu(I): F_s + dF I / (I0 + I), I = inertial_scale |u| / h^(3/2), written as
    dF a / (a + b) with a = inertial_scale |u|, b = I0 h^(3/2) (finite as h -> 0).

    Below I / (I0 + I) = cutoff the rate-dependent part is dropped: otherwise a deposit
    whose drive exceeds mu_s by round-off creeps for ever at I ~ 1e-10 (mu(I) balancing
    the excess) instead of arresting as it does under mu_s alone."""
    a = inertial_scale * wp.abs(u)
    b = inertial_number_0 * h * wp.sqrt(wp.max(h, type(h)(0.0)))
    if a + b <= type(h)(0.0):
        return f_static
    ratio = a / (a + b)
    if ratio < cutoff:
        return f_static
    return f_static + f_increment * ratio


@wp.func
def stop_friction(f_1: Any, f_increment: Any, h: Any, stop_length: Any):
    """mu_stop(h) = mu_1 + (mu_2 - mu_1) / (1 + h / L) as a friction number."""
    return f_1 + f_increment / (type(h)(1.0) + h / stop_length)


@wp.func
def flow_rule_friction(f_1: Any, f_increment: Any, h: Any, froude: Any, beta: Any,
                       stop_length: Any):
    """Pouliquen's dynamic law mu_1 + (mu_2 - mu_1) / (1 + beta h / (L Fr)), Fr >= beta."""
    return f_1 + f_increment / (type(h)(1.0) + beta * h / (stop_length * froude))


@wp.func
def pouliquen_friction(f_1: Any, f_increment: Any, h: Any, u: Any, froude_scale: Any,
                       beta: Any, stop_length: Any):
    """Pouliquen & Forterre (2002) without hysteresis: the flow rule for Fr >= beta,
    mu_stop(h) below (Fr = froude_scale |u| / sqrt(h))."""
    froude = froude_scale * wp.abs(u) / wp.sqrt(wp.max(h, type(h)(1.0e-30)))
    if froude >= beta:
        return flow_rule_friction(f_1, f_increment, h, froude, beta, stop_length)
    return stop_friction(f_1, f_increment, h, stop_length)


@wp.func
def dynamic_friction(f_1: Any, f_increment: Any, h: Any, froude: Any, beta: Any, offset: Any,
                     stop_length: Any):
    """The dynamic branch of the hysteresis law (docs/model-notes.md, H3; Edwards et al. 2017):
    mu_d(h, Fr) = mu_1 + (mu_2 - mu_1) / (1 + beta h / (L (Fr + Gamma))), the h_stop curve
    mu_stop evaluated at the h_stop that the flow rule Fr = beta h / h_stop - Gamma (H2) gives,
    so that a steady uniform flow (tan theta = mu_d) obeys that flow rule exactly. Gamma = 0 is
    Pouliquen & Forterre's (2002) flow rule (flow_rule_friction)."""
    return f_1 + f_increment / (type(h)(1.0) + beta * h / (stop_length * (froude + offset)))


@wp.func
def start_friction(f_1: Any, f_increment: Any, f_start_increment: Any, h: Any, stop_length: Any):
    """The static branch of the hysteresis law (docs/model-notes.md, H4; Edwards et al. 2017):
    mu_s(h) = mu_3 + (mu_2 - mu_1) / (1 + h / L), the h_stop curve raised by mu_3 - mu_1
    (f_start_increment = S (mu_3 - mu_1)); a layer at rest holds while tan theta <= mu_s(h),
    i.e. for h <= h_start(theta) = L (mu_2 - mu_1 + mu_3 - tan theta) / (tan theta - mu_3)."""
    return stop_friction(f_1, f_increment, h, stop_length) + f_start_increment


@wp.func
def hysteresis_friction(f_1: Any, f_increment: Any, f_start_increment: Any, h: Any, u: Any,
                        froude_scale: Any, beta: Any, offset: Any, transition_froude: Any,
                        stop_length: Any, kappa: Any):
    """Edwards, Viroulet, Kokelaar & Gray (2017), docs/model-notes.md H1-H6, with
    Fr = froude_scale |u| / h^(1/2):

    Fr >= beta_*:     mu_d(h, Fr)                                          (dynamic_friction)
    0 < Fr < beta_*:  mu_s(h) + (Fr / beta_*)^kappa (mu_d(h, beta_*) - mu_s(h))  (intermediate)
    Fr = 0:           mu_s(h), the largest friction that holds the layer at rest (start_friction)

    beta_* = ``transition_froude``: the Froude number where the intermediate (velocity-weakening)
    and the dynamic (velocity-strengthening) branches meet; mu is continuous there for every
    offset Gamma. With Gamma = 0 and beta_* = beta this is Pouliquen & Forterre (2002), since
    mu_d(h, beta) = mu_stop(h) (docs/model-notes.md)."""
    froude = froude_scale * wp.abs(u) / wp.sqrt(wp.max(h, type(h)(1.0e-30)))
    if froude >= transition_froude:
        return dynamic_friction(f_1, f_increment, h, froude, beta, offset, stop_length)
    f_start = start_friction(f_1, f_increment, f_start_increment, h, stop_length)
    if froude <= type(h)(0.0):
        return f_start
    f_meet = dynamic_friction(f_1, f_increment, h, transition_froude, beta, offset, stop_length)
    return f_start + wp.pow(froude / transition_froude, kappa) * (f_meet - f_start)
