"""A solver's state, built in parts: the initial state on the host (``build_initial_state``)
and the device arrays of the per-member struct, one part per concern (``member_fields``:
parameters, clocks, status, reductions and the closure's parameters; ``bed_fields``;
``refailure_fields``; ``snapshot_fields``), each returned as a dict of struct fields that
``assemble_members`` puts into one ``kernels.Members``; the shared scalars
(``build_step_constants``). ``build_member_struct`` and the ``add_*`` functions are the
same parts applied to a struct in place (the names of the solver's builders before the
parts)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from . import friction_fields, kernels
from .boundaries import BOUNDARY_CODES
from .initial_states import grid_cells, lock_depth
from .parameters import MemberParameters, Numerics, ParameterError
from .rheology import _CLOSURE_FIELDS as CLOSURE_FIELDS
from .rheology import BedFriction, ClosureParameters, Rheology


def _device_array(a, dtype, device: str) -> wp.array:
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)


def _f64(a, device: str) -> wp.array:
    return _device_array(np.asarray(a, dtype=np.float64), wp.float64, device)


def _i32(a, device: str) -> wp.array:
    return _device_array(np.asarray(a, dtype=np.int32), wp.int32, device)


@dataclass
class InitialState:
    """A batch's initial state on the host. ``h0``, ``q0``: depth and discharge, shape
    (member, cell) in the solver's precision (zero over a collapsing lock: its source adds
    the material); ``n_cells``: cells per member, shape (member,); ``x``: cell centres,
    shape (cell,); ``cell_volume``: shape (cell,); ``lock_mass``: each member's initial
    mass (the lock's, collapsing or not), shape (member,); ``wet_end``: last wet cell,
    shape (member,); ``speed0``: max |u| + sqrt(h) at t = 0, shape (member,)."""

    h0: np.ndarray
    q0: np.ndarray
    n_cells: np.ndarray
    x: np.ndarray
    cell_volume: np.ndarray
    lock_mass: np.ndarray
    wet_end: np.ndarray
    speed0: np.ndarray


def build_initial_state(members: MemberParameters, numerics: Numerics, initial_depth=None,
                        initial_discharge=None, collapsing=None) -> InitialState:
    """The dam-break lock (h = 1 on 0 < x < 1) or the given profiles, checked."""
    npdt = np.float32 if numerics.precision == "float32" else np.float64
    n = members.n_members
    collapsing = np.zeros(n, dtype=bool) if collapsing is None else collapsing
    dx = numerics.dx
    n_cells = grid_cells(members.domain_length, numerics.cells_per_lock)
    n_max = int(n_cells.max())
    x = (np.arange(n_max) + 0.5) * dx

    if initial_depth is None:
        h0 = lock_depth(n, n_max, numerics.cells_per_lock, npdt)
    else:
        h0 = np.broadcast_to(np.asarray(initial_depth, dtype=npdt), (n, n_max)).copy()
    q0 = (np.zeros((n, n_max), dtype=npdt) if initial_discharge is None else
          np.broadcast_to(np.asarray(initial_discharge, dtype=npdt), (n, n_max)).copy())
    outside = np.arange(n_max)[None, :] >= n_cells[:, None]
    if np.any(h0[outside] != 0):
        raise ParameterError("initial_depth must be zero beyond each member's chute end")
    if np.any(h0 < 0) or not np.all(np.isfinite(h0)):
        raise ParameterError("initial_depth must be finite and >= 0")
    lock_profile = h0.astype(np.float64)
    if np.any(collapsing):
        h0[collapsing, :] = 0.0  # the collapse source adds the lock's material over t_c
    wet = h0 > numerics.dry_depth
    wet_end = np.where(wet.any(axis=1), n_max - 1 - np.argmax(wet[:, ::-1], axis=1), 0)
    cell_volume = cell_volumes(x, dx, numerics.geometry)
    lock_mass = layer_mass(lock_profile, cell_volume, dx)
    speed0 = (np.abs(np.divide(q0, h0, out=np.zeros_like(q0), where=wet)) + np.sqrt(h0)).max(axis=1)
    return InitialState(h0=h0, q0=q0, n_cells=n_cells, x=x, cell_volume=cell_volume,
                        lock_mass=lock_mass, wet_end=wet_end, speed0=speed0)


def cell_volumes(x: np.ndarray, dx: float, geometry: str) -> np.ndarray:
    """Volume of each cell per unit width (planar) or per radian (axisymmetric), over dx."""
    return np.ones_like(x) if geometry == "planar" else x.copy()


def layer_mass(h: np.ndarray, cell_volume: np.ndarray, dx: float) -> np.ndarray:
    """Mass of each member's layer, shape (member,). A sequential sum, so trailing empty
    cells (the padding of shorter members in a batch) never change the result."""
    return np.cumsum(h * cell_volume, axis=1)[:, -1] * dx


# --------------------------------------------------------------------------- the member struct, in parts


def first_time_step(members: MemberParameters, numerics: Numerics, state: InitialState,
                    collapsing) -> np.ndarray:
    """Each member's first dt: the CFL step of the initial state, not past t_max (and bounded
    by the full lock's speed while a collapse source feeds it; by the inflow's speed, and not
    past the time it shuts off, while an inflow feeds the chute: as next_time_step)."""
    boundaries = numerics.boundaries
    speed0 = state.speed0
    if boundaries.inflow_on(0.0):
        speed0 = np.maximum(speed0, boundaries.inflow_speed)
    with np.errstate(divide="ignore"):
        dt0 = np.minimum(numerics.cfl * numerics.dx / speed0, members.t_max)
    if boundaries.inflow_on(0.0):
        dt0 = np.minimum(dt0, boundaries.inflow_end)
    return np.where(collapsing, np.minimum(dt0, numerics.cfl * numerics.dx / 3.0), dt0)


def member_fields(members: MemberParameters, numerics: Numerics, closure: ClosureParameters,
                  state: InitialState, collapsing, device: str) -> dict:
    """The per-member arrays every kernel reads: parameters, clocks, status, the step's
    reductions and the closure's per-member parameters."""
    f64 = lambda a: _f64(a, device)  # noqa: E731
    i32 = lambda a: _i32(a, device)  # noqa: E731
    n = members.n_members
    q0 = state.q0
    zeros = np.zeros(n)
    wet_end = state.wet_end
    if np.any(collapsing):  # keep the wet region over the lock while it is fed
        wet_end = np.where(collapsing, numerics.cells_per_lock - 1, state.wet_end)
    part = dict(
        gravity_term=f64(members.gravity_term), friction_term=f64(members.friction_term),
        n_cells=i32(state.n_cells), t_max=f64(members.t_max), lock_mass=f64(state.lock_mass),
        t=f64(zeros), dt=f64(first_time_step(members, numerics, state, collapsing)),
        step=i32(zeros), status=i32(zeros), reason=i32(zeros), wet_end=i32(wet_end),
        mass_out=f64(zeros), outflow_step=f64(zeros), outflow_back_step=f64(zeros),
        mass_inflow=f64(zeros),
        was_at_rest=i32(np.all(q0 == 0, axis=1)), rest_since=f64(zeros),
        wall_moving=i32(q0[:, 0] != 0), wall_changed=i32(zeros),
        wall_discharge=f64(q0[:, 0]), wall_discharge_last=f64(q0[:, 0]),
        wall_discharge_rate=f64(zeros), wall_rest_time=f64(np.full(n, np.nan)),
        t_wall_arrest=f64(np.full(n, np.nan)), t_stop=f64(np.full(n, np.nan)),
        t_bulk_stop=f64(zeros),
        depth_changed=i32(zeros), depth_steady_since=f64(zeros),
        speed_next=f64(zeros), q_abs_max=f64(zeros), h_min=f64(zeros), wet_next=i32(zeros),
        moving_since=f64(np.where(q0 != 0, kernels.MOVING_BEFORE_START.value,
                                  kernels.NOT_MOVING.value)),
        start_depth=f64(state.h0), crossing_time=f64(np.zeros(q0.shape)),
        depth_before=f64(np.zeros(q0.shape)))
    part.update({name: f64(getattr(closure, name)) for name in CLOSURE_FIELDS})
    # the viscous step's rows (kernels.viscosity), only where some member has nu > 0
    rows = (n, kernels.VISCOUS_ROWS, q0.shape[1]) if np.any(closure.viscosity > 0) else (n, 1, 1)
    part["viscous_work"] = wp.zeros(rows, dtype=wp.float64, device=device)
    return part


