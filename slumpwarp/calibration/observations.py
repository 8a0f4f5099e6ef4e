"""The observations file of ``slumpwarp calibrate`` (docs/calibration.md).

One material (a Table I key), an optional prior on delta and phi (default: Table I's value
and uncertainty, each an independent normal), the sampler and numerics settings, the
relative numerical error of each observable, and one or more ``[[experiment]]`` tables
(slope, lock, chute, and the observed ``h_inf_m`` and/or ``runout_m`` with 1-sigma errors,
in metres). Every error names the parameter (ParameterError, exit status 2 on the CLI).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..core.parameters import CHUTE_LENGTH, ParameterError, Numerics, check_range, get_material
from ..ensemble.distributions import check_keys

#: observable -> what it is (SI): the solver's field and the scale that makes it metres
OBSERVABLES = {
    "h_inf_m": "deposit depth at the back wall x = 0 [m] (solver h_inf x h0)",
    "runout_m": "distance from the back wall to the front [m] (solver runout x x0, threshold 1e-3 h0)",
    "runout_mass99_m": "distance from the back wall holding 99% of the mass [m] (solver runout_mass99 x x0)",
    "t_wall_arrest_s": "time the back-wall cell last came to rest [s] (solver t_wall_arrest x time scale)",
    "t_stop_s": "time the whole layer came to rest [s] (solver t_stop x time scale)",
}
#: observable -> (the solver's result field, the kind of its scale: "depth" h0, "length" x0,
#: "time" x0 / (K g cos(theta) h0)^(1/2))
SOLVER_FIELDS = {"h_inf_m": ("h_inf", "depth"), "runout_m": ("runout", "length"),
                 "runout_mass99_m": ("runout_mass99", "length"), "t_wall_arrest_s": ("t_wall_arrest", "time"),
                 "t_stop_s": ("t_stop", "time")}

#: default relative 1-sigma numerical error of each observable at the default 25 cells per
#: lock (docs/validation.md: h_inf within 0.5% of the finest grid from 25 cells per lock;
#: the threshold runout at 25 cells lies 4-15% below its Richardson limit: see docs/calibration.md;
#: runout_mass99 at 25 cells 1.6-3% below its limit, t_wall_arrest within 0.3%: docs/validation.md;
#: t_stop has no convergence study: 5%, an assumption)
DEFAULT_NUMERICAL_ERROR = {"h_inf_m": 0.005, "runout_m": 0.05, "runout_mass99_m": 0.03, "t_wall_arrest_s": 0.01,
                           "t_stop_s": 0.05}

TOP_KEYS = {"name", "description", "material", "prior", "sampler", "numerics", "numerical_error", "experiment",
            "models"}
EXPERIMENT_KEYS = {"name", "slope_deg", "lock_length", "lock_height", "chute_length", *OBSERVABLES}
SAMPLER_KEYS = {"members", "rounds", "seed", "df"}
#: members per round, from the file or --members: fewer cannot fit a proposal; more than
#: MAX_MEMBERS is refused before anything is drawn (a round of 1e8 members held ~18 GB of
#: host arrays before its solve was even sized); what fits the memory is checked as well
#: (sampler.check_round_fits)
MIN_MEMBERS = 10
MAX_MEMBERS = 10_000_000
NUMERICS_KEYS = {"cells_per_lock", "precision", "cfl", "K_mode"}


@dataclass(frozen=True)
class Observation:
    value: float
    sigma: float  # 1-sigma measurement error, same unit as value


@dataclass(frozen=True)
class Experiment:
    name: str
    slope_deg: float
    lock_length: float
    lock_height: float
    chute_length: float
    observed: dict[str, Observation]


@dataclass(frozen=True)
class Observations:
    name: str
    material: str
    prior_mean: tuple[float, float]  # (delta_deg, phi_deg)
    prior_sd: tuple[float, float]
    experiments: tuple[Experiment, ...]
    members: int = 400
    rounds: int = 3
    seed: int = 0
    df: float = 5.0  # Student-t proposal degrees of freedom
    cells_per_lock: int = 25
    precision: str = "float64"
    cfl: float = 0.45
    K_mode: str = "active"
    numerical_error: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_NUMERICAL_ERROR))
    #: priors of models' extra parameters set in [prior] (name -> (mean, sd)); others: models.py
    prior_extra: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: the file's ``models`` (default of --models); None: coulomb only
    models: tuple[str, ...] | None = None

    @property
    def numerics(self) -> Numerics:
        return Numerics(cells_per_lock=self.cells_per_lock, cfl=self.cfl, precision=self.precision)


def _number(table: dict, key: str, where: str, default=None, *, required=True) -> float:
    if key not in table:
        if default is None and required:
            raise ParameterError(f"{where}{key} is missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"{where}{key} = {v!r} must be a number")
    return float(v)


def _observation(raw, where: str, low: float, high: float, *, low_open: bool, why: str) -> Observation:
    """An observed {value, sigma}: sigma > 0, the value inside what a slump can produce,
    (low, high] or [low, high] m, ``why`` saying where the bounds come from."""
    if not isinstance(raw, dict):
        raise ParameterError(f"{where} must be a table {{value = ..., sigma = ...}}, not {raw!r}")
    check_keys(f"{where}.", raw, {"value", "sigma"})
    value = _number(raw, "value", f"{where}.")
    sigma = _number(raw, "sigma", f"{where}.")
    check_range(f"{where}.value", value, low, high, low_open=low_open, high_open=False, unit=f"m ({why})")
    check_range(f"{where}.sigma", sigma, 0.0, None, unit="m")
    return Observation(value, sigma)


def _observed(e: dict, where: str, x0: float, h0: float, chute: float) -> dict[str, Observation]:
    """The experiment's observations, refused where no slump can produce them: the deposit
    at the back wall is never deeper than the lock (material only leaves it), and the front
    starts at the lock's end and never retreats, nor is it seen past the chute's end (a
    value in mm, or h0 and x0 swapped, lands here)."""
    bounds = {"h_inf_m": (0.0, h0, True, f"positive and at most lock_height = {h0:g} m: the deposit "
                                           "cannot be deeper than the lock"),
              "runout_m": (x0, chute, False, f"from lock_length = {x0:g} m, the front's start, to "
                                             f"chute_length = {chute:g} m"),
              "runout_mass99_m": (0.0, chute, True, f"positive and at most chute_length = {chute:g} m"),
              "t_wall_arrest_s": (0.0, float("inf"), True, "seconds after the release, positive"),
              "t_stop_s": (0.0, float("inf"), True, "seconds after the release, positive")}
    return {k: _observation(e[k], f"{where}{k}", lo, hi, low_open=lo_open, why=why)
            for k, (lo, hi, lo_open, why) in bounds.items() if k in e}


def parse_observations(data: dict, name: str = "observations") -> Observations:
    """Validate a parsed observations TOML (see the module docstring)."""
    check_keys("", data, TOP_KEYS)
    if "material" not in data:
        raise ParameterError("material is missing (a Table I key)")
    mat = get_material(data["material"])
    from .models import EXTRA_PARAMETERS, parse_models
    prior = data.get("prior", {})
    check_keys("prior.", prior, {"delta_deg", "phi_deg", *EXTRA_PARAMETERS})
    mean, sd = [], []
    for key, m0, s0 in (("delta_deg", mat.delta_deg, mat.delta_uncertainty_deg),
                        ("phi_deg", mat.phi_deg, mat.phi_uncertainty_deg)):
        p = prior.get(key, {})
        check_keys(f"prior.{key}.", p, {"mean", "sd"})
        m = _number(p, "mean", f"prior.{key}.", m0)
        s = _number(p, "sd", f"prior.{key}.", s0)
        check_range(f"prior.{key}.mean", m, 0.0, 90.0, unit="degrees")
        check_range(f"prior.{key}.sd", s, 0.0, 45.0, unit="degrees")
        mean.append(m)
        sd.append(s)
    prior_extra = {}
    for key, par in EXTRA_PARAMETERS.items():
        if key in prior:
            p = prior[key]
            check_keys(f"prior.{key}.", p, {"mean", "sd"})
            m = _number(p, "mean", f"prior.{key}.", par.mean)
            s = _number(p, "sd", f"prior.{key}.", par.sd)
            check_range(f"prior.{key}.mean", m, -90.0, 90.0, unit=par.units)
            check_range(f"prior.{key}.sd", s, 0.0, 45.0, unit=par.units)
            prior_extra[key] = (m, s)
    sampler = data.get("sampler", {})
    check_keys("sampler.", sampler, SAMPLER_KEYS)
    members = int(_number(sampler, "members", "sampler.", 400))
    rounds = int(_number(sampler, "rounds", "sampler.", 3))
    seed = int(_number(sampler, "seed", "sampler.", 0))
    df = _number(sampler, "df", "sampler.", 5.0)
    check_range("sampler.members", members, MIN_MEMBERS, MAX_MEMBERS, low_open=False, high_open=False)
    check_range("sampler.rounds", rounds, 1, 100, low_open=False, high_open=False)
    check_range("sampler.seed", seed, 0, None, low_open=False)
    check_range("sampler.df", df, 2.0, None)
    num = data.get("numerics", {})
    check_keys("numerics.", num, NUMERICS_KEYS)
    cells = int(_number(num, "cells_per_lock", "numerics.", 25))
    cfl = _number(num, "cfl", "numerics.", 0.45)
    precision = num.get("precision", "float64")
    K_mode = num.get("K_mode", "active")
    if K_mode not in ("active", "passive"):
        raise ParameterError(f"numerics.K_mode = {K_mode!r} is unknown; allowed: active, passive")
    nerr = dict(DEFAULT_NUMERICAL_ERROR)
    raw_nerr = data.get("numerical_error", {})
    check_keys("numerical_error.", raw_nerr, set(OBSERVABLES))
    for key in OBSERVABLES:
        nerr[key] = _number(raw_nerr, key, "numerical_error.", nerr[key])
        check_range(f"numerical_error.{key}", nerr[key], 0.0, 1.0, low_open=False)
    raw_exps = data.get("experiment")
    if not raw_exps:
        raise ParameterError("experiment is missing: give at least one [[experiment]] table")
    if not isinstance(raw_exps, list):
        raise ParameterError("experiment must be an array of tables ([[experiment]])")
    exps = []
    for i, e in enumerate(raw_exps):
        where = f"experiment[{i}]."
        check_keys(where, e, EXPERIMENT_KEYS)
        slope = _number(e, "slope_deg", where)
        x0 = _number(e, "lock_length", where)
        h0 = _number(e, "lock_height", where)
        chute = _number(e, "chute_length", where, CHUTE_LENGTH)
        check_range(f"{where}slope_deg", slope, 0.0, 90.0, low_open=False, unit="degrees")
        check_range(f"{where}lock_length", x0, 0.0, None, unit="m")
        check_range(f"{where}lock_height", h0, 0.0, None, unit="m")
        check_range(f"{where}chute_length", chute, x0, None, unit=f"m (longer than lock_length = {x0:g} m)")
        observed = _observed(e, where, x0, h0, chute)
        if not observed:
            raise ParameterError(f"{where}h_inf_m / runout_m: the experiment observes nothing; "
                                 f"give at least one of {', '.join(OBSERVABLES)} as {{value = ..., sigma = ...}}")
        exps.append(Experiment(str(e.get("name", f"experiment {i}")), slope, x0, h0, chute, observed))
    obs = Observations(name=str(data.get("name", name)), material=mat.key, prior_mean=tuple(mean),
                       prior_sd=tuple(sd), experiments=tuple(exps), members=members, rounds=rounds,
                       seed=seed, df=df, cells_per_lock=cells, precision=precision, cfl=cfl,
                       K_mode=K_mode, numerical_error=nerr, prior_extra=prior_extra)
    obs.numerics  # validates cells_per_lock, cfl, precision
    if "models" in data:
        models = data["models"]
        if not isinstance(models, (str, list)) or not all(isinstance(m, str) for m in
                                                          (models if isinstance(models, list) else [models])):
            raise ParameterError(f"models = {models!r} must be a list of model names or one comma-separated string")
        try:
            names = tuple(m.name for m in parse_models(models, obs))
        except ParameterError as err:
            raise ParameterError(str(err).replace("--models", "models", 1)) from None
        obs = dataclasses.replace(obs, models=names)
    return obs


def load_observations(path) -> Observations:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ParameterError(f"observations file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"observations file {path}: not valid TOML: {err}") from None
    return parse_observations(data, path.stem)

