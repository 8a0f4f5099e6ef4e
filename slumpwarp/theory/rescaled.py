"""The rescaled arrest problem of Hogg, eqs. 2.15-2.19, solved numerically.

With T = eps^2 t, X = eps x, U = u/eps, H = h/eps^2 the slump obeys
H_T + (U H)_X = 0, U_T + U U_X + H_X = -1 (eqs. 2.15-2.16), U(0, T) = 0,
matching U -> X/T, H -> 2/(pi T) as T -> 0 (eq. 2.17). In the similarity
variable y = X/T with Hh = T H ("H hat") and Q = Hh (U - y) = Hh V:

    Hh_T = -(1/T) Q_y,                                          (2.18)
    Q_T  = -(1/T) (Q + (Q^2/Hh + Hh^2/(2T))_y + T Hh),           (2.19)

Q(0, T) = 0, Hh_y(0, T) = -T^2, Hh -> 2/pi, Q -> 0 as T -> 0. (Derived
again in docs/theory.md; they agree with the paper as printed.) The back
wall stops at the first T_s with V_y(0, T_s) = -1, i.e. U_X = 0, i.e.
H_T(0, T_s) = 0; the deposit depth there is h_inf = eps^2 H(0, T_s) =
eps^2 Hh(0, T_s)/T_s.

Away from the wall the exact solution is uniform: Hh = 2/pi, V = -T/2
(in the original variables the drag-free expanding flow u = x/t decelerated
uniformly, u = x/t - eps^3 t/2). The wall disturbs it through a wave moving
out at dy/dT = (V + (Hh/T)^(1/2))/T, which is what the domain has to
contain: `required_domain_length`.

Scheme: finite volumes on 0 < y < Y, written as shallow water with flux
f(Hh, Q)/T and effective gravity 1/T; MUSCL reconstruction of (Hh, Q) with a
van Leer limiter, HLL fluxes, the source -(Q/T + Hh) pointwise, SSP-RK3 in
T with CFL-limited steps. At the wall the mass flux is zero and the
momentum flux is the pressure Hh^2/(2 T^2) of the reconstructed wall state;
ghost values follow the boundary conditions to second order (Hh continued
with slope -T^2, Q by the quadratic through Q(0) = 0). Beyond Y the uniform
state is exact as long as Y exceeds the reach of the wall wave. The run
starts at T0 > 0 from the uniform state, stepping past the 1/T singularity;
the T0-dependence is measured (docs/theory.md) and vanishes as T0 -> 0.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger(__name__)

#: Depth Hh of the matching state as T -> 0 (eq. 2.17), 2/pi.
MATCHING_DEPTH = 2.0 / math.pi

#: Times of the profiles in Fig. 2 of the paper (T_s is appended at run time).
FIG2_TIMES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2)


@dataclass(frozen=True)
class RescaledNumerics:
    """Discretisation of the rescaled problem.

    cell_width: dy of the uniform grid in y.
    T0: start time of the integration (> 0), from the uniform matching state.
    T_end: last time integrated (must exceed the arrest time to find it).
    cfl: Courant number of the SSP-RK3 steps (<= 1).
    domain_margin: extra length of the domain beyond the reach of the wall wave.
    """

    cell_width: float = 0.01
    T0: float = 0.01
    T_end: float = 1.42
    cfl: float = 0.5
    domain_margin: float = 1.0

    def __post_init__(self):
        if not (self.cell_width > 0 and self.T0 > 0 and self.T_end > self.T0 and 0 < self.cfl <= 1):
            raise ValueError(f"invalid RescaledNumerics {self}")


@dataclass(frozen=True)
class RescaledArrest:
    """Arrest of the back wall in the rescaled problem.

    T_s: arrest time T_s = eps^2 t_s.
    H0_s: Hh(0, T_s), the rescaled depth at the wall.
    h_inf_coefficient: H0_s / T_s, so that h_inf = h_inf_coefficient * eps^2.
    cell_width, T0: the resolution and start time used.
    n_cells, domain_length, n_steps: size of the computation.
    T_s_wall_gradient: the arrest time from the first V_y(0) = -1 directly
        (one-sided derivative: converges only at first order; a cross-check).
    """

    T_s: float
    H0_s: float
    h_inf_coefficient: float
    cell_width: float
    T0: float
    n_cells: int
    domain_length: float
    n_steps: int
    T_s_wall_gradient: float | None = None


@dataclass(frozen=True)
class RescaledProfiles:
    """Profiles Hh(y, T) and V(y, T) = Q/Hh at the requested times.

    y: cell centres, shape (cell,). T: times, shape (time,).
    H_hat, V: shape (time, cell).
    """

    y: np.ndarray
    T: np.ndarray
    H_hat: np.ndarray
    V: np.ndarray


@dataclass(frozen=True)
class WallHistory:
    """Wall diagnostics at every step: T, Hh(0, T), V_y(0, T); shape (step,)."""

    T: np.ndarray
    H_wall: np.ndarray
    dVdy_wall: np.ndarray


@dataclass(frozen=True)
class RescaledRun:
    """Everything one integration produced."""

    arrest: RescaledArrest | None  # None when T_end is before the arrest
    profiles: RescaledProfiles
    wall: WallHistory = field(repr=False)


# -------------------------------------------------------------- the states


def uniform_state(T) -> tuple[float, np.ndarray]:
    """Exact solution away from the wall: Hh = 2/pi, Q = Hh V with V = -T/2."""
    T = np.asarray(T, dtype=float)
    return MATCHING_DEPTH, -0.5 * MATCHING_DEPTH * T


def wall_wave_reach(T, T0: float) -> np.ndarray:
    """Position at T of the wall wave launched at T0 into the uniform state.

    Integral of dy/dT = (-T/2 + (2/(pi T))^(1/2))/T from T0:
    y = 2 (2/pi)^(1/2) (T0^(-1/2) - T^(-1/2)) - (T - T0)/2.
    """
    T = np.asarray(T, dtype=float)
    return 2.0 * math.sqrt(MATCHING_DEPTH) * (T0**-0.5 - T**-0.5) - 0.5 * (T - T0)


def required_domain_length(numerics: RescaledNumerics) -> float:
    """Domain length Y that the wall wave cannot reach before T_end, plus the margin."""
    times = np.linspace(numerics.T0, numerics.T_end, 2001)
    return float(np.max(wall_wave_reach(times, numerics.T0))) + numerics.domain_margin


# ---------------------------------------------------- wall extrapolations


def wall_depth(H_hat: np.ndarray) -> np.ndarray:
    """Hh(0) from the first three cell averages, exact for quadratics."""
    return (11.0 * H_hat[..., 0] - 7.0 * H_hat[..., 1] + 2.0 * H_hat[..., 2]) / 6.0


def wall_velocity_gradient(H_hat: np.ndarray, Q: np.ndarray, dy: float) -> np.ndarray:
    """V_y(0) = Q_y(0) / Hh(0), because V(0) = 0.

    Q_y(0) from the cell averages of the first two cells of Q = a y + b y^2
    (Q(0) = 0): a = (7 Q_1 - Q_2) / (2 dy), second-order accurate.
    """
    Q_y = (7.0 * Q[..., 0] - Q[..., 1]) / (2.0 * dy)
    return Q_y / wall_depth(H_hat)


# ------------------------------------------------------ the discretisation


def _van_leer_slope(left: np.ndarray, centre: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Limited slope times dy: the harmonic mean of one-sided differences, 0 at extrema."""
    d_minus = centre - left
    d_plus = right - centre
    product = d_minus * d_plus
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(product > 0.0, 2.0 * product / (d_minus + d_plus), 0.0)
    return slope


