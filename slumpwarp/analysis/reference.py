"""Theory to compare the ensembles with: the full-model curve (deterministic solves of the
dimensionless problem), the asymptotes of Sec. II, and the rescaled problem of Fig. 2.

    curve = full_model_curve(eps_grid_for(summary), store_numerics(ds))   # ~10 solves, seconds

Figs. 4 and 5 compare the ensemble with this curve, so it is solved with the store's own
numerics (``store_numerics``: cells per lock, precision, CFL, thresholds, as the members were
run): a coarse store and its curve share the same discretisation error, and the curve's
label and the figures' sidecars say which resolution was used.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..core.boundaries import Boundaries
from ..core.parameters import MemberParameters, Numerics
from ..core.solver import Status, solve
from ..theory import rescaled
from ..theory.constants import PAPER_H_INF_COEFFICIENT
from .statistics import Summary

log = logging.getLogger(__name__)

#: Below this eps the deterministic solve gets expensive (runout 1 + 2/eps^3 lock lengths).
EPS_MIN_FULL_MODEL = 0.25


def h_inf_asymptote(eps) -> np.ndarray:
    """h_inf / h0 = 1.155 eps^2 (eq. 2.20, the paper's printed coefficient: theory/constants.py)."""
    return PAPER_H_INF_COEFFICIENT * np.asarray(eps, dtype=float) ** 2


def runout_model(eps) -> np.ndarray:
    """runout eps^3 / x0 = 2 + eps^3: the front's exact arrest position 1 + 2/eps^3 (in x0)."""
    return 2.0 + np.asarray(eps, dtype=float) ** 3


def runout_mass_conservation(eps) -> np.ndarray:
    """runout eps^3 / x0 = 2 eps / 1.155: a linear deposit from h_inf to 0 holding the lock's
    mass, x_inf / x0 = 2 / (1.155 eps^2) (the paper's trend line in Fig. 5)."""
    return 2.0 * np.asarray(eps, dtype=float) / PAPER_H_INF_COEFFICIENT


@dataclass(frozen=True)
class FullModelCurve:
    """Deterministic solves of the dimensionless problem (2.8-2.9) on a grid of eps, shape (eps,).

    h_inf_over_h0: deposit depth at the back wall; runout_eps3: threshold runout times eps^3;
    status: solver status (curves use the arrested members only). ``numerics``: the solver
    settings used (``Numerics`` as a dict: cells_per_lock, precision, cfl, ...); ``source``:
    where they came from ("store": the store's [numerics], "default").
    """

    eps: np.ndarray
    h_inf_over_h0: np.ndarray
    runout_eps3: np.ndarray
    status: np.ndarray
    cells_per_lock: int
    precision: str = "float64"
    numerics: dict | None = None
    source: str = "default"
    device: str | None = None

    @property
    def label(self) -> str:
        """The resolution, for a legend: "40 cells/lock, float64" (", store numerics")."""
        text = f"{self.cells_per_lock} cells/lock, {self.precision}"
        return text + (", as the store" if self.source == "store" else "")

    def to_dict(self) -> dict:
        """The curve and how it was solved, for a figure's sidecar."""
        return {"eps": self.eps.tolist(), "h_inf_over_h0": self.h_inf_over_h0.tolist(),
                "runout_eps3": self.runout_eps3.tolist(), "status": np.asarray(self.status).tolist(),
                "cells_per_lock": int(self.cells_per_lock), "precision": self.precision,
                "numerics_source": self.source, "numerics": self.numerics, "device": self.device}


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


def store_numerics(ds) -> Numerics | None:
    """The numerics the store's members were run with (its ensemble text's [numerics] table,
    read from the store's attrs), planar geometry; None when the attrs hold no ensemble text
    and no ``cells_per_lock`` (then the caller's default applies)."""
    attrs = getattr(ds, "attrs", ds) or {}
    text = attrs.get("ensemble_text")
    if text:
        from ..ensemble.spec import parse_spec
        try:
            numerics = parse_spec(text, source="store attrs").numerics.numerics
        except Exception as err:  # noqa: BLE001 - an old or foreign text: fall back to the attrs
            log.info("full-model curve: the store's ensemble text does not parse (%s); "
                     "using its cells_per_lock and precision attrs", err)
        else:
            # the full-model curve is the lock's on the paper's chute: its default boundaries
            return replace(numerics, geometry="planar", boundaries=Boundaries())
    if "cells_per_lock" in attrs:
        return Numerics(cells_per_lock=int(attrs["cells_per_lock"]),
                        precision=str(attrs.get("precision", "float64")))
    return None


def full_model_curve(eps, numerics: Numerics | None = None, *, cells_per_lock: int = 40,
                     device: str = "cpu") -> FullModelCurve:
    """Solve ``MemberParameters.from_eps(eps)`` (one batch) and keep h_inf and runout.

    ``numerics``: the solver settings (pass ``store_numerics(ds)`` to compare with a store:
    the same resolution and precision as its members); None: ``Numerics(cells_per_lock)`` in
    float64. ``device``: cpu, cuda or auto."""
    eps = np.atleast_1d(np.asarray(eps, dtype=float))
    if isinstance(numerics, (int, np.integer)):  # the old positional cells_per_lock
        numerics, cells_per_lock = None, int(numerics)
    source = "default" if numerics is None else "store"
    if numerics is None:
        numerics = Numerics(cells_per_lock=cells_per_lock)
    meta = {"cells_per_lock": numerics.cells_per_lock, "precision": numerics.precision,
            "numerics": _plain(asdict(numerics)), "source": source}
    if eps.size == 0:
        return FullModelCurve(eps, eps.copy(), eps.copy(), np.empty(0, dtype=np.int8), **meta)
    if np.any(eps < EPS_MIN_FULL_MODEL):
        log.warning("full-model curve: eps down to %.3g asked for; eps < %.2g is slow to solve",
                    eps.min(), EPS_MIN_FULL_MODEL)
    log.info("full-model curve: %d solves at %d cells/lock, %s, on %s", eps.size, numerics.cells_per_lock,
             numerics.precision, device)
    result = solve(MemberParameters.from_eps(eps), numerics, device=device)
    arrested = result.status == int(Status.ARRESTED)
    if not arrested.all():
        log.warning("full-model curve: %d of %d solves did not arrest", int((~arrested).sum()), eps.size)
    h = np.where(arrested, result.h_inf, np.nan)
    r = np.where(arrested, result.runout * eps ** 3, np.nan)
    return FullModelCurve(eps, h, r, np.asarray(result.status), device=result.device, **meta)


def _plain(d: dict) -> dict:
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}


@dataclass(frozen=True)
class RescaledSolution:
    """Fig. 2: the rescaled problem's profiles (last row at the arrest time) and its arrest."""

    arrest: rescaled.RescaledArrest
    profiles: rescaled.RescaledProfiles


def rescaled_solution(cell_width: float = 0.01) -> RescaledSolution:
    """Profiles Hh(y, T), V(y, T) at Fig. 2's times and at T_s (a few seconds at dy = 0.01)."""
    arrest, profiles = rescaled.arrest_profiles(rescaled.RescaledNumerics(cell_width=cell_width))
    return RescaledSolution(arrest, profiles)
