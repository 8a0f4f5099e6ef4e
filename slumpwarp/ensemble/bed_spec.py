"""A case's ``bed`` table: the stochastic bed-friction field and slip events (``BedSpec``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.parameters import MATERIALS, ParameterError
from ..core.rheology import FIELD_COVARIANCE_CODES
from .distributions import Fixed, parse_distribution
from .distributions import check_keys as _check_keys
from .distributions import suggest as _suggest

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
# bed.smallest_scale: the spacing of the reference grid the field is drawn on [m], a plain
# number (not sampled; recorded in the stored ensemble text). Default: this many grain
# diameters of the case's material (Table I), e.g. 1.75 mm for ballotini 350 um.
DEFAULT_SMALLEST_SCALE_GRAINS = 5.0
SMALLEST_SCALE_MAX_M = 1.0
BED_SLIP_KEYS = ("slip_rate", "slip_size", "slip_duration", "slip_drop_deg", "slip_window")
BED_RANGES = {"std_deg": (0.0, 30.0, False), "length": (0.0, None, True), "slip_rate": (0.0, None, False),
              "slip_size": (0.0, None, True), "slip_duration": (0.0, None, True),
              "slip_drop_deg": (0.0, 90.0, False), "slip_window": (0.0, None, False)}


@dataclass(frozen=True)
class BedSpec:
    """A case's ``bed`` table: a stochastic bed-friction field delta(x) = delta + sigma xi(x)
    (one field per member, from the ensemble seed and the member's global index) and,
    optionally, slip events. Distributions of the dimensional inputs (m, s, degrees);
    ``smallest_scale`` [m], a plain number: the spacing of the reference grid the field is
    drawn on (None: DEFAULT_SMALLEST_SCALE_GRAINS grain diameters of the case's material)."""

    covariance: str
    inputs: dict  # BED_INPUTS key -> Distribution
    smallest_scale: float | None = None  # m; None: DEFAULT_SMALLEST_SCALE_GRAINS grain diameters

    @property
    def has_slips(self) -> bool:
        return "slip_rate" in self.inputs

    def smallest_scale_m(self, material: str) -> float:
        """The reference-grid spacing [m] for a case of ``material``."""
        if self.smallest_scale is not None:
            return float(self.smallest_scale)
        return DEFAULT_SMALLEST_SCALE_GRAINS * MATERIALS[material].diameter_um * 1e-6


BED_KEYS = ("covariance", "smallest_scale") + tuple(BED_INPUTS)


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
    smallest = table.get("smallest_scale")
    if smallest is not None:
        if isinstance(smallest, bool) or not isinstance(smallest, (int, float)):
            raise ParameterError(f"{where}bed.smallest_scale = {smallest!r} must be a number of metres in "
                                 f"(0, {SMALLEST_SCALE_MAX_M:g}] (not a distribution)")
        smallest = float(smallest)
        if not 0.0 < smallest <= SMALLEST_SCALE_MAX_M:
            raise ParameterError(f"{where}bed.smallest_scale = {smallest:g} is outside the allowed range "
                                 f"(0, {SMALLEST_SCALE_MAX_M:g}] m")
        length = inputs["length"]
        if isinstance(length, Fixed) and smallest > length.value:
            raise ParameterError(f"{where}bed.smallest_scale = {smallest:g} is outside the allowed range "
                                 f"(0, length = {length.value:g}] m (the correlation length)")
    return BedSpec(covariance=covariance, inputs=inputs, smallest_scale=smallest)