def _with_ghosts(H_hat: np.ndarray, Q: np.ndarray, T: float, dy: float):
    """Arrays with two ghost cells each side, filled from the boundary conditions."""
    n = H_hat.size
    H_g = np.empty(n + 4)
    Q_g = np.empty(n + 4)
    H_g[2:-2] = H_hat
    Q_g[2:-2] = Q
    # Wall: Hh continues with the slope -T^2 (the BC), Q by the quadratic
    # through Q(0) = 0 and the first two cells, so no kink enters the slopes.
    H_g[1] = H_hat[0] + T**2 * dy
    H_g[0] = H_hat[0] + 2.0 * T**2 * dy
    Q_g[1] = -2.0 * Q[0] + Q[1] / 3.0
    # ghost 0 only feeds the (unused) slope of ghost 1
    H_g[0], Q_g[0] = H_g[1], Q_g[1]
    # Far field: the uniform state is exact beyond the wall wave.
    H_far, Q_far = uniform_state(T)
    H_g[-2:] = H_far
    Q_g[-2:] = Q_far
    return H_g, Q_g


def _physical_flux(H_hat, Q, T):
    """f(Hh, Q)/T with f = (Q, Q^2/Hh + Hh^2/(2T))."""
    return Q / T, (Q * Q / H_hat + 0.5 * H_hat * H_hat / T) / T


