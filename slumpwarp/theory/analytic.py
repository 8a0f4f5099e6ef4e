"""Exact and asymptotic solutions of Hogg's shallow-layer slump model (Sec. II).

Dimensionless units of the paper: x / x0, h / h0, velocities and times scaled
so that, while the material moves downslope (u > 0),

    h_t + (u h)_x = 0,        u_t + u u_x + h_x = -eps^3,

with a back wall u(0, t) = 0 and an initial lock h = 1, u = 0 on 0 < x < 1.
Everything here is NumPy, vectorised over x and t (which broadcast), and
pure. The contents:

* the exact front (valid for any eps, any lock): `front_position`,
  `front_velocity`, `runout_exact`;
* the drag-free dam break (eps = 0): the Ritter fan `ritter_fan` (exact until
  the rarefaction reflects from the wall at t = 1, and afterwards ahead of the
  first reflected characteristic `first_reflected_characteristic`), the
  interaction region behind that characteristic from the hodograph solution
  (eq. 2.13) `interaction_region`, both together `drag_free_lock`, and the
  large-time limit (eq. 2.14) `large_time_limit`;
* the sliding-reservoir fan on a friction slope `friction_slope_fan`
  (reference only: for this problem only its front is exact) and the
  relations at the edge of the moving region `moving_region_edge_gradients`,
  `moving_region_edge_speed`, `moving_region_edge_position_small_time`.

Riemann invariants: alpha = u + 2 sqrt(h) is carried by C+ (dx/dt = u + sqrt h)
and beta = u - 2 sqrt(h) by C- (dx/dt = u - sqrt h); with drag both decrease
at rate eps^3 along their characteristics.

Finding on eq. 2.13 (see docs/theory.md): the paper prints the region of
validity as 0 < x < 1 + 2t - 3 t^(2/3). Integrating the C+ characteristic that
leaves the wall at t = 1 through the Ritter fan, dx/dt = (4 + (x - 1)/t)/3,
gives x = 1 + 2t - 3 t^(1/3); the exponent 2/3 is a misprint for 1/3. Eq. 2.13
itself reduces on that curve (alpha = 2) to t = 8 / (2 - beta)^(3/2), which is
exactly the Ritter fan's beta there, so the printed formula for t is right.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.special import hyp2f1

from ..core.parameters import ParameterError, check_range
from .constants import T_S

log = logging.getLogger(__name__)

#: Time at which the head of the Ritter rarefaction (speed -1) reaches the
#: back wall; the undisturbed reservoir is gone after it [dimensionless].
RITTER_WALL_REFLECTION_TIME = 1.0

# Gauss-Legendre rule for the integral in `interaction_region_position`; the
# integrand is smooth and positive, 48 nodes give round-off accuracy.
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(48)


@dataclass(frozen=True)
class FlowState:
    """Depth h and depth-averaged velocity u at the requested points.

    Both are arrays of the broadcast shape of the (x, t) inputs; ``valid`` is
    a boolean array of that shape, True where the formula that produced the
    state is exact for the problem it is documented for.
    """

    h: np.ndarray
    u: np.ndarray
    valid: np.ndarray


# ---------------------------------------------------------------- the front


def front_arrest_time(eps: float) -> float:
    """Time at which the front stops, t = 2 / eps^3 [dimensionless]; inf for eps = 0."""
    eps3 = float(eps) ** 3
    return np.inf if eps3 == 0.0 else 2.0 / eps3


def expected_arrest_time(eps3) -> np.ndarray:
    """The planar model's arrest time max(2/eps^3, T_S/eps^2): the front's exact arrest and the
    back wall's (eq. 2.20, T_S from `theory.constants`), vectorised over ``eps3``; NaN where
    eps^3 <= 0 (no arrest). What progress bars and batch costs measure against."""
    eps3 = np.asarray(eps3, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = np.maximum(2.0 / eps3, T_S / np.cbrt(eps3) ** 2)
    return np.where(eps3 > 0, t, np.nan)


def front_velocity(t, eps: float) -> np.ndarray:
    """Front speed dx_f/dt = 2 - eps^3 t until the front stops at t = 2/eps^3, then 0.

    Exact for any eps: the front is the leading C+ characteristic, on which
    alpha = u + 2 sqrt(h) starts at 2 and decreases at rate eps^3 while h = 0.
    """
    t = np.asarray(t, dtype=float)
    eps3 = float(eps) ** 3
    return np.where(t < front_arrest_time(eps), 2.0 - eps3 * t, 0.0)


def front_position(t, eps: float) -> np.ndarray:
    """Front position x_f = 1 + 2t - eps^3 t^2 / 2, constant after t = 2/eps^3."""
    t = np.asarray(t, dtype=float)
    eps3 = float(eps) ** 3
    t_moving = np.minimum(t, front_arrest_time(eps))
    return 1.0 + 2.0 * t_moving - 0.5 * eps3 * t_moving**2


def runout_exact(eps: float) -> float:
    """Exact runout x_inf = 1 + 2 / eps^3 (position of the arrested front tip)."""
    return 1.0 + 2.0 / float(eps) ** 3


# ------------------------------------------------- drag-free dam break: fan


def first_reflected_characteristic(t) -> np.ndarray:
    """Position of the C+ characteristic leaving the wall at t = 1, for t >= 1.

    Through the Ritter fan dx/dt = u + sqrt(h) = (4 + (x - 1)/t)/3, whose
    solution through (x, t) = (0, 1) is x = 1 + 2t - 3 t^(1/3). Behind it
    (smaller x) the flow has felt the reflected wave and eq. 2.13 holds; ahead
    of it the Ritter fan is still exact. (The paper prints 3 t^(2/3).)
    """
    t = np.asarray(t, dtype=float)
    return 1.0 + 2.0 * t - 3.0 * np.cbrt(t)


def ritter_fan_is_valid(x, t) -> np.ndarray:
    """True where the Ritter fan is the exact drag-free lock-release solution.

    That is for 0 <= x, 0 < t <= 1 (before the rarefaction head reaches the
    wall), and for t > 1 ahead of `first_reflected_characteristic`.
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    before_reflection = t <= RITTER_WALL_REFLECTION_TIME
    ahead_of_reflection = x >= first_reflected_characteristic(np.maximum(t, 1.0))
    return (x >= 0.0) & (t > 0.0) & (before_reflection | ahead_of_reflection)


