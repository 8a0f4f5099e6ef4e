"""Sobol indices of a case's deposit over its uncertain inputs, with a proper design (SALib).

    from slumpwarp.analysis import sobol
    result = sobol.case_sobol("ensembles/quickstart.toml", "mustard-1500 15deg a=2", n_base=64)
    result.indices["runout"]["delta_deg"].S1, ...S1_conf, ...ST, ...ST_conf

A case's uncertain inputs (the sampled keys of its ``[[case]]`` table that are not fixed:
slope, the two lock keys, chute length, delta, phi) are the factors; each maps a uniform
u in (0, 1) through its distribution's inverse CDF, as the ensemble sampler does, so the
factors are independent and their marginals are the case's. The design is Saltelli's
(``SALib.sample.sobol``: a scrambled Sobol' sequence, ``n_base`` (D + 2) points for D
factors, no second-order terms), every point is one member of one solve at the
ensemble's numerics, and ``SALib.analyze.sobol`` gives first-order (S1) and total (ST)
indices with bootstrap confidence intervals (``num_resamples`` resamples of the design's
rows; ``*_conf`` is the half-width of the ``conf_level`` interval, z times the bootstrap
standard deviation). The targets are h_inf [m] and runout [m] of the arrested members;
every design point must arrest (a point that left the chute has no deposit): a case
whose inputs reach delta <= theta is refused with the count.

SALib is optional (``pip install "slumpwarp[sensitivity]"``); without it these functions
raise :class:`SensitivityUnavailable` and nothing else in slumpwarp needs it.
``summarize``'s per-group ``S1`` is a different thing: a given-data estimate from the
ensemble's Monte Carlo sample (docs/analysis.md).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.parameters import (MemberParameters, ParameterError, earth_pressure_coefficient)
from ..core.solver import Status, solve

log = logging.getLogger(__name__)

SALIB_HINT = 'Sobol indices need SALib: pip install "slumpwarp[sensitivity]" (SALib>=1.5)'
TARGETS = ("h_inf", "runout")
#: uniforms are kept this far inside (0, 1): a Sobol' point on the boundary would map to an
#: infinite normal quantile
U_MARGIN = 1e-9


class SensitivityUnavailable(ImportError):
    """SALib is not installed (the optional ``sensitivity`` extra)."""


def salib():
    """(SALib.sample.sobol, SALib.analyze.sobol), or SensitivityUnavailable."""
    try:
        from SALib.analyze import sobol as analyze
        from SALib.sample import sobol as sample
    except ImportError:
        raise SensitivityUnavailable(SALIB_HINT) from None
    return sample, analyze


@dataclass(frozen=True)
class SobolIndex:
    """One factor's indices of one target: first order S1, total ST, and the half-widths of
    their bootstrap confidence intervals (S1 +- S1_conf)."""

    S1: float
    S1_conf: float
    ST: float
    ST_conf: float

    def interval(self, which: str = "S1") -> tuple[float, float]:
        value, half = getattr(self, which), getattr(self, f"{which}_conf")
        return value - half, value + half


@dataclass(frozen=True)
class SobolResult:
    """Indices per target and factor, and the design that gave them."""

    factors: tuple[str, ...]
    indices: dict[str, dict[str, SobolIndex]]
    n_base: int
    evaluations: int
    conf_level: float
    num_resamples: int
    seed: int
    design: str = "Saltelli (SALib.sample.sobol, scrambled Sobol' sequence, no second order)"
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"factors": list(self.factors), "n_base": self.n_base, "evaluations": self.evaluations,
                "design": self.design, "conf_level": self.conf_level, "num_resamples": self.num_resamples,
                "seed": self.seed, **self.meta,
                "indices": {t: {f: vars(ix) for f, ix in per.items()} for t, per in self.indices.items()}}


def sobol_indices(model: Callable[[dict], dict], ppfs: dict[str, Callable], n_base: int = 64, *,
                  seed: int = 0, num_resamples: int = 1000, conf_level: float = 0.95) -> SobolResult:
    """Sobol indices of ``model`` over independent factors: ``ppfs`` maps each factor's
    name to its inverse CDF; ``model`` takes {name: (point,) values} and returns
    {target: (point,) values}, every value finite. ``n_base``: a power of 2 (the Sobol'
    sequence's balance); the design has n_base (D + 2) points."""
    sample, analyze = salib()
    if not isinstance(n_base, (int, np.integer)) or n_base < 2 or n_base & (n_base - 1):
        raise ParameterError(f"n_base = {n_base!r} must be a power of 2, at least 2 (a Sobol' sequence)")
    if not 0 < conf_level < 1:
        raise ParameterError(f"conf_level = {conf_level!r} is outside the allowed range (0, 1)")
    names = tuple(ppfs)
    if not names:
        raise ParameterError("no factor varies: Sobol indices need at least one uncertain input")
    problem = {"num_vars": len(names), "names": list(names), "bounds": [[0.0, 1.0]] * len(names)}
    u = sample.sample(problem, int(n_base), calc_second_order=False, scramble=True, seed=seed)
    u = np.clip(u, U_MARGIN, 1 - U_MARGIN)
    outputs = model({name: np.asarray(ppfs[name](u[:, j]), dtype=float) for j, name in enumerate(names)})
    indices = {}
    for target, y in outputs.items():
        y = np.asarray(y, dtype=float)
        bad = ~np.isfinite(y)
        if bad.any():
            raise ParameterError(f"{target}: {int(bad.sum())} of {y.size} design points have no finite value; "
                                 "Sobol indices need every point")
        si = analyze.analyze(problem, y, calc_second_order=False, num_resamples=num_resamples,
                             conf_level=conf_level, seed=seed)
        indices[target] = {name: SobolIndex(float(si["S1"][j]), float(si["S1_conf"][j]),
                                            float(si["ST"][j]), float(si["ST_conf"][j]))
                           for j, name in enumerate(names)}
    return SobolResult(names, indices, int(n_base), int(u.shape[0]), conf_level, num_resamples, seed)


def case_factors(case) -> dict:
    """The case's uncertain inputs (sampled keys whose distribution is not fixed): name ->
    distribution."""
    from ..ensemble.distributions import Fixed
    return {k: d for k, d in case.distributions().items() if not isinstance(d, Fixed)}


def case_sobol(spec_or_path, case, n_base: int = 64, *, device: str = "cpu", seed: int | None = None,
               num_resamples: int = 1000, conf_level: float = 0.95) -> SobolResult:
    """Sobol indices of h_inf [m] and runout [m] over one case's uncertain inputs (a name
    or an index; see the module docstring). The paper's model only: an ensemble with
    closure variants or a case with a bed field is refused. ``seed``: the design's (default
    the ensemble's seed)."""
    from ..ensemble import load_spec
    from ..ensemble.spec import EnsembleSpec, parse_spec

    salib()  # before any work
    if isinstance(spec_or_path, EnsembleSpec):
        spec = spec_or_path
    elif isinstance(spec_or_path, str) and "\n" in spec_or_path:
        spec = parse_spec(spec_or_path)
    else:
        spec = load_spec(spec_or_path)
    names = [c.name for c in spec.cases]
    if isinstance(case, str):
        if case not in names:
            raise ParameterError(f"case {case!r} is not in the ensemble; its cases: {', '.join(names)}")
        case = names.index(case)
    if not 0 <= int(case) < len(names):
        raise ParameterError(f"case = {case} is outside the allowed range [0, {len(names) - 1}]")
    c = spec.cases[int(case)]
    if spec.has_variants or spec.closure_inputs or c.bed is not None:
        raise ParameterError(f"case {c.name!r}: Sobol indices here cover the paper's model only "
                             "(no closure variants, no bed field)")
    factors = case_factors(c)
    fixed = {k: float(d.nominal) for k, d in c.distributions().items() if k not in factors}
    num = spec.numerics.numerics
    nm = spec.numerics

    def model(x: dict) -> dict:
        v = {**{k: np.full(next(iter(x.values())).shape, val) for k, val in fixed.items()}, **x}
        if c.lock == "lengths":
            x0, h0 = v["lock_length"], v["lock_height"]
        else:
            x0 = np.sqrt(v["area"] / v["aspect_ratio"])
            h0 = v["aspect_ratio"] * x0
        K = np.asarray(earth_pressure_coefficient(v["phi_deg"], v["delta_deg"], nm.K_mode, nm.K, warn=False),
                       dtype=float) * np.ones(x0.shape)
        members = MemberParameters.from_dimensional(v["slope_deg"], x0, h0, v["delta_deg"], v["chute_length"],
                                                    K, t_max=num.t_max)
        log.info("Sobol design: %d solves of case %r on %s", x0.size, c.name, device)
        r = solve(members, num, device=device)
        arrested = np.asarray(r.status) == int(Status.ARRESTED)
        if not arrested.all():
            raise ParameterError(
                f"case {c.name!r}: {int((~arrested).sum())} of {x0.size} design points did not arrest (left "
                "the chute or hit the time limit); Sobol indices need a deposit at every point: narrow "
                "the inputs (delta > slope) or lengthen the chute")
        return {"h_inf": np.asarray(r.h_inf) * h0, "runout": np.asarray(r.runout) * x0}

    result = sobol_indices(model, {k: d.ppf for k, d in factors.items()}, n_base,
                           seed=spec.seed if seed is None else seed, num_resamples=num_resamples,
                           conf_level=conf_level)
    object.__setattr__(result, "meta", {"case": c.name, "units": {"h_inf": "m", "runout": "m"},
                                        "cells_per_lock": num.cells_per_lock, "precision": num.precision})
    return result
