"""The refined start of a lock release (``Numerics.start_refinement`` > 1; docs/numerics.md,
"The dry tip ... Landed as an option").

The front's first-order error is the start-up error of the lock release: while the fan spans
a few cells the scheme makes an error that the fan's C+ characteristics then carry into the
front, where it stays (the error is a function of dx / t alone). So the release is stepped
on r = ``start_refinement`` times finer cells up to t0 = ``start_cells`` dx (the same
kernels, precision, limiter, h_dry, rheology, closure and bed), on a chute cut to what the
release can reach by t0, and its h and q averaged onto the grid: each coarse cell holds the
mean of its r fine cells (weighted by their radii r_i in axisymmetric geometry), so mass is
conserved to round-off and h >= 0. The grid's solve then starts from that state at t = t0.

Which members get it: those released from the solver's own lock (no ``initial_depth`` or
``initial``/profile, no collapse source), on a chute whose back is a wall or open and whose end
is not periodic, with no inflow, and with t_max > t0. Others start from their initial state at
t = 0 as before, because the start-up error this removes is the one left by the lock's jump:

- a collapse source (collapse_time > 0) feeds the lock over t_c, so there is no dam break at
  t = 0 to resolve;
- a uniform layer or user profile is smooth or at rest (a wedge held by friction must stay
  exactly at rest), and what it can reach by t0 is not bounded by the lock's front;
- a periodic chute or an inflow at x = 0 would be changed by cutting the chute.

A member whose fine run did not reach t0 running (arrested, failed, all mass left), whose
release reached the cut chute end, or that recorded a refailure or front arrest before t0 also
starts from the lock at t = 0 (logged): the result is then today's solver's for that member.

Bookkeeping carried from the fine run to the grid's: the clock (t = t0), the steps (the start's
fine steps are counted in ``steps``: the coarse step counter starts at them; ``start_steps``
holds them apart), the mass that left, the back wall's record (t_wall_arrest, wall_moving),
t_bulk_stop (the last fine step with |q| > stop_discharge), the
snapshots at times < t0 (averaged onto the grid; times >= t0 come from the grid's run, as
before). The causality state is rebuilt as for any moving initial state: cells with q != 0 are
moving since before the start. Refailure cell states start untouched (no cell has deposited
by t0: a member where one did is not started). The bed: each fine cell takes its coarse cell's
friction increment (the coarse field repeated r times), and the coarse slip-event table and
hold times, so that both phases see the same bed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np
import warp as wp

from .initial_states import grid_cells
from .parameters import MemberParameters, Numerics
from .status import Reason, Status

log = logging.getLogger(__name__)

#: the cut chute's margin beyond the reach of the front by t0, relative (and in grid cells)
REACH_MARGIN = 0.1
REACH_MARGIN_CELLS = 4


@dataclass
class StartState:
    """The refined start's outcome, on the grid. ``started``: which members start at t0,
    shape (member,); ``t0``; ``h``, ``q``: the averaged state of the started members (and the
    lock elsewhere), shape (member, cell), float64; ``steps``: fine steps, shape (member,)
    (0 where not started); ``mass_out``, ``t_wall_arrest``, ``wall_moving``, ``wall_rest_time``,
    ``t_bulk_stop``: the
    fine run's records, shape (member,); ``snapshot_count``: snapshots taken before t0 (member-wide, the
    times being shared); ``snapshot_h``, ``snapshot_q``: their averages, shape
    (member, snapshot_count, cell) (NaN where not started); ``lock``: the grid's lock (the mass
    the members were given)."""

    started: np.ndarray
    t0: float
    h: np.ndarray
    q: np.ndarray
    steps: np.ndarray
    mass_out: np.ndarray
    t_wall_arrest: np.ndarray
    wall_moving: np.ndarray
    wall_rest_time: np.ndarray
    t_bulk_stop: np.ndarray
    snapshot_count: int
    snapshot_h: np.ndarray | None
    snapshot_q: np.ndarray | None
    lock: np.ndarray  # the grid's lock, (member, cell), float64: the mass given


def eligible_members(members: MemberParameters, numerics: Numerics, lock_release: bool,
                     collapsing: np.ndarray) -> np.ndarray:
    """Members the refined start applies to, shape (member,) bool (module docstring)."""
    n = members.n_members
    b = numerics.boundaries
    if (numerics.start_refinement == 1 or not lock_release or b.left not in ("wall", "open")
            or b.right == "periodic"):
        return np.zeros(n, dtype=bool)
    return ~np.asarray(collapsing, dtype=bool) & (members.t_max > numerics.t_start)


def reach_cells(members: MemberParameters, numerics: Numerics, t0: float) -> np.ndarray:
    """Grid cells of the cut chute, shape (member,): the lock's front by t0, x_f = 1 + 2 t0 +
    max(G - F, 0) t0^2 / 2 (the front of the dam break on a slope: the front's speed starts at
    2 and decelerates by eps^3 = F - G), plus a margin, within the member's chute."""
    n_cells = grid_cells(members.domain_length, numerics.cells_per_lock)
    accel = np.maximum(members.gravity_term - members.friction_term, 0.0)
    reach = (1.0 + 2.0 * t0 + 0.5 * accel * t0 ** 2) * (1.0 + REACH_MARGIN)
    cut = np.ceil(reach * numerics.cells_per_lock).astype(np.int64) + REACH_MARGIN_CELLS
    return np.minimum(cut, n_cells).astype(np.int64)


