"""Stochastic bed-friction fields, one per member, drawn by Warp kernels on the CPU and copied to
the solver's device.

    xi = unit_field(bed, n_cells, dx, device="cpu")               # (member, cell) cell averages of xi
    increment = friction_increment_field(bed, n_cells, dx, device)  # wp.array2d for the solver

The bed exists independently of the grid (issue 16). delta(x) = delta_mean + std xi(x)
[degrees], x the position along the chute (lock lengths here; the ensemble converts from
metres by x0), xi a zero-mean, unit-variance Gaussian field defined on a fixed reference
grid of spacing ``ds = bed.smallest_scale`` starting at the back wall x = 0: xi is
piecewise constant, xi(x) = xi_j on [j ds, (j + 1) ds), with

* ``"exponential"``, corr(xi_j, xi_k) = exp(-|j - k| ds / length): an AR(1) recursion,
  xi_0 = eta_0, xi_j = a xi_{j-1} + (1 - a^2)^(1/2) eta_j with a = exp(-ds / length);
* ``"gaussian"``, corr = exp(-((j - k) ds / length)^2): a discrete convolution of white
  noise with w_i = exp(-2 (i ds / length)^2), |i| <= J = ceil(3 length / ds), normalised
  by (sum w_i^2)^(1/2) (exact up to the kernel's truncation at 3 length, where w = e^-18).

The reference grid depends only on (length, smallest_scale), never on the solver's
cells: a solver cell [i dx, (i + 1) dx) gets the exact average of the function over the
cell (the sum of the reference values weighted by their overlap with the cell). So a
coarse cell is the mean of the finer cells it contains, to round-off, at any resolution,
and below ds the grid resolves the same function ever more finely (no new weak patches).
``unit_field`` returns the cell averages of xi; the solver's ``friction_increment_field``
is the cell average of the friction-number increment S (tan delta(x) - tan delta_mean)
(the quantity the momentum balance integrates over the cell), exactly 0 where std = 0,
so std = 0 is bit for bit the core solver.

Random numbers: member k's white noise eta(j) (j = reference index, negative j for the
convolution's left margin) is ``wp.randn(wp.rand_init(s_k, j))`` with the member seed
``s_k = wp.randi(wp.rand_init(seed, member_index[k]))``: a member's field depends only
on (seed, its global member index, length, smallest_scale), never on the batch it is
solved in nor on the grid, nor on the device: ``unit_field`` and
``friction_increment_field`` always run these kernels on the CPU and copy the result to
the device asked for. (``wp.randn`` is float32, and its logarithm and cosine differ between
the CPU and CUDA by a float32 unit in the last place: fields drawn on a card differed from
the CPU's by up to 4e-9, which moved rough-bed deposits by up to 0.49% in h_inf against
1e-15 elsewhere; scripts/gpu_rough_bed.py, docs/performance.md.)
"""

from __future__ import annotations

import logging

import numpy as np
import warp as wp

from .parameters import ParameterError
from .rheology import BedFriction

log = logging.getLogger(__name__)

MAX_REFERENCE_CELLS = 20_000_000  # reference values per member, at most


@wp.func
def member_seed(seed: int, member_index: int):
    state = wp.rand_init(seed, member_index)
    return wp.randi(state)


@wp.func
def white_noise(seed_k: int, j: int):
    state = wp.rand_init(seed_k, j)
    return wp.float64(wp.randn(state))


@wp.kernel(enable_backward=False)
def exponential_field_kernel(member_index: wp.array(dtype=wp.int32), seed: int,
                             length: wp.array(dtype=wp.float64), n_ref: wp.array(dtype=wp.int32),
                             spacing: wp.array(dtype=wp.float64), xi: wp.array2d(dtype=wp.float64)):
    """AR(1) along the reference grid, one thread per member."""
    m = wp.tid()
    s_k = member_seed(seed, member_index[m])
    a = wp.exp(-spacing[m] / length[m])
    b = wp.sqrt(wp.float64(1.0) - a * a)
    value = white_noise(s_k, 0)
    xi[m, 0] = value
    for i in range(1, n_ref[m]):
        value = a * value + b * white_noise(s_k, i)
        xi[m, i] = value


