"""Ensemble specifications (``ensembles/*.toml``): parsing and validation.

    spec = load_spec("ensembles/quickstart.toml")     # validated, frozen
    samples = sample_members(spec)                    # (ensemble.sampling) every member's inputs
    samples.member_parameters()                       # -> MemberParameters for the solver

The closure, bed and variant tables are parsed in ``closure_spec``, ``bed_spec`` and
``variant_spec``; how members draw their inputs is in ``sampling``. The file format is
documented in docs/ensembles.md.
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from ..core.boundaries import from_table as boundaries_from_table
from ..core.initial_states import InitialCondition, LockRelease
from ..core.initial_states import from_table as _initial_from_table
from ..core.parameters import CHUTE_LENGTH, MATERIALS, EarthPressureMode, Numerics, ParameterError
from .bed_spec import BED_INPUTS, BED_SLIP_KEYS, BedSpec, _parse_bed
from .closure_spec import CLOSURE_INPUTS, _check_closure_placement, _parse_closure
from .columns import COLUMNS
from .distributions import Distribution, Fixed, parse_distribution, table_distribution
from .distributions import check_keys as _check_keys
from .distributions import integer as _integer
from .distributions import number as _number
from .distributions import suggest as _suggest
from .variant_spec import DEFAULT_VARIANT, VariantSpec, _parse_variants

# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class CaseSpec:
    """One experimental configuration; ``members`` realizations of its uncertain inputs.

    The lock is given either as (lock_length x0 [m], lock_height h0 [m]) or as
    (area = x0 h0 per unit width [m^2], aspect_ratio a = h0/x0); ``lock`` says which.
    ``initial``: the initial state (core.initial_states), in lock units x0, h0: the lock
    released from rest (the default), a uniform layer or a profile. x0 and h0 stay the
    units of every result either way.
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
    initial: InitialCondition = LockRelease()

    @property
    def is_lock_release(self) -> bool:
        """Does the case start from the lock (what the paper's theory describes)?"""
        return isinstance(self.initial, LockRelease)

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
    # where relative profile files (case initial.file) are found: the ensemble file's folder
    base_dir: str | None = field(default=None, compare=False)

    @property
    def lock_releases_only(self) -> bool:
        """Does every case start from the lock (so the paper's theory applies to all, on the
        default boundaries)?"""
        return all(c.is_lock_release for c in self.cases)

    @property
    def boundaries(self):
        """The chute's boundaries (core.boundaries.Boundaries), the same for every member."""
        return self.numerics.numerics.boundaries

    @property
    def n_variants(self) -> int:
        return len(self.variants)

    @property
    def is_viscous(self) -> bool:
        """Does a variant have a viscosity closure (its solves hold the viscous step's rows, and
        the store holds each member's nu, ``viscosity``)?"""
        return any(v.viscosity.form != "none" for v in self.variants)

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
             "aspect_ratio", "chute_length", "delta_deg", "phi_deg", "bed", "initial") + tuple(CLOSURE_INPUTS)
NUMERICS_KEYS = ("cells_per_lock", "cfl", "precision", "K_mode", "K", "runout_threshold", "h_dry",
                 "max_steps", "t_max", "steps_per_sync", "kernel_shape", "boundaries", "causality",
                 "start_refinement", "start_cells", "stop_discharge")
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
    return parse_spec(text, source=str(path), base_dir=path.resolve().parent)