def ritter_fan(x, t) -> FlowState:
    """Drag-free (eps = 0) dam break of the unit lock 0 < x < 1, wall at x = 0.

    The right-going rarefaction centred at x = 1 with similarity variable
    s = (x - 1)/t:  h = ((2 - s)/3)^2, u = 2 (1 + s)/3 for -1 <= s <= 2;
    h = 1, u = 0 for s < -1 (undisturbed reservoir); h = 0, u = 0 beyond the
    front s > 2. ``valid`` marks `ritter_fan_is_valid`: all x for t <= 1 and,
    after the fan reflects from the wall at t = 1, only x ahead of the first
    reflected characteristic 1 + 2t - 3 t^(1/3).
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (x - 1.0) / t
    s_clipped = np.clip(s, -1.0, 2.0)
    h = ((2.0 - s_clipped) / 3.0) ** 2
    u = 2.0 * (1.0 + s_clipped) / 3.0
    dry = s > 2.0
    h = np.where(dry, 0.0, h)
    u = np.where(dry, 0.0, u)
    return FlowState(h=h, u=u, valid=ritter_fan_is_valid(x, t))


# --------------------------------- drag-free dam break: interaction region


def _z_of(alpha, beta):
    """Argument of the hypergeometric function in eq. 2.13."""
    return (2.0 - alpha) * (beta + 2.0) / ((2.0 - beta) * (alpha + 2.0))


def interaction_region_time(alpha, beta) -> np.ndarray:
    """Eq. 2.13: the time t(alpha, beta) at which the invariants meet.

    t = 64 (2 - beta)^(-3/2) (alpha + 2)^(-3/2) F(3/2, 3/2; 1; z),
    z = (2 - alpha)(beta + 2) / ((2 - beta)(alpha + 2)), defined on the
    interaction region 0 < alpha <= 2, -alpha <= beta < alpha. It solves the
    Euler-Poisson-Darboux equation t_ab = 3 (t_a - t_b) / (2 (alpha - beta))
    obtained from the hodograph relations x_b = (u + c) t_b, x_a = (u - c) t_a.
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    prefactor = 64.0 / ((2.0 - beta) * (alpha + 2.0)) ** 1.5
    return prefactor * hyp2f1(1.5, 1.5, 1.0, _z_of(alpha, beta))


