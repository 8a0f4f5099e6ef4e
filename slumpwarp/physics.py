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
def minmod(a: Any, b: Any):
    """Slope limiter: the smaller one-sided difference, zero at extrema (keeps h >= 0)."""
    zero = type(a)(0.0)
    if a * b <= zero:
        return zero
    if wp.abs(a) < wp.abs(b):
        return a
    return b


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
def physical_flux_mass(h: Any, u: Any):
    return h * u


@wp.func
def physical_flux_momentum(h: Any, u: Any):
    return h * u * u + type(h)(0.5) * h * h


@wp.func
def hll_flux(h_left: Any, u_left: Any, h_right: Any, u_right: Any, h_dry: Any):
    """HLL flux (mass, momentum) with the dry-front speeds u -/+ 2 sqrt(h) of a dry side.

    With these wave-speed bounds the scheme keeps h >= 0 under CFL <= 1/2
    (second-order reconstruction)."""
    zero = type(h_left)(0.0)
    two = type(h_left)(2.0)
    if h_left <= h_dry and h_right <= h_dry:
        return zero, zero
    c_left = wp.sqrt(wp.max(h_left, zero))
    c_right = wp.sqrt(wp.max(h_right, zero))
    s_left = wp.min(u_left - c_left, u_right - c_right)
    s_right = wp.max(u_left + c_left, u_right + c_right)
    if h_left <= h_dry:
        s_left = u_right - two * c_right
    if h_right <= h_dry:
        s_right = u_left + two * c_left
    f_mass_left = physical_flux_mass(h_left, u_left)
    f_mom_left = physical_flux_momentum(h_left, u_left)
    f_mass_right = physical_flux_mass(h_right, u_right)
    f_mom_right = physical_flux_momentum(h_right, u_right)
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


@wp.func
def rest_flux(h_cell_left: Any, h_cell_right: Any):
    """Flux between two cells that are both exactly at rest: pressure only, no mass.

    HLL's upwind term would move mass between resting cells (a static deposit
    would creep): between resting cells friction decides whether anything
    moves, through the momentum update, and no mass crosses until it does.
    The pressure uses the mean of the two *cell* depths, not limited face
    values: then a linear deposit h = s (x_e - x) feels exactly the force s h
    in every interior cell (and s h / 2 against the wall), so it stays at rest
    exactly when the continuum would, whatever the limiter does at the wall."""
    h_face = type(h_cell_left)(0.5) * (h_cell_left + h_cell_right)
    return type(h_cell_left)(0.0), type(h_cell_left)(0.5) * h_face * h_face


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


@wp.func
def gravity_impulse(h: Any, gravity_term: Any, dt: Any):
    """Downslope gravity over a step, dt h tan(theta) x0/(K h0)."""
    return dt * gravity_term * h


@wp.func
def friction_threshold(h: Any, friction_term: Any, dt: Any):
    """Largest friction impulse over a step, dt h tan(delta) x0/(K h0)."""
    return dt * friction_term * h