@wp.kernel(enable_backward=False)
def noise_kernel(member_index: wp.array(dtype=wp.int32), seed: int,
                 half_width: wp.array(dtype=wp.int32), n_ref: wp.array(dtype=wp.int32),
                 eta: wp.array2d(dtype=wp.float64)):
    """White noise eta(j) for j in [-J, n + J) stored at column j + J (thread per column)."""
    m, col = wp.tid()
    J = half_width[m]
    if col >= n_ref[m] + 2 * J:
        return
    eta[m, col] = white_noise(member_seed(seed, member_index[m]), col - J)


@wp.kernel(enable_backward=False)
def gaussian_field_kernel(eta: wp.array2d(dtype=wp.float64), half_width: wp.array(dtype=wp.int32),
                          length: wp.array(dtype=wp.float64), n_ref: wp.array(dtype=wp.int32),
                          spacing: wp.array(dtype=wp.float64), xi: wp.array2d(dtype=wp.float64)):
    """xi_i = sum_j w_j eta(i + j) / (sum_j w_j^2)^(1/2), thread per (member, reference cell)."""
    m, i = wp.tid()
    if i >= n_ref[m]:
        return
    J = half_width[m]
    total = wp.float64(0.0)
    norm = wp.float64(0.0)
    for jj in range(2 * J + 1):
        j = jj - J
        r = wp.float64(j) * spacing[m] / length[m]
        w = wp.exp(wp.float64(-2.0) * r * r)
        total = total + w * eta[m, i + jj]
        norm = norm + w * w
    xi[m, i] = total / wp.sqrt(norm)


@wp.kernel(enable_backward=False)
def friction_increment_kernel(xi: wp.array2d(dtype=wp.float64), std_rad: wp.array(dtype=wp.float64),
                              delta_mean_rad: wp.array(dtype=wp.float64),
                              scale: wp.array(dtype=wp.float64), n_cells: wp.array(dtype=wp.int32),
                              out: wp.array2d(dtype=wp.float64)):
    """S (tan(delta_mean + std xi) - tan(delta_mean)) (angles in radians, the local angle
    clamped to [0, 1.5]); exactly 0 where std = 0."""
    m, i = wp.tid()
    if i >= n_cells[m] or std_rad[m] == wp.float64(0.0):
        out[m, i] = wp.float64(0.0)
        return
    mean = delta_mean_rad[m]
    local = wp.clamp(mean + std_rad[m] * xi[m, i], wp.float64(0.0), wp.float64(1.5))
    out[m, i] = scale[m] * (wp.tan(local) - wp.tan(mean))


@wp.kernel(enable_backward=False)
def cell_average_kernel(ref: wp.array2d(dtype=wp.float64), spacing: wp.array(dtype=wp.float64),
                        n_ref: wp.array(dtype=wp.int32), n_cells: wp.array(dtype=wp.int32),
                        dx: wp.float64, out: wp.array2d(dtype=wp.float64)):
    """The average over cell [i dx, (i + 1) dx) of the piecewise-constant reference function
    (value ref[m, j] on [j ds, (j + 1) ds)), thread per (member, cell); 0 beyond the cells."""
    m, i = wp.tid()
    if i >= n_cells[m]:
        out[m, i] = wp.float64(0.0)
        return
    t_lo = wp.float64(i) * dx / spacing[m]  # the cell's ends in reference cells
    t_hi = wp.float64(i + 1) * dx / spacing[m]
    j0 = wp.int32(wp.floor(t_lo))
    j1 = wp.min(wp.int32(wp.floor(t_hi)), n_ref[m] - 1)
    total = wp.float64(0.0)
    for j in range(j0, j1 + 1):
        a = wp.max(t_lo, wp.float64(j))
        b = wp.min(t_hi, wp.float64(j + 1))
        if b > a:
            total = total + ref[m, j] * (b - a)
    out[m, i] = total / (t_hi - t_lo)


