"""The core solver against exact solutions, conservation, invariances and convergence."""

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics, SlumpCase, Status, solve
from slumpwarp.theory.analytic import front_position, ritter_fan, runout_exact


def observed_order(values):
    """Order p and Richardson limit from three values at dx, dx/2, dx/4."""
    a, b, c = values
    p = np.log2((b - a) / (c - b))
    return p, c + (c - b) / (2 ** p - 1)


def test_ritter_fan_first_order_in_l1(device):
    """eps = 0 dam break before the rarefaction reflects from the wall (t < 1)."""
    errors = []
    for n in (25, 50, 100):
        r = solve(MemberParameters(0.0, 0.0, 4.0, 0.8), Numerics(cells_per_lock=n), device=device)
        assert r.status[0] == Status.LIMIT_REACHED
        exact = ritter_fan(r.x, 0.8).h
        errors.append(np.sum(np.abs(r.deposit[0] - exact)) / n)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # kinks at both ends of the fan limit any scheme to first order in L1
    assert np.all(orders > 0.9), orders
    assert errors[-1] < 6e-3


@pytest.mark.slow
def test_threshold_runout_converges_to_exact_runout():
    """The runout converges (slowly: h ~ (x_f - x)^2 at the tip, order 1/2) to 1 + 2/eps^3.

    The observed order is checked; the limit is extrapolated with the tip's order 1/2, since
    the fitted one moves with the runout's quantisation to whole cells (0.45 from 200/400/800
    cells per lock, 0.68 from 100/200/400) and a Richardson step with it overshoots by 1%."""
    eps = 1.0
    runouts = [solve(MemberParameters.from_eps([eps]),
                     Numerics(cells_per_lock=n, runout_threshold=1e-6, h_dry=1e-12),
                     device="cpu").runout[0] for n in (200, 400, 800)]
    assert runouts[0] < runouts[1] < runouts[2] < runout_exact(eps)
    p, _ = observed_order(runouts)
    assert 0.3 < p < 0.9, p
    limit = runouts[2] + (runouts[2] - runouts[1]) / (np.sqrt(2.0) - 1.0)
    assert abs(limit - runout_exact(eps)) / runout_exact(eps) < 0.01, limit


@pytest.mark.slow
def test_front_trajectory_converges_to_exact():
    """x_f(t) = 1 + 2t - eps^3 t^2 / 2 while the front moves (stopped at t_max = 1.5)."""
    eps, t = 0.7, 1.5
    fronts = []
    for n in (200, 400, 800):
        members = MemberParameters(0.0, eps ** 3, 10.0, t)
        r = solve(members, Numerics(cells_per_lock=n, runout_threshold=1e-6, h_dry=1e-12), device="cpu")
        assert r.status[0] == Status.LIMIT_REACHED
        fronts.append(r.runout[0])
    exact = float(front_position(t, eps))
    p, _ = observed_order(fronts)
    assert fronts[0] < fronts[1] < fronts[2] < exact
    assert 0.2 < p < 0.9, p
    # the threshold front of a tip h ~ (x_f - x)^2 converges at order 1/2: extrapolate with it
    # (the observed order of three grids is itself ill-conditioned at p ~ 1/2)
    limit = fronts[2] + (fronts[2] - fronts[1]) / (2 ** 0.5 - 1)
    assert abs(limit - exact) / exact < 0.01, (limit, exact, p)


def test_mass_conserved_and_depth_nonnegative(device, precision):
    r = solve(MemberParameters.from_eps([0.4, 0.7, 1.0]),
              Numerics(cells_per_lock=40, precision=precision), device=device)
    assert np.all(r.status == Status.ARRESTED), r.status_names()
    tol = 1e-13 if precision == "float64" else 2e-5
    assert np.max(np.abs(r.mass_error)) < tol, r.mass_error
    assert np.nanmin(r.deposit) >= 0.0


@pytest.mark.parametrize("gradient_factor, stays", [(0.9, True), (1.3, False)])
def test_deposit_below_friction_angle_stays_exactly_at_rest(device, precision, gradient_factor, stays):
    """A linear deposit on a slope: at rest while the driving force is below friction."""
    eps3, gravity = 0.2, 0.3
    n = 40
    x = (np.arange(5 * n) + 0.5) / n
    # the deposit's edge on a cell boundary: a partly filled tip cell feels a larger
    # discrete pressure force than the continuum (it would creep by up to a cell)
    h0 = np.maximum(gradient_factor * eps3 * (2.5 - x), 0.0)
    members = MemberParameters(gravity, gravity + eps3, 5.0, 50.0)
    numerics = Numerics(cells_per_lock=n, precision=precision)
    r = solve(members, numerics, device=device, initial_depth=h0)
    dtype = np.float32 if precision == "float32" else np.float64
    unchanged = np.array_equal(r.deposit[0], h0.astype(dtype).astype(np.float64))
    if stays:
        assert unchanged and r.status[0] == Status.ARRESTED and r.t_stop[0] == 0.0
    else:
        assert not unchanged and r.t_stop[0] > 0.0


