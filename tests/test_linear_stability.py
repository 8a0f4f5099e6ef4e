"""Linear growth of small perturbations of a periodic uniform flow (issue 29, item 3(a)): the
dispersion relation (slumpwarp/theory/linear_stability.py) against independent checks (the laws
evaluated here from core/rheology.py's formulas, the long-wave kinematic wave and Whitham's
criterion, the characteristic speeds of short waves, the neutral Froude number 2/3, the viscous
cut-off), and the solver's measured growth rate and phase speed against it, converging under
refinement (scripts/linear_stability.py, the tables of docs/refailure.md), without and with the
viscous term (nu, and the sign change of the growth rate at the cut-off k_c)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.core.parameters import ParameterError
from slumpwarp.theory import linear_stability as ls

# friction numbers S (tan 25, tan 20.9, tan 32.76 - tan 20.9), S = 100: glass beads on 25 degrees
G, F1, DF = 100 * math.tan(math.radians(25)), 100 * math.tan(math.radians(20.9)), \
    100 * (math.tan(math.radians(32.76)) - math.tan(math.radians(20.9)))


def pouliquen_f(h, u, froude_scale, beta, stop_length):
    """The pouliquen law on its dynamic branch, as core/rheology.py writes it: F_1 + dF / (1 +
    beta h / (L Fr)), Fr = froude_scale u / sqrt(h)."""
    froude = froude_scale * u / np.sqrt(h)
    return F1 + DF / (1.0 + beta * h / (stop_length * froude))


def mu_i_f(h, u, inertial_scale, i0):
    """mu(I) as core/rheology.py writes it: F_s + dF I / (I0 + I), I = inertial_scale u / h^(3/2)."""
    i = inertial_scale * u / h ** 1.5
    return F1 + DF * i / (i0 + i)


def derivatives(f, h, u, step=1e-6):
    return ((f(h * (1 + step), u) - f(h * (1 - step), u)) / (2 * step * h),
            (f(h, u * (1 + step)) - f(h, u * (1 - step))) / (2 * step * u))


# --------------------------------------------------------------------------- the steady state


@pytest.mark.parametrize("depth, froude_scale, stop_length", [(1.0, 1.0, 0.065), (0.6, 0.8, 0.02),
                                                              (2.5, 1.3, 0.4)])
def test_pouliquen_flow_balances_gravity_with_the_laws_derivatives(depth, froude_scale, stop_length):
    """The steady flow satisfies G = F(h0, u0) of the law as written in core/rheology.py, its
    derivatives are the law's (finite differences), it is Pouliquen's flow rule Fr = beta h / h_stop,
    and F_h = -(3/2) (u0 / h0) F_u."""
    beta = 0.136
    flow = ls.pouliquen_flow(depth, G, F1, DF, froude_scale, beta, stop_length)
    law = lambda h, u: pouliquen_f(h, u, froude_scale, beta, stop_length)  # noqa: E731
    assert law(depth, flow.velocity) == pytest.approx(G, rel=1e-13)
    f_h, f_u = derivatives(law, depth, flow.velocity)
    assert flow.friction_h == pytest.approx(f_h, rel=1e-7)
    assert flow.friction_u == pytest.approx(f_u, rel=1e-7)
    h_stop = stop_length * (F1 + DF - G) / (G - F1)
    assert froude_scale * flow.froude == pytest.approx(beta * depth / h_stop, rel=1e-13)
    assert flow.friction_h == pytest.approx(-1.5 * flow.velocity / depth * flow.friction_u, rel=1e-13)


def test_mu_i_flow_balances_gravity_with_the_laws_derivatives():
    flow = ls.mu_i_flow(0.8, G, F1, DF, 0.05, 0.279, cutoff=1e-6)
    law = lambda h, u: mu_i_f(h, u, 0.05, 0.279)  # noqa: E731
    assert law(0.8, flow.velocity) == pytest.approx(G, rel=1e-13)
    f_h, f_u = derivatives(law, 0.8, flow.velocity)
    assert flow.friction_h == pytest.approx(f_h, rel=1e-7)
    assert flow.friction_u == pytest.approx(f_u, rel=1e-7)


@pytest.mark.parametrize("make, match", [
    (lambda: ls.rate_law_flow(1.0, F1 - 1.0, F1, DF, 1.0), r"gravity_term = .* is outside the allowed range"),
    (lambda: ls.rate_law_flow(1.0, F1 + DF + 1.0, F1, DF, 1.0), r"gravity_term = .* is outside the allowed range"),
    (lambda: ls.pouliquen_flow(0.1, G, F1, DF, 1.0, 0.136, 0.065), r"depth = 0.1 is below h_stop"),
    (lambda: ls.mu_i_flow(1.0, G, F1, DF, 0.05, 0.279, cutoff=0.9), r"below mu_i_cutoff"),
])
def test_no_steady_flow_is_a_parameter_error(make, match):
    """Coulomb-like (tan theta outside (mu_1, mu_2)), below h_stop, below mu(I)'s cut-off."""
    with pytest.raises(ParameterError, match=match):
        make()


