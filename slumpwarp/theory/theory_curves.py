"""Theory curves from the solvers (compute only; figures in ``analysis/evolution.py``).

* the asymptotic constants of eq. 2.20 from the rescaled problem (2.18-2.19):
  `asymptotic_constants` (a fast resolution, with its error against the converged
  values of docs/theory.md);
* the full-model curve h_inf(eps), t_wall_arrest(eps) of the dimensionless problem
  (2.8-2.9), one member per eps in one batched solve: `h_inf_curve`, and where it
  departs from the asymptotes 1.1545 eps^2 and 1.2652/eps^2: `departures`;
* axisymmetric slumps over a horizontal plane (eq. 2.21): h_inf(A) in one batched
  solve, `axisymmetric_sweep`, and the power law fitted to it, `fit_power_law`.

    curve, result = h_inf_curve(np.linspace(0.2, 1.2, 21), Numerics(cells_per_lock=20))
    departures(curve.eps, curve.h_inf / (H_INF_COEFFICIENT * curve.eps**2))

Units are the paper's dimensionless ones (Sec. II A; for 2.21 radii / r0, depths / h0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.parameters import MemberParameters, Numerics, ParameterError, check_range
from ..core.solver import SolveResult, Status, solve
from . import rescaled

log = logging.getLogger(__name__)

# The converged values of the rescaled problem (T_S, H_HAT_WALL, H_INF_COEFFICIENT and their
# errors) and the paper's printed ones (PAPER_*): theory/constants.py, with their sources.
from .constants import (H_HAT_WALL, H_HAT_WALL_ERROR, H_INF_COEFFICIENT,  # noqa: F401,E402
                        H_INF_COEFFICIENT_ERROR, PAPER_H_HAT_WALL, PAPER_H_INF_COEFFICIENT, PAPER_T_S,
                        T_S, T_S_ERROR)

#: Fast default resolution of `asymptotic_constants` (about a second on one core).
FAST_CELL_WIDTH = 0.02
FAST_T0 = 0.01

#: Relative departures from the asymptotes reported by `departures`.
DEPARTURE_THRESHOLDS = (0.01, 0.05, 0.10)


# ------------------------------------------------------------- asymptotic constants


@dataclass(frozen=True)
class AsymptoticConstants:
    """The constants of eq. 2.20 at one resolution of the rescaled problem.

    T_s: arrest time T_s (t_s = T_s / eps^2). H_hat_wall: Hh(0, T_s).
    h_inf_coefficient: Hh(0, T_s)/T_s (h_inf = coefficient * eps^2). t_s_coefficient: T_s.
    error_estimate: per quantity, |value - converged| + the converged value's own error bar
    (an upper bound on the error of this resolution), and how it was obtained.
    """

    T_s: float
    H_hat_wall: float
    h_inf_coefficient: float
    t_s_coefficient: float
    cell_width: float
    T0: float
    error_estimate: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def asymptotic_constants(cell_width: float = FAST_CELL_WIDTH, T0: float = FAST_T0) -> AsymptoticConstants:
    """Solve the rescaled problem at (cell_width, T0) and attach its error estimate."""
    check_range("cell_width", cell_width, 0.0, 0.2)
    check_range("T0", T0, 0.0, 0.2)
    arrest = rescaled.find_arrest(rescaled.RescaledNumerics(cell_width=cell_width, T0=T0))
    converged = {"T_s": (T_S, T_S_ERROR), "H_hat_wall": (H_HAT_WALL, H_HAT_WALL_ERROR),
                 "h_inf_coefficient": (H_INF_COEFFICIENT, H_INF_COEFFICIENT_ERROR),
                 "t_s_coefficient": (T_S, T_S_ERROR)}
    values = {"T_s": arrest.T_s, "H_hat_wall": arrest.H0_s,
              "h_inf_coefficient": arrest.h_inf_coefficient, "t_s_coefficient": arrest.T_s}
    errors = {k: abs(values[k] - ref) + bar for k, (ref, bar) in converged.items()}
    errors["converged"] = {k: ref for k, (ref, _) in converged.items()}
    errors["method"] = ("|value - converged| + converged error bar; converged values from "
                        "Richardson extrapolation over dy = 0.02..0.0025 and T0 -> 0 (docs/theory.md)")
    return AsymptoticConstants(T_s=arrest.T_s, H_hat_wall=arrest.H0_s,
                               h_inf_coefficient=arrest.h_inf_coefficient, t_s_coefficient=arrest.T_s,
                               cell_width=cell_width, T0=T0, error_estimate=errors)


# ------------------------------------------------------------- planar curve h_inf(eps)


#: With ``wall_only`` the run stops at t = WALL_TIME_FACTOR / eps^2, several times the
#: back wall's arrest (about 1.27-1.5 / eps^2 for eps <= 0.8).
WALL_TIME_FACTOR = 4.0


@dataclass(frozen=True)
class HInfCurve:
    """Full-model results on a grid of eps, each of shape (eps,), dimensionless.

    h_inf: deposit depth at the back wall / h0; t_wall_arrest: time the wall came to rest
    (NaN where the wall material never moved: then h_inf = 1); runout, runout_mass99:
    threshold and 99%-mass runouts / x0 (NaN with ``wall_only``); status: solver status names.
    """

    eps: np.ndarray
    h_inf: np.ndarray
    t_wall_arrest: np.ndarray
    runout: np.ndarray
    runout_mass99: np.ndarray
    status: tuple[str, ...]
    cells_per_lock: int
    wall_only: bool = False

    @property
    def h_inf_ratio(self) -> np.ndarray:
        """h_inf / (1.1545 eps^2): 1 on the asymptote."""
        return self.h_inf / (H_INF_COEFFICIENT * self.eps**2)

    @property
    def t_wall_ratio(self) -> np.ndarray:
        """t_wall_arrest eps^2 / 1.2652: 1 on the asymptote."""
        return self.t_wall_arrest * self.eps**2 / T_S


def check_eps_grid(eps) -> np.ndarray:
    eps = np.atleast_1d(np.asarray(eps, dtype=float))
    if eps.size == 0:
        raise ParameterError("eps: at least one value is needed")
    check_range("eps", eps, 0.0, None)
    return eps


def h_inf_curve(eps, numerics: Numerics = Numerics(cells_per_lock=20), device: str | None = None,
                wall_only: bool = False) -> tuple[HInfCurve, SolveResult]:
    """One batched solve, one member per eps (float64 recommended).

    ``wall_only``: stop each member at WALL_TIME_FACTOR / eps^2 on a domain that holds its
    front then, instead of at the front's arrest 2/eps^3 (for small eps the full run costs
    eps^-6). h_inf is unchanged (the wall is at rest long before; checked in docs/theory.md);
    a member whose wall was still moving in the last quarter of its run gets NaN.
    """
    eps = check_eps_grid(eps)
    if numerics.geometry != "planar":
        raise ParameterError("h_inf_curve: numerics.geometry must be 'planar'")
    if wall_only:
        t_max = WALL_TIME_FACTOR / eps**2
        eps3 = eps**3
        t_front = np.minimum(t_max, 2.0 / eps3)
        front = 1.0 + 2.0 * t_front - 0.5 * eps3 * t_front**2
        members = MemberParameters.from_eps(eps, domain_length=1.05 * front + 1.0, t_max=t_max)
    else:
        members = MemberParameters.from_eps(eps)
    result = solve(members, numerics, device=device)
    status = np.asarray(result.status)
    h_inf = result.h_inf.copy()
    t_wall = result.t_wall_arrest.copy()
    if wall_only:
        ok = (status == Status.LIMIT_REACHED) | (status == Status.ARRESTED)
        wall_at_rest = ~(t_wall > 0.75 * members.t_max)
        ok &= wall_at_rest
        runout = np.full(eps.shape, np.nan)
        runout99 = np.full(eps.shape, np.nan)
    else:
        ok = status == Status.ARRESTED
        runout, runout99 = result.runout.copy(), result.runout_mass99.copy()
        runout[~ok] = np.nan
        runout99[~ok] = np.nan
    if not ok.all():
        log.warning("h_inf curve: %d of %d members unusable (status %s)", int((~ok).sum()), eps.size,
                    sorted(set(np.asarray(result.status_names())[~ok])))
    h_inf[~ok] = np.nan
    t_wall[~ok] = np.nan
    curve = HInfCurve(eps=eps, h_inf=h_inf, t_wall_arrest=t_wall, runout=runout, runout_mass99=runout99,
                      status=tuple(result.status_names()), cells_per_lock=numerics.cells_per_lock,
                      wall_only=wall_only)
    return curve, result


@dataclass(frozen=True)
class Departure:
    """First eps (from small eps up) where |ratio - 1| exceeds ``threshold``.

    eps: linear interpolation of |ratio - 1| between the bracketing grid points; None when
    the departure never exceeds the threshold on the grid. below_grid: already exceeded at
    the smallest eps of the grid (eps is then that eps, an upper bound).
    """

    threshold: float
    eps: float | None
    bracket: tuple[float, float] | None
    below_grid: bool = False


def departures(eps, ratio, thresholds=DEPARTURE_THRESHOLDS) -> list[Departure]:
    """Where a ratio to an asymptote (1 on it) first departs from 1 by each threshold.
    NaN ratios (unusable members) are skipped."""
    eps = np.asarray(eps, dtype=float)
    ratio = np.asarray(ratio, dtype=float)
    order = np.argsort(eps)
    eps, dev = eps[order], np.abs(ratio[order] - 1.0)
    keep = np.isfinite(dev)
    eps, dev = eps[keep], dev[keep]
    out = []
    for thr in thresholds:
        above = np.flatnonzero(dev > thr)
        if above.size == 0:
            out.append(Departure(thr, None, None))
            continue
        j = int(above[0])
        if j == 0:
            out.append(Departure(thr, float(eps[0]), None, below_grid=True))
            continue
        e0, e1, d0, d1 = eps[j - 1], eps[j], dev[j - 1], dev[j]
        e = e0 + (thr - d0) * (e1 - e0) / (d1 - d0)
        out.append(Departure(thr, float(e), (float(e0), float(e1))))
    return out


# ------------------------------------------------------------- axisymmetric (eq. 2.21)


@dataclass(frozen=True)
class AxisymmetricSweep:
    """Radial slumps over a horizontal plane, shape (A,), dimensionless (depths / h0, times
    as in 2.21). h_inf: depth on the axis; t_wall_arrest: time the axis came to rest (NaN
    where it never moved); status: solver status names."""

    A: np.ndarray
    h_inf: np.ndarray
    t_wall_arrest: np.ndarray
    status: tuple[str, ...]
    cells_per_lock: int
    wall_only: bool = False


#: With ``wall_only`` the radial run stops at t = AXIS_TIME_FACTOR sqrt(A) (the axis
#: arrests near 1.26 sqrt(A), eq. 2.22), instead of the front's arrest near 2A.
AXIS_TIME_FACTOR = 5.0


def axisymmetric_sweep(A, cells_per_lock: int = 20, device: str | None = None, wall_only: bool = True,
                       precision: str = "float64") -> AxisymmetricSweep:
    """One batched radial solve (eq. 2.21), one member per A = K h0 / (x0 tan delta).

    ``wall_only`` (default): stop at AXIS_TIME_FACTOR sqrt(A) + 10 on a domain holding the front
    then; a member whose axis still moved in the last quarter of its run gets NaN.
    """
    A = np.atleast_1d(np.asarray(A, dtype=float))
    check_range("A", A, 0.0, None)
    numerics = Numerics(cells_per_lock=cells_per_lock, geometry="axisymmetric", precision=precision)
    if wall_only:
        t_max = AXIS_TIME_FACTOR * np.sqrt(A) + 10.0
        members = MemberParameters.from_aspect_parameter(
            A, domain_length=np.minimum(1.05 * (1.0 + 2.0 * t_max), 1.05 * (1.0 + 2.0 * A)) + 1.0, t_max=t_max)
    else:
        members = MemberParameters.from_aspect_parameter(A)
    result = solve(members, numerics, device=device)
    status = np.asarray(result.status)
    ok = (status == Status.ARRESTED) | (wall_only & (status == Status.LIMIT_REACHED))
    if wall_only:
        ok &= ~(result.t_wall_arrest > 0.75 * members.t_max)
    if not ok.all():
        log.warning("axisymmetric sweep: %d of %d members unusable", int((~ok).sum()), A.size)
    return AxisymmetricSweep(A=A, h_inf=np.where(ok, result.h_inf, np.nan),
                             t_wall_arrest=np.where(ok, result.t_wall_arrest, np.nan),
                             status=tuple(result.status_names()), cells_per_lock=cells_per_lock,
                             wall_only=wall_only)


@dataclass(frozen=True)
class PowerLawFit:
    """Least-squares fit log h = log prefactor + exponent log A over A_min <= A <= A_max.
    exponent_error: standard error of the slope (fit residuals only; add the resolution
    difference for the total)."""

    exponent: float
    exponent_error: float
    prefactor: float
    A_min: float
    A_max: float
    n_points: int


def fit_power_law(A, h, A_min: float = 10.0, A_max: float = math.inf) -> PowerLawFit:
    A = np.asarray(A, dtype=float)
    h = np.asarray(h, dtype=float)
    use = (A >= A_min) & (A <= A_max) & np.isfinite(h) & (h > 0)
    n = int(use.sum())
    if n < 3:
        raise ParameterError(f"fit_power_law: {n} usable point(s) with {A_min:g} <= A <= {A_max:g}; "
                             "at least 3 are needed")
    x, y = np.log(A[use]), np.log(h[use])
    (slope, intercept), cov = np.polyfit(x, y, 1, cov=True)
    return PowerLawFit(exponent=float(slope), exponent_error=float(math.sqrt(cov[0, 0])),
                       prefactor=float(math.exp(intercept)), A_min=float(A[use].min()),
                       A_max=float(A[use].max()), n_points=n)


def local_exponents(A, h) -> tuple[np.ndarray, np.ndarray]:
    """d log h / d log A between neighbouring points: (geometric-mean A, exponent), shape (A-1,)."""
    A = np.asarray(A, dtype=float)
    h = np.asarray(h, dtype=float)
    order = np.argsort(A)
    A, h = A[order], h[order]
    return np.sqrt(A[1:] * A[:-1]), np.diff(np.log(h)) / np.diff(np.log(A))
