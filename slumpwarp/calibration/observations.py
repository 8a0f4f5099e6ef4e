"""The observations file of ``slumpwarp calibrate`` (docs/calibration.md).

One material (a Table I key), an optional prior on delta and phi (default: Table I's value
and uncertainty, each an independent normal), the sampler and numerics settings, the
relative numerical error of each observable, and one or more ``[[experiment]]`` tables
(slope, lock, chute, and the observed ``h_inf_m``, ``runout_m``, ... with 1-sigma errors, in
metres or seconds, and/or a deposit ``profile``: points x_m with depths h_m and errors
sigma_m). Every error names the parameter (ParameterError, exit status 2 on the CLI).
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
    "t_bulk_stop_s": "time after which no discharge |hu| exceeds stop_discharge [s] (solver t_bulk_stop x time scale)",
}
#: observable -> (the solver's result field, the kind of its scale: "depth" h0, "length" x0,
#: "time" x0 / (K g cos(theta) h0)^(1/2))
SOLVER_FIELDS = {"h_inf_m": ("h_inf", "depth"), "runout_m": ("runout", "length"),
                 "runout_mass99_m": ("runout_mass99", "length"), "t_wall_arrest_s": ("t_wall_arrest", "time"),
                 "t_stop_s": ("t_stop", "time"), "t_bulk_stop_s": ("t_bulk_stop", "time")}

#: the default relative 1-sigma numerical error of each observable: C (NUMERICAL_ERROR_CELLS /
#: cells_per_lock)^p, {observable: (C, p)}, from the convergence study of
#: scripts/calibration_observable_error.py (docs/calibration.md, "The numerical-error terms
#: against a convergence study"): each model at its prior mean on the example's geometry, the
#: error against the limit (the measured one against 400 cells per lock plus the 400-cell
#: grid's own, estimated by |y_200 / y_400 - 1|), p its least-squares order over 12-200 cells,
#: C the smallest value for which the power law bounds it at every resolution, times 1.5 (a
#: prior draw away from the prior mean). t_stop_s: over coulomb and collapse only; a rate
#: law's t_stop is not grid-converged (its deposit creeps to rest) and no power law bounds it:
#: observe t_bulk_stop_s for mu_i and pouliquen
NUMERICAL_ERROR_MODEL = {"h_inf_m": (0.023, 0.8), "runout_m": (0.11, 1.0), "runout_mass99_m": (0.053, 0.95),
                         "t_wall_arrest_s": (0.035, 0.5), "t_stop_s": (0.044, 1.0), "t_bulk_stop_s": (0.023, 0.7)}
NUMERICAL_ERROR_CELLS = 25


def default_numerical_error(cells_per_lock: int) -> dict[str, float]:
    """The default relative numerical error of each observable at ``cells_per_lock``
    (NUMERICAL_ERROR_MODEL)."""
    return {key: c * (NUMERICAL_ERROR_CELLS / cells_per_lock) ** p for key, (c, p) in NUMERICAL_ERROR_MODEL.items()}


#: the default numerical errors at the default 25 cells per lock (an Observations built
#: without parse_observations); parse_observations takes them at the file's cells_per_lock
DEFAULT_NUMERICAL_ERROR = default_numerical_error(NUMERICAL_ERROR_CELLS)
#: the deposit profile h(x_i) (``[[experiment]] profile``): its simulated values in the
#: rounds and the posterior, (member, experiment, point) [m], NaN past an experiment's points
PROFILE = "profile_m"
#: default 1-sigma numerical error of each profile point, as a fraction of lock_height
#: (absolute, not relative to h: at the front h -> 0 while the error of the front's position
#: does not), at PROFILE_ERROR_CELLS cells per lock, and in proportion to 1 / cells_per_lock
#: at other resolutions (first order): scripts/calibration_profile_error.py measures
#: |h(x_i) - h(x_i) at 400 cells per lock| / h0 over the example's geometries and models at
#: their prior means: at most 0.0100 at 25 cells (collapse, 10 deg; the others <= 0.0049),
#: halving with each doubling (0.0182, 0.0100, 0.0056, 0.0027 at 12, 25, 50, 100)
DEFAULT_PROFILE_NUMERICAL_ERROR = 0.01
PROFILE_ERROR_CELLS = 25


def default_profile_numerical_error(cells_per_lock: int) -> float:
    """The default numerical error of a profile point at ``cells_per_lock`` (fraction of h0)."""
    return DEFAULT_PROFILE_NUMERICAL_ERROR * PROFILE_ERROR_CELLS / cells_per_lock


#: points per profile: more than this is refused (a typo of a whole scan, not a profile)
MAX_PROFILE_POINTS = 1000

TOP_KEYS = {"name", "description", "material", "prior", "sampler", "numerics", "numerical_error", "experiment",
            "models"}
EXPERIMENT_KEYS = {"name", "slope_deg", "lock_length", "lock_height", "chute_length", "profile", *OBSERVABLES}
PROFILE_KEYS = ("x_m", "h_m", "sigma_m")
SAMPLER_KEYS = {"members", "rounds", "seed", "df"}
#: members per round, from the file or --members: fewer cannot fit a proposal; more than
#: MAX_MEMBERS is refused before anything is drawn (a round of 1e8 members held ~18 GB of
#: host arrays before its solve was even sized); what fits the memory is checked as well
#: (sampler.check_round_fits)
MIN_MEMBERS = 10
MAX_MEMBERS = 10_000_000
NUMERICS_KEYS = {"cells_per_lock", "precision", "cfl", "K_mode", "stop_discharge"}


@dataclass(frozen=True)
class Observation:
    value: float
    sigma: float  # 1-sigma measurement error, same unit as value


@dataclass(frozen=True)
class Profile:
    """Observed deposit depths h_m at points x_m (distance from the back wall) with 1-sigma
    errors sigma_m, metres; x_m strictly increasing inside the chute."""

    x_m: tuple[float, ...]
    h_m: tuple[float, ...]
    sigma_m: tuple[float, ...]

    def __len__(self) -> int:
        return len(self.x_m)


@dataclass(frozen=True)
class Experiment:
    name: str
    slope_deg: float
    lock_length: float
    lock_height: float
    chute_length: float
    observed: dict[str, Observation]
    profile: Profile | None = None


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
    #: the discharge threshold of t_bulk_stop_s (Numerics.stop_discharge, h0 (K g cos theta h0)^(1/2))
    stop_discharge: float = Numerics.stop_discharge
    numerical_error: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_NUMERICAL_ERROR))
    #: 1-sigma numerical error of each profile point as a fraction of the lock height
    profile_numerical_error: float = DEFAULT_PROFILE_NUMERICAL_ERROR
    #: priors of models' extra parameters set in [prior] (name -> (mean, sd)); others: models.py
    prior_extra: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: the file's ``models`` (default of --models); None: coulomb only
    models: tuple[str, ...] | None = None

    @property
    def profile_points(self) -> int:
        """The most profile points of any experiment (0: no profile observed)."""
        return max((len(e.profile) for e in self.experiments if e.profile is not None), default=0)

    @property
    def numerics(self) -> Numerics:
        return Numerics(cells_per_lock=self.cells_per_lock, cfl=self.cfl, precision=self.precision,
                        stop_discharge=self.stop_discharge)


@dataclass(frozen=True)
class Term:
    """One Gaussian term of the likelihood: an observation of an experiment (``point`` None)
    or one point of its deposit profile (``key`` PROFILE, ``point`` its index), with the
    observation's sigma and the variance that the likelihood uses, sigma^2 + (numerical
    error)^2."""

    experiment: int
    key: str
    point: int | None
    value: float
    sigma: float
    variance: float
    sigma_total: float  # the same as variance^(1/2), computed as hypot (the reports' value)
    x_m: float | None = None  # a profile point's position

    @property
    def label(self) -> str:
        return self.key if self.point is None else f"{self.key}[{self.point}]"

    def simulated(self, sim: dict):
        """This term's simulated values, (member,), from simulated observables as
        sampler.simulate returns them."""
        if self.point is None:
            return sim[self.key][:, self.experiment]
        return sim[self.key][:, self.experiment, self.point]


def observation_terms(obs: "Observations") -> list[Term]:
    """Every term of the likelihood, experiment by experiment: its observations in the file's
    order, then its profile points. The numerical error of an observation is relative to its
    value (``numerical_error[key]``), that of a profile point a fraction of the lock height
    (``profile_numerical_error``)."""
    terms = []
    for j, e in enumerate(obs.experiments):
        for key, o in e.observed.items():
            r = obs.numerical_error[key]
            terms.append(Term(j, key, None, o.value, o.sigma, o.sigma ** 2 + (r * o.value) ** 2,
                              float(math.hypot(o.sigma, r * o.value))))
        if e.profile is not None:
            s_num = obs.profile_numerical_error * e.lock_height
            for i, (x, h, s) in enumerate(zip(e.profile.x_m, e.profile.h_m, e.profile.sigma_m)):
                terms.append(Term(j, PROFILE, i, h, s, s ** 2 + s_num ** 2, float(math.hypot(s, s_num)), x))
    return terms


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
              "t_stop_s": (0.0, float("inf"), True, "seconds after the release, positive"),
              "t_bulk_stop_s": (0.0, float("inf"), True, "seconds after the release, positive")}
    return {k: _observation(e[k], f"{where}{k}", lo, hi, low_open=lo_open, why=why)
            for k, (lo, hi, lo_open, why) in bounds.items() if k in e}


def _profile(raw, where: str, h0: float, chute: float) -> Profile:
    """An observed deposit profile {x_m, h_m, sigma_m}: lists of one length (1 to
    MAX_PROFILE_POINTS), x_m strictly increasing in [0, chute_length], h_m in [0, lock_height]
    (0: beyond the deposit), sigma_m > 0."""
    if not isinstance(raw, dict):
        raise ParameterError(f"{where} must be a table {{x_m = [...], h_m = [...], sigma_m = [...]}}, not {raw!r}")
    check_keys(f"{where}.", raw, set(PROFILE_KEYS))
    lists = {}
    for key in PROFILE_KEYS:
        if key not in raw:
            raise ParameterError(f"{where}.{key} is missing (give x_m, h_m and sigma_m, lists of one length)")
        v = raw[key]
        if not isinstance(v, list) or not v:
            raise ParameterError(f"{where}.{key} = {v!r} must be a non-empty list of numbers")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ParameterError(f"{where}.{key}[{i}] = {x!r} must be a number")
        lists[key] = [float(x) for x in v]
    n = len(lists["x_m"])
    for key in PROFILE_KEYS[1:]:
        if len(lists[key]) != n:
            raise ParameterError(f"{where}.{key} has {len(lists[key])} values but {where}.x_m has {n}: "
                                 "give one depth and one sigma per point")
    if n > MAX_PROFILE_POINTS:
        raise ParameterError(f"{where}.x_m has {n} points; allowed: 1 to {MAX_PROFILE_POINTS}")
    x, h, sigma = lists["x_m"], lists["h_m"], lists["sigma_m"]
    for i in range(n):
        check_range(f"{where}.x_m[{i}]", x[i], 0.0, chute, low_open=False, high_open=False,
                    unit=f"m (from the back wall x = 0 to chute_length = {chute:g} m)")
        if i and x[i] <= x[i - 1]:
            raise ParameterError(f"{where}.x_m must be strictly increasing: x_m[{i}] = {x[i]:g} follows "
                                 f"x_m[{i - 1}] = {x[i - 1]:g}")
        check_range(f"{where}.h_m[{i}]", h[i], 0.0, h0, low_open=False, high_open=False,
                    unit=f"m (0, beyond the deposit, to lock_height = {h0:g} m: the deposit cannot be "
                         "deeper than the lock)")
        check_range(f"{where}.sigma_m[{i}]", sigma[i], 0.0, None, unit="m")
    return Profile(tuple(x), tuple(h), tuple(sigma))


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
    stop_discharge = _number(num, "stop_discharge", "numerics.", Numerics.stop_discharge)
    check_range("numerics.stop_discharge", stop_discharge, 0.0, 1.0, low_open=False,
                unit="(a fraction of the discharge scale h0 (K g cos(theta) h0)^(1/2))")
    # cells_per_lock, cfl and precision checked before the default errors that depend on the cells
    Numerics(cells_per_lock=cells, cfl=cfl, precision=precision)
    nerr = default_numerical_error(cells)
    raw_nerr = data.get("numerical_error", {})
    check_keys("numerical_error.", raw_nerr, {*OBSERVABLES, "profile"})
    for key in OBSERVABLES:
        nerr[key] = _number(raw_nerr, key, "numerical_error.", nerr[key])
        check_range(f"numerical_error.{key}", nerr[key], 0.0, 1.0, low_open=False)
    profile_nerr = _number(raw_nerr, "profile", "numerical_error.", default_profile_numerical_error(cells))
    check_range("numerical_error.profile", profile_nerr, 0.0, 1.0, low_open=False,
                unit="(a fraction of lock_height)")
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
        profile = _profile(e["profile"], f"{where}profile", h0, chute) if "profile" in e else None
        if not observed and profile is None:
            raise ParameterError(f"{where}h_inf_m / runout_m: the experiment observes nothing; "
                                 f"give at least one of {', '.join(OBSERVABLES)} as {{value = ..., sigma = ...}} "
                                 "or a profile = {x_m = [...], h_m = [...], sigma_m = [...]}")
        exps.append(Experiment(str(e.get("name", f"experiment {i}")), slope, x0, h0, chute, observed, profile))
    obs = Observations(name=str(data.get("name", name)), material=mat.key, prior_mean=tuple(mean),
                       prior_sd=tuple(sd), experiments=tuple(exps), members=members, rounds=rounds,
                       seed=seed, df=df, cells_per_lock=cells, precision=precision, cfl=cfl,
                       K_mode=K_mode, stop_discharge=stop_discharge, numerical_error=nerr, prior_extra=prior_extra,
                       profile_numerical_error=profile_nerr)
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

