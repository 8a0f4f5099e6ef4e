"""Stochastic bed-friction fields drawn on the device (Warp), one per member.

    xi = unit_field(bed, n_cells, dx, device="cpu")               # (member, cell), N(0, 1)
    increment = friction_increment_field(bed, n_cells, dx, device)  # wp.array2d for the solver

delta(x) = delta_mean + std xi(x) [degrees], xi a stationary Gaussian field with zero
mean, unit variance and correlation rho(r):

* ``"exponential"``, rho(r) = exp(-|r| / length): an AR(1) recursion along x,
  xi_0 = eta_0, xi_i = a xi_{i-1} + (1 - a^2)^(1/2) eta_i with a = exp(-dx / length),
  exact on the grid (its cell-to-cell correlation is exactly a);
* ``"gaussian"``, rho(r) = exp(-(r / length)^2): a discrete convolution of white noise
  with the kernel w_j = exp(-2 (j dx / length)^2), |j| <= J = ceil(3 length / dx),
  normalised by (sum w_j^2)^(1/2); the self-convolution of w is the Gaussian rho
  (exact up to the kernel's truncation at 3 length, where w = e^-18).

Random numbers: member k's white noise eta(j) (j = cell index, negative j for the
convolution's left margin) is ``wp.randn(wp.rand_init(s_k, j))`` with the member seed
``s_k = wp.randi(wp.rand_init(seed, member_index[k]))``: a member's field depends only
on (seed, its global member index, its grid), never on the batch it is solved in.
The solver adds S (tan delta(x) - tan delta_mean) to each cell's friction number, so
std = 0 is exactly the core solver.
"""

from __future__ import annotations

import logging

import numpy as np
import warp as wp

from .parameters import ParameterError
from .rheology import BedFriction

log = logging.getLogger(__name__)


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
                             length: wp.array(dtype=wp.float64), n_cells: wp.array(dtype=wp.int32),
                             dx: wp.float64, xi: wp.array2d(dtype=wp.float64)):
    """AR(1) along x, one thread per member."""
    m = wp.tid()
    s_k = member_seed(seed, member_index[m])
    a = wp.exp(-dx / length[m])
    b = wp.sqrt(wp.float64(1.0) - a * a)
    value = white_noise(s_k, 0)
    xi[m, 0] = value
    for i in range(1, n_cells[m]):
        value = a * value + b * white_noise(s_k, i)
        xi[m, i] = value


@wp.kernel(enable_backward=False)
def noise_kernel(member_index: wp.array(dtype=wp.int32), seed: int,
                 half_width: wp.array(dtype=wp.int32), n_cells: wp.array(dtype=wp.int32),
                 eta: wp.array2d(dtype=wp.float64)):
    """White noise eta(j) for j in [-J, n + J) stored at column j + J (thread per column)."""
    m, col = wp.tid()
    J = half_width[m]
    if col >= n_cells[m] + 2 * J:
        return
    eta[m, col] = white_noise(member_seed(seed, member_index[m]), col - J)


@wp.kernel(enable_backward=False)
def gaussian_field_kernel(eta: wp.array2d(dtype=wp.float64), half_width: wp.array(dtype=wp.int32),
                          length: wp.array(dtype=wp.float64), n_cells: wp.array(dtype=wp.int32),
                          dx: wp.float64, xi: wp.array2d(dtype=wp.float64)):
    """xi_i = sum_j w_j eta(i + j) / (sum_j w_j^2)^(1/2), thread per (member, cell)."""
    m, i = wp.tid()
    if i >= n_cells[m]:
        return
    J = half_width[m]
    total = wp.float64(0.0)
    norm = wp.float64(0.0)
    for jj in range(2 * J + 1):
        j = jj - J
        r = wp.float64(j) * dx / length[m]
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


def _half_widths(length: np.ndarray, dx: float) -> np.ndarray:
    return np.ceil(3.0 * length / dx).astype(np.int32)


def unit_field(bed: BedFriction, n_cells, dx: float, device: str = "cpu") -> wp.array:
    """The unit Gaussian field xi, wp.array2d (member, max cell) float64 (0 beyond a member's
    cells). ``n_cells``: cells per member, shape (member,)."""
    n_cells = np.broadcast_to(np.asarray(n_cells, dtype=np.int32), (bed.n_members,)).copy()
    if np.any(n_cells < 1):
        raise ParameterError("n_cells must be >= 1")
    n, n_max = bed.n_members, int(n_cells.max())
    arr = lambda a, dt: wp.array(np.ascontiguousarray(a), dtype=dt, device=device)  # noqa: E731
    index, cells = arr(bed.member_index, wp.int32), arr(n_cells, wp.int32)
    length = arr(bed.length, wp.float64)
    xi = wp.zeros((n, n_max), dtype=wp.float64, device=device)
    if bed.covariance == "exponential":
        wp.launch(exponential_field_kernel, dim=n,
                  inputs=[index, int(bed.seed), length, cells, float(dx), xi], device=device)
        return xi
    J = _half_widths(bed.length, dx)
    if int(J.max()) > 100_000:
        raise ParameterError(f"correlation length {bed.length.max():g} is too long for dx = {dx:g}")
    width = n_max + 2 * int(J.max())
    eta = wp.zeros((n, width), dtype=wp.float64, device=device)
    half = arr(J, wp.int32)
    wp.launch(noise_kernel, dim=(n, width), inputs=[index, int(bed.seed), half, cells, eta],
              device=device)
    wp.launch(gaussian_field_kernel, dim=(n, n_max), inputs=[eta, half, length, cells, float(dx), xi],
              device=device)
    return xi


def friction_increment_field(bed: BedFriction, n_cells, dx: float, device: str = "cpu") -> wp.array:
    """S (tan delta(x) - tan delta_mean) per (member, cell), float64, for Members.friction_field."""
    xi = unit_field(bed, n_cells, dx, device)
    n_cells = np.broadcast_to(np.asarray(n_cells, dtype=np.int32), (bed.n_members,)).copy()
    out = wp.zeros(xi.shape, dtype=wp.float64, device=device)
    arr = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float64), dtype=wp.float64, device=device)  # noqa: E731
    wp.launch(friction_increment_kernel, dim=xi.shape,
              inputs=[xi, arr(np.radians(bed.std_deg)), arr(np.radians(bed.delta_mean_deg)), arr(bed.scale),
                      wp.array(n_cells, dtype=wp.int32, device=device), out], device=device)
    return out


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
