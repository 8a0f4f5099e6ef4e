"""The boundaries of a member's chute: what lies behind the back x = 0 and beyond the end x = L.

    Numerics(boundaries=Boundaries())                                  # wall, open: the default
    Numerics(boundaries=Boundaries(left="periodic", right="periodic"))  # a periodic layer
    Numerics(boundaries=Boundaries(left="inflow", inflow_depth=0.2, inflow_velocity=1.0,
                                   inflow_until=3.0))                   # a steady inflow, shut off

Left (x = 0): ``wall`` (reflecting, the default: the lock's back wall), ``open`` (material
may leave, none comes in), ``periodic`` (the end's cells lie behind it) or ``inflow`` (a
prescribed state of depth ``inflow_depth`` [h0] and velocity ``inflow_velocity`` >= 0 feeds
the chute until ``inflow_until`` (None: for ever), then a wall). Right (x = L): ``open`` (the default: what
passes it has left), ``wall`` or ``periodic`` (periodic on both sides, or on neither).

The boundaries are shared by every member of a solve (the kernels read them from
StepConstants), and so are the inflow's values: an inflow is a property of the experiment
being set up, like the geometry, not an uncertain input sampled per member; an ensemble that
wants several inflows runs several solves.

Bad input is a ParameterError naming the parameter and its allowed values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .errors import ParameterError

LeftBoundary = Literal["wall", "open", "periodic", "inflow"]
RightBoundary = Literal["open", "wall", "periodic"]
LEFT_BOUNDARIES = ("wall", "open", "periodic", "inflow")
RIGHT_BOUNDARIES = ("open", "wall", "periodic")

#: the kernels' codes of each kind of boundary (StepConstants.left_boundary, right_boundary)
BOUNDARY_CODES = {"wall": 0, "open": 1, "periodic": 2, "inflow": 3}


@dataclass(frozen=True)
class Boundaries:
    """The left (x = 0) and right (x = L) boundaries and the inflow's state (dimensionless:
    depth in h0, velocity in the velocity scale, time in the paper's unit). The inflow values
    are used only with ``left = "inflow"``; ``inflow_until`` None keeps it on for ever (None
    rather than inf, so that the description stays plain JSON)."""

    left: LeftBoundary = "wall"
    right: RightBoundary = "open"
    inflow_depth: float = 0.0
    inflow_velocity: float = 0.0
    inflow_until: float | None = None

    def __post_init__(self):
        if self.left not in LEFT_BOUNDARIES:
            raise ParameterError(f"boundaries.left = {self.left!r} is unknown; allowed: "
                                 f"{', '.join(LEFT_BOUNDARIES)}")
        if self.right not in RIGHT_BOUNDARIES:
            raise ParameterError(f"boundaries.right = {self.right!r} is unknown; allowed: "
                                 f"{', '.join(RIGHT_BOUNDARIES)}")
        if (self.left == "periodic") != (self.right == "periodic"):
            side, other = ("left", "right") if self.left == "periodic" else ("right", "left")
            raise ParameterError(f"boundaries.{side} = 'periodic' needs boundaries.{other} = 'periodic' "
                                 f"too (is {getattr(self, other)!r}): a periodic chute wraps its end "
                                 "onto its back")
        for name in ("inflow_depth", "inflow_velocity", "inflow_until"):
            value = getattr(self, name)
            if value is None and name == "inflow_until":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"boundaries.{name} = {value!r} must be a number")
            value = float(value)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"boundaries.{name} = {value:g} is outside the allowed range [0, inf)"
                                     + (" (leave it out: never shut off)" if name == "inflow_until" else ""))
            object.__setattr__(self, name, value)
        if self.left != "inflow" and (self.inflow_depth or self.inflow_velocity
                                      or self.inflow_until is not None):
            raise ParameterError(f"boundaries.inflow_depth, inflow_velocity and inflow_until apply only "
                                 f"with boundaries.left = 'inflow' (is {self.left!r})")

    @property
    def is_default(self) -> bool:
        """A wall at the back and an open end: the paper's chute."""
        return self == Boundaries()

    @property
    def periodic(self) -> bool:
        return self.left == "periodic"

    @property
    def inflow_discharge(self) -> float:
        """The inflow's mass flux h_in u_in through x = 0 while it is on."""
        return self.inflow_depth * self.inflow_velocity if self.left == "inflow" else 0.0

    @property
    def inflow_speed(self) -> float:
        """The inflow's CFL speed u_in + sqrt(h_in) while it is on (0 without inflow)."""
        return self.inflow_velocity + math.sqrt(self.inflow_depth) if self.left == "inflow" else 0.0

    @property
    def inflow_end(self) -> float:
        """When the inflow shuts off (inf: never; the kernels' StepConstants.inflow_until)."""
        return math.inf if self.inflow_until is None else self.inflow_until

    def inflow_on(self, t: float) -> bool:
        """Does the inflow feed a step that starts at ``t`` (kernels.boundaries.inflow_on)?"""
        return self.left == "inflow" and t < self.inflow_end * (1.0 - INFLOW_END_TOLERANCE)

    def check_geometry(self, geometry: str) -> None:
        """An axisymmetric slump has its axis at r = 0: only a wall (a symmetry point) there."""
        if geometry == "axisymmetric" and self.left != "wall":
            raise ParameterError(f"boundaries.left = {self.left!r} is not allowed with geometry = "
                                 "'axisymmetric': r = 0 is the axis; allowed: wall")

    def describe(self) -> str:
        """One line naming the boundaries (stored with results, printed by solve)."""
        text = f"left={self.left} right={self.right}"
        if self.left == "inflow":
            text += f" inflow_depth={self.inflow_depth:g} inflow_velocity={self.inflow_velocity:g}"
            if self.inflow_until is not None:
                text += f" inflow_until={self.inflow_until:g}"
        return text


#: a step that starts this close (relative) to inflow_until is no longer fed: the step before
#: it was shortened to end at inflow_until and may stop an ulp short
INFLOW_END_TOLERANCE = 1e-12

BOUNDARY_KEYS = ("left", "right", "inflow_depth", "inflow_velocity", "inflow_until")


def from_table(table, where: str = "boundaries.") -> Boundaries:
    """Boundaries from a TOML/JSON-like table (docs/ensembles.md, ``boundaries``)."""
    if not isinstance(table, dict):
        raise ParameterError(f"{where.rstrip('.')} must be a table {{ left = ..., right = ... }}")
    unknown = [k for k in table if k not in BOUNDARY_KEYS]
    if unknown:
        raise ParameterError(f"unknown key {where}{unknown[0]!r}; allowed: {', '.join(BOUNDARY_KEYS)}")
    try:
        return Boundaries(**table)
    except ParameterError as err:
        text = str(err)
        raise ParameterError(text.replace("boundaries.", where, 1) if where != "boundaries." else text) from None