def interaction_region_time_gradient(alpha, beta) -> tuple[np.ndarray, np.ndarray]:
    """Partial derivatives (t_alpha, t_beta) of eq. 2.13, analytically.

    Uses dF/dz (3/2, 3/2; 1; z) = (9/4) F(5/2, 5/2; 2; z).
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    z = _z_of(alpha, beta)
    prefactor = 64.0 / ((2.0 - beta) * (alpha + 2.0)) ** 1.5
    hyp = hyp2f1(1.5, 1.5, 1.0, z)
    dhyp_dz = 2.25 * hyp2f1(2.5, 2.5, 2.0, z)
    dz_dalpha = -4.0 * (beta + 2.0) / ((2.0 - beta) * (alpha + 2.0) ** 2)
    dz_dbeta = 4.0 * (2.0 - alpha) / ((2.0 - beta) ** 2 * (alpha + 2.0))
    t_alpha = prefactor * (-1.5 * hyp / (alpha + 2.0) + dhyp_dz * dz_dalpha)
    t_beta = prefactor * (1.5 * hyp / (2.0 - beta) + dhyp_dz * dz_dbeta)
    return t_alpha, t_beta


def _speed_plus(alpha, beta):
    """C+ speed u + c = (3 alpha + beta) / 4."""
    return 0.75 * alpha + 0.25 * beta


def _speed_minus(alpha, beta):
    """C- speed u - c = (alpha + 3 beta) / 4."""
    return 0.25 * alpha + 0.75 * beta


def interaction_region_position(alpha, beta) -> np.ndarray:
    """Position x(alpha, beta) in the interaction region, from eq. 2.13.

    Along the C+ labelled alpha the hodograph relation x_b = (u + c) t_b gives
    (x - (u + c) t)_b = -t/4 (since d(u + c)/d beta = 1/4). Integrating from
    the wall, where beta = -alpha, x = 0 and u + c = alpha/2:

        x = (u + c) t - (alpha/2) t(alpha, -alpha) - (1/4) int_{-alpha}^{beta} t(alpha, b) db.
    """
    alpha, beta = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    half_width = 0.5 * (beta + alpha)
    midpoint = 0.5 * (beta - alpha)
    nodes = midpoint[..., None] + half_width[..., None] * _GAUSS_NODES
    integral = half_width * np.sum(_GAUSS_WEIGHTS * interaction_region_time(alpha[..., None], nodes), axis=-1)
    t_here = interaction_region_time(alpha, beta)
    t_wall = interaction_region_time(alpha, -alpha)
    return _speed_plus(alpha, beta) * t_here - 0.5 * alpha * t_wall - 0.25 * integral


def interaction_region_is_valid(x, t) -> np.ndarray:
    """True on the interaction region t > 1, 0 <= x <= 1 + 2t - 3 t^(1/3)."""
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    return (t > RITTER_WALL_REFLECTION_TIME) & (x >= 0.0) & (x <= first_reflected_characteristic(t))


def _ritter_invariants(x, t):
    """(alpha, beta) of the Ritter fan, used as the first Newton guess."""
    fan = ritter_fan(x, t)
    c = np.sqrt(fan.h)
    return fan.u + 2.0 * c, fan.u - 2.0 * c


def _large_time_invariants(x, t):
    """(alpha, beta) of the large-time limit 2.14, the second Newton guess."""
    limit = large_time_limit(x, t)
    c = np.sqrt(limit.h)
    return limit.u + 2.0 * c, limit.u - 2.0 * c


def _project_into_region(alpha, beta, margin=1e-12):
    """Clip (alpha, beta) into 0 < alpha <= 2, -alpha <= beta < alpha."""
    alpha = np.clip(alpha, margin, 2.0)
    beta = np.clip(beta, -alpha, alpha - margin)
    return alpha, beta


def _newton_invariants(x, t, alpha, beta, iterations: int):
    """Damped Newton for t(alpha, beta) = t, x(alpha, beta) = x.

    The Jacobian is exact: t_a, t_b from `interaction_region_time_gradient`
    and the hodograph relations x_a = (u - c) t_a, x_b = (u + c) t_b. Each
    step is halved until the relative residual falls, so the iteration
    cannot leave the region.
    """

    def residual(a, b):
        return interaction_region_time(a, b) / t - 1.0, (interaction_region_position(a, b) - x) / t

    r_t, r_x = residual(alpha, beta)
    for _ in range(iterations):
        t_a, t_b = interaction_region_time_gradient(alpha, beta)
        x_a = _speed_minus(alpha, beta) * t_a
        x_b = _speed_plus(alpha, beta) * t_b
        det = t_a * x_b - t_b * x_a
        f_t, f_x = r_t * t, r_x * t
        d_alpha = -(x_b * f_t - t_b * f_x) / det
        d_beta = -(-x_a * f_t + t_a * f_x) / det
        norm = np.hypot(r_t, r_x)
        step = np.ones_like(alpha)
        for _ in range(30):
            a_new, b_new = _project_into_region(alpha + step * d_alpha, beta + step * d_beta)
            rt_new, rx_new = residual(a_new, b_new)
            worse = ~(np.hypot(rt_new, rx_new) < norm) & (norm > 1e-15)
            if not np.any(worse):
                break
            step = np.where(worse, 0.5 * step, step)
        alpha, beta, r_t, r_x = a_new, b_new, rt_new, rx_new
        if np.all(np.hypot(r_t, r_x) < 1e-13):
            break
    return alpha, beta, np.hypot(r_t, r_x)


def interaction_region_invariants(x, t, *, iterations: int = 60, tol: float = 1e-10):
    """Invert eq. 2.13: (alpha, beta) at points (x, t) of the interaction region.

    Returns (alpha, beta, valid); points outside the region (see
    `interaction_region_is_valid`) or where Newton did not reach a relative
    residual ``tol`` get NaN and valid = False. Newton starts from the Ritter
    fan (good near t = 1) and, where that fails, from the large-time limit.
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    inside = interaction_region_is_valid(x, t)
    xs, ts = x[inside], t[inside]
    alpha = np.full(x.shape, np.nan)
    beta = np.full(x.shape, np.nan)
    converged = np.zeros(x.shape, dtype=bool)
    if xs.size:
        a_sol = np.full(xs.shape, np.nan)
        b_sol = np.full(xs.shape, np.nan)
        done = np.zeros(xs.shape, dtype=bool)
        for guess in (_ritter_invariants, _large_time_invariants):
            todo = ~done
            if not np.any(todo):
                break
            a0, b0 = _project_into_region(*guess(xs[todo], ts[todo]), margin=1e-6)
            a0 = np.minimum(a0, 2.0 - 1e-9)
            a1, b1, res = _newton_invariants(xs[todo], ts[todo], a0, b0, iterations)
            ok = res < tol
            idx = np.flatnonzero(todo)[ok]
            a_sol[idx], b_sol[idx], done[idx] = a1[ok], b1[ok], True
        alpha[inside], beta[inside], converged[inside] = a_sol, b_sol, done
        if not np.all(done):
            log.warning("eq. 2.13 inversion did not converge at %d of %d points", np.sum(~done), done.size)
    return alpha, beta, converged


