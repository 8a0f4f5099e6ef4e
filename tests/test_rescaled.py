"""Tests of slumpwarp.theory.rescaled, the arrest problem (eqs. 2.18-2.19).

Resolutions are coarse so the file runs in a few seconds; scripts/rescaled_problem.py
does the converged study.
"""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.theory import rescaled as rs

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def refinement():
    """Arrest at three resolutions refined by two, same T0."""
    widths = (0.04, 0.02, 0.01)
    return [rs.find_arrest(rs.RescaledNumerics(cell_width=dy, T0=0.04)) for dy in widths]


def test_uniform_state_is_exact_away_from_the_wall():
    """Hh = 2/pi, Q = -T/pi solves 2.18-2.19: dHh/dT = 0, dQ/dT = -1/pi."""
    T, n = 0.3, 50
    H, Q = rs.uniform_state(T)
    dH, dQ = rs.rescaled_rhs(np.full(n, H), np.full(n, Q), T, 0.1)
    assert np.allclose(dH[3:], 0.0, atol=1e-13)
    assert np.allclose(dQ[3:], -1.0 / math.pi, atol=1e-13)
    # the wall is not in equilibrium with it: Q(0) = 0 is violated, mass piles up
    assert dH[0] > 0.0


def test_wall_extrapolations_are_exact_for_quadratics():
    dy = 0.1
    edges = dy * np.arange(4)
    # cell averages of 2 - 3y + 5y^2 and of Q = 0.7y - 4y^2 (Q(0) = 0)
    average = lambda F: (F(edges[1:]) - F(edges[:-1])) / dy
    H = average(lambda y: 2 * y - 1.5 * y**2 + 5 * y**3 / 3)
    Q = average(lambda y: 0.35 * y**2 - 4 * y**3 / 3)
    assert rs.wall_depth(H) == pytest.approx(2.0, abs=1e-12)
    assert rs.wall_velocity_gradient(H, Q, dy) == pytest.approx(0.7 / 2.0, abs=1e-12)


@pytest.mark.slow
def test_arrest_values_are_near_the_paper(refinement):
    finest = refinement[-1]
    assert 1.2 < finest.T_s < 1.33
    assert 1.40 < finest.H0_s < 1.52
    assert finest.h_inf_coefficient == pytest.approx(finest.H0_s / finest.T_s)
    assert 1.14 < finest.h_inf_coefficient < 1.17


@pytest.mark.slow
def test_observed_convergence_order_is_about_two(refinement):
    for quantity in ("T_s", "H0_s", "h_inf_coefficient"):
        estimate = rs.richardson([getattr(a, quantity) for a in refinement], [a.cell_width for a in refinement])
        assert 1.5 < estimate.observed_order < 3.0, (quantity, estimate)


@pytest.mark.slow
def test_the_two_arrest_criteria_agree_as_the_grid_is_refined(refinement):
    """V_y(0) = -1 read off the grid (first order) approaches the minimum of H(0, T)."""
    gaps = [abs(a.T_s_wall_gradient - a.T_s) for a in refinement]
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 5e-3


@pytest.mark.slow
def test_result_does_not_depend_on_the_start_time():
    values = [rs.find_arrest(rs.RescaledNumerics(cell_width=0.04, T0=T0)) for T0 in (0.04, 0.02, 0.01)]
    T_s = [a.T_s for a in values]
    coefficient = [a.h_inf_coefficient for a in values]
    for series in (T_s, coefficient):
        first, second = abs(series[0] - series[1]), abs(series[1] - series[2])
        assert second < first / 2  # converges as T0 -> 0 (observed order ~1.5)
        assert second < 2e-4


@pytest.mark.slow
def test_small_time_behaviour_matches_the_matching_solution():
    """As T -> 0: Hh -> 2/pi, V -> -T/2 far from the wall, and Hh(0) - 2/pi ~ T^(3/2).

    The 3/2 follows from the linearised wall layer: velocity mismatch T/2 at the
    wall, acoustic length y ~ T^(-1/2), so the depth excess is ~ T^(3/2).
    """
    times = (0.02, 0.04, 0.08)
    run = rs.solve_rescaled(rs.RescaledNumerics(cell_width=0.05, T0=0.002, T_end=0.08), profile_times=times)
    assert run.arrest is None
    excess = np.array([rs.wall_depth(H) - rs.MATCHING_DEPTH for H in run.profiles.H_hat])
    exponents = np.log(excess[1:] / excess[:-1]) / math.log(2.0)
    assert np.allclose(exponents, 1.5, atol=0.05)
    assert np.allclose(run.profiles.V[:, -1], -0.5 * np.array(times), rtol=1e-8)
    assert np.max(np.abs(run.profiles.H_hat - rs.MATCHING_DEPTH)) < 0.02


@pytest.mark.slow
def test_profiles_at_arrest_satisfy_the_arrest_and_boundary_conditions():
    arrest, profiles = rs.arrest_profiles(rs.RescaledNumerics(cell_width=0.02, T0=0.04), times=(0.0, 0.6))
    assert profiles.T.tolist()[:2] == [0.0, 0.6] and profiles.T[-1] == pytest.approx(arrest.T_s)
    assert np.allclose(profiles.H_hat[0], rs.MATCHING_DEPTH) and np.allclose(profiles.V[0], 0.0)
    y, H_s, V_s = profiles.y, profiles.H_hat[-1], profiles.V[-1]
    dy = y[1] - y[0]
    assert (V_s[1] - V_s[0]) / dy == pytest.approx(-1.0, abs=0.05)
    assert (H_s[1] - H_s[0]) / dy == pytest.approx(-arrest.T_s**2, rel=0.05)
    assert rs.wall_depth(H_s) == pytest.approx(arrest.H0_s, rel=1e-3)


def test_richardson_recovers_a_known_limit():
    widths = np.array([0.1, 0.05, 0.025, 0.0125])
    estimate = rs.richardson(3.0 + 2.0 * widths**2 - widths**3, widths)
    assert estimate.observed_order == pytest.approx(2.0, abs=0.1)
    assert abs(estimate.extrapolated - 3.0) < estimate.error_bar + 1e-12
    assert estimate.error_bar < 1e-3


@pytest.mark.slow
def test_script_runs_quick(tmp_path):
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "rescaled_problem.py"), "--quick",
                             "--output", str(tmp_path)], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "theory.md").read_text()
    assert "T_s" in text and "Richardson" in text
    assert (tmp_path / "fig2_rescaled.png").stat().st_size > 1000
