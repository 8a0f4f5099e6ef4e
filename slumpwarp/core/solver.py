"""Batched slump solver: state on the device, per-member stepping and stopping, results.

    members = MemberParameters.from_eps([0.3, 0.5, 0.8])
    result = solve(members, Numerics(cells_per_lock=100), device="cpu")
    result.h_inf, result.runout, result.status

Each member has its own CFL time step, clock and status; a finished member's
threads return at once. The host looks at the members only every
``Numerics.steps_per_sync`` steps (on CUDA those steps replay a recorded graph).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import warp as wp

from . import friction_fields, kernels
from .parameters import MemberParameters, Numerics, ParameterError, Scales
from .rheology import BedFriction, ClosureParameters, Rheology
from .status import Reason, Status  # noqa: F401 (re-exported)

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- devices


_warp_ready = False


def init_warp() -> None:
    """Initialise Warp once, quietly (the library never changes the default device).

    Warp's native library writes its start-up notes (on a machine without a GPU: "Could
    not find or load the NVIDIA CUDA driver") straight to file descriptor 2, past Python's
    logging; they are caught here and logged at INFO (``slumpwarp -v`` shows them)."""
    global _warp_ready
    if not _warp_ready:
        wp.config.log_level = logging.WARNING
        with _native_stderr_logged("warp"):
            wp.init()
        _warp_ready = True


@contextlib.contextmanager
def _native_stderr_logged(source: str):
    """Send what native code writes to fd 2 inside the block to the log instead."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no usable fd 2: leave it alone
        yield
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            for line in caught.read().decode(errors="replace").splitlines():
                if line.strip():
                    log.info("%s: %s", source, line.strip())


def resolve_device(device: str | None = None) -> str:
    """'cuda' when a GPU is present, else 'cpu'; an explicit 'cuda' without a GPU is an error."""
    init_warp()
    if device in (None, "auto"):
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    if device == "cpu":
        return "cpu"
    if device.startswith("cuda"):
        if wp.get_cuda_device_count() == 0:
            raise ParameterError(f"device = {device!r}: no CUDA device is available; allowed: cpu")
        return "cuda:0" if device == "cuda" else device
    raise ParameterError(f"device = {device!r} is unknown; allowed: auto, cpu, cuda, cuda:N")


def warp_dtype(precision: str):
    return wp.float32 if precision == "float32" else wp.float64


# --------------------------------------------------------------------------- results