# --------------------------------------------------------------------------- the dispersion relation


def flows():
    return [ls.rate_law_flow(h, G, F1, DF, c) for h, c in ((1.0, 0.475), (0.6, 0.2), (2.0, 1.3))]


@pytest.mark.parametrize("viscosity", [0.0, 0.01, 0.3])
def test_closed_form_is_the_matrix_eigenvalues(viscosity):
    """The plug-flow quadratic and the eigenvalues of M(k) agree, and (1, omega / k) is the
    eigenvector (the mass equation)."""
    k = np.array([1e-3, 0.3, 2 * math.pi, 40.0, 1e3])
    for flow in flows():
        matrix = ls.frequencies(flow, k, viscosity)
        closed = ls.plug_flow_frequencies(flow, k, viscosity)
        closed = np.take_along_axis(closed, np.argsort(-closed.imag, axis=-1), axis=-1)
        np.testing.assert_allclose(closed, matrix, rtol=1e-10, atol=1e-10 * np.abs(matrix).max())
        m = ls.dispersion_matrix(flow, k, viscosity)
        w = matrix[:, 0]
        v = np.stack([np.ones_like(w), w / k], axis=-1)
        np.testing.assert_allclose(np.einsum("kij,kj->ki", m, v), w[:, None] * v, rtol=1e-10)


def test_long_waves_are_kinematic_waves_growing_by_whithams_criterion():
    """k -> 0: omega / k -> c_k = d(h U(h))/dh of the steady flow rule (finite differences of
    rate_law_flow's velocity over the depth; 5/2 u0), and Im omega / k^2 -> ((c_k - u0)^2 - h0) / F_u:
    growth exactly where c_k - u0 > sqrt(h0)."""
    for flow in flows():
        h, dh = flow.depth, 1e-6 * flow.depth
        up = ls.rate_law_flow(h + dh, G, F1, DF, flow.depth ** 1.5 / flow.velocity * (G - F1) / (F1 + DF - G))
        down = ls.rate_law_flow(h - dh, G, F1, DF, flow.depth ** 1.5 / flow.velocity * (G - F1) / (F1 + DF - G))
        c_k = ((h + dh) * up.velocity - (h - dh) * down.velocity) / (2 * dh)
        assert flow.kinematic_wave_speed == pytest.approx(c_k, rel=1e-8)
        assert flow.kinematic_wave_speed == pytest.approx(2.5 * flow.velocity, rel=1e-13)
        k = 1e-4
        w = ls.least_stable_frequency(flow, k)
        assert w.real / k == pytest.approx(c_k, rel=1e-8)
        c_2 = ((1.5 * flow.velocity) ** 2 - flow.depth) / flow.friction_u
        assert w.imag / k ** 2 == pytest.approx(c_2, rel=1e-7)
        assert (w.imag > 0) == (1.5 * flow.velocity > math.sqrt(flow.depth))


def test_short_waves_travel_at_the_characteristic_speeds():
    """k -> inf, nu = 0: omega / k -> u0 +/- sqrt(h0), the growth rates tend to
    (-F_u -/+ sqrt(h0) F_h) / 2 (bounded: no cut-off without nu); with the shape factor the
    speeds are beta u0 +/- sqrt(h0 + beta (beta - 1) u0^2) (core/physics.py)."""
    k = 1e7
    for flow in flows():
        w = ls.frequencies(flow, k)
        c = math.sqrt(flow.depth)
        np.testing.assert_allclose(w.real / k, [flow.velocity + c, flow.velocity - c], rtol=1e-9)
        np.testing.assert_allclose(w.imag, [0.5 * (-flow.friction_u - c * flow.friction_h),
                                            0.5 * (-flow.friction_u + c * flow.friction_h)], rtol=1e-6)
        for beta in (1.25, 4.0 / 3.0):
            shaped = ls.UniformFlow(flow.depth, flow.velocity, flow.friction_h, flow.friction_u, beta)
            speeds = np.sort(ls.frequencies(shaped, k).real / k)
            c_b = math.sqrt(flow.depth + beta * (beta - 1) * flow.velocity ** 2)
            np.testing.assert_allclose(speeds, [beta * flow.velocity - c_b, beta * flow.velocity + c_b],
                                       rtol=1e-9)


