"""Batched slump solver: state on the device, per-member stepping and stopping, results.

    members = MemberParameters.from_eps([0.3, 0.5, 0.8])
    result = solve(members, Numerics(cells_per_lock=100), device="cpu")
    result.h_inf, result.runout, result.status

Each member has its own CFL time step, clock and status; a finished member's
threads return at once. The host looks at the members only every
``Numerics.steps_per_sync`` steps (on CUDA those steps replay a recorded graph). The
"cell" and "cell_split" shapes launch only the members in ``SlumpSolver.active``: at a
sync where at most ``compact_at`` of the launched members still run, the stopped ones are
dropped from the launch (and the graph recorded again), so a batch costs about the steps
of its slowest member, not its size times them. ``run_together`` runs several solvers
(the solves of one ensemble task) side by side.

``SlumpSolver`` lives here; its parts in their own modules, every name re-exported here:
devices in ``device``, the builders of the state in ``state``, the results and their
diagnostics in ``results``, the status codes in ``status``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import warp as wp

from . import kernels
from .initial_states import InitialCondition, grid_cells, lock_depth, solver_arguments
from .device import _native_stderr_logged, init_warp, resolve_device, warp_dtype  # noqa: F401
from .parameters import MemberParameters, Numerics, ParameterError
from .results import (Snapshots, SolveResult, assemble_result,  # noqa: F401
                      assemble_snapshots, deposit_interior_maximum, mass_quantile_position,
                      refailure_results, threshold_runout, wall_depth)
from .refined_start import StartState, apply_start, eligible_members, run_refined_start
from .rheology import BedFriction, ClosureParameters, Rheology
from .kernels import lanes
from .state import (InitialState, SnapshotBuffers, _device_array, _f64, _i32,  # noqa: F401
                    add_bed_fields, add_refailure_fields, add_snapshot_fields, assemble_members,
                    bed_fields, build_initial_state, build_member_struct, build_step_constants,
                    cell_volumes, first_time_step, layer_mass, member_fields, refailure_fields,
                    snapshot_fields)
from .status import Reason, Status
from .viscosity import check_geometry as check_viscous_geometry

__all__ = ["COMPACT_AT", "Reason", "SlumpSolver", "Snapshots", "SolveResult", "Status", "InitialState",
           "add_bed_fields", "add_refailure_fields", "add_snapshot_fields", "build_initial_state",
           "build_member_struct", "build_step_constants", "cell_volumes",
           "deposit_interior_maximum", "init_warp", "layer_mass", "mass_quantile_position",
           "resolve_device", "run_together", "should_compact", "solve", "threshold_runout",
           "wall_depth", "warp_dtype"]

#: a sync compacts the launch once at most this fraction of its members still runs: at most
#: log2(members) recompactions (each a host-to-device copy and a graph recorded again), each
#: at least halving the threads launched every step
COMPACT_AT = 0.5


def should_compact(n_running: int, n_launched: int, compact_at: float = COMPACT_AT) -> bool:
    """Drop the stopped members from a launch of ``n_launched`` rows, ``n_running`` of them
    still running? Yes once at most ``compact_at`` of them run (none running: the solve is
    over, nothing to launch); ``compact_at`` = 0 never compacts."""
    return 0 < n_running < n_launched and n_running <= compact_at * n_launched


class SlumpSolver:
    """Holds the device state of a batch of members and advances it.

    ``initial``: the initial state, described (core.initial_states: LockRelease, the default;
    UniformLayer; Profile) and built here as cell averages on each member's grid; or
    ``initial_depth`` / ``initial_discharge``: (cell,) or (member, cell) dimensionless
    profiles replacing the dam-break lock (h = 1 on 0 < x < 1), as built.
    ``snapshot_times``: dimensionless times (>= 0) at which every member's h and u
    are recorded, interpolated in time inside the step that passes each (no step is
    shortened, so recording changes no result).

    Closures (slumpwarp.core.rheology; the defaults are the paper's model, bit for bit):
    ``rheology``: the friction law, shape factor and refailure settings shared by all
    members; ``closure``: the law's per-member parameters and collapse times
    (ClosureParameters, one value or one per member; its ``viscosity`` > 0 adds the viscous
    term, integrated with the friction by kernels.viscosity); ``bed``: per-member stochastic
    bed-friction fields and slip events (BedFriction), drawn on the device.
    ``initial_deposit``: the initial wet cells are a deposit that has come to rest (their
    later motion is a refailure), not a lock that has yet to fail.
    ``compact_at``: the "cell" and "cell_split" shapes drop stopped members from the launch
    at a sync where at most this fraction of the launched members runs (should_compact; 0:
    never); ``recompactions`` counts the times. No result depends on it.
    """

    def __init__(self, members: MemberParameters, numerics: Numerics = Numerics(),
                 device: str | None = None, initial_depth=None, initial_discharge=None,
                 snapshot_times=None, rheology: Rheology | None = None,
                 closure: ClosureParameters | None = None, bed: BedFriction | None = None,
                 initial_deposit=False, compact_at: float = COMPACT_AT,
                 initial: InitialCondition | None = None):
        init_warp()
        if initial is not None:
            if initial_depth is not None or initial_discharge is not None:
                raise ParameterError("give initial (a description) or initial_depth / initial_discharge "
                                     "(built profiles), not both")
            built = solver_arguments(initial, grid_cells(members.domain_length, numerics.cells_per_lock),
                                     numerics.cells_per_lock)
            initial_depth = built.get("initial_depth")
            initial_discharge = built.get("initial_discharge")
            initial_deposit = built.get("initial_deposit", initial_deposit)
        self.rheology = Rheology() if rheology is None else rheology
        self.closure = (ClosureParameters() if closure is None else closure).for_members(members.n_members)
        check_viscous_geometry(self.closure.viscosity, numerics.geometry)
        #: some member has viscosity > 0: the viscous step runs (kernels.viscosity)
        self.viscous = bool(np.any(self.closure.viscosity > 0))
        self.bed = None if bed is None else bed.for_members(members.n_members)
        collapsing = self.closure.collapse_time > 0
        if np.any(collapsing) and initial_depth is not None:
            raise ParameterError("collapse_time > 0 replaces the dam-break lock: it cannot be "
                                 "combined with initial_depth")
        if numerics.t_max is not None:
            members = MemberParameters(members.gravity_term, members.friction_term,
                                       members.domain_length, np.minimum(members.t_max, numerics.t_max))
        self.members = members
        self.numerics = numerics
        self.device = resolve_device(device)
        self.dtype = warp_dtype(numerics.precision)
        shape = numerics.kernel_shape
        if shape == "auto":
            shape = "cell" if self.device.startswith("cuda") else "lanes"
        if shape == "lanes" and self.device.startswith("cuda"):
            shape = "member"  # the lane kernel is the CPU's (kernels.lanes)
        self.kernel_shape = shape
        self._lanes_requested = shape == "lanes"
        self.compact_at = float(compact_at)
        lock_release = initial_depth is None and initial_discharge is None and not np.any(initial_deposit)
        start, bed = self._refined_start(eligible_members(members, numerics, lock_release, collapsing),
                                         snapshot_times)
        if start is None:
            state = build_initial_state(members, numerics, initial_depth, initial_discharge, collapsing)
        else:
            state = build_initial_state(members, numerics, start.h, start.q, collapsing)
            # the mass given is the lock's (the averaged state holds it to round-off)
            lock_mass = layer_mass(start.lock, state.cell_volume, numerics.dx)
            state.lock_mass = np.where(start.started, lock_mass, state.lock_mass)
        #: per member: did it start from the refined start at t0 (Numerics.start_refinement),
        #: and the start's fine steps (counted in the result's steps too)
        self.started = np.zeros(members.n_members, dtype=bool) if start is None else start.started
        self.start_steps = np.zeros(members.n_members, dtype=np.int64) if start is None else start.steps
        self._allocate_cells(state)
        self._build_member_state(state, collapsing, initial_deposit, snapshot_times, bed)
        if start is not None:
            apply_start(self, start, self.snapshot_times)
        self.recompactions = 0
        self._graph = None
        self._launch_members(np.arange(members.n_members))
        self._lanes = None
        self._collapsing = collapsing
        self.choose_lanes()

    def choose_lanes(self) -> None:
        """Where the shape is "lanes": the lane kernel and its member groups if it covers this
        solve (kernels.lanes.lanes_supported), else the member shape (the same bits); members
        are grouped by their expected work (lanes.lane_order). Called again by whoever changes
        the step constants after the solver was built, before its first step (refined_start's
        shared bed)."""
        if not self._lanes_requested:
            return
        self.kernel_shape, self._lanes = "member", None
        if not lanes.lanes_supported(self.numerics, self.rheology, self.constants, self.viscous,
                                     self._collapsing, self.n_cells):
            return
        if self.numerics.kernel_shape == "auto" and self.constants.has_field:
            # on a rough bed the lanes are no faster (resting patches beyond the prefix, which
            # the member shape steps cheaply, and members that stop far apart: docs/performance.md)
            return
        self.kernel_shape = "lanes"
        kernel, width, _, _ = lanes.lane_kernel(self.numerics.precision)
        order = lanes.lane_order(self.members.gravity_term, self.members.friction_term,
                                 self.members.domain_length)
        lane_members = _i32(lanes.lane_groups(order, width), self.device)
        n_groups = lane_members.shape[0] // width
        rows = lanes.lane_rows(n_groups, self.h.shape[1], self.numerics.precision,
                               bool(self.constants.has_field), self.device)
        group_serial = wp.zeros(n_groups, dtype=wp.int32, device=self.device)  # past their lanes
        self._lanes = (kernel, lane_members, group_serial, rows)

    def _refined_start(self, started: np.ndarray, snapshot_times):
        """The refined start of the members ``started`` (core.refined_start), or None; and the
        grid's bed fields when they were drawn for it (bed_fields' (part, slip events))."""
        if not np.any(started):
            return None, None
        members, numerics = self.members, self.numerics
        n_cells = grid_cells(members.domain_length, numerics.cells_per_lock)
        bed = None
        if self.bed is not None:
            bed = bed_fields(self.bed, self.closure, members, n_cells, numerics.dx, self.device)
        npdt = np.float32 if numerics.precision == "float32" else np.float64
        lock = lock_depth(members.n_members, int(n_cells.max()), numerics.cells_per_lock, npdt)
        times = np.sort(np.atleast_1d(np.asarray([] if snapshot_times is None else snapshot_times,
                                                 dtype=np.float64)))
        start = run_refined_start(
            SlumpSolver, members, numerics, started, kernel_shape=self.kernel_shape, device=self.device,
            rheology=self.rheology, closure=self.closure, bed_part=None if bed is None else bed[0],
            n_slip=0 if bed is None else bed[1], snapshot_times=times, n_max=int(n_cells.max()),
            lock=lock, compact_at=self.compact_at)
        return start, bed

    def _allocate_cells(self, state: InitialState) -> None:
        """The grid, the (member, cell) state and the stage (and, for "cell_split", flux) arrays."""
        self.n_cells, self.x = state.n_cells, state.x
        self.cell_volume, self.lock_mass = state.cell_volume, state.lock_mass
        n, n_max = state.h0.shape
        d = self.device
        self.h = _device_array(state.h0, self.dtype, d)
        self.q = _device_array(state.q0, self.dtype, d)
        self.h_stage = wp.zeros_like(self.h)
        self.q_stage = wp.zeros_like(self.h)
        self.drive_stage = wp.zeros_like(self.h)
        if self.kernel_shape == "cell_split":
            self.f_mass = wp.zeros((n, n_max + 1), dtype=self.dtype, device=d)
            self.f_mom = wp.zeros((n, n_max + 1), dtype=self.dtype, device=d)
            self.f_mom_left_cell = wp.zeros((n, n_max + 1), dtype=self.dtype, device=d)

    def _build_member_state(self, state: InitialState, collapsing, initial_deposit: bool,
                            snapshot_times, bed=None) -> None:
        """The Members struct (from its parts), the snapshot buffers and the step constants
        (``bed``: bed_fields' output when already drawn, for the refined start)."""
        members, numerics, d = self.members, self.numerics, self.device
        first_dt = first_time_step(members, numerics, state, collapsing)
        if bed is None:
            bed = bed_fields(self.bed, self.closure, members, state.n_cells, numerics.dx, d)
        bed_part, self.n_slip_events = bed
        snapshots = snapshot_fields(snapshot_times, state, first_dt, self.dtype, d)
        self.snapshot_times, self.snapshot_h, self.snapshot_q = snapshots.times, snapshots.h, snapshots.q
        self.member_state = assemble_members(
            member_fields(members, numerics, self.closure, state, collapsing, d), bed_part,
            refailure_fields(self.rheology, initial_deposit, state.h0, numerics.dry_depth, d),
            snapshots.fields)
        self.constants = build_step_constants(numerics, self.rheology, self.bed,
                                              self.snapshot_times, self.n_slip_events, d,
                                              viscous=self.viscous)

    # ------------------------------------------------------------------ the launched members

    def _launch_members(self, rows: np.ndarray) -> None:
        """Launch rows = these members (cell shapes); a recorded graph has the old dims."""
        self.active = _i32(rows, self.device)
        self._graph = None

    @property
    def n_launched(self) -> int:
        """Members the cell shapes launch each step (all of them for the member shape)."""
        return self.active.shape[0]

    def compact(self, running: np.ndarray) -> None:
        """Launch only the members ``running`` (indices, ascending) from now on."""
        self._launch_members(running)
        self.recompactions += 1

    def sync(self) -> np.ndarray:
        """Every member's status (one copy to the host, which waits for the queued steps);
        the cell shapes' launch compacted where should_compact says so."""
        status = self.member_state.status.numpy().copy()
        if self.kernel_shape not in ("member", "lanes"):
            running = np.flatnonzero(status == Status.RUNNING)
            if should_compact(running.size, self.n_launched, self.compact_at):
                self.compact(running)
        return status

    # ------------------------------------------------------------------ stepping

    def _launch_cell_step(self) -> None:
        n, n_max = self.n_launched, self.h.shape[1]
        ms, c, d, rows = self.member_state, self.constants, self.device, self.active
        self._launch_snapshot_copy(kernels.snapshot_start_kernel)
        if self.kernel_shape == "cell":
            stage = [rows, self.h, self.q, self.h_stage, self.q_stage, self.drive_stage, ms, c]
            wp.launch(kernels.fused_stage_one_kernel, dim=(n, n_max), inputs=stage, device=d)
            wp.launch(kernels.fused_stage_two_kernel, dim=(n, n_max), inputs=stage, device=d)
            self._launch_viscous_step()
            wp.launch(kernels.finish_step_kernel, dim=n, inputs=[rows, ms, c], device=d)
            self._launch_snapshot_copy(kernels.snapshot_kernel)
            return
        for stage, h, q in ((1, self.h, self.q), (2, self.h_stage, self.q_stage)):
            wp.launch(kernels.interface_flux_kernel, dim=(n, n_max + 1),
                      inputs=[rows, h, q, self.f_mass, self.f_mom_left_cell, self.f_mom, ms, c,
                              stage], device=d)
            if stage == 1:
                wp.launch(kernels.stage_one_kernel, dim=(n, n_max),
                          inputs=[rows, self.h, self.q, self.f_mass, self.f_mom_left_cell, self.f_mom,
                                  self.h_stage,
                                  self.q_stage, self.drive_stage, ms, c], device=d)
        wp.launch(kernels.stage_two_kernel, dim=(n, n_max),
                  inputs=[rows, self.h, self.q, self.h_stage, self.q_stage, self.drive_stage,
                          self.f_mass, self.f_mom_left_cell, self.f_mom, ms, c], device=d)
        self._launch_viscous_step()
        wp.launch(kernels.finish_step_kernel, dim=n, inputs=[rows, ms, c], device=d)
        self._launch_snapshot_copy(kernels.snapshot_kernel)

    def _launch_viscous_step(self) -> None:
        """The cell shapes' viscous step, one thread per member, between stage two and the
        step's end; launched only when some member has viscosity > 0."""
        if self.viscous:
            wp.launch(kernels.viscous_step_kernel, dim=self.n_launched,
                      inputs=[self.active, self.h, self.q, self.member_state, self.constants],
                      device=self.device)

    def _launch_snapshot_copy(self, kernel) -> None:
        """snapshot_start_kernel before a step, snapshot_kernel after it (with snapshots)."""
        if self.constants.n_snapshots:
            wp.launch(kernel, dim=(self.n_launched, self.h.shape[1]),
                      inputs=[self.active, self.h, self.q, self.snapshot_h, self.snapshot_q,
                              self.member_state, self.constants], device=self.device)

    def advance(self, n_steps: int) -> None:
        """Queue up to n_steps steps for every running member (no host synchronisation)."""
        if self.kernel_shape == "lanes":
            kernel, lane_members, group_serial, rows = self._lanes
            wp.launch(kernel, dim=group_serial.shape[0],
                      inputs=[self.h, self.q, self.h_stage, self.q_stage, self.drive_stage,
                              self.snapshot_h, self.snapshot_q, group_serial, lane_members, *rows,
                              self.member_state, self.constants, int(n_steps)],
                      device=self.device)
            return
        if self.kernel_shape == "member":
            wp.launch(kernels.advance_members_serial, dim=self.h.shape[0],
                      inputs=[self.h, self.q, self.h_stage, self.q_stage, self.drive_stage,
                              self.snapshot_h, self.snapshot_q, self.member_state,
                              self.constants, int(n_steps)],
                      device=self.device)
            return
        if self.device.startswith("cuda") and n_steps == self.numerics.steps_per_sync:
            if self._graph is None:
                # Load the kernels outside the capture without launching them: a launch here
                # would advance the state one step more than asked for.
                kernels.load(self.device)
                with wp.ScopedCapture(device=self.device) as capture:
                    for _ in range(n_steps):
                        self._launch_cell_step()
                self._graph = capture.graph
            wp.capture_launch(self._graph)
            return
        for _ in range(n_steps):
            self._launch_cell_step()

    def run(self, progress: Callable[[int, int], None] | None = None) -> "SolveResult":
        """Advance until every member has stopped; ``progress(n_finished, n_members)``."""
        n = self.members.n_members
        while True:
            running = int(np.count_nonzero(self.sync() == Status.RUNNING))
            if progress is not None:
                progress(n - running, n)
            if running == 0:
                break
            self.advance(self.numerics.steps_per_sync)
        return self.result()

    # ------------------------------------------------------------------ results

    def result(self, rows: slice | None = None) -> SolveResult:
        """The per-member results of the current state (results.assemble_result), of the
        members ``rows`` (a slice of them, e.g. one ensemble batch's) or of all."""
        return assemble_result(self, rows)


def run_together(solvers: list[SlumpSolver],
                 on_sync: Callable[[list[np.ndarray]], Callable[[], None] | None] | None = None) -> None:
    """Advance several solvers until every member of each has stopped (the solves of one
    ensemble task: their kernels queue one after another on the device, so the task costs
    about the steps of its slowest member, not the sum over its solves).

    ``on_sync(statuses)``: at each sync, each solver's statuses (after its compaction); it
    may read the results of stopped members there and return a callable, run once the next
    steps are queued (host work, such as writing those results, that overlaps the device's)."""
    while True:
        statuses = [s.sync() for s in solvers]
        later = on_sync(statuses) if on_sync is not None else None
        for s, status in zip(solvers, statuses):
            if np.any(status == Status.RUNNING):
                s.advance(s.numerics.steps_per_sync)
        if later is not None:
            later()
        if not any(np.any(status == Status.RUNNING) for status in statuses):
            return


def solve(members: MemberParameters, numerics: Numerics = Numerics(), device: str | None = None,
          progress: Callable[[int, int], None] | None = None, **initial) -> SolveResult:
    """Solve every member to its stop and return the per-member results."""
    return SlumpSolver(members, numerics, device, **initial).run(progress)
