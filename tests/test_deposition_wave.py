"""The deposition wave behind a shut-off steady flow (issue 29 item 3(c), inviscid): the exact
travelling wave of theory/deposition_wave.py solves the solver's equations, and the solver's
deposit depth and wave speed (scripts/deposition_wave.py, the table of docs/refailure.md)
approach it under refinement. CPU, float64."""

import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.core.parameters import ParameterError
from slumpwarp.theory.deposition_wave import deposition_wave, pulled_front_speed

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import deposition_wave as script  # noqa: E402  (scripts/deposition_wave.py)


@pytest.mark.parametrize("case", script.CASES, ids=["pouliquen", "offset", "kappa-1e-3"])
def test_the_travelling_wave_solves_the_equations(case):
    """W1-W3 of theory/deposition_wave.py: the flow ahead is steady (G = F), the sonic head
    (m^2 = h_*^3, c = u_* + h_*^(1/2)), mass through the wave, friction above gravity inside,
    the deposit held by static friction; the profile satisfies the momentum balance
    m u' + h h' = h (G - F) and u = 0 at the deposit."""
    law = case.law()
    wave = deposition_wave(law)
    h_s, u_s, h_d, c = wave.flow_depth, wave.flow_velocity, wave.deposit_depth, wave.speed
    np.testing.assert_allclose(h_s, script.H_STAR, rtol=1e-12)
    np.testing.assert_allclose(law.friction(h_s, u_s), law.gravity_term, rtol=1e-13)
    np.testing.assert_allclose(law.froude(h_s, u_s), law.transition_froude, rtol=1e-13)
    np.testing.assert_allclose(wave.mass_flux ** 2, h_s ** 3, rtol=1e-12)
    np.testing.assert_allclose(c * (h_s - h_d), h_s * u_s, rtol=1e-12)
    np.testing.assert_allclose(h_d, h_s / (1 + law.transition_froude / law.froude_scale), rtol=1e-12)
    assert wave.deposit_holds and h_d < law.h_start
    xi, h, u = wave.profile(400)
    assert u[0] == 0 and np.all(np.diff(xi) > 0) and 0.1 < wave.width < 1.0
    inside = h[1:-1]
    assert np.all(law.friction(inside, u[1:-1]) > law.gravity_term)
    mid_h, mid_u = 0.5 * (h[1:] + h[:-1]), 0.5 * (u[1:] + u[:-1])
    residual = (wave.mass_flux * np.diff(u) + mid_h * np.diff(h)) / np.diff(xi) \
        - mid_h * (law.gravity_term - law.friction(mid_h, mid_u))
    scale = law.gravity_term * h_s
    assert np.max(np.abs(residual[1:-1])) < 1e-4 * scale


def _errors(case, grids):
    rows = [script.measure(case, n) for n in grids]
    return (np.array([r["deposit_error"] for r in rows]), np.array([r["speed_error"] for r in rows]),
            np.array([r["at_rest"] for r in rows]))


def _order(grids, errors) -> float:
    """Least-squares slope of log|error| against log(dx)."""
    return float(np.polyfit(np.log(1.0 / np.asarray(grids, float)), np.log(np.abs(errors)), 1)[0])


def test_the_solver_approaches_the_wave_under_refinement():
    """Gamma = 0, beta_* = beta, kappa = 1: deposit depth and speed converge to W3 and W2 at
    an observed order above 1 (about 1.6 in docs/refailure.md's table), to 5e-4 and 3e-3 at
    160 cells per lock, with the whole deposit at rest."""
    grids = (20, 40, 80, 160)
    deposit, speed, at_rest = _errors(script.CASES[0], grids)
    assert abs(deposit[-1]) < 5e-4 and abs(speed[-1]) < 3e-3, (deposit, speed)
    assert abs(deposit[-1]) < abs(deposit[0]) / 10 and abs(speed[-1]) < abs(speed[0]) / 10
    assert _order(grids, deposit) > 1.0 and _order(grids, speed) > 1.0, (deposit, speed)
    assert np.all(at_rest == 1.0)


def test_the_wave_with_a_flow_rule_offset_converges_too():
    """Gamma = 0.05, beta_* = 0.2 (so beta_* != beta - Gamma): errors fall by more than 4 from
    40 to 160 cells per lock."""
    deposit, speed, at_rest = _errors(script.CASES[1], (40, 160))
    assert abs(deposit[1]) < abs(deposit[0]) / 4 and abs(speed[1]) < abs(speed[0]) / 4, (deposit, speed)
    assert abs(deposit[1]) < 5e-4 and abs(speed[1]) < 2e-3
    assert np.all(at_rest == 1.0)


