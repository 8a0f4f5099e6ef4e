"""Seeded sampling of an ensemble's members.

Reproducibility: member k (its global index in the ensemble) draws its inputs
from its own stream ``np.random.default_rng([seed, k])``: ``N_UNIFORMS``
uniforms in (0, 1), one column per uncertain input (see ``COLUMNS``), mapped
through each distribution's inverse CDF. Batch size, batch order and worker
count therefore never change a member's inputs, and changing one input's
distribution leaves the other inputs' draws alone.

The file format is documented in docs/ensembles.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.initial_states import build_layer, check_within_chute, grid_cells
from ..core.parameters import GRAVITY, MemberParameters, ParameterError, earth_pressure_coefficient, eps_cubed
from ..core.rheology import (FIELD_COVARIANCE_CODES, BedFriction, ClosureParameters, Rheology,
                             collapse_time_free_fall)
from ..core.viscosity import gray_edwards_viscosity, viscosity_scale
from .bed_spec import BED_INPUTS, BED_RANGES, DEFAULT_SMALLEST_SCALE_GRAINS
from .closure_spec import _RATE_LAWS, CLOSURE_INPUTS
from .columns import COLUMNS, N_UNIFORMS
from .spec import CaseSpec, EnsembleSpec
from .variant_spec import DEFAULT_VARIANT, VariantSpec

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
    # each member's nu in lock units as the solver takes it (0: inviscid variant); None when no
    # variant is viscous (EnsembleSpec.is_viscous), see member_viscosities
    viscosity: np.ndarray = None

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
        if not case.is_lock_release:  # checked here, before a batch runs: no batch fails on it
            cells = spec.numerics.numerics.cells_per_lock
            ends = grid_cells(out["chute_length"][rows] / out["lock_length"][rows], cells) / cells
            try:
                check_within_chute(case.initial, float(ends.min()))
            except ParameterError as err:
                raise ParameterError(f"case {case.name!r}: initial.{err} (the shortest sampled chute "
                                     "in lock lengths)") from None
    nm = spec.numerics
    K = np.asarray(earth_pressure_coefficient(out["phi_deg"], out["delta_deg"], nm.K_mode, nm.K,
                                              warn=False), dtype=float) * np.ones(members.size)
    eps3 = eps_cubed(out["lock_length"], out["lock_height"], out["delta_deg"], out["slope_deg"], K)
    variant = spec.variant_of(members)
    closure = _sample_closure(spec, u, case_index, variant)
    samples = Samples(member=members, case_index=case_index, K=K, eps=np.cbrt(eps3), variant=variant,
                      closure=closure, **out)
    return replace(samples, viscosity=member_viscosities(spec, samples))


def member_viscosity(variant: VariantSpec, inputs: dict) -> np.ndarray | None:
    """Each member's nu in lock units for the variant's viscosity closure (ViscositySpec), from
    its inputs (name -> (member,) arrays, as solve_inputs reads them); None without one."""
    form = variant.viscosity.form
    if form == "none":
        return None
    theta, x0, K = inputs["slope_deg"], inputs["lock_length"], inputs["K"]
    if form == "constant":
        return variant.viscosity.nu * viscosity_scale(x0, K, theta)
    delta_1 = inputs["delta_deg"] + inputs["delta_1_deg"]  # the h_stop law's base angle
    return gray_edwards_viscosity(x0, K, theta, delta_1, delta_1 + inputs["delta_2_deg"],
                                  inputs["flow_rule_beta"],
                                  inputs["stop_length_factor"] * inputs["diameter_um"] * 1e-6)


def member_viscosities(spec: EnsembleSpec, samples: Samples) -> np.ndarray | None:
    """Every member's nu in lock units, shape (member,): :func:`member_viscosity` of its
    variant from its sampled inputs (what solve_inputs gives the solver from the stored
    inputs), 0 for members of an inviscid variant; None when no variant is viscous. Refuses,
    before anything runs, a gray_edwards variant whose members' sampled angles give nu < 0
    (slope below delta_1) or lie outside its range, naming the case and the variant."""
    if not spec.is_viscous:
        return None
    nu = np.zeros(samples.n_members)
    for j, var in enumerate(spec.variants):
        if var.viscosity.form == "none":
            continue
        for c, case in enumerate(spec.cases):
            rows = (samples.case_index == c) & (samples.variant == j)
            if not np.any(rows):
                continue
            inputs = {name: getattr(samples, name)[rows] for name in ("slope_deg", "lock_length", "K",
                                                                       "delta_deg")}
            inputs.update({name: values[rows] for name, values in samples.closure.items()})
            try:
                nu[rows] = member_viscosity(var, inputs)
            except ParameterError as err:
                raise ParameterError(f"case {case.name!r}, variant {var.name!r}: {err}") from None
    return nu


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
    initial: dict | None = None  # initial_depth, initial_discharge, initial_deposit; None: the lock

    def kwargs(self) -> dict:
        """The closure and initial-state keyword arguments of ``solve`` (none for the paper's
        model released from the lock, so such an ensemble runs exactly as before)."""
        out = dict(self.initial or {})
        if self.rheology != Rheology():
            out["rheology"] = self.rheology
        if self.closure is not None:
            out["closure"] = self.closure
        if self.bed is not None:
            out["bed"] = self.bed
        return out


def solve_group_keys(spec: EnsembleSpec, inputs: dict) -> np.ndarray:
    """Per member, the key 2 (variant * (covariances + 1) + bed covariance code + 1, 0: no
    bed) + (1 if its case starts from another state than the lock) of the solve that runs it:
    one solve shares one Rheology and one field covariance, and members released from the
    lock are solved from the solver's own lock (a collapse source may feed it)."""
    case = np.asarray(inputs["case_index"], dtype=np.int64)
    variant = np.asarray(inputs["variant"], dtype=np.int64) if "variant" in inputs else np.zeros_like(case)
    codes = np.array([0 if c.bed is None else FIELD_COVARIANCE_CODES[c.bed.covariance] + 1
                      for c in spec.cases], dtype=np.int64)
    other_start = np.array([not c.is_lock_release for c in spec.cases], dtype=np.int64)
    return 2 * (variant * (len(FIELD_COVARIANCE_CODES) + 1) + codes[case]) + other_start[case]


