"""Ensemble specifications (``ensembles/*.toml``) and their seeded sampling.

    spec = load_spec("ensembles/quickstart.toml")     # validated, frozen
    samples = sample_members(spec)                    # every member's inputs, (member,) arrays
    samples.member_parameters()                       # -> MemberParameters for the solver

Reproducibility: member k (its global index in the ensemble) draws its inputs
from its own stream ``np.random.default_rng([seed, k])``: ``N_UNIFORMS``
uniforms in (0, 1), one column per uncertain input (see ``COLUMNS``), mapped
through each distribution's inverse CDF. Batch size, batch order and worker
count therefore never change a member's inputs, and changing one input's
distribution leaves the other inputs' draws alone.

The file format is documented in docs/ensembles.md.
"""

from __future__ import annotations

import hashlib
import logging
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from .distributions import Distribution, Fixed, parse_distribution, table_distribution
from .distributions import check_keys as _check_keys
from .distributions import integer as _integer
from .distributions import number as _number
from .distributions import suggest as _suggest
from .parameters import (CHUTE_LENGTH, GRAVITY, MATERIALS, EarthPressureMode, MemberParameters,
                         Numerics, ParameterError, earth_pressure_coefficient, eps_cubed)
from .rheology import (EDWARDS_KAPPA, FIELD_COVARIANCE_CODES, FRICTION_LAW_CODES, JOP_I0, JOP_MU_2_DEG,
                       JOP_MU_S_DEG, POULIQUEN_A, POULIQUEN_BETA, BedFriction, ClosureParameters,
                       Rheology, collapse_time_free_fall)

log = logging.getLogger(__name__)

# Column of each uncertain input in a member's block of uniforms. Never reorder:
# stored ensembles are reproduced from these positions. Spare columns keep room
# for new inputs without changing the draws of existing ones.
COLUMNS = {"slope_deg": 0, "lock_length": 1, "area": 1, "lock_height": 2, "aspect_ratio": 2,
           "chute_length": 3, "delta_deg": 4, "phi_deg": 5,
           # closures and bed fields (appended: the stream's first 8 uniforms are unchanged)
           "delta_static_deg": 6, "mu_s_deg": 7, "mu_2_deg": 8, "inertial_number_0": 9,
           "delta_1_deg": 10, "delta_2_deg": 11, "delta_3_deg": 12, "flow_rule_beta": 13,
           "stop_length_factor": 14, "hysteresis_exponent": 15, "diameter_um": 16,
           "collapse_factor": 17, "bed_std_deg": 18, "bed_length": 19, "bed_slip_rate": 20,
           "bed_slip_size": 21, "bed_slip_duration": 22, "bed_slip_drop_deg": 23,
           "bed_slip_window": 24}
N_UNIFORMS = 25


# --------------------------------------------------------------------------- closure inputs

_RATE_LAWS = ("pouliquen", "hysteresis")


@dataclass(frozen=True)
class ClosureInput:
    """An uncertain input of a friction law or of the collapse model (a case, defaults or
    variant key). ``laws``: the laws that use it (None: every law); ``default``: its value
    when no file sets it (None: required by those laws; diameter_um: Table I's d). Angles
    are offsets in degrees above the law's base angle (see docs/ensembles.md)."""

    laws: tuple[str, ...] | None
    default: float | None
    low: float
    high: float | None
    low_open: bool
    units: str
    long_name: str


CLOSURE_INPUTS: dict[str, ClosureInput] = {
    "delta_static_deg": ClosureInput(("static_dynamic",), 0.0, 0.0, 90.0, False, "degree",
                                     "static friction angle delta_s minus delta_deg"),
    "mu_s_deg": ClosureInput(("mu_i",), 0.0, -90.0, 90.0, True, "degree",
                             "mu(I) base angle atan(mu_s) minus delta_deg"),
    "mu_2_deg": ClosureInput(("mu_i",), JOP_MU_2_DEG - JOP_MU_S_DEG, 0.0, 90.0, False, "degree",
                             "mu(I) limit angle atan(mu_2) minus atan(mu_s)"),
    "inertial_number_0": ClosureInput(("mu_i",), JOP_I0, 0.0, None, True, "1",
                                      "mu(I) inertial number I0"),
    "delta_1_deg": ClosureInput(_RATE_LAWS, 0.0, -90.0, 90.0, True, "degree",
                                "Pouliquen delta_1 minus delta_deg"),
    "delta_2_deg": ClosureInput(_RATE_LAWS, JOP_MU_2_DEG - JOP_MU_S_DEG, 0.0, 90.0, False, "degree",
                                "Pouliquen delta_2 minus delta_1"),
    "delta_3_deg": ClosureInput(("hysteresis",), None, 0.0, 90.0, True, "degree",
                                "hysteresis delta_3 (start of motion) minus delta_1"),
    "flow_rule_beta": ClosureInput(_RATE_LAWS, POULIQUEN_BETA, 0.0, None, True, "1",
                                   "Pouliquen flow-rule Froude number beta_P"),
    "stop_length_factor": ClosureInput(_RATE_LAWS, POULIQUEN_A, 0.0, None, True, "1",
                                       "Pouliquen stop length L / d (A)"),
    "hysteresis_exponent": ClosureInput(("hysteresis",), EDWARDS_KAPPA, 0.0, None, True, "1",
                                        "hysteresis exponent kappa"),
    "diameter_um": ClosureInput(("mu_i",) + _RATE_LAWS, None, 0.0, None, True, "um",
                                "grain diameter d (default Table I)"),
    "collapse_factor": ClosureInput(None, 0.0, 0.0, None, False, "1",
                                    "collapse time / free-fall time (2 h0 / g)^(1/2); 0: dam break"),
}