def _hll_flux(H_l, Q_l, H_r, Q_r, T):
    """HLL flux between reconstructed left and right states."""
    c_l = np.sqrt(H_l / T)
    c_r = np.sqrt(H_r / T)
    V_l = Q_l / H_l
    V_r = Q_r / H_r
    s_l = np.minimum(np.minimum(V_l - c_l, V_r - c_r), 0.0) / T
    s_r = np.maximum(np.maximum(V_l + c_l, V_r + c_r), 0.0) / T
    fh_l, fq_l = _physical_flux(H_l, Q_l, T)
    fh_r, fq_r = _physical_flux(H_r, Q_r, T)
    inv = 1.0 / (s_r - s_l)
    flux_h = (s_r * fh_l - s_l * fh_r + s_l * s_r * (H_r - H_l)) * inv
    flux_q = (s_r * fq_l - s_l * fq_r + s_l * s_r * (Q_r - Q_l)) * inv
    return flux_h, flux_q


def rescaled_rhs(H_hat: np.ndarray, Q: np.ndarray, T: float, dy: float):
    """Semi-discrete right-hand side (dHh/dT, dQ/dT) of eqs. 2.18-2.19 on the cells."""
    H_g, Q_g = _with_ghosts(H_hat, Q, T, dy)
    slope_h = _van_leer_slope(H_g[:-2], H_g[1:-1], H_g[2:])
    slope_q = _van_leer_slope(Q_g[:-2], Q_g[1:-1], Q_g[2:])
    # Faces i+1/2 between cells 1..n+2 of the ghosted arrays (indices shifted by one).
    H_minus = H_g[1:-1] - 0.5 * slope_h  # left face value of each cell
    H_plus = H_g[1:-1] + 0.5 * slope_h  # right face value of each cell
    Q_minus = Q_g[1:-1] - 0.5 * slope_q
    Q_plus = Q_g[1:-1] + 0.5 * slope_q
    # Interior faces between physical cells and at the far boundary: faces 1..n.
    flux_h, flux_q = _hll_flux(H_plus[1:-1], Q_plus[1:-1], H_minus[2:], Q_minus[2:], T)
    # Wall face: no mass flux; the momentum flux is the wall pressure.
    H_wall_face = H_minus[1]
    wall_flux_q = 0.5 * H_wall_face**2 / T**2
    flux_h = np.concatenate(([0.0], flux_h))
    flux_q = np.concatenate(([wall_flux_q], flux_q))
    dH = -(flux_h[1:] - flux_h[:-1]) / dy
    dQ = -(flux_q[1:] - flux_q[:-1]) / dy - (Q / T + H_hat)
    return dH, dQ


def stable_step(H_hat: np.ndarray, Q: np.ndarray, T: float, dy: float, cfl: float) -> float:
    """Largest CFL-stable step: cfl dy / max |(V +- (Hh/T)^(1/2)) / T|."""
    speed = (np.abs(Q / H_hat) + np.sqrt(H_hat / T)) / T
    return cfl * dy / float(np.max(speed))


def _ssp_rk3_step(H_hat, Q, T, dT, dy):
    """One third-order strong-stability-preserving Runge-Kutta step."""
    k_h, k_q = rescaled_rhs(H_hat, Q, T, dy)
    H1, Q1 = H_hat + dT * k_h, Q + dT * k_q
    k_h, k_q = rescaled_rhs(H1, Q1, T + dT, dy)
    H2 = 0.75 * H_hat + 0.25 * (H1 + dT * k_h)
    Q2 = 0.75 * Q + 0.25 * (Q1 + dT * k_q)
    k_h, k_q = rescaled_rhs(H2, Q2, T + 0.5 * dT, dy)
    H3 = H_hat / 3.0 + 2.0 / 3.0 * (H2 + dT * k_h)
    Q3 = Q / 3.0 + 2.0 / 3.0 * (Q2 + dT * k_q)
    return H3, Q3


# ---------------------------------------------------------- arrest finding

#: Half-width in T of the window over which Hh(0,T)/T is fitted near its minimum.
ARREST_FIT_HALF_WIDTH = 0.12
#: Degree of that fit; the fit residuals are ~1e-9, far below the
#: discretisation errors being measured.
ARREST_FIT_DEGREE = 6


