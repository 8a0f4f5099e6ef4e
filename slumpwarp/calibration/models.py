"""The models that ``slumpwarp calibrate --models`` compares (docs/calibration.md, "Model evidence").

Each model is a closure variant of docs/runout.md (set up as scripts/runout_variants.py sets it
up, through ``slumpwarp.core.rheology``), with its own parameters and prior. Every model has the
Coulomb model's (delta, phi): delta is the bed friction angle (the rate laws' base angle
mu_s = delta_1 = delta), phi enters through K (eq. 2.11). Their prior is the observations
file's ``[prior]`` (default Table I's value +- uncertainty). A model's extra parameters have
independent normal priors *in the parameterisation listed*, so every prior is a proper,
normalised density and the marginal likelihoods of different models are comparable:

``coulomb``   the paper's model: constant friction tan(delta), plug flow, dam-break lock.
              Parameters (delta, phi) only.
``mu_i``      Jop, Forterre & Pouliquen (2006) mu(I), mu_s = tan(delta) (Table I), I0 = 0.279
              fixed (their glass-bead value, ``JOP_I0``), d from Table I. Extra:
              ``mu_2_offset_deg`` = atan(mu_2) - atan(mu_s) ~ N(11.86, 3.0) deg. The mean is
              the glass-bead spread 32.76 - 20.9 deg of Jop et al. (2005) that docs/runout.md
              uses; Table I does not measure mu_2, so the sd of 3 deg is an assumption: 2 sd
              spans offsets of about 6 to 18 deg. An offset <= 0 (probability 4e-5) is not
              a mu(I) law: such a draw has likelihood 0.
``pouliquen`` Pouliquen & Forterre (2002) h_stop flow rule, delta_1 = delta, beta_P = 0.136 and
              L = A d with A = 1 fixed (``POULIQUEN_BETA``, ``POULIQUEN_A``; d from Table I).
              Extra: ``delta_2_offset_deg`` = delta_2 - delta_1 ~ N(11.86, 3.0) deg, the same
              literature spread and the same assumed sd as mu_i.
``collapse``  Coulomb friction with the lock's mass released over the collapse time
              t_c = c (2 h0 / g)^(1/2) (Larrieu, Staron & Hinch 2006; docs/runout.md uses
              c = 1, the free-fall time). Extra: ``log_collapse_factor`` = ln c ~ N(0, 0.5):
              the free-fall time times or divided by 1.65 at one sd, an assumption (no
              Table I value).
``static_dynamic`` delta_s = delta + s at rest, delta in motion (the paper reports delta_s >
              delta, no values; docs/runout.md uses s = 2 deg). Extra:
              ``log_static_offset_deg`` = ln(s / 1 deg) ~ N(ln 2, 0.5).
``beta``      the Bagnold shape factor beta = 5/4 with Coulomb friction. Its front needs a
              shock the scheme does not fit, so a thin sheet runs ahead and leaves any
              chute (docs/runout.md): it predicts the back-wall deposit only. A member counts
              when it stopped with material past the chute's end. Observing runout_m,
              runout_mass99_m, t_stop_s or a deposit profile with it is refused (:func:`check_applies`).

:func:`parse_models` turns ``--models a,b,c`` into models and refuses (ParameterError, one
line, exit status 2) an unknown name or a model that cannot apply to the observations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.materials import get_material
from ..core.parameters import ParameterError
from ..core.rheology import (JOP_I0, JOP_MU_2_DEG, JOP_MU_S_DEG, POULIQUEN_A, POULIQUEN_BETA, RATE_DEPENDENT_LAWS,
                             ClosureParameters, Rheology, collapse_time_free_fall)
from ..core.status import Status

LITERATURE_SPREAD_DEG = JOP_MU_2_DEG - JOP_MU_S_DEG  # 11.86 deg, Jop et al. (2005) glass beads


@dataclass(frozen=True)
class ExtraParameter:
    """A model parameter beyond (delta, phi), with an independent normal prior."""

    name: str
    mean: float
    sd: float
    units: str
    meaning: str


@dataclass(frozen=True)
class Model:
    name: str
    label: str
    extra: tuple[ExtraParameter, ...] = ()
    law: str = "coulomb"
    shape_factor: float = 1.0
    #: observables it can predict (None: every observable)
    predicts: frozenset | None = None
    #: solver statuses that give a usable deposit
    usable: tuple[int, ...] = (int(Status.ARRESTED),)

    @property
    def rheology(self) -> Rheology | None:
        """None for the paper's model (the solver's default, same bits)."""
        if self.law == "coulomb" and self.shape_factor == 1.0:
            return None
        return Rheology(law=self.law, shape_factor=self.shape_factor)

    @property
    def parameters(self) -> tuple[str, ...]:
        return ("delta_deg", "phi_deg") + tuple(p.name for p in self.extra)

    def prior(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """Prior means and sds of :attr:`parameters`: (delta, phi) from the observations file
        (default Table I), extras from the file's ``[prior]`` where it sets them, else the
        registry's."""
        over = getattr(obs, "prior_extra", {}) or {}
        mean = list(obs.prior_mean) + [over.get(p.name, (p.mean, p.sd))[0] for p in self.extra]
        sd = list(obs.prior_sd) + [over.get(p.name, (p.mean, p.sd))[1] for p in self.extra]
        return np.array(mean, dtype=float), np.array(sd, dtype=float)

    def valid(self, extra: dict) -> np.ndarray:
        """Members whose extra parameters give a law (e.g. mu_2 > mu_s); others have L = 0."""
        ok = True
        for p in self.extra:
            x = np.asarray(extra[p.name], dtype=float)
            ok = ok & np.isfinite(x)
            if p.name in ("mu_2_offset_deg", "delta_2_offset_deg"):
                ok = ok & (x > 0) & (x < 60)
            else:  # log parameters: keep exp() finite and the time / angle sane
                ok = ok & (x > -10) & (x < 5)
        return np.asarray(ok, dtype=bool)

    def closure(self, extra: dict, *, slope_deg, lock_length, lock_height, delta_deg, K,
                material: str) -> ClosureParameters | None:
        """The per-member closure of this model (arrays over the solved members); None for
        the paper's model and beta (no per-member closure)."""
        x0, h0 = np.asarray(lock_length, float), np.asarray(lock_height, float)
        K, theta, delta = np.asarray(K, float), np.asarray(slope_deg, float), np.asarray(delta_deg, float)
        S = ClosureParameters.friction_scale(x0, h0, K)
        d = get_material(material).diameter_um * 1e-6
        if self.name == "mu_i":
            return ClosureParameters.mu_i(S, d / h0, K, theta, mu_s_deg=delta,
                                          mu_2_deg=delta + extra["mu_2_offset_deg"], I0=JOP_I0)
        if self.name == "pouliquen":
            return ClosureParameters.pouliquen(S, d / h0, K, delta_1_deg=delta,
                                               delta_2_deg=delta + extra["delta_2_offset_deg"],
                                               beta=POULIQUEN_BETA, A=POULIQUEN_A)
        if self.name == "collapse":
            return ClosureParameters(collapse_time=collapse_time_free_fall(
                h0 / x0, K, theta, 1.0) * np.exp(extra["log_collapse_factor"]))
        if self.name == "static_dynamic":
            return ClosureParameters.static_dynamic(S, delta, delta + np.exp(extra["log_static_offset_deg"]))
        return None


