"""The bed friction field exists independently of the grid (issue 16, item 1): a member's
delta(x) is one function of position, drawn on a fixed reference grid of spacing
smallest_scale, and each solver cell holds the function's average over the cell."""

import numpy as np
import pytest
import warp as wp

from slumpwarp.core.friction_fields import (friction_increment_field, reference_cells, reference_field,
                                            unit_field)
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.rheology import BedFriction
from slumpwarp.ensemble import parse_spec, sample_members, solve_inputs
from slumpwarp.ensemble.bed_spec import DEFAULT_SMALLEST_SCALE_GRAINS

DOMAIN = 6.0  # lock lengths
RESOLUTIONS = (20, 40, 80, 160)


def _bed(covariance, n=6, **kw):
    values = dict(std_deg=1.0, length=0.3, delta_mean_deg=19.0, scale=7.0, covariance=covariance, seed=9,
                  smallest_scale=0.0173)  # not commensurate with any cell width
    values.update(kw)
    return BedFriction(**values, member_index=np.arange(n) + 100)


def _fields(bed, field=unit_field):
    return {c: field(bed, int(DOMAIN * c), 1.0 / c).numpy() for c in RESOLUTIONS}


def _blocks(fine, r):
    return fine.reshape(fine.shape[0], -1, r).mean(axis=2)