def coarse_average(fine: np.ndarray, r: int, x_fine: np.ndarray, axisymmetric: bool) -> np.ndarray:
    """Means of each r consecutive fine cells, shape (..., cells // r): the cell averages of h
    or q on the coarse cells (weighted by the fine cells' radii in axisymmetric geometry, so
    that sum h r_i dx is conserved)."""
    blocks = fine.reshape(*fine.shape[:-1], fine.shape[-1] // r, r)
    if not axisymmetric:
        return blocks.mean(axis=-1)
    w = x_fine.reshape(-1, r)
    return (blocks * w).sum(axis=-1) / w.sum(axis=-1)


def run_refined_start(solver_cls, members: MemberParameters, numerics: Numerics, started: np.ndarray,
                      *, kernel_shape: str, device: str, rheology, closure, bed_part: dict | None,
                      n_slip: int, snapshot_times: np.ndarray, n_max: int, lock: np.ndarray,
                      compact_at: float) -> StartState | None:
    """Step the members ``started`` on the refined grid to t0 and average them onto the grid
    of ``numerics`` (``n_max`` cells per row; ``lock``: the grid's initial lock, (member,
    cell)). ``bed_part``: the grid's bed fields (state.bed_fields), or None without a bed.
    ``solver_cls``: SlumpSolver (passed in: this module sits below the solver)."""
    r, n = int(numerics.start_refinement), members.n_members
    t0 = numerics.t_start
    idx = np.flatnonzero(started)
    if idx.size == 0:
        return None
    cut = reach_cells(members, numerics, t0)[idx]
    n_cells = grid_cells(members.domain_length, numerics.cells_per_lock)[idx]
    fine_numerics = replace(numerics, cells_per_lock=r * numerics.cells_per_lock, start_refinement=1,
                            t_max=None, kernel_shape=kernel_shape)
    fine_members = MemberParameters(members.gravity_term[idx], members.friction_term[idx],
                                    cut / numerics.cells_per_lock, np.full(idx.size, t0))
    before = snapshot_times[snapshot_times < t0]
    fine = solver_cls(fine_members, fine_numerics, device, snapshot_times=before, rheology=rheology,
                      closure=closure.subset(idx), compact_at=compact_at)
    if bed_part is not None:
        _share_bed(fine, bed_part, idx, r, n_slip, device)
    while np.any(fine.sync() == Status.RUNNING):
        fine.advance(fine.numerics.steps_per_sync)

    ms = fine.member_state
    status, reason = ms.status.numpy(), ms.reason.numpy()
    h_f = fine.h.numpy().astype(np.float64)
    q_f = fine.q.numpy().astype(np.float64)
    ok = (status == Status.LIMIT_REACHED) & (reason == Reason.TIME_LIMIT)
    # the release must not have reached a cut chute end (its mass would have left there)
    last = (cut[:, None] - 1) * r + np.arange(r)[None, :]
    end_dry = np.all(np.take_along_axis(h_f, last, axis=1) == 0.0, axis=1)
    ok &= end_dry | (cut == n_cells)
    if fine.rheology.track_refailure:
        ok &= ((ms.refailure_count.numpy() == 0) & (ms.surge_count.numpy() == 0)
               & (ms.front_arrest_cell.numpy() < 0))
    if not np.all(ok):
        log.info("refined start: %d of %d member(s) did not reach t0 = %g as a release on the cut "
                 "chute; they start from the lock at t = 0", int(np.count_nonzero(~ok)), idx.size, t0)
    axisym = numerics.geometry == "axisymmetric"
    k_fine = h_f.shape[1] // r
    h_c = coarse_average(h_f[:, :k_fine * r], r, fine.x[:k_fine * r], axisym)
    q_c = coarse_average(q_f[:, :k_fine * r], r, fine.x[:k_fine * r], axisym)

    rows = idx[ok]
    h = lock.astype(np.float64).copy()
    q = np.zeros_like(h)
    h[rows] = 0.0
    h[rows, :k_fine] = h_c[ok]
    q[rows, :k_fine] = q_c[ok]
    done = np.zeros(n, dtype=bool)
    done[rows] = True

    def per_member(values, fill):
        out = np.full(n, fill, dtype=np.asarray(values).dtype)
        out[rows] = np.asarray(values)[ok]
        return out

    count = before.size
    snap_h = snap_q = None
    if count:
        sh = fine.snapshot_h.numpy().astype(np.float64)
        sq = fine.snapshot_q.numpy().astype(np.float64)
        inside = np.arange(k_fine * r)[None, :] < (cut * r)[:, None]  # NaN beyond the cut chute: dry
        sh = np.where(inside[:, None, :], sh[:, :, :k_fine * r], 0.0)
        sq = np.where(inside[:, None, :], sq[:, :, :k_fine * r], 0.0)
        snap_h = np.full((n, count, n_max), np.nan)
        snap_q = np.full((n, count, n_max), np.nan)
        snap_h[rows] = 0.0
        snap_q[rows] = 0.0
        snap_h[rows, :, :k_fine] = coarse_average(sh, r, fine.x[:k_fine * r], axisym)[ok]
        snap_q[rows, :, :k_fine] = coarse_average(sq, r, fine.x[:k_fine * r], axisym)[ok]
    return StartState(started=done, t0=t0, h=h, q=q, steps=per_member(ms.step.numpy(), 0),
                      mass_out=per_member(ms.mass_out.numpy(), 0.0),
                      t_wall_arrest=per_member(ms.t_wall_arrest.numpy(), np.nan),
                      wall_moving=per_member(ms.wall_moving.numpy(), 0),
                      wall_rest_time=per_member(ms.wall_rest_time.numpy(), np.nan),
                      t_bulk_stop=per_member(ms.t_bulk_stop.numpy(), 0.0),
                      snapshot_count=count, snapshot_h=snap_h, snapshot_q=snap_q,
                      lock=lock.astype(np.float64))


def _share_bed(fine, bed_part: dict, idx: np.ndarray, r: int, n_slip: int, device: str) -> None:
    """The fine solver sees the grid's bed: each fine cell its coarse cell's friction
    increment, the grid's slip events and hold times (rows ``idx``)."""
    ms = fine.member_state
    field = bed_part["friction_field"].numpy()[idx]
    n_fine = fine.h.shape[1]
    repeated = np.repeat(field, r, axis=1)[:, :n_fine]
    if repeated.shape[1] < n_fine:
        repeated = np.pad(repeated, ((0, 0), (0, n_fine - repeated.shape[1])))
    ms.friction_field = wp.array(np.ascontiguousarray(repeated), dtype=wp.float64, device=device)
    ms.slip_events = wp.array(np.ascontiguousarray(bed_part["slip_events"].numpy()[idx]),
                              dtype=wp.float64, device=device)
    ms.hold_until = wp.array(np.ascontiguousarray(bed_part["hold_until"].numpy()[idx]),
                             dtype=wp.float64, device=device)
    fine.constants.has_field = 1
    fine.constants.n_slip_max = int(n_slip)
    fine.n_slip_events = int(n_slip)
    fine.choose_lanes()  # the constants changed: does the lane kernel still cover the solve?


def apply_start(solver, start: StartState, snapshot_times: np.ndarray) -> None:
    """Set the grid solver's clocks and records of the started members to the start's (after
    the member struct was built from the averaged state as the initial state)."""
    ms, d = solver.member_state, solver.device
    rows = start.started
    numerics = solver.numerics
    t0 = start.t0

    def patch(name, values, dtype=wp.float64):
        a = getattr(ms, name).numpy().copy()
        a[rows] = np.asarray(values)[rows]
        setattr(ms, name, wp.array(a, dtype=dtype, device=d))
        return a

    n = rows.size
    t = patch("t", np.full(n, t0))
    dt = ms.dt.numpy().copy()
    # the first step from t0: the CFL step of the averaged state (first_time_step's, computed
    # as if from t = 0), not past t_max
    dt = np.where(rows, np.minimum(dt, solver.members.t_max - t0), dt)
    patch("dt", dt)
    patch("step", start.steps, wp.int32)
    patch("mass_out", start.mass_out)
    patch("t_wall_arrest", start.t_wall_arrest)
    patch("wall_rest_time", start.wall_rest_time)
    patch("t_bulk_stop", start.t_bulk_stop)  # the last fine step with |q| > stop_discharge
    wall = ms.wall_moving.numpy()
    patch("wall_moving", np.where(rows, np.maximum(wall, start.wall_moving), wall), wp.int32)
    for name in ("rest_since", "depth_steady_since"):
        patch(name, np.full(n, t0))
    # snapshots: those before t0 are the start's (averaged); the cursor starts after them
    n_snap = snapshot_times.size
    if n_snap:
        k = start.snapshot_count
        nxt = ms.next_snapshot.numpy().copy()
        nxt[rows] = k
        ms.next_snapshot = wp.array(nxt, dtype=wp.int32, device=d)
        crossing = ms.crossing.numpy().copy()
        crossing[rows] = (t[rows] + dt[rows] >= snapshot_times[k]) if k < n_snap else 0
        ms.crossing = wp.array(crossing, dtype=wp.int32, device=d)
        if k:
            for attr, values in (("snapshot_h", start.snapshot_h), ("snapshot_q", start.snapshot_q)):
                buf = getattr(solver, attr).numpy().copy()
                inside = np.arange(buf.shape[2])[None, :] < solver.n_cells[:, None]
                filled = np.where(inside[:, None, :], values, np.nan)
                buf[rows, :k, :] = filled[rows]
                setattr(solver, attr, wp.array(buf, dtype=solver.dtype, device=d))


__all__ = ["StartState", "apply_start", "coarse_average", "eligible_members", "reach_cells",
           "run_refined_start"]