def initial_arguments(spec: EnsembleSpec, case: np.ndarray, members: MemberParameters) -> dict | None:
    """The solver's initial_depth, initial_discharge and initial_deposit for members of cases
    ``case`` (their case indices) that do not start from the lock, each built from its case's
    description on its own grid; None where every member starts from the lock."""
    if all(spec.cases[int(c)].is_lock_release for c in np.unique(case)):
        return None
    cells_per_lock = spec.numerics.numerics.cells_per_lock
    n_cells = grid_cells(members.domain_length, cells_per_lock)
    n_max = int(n_cells.max())
    h = np.zeros((case.size, n_max))
    q = np.zeros((case.size, n_max))
    deposit = np.zeros(case.size, dtype=bool)
    for c in np.unique(case):
        rows = np.flatnonzero(case == c)
        initial = spec.cases[int(c)].initial
        try:
            h[rows], q[rows] = build_layer(initial, n_cells[rows], cells_per_lock, n_max)
        except ParameterError as err:
            raise ParameterError(f"case {spec.cases[int(c)].name!r}: initial.{err}") from None
        deposit[rows] = initial.at_rest
    return {"initial_depth": h, "initial_discharge": q, "initial_deposit": deposit}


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
    elif law == "hysteresis":
        closure = ClosureParameters.hysteresis(
            S, inputs["diameter_um"] * 1e-6 / h0, K, delta_1_deg=base, delta_3_deg=base + inputs["delta_3_deg"],
            delta_2_deg=base + inputs["delta_2_deg"], beta=inputs["flow_rule_beta"],
            gamma=inputs["flow_rule_offset"], transition_froude=inputs["transition_froude"],
            A=inputs["stop_length_factor"], kappa=inputs["hysteresis_exponent"])
    elif law in _RATE_LAWS:
        closure = ClosureParameters.pouliquen(
            S, inputs["diameter_um"] * 1e-6 / h0, K, delta_1_deg=base, delta_2_deg=base + inputs["delta_2_deg"],
            beta=inputs["flow_rule_beta"], A=inputs["stop_length_factor"])
    nu = member_viscosity(variant, inputs)
    if nu is not None:
        closure = (closure or ClosureParameters(n_members=case.size)).with_viscosity(nu)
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
        smallest = np.array([spec.cases[c].bed.smallest_scale_m(spec.cases[c].material) for c in case])
        short = smallest > inputs["bed_length"] * (1 + 1e-12)
        if np.any(short):
            k = int(np.argmax(short))
            c = spec.cases[int(case[k])]
            raise ParameterError(f"case {c.name!r}: bed.smallest_scale = {smallest[k]:g} m exceeds the sampled "
                                 f"correlation length bed.length = {inputs['bed_length'][k]:g} m; allowed range "
                                 f"(0, length]: set bed.smallest_scale (default {DEFAULT_SMALLEST_SCALE_GRAINS:g} "
                                 "grain diameters) or lengthen bed.length")
        bed = BedFriction(std_deg=inputs["bed_std_deg"], length=inputs["bed_length"] / x0,
                          smallest_scale=smallest / x0,
                          delta_mean_deg=base, scale=S, covariance=covariance, seed=int(spec.seed),
                          member_index=np.asarray(member_index, dtype=np.int64), **slips)
    return SolveInputs(members=members, rheology=variant.rheology, closure=closure, bed=bed,
                       initial=initial_arguments(spec, case, members))