def bed_fields(bed: BedFriction | None, closure: ClosureParameters, members: MemberParameters,
               n_cells: np.ndarray, dx: float, device: str) -> tuple[dict, int]:
    """The bed-friction field, the slip-event table and the time until which a member may not
    stop (collapse, slips); placeholders without a bed. Returns (the part, the slip events
    per member)."""
    n = members.n_members
    if bed is not None:
        field = friction_fields.friction_increment_field(bed, n_cells, dx, device)
    else:
        field = wp.zeros((n, 1), dtype=wp.float64, device=device)
    n_slip = 0
    hold = closure.collapse_time.copy()
    if bed is not None and bed.has_slips:
        table = friction_fields.slip_event_table(bed, members.domain_length)
        n_slip = table.shape[1] // 5
        slips = _f64(table, device)
        ends = table[:, 1::5]
        hold = np.maximum(hold, np.where(np.isfinite(ends), ends, 0.0).max(axis=1))
    else:
        slips = wp.zeros((n, 5), dtype=wp.float64, device=device)
    return dict(friction_field=field, slip_events=slips, hold_until=_f64(hold, device)), n_slip


def refailure_fields(rheology: Rheology, initial_deposit, h0: np.ndarray, h_dry: float,
                     device: str) -> dict:
    """Per-cell rest bookkeeping (only when the rheology tracks refailure) and the per-member
    refailure and front-arrest records. ``initial_deposit``: one bool, or one per member (an
    ensemble's solve may hold cases whose initial layers are and are not resting deposits)."""
    i32 = lambda a: _i32(a, device)  # noqa: E731
    f64 = lambda a: _f64(a, device)  # noqa: E731
    n, n_max = h0.shape
    zeros, none, minus_one = np.zeros(n), np.full(n, kernels.NO_CELL), np.full(n, -1)
    track = int(rheology.track_refailure)
    cell_shape = (n, n_max) if track else (n, 1)
    deposit = np.broadcast_to(np.asarray(initial_deposit, dtype=bool), (n,))
    if track and np.any(deposit):
        cell_state = i32(np.where((h0 > h_dry) & deposit[:, None], kernels.CELL_DEPOSITED,
                                  kernels.CELL_UNTOUCHED))
        rest_start = f64(np.where(deposit[:, None], -np.inf, np.zeros(cell_shape)))
    else:
        cell_state = wp.zeros(cell_shape, dtype=wp.int32, device=device)
        rest_start = wp.zeros(cell_shape, dtype=wp.float64, device=device)
    return dict(
        cell_state=cell_state, rest_start=rest_start,
        remob_new=i32(zeros), remob_new_min=i32(none), remob_new_max=i32(minus_one),
        remob_moving=i32(zeros), front_next=i32(minus_one), moving_end=i32(minus_one),
        refailure_count=i32(zeros), surge_count=i32(zeros), in_refailure=i32(zeros),
        t_refailure=f64(np.full(n, np.nan)), refailure_start_cell=i32(minus_one),
        refailure_min_cell=i32(none), refailure_max_cell=i32(minus_one),
        t_refailure_end=f64(np.full(n, np.nan)), front_rest_cell=i32(minus_one),
        front_rest_since=f64(zeros), front_arrest_cell=i32(minus_one),
        t_front_arrest=f64(np.full(n, np.nan)))