def parse_spec(text: str, source: str = "<string>", base_dir: str | Path | None = None) -> EnsembleSpec:
    """Validate an ensemble file's text; every problem is a one-line ParameterError.
    ``base_dir``: where relative profile files (``initial.file``) are (default: the working
    directory)."""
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
    base = None if base_dir is None else Path(base_dir)
    cases = tuple(_parse_case(i, {**defaults, **c} if isinstance(c, dict) else c, base)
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
    _check_initial_collapse(cases, variants)
    if any(c.bed is not None for c in cases) and seed >= 2**31:
        raise ParameterError(f"seed = {seed} must be below 2^31 when a case has a bed table "
                             "(the bed fields are drawn from it on the device)")
    spec = EnsembleSpec(name=name, seed=seed, batch_size=batch_size, cases=cases, numerics=numerics,
                        store_deposit=store_deposit, description=description, text=text,
                        snapshots=snapshots, variants=variants, has_variants=has_variants,
                        base_dir=None if base is None else str(base))
    if "members" in doc:
        total = _integer("members", doc["members"], 1)
        if total != spec.n_members:
            raise ParameterError(f"members = {total} differs from the sum over cases ({spec.n_members})")
    return spec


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
                 "precision": "string", "kernel_shape": "string", "K_mode": "string", "K": "number",
                 "boundaries": "table", "causality": "boolean",
                 "start_refinement": "integer", "start_cells": "number", "stop_discharge": "number"}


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
        elif kind == "string" and not isinstance(value, str):
            raise ParameterError(f"numerics.{key} = {value!r} must be a string")
        elif kind == "boolean" and not isinstance(value, bool):
            raise ParameterError(f"numerics.{key} = {value!r} must be true or false")
    kwargs = {k: v for k, v in table.items() if k not in ("K_mode", "K")}
    if "boundaries" in table:  # one set for the whole ensemble: every solve shares its kernels' codes
        kwargs["boundaries"] = boundaries_from_table(table["boundaries"], "numerics.boundaries.")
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


def _check_initial_collapse(cases, variants) -> None:
    """collapse_factor models the lock's collapse: refused for a case with another initial state."""
    in_variants = any("collapse_factor" in v.closure for v in variants)
    for i, c in enumerate(cases):
        if not c.is_lock_release and (in_variants or "collapse_factor" in c.closure):
            raise ParameterError(f"case[{i}].collapse_factor models the collapse of the lock; case "
                                 f"{c.name!r} starts from initial.kind = {c.initial.kind!r}: leave one out")


def _parse_case(index: int, table, base_dir: Path | None = None) -> CaseSpec:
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
        initial=_initial_from_table(table["initial"], f"{where}initial.", base_dir) if "initial" in table
        else LockRelease(),
        name=name, material=material, members=members, slope_deg=slope, lock=lock,
        lock_first=dist(first), lock_second=dist(second),
        chute_length=dist("chute_length") if "chute_length" in table else Fixed(CHUTE_LENGTH),
        delta_deg=dist("delta_deg") if "delta_deg" in table else
        table_distribution(mat.delta_deg, mat.delta_uncertainty_deg),
        phi_deg=dist("phi_deg") if "phi_deg" in table else
        table_distribution(mat.phi_deg, mat.phi_uncertainty_deg))


def spec_differences(old: EnsembleSpec, new: EnsembleSpec) -> list[str]:
    """What makes two ensemble specs different ensembles: ``[]`` when they parse to the same
    spec (an edit of comments, spacing, key order, or a value written another way), else the
    dotted keys of the files whose values differ (``seed``, ``case[1].slope_deg.std``; a
    difference only in the parsed spec, such as a default made explicit elsewhere, is named
    by its spec field). ``batch_size = "auto"`` is compared as written."""
    from dataclasses import fields, replace

    if replace(old, text="") == replace(new, text=""):
        return []
    keys = _toml_differences(tomllib.loads(old.text), tomllib.loads(new.text), "")
    if keys:
        return keys
    return [f.name for f in fields(EnsembleSpec)
            if f.name != "text" and getattr(old, f.name) != getattr(new, f.name)]


def _toml_differences(a, b, where: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in list(a) + [k for k in b if k not in a]:
            sub = f"{where}.{key}" if where else key
            if key not in a or key not in b:
                out.append(sub)
            else:
                out += _toml_differences(a[key], b[key], sub)
        return out
    if isinstance(a, list) and isinstance(b, list) and a and all(isinstance(t, dict) for t in a + b):
        out = [f"{where}[{i}]" for i in range(min(len(a), len(b)), max(len(a), len(b)))]
        return [d for i in range(min(len(a), len(b))) for d in _toml_differences(a[i], b[i], f"{where}[{i}]")] + out
    return [] if a == b else [where]