@dataclass
class SolveResult:
    """Per-member results in dimensionless units (lengths / x0, depths / h0, the paper's time).

    Arrays have shape (member,) except ``deposit`` (member, cell), the final
    depth profile (NaN beyond a member's chute end), on cell centres ``x``.

    * ``h_inf``: depth at the back wall x = 0 (see :func:`wall_depth`);
    * ``runout``: far edge of the last cell deeper than ``runout_threshold``;
    * ``runout_mass99``: position that holds 99% of the mass in the chute;
    * ``t_wall_arrest``: the end of the last step that changed the back-wall cell's
      depth or velocity (NaN if none did);
    * ``t_stop``: time the whole layer came to rest (NaN if it did not);
    * ``mass_error``: (mass in chute + mass out - initial) / initial;
    * ``mass_left``: fraction of the mass that passed the chute end.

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
    refailure_count: np.ndarray | None = None
    surge_count: np.ndarray | None = None
    t_refailure: np.ndarray | None = None
    x_refailure: np.ndarray | None = None
    refailure_x_min: np.ndarray | None = None
    refailure_x_max: np.ndarray | None = None
    t_refailure_end: np.ndarray | None = None
    runout_first_arrest: np.ndarray | None = None
    t_first_arrest: np.ndarray | None = None
    runout_extension: np.ndarray | None = None
    deposit_peak_x: np.ndarray | None = None
    deposit_peak_rise: np.ndarray | None = None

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
                "t_wall_arrest": _json_float(self.t_wall_arrest[k] * time),
                "t_stop": _json_float(self.t_stop[k] * time),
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
                        "front": _json_float(self.front[k, j] * length),
                        "tip": _json_float(self.tip[k, j] * length)})
        return out


def _json_float(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


# --------------------------------------------------------------------------- solver


class SlumpSolver:
    """Holds the device state of a batch of members and advances it.

    ``initial_depth`` / ``initial_discharge``: optional (cell,) or (member, cell)
    dimensionless profiles replacing the dam-break lock (h = 1 on 0 < x < 1).
    ``snapshot_times``: dimensionless times (>= 0) at which every member's h and u
    are recorded; steps are shortened to land on them exactly.

    Closures (slumpwarp.core.rheology; the defaults are the paper's model, bit for bit):
    ``rheology``: the friction law, shape factor and refailure settings shared by all
    members; ``closure``: the law's per-member parameters and collapse times
    (ClosureParameters, one value or one per member); ``bed``: per-member stochastic
    bed-friction fields and slip events (BedFriction), drawn on the device.
    ``initial_deposit``: the initial wet cells are a deposit that has come to rest (their
    later motion is a refailure), not a lock that has yet to fail.
    """

    def __init__(self, members: MemberParameters, numerics: Numerics = Numerics(),
                 device: str | None = None, initial_depth=None, initial_discharge=None,
                 snapshot_times=None, rheology: Rheology | None = None,
                 closure: ClosureParameters | None = None, bed: BedFriction | None = None,
                 initial_deposit: bool = False):
        init_warp()
        rheology = Rheology() if rheology is None else rheology
        closure = (ClosureParameters() if closure is None else closure).for_members(members.n_members)
        if bed is not None:
            bed = bed.for_members(members.n_members)
        collapsing = closure.collapse_time > 0
        if np.any(collapsing) and initial_depth is not None:
            raise ParameterError("collapse_time > 0 replaces the dam-break lock: it cannot be "
                                 "combined with initial_depth")
        self.rheology, self.closure, self.bed = rheology, closure, bed
        if numerics.t_max is not None:
            members = MemberParameters(members.gravity_term, members.friction_term,
                                       members.domain_length, np.minimum(members.t_max, numerics.t_max))
        self.members = members
        self.numerics = numerics
        self.device = resolve_device(device)
        self.dtype = warp_dtype(numerics.precision)
        shape = numerics.kernel_shape
        if shape == "auto":
            shape = "cell" if self.device.startswith("cuda") else "member"
        self.kernel_shape = shape

        state = build_initial_state(members, numerics, initial_depth, initial_discharge, collapsing)
        self.n_cells, self.x = state.n_cells, state.x
        self.cell_volume, self.lock_mass = state.cell_volume, state.lock_mass
        n, n_max = state.h0.shape
        d = self.device
        self.h = _device_array(state.h0, self.dtype, d)
        self.q = _device_array(state.q0, self.dtype, d)
        self.h_stage = wp.zeros_like(self.h)
        self.q_stage = wp.zeros_like(self.h)
        self.drive_stage = wp.zeros_like(self.h)
        if shape == "cell_split":
            self.f_mass = wp.zeros((n, n_max + 1), dtype=self.dtype, device=d)
            self.f_mom = wp.zeros((n, n_max + 1), dtype=self.dtype, device=d)

        ms = build_member_struct(members, numerics, closure, state, collapsing, d)
        self.n_slip_events = add_bed_fields(ms, bed, closure, members, state.n_cells, numerics.dx, d)
        add_refailure_fields(ms, rheology, initial_deposit, state.h0, numerics.dry_depth, d)
        self.snapshot_times, self.snapshot_h, self.snapshot_q = add_snapshot_fields(
            ms, snapshot_times, state, self.dtype, d)
        self.member_state = ms
        self.constants = build_step_constants(numerics, rheology, bed, self.snapshot_times,
                                              self.n_slip_events, d)
        self._graph = None

    # ------------------------------------------------------------------ stepping

    def _launch_cell_step(self) -> None:
        n, n_max = self.h.shape
        ms, c, d = self.member_state, self.constants, self.device
        if self.kernel_shape == "cell":
            stage = [self.h, self.q, self.h_stage, self.q_stage, self.drive_stage, ms, c]
            wp.launch(kernels.fused_stage_one_kernel, dim=(n, n_max), inputs=stage, device=d)
            wp.launch(kernels.fused_stage_two_kernel, dim=(n, n_max), inputs=stage, device=d)
            wp.launch(kernels.finish_step_kernel, dim=n, inputs=[ms, c], device=d)
            self._launch_snapshot_copy()
            return
        for h, q in ((self.h, self.q), (self.h_stage, self.q_stage)):
            wp.launch(kernels.interface_flux_kernel, dim=(n, n_max + 1),
                      inputs=[h, q, self.f_mass, self.f_mom, ms, c], device=d)
            if h is self.h:
                wp.launch(kernels.stage_one_kernel, dim=(n, n_max),
                          inputs=[self.h, self.q, self.f_mass, self.f_mom, self.h_stage,
                                  self.q_stage, self.drive_stage, ms, c], device=d)
        wp.launch(kernels.stage_two_kernel, dim=(n, n_max),
                  inputs=[self.h, self.q, self.h_stage, self.q_stage, self.drive_stage, self.f_mass,
                          self.f_mom, ms, c], device=d)
        wp.launch(kernels.finish_step_kernel, dim=n, inputs=[ms, c], device=d)
        self._launch_snapshot_copy()

    def _launch_snapshot_copy(self) -> None:
        if self.constants.n_snapshots:
            wp.launch(kernels.snapshot_kernel, dim=self.h.shape,
                      inputs=[self.h, self.q, self.snapshot_h, self.snapshot_q, self.member_state],
                      device=self.device)

    def advance(self, n_steps: int) -> None:
        """Queue up to n_steps steps for every running member (no host synchronisation)."""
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

    def n_running(self) -> int:
        return int(np.count_nonzero(self.member_state.status.numpy() == Status.RUNNING))

    def run(self, progress: Callable[[int, int], None] | None = None) -> "SolveResult":
        """Advance until every member has stopped; ``progress(n_finished, n_members)``."""
        n = self.members.n_members
        while True:
            running = self.n_running()
            if progress is not None:
                progress(n - running, n)
            if running == 0:
                break
            self.advance(self.numerics.steps_per_sync)
        return self.result()

    # ------------------------------------------------------------------ results

    def result(self) -> SolveResult:
        ms, num = self.member_state, self.numerics
        dx = num.dx
        h = self.h.numpy().astype(np.float64)
        status = ms.status.numpy().copy()
        reason = ms.reason.numpy().copy()
        mass_out = ms.mass_out.numpy()
        inside = np.arange(h.shape[1])[None, :] < self.n_cells[:, None]
        h_inside = np.where(inside, h, 0.0)
        mass_in = layer_mass(h_inside, self.cell_volume, dx)
        mass_left = mass_out / self.lock_mass
        partly = (status == Status.ARRESTED) & (mass_left > 1e-9)
        status[partly] = Status.LEFT_CHUTE
        reason[partly] = Reason.PART_OF_MASS_LEFT
        wall_moved = np.isfinite(ms.t_wall_arrest.numpy()) | (ms.wall_moving.numpy() == 1)
        runout = threshold_runout(h_inside, dx, num.runout_threshold)
        return SolveResult(
            eps3=self.members.eps3.copy(),
            h_inf=wall_depth(h, wall_moved, self.numerics.geometry),
            runout=runout,
            runout_mass99=mass_quantile_position(h_inside * self.cell_volume, dx, 0.99),
            t_wall_arrest=ms.t_wall_arrest.numpy().copy(),
            t_stop=ms.t_stop.numpy().copy(),
            mass_error=(mass_in + mass_out - self.lock_mass) / self.lock_mass,
            mass_left=mass_left,
            steps=ms.step.numpy().copy(),
            status=status,
            reason=reason,
            x=self.x.copy(),
            deposit=np.where(inside, h, np.nan),
            precision=num.precision,
            device=self.device,
            runout_threshold=num.runout_threshold,
            geometry=num.geometry,
            snapshots=self._snapshots(status, h, inside),
            friction_law=self.rheology.law,
            shape_factor=float(self.rheology.shape_factor),
            **self._refailure_results(runout, h_inside),
        )

    def _refailure_results(self, runout, h_inside) -> dict:
        """Refailure events, the front's first arrest and interior maxima of the deposit."""
        ms, dx = self.member_state, self.numerics.dx
        count = ms.refailure_count.numpy().copy()
        refailed = count > 0
        start = ms.refailure_start_cell.numpy()
        lo, hi = ms.refailure_min_cell.numpy(), ms.refailure_max_cell.numpy()
        front = ms.front_arrest_cell.numpy()
        first = np.where(front >= 0, (front + 1) * dx, np.nan)
        peak_x, peak_rise = deposit_interior_maximum(h_inside, self.x, self.numerics.runout_threshold)
        return dict(
            refailure_count=count,
            surge_count=ms.surge_count.numpy().copy(),
            t_refailure=ms.t_refailure.numpy().copy(),
            x_refailure=np.where(refailed, (start + 0.5) * dx, np.nan),
            refailure_x_min=np.where(refailed, lo * dx, np.nan),
            refailure_x_max=np.where(refailed, (hi + 1) * dx, np.nan),
            t_refailure_end=ms.t_refailure_end.numpy().copy(),
            runout_first_arrest=first,
            t_first_arrest=ms.t_front_arrest.numpy().copy(),
            runout_extension=runout - first,
            deposit_peak_x=peak_x,
            deposit_peak_rise=peak_rise,
        )

    def _snapshots(self, status, h_final, inside) -> "Snapshots | None":
        times = self.snapshot_times
        if times.size == 0:
            return None
        h = self.snapshot_h.numpy().astype(np.float64)
        q = self.snapshot_q.numpy().astype(np.float64)
        # a member that arrested before a snapshot time is at rest there: its final state
        arrested = np.isin(status, (Status.ARRESTED, Status.LEFT_CHUTE))
        missing = np.isnan(h[:, :, 0]) & arrested[:, None]
        h = np.where(missing[:, :, None], h_final[:, None, :], h)
        q = np.where(missing[:, :, None], 0.0, q)
        h = np.where(inside[:, None, :], h, np.nan)
        h_dry = self.numerics.dry_depth
        u = np.where(h > h_dry, q / np.where(h > h_dry, h, 1.0), 0.0)
        u = np.where(np.isnan(h), np.nan, u)
        dx = self.numerics.dx
        flat = np.nan_to_num(h).reshape(-1, h.shape[2])
        front = threshold_runout(flat, dx, self.numerics.runout_threshold).reshape(h.shape[:2])
        tip = threshold_runout(flat, dx, h_dry).reshape(h.shape[:2])
        unknown = np.isnan(h[:, :, 0])
        return Snapshots(times=times.copy(), x=self.x.copy(), h=h, u=u,
                         front=np.where(unknown, np.nan, front), tip=np.where(unknown, np.nan, tip))


# --------------------------------------------------------------------------- SlumpSolver's builders
# Each builds one part of a solver's device state; SlumpSolver.__init__ calls them in this order.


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
    n_cells = np.maximum(np.rint(members.domain_length * numerics.cells_per_lock),
                         numerics.cells_per_lock).astype(np.int32)
    n_max = int(n_cells.max())
    x = (np.arange(n_max) + 0.5) * dx

    if initial_depth is None:
        h0 = np.zeros((n, n_max), dtype=npdt)
        h0[:, : numerics.cells_per_lock] = 1.0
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


def build_member_struct(members: MemberParameters, numerics: Numerics, closure: ClosureParameters,
                        state: InitialState, collapsing, device: str) -> kernels.Members:
    """The per-member arrays every kernel reads: parameters, clocks, status and the closure's
    per-member parameters. The bed, refailure and snapshot fields are added by
    ``add_bed_fields``, ``add_refailure_fields`` and ``add_snapshot_fields``."""
    f64 = lambda a: _f64(a, device)  # noqa: E731
    i32 = lambda a: _i32(a, device)  # noqa: E731
    n = members.n_members
    dx = numerics.dx
    q0 = state.q0
    ms = kernels.Members()
    zeros = np.zeros(n)
    ms.gravity_term = f64(members.gravity_term)
    ms.friction_term = f64(members.friction_term)
    ms.n_cells = i32(state.n_cells)
    ms.t_max = f64(members.t_max)
    ms.lock_mass = f64(state.lock_mass)
    ms.t = f64(zeros)
    with np.errstate(divide="ignore"):
        dt0 = np.minimum(numerics.cfl * dx / state.speed0, members.t_max)
    dt0 = np.where(collapsing, np.minimum(dt0, numerics.cfl * dx / 3.0), dt0)
    ms.dt = f64(dt0)
    ms.step = i32(zeros)
    ms.status = i32(zeros)
    ms.reason = i32(zeros)
    ms.wet_end = i32(state.wet_end)
    ms.mass_out = f64(zeros)
    ms.outflow_step = f64(zeros)
    ms.was_at_rest = i32(np.all(q0 == 0, axis=1))
    ms.rest_since = f64(zeros)
    ms.wall_moving = i32(q0[:, 0] != 0)
    ms.wall_changed = i32(zeros)
    ms.t_wall_arrest = f64(np.full(n, np.nan))
    ms.t_stop = f64(np.full(n, np.nan))
    ms.depth_changed = i32(zeros)
    ms.depth_steady_since = f64(zeros)
    ms.speed_next = f64(zeros)
    ms.q_abs_max = f64(zeros)
    ms.h_min = f64(zeros)
    ms.wet_next = i32(zeros)
    for name in ("static_increment", "friction_increment", "inertial_scale",
                 "inertial_number_0", "froude_scale", "flow_rule_beta", "stop_length",
                 "hysteresis_exponent", "collapse_time"):
        setattr(ms, name, f64(getattr(closure, name)))
    if np.any(collapsing):  # keep the wet region over the lock while it is fed
        ms.wet_end = i32(np.where(collapsing, numerics.cells_per_lock - 1, state.wet_end))
    return ms


def add_bed_fields(ms: kernels.Members, bed: BedFriction | None, closure: ClosureParameters,
                   members: MemberParameters, n_cells: np.ndarray, dx: float, device: str) -> int:
    """The bed-friction field, the slip-event table and the time until which a member may not
    stop (collapse, slips); placeholders without a bed. Returns the slip events per member."""
    n = members.n_members
    if bed is not None:
        ms.friction_field = friction_fields.friction_increment_field(bed, n_cells, dx, device)
    else:
        ms.friction_field = wp.zeros((n, 1), dtype=wp.float64, device=device)
    n_slip = 0
    hold = closure.collapse_time.copy()
    if bed is not None and bed.has_slips:
        table = friction_fields.slip_event_table(bed, members.domain_length)
        n_slip = table.shape[1] // 5
        ms.slip_events = _f64(table, device)
        ends = table[:, 1::5]
        hold = np.maximum(hold, np.where(np.isfinite(ends), ends, 0.0).max(axis=1))
    else:
        ms.slip_events = wp.zeros((n, 5), dtype=wp.float64, device=device)
    ms.hold_until = _f64(hold, device)
    return n_slip


def add_refailure_fields(ms: kernels.Members, rheology: Rheology, initial_deposit: bool,
                         h0: np.ndarray, h_dry: float, device: str) -> None:
    """Per-cell rest bookkeeping (only when the rheology tracks refailure) and the per-member
    refailure and front-arrest records."""
    i32 = lambda a: _i32(a, device)  # noqa: E731
    f64 = lambda a: _f64(a, device)  # noqa: E731
    n, n_max = h0.shape
    zeros = np.zeros(n)
    track = int(rheology.track_refailure)
    cell_shape = (n, n_max) if track else (n, 1)
    if track and initial_deposit:
        state = np.where(h0 > h_dry, kernels.CELL_DEPOSITED, kernels.CELL_UNTOUCHED)
        ms.cell_state = i32(state)
        ms.rest_start = f64(np.full(cell_shape, -np.inf))
    else:
        ms.cell_state = wp.zeros(cell_shape, dtype=wp.int32, device=device)
        ms.rest_start = wp.zeros(cell_shape, dtype=wp.float64, device=device)
    none = np.full(n, kernels.NO_CELL)
    ms.remob_new = i32(zeros)
    ms.remob_new_min = i32(none)
    ms.remob_new_max = i32(np.full(n, -1))
    ms.remob_moving = i32(zeros)
    ms.front_next = i32(np.full(n, -1))
    ms.moving_end = i32(np.full(n, -1))
    ms.refailure_count = i32(zeros)
    ms.surge_count = i32(zeros)
    ms.in_refailure = i32(zeros)
    ms.t_refailure = f64(np.full(n, np.nan))
    ms.refailure_start_cell = i32(np.full(n, -1))
    ms.refailure_min_cell = i32(none)
    ms.refailure_max_cell = i32(np.full(n, -1))
    ms.t_refailure_end = f64(np.full(n, np.nan))
    ms.front_rest_cell = i32(np.full(n, -1))
    ms.front_rest_since = f64(zeros)
    ms.front_arrest_cell = i32(np.full(n, -1))
    ms.t_front_arrest = f64(np.full(n, np.nan))


def add_snapshot_fields(ms: kernels.Members, snapshot_times, state: InitialState, dtype,
                        device: str) -> tuple[np.ndarray, wp.array, wp.array]:
    """Snapshot buffers, shape (member, snapshot, cell) (NaN until recorded; t = 0 copied from
    the initial state), and each member's snapshot cursor; a first step that would pass the
    first snapshot is shortened to land on it. Returns (sorted times, h buffer, q buffer)."""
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
    ms.next_snapshot = i32(np.full(n, initial))
    ms.landing = i32(np.zeros(n))
    ms.snapshot_pending = i32(np.full(n, -1))
    if initial < n_snap:  # the first step may already have to land on a snapshot
        first_dt = ms.dt.numpy()
        land = first_dt >= times[initial]
        ms.dt = _f64(np.where(land, times[initial], first_dt), device)
        ms.landing = i32(land)
    return times, snapshot_h, snapshot_q


def build_step_constants(numerics: Numerics, rheology: Rheology, bed: BedFriction | None,
                         snapshot_times: np.ndarray, n_slip: int, device: str) -> kernels.StepConstants:
    """The scalars every member of a solve shares (kernel arguments)."""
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
    c.has_field = int(bed is not None)
    c.n_slip_max = n_slip
    c.track_refailure = int(rheology.track_refailure)
    c.refailure_min_rest = float(rheology.refailure_min_rest)
    c.runout_threshold = float(numerics.runout_threshold)
    c.collapse_cells = int(numerics.cells_per_lock)
    c.mu_i_cutoff = float(rheology.mu_i_cutoff)
    c.steady_depth_time = float(rheology.steady_depth_time)
    return c


def cell_volumes(x: np.ndarray, dx: float, geometry: str) -> np.ndarray:
    """Volume of each cell per unit width (planar) or per radian (axisymmetric), over dx."""
    return np.ones_like(x) if geometry == "planar" else x.copy()


def layer_mass(h: np.ndarray, cell_volume: np.ndarray, dx: float) -> np.ndarray:
    """Mass of each member's layer, shape (member,). A sequential sum, so trailing empty
    cells (the padding of shorter members in a batch) never change the result."""
    return np.cumsum(h * cell_volume, axis=1)[:, -1] * dx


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


def solve(members: MemberParameters, numerics: Numerics = Numerics(), device: str | None = None,
          progress: Callable[[int, int], None] | None = None, **initial) -> SolveResult:
    """Solve every member to its stop and return the per-member results."""
    return SlumpSolver(members, numerics, device, **initial).run(progress)
