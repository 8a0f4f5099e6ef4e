"""Theory to compare the ensembles with: the full-model curve (deterministic solves of the
dimensionless problem), the asymptotes of Sec. II, and the rescaled problem of Fig. 2.

    curve = full_model_curve(eps_grid_for(summary))   # ~10 solves, about a second on one core
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..core.parameters import MemberParameters, Numerics
from ..core.solver import Status, solve
from ..theory import rescaled
from .statistics import Summary

log = logging.getLogger(__name__)

#: h_inf = H_INF_COEFFICIENT eps^2 for eps -> 0 (eq. 2.20).
H_INF_COEFFICIENT = 1.155
#: Below this eps the deterministic solve gets expensive (runout 1 + 2/eps^3 lock lengths).
EPS_MIN_FULL_MODEL = 0.25


def h_inf_asymptote(eps) -> np.ndarray:
    """h_inf / h0 = 1.155 eps^2 (eq. 2.20)."""
    return H_INF_COEFFICIENT * np.asarray(eps, dtype=float) ** 2


def runout_model(eps) -> np.ndarray:
    """runout eps^3 / x0 = 2 + eps^3: the front's exact arrest position 1 + 2/eps^3 (in x0)."""
    return 2.0 + np.asarray(eps, dtype=float) ** 3


def runout_mass_conservation(eps) -> np.ndarray:
    """runout eps^3 / x0 = 2 eps / 1.155: a linear deposit from h_inf to 0 holding the lock's
    mass, x_inf / x0 = 2 / (1.155 eps^2) (the paper's trend line in Fig. 5)."""
    return 2.0 * np.asarray(eps, dtype=float) / H_INF_COEFFICIENT


@dataclass(frozen=True)
class FullModelCurve:
    """Deterministic solves of the dimensionless problem (2.8-2.9) on a grid of eps, shape (eps,).

    h_inf_over_h0: deposit depth at the back wall; runout_eps3: threshold runout times eps^3;
    status: solver status (curves use the arrested members only).
    """

    eps: np.ndarray
    h_inf_over_h0: np.ndarray
    runout_eps3: np.ndarray
    status: np.ndarray
    cells_per_lock: int


def eps_grid_for(summary: Summary, n: int = 10, eps_min: float = EPS_MIN_FULL_MODEL) -> np.ndarray:
    """``n`` values of eps spanning the arrested members' eps (below eps_min skipped: expensive);
    empty when no arrested member has eps >= eps_min."""
    q = summary.all["eps_arrested"]
    if q.count == 0 or not math.isfinite(q.max):
        return np.empty(0)
    lo, hi = max(q.min, eps_min), q.max
    if hi < lo:
        return np.empty(0)
    return np.linspace(lo, hi, n) if hi > lo else np.array([lo])


def full_model_curve(eps, cells_per_lock: int = 40, device: str = "cpu") -> FullModelCurve:
    """Solve ``MemberParameters.from_eps(eps)`` in float64 (one batch) and keep h_inf and runout."""
    eps = np.atleast_1d(np.asarray(eps, dtype=float))
    if eps.size == 0:
        return FullModelCurve(eps, eps.copy(), eps.copy(), np.empty(0, dtype=np.int8), cells_per_lock)
    if np.any(eps < EPS_MIN_FULL_MODEL):
        log.warning("full-model curve: eps down to %.3g asked for; eps < %.2g is slow to solve",
                    eps.min(), EPS_MIN_FULL_MODEL)
    result = solve(MemberParameters.from_eps(eps), Numerics(cells_per_lock=cells_per_lock), device=device)
    arrested = result.status == int(Status.ARRESTED)
    if not arrested.all():
        log.warning("full-model curve: %d of %d solves did not arrest", int((~arrested).sum()), eps.size)
    h = np.where(arrested, result.h_inf, np.nan)
    r = np.where(arrested, result.runout * eps ** 3, np.nan)
    return FullModelCurve(eps, h, r, np.asarray(result.status), cells_per_lock)


@dataclass(frozen=True)
class RescaledSolution:
    """Fig. 2: the rescaled problem's profiles (last row at the arrest time) and its arrest."""

    arrest: rescaled.RescaledArrest
    profiles: rescaled.RescaledProfiles


def rescaled_solution(cell_width: float = 0.01) -> RescaledSolution:
    """Profiles Hh(y, T), V(y, T) at Fig. 2's times and at T_s (a few seconds at dy = 0.01)."""
    arrest, profiles = rescaled.arrest_profiles(rescaled.RescaledNumerics(cell_width=cell_width))
    return RescaledSolution(arrest, profiles)