def test_viscosity_cures_the_stick_slip_of_kappa_1e_3():
    """kappa = 1e-3 (CASES[2]): inviscid, from 80 cells/lock the layer behind the wave
    stick-slips (57 % at rest, thousands of rest-to-motion transitions). With Gray & Edwards'
    nu (0.0447 lock units) and with nu = 0.01 the whole deposit is at rest and nothing fails
    again at any grid, depth and speed converge under refinement (self-convergence: successive
    speed differences fall by 4 and more at the Gray & Edwards nu; by 1.7 and 4 at nu = 0.01),
    the deposit obeys mass conservation through the wave, h_d = h_* (1 - u_* / c), and the
    speed's excess over the inviscid c = u_* + h_*^(1/2) falls with nu (about as nu^(1/2),
    measured: +15.6 %, +7.2 %, +3.8 % at nu = 0.0447, 0.01, 0.003 and 320 cells/lock): the
    viscous wave is faster, its speed not fixed by the jump conditions (docs/refailure.md)."""
    case = script.CASES[2]
    inviscid = script.measure(case, 80)
    assert inviscid["at_rest"] < 0.8 and inviscid["refailures"] > 100, inviscid
    nu_ge = script.gray_edwards_nu(case)
    np.testing.assert_allclose(nu_ge, 0.04467, rtol=1e-3)
    excess = {}
    for nu, grids in ((nu_ge, (20, 40, 80)), (0.01, (40, 80, 160))):
        rows = [script.measure(case, n, nu) for n in grids]
        for r in rows:
            assert r["at_rest"] == 1.0 and r["refailures"] == 0, (nu, r)
            wave_h, wave_u = script.H_STAR, deposition_wave(case.law()).flow_velocity
            np.testing.assert_allclose(r["deposit"], wave_h * (1 - wave_u / r["speed"]), rtol=2e-3)
        speed = np.array([r["speed"] for r in rows])
        deposit = np.array([r["deposit"] for r in rows])
        assert abs(speed[2] - speed[1]) < abs(speed[1] - speed[0]) / 1.5, (nu, speed)
        assert abs(deposit[2] - deposit[1]) < abs(deposit[1] - deposit[0]) / 1.5, (nu, deposit)
        excess[nu] = rows[-1]["speed_error"]
    assert 0.12 < excess[nu_ge] < 0.19 and 0.05 < excess[0.01] < 0.09, excess


def test_the_pulled_fronts_speed_tends_to_the_characteristic_and_grows_as_nu_to_the_half():
    """theory.pulled_front_speed: v(lambda) = u_* + S(lambda) / lambda is minimised at v*;
    as nu -> 0, v* -> u_* + h_*^(1/2) (the inviscid (W2)) with v* - c ~ nu^(1/2), and its
    decay lambda* ~ nu^(-1/2); at v*, the moving frame's growth rate is 0 and stationary in
    lambda (checked on the relation itself)."""
    law = script.CASES[2].law()
    wave = deposition_wave(law)
    with pytest.raises(ParameterError, match="viscosity = 0"):
        pulled_front_speed(law, 0.0)
    nus = np.array([1e-6, 1e-5, 1e-4])
    fronts = [pulled_front_speed(law, nu) for nu in nus]
    excess = np.array([f.speed - wave.speed for f in fronts])
    assert np.all(excess > 0)
    slopes = np.diff(np.log(excess)) / np.diff(np.log(nus))
    np.testing.assert_allclose(slopes, 0.5, atol=0.02)
    decay_slopes = np.diff(np.log([f.decay for f in fronts])) / np.diff(np.log(nus))
    np.testing.assert_allclose(decay_slopes, -0.5, atol=0.02)
    front = pulled_front_speed(law, 0.01)
    h, u = wave.flow_depth, wave.flow_velocity

    def growth_in_frame(lam, v):  # sigma(lambda) - lambda v of the quadratic, k = i lambda
        a = front.friction_u - 0.01 * np.sqrt(h) * lam ** 2
        return lam * u + (-a + np.sqrt(a * a + 4 * h * lam ** 2 - 4 * h * front.friction_h * lam)) / 2 - lam * v

    lam = front.decay
    assert abs(growth_in_frame(lam, front.speed)) < 1e-9
    assert growth_in_frame(lam * 1.05, front.speed) > 0 and growth_in_frame(lam / 1.05, front.speed) > 0
    # one-sided: a deceleration feels the intermediate branch, whose friction rises as u falls
    assert front.friction_u < 0 < law.dynamic(h, law.transition_froude + 1e-3) - law.dynamic(h, law.transition_froude)


def test_the_viscous_wave_runs_at_the_pulled_fronts_speed():
    """The solver's viscous deposition wave (kappa = 1e-3, nu = 0.01, 40 cells/lock) speeds up
    as a pulled front does: its speed over successive windows rises towards v* and stays
    below it, within 2.5% of c of theory's window speeds (v* with Bramson's -3/(2 lambda* t);
    measured +4.7 / +6.6 / +7.4 % against +6.6 / +7.9 / +8.5 %, the gap shrinking with time
    and grid: docs/refailure.md), far above the inviscid characteristic."""
    case = script.CASES[2]
    c0 = deposition_wave(case.law()).speed
    front = pulled_front_speed(case.law(), 0.01)
    measured = np.array(script.window_speeds(*script.front_track(case, 40, 0.01))) / c0 - 1
    predicted = np.array([front.window_speed(a, b) for a, b in script.PULLED_WINDOWS]) / c0 - 1
    assert np.all(np.diff(measured) > 0) and np.all(measured < front.speed / c0 - 1), measured
    assert np.all(np.abs(measured - predicted) < 0.025), (measured, predicted)
    assert np.all(np.diff(np.abs(measured - predicted)) < 0), (measured, predicted)
    assert measured[0] > 0.04