@pytest.mark.parametrize("froude_scale", [1.0, math.sqrt(0.5), math.sqrt(2.0)])
def test_neutral_froude_number_is_two_thirds_root_k(froude_scale):
    """Inviscid plug flow is unstable at every k above u0 / sqrt(h0) = 2/3 and stable at every k
    below (Forterre & Pouliquen 2003 for K = 1); the physical Froude number of the law,
    froude_scale u0 / sqrt(h0) with froude_scale = K^(1/2), is then (2/3) K^(1/2)."""
    k = np.geomspace(1e-2, 1e4, 40)
    beta, depth = 0.136, 0.9
    r0 = (G - F1) / (F1 + DF - G)
    for froude, unstable in ((0.99 * 2 / 3, False), (1.01 * 2 / 3, True)):
        # stop_length giving the scaled Froude number froude: Fr_phys = r0 beta h0 / L
        stop_length = r0 * beta * depth / (froude_scale * froude)
        flow = ls.pouliquen_flow(depth, G, F1, DF, froude_scale, beta, stop_length)
        assert flow.froude == pytest.approx(froude, rel=1e-12)
        assert ls.neutral_froude(flow) == pytest.approx(2 / 3, rel=1e-13)
        assert np.all((ls.growth_rate(flow, k) > 0) == unstable)
        assert math.isinf(ls.cutoff_wavenumber(flow, 0.0)) == unstable


@pytest.mark.parametrize("viscosity", [1e-3, 0.05])
def test_viscosity_cuts_off_short_waves_at_k_c(viscosity):
    """With nu > 0 the unstable band is 0 < k < k_c, k_c^2 = F_u ((3/2) Fr - 1) / (nu h0^(1/2)),
    and the neutral mode travels at u0 + sqrt(h0); below the neutral Froude number nothing grows."""
    for flow in flows()[:2]:
        k_c = ls.cutoff_wavenumber(flow, viscosity)
        expected = math.sqrt(flow.friction_u * (1.5 * flow.froude - 1) / (viscosity * math.sqrt(flow.depth)))
        assert k_c == pytest.approx(expected, rel=1e-13)
        scale = abs(ls.growth_rate(flow, 0.5 * k_c, viscosity))
        assert abs(ls.growth_rate(flow, k_c, viscosity)) < 1e-9 * scale
        assert ls.growth_rate(flow, 0.95 * k_c, viscosity) > 0 > ls.growth_rate(flow, 1.05 * k_c, viscosity)
        assert ls.phase_speed(flow, k_c, viscosity) == pytest.approx(flow.velocity + math.sqrt(flow.depth),
                                                                      rel=1e-9)
        assert np.all(ls.growth_rate(flow, np.geomspace(1e-2, 0.99 * k_c, 30), viscosity) > 0)
    slow = ls.UniformFlow(1.0, 0.6, -1.5 * 0.6 * 5.0, 5.0)
    assert ls.cutoff_wavenumber(slow, viscosity) == 0.0


# --------------------------------------------------------------------------- the solver


def linear_stability():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import linear_stability as script
    return script


GRID_STUDY = (16, 32, 64, 128)


@pytest.mark.parametrize("froude", [0.5, 1.0])
def test_solver_growth_rate_and_phase_speed_converge_to_the_dispersion_relation(froude):
    """A stable (Fr = 0.5) and an unstable (Fr = 1) pouliquen flow, k = 2 pi: the relative errors
    of the measured growth rate and phase speed fall at every refinement 16 -> 128 cells per
    wavelength; at 64 cells per wavelength the growth rate is within 1% (measured 0.07% and
    0.36%), the phase speed within 0.2% (0.11%, 0.10%); at 32 the growth rate is within 3.5%
    (2.0%, 2.9%: the limiter's clipping at the mode's extrema) and the phase speed within 0.5%;
    the phase speed converges at second order (64 -> 128: measured 1.8-2.0)."""
    script = linear_stability()
    case = script.ModeCase("pouliquen", froude)
    omega = case.theory()
    measured = [script.measure_mode(case, n) for n in GRID_STUDY]
    growth = np.abs([(m.imag - omega.imag) / omega.imag for m in measured])
    speed = np.abs([(m.real - omega.real) / omega.real for m in measured])
    assert np.all(np.diff(growth) < 0) and np.all(np.diff(speed) < 0)
    assert growth[2] < 0.01 and speed[2] < 0.002
    assert growth[1] < 0.035 and speed[1] < 0.005
    assert script.observed_order(speed, GRID_STUDY)[-1] > 1.7