# [bed] keys: name -> (stored input, units, long name); lengths in m, times in s
BED_INPUTS = {
    "std_deg": ("bed_std_deg", "degree", "standard deviation sigma of the bed friction field delta(x)"),
    "length": ("bed_length", "m", "correlation length l of the bed friction field"),
    "slip_rate": ("bed_slip_rate", "1/(s m)", "slip events per second and metre of chute"),
    "slip_size": ("bed_slip_size", "m", "width of a slip patch"),
    "slip_duration": ("bed_slip_duration", "s", "duration of a slip event"),
    "slip_drop_deg": ("bed_slip_drop_deg", "degree", "drop of the bed friction angle in a slip"),
    "slip_window": ("bed_slip_window", "s", "slip events arrive in [0, slip_window]"),
}
BED_SLIP_KEYS = ("slip_rate", "slip_size", "slip_duration", "slip_drop_deg", "slip_window")
BED_RANGES = {"std_deg": (0.0, 30.0, False), "length": (0.0, None, True), "slip_rate": (0.0, None, False),
              "slip_size": (0.0, None, True), "slip_duration": (0.0, None, True),
              "slip_drop_deg": (0.0, 90.0, False), "slip_window": (0.0, None, False)}


@dataclass(frozen=True)
class BedSpec:
    """A case's ``bed`` table: a stochastic bed-friction field delta(x) = delta + sigma xi(x)
    (one field per member, from the ensemble seed and the member's global index) and,
    optionally, slip events. Distributions of the dimensional inputs (m, s, degrees)."""

    covariance: str
    inputs: dict  # BED_INPUTS key -> Distribution

    @property
    def has_slips(self) -> bool:
        return "slip_rate" in self.inputs


@dataclass(frozen=True)
class VariantSpec:
    """One ``[[variant]]``: a Rheology shared by its members (every case runs once per
    variant), its closure inputs, and ``t_max_factor`` times the default time limit."""

    name: str
    rheology: Rheology
    t_max_factor: float
    closure: dict  # CLOSURE_INPUTS key -> Distribution


DEFAULT_VARIANT = VariantSpec("default", Rheology(), 1.0, {})


# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class CaseSpec:
    """One experimental configuration; ``members`` realizations of its uncertain inputs.

    The lock is given either as (lock_length x0 [m], lock_height h0 [m]) or as
    (area = x0 h0 per unit width [m^2], aspect_ratio a = h0/x0); ``lock`` says which.
    """

    name: str
    material: str
    members: int
    slope_deg: Distribution
    lock: Literal["lengths", "area"]
    lock_first: Distribution  # lock_length [m] or area [m^2]
    lock_second: Distribution  # lock_height [m] or aspect_ratio [-]
    chute_length: Distribution
    delta_deg: Distribution
    phi_deg: Distribution
    closure: dict = None  # CLOSURE_INPUTS key -> Distribution (set by the case or defaults)
    bed: BedSpec | None = None

    def distributions(self) -> dict[str, Distribution]:
        first, second = ("lock_length", "lock_height") if self.lock == "lengths" else ("area", "aspect_ratio")
        return {"slope_deg": self.slope_deg, first: self.lock_first, second: self.lock_second,
                "chute_length": self.chute_length, "delta_deg": self.delta_deg, "phi_deg": self.phi_deg}

    @property
    def nominal_aspect_ratio(self) -> float:
        if self.lock == "area":
            return self.lock_second.nominal
        return self.lock_second.nominal / self.lock_first.nominal


@dataclass(frozen=True)
class NumericsSpec:
    """The ``[numerics]`` table: the solver's Numerics plus the K mode (eq. 2.11 or fixed)."""

    numerics: Numerics
    K_mode: EarthPressureMode = "active"
    K: float | None = None


@dataclass(frozen=True)
class SnapshotSpec:
    """The ``[output.snapshots]`` table: profiles h, u and the front and tip positions at
    ``times`` (dimensionless, the paper's time unit x0 / sqrt(K g cos(theta) h0), the same for
    every member), for every member or only the first ``members_per_case`` of each case."""

    times: tuple[float, ...]
    members_per_case: int | None = None  # None: every member