def arrest_from_wall_depth(T: np.ndarray, H_wall: np.ndarray) -> tuple[float, float]:
    """(T_s, Hh(0, T_s)) from the minimum of H(0, T) = Hh(0, T)/T.

    H_T(0, T_s) = 0 is the arrest criterion (equivalent to V_y(0) = -1 through
    eq. 2.18, since Hh_T(0) = -Q_y(0)/T = -Hh(0) V_y(0)/T). Using the minimum
    of the wall depth, which the scheme gives to second order, avoids the
    one-sided derivative V_y(0), which a second-order finite-volume solution
    gives only to first order. A polynomial fitted to the step history over
    T_min +- ARREST_FIT_HALF_WIDTH is minimised; this smooths the (tiny)
    step-to-step noise of the history.
    """
    depth = H_wall / T
    k = int(np.argmin(depth))
    T_centre = float(T[k])
    window = np.abs(T - T_centre) <= ARREST_FIT_HALF_WIDTH
    if T_centre + ARREST_FIT_HALF_WIDTH > T[-1] or T_centre - ARREST_FIT_HALF_WIDTH < T[0]:
        raise RuntimeError(f"the wall-depth minimum near T = {T_centre:.4f} is not inside the integrated "
                           f"interval [{T[0]:.4f}, {T[-1]:.4f}] with its fit window; raise T_end")
    coeffs = np.polyfit(T[window] - T_centre, depth[window], ARREST_FIT_DEGREE)
    roots = np.roots(np.polyder(coeffs))
    real = roots[np.abs(roots.imag) < 1e-10].real
    real = real[np.abs(real) <= ARREST_FIT_HALF_WIDTH]
    if real.size == 0:
        raise RuntimeError("no stationary point of the wall depth inside the fit window")
    T_offset = real[np.argmin(np.polyval(coeffs, real))]
    T_s = T_centre + float(T_offset)
    return T_s, T_s * float(np.polyval(coeffs, T_offset))


def first_downward_crossing(T: np.ndarray, g: np.ndarray) -> float | None:
    """First T where g crosses zero downwards (linear interpolation), or None.

    Samples before g first becomes positive are skipped: the uniform start
    violates V(0) = 0 by T0/2 and the first steps near the wall are that
    start-up transient, not an arrest.
    """
    positive = np.flatnonzero(g > 0.0)
    if positive.size == 0:
        return None
    below = np.flatnonzero(g[positive[0]:] <= 0.0)
    if below.size == 0:
        return None
    k = positive[0] + below[0]
    return float(T[k - 1] - g[k - 1] * (T[k] - T[k - 1]) / (g[k] - g[k - 1]))


# --------------------------------------------------------------- driver


def _initial_state(n_cells: int, T0: float):
    H_far, Q_far = uniform_state(T0)
    return np.full(n_cells, H_far), np.full(n_cells, float(Q_far))


