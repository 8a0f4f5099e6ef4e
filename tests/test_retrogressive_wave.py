"""The retrogressive failure wave of a static layer (issue 29 item 3(b), with viscosity): the
travelling wave of theory/retrogressive_wave.py solves the solver's equations, and the solver's
front (scripts/retrogressive_wave.py, the table of docs/refailure.md) runs at its speed. CPU,
float64."""

import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.core.parameters import ParameterError
from slumpwarp.theory import retrogressive_wave as theory

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import retrogressive_wave as script  # noqa: E402  (scripts/retrogressive_wave.py)


@pytest.fixture(scope="module")
def law():
    return script.law()


def test_the_scalar_friction_is_the_law(law):
    """theory._friction (the shooting's scalar copy) equals HysteresisLaw.friction on moving
    states of both branches and at rest."""
    rng = np.random.default_rng(29)
    h = rng.uniform(0.3, 1.5, 200)
    u = np.concatenate([[0.0], rng.uniform(0.0, 0.6, 199)])
    ours = np.array([theory._friction(law, a, b) for a, b in zip(h, u)])
    np.testing.assert_allclose(ours, law.friction(h, u), rtol=1e-14)
    assert np.any(law.froude(h, u) > law.transition_froude)
    assert np.any((law.froude(h, u) < law.transition_froude) & (u > 0))


def test_the_inviscid_wave_passes_its_sonic_point_where_friction_balances_gravity(law):
    """(R4): at c_0 the intermediate point h_e is sonic (h_e^3 = m^2) with F = G there; the flow
    h_- is steady (F = G on the dynamic branch) and carries the layer's mass (R1); the head is
    subcritical (c_0 < h0^(1/2)); the profile's h falls monotonically through the sonic point."""
    h0 = 1.0
    wave = theory.retrogressive_wave(law, h0, 0.0)
    c, m = wave.speed, wave.mass_flux
    h_e = theory.intermediate_point(law, h0, c)
    np.testing.assert_allclose(h_e ** 3, m ** 2, rtol=1e-10)
    np.testing.assert_allclose(theory._friction(law, h_e, m / h_e - c), law.gravity_term, rtol=1e-12)
    h_m, u_m = wave.flow_depth, wave.flow_velocity
    np.testing.assert_allclose(law.friction(h_m, u_m), law.gravity_term, rtol=1e-12)
    np.testing.assert_allclose(h_m * (u_m + c), c * h0, rtol=1e-12)
    assert law.froude(h_m, u_m) > law.transition_froude and h_m < h_e < h0
    assert c < np.sqrt(h0)
    xi, h, _, _ = wave.profile(400)
    assert np.all(np.diff(xi) > 0) and np.all(np.diff(h) < 0)


def test_the_viscous_wave_satisfies_the_momentum_integral(law):
    """(R2) integrated from the head (u = w = 0, h = h0): m u + (h^2 - h0^2)/2 - w equals
    int_0^xi h (G - F) d xi' along the profile, and w = nu h^(3/2) u' (the profile's u'
    by differences); the flow is the steady state on the mass line; nu = 0.03, where the head
    is supercritical (matched at the head) and nu = 0.003, subcritical (matched at the sonic
    depth): both branches of the shooting."""
    h0 = 1.0
    for nu in (0.03, 0.003):
        wave = theory.retrogressive_wave(law, h0, nu)
        m, c = wave.mass_flux, wave.speed
        assert (c > np.sqrt(h0)) == (nu == 0.03)
        xi, h, u, w = wave.profile(1600)
        source = h * (law.gravity_term - law.friction(h, u))
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (source[1:] + source[:-1]) * np.diff(xi))])
        lhs = m * u + 0.5 * (h ** 2 - h0 ** 2) - w
        scale = law.gravity_term * h0 * xi[-1]
        assert np.max(np.abs(lhs - integral)) < 2e-5 * scale
        mid = 0.5 * (h[1:] + h[:-1])
        stress = nu * mid ** 1.5 * np.diff(u) / np.diff(xi)
        np.testing.assert_allclose(stress[5:-5], 0.5 * (w[1:] + w[:-1])[5:-5], rtol=5e-3, atol=1e-6 * np.max(w))
        np.testing.assert_allclose(law.friction(wave.flow_depth, wave.flow_velocity), law.gravity_term,
                                   rtol=1e-12)


def test_the_viscous_speed_tends_to_the_inviscid_one(law):
    """c(nu) -> c_0 as nu -> 0, monotonically (c(0.003) - c_0 < c(0.03) - c_0, both > 0)."""
    c0 = theory.inviscid_speed(law, 1.0)
    small, large = (theory.viscous_speed(law, 1.0, nu) - c0 for nu in (0.003, 0.03))
    assert 0 < small < 0.2 * large


def test_no_wave_without_a_held_layer(law):
    """A layer thicker than h_start does not hold at rest: no retrogressive wave."""
    with pytest.raises(ParameterError, match="does not hold"):
        theory.retrogressive_wave(law, 1.01 * law.h_start, 0.03)


def test_the_solver_front_runs_at_the_wave_speed(law):
    """nu = 0.03: the front's speed over t = 8 ... 16 within 0.05 % of c(nu) at 40 cells per lock
    (docs/refailure.md, with the viscous step's SDIRK2: -0.0039 % at 40, -0.26 % at 20; the error
    changes sign between 40 and 80, so the order 6.1 from 20 to 40 is partly a cancellation; with
    backward Euler -0.14 % at 40, which the bound rejects), its error falling by more than 3 from
    20 to 40, and the flow behind at h_- within 0.01 % (measured -5.9e-6; backward Euler -1.9e-4)."""
    wave = theory.retrogressive_wave(law, 1.0, 0.03)
    coarse, fine = (script.measure(n, 0.03, wave) for n in (20, 40))
    error_coarse, error_fine = (abs(r["speed"] / wave.speed - 1) for r in (coarse, fine))
    assert error_fine < 5e-4 and error_coarse > 3 * error_fine
    assert abs(fine["flow_depth"] / wave.flow_depth - 1) < 1e-4