@pytest.mark.parametrize("covariance", ["exponential", "gaussian"])
@pytest.mark.parametrize("field", [unit_field, friction_increment_field])
def test_coarse_cells_are_block_averages_of_fine_cells(covariance, field):
    fields = _fields(_bed(covariance), field)
    scale = np.abs(fields[160]).max()
    for coarse in RESOLUTIONS:
        for fine in RESOLUTIONS:
            if fine > coarse:
                np.testing.assert_allclose(_blocks(fields[fine], fine // coarse), fields[coarse],
                                           rtol=0, atol=1e-13 * scale, err_msg=f"{coarse} vs {fine}")
    # and each is the exact average of the reference function (piecewise constant, spacing ds)
    bed = _bed(covariance)
    n_ref = reference_cells(bed, int(DOMAIN * 20), 1.0 / 20)
    xi = reference_field(bed, n_ref).numpy()
    if field is unit_field:
        ds, m = bed.smallest_scale[0], 3
        x = (np.arange(240_000) + 0.5) * DOMAIN / 240_000  # 2000 midpoints per cell
        dense = xi[m, np.floor(x / ds).astype(int)].reshape(20 * int(DOMAIN), -1).mean(axis=1)
        np.testing.assert_allclose(fields[20][m], dense, atol=0.01)


def test_refining_does_not_multiply_weak_patches():
    """The fraction of the bed weaker than a threshold, measured as cell length, converges
    (it grew without limit when the field was drawn per cell)."""
    bed = _bed("exponential", n=64, std_deg=0.5, length=0.2, smallest_scale=0.02)
    fractions = []
    for c in RESOLUTIONS:
        xi = unit_field(bed, int(DOMAIN * c), 1.0 / c).numpy()
        fractions.append(np.mean(19.0 + 0.5 * xi < 18.0))
    assert max(fractions) - min(fractions) < 0.01, fractions


@pytest.mark.parametrize("covariance, model", [
    ("exponential", lambda r: np.exp(-r)), ("gaussian", lambda r: np.exp(-r ** 2))])
@pytest.mark.slow
def test_standard_deviation_and_correlation_length_match_the_inputs(covariance, model):
    n, length, ds = 400, 0.3, 0.02
    bed = BedFriction(std_deg=1.0, length=length, delta_mean_deg=20.0, scale=1.0, covariance=covariance,
                      seed=11, smallest_scale=ds, member_index=np.arange(n))
    cells = 300  # dx = ds: each cell is one reference value
    xi = unit_field(bed, cells, ds).numpy()
    n_eff = n * cells * ds / (2 * length)
    assert abs(xi.mean()) < 4 / np.sqrt(n_eff)
    assert abs(xi.std() - 1.0) < 2 * np.sqrt(2 / n_eff), xi.std()
    c = xi - xi.mean()
    rho = np.array([np.mean(c[:, : cells - k] * c[:, k:]) for k in range(41)]) / np.mean(c * c)
    lags = np.arange(41) * ds
    np.testing.assert_allclose(rho, model(lags / length), atol=0.03)
    k = int(np.argmax(rho < np.exp(-1)))
    crossing = lags[k - 1] + (rho[k - 1] - np.exp(-1)) / (rho[k - 1] - rho[k]) * ds
    assert abs(crossing / length - 1.0) < 0.05, crossing
    # coarse cells (5 reference values each) have the variance of the average, not 1
    coarse = unit_field(bed, cells // 5, 5 * ds).numpy()
    lag = np.abs(np.subtract.outer(np.arange(5), np.arange(5))) * ds
    expected = model(lag / length).mean()
    assert abs(coarse.var() / expected - 1.0) < 4 * np.sqrt(2 / n_eff), (coarse.var(), expected)


@pytest.mark.parametrize("covariance", ["exponential", "gaussian"])
def test_seed_stable_whatever_the_batch_and_the_grid(covariance):
    lengths = np.linspace(0.1, 0.5, 10)
    batch = BedFriction(std_deg=1.0, length=lengths, delta_mean_deg=20.0, scale=2.0, covariance=covariance,
                        seed=5, smallest_scale=0.01)
    alone = BedFriction(std_deg=1.0, length=lengths[6:8], delta_mean_deg=20.0, scale=2.0, covariance=covariance,
                        seed=5, smallest_scale=0.01, member_index=[6, 7])
    a = unit_field(batch, np.full(10, 120), 0.025).numpy()
    b = unit_field(alone, [120, 80], 0.025).numpy()
    np.testing.assert_array_equal(a[6:8, :80], b[:, :80])
    np.testing.assert_array_equal(a[6, 80:], b[0, 80:])
    # the same member on a finer grid of another batch: block averages of it
    c = unit_field(alone, [480, 320], 0.025 / 4).numpy()
    np.testing.assert_allclose(_blocks(c, 4), b, rtol=0, atol=1e-13)
    other = BedFriction(std_deg=1.0, length=lengths, delta_mean_deg=20.0, scale=2.0, covariance=covariance,
                        seed=6, smallest_scale=0.01)
    assert not np.allclose(unit_field(other, np.full(10, 120), 0.025).numpy(), a)


def test_the_field_is_a_function_of_position_in_metres():
    """Two locks (x0 = 0.1 and 0.2 m) with the same bed in metres: cells of the same width in
    metres (5 mm) hold the same values."""
    length_m, ds_m = 0.02, 0.00175
    fields = []
    for x0, cells_per_lock in ((0.1, 20), (0.2, 40)):
        bed = BedFriction(std_deg=0.5, length=length_m / x0, smallest_scale=ds_m / x0, delta_mean_deg=19.0,
                          scale=1.0, seed=3, member_index=[42])
        fields.append(unit_field(bed, 200, 1.0 / cells_per_lock).numpy()[0])
    np.testing.assert_allclose(fields[0], fields[1], rtol=0, atol=1e-12)


def test_zero_std_gives_an_exactly_zero_increment():
    bed = _bed("exponential", std_deg=0.0)
    for c in RESOLUTIONS:
        inc = friction_increment_field(bed, int(DOMAIN * c), 1.0 / c).numpy()
        assert np.all(inc == 0.0) and not np.any(np.signbit(inc))


def test_bad_smallest_scale_is_refused():
    with pytest.raises(ParameterError, match="smallest_scale"):
        BedFriction(std_deg=1.0, length=0.3, delta_mean_deg=20.0, scale=1.0, smallest_scale=0.0)
    with pytest.raises(ParameterError, match=r"smallest_scale = 0.5 exceeds the correlation length"):
        BedFriction(std_deg=1.0, length=0.3, delta_mean_deg=20.0, scale=1.0, smallest_scale=0.5)
    assert BedFriction(std_deg=1.0, length=0.3, delta_mean_deg=20.0, scale=1.0).smallest_scale[0] == \
        pytest.approx(0.03)


SPEC = """
name = "bed grid"
seed = 3
batch_size = 2
[numerics]
cells_per_lock = 5
[[case]]
material = "ballotini-350"
members = 2
slope_deg = 17.5
chute_length = 0.6
lock_length = 0.1
lock_height = 0.05
bed = { std_deg = 0.5, length = 0.02 }
"""


def _solve_inputs(text):
    spec = parse_spec(text)
    s = sample_members(spec)
    inputs = {"case_index": s.case_index, "K": s.K, "slope_deg": s.slope_deg, "lock_length": s.lock_length,
              "lock_height": s.lock_height, "delta_deg": s.delta_deg, "chute_length": s.chute_length,
              **s.closure}
    return solve_inputs(spec, inputs, s.member)


def test_spec_default_is_grain_diameters_and_the_key_is_validated():
    bed = _solve_inputs(SPEC).bed
    np.testing.assert_allclose(bed.smallest_scale, DEFAULT_SMALLEST_SCALE_GRAINS * 350e-6 / 0.1)
    bed = _solve_inputs(SPEC.replace("length = 0.02 }", "length = 0.02, smallest_scale = 0.004 }")).bed
    np.testing.assert_allclose(bed.smallest_scale, 0.04)
    for value, match in (("-0.001", r"bed\.smallest_scale = -0.001 is outside the allowed range \(0, 1\] m"),
                         ("0.05", r"bed\.smallest_scale = 0.05 is outside the allowed range \(0, length = 0.02\]"),
                         ('"fine"', r"bed\.smallest_scale = 'fine' must be a number of metres"),
                         ('{ dist = "uniform", low = 0.001, high = 0.002 }', r"bed\.smallest_scale .* must be a number")):
        with pytest.raises(ParameterError, match=match):
            parse_spec(SPEC.replace("length = 0.02 }", f"length = 0.02, smallest_scale = {value} }}"))
    with pytest.raises(ParameterError, match=r"bed\.smallest_scale = 0.00175 m exceeds the sampled"):
        _solve_inputs(SPEC.replace("length = 0.02", "length = 0.001"))


@pytest.mark.skipif(wp.get_cuda_device_count() == 0, reason="needs CUDA")
@pytest.mark.parametrize("covariance", ["exponential", "gaussian"])
def test_the_bed_field_on_cuda_is_the_cpus_bit_for_bit(covariance):
    """wp.randn is float32 and its log/cos differ between devices by a float32 ulp; a field
    drawn on the card moved rough-bed deposits by 0.49% (h_inf). The field is drawn on the CPU
    and copied, so a member's bed is the same function on every device."""
    bed = _bed(covariance)
    cells = np.arange(6) * 40 + 200
    for field in (unit_field, friction_increment_field):
        on_cpu = field(bed, cells, 0.025, "cpu").numpy()
        on_cuda = field(bed, cells, 0.025, "cuda:0")
        assert on_cuda.device.is_cuda
        assert np.array_equal(on_cuda.numpy(), on_cpu)