@dataclass
class SnapshotBuffers:
    """Sorted snapshot times, the buffers h and q, shape (member, snapshot, cell) (NaN until
    recorded), and the struct's part: each member's snapshot cursor and whether its first
    step passes a snapshot time (snapshots are interpolated inside the steps that pass them)."""

    times: np.ndarray
    h: wp.array
    q: wp.array
    fields: dict


def snapshot_fields(snapshot_times, state: InitialState, first_dt: np.ndarray, dtype,
                    device: str) -> SnapshotBuffers:
    """Snapshot buffers (t = 0 copied from the initial state) and the snapshot cursor."""
    i32 = lambda a: _i32(a, device)  # noqa: E731
    h0, q0 = state.h0, state.q0
    n, n_max = h0.shape
    times = np.sort(np.atleast_1d(np.asarray([] if snapshot_times is None else snapshot_times,
                                             dtype=np.float64)))
    if times.size and (not np.all(np.isfinite(times)) or times[0] < 0):
        raise ParameterError("snapshot_times must be finite and >= 0")
    n_snap = times.size
    shape3 = (n, max(n_snap, 1), n_max if n_snap else 1)
    snapshot_h = wp.full(shape3, np.nan, dtype=dtype, device=device)
    snapshot_q = wp.full(shape3, np.nan, dtype=dtype, device=device)
    initial = np.count_nonzero(times == 0.0)  # t = 0: the initial state, copied here
    if initial:
        start = np.full(shape3, np.nan, dtype=h0.dtype)
        start[:, :initial, :] = h0[:, None, :]
        snapshot_h = _device_array(start, dtype, device)
        start[:, :initial, :] = q0[:, None, :]
        snapshot_q = _device_array(start, dtype, device)
    part = dict(next_snapshot=i32(np.full(n, initial)), crossing=i32(np.zeros(n)),
                snapshot_pending=i32(np.full(n, -1)), t_step_start=_f64(np.zeros(n), device))
    if initial < n_snap:  # the first step may already pass a snapshot time
        part.update(crossing=i32(first_dt >= times[initial]))
    return SnapshotBuffers(times, snapshot_h, snapshot_q, part)