def solve_rescaled(numerics: RescaledNumerics = RescaledNumerics(), profile_times=FIG2_TIMES) -> RescaledRun:
    """Integrate eqs. 2.18-2.19 from T0 to T_end and find the arrest of the wall.

    profile_times: times at which Hh and V are stored; the steps land on them
    exactly. Times <= T0 get the initial uniform state, except T = 0, which
    gets the matching state Hh = 2/pi, V = 0 of eq. 2.17.
    """
    dy = numerics.cell_width
    length = required_domain_length(numerics)
    n_cells = int(math.ceil(length / dy))
    y = (np.arange(n_cells) + 0.5) * dy
    T = numerics.T0
    H_hat, Q = _initial_state(n_cells, T)

    stored_T, stored_H, stored_V = [], [], []
    pending = []
    for t_req in sorted(float(t) for t in profile_times):
        if t_req > numerics.T_end + 1e-12:
            raise ValueError(f"profile time {t_req} is after T_end = {numerics.T_end}")
        if t_req > T:
            pending.append(t_req)
            continue
        stored_T.append(t_req)
        stored_H.append(np.full(n_cells, MATCHING_DEPTH) if t_req <= 0.0 else H_hat.copy())
        stored_V.append(np.zeros(n_cells) if t_req <= 0.0 else Q / H_hat)

    wall_T = [T]
    wall_H = [float(wall_depth(H_hat))]
    wall_dV = [float(wall_velocity_gradient(H_hat, Q, dy))]
    n_steps = 0
    while T < numerics.T_end - 1e-14:
        dT = min(stable_step(H_hat, Q, T, dy, numerics.cfl), numerics.T_end - T)
        if pending:
            dT = min(dT, pending[0] - T)
        H_hat, Q = _ssp_rk3_step(H_hat, Q, T, dT, dy)
        T += dT
        n_steps += 1
        if not np.all(np.isfinite(H_hat)) or np.min(H_hat) <= 0.0:
            raise FloatingPointError(f"rescaled solver blew up at T = {T:.6g} (dy = {dy})")
        wall_T.append(T)
        wall_H.append(float(wall_depth(H_hat)))
        wall_dV.append(float(wall_velocity_gradient(H_hat, Q, dy)))
        if pending and abs(T - pending[0]) < 1e-12:
            stored_T.append(pending.pop(0))
            stored_H.append(H_hat.copy())
            stored_V.append(Q / H_hat)

    wall = WallHistory(T=np.array(wall_T), H_wall=np.array(wall_H), dVdy_wall=np.array(wall_dV))
    try:
        T_s, H0_s = arrest_from_wall_depth(wall.T, wall.H_wall)
    except RuntimeError as why:
        log.info("no arrest found up to T_end = %g: %s", numerics.T_end, why)
        arrest = None
    else:
        arrest = RescaledArrest(T_s=T_s, H0_s=H0_s, h_inf_coefficient=H0_s / T_s, cell_width=dy,
                                T0=numerics.T0, n_cells=n_cells, domain_length=n_cells * dy, n_steps=n_steps,
                                T_s_wall_gradient=first_downward_crossing(wall.T, wall.dVdy_wall + 1.0))
        log.info("dy = %g, T0 = %g: T_s = %.6f, Hh(0,T_s) = %.6f, coefficient = %.6f (%d cells, %d steps)",
                 dy, numerics.T0, T_s, H0_s, H0_s / T_s, n_cells, n_steps)
    profiles = RescaledProfiles(y=y, T=np.array(stored_T), H_hat=np.array(stored_H).reshape(len(stored_T), n_cells),
                                V=np.array(stored_V).reshape(len(stored_T), n_cells))
    return RescaledRun(arrest=arrest, profiles=profiles, wall=wall)


def find_arrest(numerics: RescaledNumerics = RescaledNumerics()) -> RescaledArrest:
    """Arrest time and wall depth at one resolution (no profiles kept)."""
    arrest = solve_rescaled(numerics, profile_times=()).arrest
    if arrest is None:
        raise RuntimeError(f"no arrest found before T_end = {numerics.T_end}")
    return arrest


def arrest_profiles(numerics: RescaledNumerics = RescaledNumerics(), times=FIG2_TIMES) -> tuple[RescaledArrest, RescaledProfiles]:
    """Profiles Hh(y, T), V(y, T) at ``times`` and at the arrest time T_s (last row).

    Two integrations: the first finds T_s, the second lands a step on it.
    """
    arrest = find_arrest(numerics)
    run = solve_rescaled(numerics, profile_times=tuple(times) + (arrest.T_s,))
    return arrest, run.profiles


@dataclass(frozen=True)
class RichardsonEstimate:
    """Richardson extrapolation of a quantity computed at dy, dy/r, dy/r^2, ...

    values: the quantity at each resolution, coarse to fine; cell_widths likewise.
    observed_order: from the three finest, log(|q1 - q2| / |q2 - q3|) / log(r).
    extrapolated: q3 + (q3 - q2) / (r^p - 1).
    error_bar: |extrapolated - q3|, and at least the spread of the
    extrapolations from the last two triples when four or more are given.
    """

    values: tuple[float, ...]
    cell_widths: tuple[float, ...]
    observed_order: float
    extrapolated: float
    error_bar: float


def richardson(values, cell_widths) -> RichardsonEstimate:
    """Richardson estimate from three or more resolutions refined by a constant ratio."""
    values = tuple(float(v) for v in values)
    cell_widths = tuple(float(d) for d in cell_widths)
    if len(values) < 3:
        raise ValueError("Richardson extrapolation needs at least three resolutions")
    ratio = cell_widths[-2] / cell_widths[-1]

    def from_triple(q1, q2, q3):
        p = math.log(abs((q1 - q2) / (q2 - q3))) / math.log(ratio)
        return p, q3 + (q3 - q2) / (ratio**p - 1.0)

    order, extrapolated = from_triple(*values[-3:])
    error_bar = abs(extrapolated - values[-1])
    if len(values) >= 4:
        _, previous = from_triple(*values[-4:-1])
        error_bar = max(error_bar, abs(extrapolated - previous))
    return RichardsonEstimate(values=values, cell_widths=cell_widths, observed_order=order,
                              extrapolated=extrapolated, error_bar=error_bar)
