"""Tests of slumpwarp.theory.analytic: each asserts a property the formulas could fail."""

import numpy as np
import pytest

from slumpwarp.theory import analytic as an


def _pde_residuals(solution, x, t, dx, dt, eps3=0.0):
    """Central-difference residuals of h_t + (uh)_x = 0 and u_t + u u_x + h_x = -eps3."""
    centre = solution(x, t)
    east, west = solution(x + dx, t), solution(x - dx, t)
    later, earlier = solution(x, t + dt), solution(x, t - dt)
    h_t = (later.h - earlier.h) / (2 * dt)
    u_t = (later.u - earlier.u) / (2 * dt)
    flux_x = (east.u * east.h - west.u * west.h) / (2 * dx)
    h_x = (east.h - west.h) / (2 * dx)
    u_x = (east.u - west.u) / (2 * dx)
    return h_t + flux_x, u_t + centre.u * u_x + h_x + eps3


# ------------------------------------------------------------------ front


def test_front_trajectory_and_runout():
    eps = 0.7
    t_stop = an.front_arrest_time(eps)
    t = np.linspace(0.0, 1.5 * t_stop, 301)
    x_f = an.front_position(t, eps)
    assert an.front_position(t_stop, eps) == pytest.approx(an.runout_exact(eps), rel=1e-14)
    assert np.all(np.diff(x_f) >= -1e-14)  # never moves back
    assert np.allclose(x_f[t >= t_stop], an.runout_exact(eps))
    # dx_f/dt equals the front velocity
    moving = t[1:-1] < t_stop - 0.02
    dxdt = np.gradient(x_f, t)[1:-1]
    assert np.allclose(dxdt[moving], an.front_velocity(t[1:-1][moving], eps), atol=1e-10)
    assert np.all(an.front_velocity(t[t > t_stop], eps) == 0.0)


# ------------------------------------------------------------ Ritter fan


def test_ritter_fan_satisfies_shallow_water_equations():
    t = np.linspace(0.3, 0.95, 7)[:, None]
    s = np.linspace(-0.9, 1.9, 41)[None, :]  # strictly inside the fan
    x = 1 + s * t
    mass, momentum = _pde_residuals(an.ritter_fan, x, t, 1e-5, 1e-5)
    assert np.max(np.abs(mass)) < 1e-6
    assert np.max(np.abs(momentum)) < 1e-6


@pytest.mark.parametrize("t", [0.2, 0.7, 1.0])
def test_ritter_fan_conserves_mass(t):
    x = np.linspace(0.0, 1 + 2 * t + 0.5, 20001)
    assert np.trapezoid(an.ritter_fan(x, t).h, x) == pytest.approx(1.0, abs=1e-6)


def test_ritter_fan_region_of_validity():
    assert np.all(an.ritter_fan(np.linspace(0, 3, 50), 0.9).valid)
    later = an.ritter_fan(np.array([0.0, 0.5, an.first_reflected_characteristic(2.0) + 1e-9, 4.0]), 2.0)
    assert later.valid.tolist() == [False, False, True, True]