def assemble_members(*parts: dict) -> kernels.Members:
    """One Members struct from its parts, in order (a later part's field replaces an earlier
    one's: the snapshot part's first dt); every field of the struct must be given."""
    ms = kernels.Members()
    given = {}
    for part in parts:
        given.update(part)
    missing = sorted(set(kernels.Members.vars) - set(given))
    if missing:
        raise ValueError(f"Members fields not built: {', '.join(missing)}")
    for name, value in given.items():
        setattr(ms, name, value)
    return ms


def build_member_struct(members: MemberParameters, numerics: Numerics, closure: ClosureParameters,
                        state: InitialState, collapsing, device: str) -> kernels.Members:
    """A Members struct holding member_fields only (the bed, refailure and snapshot parts are
    added by ``add_bed_fields``, ``add_refailure_fields`` and ``add_snapshot_fields``)."""
    ms = kernels.Members()
    _assign(ms, member_fields(members, numerics, closure, state, collapsing, device))
    return ms


def add_bed_fields(ms: kernels.Members, bed: BedFriction | None, closure: ClosureParameters,
                   members: MemberParameters, n_cells: np.ndarray, dx: float, device: str) -> int:
    """bed_fields, set on ``ms``; returns the slip events per member."""
    part, n_slip = bed_fields(bed, closure, members, n_cells, dx, device)
    _assign(ms, part)
    return n_slip


def add_refailure_fields(ms: kernels.Members, rheology: Rheology, initial_deposit: bool,
                         h0: np.ndarray, h_dry: float, device: str) -> None:
    """refailure_fields, set on ``ms``."""
    _assign(ms, refailure_fields(rheology, initial_deposit, h0, h_dry, device))


def add_snapshot_fields(ms: kernels.Members, snapshot_times, state: InitialState, dtype,
                        device: str) -> tuple[np.ndarray, wp.array, wp.array]:
    """snapshot_fields (first dt read from ``ms``), set on ``ms``; returns (sorted times,
    h buffer, q buffer)."""
    buffers = snapshot_fields(snapshot_times, state, ms.dt.numpy(), dtype, device)
    _assign(ms, buffers.fields)
    return buffers.times, buffers.h, buffers.q


def _assign(ms: kernels.Members, part: dict) -> None:
    for name, value in part.items():
        setattr(ms, name, value)


# --------------------------------------------------------------------------- shared scalars


def build_step_constants(numerics: Numerics, rheology: Rheology, bed: BedFriction | None,
                         snapshot_times: np.ndarray, n_slip: int, device: str,
                         viscous: bool = False) -> kernels.StepConstants:
    """The scalars every member of a solve shares (kernel arguments). ``viscous``: some member
    has viscosity > 0 (then Members.viscous_work has its rows: member_fields)."""
    n_snap = snapshot_times.size
    c = kernels.StepConstants()
    c.dx = numerics.dx
    c.cfl = numerics.cfl
    c.h_dry = numerics.dry_depth
    c.max_steps = min(int(numerics.max_steps), 2**31 - 1)
    c.velocity_blowup = numerics.velocity_blowup
    c.axisymmetric = int(numerics.geometry == "axisymmetric")
    c.n_snapshots = n_snap
    c.snapshot_times = _f64(snapshot_times if n_snap else np.zeros(1), device)
    c.friction_law = rheology.law_code
    c.shape_factor = float(rheology.shape_factor)
    c.limiter_theta = float(numerics.limiter_theta)
    c.causality = int(bool(numerics.causality))
    c.has_field = int(bed is not None)
    c.n_slip_max = n_slip
    c.track_refailure = int(rheology.track_refailure)
    c.refailure_min_rest = float(rheology.refailure_min_rest)
    c.refailure_min_discharge = float(rheology.refailure_min_discharge)
    c.runout_threshold = float(numerics.runout_threshold)
    c.stop_discharge = float(numerics.stop_discharge)
    c.collapse_cells = int(numerics.cells_per_lock)
    c.mu_i_cutoff = float(rheology.mu_i_cutoff)
    c.steady_depth_time = float(rheology.steady_depth_time)
    c.steady_depth_rate = rheology.depth_rate_tolerance
    c.viscous = int(bool(viscous))
    c.round_off = float(np.finfo(np.float32 if numerics.precision == "float32" else np.float64).eps)
    boundaries = numerics.boundaries
    c.left_boundary = BOUNDARY_CODES[boundaries.left]
    c.right_boundary = BOUNDARY_CODES[boundaries.right]
    c.inflow_depth = boundaries.inflow_depth
    c.inflow_discharge = boundaries.inflow_discharge
    c.inflow_until = boundaries.inflow_end
    return c