def interaction_region(x, t, **newton) -> FlowState:
    """Drag-free finite-lock solution behind the first reflected characteristic (eq. 2.13).

    Valid for t > 1 and 0 <= x <= 1 + 2t - 3 t^(1/3) (the paper's 3 t^(2/3)
    is a misprint); a point outside that range raises ParameterError naming it
    (use `drag_free_lock` for the whole flow). u = (alpha + beta)/2,
    h = ((alpha - beta)/4)^2; NaN (valid = False) only where Newton failed.
    """
    _require_interaction_region(x, t)
    alpha, beta, valid = interaction_region_invariants(x, t, **newton)
    return FlowState(h=(0.25 * (alpha - beta)) ** 2, u=0.5 * (alpha + beta), valid=valid)


def drag_free_lock(x, t) -> FlowState:
    """Complete drag-free (eps = 0) release of the unit lock, for any t > 0, x >= 0.

    The Ritter fan where it is valid and the eq. 2.13 interaction region
    behind the first reflected characteristic. t <= 0 or x < 0 raises ParameterError.
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    check_range("t", t, 0.0, None)
    check_range("x", x, 0.0, None, low_open=False)
    fan = ritter_fan(x, t)
    behind = interaction_region_is_valid(x, t) & ~fan.valid
    h, u, valid = fan.h.copy(), fan.u.copy(), fan.valid.copy()
    if np.any(behind):
        inner = interaction_region(x[behind], t[behind])
        h[behind], u[behind], valid[behind] = inner.h, inner.u, inner.valid
    return FlowState(h=h, u=u, valid=valid)


def _require_interaction_region(x, t) -> None:
    """ParameterError unless every (x, t) lies in t > 1, 0 <= x <= 1 + 2t - 3 t^(1/3)."""
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    check_range("t", t, RITTER_WALL_REFLECTION_TIME, None,
                unit="(eq. 2.13 holds only after the rarefaction reflects from the wall at t = 1)")
    outside = ~interaction_region_is_valid(x, t)
    if np.any(outside):
        k = int(np.argmax(outside.reshape(-1)))
        xk, tk = x.reshape(-1)[k], t.reshape(-1)[k]
        raise ParameterError(
            f"x = {xk:g} at t = {tk:g} is outside the region of eq. 2.13, "
            f"0 <= x <= 1 + 2t - 3 t^(1/3) = {float(first_reflected_characteristic(tk)):g}; "
            "ahead of it use ritter_fan (or drag_free_lock for any x >= 0)")


def large_time_limit(x, t) -> FlowState:
    """Eq. 2.14, the t >> 1 limit of eq. 2.13: u = x/t, h = (4 - x^2/t^2)^(1/2) / (pi t).

    Leading order only, for 0 <= x/t < 2; it carries all of the unit mass
    (integral of h over 0 < x < 2t is 1). h = 0 for x/t >= 2.
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    s = x / t
    h = np.sqrt(np.clip(4.0 - s**2, 0.0, None)) / (np.pi * t)
    return FlowState(h=h, u=np.where(s < 2.0, s, 0.0), valid=(s >= 0.0) & (s < 2.0) & (t > 1.0))