@pytest.mark.slow
def test_first_reflected_characteristic_is_a_c_plus_characteristic_of_the_fan():
    """Integrate dx/dt = u + sqrt(h) of the fan from the wall at t = 1 (RK4)."""
    t, x, dt = 1.0, 0.0, 1e-3

    def speed(x, t):
        fan = an.ritter_fan(x, t)
        return fan.u + np.sqrt(fan.h)

    while t < 8.0 - 1e-12:
        k1 = speed(x, t)
        k2 = speed(x + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = speed(x + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = speed(x + dt * k3, t + dt)
        x += dt * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        t += dt
    assert x == pytest.approx(float(an.first_reflected_characteristic(8.0)), abs=1e-8)
    # the printed 1 + 2t - 3 t^(2/3) is a different curve
    assert abs(x - (1 + 2 * 8.0 - 3 * 8.0 ** (2 / 3))) > 1.0


# ----------------------------------------------- eq. 2.13, interaction region


def test_eq_2_13_solves_the_euler_poisson_darboux_equation():
    alpha, beta, d = np.array([1.7, 0.9, 0.4]), np.array([-1.2, 0.1, 0.0]), 1e-4
    t = an.interaction_region_time
    t_a, t_b = an.interaction_region_time_gradient(alpha, beta)
    assert np.allclose(t_a, (t(alpha + d, beta) - t(alpha - d, beta)) / (2 * d), rtol=1e-6)
    assert np.allclose(t_b, (t(alpha, beta + d) - t(alpha, beta - d)) / (2 * d), rtol=1e-6)
    t_ab = (t(alpha + d, beta + d) - t(alpha + d, beta - d) - t(alpha - d, beta + d) + t(alpha - d, beta - d)) / (4 * d * d)
    assert np.allclose(t_ab, 1.5 * (t_a - t_b) / (alpha - beta), rtol=1e-5)


def test_eq_2_13_meets_the_fan_on_the_first_reflected_characteristic():
    beta = np.linspace(-1.99, 1.5, 9)
    t = an.interaction_region_time(2.0, beta)
    assert np.allclose(t, 8.0 / (2 - beta) ** 1.5)
    x = an.interaction_region_position(2.0, beta)
    assert np.allclose(x, an.first_reflected_characteristic(t), rtol=1e-12, atol=1e-12)
    # and the fan's beta there is the same beta
    fan = an.ritter_fan(x, t)
    assert np.allclose(fan.u - 2 * np.sqrt(fan.h), beta, atol=1e-10)


def _characteristic_grid(n):
    """Method of characteristics for the reflection, independent of eq. 2.13.

    Nodes (i, j) are where the C+ alpha_i = 2 - i d meets the C- beta_j = -2 + j d,
    j >= i; j = i is the wall. Data on alpha = 2 comes from the Ritter fan.
    Second order: the characteristic speeds are known exactly at the nodes and
    averaged along each segment.
    """
    d = 2.0 / n
    alpha = 2 - d * np.arange(n)
    beta = -2 + d * np.arange(n + n // 2)
    t = np.full((alpha.size, beta.size), np.nan)
    x = np.full_like(t, np.nan)
    t[0, 1:] = 8.0 / (2 - beta[1:]) ** 1.5
    x[0, 1:] = an.first_reflected_characteristic(t[0, 1:])
    t[0, 0], x[0, 0] = 1.0, 0.0
    plus = lambda a, b: 0.75 * a + 0.25 * b
    minus = lambda a, b: 0.25 * a + 0.75 * b
    for i in range(1, alpha.size):
        # wall node: along the C- beta_i from node (i-1, i)
        lam = 0.5 * (minus(alpha[i], beta[i]) + minus(alpha[i - 1], beta[i]))
        x[i, i] = 0.0
        t[i, i] = t[i - 1, i] + (0.0 - x[i - 1, i]) / lam
        for j in range(i + 1, beta.size):
            lam_m = 0.5 * (minus(alpha[i], beta[j]) + minus(alpha[i - 1], beta[j]))
            lam_p = 0.5 * (plus(alpha[i], beta[j]) + plus(alpha[i], beta[j - 1]))
            # x - x1 = lam_m (t - t1) (C- from (i-1, j)), x - x2 = lam_p (t - t2) (C+ from (i, j-1))
            t1, x1, t2, x2 = t[i - 1, j], x[i - 1, j], t[i, j - 1], x[i, j - 1]
            t[i, j] = (x2 - x1 + lam_m * t1 - lam_p * t2) / (lam_m - lam_p)
            x[i, j] = x1 + lam_m * (t[i, j] - t1)
    return alpha, beta, t, x


def test_eq_2_13_agrees_with_a_method_of_characteristics_solution():
    errors = []
    for n in (40, 80):
        alpha, beta, t_moc, x_moc = _characteristic_grid(n)
        A, B = np.meshgrid(alpha, beta, indexing="ij")
        ok = np.isfinite(t_moc) & (A > 0.3) & (B < A - 0.2)
        t_exact = an.interaction_region_time(A[ok], B[ok])
        x_exact = an.interaction_region_position(A[ok], B[ok])
        errors.append(max(np.max(np.abs(t_moc[ok] - t_exact) / t_exact),
                          np.max(np.abs(x_moc[ok] - x_exact) / t_exact)))
    assert errors[-1] < 5e-3
    assert errors[0] / errors[1] > 3.0  # second-order convergence onto eq. 2.13


def test_interaction_region_inversion_roundtrip():
    alpha = np.array([1.99, 1.5, 1.0, 0.5, 0.2])
    beta = np.array([-1.9, -1.0, -0.3, 0.1, 0.05])
    t = an.interaction_region_time(alpha, beta)
    x = an.interaction_region_position(alpha, beta)
    state = an.interaction_region(x, t)
    assert np.all(state.valid)
    assert np.allclose(state.u, 0.5 * (alpha + beta), atol=1e-9)
    assert np.allclose(np.sqrt(state.h), 0.25 * (alpha - beta), atol=1e-9)


def test_interaction_region_satisfies_the_equations_and_the_wall_condition():
    t = np.array([1.5, 3.0, 10.0])[:, None]
    x = np.linspace(0.05, 0.9, 6)[None, :] * an.first_reflected_characteristic(t)
    mass, momentum = _pde_residuals(an.interaction_region, x, t, 1e-4, 1e-4)
    assert np.max(np.abs(mass)) < 1e-6
    assert np.max(np.abs(momentum)) < 1e-6
    assert np.allclose(an.interaction_region(0.0, np.array([1.2, 4.0, 30.0])).u, 0.0, atol=1e-10)


@pytest.mark.parametrize("t", [1.5, 4.0])
def test_drag_free_lock_conserves_mass_and_is_continuous(t):
    x_edge = float(an.first_reflected_characteristic(t))
    x = np.concatenate((np.linspace(0.0, x_edge, 801)[:-1], np.linspace(x_edge, 1 + 2 * t, 801)))
    state = an.drag_free_lock(x, t)
    assert np.all(state.valid)
    assert np.trapezoid(state.h, x) == pytest.approx(1.0, abs=2e-5)
    inner = an.interaction_region(x_edge * (1 - 1e-9), t)
    fan = an.ritter_fan(x_edge, t)
    assert inner.h == pytest.approx(fan.h, abs=1e-7)
    assert inner.u == pytest.approx(fan.u, abs=1e-7)


def test_large_time_limit_is_approached():
    errors = []
    for t in (10.0, 100.0, 1000.0):
        x = np.linspace(0.0, 1.2, 7) * t
        exact = an.interaction_region(x, t)
        limit = an.large_time_limit(x, t)
        errors.append(max(np.max(np.abs(exact.h - limit.h)) * t, np.max(np.abs(exact.u - limit.u))))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.02
    x = np.linspace(0, 2 * 50.0, 20001)
    assert np.trapezoid(an.large_time_limit(x, 50.0).h, x) == pytest.approx(1.0, abs=1e-3)


# ------------------------------------------------------ friction-slope fan


def test_friction_slope_fan_front_is_exact_and_fan_is_a_solution_of_the_sliding_problem():
    eps = 0.6
    t = np.array([0.2, 0.5, 0.9])
    x_f = an.front_position(t, eps)
    fan = an.friction_slope_fan(x_f, t, eps)
    assert np.allclose(fan.h, 0.0) and np.all(fan.valid)
    assert not np.any(an.friction_slope_fan(x_f - 0.1, t, eps).valid)
    # inside the fan it solves the equations with the source -eps^3
    tt = t[:, None]
    x = 1 - 0.5 * eps**3 * tt**2 + np.linspace(-0.9, 1.9, 15)[None, :] * tt
    mass, momentum = _pde_residuals(lambda x, t: an.friction_slope_fan(x, t, eps), x, tt, 1e-5, 1e-5, eps**3)
    assert np.max(np.abs(mass)) < 1e-6 and np.max(np.abs(momentum)) < 1e-6
    # but its reservoir slides uphill, which Coulomb friction forbids: not this problem
    assert an.friction_slope_fan(0.0, 0.5, eps).u < 0.0


def test_moving_region_edge_relations_satisfy_the_equations_at_the_edge():
    eps, sigma = 0.8, np.array([-0.95, -0.7, -0.3])
    h_x, u_x = an.moving_region_edge_gradients(sigma, eps)
    # along the edge h = 1, u = 0: h_t = -sigma h_x, u_t = -sigma u_x
    h_t, u_t = -sigma * h_x, -sigma * u_x
    assert np.allclose(h_t + 1.0 * u_x, 0.0)  # mass with h = 1, u = 0
    assert np.allclose(u_t + h_x, -eps**3)  # momentum with u = 0 and full drag
    assert np.allclose(an.moving_region_edge_speed(h_x, eps), sigma)
    # with the Ritter gradient -2/(3t) the small-time trajectory has that speed
    t = np.array([0.05, 0.1])
    edge = an.moving_region_edge_position_small_time
    speed = (edge(t + 1e-6, 0.3) - edge(t - 1e-6, 0.3)) / 2e-6
    assert np.allclose(speed, an.moving_region_edge_speed(-2 / (3 * t), 0.3), atol=1e-3)