def _half_widths(length: np.ndarray, spacing: np.ndarray) -> np.ndarray:
    return np.ceil(3.0 * length / spacing).astype(np.int32)


def _cells(bed: BedFriction, n_cells) -> np.ndarray:
    n_cells = np.broadcast_to(np.asarray(n_cells, dtype=np.int32), (bed.n_members,)).copy()
    if np.any(n_cells < 1):
        raise ParameterError("n_cells must be >= 1")
    return n_cells


def reference_cells(bed: BedFriction, n_cells, dx: float) -> np.ndarray:
    """Reference values each member needs to cover its n_cells cells of width dx."""
    n_ref = np.ceil(_cells(bed, n_cells) * float(dx) / bed.smallest_scale).astype(np.int64) + 1
    if int(n_ref.max()) > MAX_REFERENCE_CELLS:
        k = int(np.argmax(n_ref))
        raise ParameterError(f"smallest_scale = {bed.smallest_scale[k]:g} lock lengths needs {int(n_ref[k])} "
                             f"reference cells over the chute (at most {MAX_REFERENCE_CELLS}); raise it")
    return n_ref.astype(np.int32)


def reference_field(bed: BedFriction, n_ref, device: str = "cpu") -> wp.array:
    """xi on each member's reference grid (spacing bed.smallest_scale), wp.array2d
    (member, max reference cell) float64 (0 beyond a member's n_ref values)."""
    n_ref = np.asarray(n_ref, dtype=np.int32)
    n, n_max = bed.n_members, int(n_ref.max())
    arr = lambda a, dt: wp.array(np.ascontiguousarray(a), dtype=dt, device=device)  # noqa: E731
    index, cells = arr(bed.member_index, wp.int32), arr(n_ref, wp.int32)
    length, spacing = arr(bed.length, wp.float64), arr(bed.smallest_scale, wp.float64)
    xi = wp.zeros((n, n_max), dtype=wp.float64, device=device)
    if bed.covariance == "exponential":
        wp.launch(exponential_field_kernel, dim=n,
                  inputs=[index, int(bed.seed), length, cells, spacing, xi], device=device)
        return xi
    J = _half_widths(bed.length, bed.smallest_scale)
    if int(J.max()) > 100_000:
        raise ParameterError(f"correlation length {bed.length.max():g} is too long for "
                             f"smallest_scale = {bed.smallest_scale.min():g}")
    width = n_max + 2 * int(J.max())
    eta = wp.zeros((n, width), dtype=wp.float64, device=device)
    half = arr(J, wp.int32)
    wp.launch(noise_kernel, dim=(n, width), inputs=[index, int(bed.seed), half, cells, eta],
              device=device)
    wp.launch(gaussian_field_kernel, dim=(n, n_max), inputs=[eta, half, length, cells, spacing, xi],
              device=device)
    return xi


def _average(bed: BedFriction, ref: wp.array, n_ref, n_cells, dx: float, device: str) -> wp.array:
    n_cells = _cells(bed, n_cells)
    out = wp.zeros((bed.n_members, int(n_cells.max())), dtype=wp.float64, device=device)
    wp.launch(cell_average_kernel, dim=out.shape,
              inputs=[ref, wp.array(bed.smallest_scale, dtype=wp.float64, device=device),
                      wp.array(np.asarray(n_ref, dtype=np.int32), dtype=wp.int32, device=device),
                      wp.array(n_cells, dtype=wp.int32, device=device), float(dx), out], device=device)
    return out


