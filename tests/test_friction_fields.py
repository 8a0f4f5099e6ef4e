"""Bed-friction fields drawn on the device: statistics, batch independence, the sigma = 0 limit."""

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics, solve
from slumpwarp.core.friction_fields import friction_increment_field, slip_event_table, unit_field
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.rheology import BedFriction, ClosureParameters, Rheology


def correlation(xi, max_lag):
    """Ensemble autocorrelation rho(lag), lag = 0..max_lag cells (stationary: averaged over x)."""
    xi = xi - xi.mean()
    var = np.mean(xi * xi)
    return np.array([np.mean(xi[:, : xi.shape[1] - k] * xi[:, k:]) / var for k in range(max_lag + 1)])


@pytest.mark.parametrize("covariance, model", [
    ("exponential", lambda r: np.exp(-r)), ("gaussian", lambda r: np.exp(-r ** 2))])
def test_field_mean_variance_and_correlation_length(covariance, model):
    n, cells, dx, length = 400, 300, 0.02, 0.3
    bed = BedFriction(std_deg=1.0, length=np.full(n, length), delta_mean_deg=20.0, scale=1.0,
                      covariance=covariance, seed=11)
    xi = unit_field(bed, cells, dx).numpy()
    n_eff = n * cells * dx / (2 * length)  # independent pieces, roughly
    assert abs(xi.mean()) < 4 / np.sqrt(n_eff)
    assert abs(xi.var() - 1.0) < 4 * np.sqrt(2 / n_eff)
    rho = correlation(xi, 40)
    lags = np.arange(41) * dx
    np.testing.assert_allclose(rho, model(lags / length), atol=0.03)
    # correlation length: where rho falls to 1/e (linear interpolation)
    k = int(np.argmax(rho < np.exp(-1)))
    crossing = lags[k - 1] + (rho[k - 1] - np.exp(-1)) / (rho[k - 1] - rho[k]) * dx
    assert abs(crossing / length - 1.0) < 0.05, crossing
    # Gaussian values: the fraction beyond 2 sigma
    assert abs(np.mean(np.abs(xi) > 2) - 0.0455) < 0.006


@pytest.mark.parametrize("covariance", ["exponential", "gaussian"])
def test_same_seed_same_field_whatever_the_batch(covariance):
    lengths = np.linspace(0.1, 0.5, 10)
    batch = BedFriction(std_deg=1.0, length=lengths, delta_mean_deg=20.0, scale=2.0,
                        covariance=covariance, seed=5)
    alone = BedFriction(std_deg=1.0, length=lengths[6:8], delta_mean_deg=20.0, scale=2.0,
                        covariance=covariance, seed=5, member_index=[6, 7])
    cells_batch = np.full(10, 120)
    a = unit_field(batch, cells_batch, 0.02).numpy()
    b = unit_field(alone, [120, 80], 0.02).numpy()
    np.testing.assert_array_equal(a[6:8, :80], b[:, :80])
    np.testing.assert_array_equal(a[6, 80:], b[0, 80:])
    other = BedFriction(std_deg=1.0, length=lengths, delta_mean_deg=20.0, scale=2.0,
                        covariance=covariance, seed=6)
    assert not np.allclose(unit_field(other, cells_batch, 0.02).numpy(), a)


def test_increment_is_the_friction_number_of_the_local_angle():
    bed = BedFriction(std_deg=[0.0, 1.5], length=0.2, delta_mean_deg=19.0, scale=7.0, seed=3)
    xi = unit_field(bed, 50, 0.02).numpy()
    inc = friction_increment_field(bed, 50, 0.02).numpy()
    assert np.all(inc[0] == 0.0)
    expected = 7.0 * (np.tan(np.radians(19.0 + 1.5 * xi[1])) - np.tan(np.radians(19.0)))
    np.testing.assert_allclose(inc[1], expected, rtol=1e-12)


def test_zero_std_reproduces_the_core_solver_exactly():
    members = MemberParameters.from_eps([0.5, 0.9])
    numerics = Numerics(cells_per_lock=20)
    core = solve(members, numerics, device="cpu")
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=3.0, seed=1)
    for law, closure in (("coulomb", None), ("static_dynamic", ClosureParameters(static_increment=0.0))):
        r = solve(members, numerics, device="cpu", bed=bed, rheology=Rheology(law=law), closure=closure)
        for name in ("h_inf", "runout", "t_stop", "steps", "deposit", "mass_error"):
            np.testing.assert_array_equal(getattr(core, name), getattr(r, name), err_msg=name)


@pytest.mark.slow
def test_rough_bed_changes_results_and_kernel_shapes_agree():
    members = MemberParameters.from_eps([0.5, 0.9])
    bed = BedFriction(std_deg=2.0, length=0.3, delta_mean_deg=20.0, scale=1.0, seed=1)
    out = [solve(members, Numerics(cells_per_lock=20, kernel_shape=s), device="cpu", bed=bed)
           for s in ("member", "cell", "cell_split")]
    core = solve(members, Numerics(cells_per_lock=20), device="cpu")
    assert not np.array_equal(core.deposit, out[0].deposit)
    for other in out[1:]:
        for name in ("h_inf", "runout", "t_stop", "steps", "deposit", "refailure_count"):
            np.testing.assert_array_equal(getattr(out[0], name), getattr(other, name), err_msg=name)


def test_slip_events_are_seeded_per_member():
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=2.0, seed=4,
                      slip_rate=0.5, slip_window=10.0, slip_drop_deg=3.0, slip_size=0.2,
                      slip_duration=1.0, member_index=[3, 4])
    alone = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=2.0, seed=4,
                        slip_rate=0.5, slip_window=10.0, slip_drop_deg=3.0, slip_size=0.2,
                        slip_duration=1.0, member_index=[4])
    a, b = slip_event_table(bed, 5.0), slip_event_table(alone, 5.0)
    np.testing.assert_array_equal(a[1], b[0])
    starts = a[:, 0::5]
    used = np.isfinite(starts)
    assert used.any() and np.all((starts[used] >= 0) & (starts[used] <= 10.0))
    drops = a[:, 4::5][used]
    np.testing.assert_allclose(drops, 2.0 * (np.tan(np.radians(20.0)) - np.tan(np.radians(17.0))))


def test_bad_field_inputs_are_refused():
    with pytest.raises(ParameterError):
        BedFriction(std_deg=-1.0, length=0.3, delta_mean_deg=20.0, scale=1.0)
    with pytest.raises(ParameterError):
        BedFriction(std_deg=1.0, length=0.3, delta_mean_deg=20.0, scale=1.0, covariance="matern")
    with pytest.raises(ParameterError):
        solve(MemberParameters.from_eps([0.5, 0.6]), Numerics(cells_per_lock=8), device="cpu",
              bed=BedFriction(std_deg=[1.0, 1.0, 1.0], length=0.3, delta_mean_deg=20.0, scale=1.0))
