"""The back wall and the reconstruction (issue 24 item 1): the wall's ghost cells, the
generalized minmod slope, and what they change: a wedge at the Coulomb bound holds or fails
in every cell, the wall cell included, and the wall-arrest time converges."""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from slumpwarp import MemberParameters, Numerics, Status, solve
from slumpwarp.bench.numpy_baseline import _limited_slope
from slumpwarp.core import kernels, physics
from slumpwarp.core.solver import SlumpSolver

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
wall_arrest_convergence = importlib.import_module("wall_arrest_convergence")


@wp.kernel
def _slope_kernel(a: wp.array(dtype=wp.float64), b: wp.array(dtype=wp.float64), theta: wp.float64,
                  out: wp.array(dtype=wp.float64)):
    k = wp.tid()
    out[k] = physics.limited_slope(a[k], b[k], theta)


@wp.kernel
def _ghost_kernel(h: wp.array2d(dtype=wp.float64), q: wp.array2d(dtype=wp.float64),
                  c: kernels.StepConstants, out: wp.array2d(dtype=wp.float64)):
    k = wp.tid()  # cells -2 .. 1
    hk, qk = kernels.load_cell(h, q, 0, k - 2, h.shape[1], wp.float64(1e-10), c, c.left_boundary)
    out[k, 0] = hk
    out[k, 1] = qk


def _minmod(a, b):
    return np.where(a * b <= 0, 0.0, np.where(np.abs(a) < np.abs(b), a, b))


@pytest.mark.parametrize("theta", [1.0, 1.3, 2.0])
def test_limited_slope_matches_oracle(theta):
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(2, 400))
    a[:20] = b[:20]  # equal differences: the central value
    b[20:40] = 0.0
    out = wp.zeros(400, dtype=wp.float64, device="cpu")
    wp.launch(_slope_kernel, dim=400, inputs=[wp.array(a, device="cpu"), wp.array(b, device="cpu"),
                                              theta, out], device="cpu")
    np.testing.assert_array_equal(out.numpy(), _limited_slope(a, b, theta))
    if theta == 1.0:
        np.testing.assert_array_equal(out.numpy(), _minmod(a, b))  # minmod, bitwise
    low = np.minimum(np.abs(a), np.abs(b))
    # between neighbours: |slope| <= theta min(|a|, |b|), never above the central difference
    assert np.all(np.abs(out.numpy()) <= theta * low + 1e-15)
    assert np.all(np.abs(out.numpy()) <= 0.5 * np.abs(a + b) + 1e-15)


@pytest.mark.parametrize("axisymmetric", [0, 1])
def test_wall_ghost_cells(axisymmetric):
    """Planar: depth extrapolated from cells 0 and 1 (clipped at 0), velocity reversed.
    Axisymmetric: r = 0 is a symmetry point, so depth mirrored (even), velocity odd."""
    for h_cells in ([0.8, 0.7, 0.5], [0.2, 0.5, 0.6]):  # the second clips ghost -2 at 0
        h = np.array([h_cells])
        q = np.array([[0.3, 0.6, 0.2]])
        out = wp.zeros((4, 2), dtype=wp.float64, device="cpu")
        c = kernels.StepConstants()
        c.axisymmetric = axisymmetric
        c.left_boundary = kernels.BOUNDARY_WALL
        wp.launch(_ghost_kernel, dim=4, inputs=[wp.array(h, device="cpu"), wp.array(q, device="cpu"),
                                                c, out], device="cpu")
        got = out.numpy()
        h0, h1 = h[0, 0], h[0, 1]
        u0, u1 = q[0, 0] / h0, q[0, 1] / h1
        if axisymmetric:
            expected_h = [h1, h0]
        else:
            expected_h = [max(h0 + 2 * (h0 - h1), 0.0), max(h0 + (h0 - h1), 0.0)]
        np.testing.assert_allclose(got[:2, 0], expected_h, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[:2, 1], [-u1 * expected_h[0], -u0 * expected_h[1]],
                                   rtol=0, atol=1e-15)
        np.testing.assert_array_equal(got[2:], np.stack([h[0, :2], q[0, :2]], axis=1))


def _wedge(n, slope):
    """A wedge h = slope (2.5 - x) against the wall, its edge on a cell boundary."""
    x = (np.arange(5 * n) + 0.5) / n
    return np.maximum(slope * (2.5 - x), 0.0)


@pytest.mark.parametrize("n", [10, 20, 40, 80])
def test_wedge_inside_the_coulomb_bound_stays_exactly_at_rest(n):
    """1% inside |h_x + tan(theta) S| <= tan(delta) S: an exact discrete steady state (one
    step changes no bit, so no later step does: the time limit of 1e3 is never needed)."""
    eps3, gravity = 0.2, 0.3
    h0 = _wedge(n, 0.99 * eps3)
    members = MemberParameters(gravity, gravity + eps3, 5.0, 1.0e3)
    solver = SlumpSolver(members, Numerics(cells_per_lock=n), "cpu", initial_depth=h0)
    solver.advance(3)
    np.testing.assert_array_equal(solver.h.numpy()[0], h0)
    assert np.all(solver.q.numpy() == 0.0)
    r = solve(members, Numerics(cells_per_lock=n), device="cpu", initial_depth=h0)
    assert r.status[0] == Status.ARRESTED and r.t_stop[0] == 0.0