def unit_field(bed: BedFriction, n_cells, dx: float, device: str = "cpu") -> wp.array:
    """Cell averages of the unit Gaussian field xi, wp.array2d (member, max cell) float64 (0
    beyond a member's cells). ``n_cells``: cells per member, shape (member,); cell i is
    [i dx, (i + 1) dx) in lock lengths."""
    n_ref = reference_cells(bed, n_cells, dx)
    return _to_device(_average(bed, reference_field(bed, n_ref), n_ref, n_cells, dx, "cpu"), device)


def friction_increment_field(bed: BedFriction, n_cells, dx: float, device: str = "cpu") -> wp.array:
    """Cell averages of S (tan delta(x) - tan delta_mean) per (member, cell), float64, for
    Members.friction_field (exactly 0 for members with std = 0)."""
    n_ref = reference_cells(bed, n_cells, dx)
    xi = reference_field(bed, n_ref)
    inc = wp.zeros(xi.shape, dtype=wp.float64, device="cpu")
    arr = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float64), dtype=wp.float64, device="cpu")  # noqa: E731
    wp.launch(friction_increment_kernel, dim=xi.shape,
              inputs=[xi, arr(np.radians(bed.std_deg)), arr(np.radians(bed.delta_mean_deg)), arr(bed.scale),
                      wp.array(n_ref, dtype=wp.int32, device="cpu"), inc], device="cpu")
    return _to_device(_average(bed, inc, n_ref, n_cells, dx, "cpu"), device)


def _to_device(field: wp.array, device: str) -> wp.array:
    """The CPU's field on ``device`` (the same bits: module docstring)."""
    return field if str(device) == "cpu" else wp.array(field.numpy(), dtype=wp.float64, device=device)


def slip_event_table(bed: BedFriction, domain_length) -> np.ndarray:
    """Slip events of each member, shape (member, 5 * max_slip_events) float64: per event
    (start, end, x_low, x_high, drop of the friction number), unused slots start at +inf.

    Member k's events come from ``np.random.default_rng([seed, member_index[k], 1])``:
    a Poisson number with mean slip_rate * slip_window * domain_length, start times
    uniform in [0, slip_window], centres uniform over the chute. The drop of the friction
    number is S (tan delta_mean - tan(delta_mean - slip_drop_deg)) (taken at delta_mean)."""
    n, k_max = bed.n_members, int(bed.max_slip_events)
    if bed.events is not None:
        return bed.events.reshape(n, -1).copy()
    table = np.zeros((n, 5 * k_max))
    table[:, 0::5] = np.inf
    table[:, 1::5] = np.inf
    domain_length = np.broadcast_to(np.asarray(domain_length, dtype=float), (n,))
    dropped = 0
    for k in range(n):
        if bed.slip_rate[k] <= 0 or bed.slip_window[k] <= 0 or bed.slip_drop_deg[k] <= 0:
            continue
        rng = np.random.default_rng([int(bed.seed), int(bed.member_index[k]), 1])
        count = rng.poisson(bed.slip_rate[k] * bed.slip_window[k] * domain_length[k])
        starts = np.sort(rng.uniform(0.0, bed.slip_window[k], count))
        centres = rng.uniform(0.0, domain_length[k], count)
        if count > k_max:
            dropped += count - k_max
        mean = np.radians(bed.delta_mean_deg[k])
        drop = bed.scale[k] * (np.tan(mean) - np.tan(max(mean - np.radians(bed.slip_drop_deg[k]), 0.0)))
        for e in range(min(count, k_max)):
            table[k, 5 * e: 5 * e + 5] = (starts[e], starts[e] + bed.slip_duration[k],
                                          centres[e] - 0.5 * bed.slip_size[k],
                                          centres[e] + 0.5 * bed.slip_size[k], drop)
    if dropped:
        log.warning("%d slip event(s) beyond max_slip_events = %d dropped",
                                            dropped, k_max)
    return table