@dataclass(frozen=True)
class EnsembleSpec:
    """A validated ensemble file. ``text`` is the TOML source (stored in the results)."""

    name: str
    seed: int
    batch_size: int
    cases: tuple[CaseSpec, ...]
    numerics: NumericsSpec
    store_deposit: bool
    description: str
    text: str
    snapshots: SnapshotSpec | None = None
    variants: tuple[VariantSpec, ...] = (DEFAULT_VARIANT,)
    has_variants: bool = False  # the file has [[variant]] tables (members store their variant)

    @property
    def n_variants(self) -> int:
        return len(self.variants)

    def variant_of(self, members) -> np.ndarray:
        """Variant index of the given global members, shape (member,): each case's block holds
        its members of variant 0, then of variant 1, ..."""
        members = np.asarray(members, dtype=np.int64).reshape(-1)
        case = self.case_of(members)
        per = np.array([c.members for c in self.cases], dtype=np.int64)[case]
        return ((members - self.case_offsets[case]) // per).astype(np.int32)

    def closure_distribution(self, case: CaseSpec, variant: VariantSpec, key: str):
        """The distribution of a closure input for (case, variant), or None where the
        variant's law does not use it (stored as NaN)."""
        spec = CLOSURE_INPUTS[key]
        law = variant.rheology.law
        if spec.laws is not None and law not in spec.laws:
            return None
        if key in variant.closure:
            return variant.closure[key]
        if key in case.closure:
            return case.closure[key]
        if key == "diameter_um":
            return Fixed(MATERIALS[case.material].diameter_um)
        return None if spec.default is None else Fixed(spec.default)

    @property
    def closure_inputs(self) -> tuple[str, ...]:
        """The closure and bed inputs this ensemble samples and stores (in COLUMNS order)."""
        used = set()
        for v in self.variants:
            for key, ci in CLOSURE_INPUTS.items():
                if ci.laws is not None and v.rheology.law in ci.laws:
                    used.add(key)
            used |= set(v.closure)
        for c in self.cases:
            used |= {k for k in c.closure if CLOSURE_INPUTS[k].laws is None}
            if c.bed is not None:
                used |= {"bed_std_deg", "bed_length"}
                if c.bed.has_slips:
                    used |= {BED_INPUTS[k][0] for k in BED_SLIP_KEYS}
        return tuple(k for k in COLUMNS if k in used)

    def snapshot_mask(self, members) -> np.ndarray:
        """True for the members (global indices) that record snapshots, shape (member,)."""
        members = np.asarray(members, dtype=np.int64).reshape(-1)
        if self.snapshots is None:
            return np.zeros(members.size, dtype=bool)
        if self.snapshots.members_per_case is None:
            return np.ones(members.size, dtype=bool)
        case = self.case_of(members)
        per = np.array([c.members for c in self.cases], dtype=np.int64)[case]
        local = (members - self.case_offsets[case]) % per  # within the (case, variant) block
        return local < self.snapshots.members_per_case

    @property
    def n_members(self) -> int:
        return sum(c.members for c in self.cases) * self.n_variants

    @property
    def n_batches(self) -> int:
        if self.batch_size == AUTO_BATCH:
            raise ParameterError('batch_size = "auto" is resolved by the runner (runner.auto_batch_size)')
        return -(-self.n_members // self.batch_size)

    def batch_range(self, batch: int) -> range:
        """Global member indices of one batch (the last batch may be short)."""
        start = batch * self.batch_size
        return range(start, min(start + self.batch_size, self.n_members))

    @property
    def case_offsets(self) -> np.ndarray:
        """First member of each case, shape (case + 1,) (the last entry is n_members); a case
        holds ``members`` per variant."""
        return np.concatenate([[0], np.cumsum([c.members * self.n_variants
                                               for c in self.cases])]).astype(np.int64)

    def case_of(self, members) -> np.ndarray:
        return (np.searchsorted(self.case_offsets, np.asarray(members), side="right") - 1).astype(np.int32)

    @property
    def fingerprint(self) -> str:
        """sha256 of the file text: a store belongs to exactly one ensemble text."""
        return hashlib.sha256(self.text.encode()).hexdigest()


AUTO_BATCH = 0  # EnsembleSpec.batch_size before the runner resolves batch_size = "auto"

TOP_KEYS = ("name", "description", "seed", "members", "batch_size", "numerics", "output",
            "defaults", "case", "variant")
CASE_KEYS = ("name", "material", "members", "slope_deg", "lock_length", "lock_height", "area",
             "aspect_ratio", "chute_length", "delta_deg", "phi_deg", "bed") + tuple(CLOSURE_INPUTS)
VARIANT_KEYS = ("name", "law", "shape_factor", "refailure_min_rest", "mu_i_cutoff",
                "t_max_factor") + tuple(CLOSURE_INPUTS)
BED_KEYS = ("covariance",) + tuple(BED_INPUTS)
NUMERICS_KEYS = ("cells_per_lock", "cfl", "precision", "K_mode", "K", "runout_threshold", "h_dry",
                 "max_steps", "t_max", "steps_per_sync", "kernel_shape")
OUTPUT_KEYS = ("deposit", "snapshots")
SNAPSHOT_KEYS = ("times", "members_per_case")
MAX_SNAPSHOTS = 10_000


def load_spec(path: str | Path) -> EnsembleSpec:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ParameterError(f"ensemble file {str(path)!r} cannot be read: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ParameterError(f"ensemble file {str(path)!r} is not UTF-8 text (byte {err.start})") from None
    return parse_spec(text, source=str(path))


def parse_spec(text: str, source: str = "<string>") -> EnsembleSpec:
    """Validate an ensemble file's text; every problem is a one-line ParameterError."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"{source}: malformed TOML: {err}") from None
    _check_keys("", doc, TOP_KEYS)
    for key in ("name", "seed", "batch_size", "case"):
        if key not in doc:
            raise ParameterError(f"{source}: missing key {key!r}")
    name = doc["name"]
    if not isinstance(name, str) or not name.strip():
        raise ParameterError(f"name = {name!r} must be a non-empty string")
    seed = _integer("seed", doc["seed"], 0)
    # "auto": chosen at run time from the device's free memory (runner.auto_batch_size)
    batch_size = AUTO_BATCH if doc["batch_size"] == "auto" else _integer("batch_size", doc["batch_size"], 1)
    numerics = _parse_numerics(doc.get("numerics", {}))
    output = doc.get("output", {})
    if not isinstance(output, dict):
        raise ParameterError("output must be a table")
    _check_keys("output.", output, OUTPUT_KEYS)
    store_deposit = output.get("deposit", True)
    if not isinstance(store_deposit, bool):
        raise ParameterError(f"output.deposit = {store_deposit!r} must be true or false")
    snapshots = _parse_snapshots(output["snapshots"]) if "snapshots" in output else None
    defaults = doc.get("defaults", {})
    if not isinstance(defaults, dict):
        raise ParameterError("defaults must be a table of case keys")
    _check_keys("defaults.", defaults, tuple(k for k in CASE_KEYS if k != "name"))
    raw_cases = doc["case"]
    if not isinstance(raw_cases, list) or not raw_cases:
        raise ParameterError("case must be one or more [[case]] tables")
    cases = tuple(_parse_case(i, {**defaults, **c} if isinstance(c, dict) else c)
                  for i, c in enumerate(raw_cases))
    names = [c.name for c in cases]
    for n in names:
        if names.count(n) > 1:
            raise ParameterError(f"case name = {n!r} is used by {names.count(n)} cases; names must be unique")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(f"description = {description!r} must be a string")
    has_variants = "variant" in doc
    variants = _parse_variants(doc["variant"]) if has_variants else (DEFAULT_VARIANT,)
    _check_closure_placement(cases, variants)
    if any(c.bed is not None for c in cases) and seed >= 2**31:
        raise ParameterError(f"seed = {seed} must be below 2^31 when a case has a bed table "
                             "(the bed fields are drawn from it on the device)")
    spec = EnsembleSpec(name=name, seed=seed, batch_size=batch_size, cases=cases, numerics=numerics,
                        store_deposit=store_deposit, description=description, text=text,
                        snapshots=snapshots, variants=variants, has_variants=has_variants)
    if "members" in doc:
        total = _integer("members", doc["members"], 1)
        if total != spec.n_members:
            raise ParameterError(f"members = {total} differs from the sum over cases ({spec.n_members})")
    return spec


def _parse_variants(raw) -> tuple[VariantSpec, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(v, dict) for v in raw):
        raise ParameterError("variant must be one or more [[variant]] tables")
    out = []
    for i, table in enumerate(raw):
        where = f"variant[{i}]."
        _check_keys(where, table, VARIANT_KEYS)
        name = table.get("name", table.get("law", "coulomb"))
        if not isinstance(name, str) or not name.strip():
            raise ParameterError(f"{where}name = {name!r} must be a non-empty string")
        law = table.get("law", "coulomb")
        if not isinstance(law, str) or law not in FRICTION_LAW_CODES:
            raise ParameterError(f"{where}law = {law!r} is unknown{_suggest(str(law), FRICTION_LAW_CODES)}")
        rheology_args = {"law": law}
        for key in ("shape_factor", "refailure_min_rest", "mu_i_cutoff"):
            if key in table:
                if isinstance(table[key], dict):
                    raise ParameterError(f"{where}{key} must be a number (it is shared by every member of "
                                         "a solve; use one variant per value)")
                rheology_args[key] = _number(where + key, table[key])
        try:
            rheology = Rheology(**rheology_args)
        except ParameterError as err:
            raise ParameterError(f"{where}{err}") from None
        factor = _number(where + "t_max_factor", table.get("t_max_factor", 1.0))
        if factor <= 0:
            raise ParameterError(f"{where}t_max_factor = {factor:g} is outside the allowed range (0, inf)")
        closure = _parse_closure(where, table, law)
        out.append(VariantSpec(name=name, rheology=rheology, t_max_factor=factor, closure=closure))
    names = [v.name for v in out]
    for n in names:
        if names.count(n) > 1:
            raise ParameterError(f"variant name = {n!r} is used by {names.count(n)} variants; names must be unique")
    return tuple(out)


def _parse_closure(where: str, table: dict, law: str | None = None) -> dict:
    """The closure inputs a case, defaults or variant table sets; a variant may set only those
    of its own law (and collapse_factor)."""
    out = {}
    for key, ci in CLOSURE_INPUTS.items():
        if key not in table:
            continue
        if law is not None and ci.laws is not None and law not in ci.laws:
            raise ParameterError(f"{where}{key} is not used by law = {law!r} (it is used by "
                                 f"{', '.join(ci.laws)})")
        out[key] = parse_distribution(where + key, table[key])
    return out


def _parse_bed(where: str, table) -> BedSpec:
    if not isinstance(table, dict):
        raise ParameterError(f"{where}bed must be a table: {{ covariance = ..., std_deg = ..., length = ... }}")
    _check_keys(f"{where}bed.", table, BED_KEYS)
    covariance = table.get("covariance", "exponential")
    if not isinstance(covariance, str) or covariance not in FIELD_COVARIANCE_CODES:
        raise ParameterError(f"{where}bed.covariance = {covariance!r} is unknown"
                             f"{_suggest(str(covariance), FIELD_COVARIANCE_CODES)}")
    for key in ("std_deg", "length"):
        if key not in table:
            raise ParameterError(f"{where}bed.{key} is required (bed keys: {', '.join(BED_KEYS)})")
    slips = [k for k in BED_SLIP_KEYS if k in table]
    if slips and len(slips) != len(BED_SLIP_KEYS):
        missing = [k for k in BED_SLIP_KEYS if k not in table]
        raise ParameterError(f"{where}bed: slip events need every one of {', '.join(BED_SLIP_KEYS)} "
                             f"(missing {', '.join(missing)})")
    inputs = {}
    for key in BED_INPUTS:
        if key not in table:
            continue
        dist = parse_distribution(f"{where}bed.{key}", table[key])
        low, high, low_open = BED_RANGES[key]
        if isinstance(dist, Fixed):
            v = dist.value
            if (v <= low if low_open else v < low) or (high is not None and v > high):
                allowed = f"{'(' if low_open else '['}{low:g}, {'inf' if high is None else f'{high:g}'}]"
                raise ParameterError(f"{where}bed.{key} = {v:g} is outside the allowed range {allowed}")
        inputs[key] = dist
    return BedSpec(covariance=covariance, inputs=inputs)


def _check_closure_placement(cases, variants) -> None:
    for i, case in enumerate(cases):
        for v in variants:
            both = sorted(set(case.closure) & set(v.closure))
            if both:
                raise ParameterError(f"case[{i}].{both[0]} is also set by variant {v.name!r}; set it in "
                                     "the case (or defaults) or in the variant, not both")
        laws = {v.rheology.law for v in variants}
        for key in case.closure:
            ci = CLOSURE_INPUTS[key]
            if ci.laws is not None and not laws & set(ci.laws):
                raise ParameterError(f"case[{i}].{key} is not used by any variant's law "
                                     f"({', '.join(sorted(laws))}; it is used by {', '.join(ci.laws)})")
        for v in variants:
            if v.rheology.law == "hysteresis" and "delta_3_deg" not in case.closure | v.closure:
                raise ParameterError(f"case[{i}]: law = 'hysteresis' (variant {v.name!r}) needs "
                                     "delta_3_deg (delta_3 - delta_1 in degrees, > 0)")


def _parse_snapshots(table) -> SnapshotSpec:
    if not isinstance(table, dict):
        raise ParameterError("output.snapshots must be a table: { times = [...], members_per_case = k }")
    _check_keys("output.snapshots.", table, SNAPSHOT_KEYS)
    if "times" not in table:
        raise ParameterError("output.snapshots needs key 'times' (dimensionless times, a list of numbers >= 0)")
    times = table["times"]
    if not isinstance(times, list) or not times:
        raise ParameterError(f"output.snapshots.times = {times!r} must be a non-empty list of numbers >= 0")
    if len(times) > MAX_SNAPSHOTS:
        raise ParameterError(f"output.snapshots.times has {len(times)} entries; at most {MAX_SNAPSHOTS}")
    values = tuple(_number(f"output.snapshots.times[{i}]", t) for i, t in enumerate(times))
    for i, t in enumerate(values):
        if t < 0:
            raise ParameterError(f"output.snapshots.times[{i}] = {t:g} is outside the allowed range [0, inf)")
        if i and not t > values[i - 1]:
            raise ParameterError(f"output.snapshots.times[{i}] = {t:g} must be larger than the time "
                                 f"before it ({values[i - 1]:g}): times are strictly increasing")
    k = table.get("members_per_case")
    if k is not None:
        k = _integer("output.snapshots.members_per_case", k, 1)
    return SnapshotSpec(times=values, members_per_case=k)


NUMERIC_KINDS = {"cells_per_lock": "integer", "max_steps": "integer", "steps_per_sync": "integer",
                 "cfl": "number", "runout_threshold": "number", "h_dry": "number", "t_max": "number",
                 "precision": "string", "kernel_shape": "string", "K_mode": "string", "K": "number"}


def _parse_numerics(table) -> NumericsSpec:
    if not isinstance(table, dict):
        raise ParameterError("numerics must be a table")
    _check_keys("numerics.", table, NUMERICS_KEYS)
    for key, value in table.items():
        kind = NUMERIC_KINDS[key]
        if kind == "integer":
            _integer(f"numerics.{key}", value, 1)
        elif kind == "number":
            _number(f"numerics.{key}", value)
        elif not isinstance(value, str):
            raise ParameterError(f"numerics.{key} = {value!r} must be a string")
    kwargs = {k: v for k, v in table.items() if k not in ("K_mode", "K")}
    try:
        numerics = Numerics(**kwargs)
    except ParameterError as err:
        raise ParameterError(f"numerics.{err}") from None
    K_mode = table.get("K_mode", "fixed" if "K" in table else "active")
    if K_mode not in ("active", "passive", "fixed"):
        raise ParameterError(f"numerics.K_mode = {K_mode!r} is unknown; allowed: active, passive, fixed")
    K = table.get("K")
    if K_mode == "fixed":
        if K is None:
            raise ParameterError("numerics.K is required with K_mode = 'fixed' (a value in (0, inf))")
        if _number("numerics.K", K) <= 0:
            raise ParameterError(f"numerics.K = {K:g} is outside the allowed range (0, inf)")
    elif K is not None:
        raise ParameterError(f"numerics.K = {K!r} is only used with K_mode = 'fixed' (K_mode is {K_mode!r})")
    return NumericsSpec(numerics=numerics, K_mode=K_mode, K=None if K is None else float(K))


def _parse_case(index: int, table) -> CaseSpec:
    where = f"case[{index}]."
    if not isinstance(table, dict):
        raise ParameterError(f"case[{index}] must be a table")
    _check_keys(where, table, CASE_KEYS)
    for key in ("material", "members", "slope_deg"):
        if key not in table:
            raise ParameterError(f"{where}{key} is required")
    material = table["material"]
    if not isinstance(material, str) or material not in MATERIALS:
        raise ParameterError(f"{where}material = {material!r} is unknown{_suggest(str(material), MATERIALS)}")
    mat = MATERIALS[material]
    members = _integer(f"{where}members", table["members"], 1)
    dist = lambda key: parse_distribution(where + key, table[key])  # noqa: E731
    lengths = "lock_length" in table or "lock_height" in table
    areas = "area" in table or "aspect_ratio" in table
    if lengths == areas or (lengths and not {"lock_length", "lock_height"} <= table.keys()) or (
            areas and not {"area", "aspect_ratio"} <= table.keys()):
        raise ParameterError(f"{where}: give lock_length and lock_height, or area and aspect_ratio")
    lock = "lengths" if lengths else "area"
    first, second = ("lock_length", "lock_height") if lengths else ("area", "aspect_ratio")
    slope = dist("slope_deg")
    name = table.get("name", f"{material} {slope.nominal:g}deg")
    if not isinstance(name, str) or not name.strip():
        raise ParameterError(f"{where}name = {name!r} must be a non-empty string")
    return CaseSpec(
        closure=_parse_closure(where, table),
        bed=_parse_bed(where, table["bed"]) if "bed" in table else None,
        name=name, material=material, members=members, slope_deg=slope, lock=lock,
        lock_first=dist(first), lock_second=dist(second),
        chute_length=dist("chute_length") if "chute_length" in table else Fixed(CHUTE_LENGTH),
        delta_deg=dist("delta_deg") if "delta_deg" in table else
        table_distribution(mat.delta_deg, mat.delta_uncertainty_deg),
        phi_deg=dist("phi_deg") if "phi_deg" in table else
        table_distribution(mat.phi_deg, mat.phi_uncertainty_deg))


# --------------------------------------------------------------------------- sampling


def member_uniforms(seed: int, members) -> np.ndarray:
    """Uniforms in the open interval (0, 1), shape (member, N_UNIFORMS), one stream per member."""
    members = np.asarray(members, dtype=np.int64).reshape(-1)
    u = np.empty((members.size, N_UNIFORMS))
    for row, k in enumerate(members):
        u[row] = np.random.default_rng([seed, int(k)]).random(N_UNIFORMS)
    return u + 2.0 ** -54  # random() is in [0, 1); the inverse CDFs need (0, 1)


@dataclass(frozen=True)
class Samples:
    """Every member's dimensional inputs, arrays of shape (member,) (SI units, degrees).

    ``K``: Earth-pressure coefficient (eq. 2.11 with delta capped at phi, or fixed);
    ``eps``: the real cube root of eps^3 (eq. 2.10), negative where delta < slope.
    """

    member: np.ndarray
    case_index: np.ndarray
    slope_deg: np.ndarray
    lock_length: np.ndarray
    lock_height: np.ndarray
    area: np.ndarray
    aspect_ratio: np.ndarray
    chute_length: np.ndarray
    delta_deg: np.ndarray
    phi_deg: np.ndarray
    K: np.ndarray
    eps: np.ndarray
    variant: np.ndarray = None  # variant index, shape (member,)
    closure: dict = None  # EnsembleSpec.closure_inputs name -> (member,) (NaN: not used by the member)

    FIELDS = ("case_index", "slope_deg", "lock_length", "lock_height", "area", "aspect_ratio",
              "chute_length", "delta_deg", "phi_deg", "K", "eps")

    @property
    def n_members(self) -> int:
        return int(self.member.size)

    def member_parameters(self, t_max=None) -> MemberParameters:
        return MemberParameters.from_dimensional(self.slope_deg, self.lock_length, self.lock_height,
                                                 self.delta_deg, self.chute_length, self.K, t_max=t_max)


# Allowed range of each sampled input: (low, high, low_open, high_open, unit).
PHYSICAL_RANGES = {
    "slope_deg": (0.0, 90.0, False, True, "degrees"),
    "lock_length": (0.0, None, True, True, "m"), "lock_height": (0.0, None, True, True, "m"),
    "area": (0.0, None, True, True, "m^2"), "aspect_ratio": (0.0, None, True, True, ""),
    "chute_length": (0.0, None, True, True, "m"),
    "delta_deg": (0.0, 90.0, True, True, "degrees"), "phi_deg": (0.0, 90.0, True, True, "degrees"),
}


def _check_samples(case: CaseSpec, key: str, values: np.ndarray) -> None:
    low, high, low_open, high_open, unit = PHYSICAL_RANGES[key]
    bad = ~np.isfinite(values)
    if low is not None:
        bad |= values <= low if low_open else values < low
    if high is not None:
        bad |= values >= high if high_open else values > high
    if np.any(bad):
        allowed = (f"{'(' if low_open else '['}{low:g}, {'inf' if high is None else f'{high:g}'}"
                   f"{')' if high_open else ']'} {unit}").strip()
        raise ParameterError(
            f"case {case.name!r}: {key} gives {int(bad.sum())} of {values.size} sampled values outside "
            f"{allowed} (e.g. {values[bad][0]:g}); narrow it or use truncnormal/lognormal")


def sample_members(spec: EnsembleSpec, members=None) -> Samples:
    """Inputs of the given global member indices (default: all), the same whatever the subset."""
    members = np.arange(spec.n_members) if members is None else np.asarray(members, dtype=np.int64)
    if members.size and (members.min() < 0 or members.max() >= spec.n_members):
        raise ParameterError(f"member index outside [0, {spec.n_members})")
    u = member_uniforms(spec.seed, members)
    case_index = spec.case_of(members)
    out = {k: np.empty(members.size) for k in PHYSICAL_RANGES}
    for c, case in enumerate(spec.cases):
        rows = case_index == c
        if not np.any(rows):
            continue
        for key, dist in case.distributions().items():
            values = np.asarray(dist.ppf(u[rows, COLUMNS[key]]), dtype=float)
            _check_samples(case, key, values)
            out[key][rows] = values
        with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
            if case.lock == "lengths":
                out["area"][rows] = out["lock_length"][rows] * out["lock_height"][rows]
                out["aspect_ratio"][rows] = out["lock_height"][rows] / out["lock_length"][rows]
            else:
                x0 = np.sqrt(out["area"][rows] / out["aspect_ratio"][rows])
                out["lock_length"][rows] = x0
                out["lock_height"][rows] = out["aspect_ratio"][rows] * x0
        for key in ("lock_length", "lock_height", "area", "aspect_ratio"):  # derived ones too
            _check_samples(case, key, out[key][rows])
        short = out["chute_length"][rows] <= out["lock_length"][rows]
        if np.any(short):
            raise ParameterError(
                f"case {case.name!r}: chute_length is not longer than lock_length for {int(short.sum())} "
                f"of {int(rows.sum())} members (e.g. chute {out['chute_length'][rows][short][0]:g} m, "
                f"lock {out['lock_length'][rows][short][0]:g} m)")
    nm = spec.numerics
    K = np.asarray(earth_pressure_coefficient(out["phi_deg"], out["delta_deg"], nm.K_mode, nm.K,
                                              warn=False), dtype=float) * np.ones(members.size)
    eps3 = eps_cubed(out["lock_length"], out["lock_height"], out["delta_deg"], out["slope_deg"], K)
    variant = spec.variant_of(members)
    closure = _sample_closure(spec, u, case_index, variant)
    return Samples(member=members, case_index=case_index, K=K, eps=np.cbrt(eps3), variant=variant,
                   closure=closure, **out)


def _sample_closure(spec: EnsembleSpec, u: np.ndarray, case_index, variant) -> dict[str, np.ndarray]:
    """The closure and bed inputs (spec.closure_inputs), NaN where a member does not use one."""
    names = spec.closure_inputs
    out = {k: np.full(u.shape[0], np.nan) for k in names}
    bed_names = {v[0]: k for k, v in BED_INPUTS.items()}
    for c, case in enumerate(spec.cases):
        for j, var in enumerate(spec.variants):
            rows = (case_index == c) & (variant == j)
            if not np.any(rows):
                continue
            for name in names:
                if name in bed_names:
                    dist = None if case.bed is None else case.bed.inputs.get(bed_names[name])
                else:
                    dist = spec.closure_distribution(case, var, name)
                if dist is None:
                    continue
                values = np.asarray(dist.ppf(u[rows, COLUMNS[name]]), dtype=float)
                _check_closure_samples(case, var, name, values)
                out[name][rows] = values
    return out


def _check_closure_samples(case: CaseSpec, variant: VariantSpec, name: str, values) -> None:
    if name in CLOSURE_INPUTS:
        ci = CLOSURE_INPUTS[name]
        low, high, low_open, unit = ci.low, ci.high, ci.low_open, ci.units
    else:
        key = name[len("bed_"):]
        low, high, low_open = BED_RANGES[key]
        unit = BED_INPUTS[key][1]
    bad = ~np.isfinite(values) | (values <= low if low_open else values < low)
    if high is not None:
        bad |= values >= high
    if np.any(bad):
        allowed = f"{'(' if low_open else '['}{low:g}, {'inf' if high is None else f'{high:g}'})"
        where = f"case {case.name!r}" + (f", variant {variant.name!r}" if variant is not DEFAULT_VARIANT else "")
        raise ParameterError(f"{where}: {name} gives {int(bad.sum())} of {values.size} sampled values "
                             f"outside {allowed} {unit} (e.g. {values[bad][0]:g}); narrow it or use "
                             "truncnormal/lognormal")


def friction_warnings(spec: EnsembleSpec, samples: Samples) -> list[str]:
    """One line per case whose samples have delta <= slope (no arrest on the slope: those members
    slide off the chute, status left_chute) or delta > phi (eq. 2.11 has no real K: delta is
    capped at phi inside K). Those members are run and stored like any other."""
    lines = []
    for c, case in enumerate(spec.cases):
        rows = samples.case_index == c
        n = int(rows.sum())
        if n == 0:
            continue
        slides = int(np.count_nonzero(samples.delta_deg[rows] <= samples.slope_deg[rows]))
        if slides:
            lines.append(f"case {case.name!r}: delta_deg <= slope_deg for {slides} of {n} members "
                         f"({100 * slides / n:.3g}%): they do not arrest on the slope and are stored "
                         "with status left_chute")
        capped = int(np.count_nonzero(samples.delta_deg[rows] > samples.phi_deg[rows]))
        if capped and spec.numerics.K_mode != "fixed":
            lines.append(f"case {case.name!r}: delta_deg > phi_deg for {capped} of {n} members "
                         f"({100 * capped / n:.3g}%): eq. 2.11 has no real K there; K uses delta = phi "
                         "(K = 2 sec^2 phi - 1) and eps the sampled delta")
    return lines


# --------------------------------------------------------------------------- solver inputs


@dataclass(frozen=True)
class SolveInputs:
    """What ``solve`` needs for a set of members of one variant and one bed covariance."""

    members: MemberParameters
    rheology: Rheology
    closure: ClosureParameters | None
    bed: BedFriction | None

    def kwargs(self) -> dict:
        """The closure keyword arguments of ``solve`` (none for the paper's model, so an
        ensemble without closures runs exactly as before)."""
        out = {}
        if self.rheology != Rheology():
            out["rheology"] = self.rheology
        if self.closure is not None:
            out["closure"] = self.closure
        if self.bed is not None:
            out["bed"] = self.bed
        return out


def solve_group_keys(spec: EnsembleSpec, inputs: dict) -> np.ndarray:
    """Per member, the key (variant * (covariances + 1) + bed covariance code + 1, 0: no bed)
    of the solve that runs it: one solve shares one Rheology and one field covariance."""
    case = np.asarray(inputs["case_index"], dtype=np.int64)
    variant = np.asarray(inputs["variant"], dtype=np.int64) if "variant" in inputs else np.zeros_like(case)
    codes = np.array([0 if c.bed is None else FIELD_COVARIANCE_CODES[c.bed.covariance] + 1
                      for c in spec.cases], dtype=np.int64)
    return variant * (len(FIELD_COVARIANCE_CODES) + 1) + codes[case]


def solve_inputs(spec: EnsembleSpec, inputs: dict, member_index, t_max=None) -> SolveInputs:
    """MemberParameters, Rheology, ClosureParameters and BedFriction of members that share one
    solve key (:func:`solve_group_keys`), from their stored inputs (``inputs``: name -> (member,)
    arrays as read from the store) and global indices. ``t_max``: Numerics.t_max."""
    keys = solve_group_keys(spec, inputs)
    if keys.size and np.any(keys != keys[0]):
        raise ParameterError("solve_inputs: members of different variants or bed covariances")
    case = np.asarray(inputs["case_index"], dtype=np.int64)
    j = int(inputs["variant"][0]) if "variant" in inputs and case.size else 0
    variant = spec.variants[j]
    law = variant.rheology.law
    theta, x0, h0 = inputs["slope_deg"], inputs["lock_length"], inputs["lock_height"]
    delta, K = inputs["delta_deg"], inputs["K"]
    base = delta  # the angle of friction_term: tan(mu_s) for mu(I), tan(delta_1) for h_stop laws
    if law == "mu_i":
        base = delta + inputs["mu_s_deg"]
    elif law in _RATE_LAWS:
        base = delta + inputs["delta_1_deg"]
    members = MemberParameters.from_dimensional(theta, x0, h0, base, inputs["chute_length"], K, t_max=t_max)
    if variant.t_max_factor != 1.0:
        members = MemberParameters(members.gravity_term, members.friction_term, members.domain_length,
                                   members.t_max * variant.t_max_factor)
    S = ClosureParameters.friction_scale(x0, h0, K)
    closure = None
    if law == "static_dynamic":
        closure = ClosureParameters.static_dynamic(S, delta, delta + inputs["delta_static_deg"])
    elif law == "mu_i":
        closure = ClosureParameters.mu_i(S, inputs["diameter_um"] * 1e-6 / h0, K, theta, mu_s_deg=base,
                                         mu_2_deg=base + inputs["mu_2_deg"], I0=inputs["inertial_number_0"])
    elif law in _RATE_LAWS:
        hyst = law == "hysteresis"
        closure = ClosureParameters.pouliquen(
            S, inputs["diameter_um"] * 1e-6 / h0, K, delta_1_deg=base, delta_2_deg=base + inputs["delta_2_deg"],
            beta=inputs["flow_rule_beta"], A=inputs["stop_length_factor"],
            delta_3_deg=base + inputs["delta_3_deg"] if hyst else None,
            kappa=inputs["hysteresis_exponent"] if hyst else EDWARDS_KAPPA)
    if "collapse_factor" in inputs:
        factor = np.nan_to_num(inputs["collapse_factor"], nan=0.0)
        if np.any(factor > 0):
            times = collapse_time_free_fall(inputs["aspect_ratio"], K, theta, factor)
            closure = (closure or ClosureParameters(n_members=case.size)).with_collapse_time(times)
    bed = None
    covariance = spec.cases[int(case[0])].bed.covariance if case.size and spec.cases[int(case[0])].bed else None
    if covariance is not None:
        T = x0 / np.sqrt(K * GRAVITY * np.cos(np.radians(theta)) * h0)  # the time unit [s]
        slips = {}
        if "bed_slip_rate" in inputs:  # NaN (a case without slips): no events
            none = ~np.isfinite(inputs["bed_slip_rate"])
            pick = lambda name, scale, idle: np.where(none, idle, inputs[name] * scale)  # noqa: E731
            slips = dict(slip_rate=pick("bed_slip_rate", T * x0, 0.0), slip_size=pick("bed_slip_size", 1 / x0, 0.1),
                         slip_duration=pick("bed_slip_duration", 1 / T, 1.0),
                         slip_drop_deg=pick("bed_slip_drop_deg", 1.0, 0.0),
                         slip_window=pick("bed_slip_window", 1 / T, 0.0))
        bed = BedFriction(std_deg=inputs["bed_std_deg"], length=inputs["bed_length"] / x0,
                          delta_mean_deg=base, scale=S, covariance=covariance, seed=int(spec.seed),
                          member_index=np.asarray(member_index, dtype=np.int64), **slips)
    return SolveInputs(members=members, rheology=variant.rheology, closure=closure, bed=bed)