def test_solver_mu_i_and_a_longer_wave_match_the_dispersion_relation():
    """mu(I) on 28 degrees and a pouliquen wave of twice the length, 64 cells per wavelength:
    growth rate within 1% (measured 0.04%, 0.05%), phase speed within 0.2% (0.11%, 0.12%)."""
    script = linear_stability()
    for case in (script.ModeCase("mu_i", 1.0, slope_deg=28.0), script.ModeCase("pouliquen", 1.0, wavelength=2.0)):
        omega, m = case.theory(), script.measure_mode(case, 64)
        assert abs(m.imag - omega.imag) < 0.01 * omega.imag
        assert abs(m.real - omega.real) < 0.002 * omega.real


def test_solver_growth_rate_with_viscosity_converges_and_changes_sign_at_the_cutoff():
    """The viscosity closure (ClosureParameters(viscosity=nu), lock units: the theory's nu), pouliquen
    Fr = 1, k = 2 pi, where nu_c = 0.0724, CFL 0.45: nu = 0.01 (k_c = 16.9) within 2% of omega(k; nu)
    at 32 cells per wavelength (measured 1.7%) and 0.1% at 64 and 128 (0.018%, 0.024%); nu = 0.06
    (k_c = 6.90 > k) grows and nu = 0.09 (k_c = 5.64 < k) decays at 32-256 cells, within 0.5% at 64,
    128 and 256 (measured +0.095/+0.21/+0.081% and +0.066/+0.17/+0.070%; with the backward-Euler
    viscous step +2.1/+1.2/+0.6% and +3.1/+1.7/+0.8%), and at 32 below the theory by the
    limiter's damping (measured -7.0% and -5.4%: -1.2e-2 absolute, the inviscid mode's -2.2e-2 is
    of that size; backward Euler's positive first-order error had cancelled part of it: -3.3%,
    +0.5%); the phase speed within 0.2% at 64 cells."""
    script = linear_stability()
    case = script.ModeCase("pouliquen", 1.0)
    flow = case.flow()
    assert ls.cutoff_wavenumber(flow, 0.06) > case.k > ls.cutoff_wavenumber(flow, 0.09)
    omega = case.theory(0.01)
    errors = [abs(script.measure_mode(case, n, viscosity=0.01).imag - omega.imag) / omega.imag
              for n in (32, 64, 128)]
    assert errors[0] < 0.02 and max(errors[1:]) < 1e-3
    for nu, sign in ((0.06, 1.0), (0.09, -1.0)):
        omega = case.theory(nu)
        assert omega.imag * sign > 0
        measured = {n: script.measure_mode(case, n, viscosity=nu) for n in (32, 64, 128, 256)}
        assert all(m.imag * sign > 0 for m in measured.values())
        growth = {n: (m.imag - omega.imag) / abs(omega.imag) for n, m in measured.items()}
        assert max(abs(growth[n]) for n in (64, 128, 256)) < 0.005, growth
        assert -0.1 < growth[32] < 0
        assert abs(measured[64].real - omega.real) < 0.002 * omega.real


@pytest.mark.parametrize("nu", [0.06, 0.09])
def test_solver_viscous_growth_rate_is_second_order_in_the_time_step(nu):
    """The growth rate at 128 cells per wavelength at CFL 0.45, 0.225, 0.1125 (the spatial error
    cancels in the differences of successive halvings, which are the time error's): the
    differences fall by 4 (observed order in dt 1.7-2.3; measured 2.06 and 2.05, fitting from
    t = 0.5, scripts/linear_stability.py's FIT_FROM) and are those of the inviscid step (within
    10%: measured 2.29e-4 and 2.22e-4 against 2.26e-4 from CFL 0.45 to 0.225: Heun's), where the
    backward-Euler viscous step's fell by 2 (orders 1.16, 1.08) and were 5 and 9 times as large
    (1.10e-3, 1.99e-3). Fitting from t = 0 the order is lower (1.82, 1.73): the split step's O(dt)
    change of the eigenvectors puts an O(dt) part of the fast-decaying companion mode into the
    initial state."""
    script = linear_stability()
    case = script.ModeCase("pouliquen", 1.0)
    cfls = script.CFLS[:3]
    _, differences, order = script.time_order(case, 128, nu, cfls, script.FIT_FROM)
    _, inviscid, _ = script.time_order(case, 128, 0.0, cfls, script.FIT_FROM)
    assert np.all((order > 1.7) & (order < 2.3)), (order, differences)
    np.testing.assert_allclose(differences, inviscid, rtol=0.1)