def test_member_alone_equals_member_in_batch_of_1000():
    rng = np.random.default_rng(3)
    eps = rng.uniform(0.7, 1.2, 1000)
    numerics = Numerics(cells_per_lock=8)
    batch = solve(MemberParameters.from_eps(eps), numerics, device="cpu")
    for k in (0, 517, 999):
        alone = solve(MemberParameters.from_eps(eps[k:k + 1]), numerics, device="cpu")
        for name in ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "steps", "status"):
            np.testing.assert_array_equal(getattr(alone, name)[0], getattr(batch, name)[k], err_msg=name)
        width = alone.deposit.shape[1]
        np.testing.assert_array_equal(alone.deposit[0], batch.deposit[k, :width])


def test_same_eps_gives_same_dimensionless_results():
    """Two dimensional cases with the same eps (and chute in lock lengths) agree."""
    a = SlumpCase(slope_deg=10.0, lock_length=0.1, lock_height=0.1, delta_deg=21.0, phi_deg=25.5,
                  chute_length=1.0)
    h0_b = 0.1 * (np.tan(np.radians(24.0)) - np.tan(np.radians(15.0))) / (
        np.tan(np.radians(21.0)) - np.tan(np.radians(10.0))) * a.K / SlumpCase(
        slope_deg=15.0, lock_length=0.1, lock_height=1.0, delta_deg=24.0, phi_deg=30.0).K
    b = SlumpCase(slope_deg=15.0, lock_length=0.1, lock_height=float(h0_b), delta_deg=24.0,
                  phi_deg=30.0, chute_length=1.0)
    assert abs(a.eps - b.eps) < 1e-12 and abs(a.gravity_term - b.gravity_term) > 0.1
    r = solve(MemberParameters.from_cases([a, b]), Numerics(cells_per_lock=40), device="cpu")
    assert np.all(r.status == Status.ARRESTED)
    np.testing.assert_allclose(r.h_inf[0], r.h_inf[1], rtol=1e-9)
    np.testing.assert_allclose(r.runout_mass99[0], r.runout_mass99[1], rtol=1e-9)
    np.testing.assert_allclose(r.deposit[0], r.deposit[1], atol=1e-9)


def test_float32_agrees_with_float64():
    members = MemberParameters.from_eps([0.5, 0.8])
    r64 = solve(members, Numerics(cells_per_lock=40), device="cpu")
    r32 = solve(members, Numerics(cells_per_lock=40, precision="float32"), device="cpu")
    np.testing.assert_allclose(r32.h_inf, r64.h_inf, rtol=2e-3)
    np.testing.assert_allclose(r32.runout_mass99, r64.runout_mass99, rtol=2e-3)
    assert np.all(np.abs(r32.runout - r64.runout) <= 2 / 40 + 1e-12)


@pytest.mark.slow
def test_kernel_shapes_agree_exactly():
    """One thread per member and one thread per cell run the same physics functions."""
    members = MemberParameters.from_eps([0.5, 0.9])
    out = [solve(members, Numerics(cells_per_lock=30, kernel_shape=s), device="cpu")
           for s in ("member", "lanes", "cell", "cell_split")]
    for other in out[1:]:
        for name in ("h_inf", "runout", "t_wall_arrest", "t_stop", "steps", "deposit", "mass_error"):
            np.testing.assert_array_equal(getattr(out[0], name), getattr(other, name), err_msg=name)


@pytest.mark.slow
def test_h_inf_observed_order_of_convergence():
    values = [solve(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=n),
                    device="cpu").h_inf[0] for n in (50, 100, 200)]
    p, limit = observed_order(values)
    assert 0.7 < p < 2.5, p
    assert abs(values[-1] - limit) / limit < 2e-3


def test_limits_and_sliding_members_are_reported():
    """A time limit gives limit_reached; delta < theta on a finite chute leaves the chute."""
    short = solve(MemberParameters.from_eps([0.5], t_max=2.0), Numerics(cells_per_lock=20), device="cpu")
    assert short.status_names() == ["limit_reached"] and short.reason_names() == ["time_limit"]
    sliding = solve(MemberParameters(0.5, 0.3, 6.0, 100.0), Numerics(cells_per_lock=20), device="cpu")
    assert sliding.status_names() == ["left_chute"]
    assert sliding.mass_left[0] > 0.99
    assert abs(sliding.mass_error[0]) < 1e-12


@pytest.mark.parametrize("shape", ["cell", "cell_split", "member"])
def test_advance_makes_exactly_the_steps_asked_for(device, shape):
    """advance(n) makes n steps, also the first time on CUDA (where it records a graph) and
    equal to n single steps bitwise."""
    from slumpwarp.core.solver import SlumpSolver
    members = MemberParameters.from_eps([0.5, 0.8])
    runs = []
    for chunks in ([6, 6, 6], [1] * 18):
        numerics = Numerics(cells_per_lock=16, kernel_shape=shape, steps_per_sync=chunks[0])
        solver = SlumpSolver(members, numerics, device)
        for n in chunks:
            solver.advance(n)
        assert np.all(solver.member_state.step.numpy() == 18)
        runs.append(solver.h.numpy())
    np.testing.assert_array_equal(runs[0], runs[1])