MODELS: dict[str, Model] = {m.name: m for m in (
    Model("coulomb", "Coulomb (the paper)"),
    Model("mu_i", "mu(I), I0 = 0.279", law="mu_i",
          extra=(ExtraParameter("mu_2_offset_deg", LITERATURE_SPREAD_DEG, 3.0, "degree",
                                "atan(mu_2) - atan(mu_s)"),)),
    Model("pouliquen", "Pouliquen h_stop, A = 1", law="pouliquen",
          extra=(ExtraParameter("delta_2_offset_deg", LITERATURE_SPREAD_DEG, 3.0, "degree",
                                "delta_2 - delta_1"),)),
    Model("collapse", "collapse source", extra=(
        ExtraParameter("log_collapse_factor", 0.0, 0.5, "1", "ln(t_c / free-fall time (2 h0 / g)^(1/2))"),)),
    Model("static_dynamic", "delta_s = delta + s", law="static_dynamic", extra=(
        ExtraParameter("log_static_offset_deg", math.log(2.0), 0.5, "1", "ln((delta_s - delta) / 1 deg)"),)),
    Model("beta", "shape factor 5/4", shape_factor=1.25,
          predicts=frozenset({"h_inf_m", "t_wall_arrest_s"}),
          usable=(int(Status.ARRESTED), int(Status.LEFT_CHUTE))),
)}

#: every extra parameter of every model, by name (the observations file's [prior] may set them)
EXTRA_PARAMETERS = {p.name: p for m in MODELS.values() for p in m.extra}
DEFAULT_MODELS = ("coulomb",)


def get_model(name: str) -> Model:
    try:
        return MODELS[name]
    except KeyError:
        raise ParameterError(f"--models: model {name!r} is unknown; allowed: {', '.join(MODELS)}") from None


def stop_time_warnings(models, obs) -> list[str]:
    """One line per rate law of ``models`` that is to predict t_stop_s: not grid-converged for
    it (its deposit creeps to rest, and where the creep ends depends on the grid:
    docs/calibration.md, "A grid-converged stop time"); t_bulk_stop_s is."""
    if not any("t_stop_s" in e.observed for e in obs.experiments):
        return []
    return [f"model {m.name!r} is calibrated against t_stop_s, which is not grid-converged for a rate law "
            "(its deposit creeps to rest); observe t_bulk_stop_s instead (docs/calibration.md)"
            for m in models if m.law in RATE_DEPENDENT_LAWS]


def check_applies(model: Model, obs) -> None:
    """Refuse (ParameterError, one line) a model that cannot predict an observation of ``obs``."""
    if model.predicts is None:
        return
    for i, e in enumerate(obs.experiments):
        bad = sorted(set(e.observed) - model.predicts) + (["profile"] if getattr(e, "profile", None) is not None
                                                           and "profile_m" not in model.predicts else [])
        if bad:
            raise ParameterError(f"--models: model {model.name!r} cannot apply to experiment[{i}].{bad[0]}: "
                                 f"it predicts only {', '.join(sorted(model.predicts))} (its front sheds a "
                                 "sheet that leaves the chute, docs/runout.md); drop the model or the observation")


def parse_models(text, obs=None) -> tuple[Model, ...]:
    """``"coulomb,mu_i"`` (or a list of names) as models, each checked against ``obs``; a
    repeated name or an empty list is refused."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else list(text))]
    if not names or any(not n for n in names):
        raise ParameterError(f"--models = {text!r}: give comma-separated model names; allowed: {', '.join(MODELS)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"--models = {text!r} names a model twice")
    models = tuple(get_model(n) for n in names)
    if obs is not None:
        for m in models:
            check_applies(m, obs)
    return models