@pytest.mark.parametrize("n", [10, 20, 40, 80])
def test_wedge_outside_the_coulomb_bound_fails_in_every_cell_at_the_first_step(n):
    """1% outside the bound: every cell of the wedge moves in the first step, the wall cell
    included (a mirrored wall depth gave it half the pressure force, s h / 2, so it held);
    only the tip cell, whose discrete force is below the continuum's, holds."""
    eps3, gravity = 0.2, 0.3
    h0 = _wedge(n, 1.01 * eps3)
    members = MemberParameters(gravity, gravity + eps3, 5.0, 1.0e3)
    solver = SlumpSolver(members, Numerics(cells_per_lock=n), "cpu", initial_depth=h0)
    solver.advance(1)
    q = solver.q.numpy()[0]
    wet = int(np.count_nonzero(h0))
    assert np.all(q[:wet - 1] > 0.0), np.flatnonzero(q[:wet - 1] <= 0.0)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_a_resting_wedge_fails_only_beyond_its_static_margin(precision):
    """physics.static_friction: a wedge whose drive exceeds its Coulomb bound by 4e-7 of it
    (below the margin STATIC_FRICTION_FACTOR - 1 = 1e-6) stays exactly at rest; by 4e-6, every
    cell but the tip fails in the first step (before the margin both failed). The NumPy
    baseline and the numba loop give the kernels' bits in both cases (float32: the same
    operations, whichever side of the margin round-off puts a cell)."""
    from slumpwarp.bench import numba_baseline, numpy_baseline
    n, eps3, gravity = 20, 0.2, 0.3
    friction = gravity + eps3
    dtype = np.float32 if precision == "float32" else np.float64
    for excess, holds in ((4e-7, True), (4e-6, False)):
        # drive / bound = (G + s) / F = 1 + excess for the wedge slope s
        h0 = _wedge(n, eps3 + excess * friction).astype(dtype)
        members = MemberParameters(gravity, friction, 5.0, 1.0e3)
        numerics = Numerics(cells_per_lock=n, precision=precision)
        solver = SlumpSolver(members, numerics, "cpu", initial_depth=h0)
        solver.advance(1)
        h, q = solver.h.numpy()[0], solver.q.numpy()[0]
        if precision == "float64":
            wet = int(np.count_nonzero(h0))
            if holds:
                np.testing.assert_array_equal(h, h0)
                assert np.all(q == 0.0)
            else:
                assert np.all(q[:wet - 1] > 0.0), np.flatnonzero(q[:wet - 1] <= 0.0)
        baselines = [numpy_baseline] + ([numba_baseline] if numba_baseline.available() else [])
        for baseline in baselines:
            h_b, q_b = h0[None, :].copy(), np.zeros((1, h0.size), dtype=dtype)
            baseline.advance(h_b, q_b, np.array([gravity]), np.array([friction]), numerics.dx,
                             numerics.cfl, dtype(numerics.dry_depth), 1)
            np.testing.assert_array_equal(h_b[0], h, err_msg=baseline.__name__)
            np.testing.assert_array_equal(q_b[0], q, err_msg=baseline.__name__)


def test_wall_arrest_time_converges():
    """t_wall_arrest at eps = 0.5 differs by < 0.5% between 50 and 100 cells per lock (with
    the mirrored wall depth: 5.372 and 5.510, 2.5%)."""
    runs = [solve(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=n), device="cpu")
            for n in (50, 100)]
    t50, t100 = (r.t_wall_arrest[0] for r in runs)
    assert abs(t50 - t100) < 0.005 * t100, (t50, t100)
    h50, h100 = (r.h_inf[0] for r in runs)
    assert abs(h50 - h100) < 0.003 * h100


def _wall_arrest_times(eps, cells, precision):
    """t_wall_arrest of the members eps at each grid, shape (grid, member), as
    scripts/wall_arrest_convergence.py solves them."""
    return np.array([wall_arrest_convergence.wall_arrest_times(eps, n, precision, "cpu")
                     for n in cells])


def test_wall_arrest_time_converges_at_first_order_inside_the_step():
    """t_wall_arrest, resolved inside the step that stopped the wall cell, converges
    monotonically at first order at eps = 0.5 and 0.8 on 25/50/100/200 cells per lock (the end
    of a step had a jitter of a step: at eps = 0.5 and 50/100/200 the differences were not
    monotone, 1.43665, 1.43661, 1.43686 in t eps^2). float32 gives the same times to 2e-4
    (its arrest balances round-off of the float32 state)."""
    eps = np.array([0.5, 0.8])
    cells = (25, 50, 100, 200)
    times = _wall_arrest_times(eps, cells, "float64")
    steps = np.diff(times, axis=0)
    assert np.all(steps > 0), times  # monotone: rising under refinement
    orders = np.log2(steps[:-1] / steps[1:])
    assert np.all((orders > 0.8) & (orders < 1.2)), orders
    times32 = _wall_arrest_times(eps, cells, "float32")
    np.testing.assert_allclose(times32, times, rtol=2e-4)
