"""Results of a solve: ``SolveResult`` and ``Snapshots``, the diagnostics computed on the host
from the final state (wall depth, runouts, deposit maxima) and ``assemble_result``, which
reads a solver's device state into a SolveResult."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .contract import json_float
from .parameters import Scales
from .state import layer_mass
from .status import Reason, Status


@dataclass
class SolveResult:
    """Per-member results in dimensionless units (lengths / x0, depths / h0, the paper's time).

    Arrays have shape (member,) except ``deposit`` (member, cell), the final
    depth profile (NaN beyond a member's chute end), on cell centres ``x``.

    * ``h_inf``: depth at the back wall x = 0 (see :func:`wall_depth`);
    * ``runout``: far edge of the last cell deeper than ``runout_threshold``;
    * ``runout_mass99``: position that holds 99% of the mass in the chute;
    * ``t_wall_arrest``: the time the back-wall cell came to rest for the last time: inside
      the last step that changed its depth or velocity, where that step's friction stopped a
      decelerating cell (q continued at the step before's rate to 0), else that step's end
      (NaN if no step changed it);
    * ``t_stop``: time the whole layer came to rest (NaN if it did not);
    * ``t_bulk_stop``: the end of the last step in which some cell's discharge |q| exceeded
      ``Numerics.stop_discharge`` (0 if none did; NaN where ``t_stop`` is): grid-converged
      where ``t_stop`` is not, a rate law's deposit creeping to rest (docs/calibration.md);
    * ``mass_error``: (mass in chute + mass out - supplied) / supplied, supplied = the
      initial mass plus what an inflow boundary brought;
    * ``mass_left``: fraction of the supplied mass that passed the open ends (the chute end,
      an open back).

    Refailure fields (``Rheology.track_refailure``; NaN where the event did not happen):

    * ``refailure_count``: events in which a deposited region (at rest for at least
      ``refailure_min_rest`` after moving) moved again after the front's first arrest, the
      paper's refailures; ``t_refailure``, ``x_refailure`` and the extent describe the first;
    * ``surge_count``: such events before the front's first arrest (tail material pausing
      during the primary slump), counted apart;
    * ``runout_first_arrest``: far edge of the front cell (the last cell deeper than
      ``runout_threshold``) the first time it stayed the same for ``refailure_min_rest``
      with no wet cell (h > h_dry) at or beyond it moving, or when the whole layer
      arrested; NaN if neither happened (e.g. a film still draining off the chute end at
      the time limit);
    * ``t_first_arrest``: the start of that rest;
    * ``runout_extension``: ``runout`` - ``runout_first_arrest``, whole cells. Positive:
      material from upslope or a remobilised front pushed the front on. Once the front
      and everything beyond it are at rest no mass crosses its downslope face until
      something there moves, so a negative value means the front moved again and spread
      into cells thinner than the threshold (it thinned; it did not retreat).
    """

    eps3: np.ndarray
    h_inf: np.ndarray
    runout: np.ndarray
    runout_mass99: np.ndarray
    t_wall_arrest: np.ndarray
    t_stop: np.ndarray
    mass_error: np.ndarray
    mass_left: np.ndarray
    steps: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    x: np.ndarray
    deposit: np.ndarray
    precision: str
    device: str
    runout_threshold: float = field(default=1e-3)
    geometry: str = "planar"
    snapshots: "Snapshots | None" = None
    # closures (see rheology.py) and refailure detection; arrays of shape (member,)
    friction_law: str = "coulomb"
    shape_factor: float = 1.0
    refailure_count: np.ndarray | None = None  # refailures: events after the front's first arrest
    surge_count: np.ndarray | None = None  # such events before it
    t_refailure: np.ndarray | None = None  # start of the first refailure
    x_refailure: np.ndarray | None = None  # where it started (centre of its first remobilised cell)
    refailure_x_min: np.ndarray | None = None  # upslope edge of the remobilised cells
    refailure_x_max: np.ndarray | None = None  # their downslope edge
    t_refailure_end: np.ndarray | None = None  # end of the last refailure
    runout_first_arrest: np.ndarray | None = None  # far edge of the front cell at its first arrest
    t_first_arrest: np.ndarray | None = None  # start of that rest
    runout_extension: np.ndarray | None = None  # runout - runout_first_arrest
    deposit_peak_x: np.ndarray | None = None  # x of the deposit's largest interior rise (NaN: none)
    deposit_peak_rise: np.ndarray | None = None  # that rise (deposit_interior_maximum)
    t_bulk_stop: np.ndarray | None = None  # end of the last step with |q| > stop_discharge somewhere

    REFAILURE_FIELDS = ("refailure_count", "surge_count", "t_refailure", "x_refailure",
                        "refailure_x_min", "refailure_x_max", "t_refailure_end", "runout_first_arrest",
                        "t_first_arrest", "runout_extension", "deposit_peak_x", "deposit_peak_rise")

    @property
    def refailed(self) -> np.ndarray:
        """Did the member refail at least once, shape (member,) bool."""
        return np.asarray(self.refailure_count) > 0

    @property
    def refailure_distance_downslope(self) -> np.ndarray:
        """How far downslope of its start the remobilised region reached (NaN: no refailure)."""
        return self.refailure_x_max - self.x_refailure

    @property
    def refailure_distance_upslope(self) -> np.ndarray:
        """How far upslope of its start the remobilised region reached (retrogression)."""
        return self.x_refailure - self.refailure_x_min

    @property
    def refailure_speed(self) -> np.ndarray:
        """Mean speed of the remobilised region's spread, (x_max - x_min) / duration."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return (self.refailure_x_max - self.refailure_x_min) / (self.t_refailure_end - self.t_refailure)

    @property
    def eps(self) -> np.ndarray:
        return np.cbrt(self.eps3)

    def _t_bulk_stop(self) -> np.ndarray:
        """``t_bulk_stop``, or NaN for every member of a result built without it."""
        return np.full(self.n_members, np.nan) if self.t_bulk_stop is None else np.asarray(self.t_bulk_stop)

    @property
    def n_members(self) -> int:
        return int(self.h_inf.size)

    def status_names(self) -> list[str]:
        return [Status(s).name.lower() for s in self.status]

    def reason_names(self) -> list[str]:
        return [Reason(r).name.lower() for r in self.reason]

    def records(self, scales: list[Scales] | None = None, include_deposit: bool = True) -> list[dict]:
        """One dict per member; SI units when ``scales`` (one per member) is given."""
        out = []
        for k in range(self.n_members):
            length = depth = time = 1.0
            if scales is not None:
                s = scales[k]
                length, depth, time = float(s.length), float(s.depth), float(s.time)
            wet = np.isfinite(self.deposit[k])
            rec = {
                "eps": float(self.eps[k]),
                "h_inf": float(self.h_inf[k]) * depth,
                "runout": float(self.runout[k]) * length,
                "runout_mass99": float(self.runout_mass99[k]) * length,
                "t_wall_arrest": json_float(self.t_wall_arrest[k] * time),
                "t_stop": json_float(self.t_stop[k] * time),
                "t_bulk_stop": json_float(self._t_bulk_stop()[k] * time),
                "mass_error": float(self.mass_error[k]),
                "mass_left": float(self.mass_left[k]),
                "steps": int(self.steps[k]),
                "status": Status(self.status[k]).name.lower(),
                "reason": Reason(self.reason[k]).name.lower(),
            }
            if include_deposit:
                rec["deposit"] = {"x": (self.x[wet] * length).tolist(),
                                  "h": (self.deposit[k][wet] * depth).tolist()}
            out.append(rec)
        return out


@dataclass
class Snapshots:
    """Profiles at requested times (dimensionless). ``h``, ``u``: (member, time, cell),
    NaN beyond a member's chute and at times it did not reach (limit or failure);
    ``front``: threshold front (same threshold as ``runout``), ``tip``: far edge of the
    wetted region (h > h_dry); both (member, time)."""

    times: np.ndarray
    x: np.ndarray
    h: np.ndarray
    u: np.ndarray
    front: np.ndarray
    tip: np.ndarray

    def records(self, k: int, length: float = 1.0, depth: float = 1.0, velocity: float = 1.0,
                time: float = 1.0) -> list[dict]:
        out = []
        for j, t in enumerate(self.times):
            inside = np.isfinite(self.h[k, j])
            out.append({"t": float(t) * time,
                        "x": (self.x[inside] * length).tolist(),
                        "h": (self.h[k, j][inside] * depth).tolist(),
                        "u": (self.u[k, j][inside] * velocity).tolist(),
                        "front": json_float(self.front[k, j] * length),
                        "tip": json_float(self.tip[k, j] * length)})
        return out



def wall_depth(h: np.ndarray, wall_moved: np.ndarray, geometry: str = "planar") -> np.ndarray:
    """Depth at x = 0, shape (member,): extrapolated from the two wall cells where the wall
    material moved (the deposit is smooth there: linear in x against a wall, even in r on
    the axis); the cell value where it never moved (the edge of the moving region may sit
    one cell away: a kink)."""
    if geometry == "planar":
        extrapolated = 1.5 * h[:, 0] - 0.5 * h[:, 1]
    else:
        extrapolated = (9.0 * h[:, 0] - h[:, 1]) / 8.0  # h = a + b r^2 through both cells
    return np.where(wall_moved, np.maximum(extrapolated, 0.0), h[:, 0])


def deposit_interior_maximum(h: np.ndarray, x: np.ndarray, tolerance: float):
    """Interior maxima of deposits h (member, cell): the rise of each cell above the lowest
    depth upslope of it, max_i (h_i - min_{j<=i} h_j). A monotonically decreasing deposit
    has rise 0. Returns (x of the largest rise, NaN where it is <= tolerance; the rise)."""
    rise = h - np.minimum.accumulate(h, axis=1)
    best = np.argmax(rise, axis=1)
    top = rise[np.arange(h.shape[0]), best]
    return np.where(top > tolerance, x[best], np.nan), top


def threshold_runout(h: np.ndarray, dx: float, threshold: float) -> np.ndarray:
    """Far edge of the last cell deeper than ``threshold``, shape (member,)."""
    deep = h > threshold
    last = h.shape[1] - 1 - np.argmax(deep[:, ::-1], axis=1)
    return np.where(deep.any(axis=1), (last + 1) * dx, 0.0)


def mass_quantile_position(h: np.ndarray, dx: float, fraction: float) -> np.ndarray:
    """Position x with the given fraction of each member's mass in [0, x] (linear within a cell)."""
    cumulative = np.cumsum(h, axis=1) * dx
    target = fraction * cumulative[:, -1]
    out = np.empty(h.shape[0])
    for k in range(h.shape[0]):
        j = int(np.searchsorted(cumulative[k], target[k]))
        j = min(j, h.shape[1] - 1)
        before = cumulative[k, j - 1] if j > 0 else 0.0
        cell_mass = h[k, j] * dx
        frac = (target[k] - before) / cell_mass if cell_mass > 0 else 0.0
        out[k] = (j + frac) * dx
    return out



# --------------------------------------------------------------------------- from a solver's state


def _host(array, rows: slice | None, copy: bool = True) -> np.ndarray:
    """A device array (its members ``rows``, or all) on the host; ``copy=False`` where the
    caller converts it anyway (on the CPU device it is otherwise a view of the solver's)."""
    a = (array if rows is None else array[rows]).numpy()
    return a.copy() if copy else a


def assemble_result(solver, rows: slice | None = None) -> SolveResult:
    """The SolveResult of a SlumpSolver's current device state (one copy to the host) for
    the members ``rows`` (a slice; None: every member). Every diagnostic is computed member
    by member, so a slice's result is bitwise that slice of the whole one's."""
    ms, num = solver.member_state, solver.numerics
    rows = slice(0, solver.members.n_members) if rows is None else rows
    dx = num.dx
    h = _host(solver.h, rows, copy=False).astype(np.float64)
    status = _host(ms.status, rows)
    reason = _host(ms.reason, rows)
    mass_out = _host(ms.mass_out, rows)
    # the mass the chute was given: the initial layer's and what an inflow has brought since
    supplied = solver.lock_mass[rows] + _host(ms.mass_inflow, rows)
    inside = np.arange(h.shape[1])[None, :] < solver.n_cells[rows, None]
    h_inside = np.where(inside, h, 0.0)
    mass_in_chute = layer_mass(h_inside, solver.cell_volume, dx)
    mass_left = mass_out / supplied
    partly = (status == Status.ARRESTED) & (mass_left > 1e-9)
    status[partly] = Status.LEFT_CHUTE
    # a member whose rest was only diagnosed (no_mass_moving) keeps that reason visible
    reason[partly & (reason == Reason.NONE)] = Reason.PART_OF_MASS_LEFT
    t_wall_arrest = _host(ms.t_wall_arrest, rows)
    wall_moved = np.isfinite(t_wall_arrest) | (_host(ms.wall_moving, rows) == 1)
    runout = threshold_runout(h_inside, dx, num.runout_threshold)
    t_stop = _host(ms.t_stop, rows)
    return SolveResult(
        eps3=solver.members.eps3[rows].copy(),
        h_inf=wall_depth(h, wall_moved, num.geometry),
        runout=runout,
        runout_mass99=mass_quantile_position(h_inside * solver.cell_volume, dx, 0.99),
        t_wall_arrest=t_wall_arrest,
        t_stop=t_stop,
        t_bulk_stop=np.where(np.isfinite(t_stop), _host(ms.t_bulk_stop, rows), np.nan),
        mass_error=(mass_in_chute + mass_out - supplied) / supplied,
        mass_left=mass_left,
        steps=_host(ms.step, rows),
        status=status,
        reason=reason,
        x=solver.x.copy(),
        deposit=np.where(inside, h, np.nan),
        precision=num.precision,
        device=solver.device,
        runout_threshold=num.runout_threshold,
        geometry=num.geometry,
        snapshots=assemble_snapshots(solver, status, h, inside, rows),
        friction_law=solver.rheology.law,
        shape_factor=float(solver.rheology.shape_factor),
        **refailure_results(ms, dx, solver.x, num.runout_threshold, runout, h_inside, rows),
    )


def refailure_results(ms, dx: float, x: np.ndarray, threshold: float, runout: np.ndarray,
                      h_inside: np.ndarray, rows: slice | None = None) -> dict:
    """Refailure events, the front's first arrest and interior maxima of the deposit, from the
    member struct ``ms`` (SolveResult's refailure fields; of the members ``rows``, or all)."""
    count = _host(ms.refailure_count, rows)
    refailed = count > 0
    start = _host(ms.refailure_start_cell, rows)
    lo, hi = _host(ms.refailure_min_cell, rows), _host(ms.refailure_max_cell, rows)
    front = _host(ms.front_arrest_cell, rows)
    first = np.where(front >= 0, (front + 1) * dx, np.nan)
    peak_x, peak_rise = deposit_interior_maximum(h_inside, x, threshold)
    return dict(
        refailure_count=count,
        surge_count=_host(ms.surge_count, rows),
        t_refailure=_host(ms.t_refailure, rows),
        x_refailure=np.where(refailed, (start + 0.5) * dx, np.nan),
        refailure_x_min=np.where(refailed, lo * dx, np.nan),
        refailure_x_max=np.where(refailed, (hi + 1) * dx, np.nan),
        t_refailure_end=_host(ms.t_refailure_end, rows),
        runout_first_arrest=first,
        t_first_arrest=_host(ms.t_front_arrest, rows),
        runout_extension=runout - first,
        deposit_peak_x=peak_x,
        deposit_peak_rise=peak_rise,
    )


def assemble_snapshots(solver, status, h_final, inside, rows: slice | None = None) -> "Snapshots | None":
    """The solver's snapshot buffers as Snapshots (None without snapshot times), of the
    members ``rows`` (or all; ``status``, ``h_final`` and ``inside`` are theirs)."""
    times = solver.snapshot_times
    if times.size == 0:
        return None
    h = _host(solver.snapshot_h, rows, copy=False).astype(np.float64)
    q = _host(solver.snapshot_q, rows, copy=False).astype(np.float64)
    # a member that arrested before a snapshot time is at rest there: its final state
    arrested = np.isin(status, (Status.ARRESTED, Status.LEFT_CHUTE))
    missing = np.isnan(h[:, :, 0]) & arrested[:, None]
    h = np.where(missing[:, :, None], h_final[:, None, :], h)
    q = np.where(missing[:, :, None], 0.0, q)
    h = np.where(inside[:, None, :], h, np.nan)
    h_dry = solver.numerics.dry_depth
    u = np.where(h > h_dry, q / np.where(h > h_dry, h, 1.0), 0.0)
    u = np.where(np.isnan(h), np.nan, u)
    dx = solver.numerics.dx
    flat = np.nan_to_num(h).reshape(-1, h.shape[2])
    front = threshold_runout(flat, dx, solver.numerics.runout_threshold).reshape(h.shape[:2])
    tip = threshold_runout(flat, dx, h_dry).reshape(h.shape[:2])
    unknown = np.isnan(h[:, :, 0])
    return Snapshots(times=times.copy(), x=solver.x.copy(), h=h, u=u,
                     front=np.where(unknown, np.nan, front), tip=np.where(unknown, np.nan, tip))
