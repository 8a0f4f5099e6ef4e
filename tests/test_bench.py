"""The benchmark's NumPy baseline is the same scheme as the solver: bitwise equal results."""

import numpy as np
import pytest

from slumpwarp.bench import workloads


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_numpy_baseline_equals_the_solver(precision):
    dummy = workloads.Measurement("member", "cpu", precision, "steps", 1.0, 1.0, 1.0)
    out = workloads.numpy_comparison(precision, (6, 96, 8), dummy)
    assert out["numpy_equal_to_solver"] is True
    assert out["numpy_max_abs_depth_difference"] == 0.0


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_jax_baseline_equals_the_numpy_baseline(precision):
    """The JAX baseline (optional: skipped without JAX) runs the NumPy baseline's lines."""
    pytest.importorskip("jax")
    from slumpwarp.bench import jax_baseline, numpy_baseline
    n_members, n_cells, steps = 8, 128, 12
    dtype = np.float32 if precision == "float32" else np.float64
    x = (np.arange(n_cells) + 0.5) / 32
    h0 = np.broadcast_to(np.where(x < 1.0, 1.0, 0.05).astype(dtype), (n_members, n_cells)).copy()
    gravity, friction = np.full(n_members, 0.1), np.linspace(0.2, 1.0, n_members)
    args = (1 / 32, 0.45, 1e-6, steps)
    _, h_jax, q_jax = jax_baseline.time_advance(h0, gravity, friction, *args, repeats=1)
    h, q = h0.copy(), np.zeros_like(h0)
    numpy_baseline.advance(h, q, gravity, friction, args[0], args[1], dtype(args[2]), steps)
    tol = 1e-5 if precision == "float32" else 1e-12
    np.testing.assert_allclose(h_jax, h, atol=tol)
    np.testing.assert_allclose(q_jax, q, atol=tol)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_numba_baseline_is_bitwise_the_numpy_baseline(precision):
    """The numba loop (optional bench extra: skipped without numba) makes the NumPy
    baseline's operations in the same order: equal bits, through a lock that arrests on a
    resting film (friction both holding and yielding) and with the wall ghost at work."""
    pytest.importorskip("numba")
    from slumpwarp.bench import numba_baseline, numpy_baseline
    n_members, n_cells, steps = 6, 96, 30
    dtype = np.float32 if precision == "float32" else np.float64
    x = (np.arange(n_cells) + 0.5) / 32
    h0 = np.broadcast_to(np.where(x < 1.0, 1.0, 0.05).astype(dtype), (n_members, n_cells)).copy()
    h0[1, 40:] = 0.0  # a dry bed: the dry-front speeds
    gravity, friction = np.full(n_members, 0.1), np.linspace(0.2, 3.0, n_members)
    h, q = h0.copy(), np.zeros_like(h0)
    t = numpy_baseline.advance(h, q, gravity, friction, 1 / 32, 0.45, dtype(1e-6), steps)
    h_nb, q_nb = h0.copy(), np.zeros_like(h0)
    t_nb = numba_baseline.advance(h_nb, q_nb, gravity, friction, 1 / 32, 0.45, dtype(1e-6), steps)
    assert np.any(q != 0.0) and np.any(q[:, :40] == 0.0)  # moving and held cells both occur
    np.testing.assert_array_equal(h_nb, h)
    np.testing.assert_array_equal(q_nb, q)
    np.testing.assert_array_equal(t_nb, t)


def _moving_islands_on_a_slope(dtype):
    """Moving islands (both directions) between resting cells of an uneven layer on a slope
    (G = 0.3), with friction below and above gravity: resting/moving faces where material
    pours both ways, beds that hold their material and beds that do not. (The host computes
    the first step from the initial wave speed in float64: the fastest wave is sqrt(1) at rest,
    exact in float32 too, so that the first float32 step is the baseline's.)"""
    n_cells = 96
    x = (np.arange(n_cells) + 0.5) / 32
    h0 = (0.3 + 0.15 * np.sin(4.0 * x) + 0.05 * np.cos(11.0 * x)) * (x < 2.6)
    h0[:3] = 1.0
    q0 = np.zeros(n_cells)
    q0[(x > 0.3) & (x < 0.6)] = 0.08
    q0[(x > 1.2) & (x < 1.4)] = -0.05
    q0[(x > 1.9) & (x < 2.2)] = 0.03
    friction = np.array([0.1, 0.28, 0.32, 0.45, 0.9])
    gravity = np.full(friction.size, 0.3)
    return (gravity, friction, np.broadcast_to(h0.astype(dtype), (friction.size, n_cells)).copy(),
            np.broadcast_to((q0 * h0).astype(dtype), (friction.size, n_cells)).copy())


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_baselines_equal_every_kernel_shape_at_resting_moving_faces_on_a_slope(precision):
    """The NumPy baseline, the numba loop (when installed) and every kernel shape give the
    same bits through resting/moving faces on a slope, with friction above and below gravity
    (the steps workload of the other tests has moving cells pouring into resting ones only
    where friction holds the bed, and no moving islands to start with)."""
    from slumpwarp import MemberParameters, Numerics
    from slumpwarp.bench import numba_baseline, numpy_baseline
    from slumpwarp.core.solver import SlumpSolver
    dtype = np.float32 if precision == "float32" else np.float64
    gravity, friction, h0, q0 = _moving_islands_on_a_slope(dtype)
    steps = 40
    numerics = Numerics(cells_per_lock=32, precision=precision)
    h, q = h0.copy(), q0.copy()
    numpy_baseline.advance(h, q, gravity, friction, numerics.dx, numerics.cfl,
                           dtype(numerics.dry_depth), steps)
    assert np.any(q == 0.0) and np.any(q > 0.0) and np.any(q < 0.0)
    members = MemberParameters(gravity, friction, h0.shape[1] / 32, 1e9)
    for shape in ("member", "lanes", "cell", "cell_split"):
        solver = SlumpSolver(members, Numerics(cells_per_lock=32, precision=precision,
                                               kernel_shape=shape), "cpu",
                             initial_depth=h0[0], initial_discharge=q0[0])
        assert solver.kernel_shape == shape
        solver.advance(steps)
        np.testing.assert_array_equal(solver.h.numpy(), h)
        np.testing.assert_array_equal(solver.q.numpy(), q)
    if numba_baseline.available():
        h_nb, q_nb = h0.copy(), q0.copy()
        numba_baseline.advance(h_nb, q_nb, gravity, friction, numerics.dx, numerics.cfl,
                               dtype(numerics.dry_depth), steps)
        np.testing.assert_array_equal(h_nb, h)
        np.testing.assert_array_equal(q_nb, q)


def test_resized_fig4_spec_is_its_own_text():
    """bench --workload fig4 runs a resized copy of the file: its text must parse to the
    resized spec (the store records the text and verifies its arrays against it; a spec
    changed field by field failed with 'negative dimensions')."""
    from slumpwarp.bench.workloads import fig4_ensemble, resized_spec
    from slumpwarp.ensemble import load_spec
    from slumpwarp.ensemble.spec import parse_spec, spec_differences
    spec = load_spec(fig4_ensemble(None))
    small = resized_spec(spec, "float32", 64)
    assert small.numerics.numerics.precision == "float32"
    assert 32 <= small.n_members <= 96 and all(c.members >= 1 for c in small.cases)
    assert spec_differences(small, parse_spec(small.text)) == []
    assert spec_differences(spec, small)  # really another ensemble
