"""Physical parameters of a slump and the dimensionless numbers the solver uses.

Everything here is plain NumPy and frozen dataclasses: materials (Table I of
Hogg), the Earth-pressure coefficient K (eq. 2.11), the friction number
eps^3 (eq. 2.10), the scales between SI and the paper's dimensionless units,
and the per-member table of dimensionless inputs that the solver consumes.

Dimensionless units (paper, Sec. II A): lengths / x0, depths / h0,
velocities / (K g cos(theta) h0)^(1/2), times / (x0 / (K g cos(theta) h0)^(1/2)).
In these units the momentum source is ``gravity_term - friction_term sgn(u)``
with ``gravity_term = x0 tan(theta) / (K h0)`` and
``friction_term = x0 tan(delta) / (K h0)``; their difference is eps^3.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from .boundaries import Boundaries
from .errors import ParameterError
from .materials import MATERIALS, Material, get_material  # noqa: F401 (Table I, core/materials.py)

log = logging.getLogger(__name__)

GRAVITY = 9.81  # m s^-2
CHUTE_LENGTH = 3.0  # m, the experiments' chute (Sec. III A)

EarthPressureMode = Literal["active", "passive", "fixed"]
Precision = Literal["float32", "float64"]
KernelShape = Literal["auto", "member", "lanes", "cell", "cell_split"]
Geometry = Literal["planar", "axisymmetric"]



def check_range(name: str, value, low: float | None = None, high: float | None = None,
                *, low_open: bool = True, high_open: bool = True, unit: str = "") -> None:
    """Raise ParameterError unless every element of ``value`` is finite and inside the range."""
    arr = np.asarray(value, dtype=float)
    lo_txt = "-inf" if low is None else f"{low:g}"
    hi_txt = "inf" if high is None else f"{high:g}"
    allowed = f"{'(' if low_open else '['}{lo_txt}, {hi_txt}{')' if high_open else ']'}{(' ' + unit) if unit else ''}"
    bad = ~np.isfinite(arr)
    if low is not None:
        bad |= (arr <= low) if low_open else (arr < low)
    if high is not None:
        bad |= (arr >= high) if high_open else (arr > high)
    if np.any(bad):
        first = arr.reshape(-1)[np.argmax(bad.reshape(-1))]
        raise ParameterError(f"{name} = {first:g} is outside the allowed range {allowed}")


# --------------------------------------------------------------------------- K and eps


def earth_pressure_coefficient(phi_deg, delta_deg, mode: EarthPressureMode = "active",
                               K_fixed: float | None = None, *, warn: bool = True):
    """Earth-pressure coefficient K of eq. 2.11 (Savage & Hutter), vectorised.

    ``mode="active"`` (du/dx > 0, the paper's choice) or ``"passive"``
    (du/dx < 0); ``mode="fixed"`` returns ``K_fixed`` (e.g. 1, isotropic).

    Eq. 2.11 has no real value for delta > phi (Table I's PVC powder): the bed
    is then rougher than the material is strong, and failure happens inside the
    grains. Convention used here: delta is capped at phi *inside eq. 2.11 only*
    (K = 2 sec^2 phi - 1, where active and passive values meet), with a logged
    warning; eps still uses the measured delta. Never returns NaN.
    """
    if mode == "fixed":
        if K_fixed is None:
            raise ParameterError("K = None: mode 'fixed' needs a value in (0, inf)")
        check_range("K", K_fixed, 0.0, None)
        return np.broadcast_to(np.asarray(K_fixed, dtype=float), np.broadcast(phi_deg, delta_deg).shape)[()]
    if mode not in ("active", "passive"):
        raise ParameterError(f"K mode = {mode!r} is unknown; allowed: active, passive, fixed")
    check_range("phi_deg", phi_deg, 0.0, 90.0, unit="degrees")
    check_range("delta_deg", delta_deg, 0.0, 90.0, unit="degrees")
    phi = np.radians(np.asarray(phi_deg, dtype=float))
    delta = np.radians(np.asarray(delta_deg, dtype=float))
    capped = delta > phi
    if warn and np.any(capped):
        log.warning("delta > phi for %d value(s): eq. 2.11 has no real K there; "
                    "using delta = phi inside K (K = 2 sec^2 phi - 1)", int(np.count_nonzero(capped)))
    delta = np.minimum(delta, phi)
    root = np.sqrt(np.maximum(1.0 - np.cos(phi) ** 2 / np.cos(delta) ** 2, 0.0))
    sign = 1.0 if mode == "active" else -1.0
    K = 2.0 / np.cos(phi) ** 2 * (1.0 - sign * root) - 1.0
    return K[()] if isinstance(K, np.ndarray) else K


def eps_cubed(lock_length, lock_height, delta_deg, slope_deg, K):
    """eps^3 = x0 (tan delta - tan theta) / (K h0), eq. 2.10 (vectorised)."""
    return (np.asarray(lock_length) * (np.tan(np.radians(delta_deg)) - np.tan(np.radians(slope_deg)))
            / (np.asarray(K) * np.asarray(lock_height)))


# --------------------------------------------------------------------------- one dimensional case


@dataclass(frozen=True)
class SlumpCase:
    """A dimensional slump: slope, lock, chute and friction angles (SI units, degrees).

    Build it with :meth:`from_material` to take angles from Table I. The
    validation runs on construction; ``require_arrest`` (default) refuses
    delta <= theta, for which a layer on an unbounded slope never stops.
    """

    slope_deg: float
    lock_length: float  # x0 [m]
    lock_height: float  # h0 [m]
    delta_deg: float
    phi_deg: float
    chute_length: float = CHUTE_LENGTH  # [m], measured from the back wall
    K_mode: EarthPressureMode = "active"
    K_value: float | None = None
    material: str | None = None
    require_arrest: bool = True

    def __post_init__(self):
        check_range("slope_deg", self.slope_deg, 0.0, 90.0, low_open=False, unit="degrees")
        check_range("lock_length", self.lock_length, 0.0, None, unit="m")
        check_range("lock_height", self.lock_height, 0.0, None, unit="m")
        check_range("delta_deg", self.delta_deg, 0.0, 90.0, unit="degrees")
        check_range("phi_deg", self.phi_deg, 0.0, 90.0, unit="degrees")
        check_range("chute_length", self.chute_length, self.lock_length, None,
                    unit=f"m (longer than lock_length = {self.lock_length:g} m)")
        if self.require_arrest and self.delta_deg <= self.slope_deg:
            raise ParameterError(
                f"delta_deg = {self.delta_deg:g} must exceed slope_deg = {self.slope_deg:g}: "
                "with delta <= theta the layer never arrests on an unbounded slope")
        _ = self.K  # validates the K mode and value

    @classmethod
    def from_material(cls, material: str, slope_deg: float, *, lock_length: float | None = None,
                      lock_height: float | None = None, area: float | None = None,
                      aspect_ratio: float | None = None, delta_deg: float | None = None,
                      phi_deg: float | None = None, **kwargs) -> "SlumpCase":
        """Case for a Table I material; the lock is (x0, h0) or (area per unit width, a = h0/x0)."""
        mat = get_material(material)
        x0, h0 = lock_from(lock_length, lock_height, area, aspect_ratio)
        return cls(slope_deg=slope_deg, lock_length=x0, lock_height=h0,
                   delta_deg=mat.delta_deg if delta_deg is None else delta_deg,
                   phi_deg=mat.phi_deg if phi_deg is None else phi_deg,
                   material=material, **kwargs)

    @cached_property
    def K(self) -> float:
        """Eq. 2.11 (or the fixed value), computed once: its delta > phi warning is logged once."""
        return float(earth_pressure_coefficient(self.phi_deg, self.delta_deg, self.K_mode, self.K_value))

    @property
    def eps3(self) -> float:
        return float(eps_cubed(self.lock_length, self.lock_height, self.delta_deg, self.slope_deg, self.K))

    @property
    def eps(self) -> float:
        return float(np.cbrt(self.eps3))

    @property
    def scales(self) -> "Scales":
        return Scales.of(self.lock_length, self.lock_height, self.K, self.slope_deg)

    @property
    def gravity_term(self) -> float:
        return self.lock_length * math.tan(math.radians(self.slope_deg)) / (self.K * self.lock_height)

    @property
    def friction_term(self) -> float:
        return self.lock_length * math.tan(math.radians(self.delta_deg)) / (self.K * self.lock_height)


def lock_from(lock_length=None, lock_height=None, area=None, aspect_ratio=None) -> tuple[float, float]:
    """(x0, h0) from either the two lengths or area = x0 h0 and a = h0 / x0."""
    if lock_length is not None and lock_height is not None and area is None and aspect_ratio is None:
        return float(lock_length), float(lock_height)
    if area is not None and aspect_ratio is not None and lock_length is None and lock_height is None:
        check_range("area", area, 0.0, None, unit="m^2")
        check_range("aspect_ratio", aspect_ratio, 0.0, None)
        x0 = math.sqrt(area / aspect_ratio)
        return x0, aspect_ratio * x0
    raise ParameterError("lock: give lock_length and lock_height, or area and aspect_ratio (not both)")


@dataclass(frozen=True)
class Scales:
    """Dimensional scales: length x0 [m], depth h0 [m], velocity [m/s], time [s]."""

    length: float
    depth: float
    velocity: float
    time: float

    @classmethod
    def of(cls, x0, h0, K, slope_deg) -> "Scales":
        velocity = np.sqrt(np.asarray(K) * GRAVITY * np.cos(np.radians(slope_deg)) * np.asarray(h0))
        return cls(x0, h0, velocity, np.asarray(x0) / velocity)


# --------------------------------------------------------------------------- numerics


# Bounds of Numerics.start_refinement and start_cells (the refined start's grid and duration).
MAX_START_REFINEMENT = 64
MAX_START_CELLS = 1000.0

# Generalized minmod parameter of the reconstruction (physics.limited_slope); see Numerics.
DEFAULT_LIMITER_THETA = 1.3


@dataclass(frozen=True)
class Numerics:
    """Numerical choices shared by every member of a solve.

    Thresholds are in dimensionless units (depths relative to h0).
    ``h_dry`` None picks 1e-6 for float32 and 1e-10 for float64: below it a
    cell's velocity is taken as zero (its mass is kept, so mass is still
    conserved to round-off). ``runout_threshold``: the runout is the far edge
    of the last cell deeper than this (relative to h0). ``stop_discharge``: t_bulk_stop is
    the end of the last step in which some cell's discharge |q| = h |u| exceeded this
    (relative to h0 (K g cos(theta) h0)^(1/2)); 0: the last step with any motion.
    """

    cells_per_lock: int = 100
    cfl: float = 0.45
    precision: Precision = "float64"
    h_dry: float | None = None
    runout_threshold: float = 1e-3
    # 1e-3, the runout's fraction of the lock's depth applied to its discharge scale: 1/300 of the
    # dam break's discharge 8/27 at the gate (docs/calibration.md, "A grid-converged stop time")
    stop_discharge: float = 1e-3
    max_steps: int = 5_000_000
    t_max: float | None = None  # None: per-member limit from eps (see default_t_max)
    steps_per_sync: int = 256
    kernel_shape: KernelShape = "auto"
    velocity_blowup: float = 1e6
    geometry: Geometry = "planar"  # "axisymmetric": radial slump over a horizontal plane (2.21)
    # Generalized minmod limiter parameter (physics.limited_slope): 1 is minmod; 1.3 halves
    # minmod's error at the rarefaction's kink (docs/numerics.md); allowed: [1, 2) (h >= 0
    # needs theta <= 2; 2 itself, monotonized central, is left out: physics.limited_slope).
    limiter_theta: float = DEFAULT_LIMITER_THETA
    # Causality at resting/moving faces (kernels/causality.py): a resting cell feels a moving
    # neighbour's face as before it moved until that motion has crossed the neighbour. False:
    # it feels the face at once (the scheme before issue 24's item 3b, whose failure fronts can
    # outrun the characteristic; docs/numerics.md).
    causality: bool = True
    # What lies behind x = 0 and beyond the chute end (core/boundaries.py); the default is the
    # paper's chute: a wall at the back, an open end.
    boundaries: Boundaries = Boundaries()
    # The refined start of a lock release (core/refined_start.py, docs/numerics.md "The dry
    # tip"): the release is stepped on start_refinement x cells_per_lock cells up to
    # t0 = start_cells * dx and its h, q averaged onto the grid, which then goes on from t0.
    # 1: no refined start (the solver as before, bit for bit).
    start_refinement: int = 1
    start_cells: float = 10.0

    def __post_init__(self):
        if not isinstance(self.cells_per_lock, (int, np.integer)):
            raise ParameterError(f"cells_per_lock = {self.cells_per_lock!r} must be an integer in [4, 100000]")
        check_range("cells_per_lock", self.cells_per_lock, 4, 100_000, low_open=False, high_open=False)
        # Second-order MUSCL with Heun is positivity preserving for CFL <= 1/2.
        check_range("cfl", self.cfl, 0.0, 0.5, high_open=False)
        if self.precision not in ("float32", "float64"):
            raise ParameterError(f"precision = {self.precision!r} is unknown; allowed: float32, float64")
        if self.kernel_shape not in ("auto", "member", "lanes", "cell", "cell_split"):
            raise ParameterError(f"kernel_shape = {self.kernel_shape!r} is unknown; "
                                 "allowed: auto, member, lanes, cell, cell_split")
        if self.geometry not in ("planar", "axisymmetric"):
            raise ParameterError(f"geometry = {self.geometry!r} is unknown; allowed: planar, axisymmetric")
        check_range("runout_threshold", self.runout_threshold, 0.0, 1.0)
        check_range("stop_discharge", self.stop_discharge, 0.0, 1.0, low_open=False)
        check_range("max_steps", self.max_steps, 0, None)
        check_range("steps_per_sync", self.steps_per_sync, 0, None)
        if self.t_max is not None:
            check_range("t_max", self.t_max, 0.0, None)
        if self.h_dry is not None:
            check_range("h_dry", self.h_dry, 0.0, 1e-2)
        check_range("limiter_theta", self.limiter_theta, 1.0, 2.0, low_open=False)
        if not isinstance(self.causality, (bool, np.bool_)):
            raise ParameterError(f"causality = {self.causality!r} must be True or False")
        if not isinstance(self.boundaries, Boundaries):
            raise ParameterError(f"boundaries = {self.boundaries!r} must be a Boundaries "
                                 "(slumpwarp.core.boundaries)")
        self.boundaries.check_geometry(self.geometry)
        if (isinstance(self.start_refinement, (bool, np.bool_))
                or not isinstance(self.start_refinement, (int, np.integer))):
            raise ParameterError(f"start_refinement = {self.start_refinement!r} must be an integer "
                                 f"in [1, {MAX_START_REFINEMENT}]")
        check_range("start_refinement", self.start_refinement, 1, MAX_START_REFINEMENT,
                    low_open=False, high_open=False)
        check_range("start_cells", self.start_cells, 0.0, MAX_START_CELLS, high_open=False,
                    unit="cells (t0 = start_cells dx)")
        if self.start_refinement > 1 and self.start_refinement * self.cells_per_lock > 100_000:
            raise ParameterError(f"start_refinement * cells_per_lock = "
                                 f"{self.start_refinement * self.cells_per_lock} is outside the "
                                 "allowed range [4, 100000] (the refined start's grid)")

    @property
    def t_start(self) -> float:
        """t0 of the refined start, start_cells * dx (dimensionless; 0 without one)."""
        return self.start_cells * self.dx if self.start_refinement > 1 else 0.0

    @property
    def dx(self) -> float:
        return 1.0 / self.cells_per_lock

    @property
    def dry_depth(self) -> float:
        if self.h_dry is not None:
            return self.h_dry
        return 1e-6 if self.precision == "float32" else 1e-10


def default_t_max(eps3) -> np.ndarray:
    """Generous time limit (dimensionless): several times the front's arrest time 2/eps^3
    and the back wall's 1.278/eps^2, so a limit hit means something is wrong."""
    eps3 = np.asarray(eps3, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = 5.0 * (2.0 / eps3 + 1.3 / np.cbrt(eps3) ** 2) + 20.0
    return np.where(eps3 > 0, t, 1e4)


# --------------------------------------------------------------------------- per-member table


@dataclass(frozen=True)
class MemberParameters:
    """Dimensionless inputs of each member, each an array of shape (member,).

    gravity_term: x0 tan(theta) / (K h0); friction_term: x0 tan(delta) / (K h0);
    domain_length: chute length / x0 (the outlet is an open end: material passing
    it has left); t_max: time limit. The momentum source is
    gravity_term - friction_term sgn(u) (set-valued at u = 0).
    """

    gravity_term: np.ndarray
    friction_term: np.ndarray
    domain_length: np.ndarray
    t_max: np.ndarray
    eps3: np.ndarray = field(init=False)

    def __post_init__(self):
        arrays = [np.atleast_1d(np.asarray(a, dtype=float)) for a in
                  (self.gravity_term, self.friction_term, self.domain_length, self.t_max)]
        n = max(a.size for a in arrays)
        arrays = [np.broadcast_to(a, (n,)).copy() for a in arrays]
        for name, a in zip(("gravity_term", "friction_term", "domain_length", "t_max"), arrays):
            object.__setattr__(self, name, a)
        check_range("gravity_term", self.gravity_term, 0.0, None, low_open=False)
        check_range("friction_term", self.friction_term, 0.0, None, low_open=False)
        check_range("domain_length", self.domain_length, 1.0, None, low_open=False, unit="lock lengths")
        check_range("t_max", self.t_max, 0.0, None)
        object.__setattr__(self, "eps3", self.friction_term - self.gravity_term)

    @property
    def n_members(self) -> int:
        return int(self.gravity_term.size)

    def subset(self, index) -> "MemberParameters":
        return MemberParameters(self.gravity_term[index], self.friction_term[index],
                                self.domain_length[index], self.t_max[index])

    @classmethod
    def from_eps(cls, eps, domain_length=None, t_max=None) -> "MemberParameters":
        """The dimensionless problem (2.8-2.9) on a horizontal-bed equivalent: friction eps^3,
        no slope term. The domain holds the exact runout 1 + 2/eps^3 with a 10% margin."""
        eps = np.atleast_1d(np.asarray(eps, dtype=float))
        check_range("eps", eps, 0.0, None)
        eps3 = eps ** 3
        if domain_length is None:
            domain_length = 1.1 * (1.0 + 2.0 / eps3) + 0.5
        return cls(np.zeros_like(eps), eps3, domain_length,
                   default_t_max(eps3) if t_max is None else t_max)

    @classmethod
    def from_aspect_parameter(cls, A, domain_length=None, t_max=None) -> "MemberParameters":
        """Axisymmetric slumps over a horizontal plane (eq. 2.21): friction 1/A with
        A = K h0 / (x0 tan delta), no slope. The default domain holds 1 + 2A, the runout
        of the front's characteristic without the (retarding) spreading term."""
        A = np.atleast_1d(np.asarray(A, dtype=float))
        check_range("A", A, 0.0, None)
        if domain_length is None:
            domain_length = 1.05 * (1.0 + 2.0 * A) + 0.5
        return cls(np.zeros_like(A), 1.0 / A, domain_length,
                   default_t_max(1.0 / A) if t_max is None else t_max)

    @classmethod
    def from_cases(cls, cases: list[SlumpCase], t_max=None) -> "MemberParameters":
        return cls.from_dimensional(
            slope_deg=[c.slope_deg for c in cases], lock_length=[c.lock_length for c in cases],
            lock_height=[c.lock_height for c in cases], delta_deg=[c.delta_deg for c in cases],
            chute_length=[c.chute_length for c in cases], K=[c.K for c in cases], t_max=t_max)

    @classmethod
    def from_dimensional(cls, slope_deg, lock_length, lock_height, delta_deg, chute_length, K,
                         t_max=None) -> "MemberParameters":
        """Vectorised over members (SI units, degrees). delta <= theta is allowed here: such a
        member accelerates down the chute and is reported as left_chute, not refused."""
        slope_deg, lock_length, lock_height, delta_deg, chute_length, K = (
            np.atleast_1d(np.asarray(a, dtype=float))
            for a in (slope_deg, lock_length, lock_height, delta_deg, chute_length, K))
        check_range("slope_deg", slope_deg, 0.0, 90.0, low_open=False, unit="degrees")
        check_range("delta_deg", delta_deg, 0.0, 90.0, unit="degrees")
        check_range("lock_length", lock_length, 0.0, None, unit="m")
        check_range("lock_height", lock_height, 0.0, None, unit="m")
        check_range("K", K, 0.0, None)
        check_range("chute_length / lock_length", chute_length / lock_length, 1.0, None, low_open=False)
        G = lock_length * np.tan(np.radians(slope_deg)) / (K * lock_height)
        F = lock_length * np.tan(np.radians(delta_deg)) / (K * lock_height)
        return cls(G, F, chute_length / lock_length, default_t_max(F - G) if t_max is None else t_max)