# --------------------------------------------- dam break on a friction slope


def friction_slope_fan(x, t, eps: float) -> FlowState:
    """Sliding-reservoir fan (Mangeney et al. 2000) for net deceleration eps^3.

    In the frame x' = x + eps^3 t^2/2, u' = u + eps^3 t the equations lose
    their source, and the Ritter fan in that frame gives, with
    s = (x - 1 + eps^3 t^2/2)/t,

        h = ((2 - s)/3)^2,  u = 2 (1 + s)/3 - eps^3 t   (-1 <= s <= 2),
        h = 1,              u = -eps^3 t                (s < -1),

    h = u = 0 beyond the front. REFERENCE ONLY: it assumes the reservoir
    slides (here uphill, u < 0, which Coulomb friction forbids). In Hogg's
    problem the reservoir stays at rest, so every C+ characteristic of the
    fan entered the moving region from the static edge at some t_e > 0 with
    alpha = 2 and has alpha = 2 - eps^3 (t - t_e) > 2 - eps^3 t. Only the
    front's C+ starts at the centre (t_e = 0): the front
    x_f = 1 + 2t - eps^3 t^2/2 is the one exact part (``valid`` marks only
    the front point s = 2 exactly, i.e. nowhere on a grid in general);
    elsewhere the profile is in error by O(eps^3 t). See
    `moving_region_edge_gradients` for the real edge of the moving region.
    """
    x, t = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(t, dtype=float))
    eps3 = float(eps) ** 3
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (x - 1.0 + 0.5 * eps3 * t**2) / t
    s_clipped = np.clip(s, -1.0, 2.0)
    h = ((2.0 - s_clipped) / 3.0) ** 2
    u = 2.0 * (1.0 + s_clipped) / 3.0 - eps3 * t
    dry = s > 2.0
    h = np.where(dry, 0.0, h)
    u = np.where(dry, 0.0, u)
    return FlowState(h=h, u=u, valid=np.isclose(x, front_position(t, eps), rtol=0.0, atol=1e-12))


def moving_region_edge_gradients(sigma, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(h_x, u_x) on the moving side of the edge of the static reservoir.

    The edge x_e(t), speed sigma = dx_e/dt (-1 < sigma <= 0), is not a
    characteristic: h = 1, u = 0 are continuous across it and constant along
    it, so h_t = -sigma h_x, u_t = -sigma u_x there. Mass then gives
    u_x = sigma h_x and momentum (with the full drag, u > 0 just inside)
    h_x (1 - sigma^2) = -eps^3:

        h_x = -eps^3 / (1 - sigma^2),  u_x = sigma h_x.
    """
    sigma = np.asarray(sigma, dtype=float)
    h_x = -float(eps) ** 3 / (1.0 - sigma**2)
    return h_x, sigma * h_x


def moving_region_edge_speed(h_x, eps: float) -> np.ndarray:
    """Edge speed sigma = -(1 - eps^3/|h_x|)^(1/2) given the depth gradient h_x < -eps^3 there.

    The inverse of `moving_region_edge_gradients`; the edge moves upslope
    more slowly than the sound speed 1 of the reservoir.
    """
    h_x = np.asarray(h_x, dtype=float)
    return -np.sqrt(1.0 + float(eps) ** 3 / h_x)


def moving_region_edge_position_small_time(t, eps: float) -> np.ndarray:
    """Leading-order edge trajectory x_e = 1 - t + (3/8) eps^3 t^2 for eps^3 t << 1.

    ASYMPTOTIC, not exact: it uses the Ritter gradient h_x = -2/(3t) at the
    fan head in `moving_region_edge_speed`, so sigma = -1 + (3/4) eps^3 t +
    O(eps^6 t^2). The edge lags the sliding-reservoir fan's head
    1 - t - eps^3 t^2/2 and reaches the wall at t ~ 1 + (3/8) eps^3, later
    than the drag-free t = 1.
    """
    t = np.asarray(t, dtype=float)
    return 1.0 - t + 0.375 * float(eps) ** 3 * t**2
