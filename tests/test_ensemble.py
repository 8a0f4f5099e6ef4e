"""Ensemble files: parsing, validation messages, distributions, reproducible sampling."""

from pathlib import Path

import numpy as np
import pytest

from slumpwarp.ensemble.distributions import LogNormal, Normal, TruncatedNormal, Uniform, parse_distribution
from slumpwarp.ensemble import friction_warnings, load_spec, member_uniforms, parse_spec, sample_members
from slumpwarp.core.parameters import MATERIALS, ParameterError

from ensemble_fixtures import tiny_text

ENSEMBLES = Path(__file__).resolve().parent.parent / "ensembles"
SHIPPED = ("quickstart", "fig4", "slope_sweep_ballotini100")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_ensembles_parse_and_sample(name):
    spec = load_spec(ENSEMBLES / f"{name}.toml")
    assert spec.n_members >= 1 and spec.n_batches == -(-spec.n_members // spec.batch_size)
    first = sample_members(spec, np.arange(min(spec.n_members, 50)))
    assert np.all(np.isfinite(first.eps))


def test_fig4_is_large_and_below_delta():
    spec = load_spec(ENSEMBLES / "fig4.toml")
    assert spec.n_members >= 10_000
    assert {c.material for c in spec.cases} == set(MATERIALS)
    for c in spec.cases:
        assert 10 <= c.slope_deg.nominal <= 25
        assert c.slope_deg.nominal < MATERIALS[c.material].delta_deg


def test_same_seed_same_samples_whatever_the_batching():
    whole = sample_members(parse_spec(tiny_text(4)))
    for batch_size in (1, 3, 7, 19, 100):
        spec = parse_spec(tiny_text(batch_size))
        order = list(range(spec.n_batches))[::-1]  # batch order must not matter either
        parts = {b: sample_members(spec, list(spec.batch_range(b))) for b in order}
        for field in whole.FIELDS:
            joined = np.concatenate([getattr(parts[b], field) for b in range(spec.n_batches)])
            np.testing.assert_array_equal(joined, getattr(whole, field), err_msg=field)


def test_streams_depend_on_seed_and_member_only():
    u = member_uniforms(7, [5, 2])
    np.testing.assert_array_equal(u[0], member_uniforms(7, [5])[0])
    assert not np.array_equal(member_uniforms(8, [5]), member_uniforms(7, [5]))
    assert np.all((u > 0) & (u < 1))


def test_table_defaults_are_normal_with_the_stated_uncertainty():
    spec = parse_spec(tiny_text())
    mat = MATERIALS["ballotini-100"]
    assert spec.cases[0].delta_deg == Normal(mat.delta_deg, mat.delta_uncertainty_deg)
    assert spec.cases[0].phi_deg == Normal(mat.phi_deg, mat.phi_uncertainty_deg)


def test_distribution_samples_have_the_stated_shape():
    u = (np.arange(200_000) + 0.5) / 200_000
    x = Normal(2.0, 0.5).ppf(u)
    assert abs(x.mean() - 2.0) < 1e-3 and abs(x.std() - 0.5) < 2e-3
    t = TruncatedNormal(0.0, 1.0, -0.5, 2.0).ppf(u)
    assert t.min() >= -0.5 and t.max() <= 2.0
    assert abs(np.median(Uniform(1.0, 3.0).ppf(u)) - 2.0) < 1e-4
    ln = LogNormal(0.01, 0.3).ppf(u)
    assert abs(np.median(ln) / 0.01 - 1) < 1e-3 and abs(np.log(ln).std() - 0.3) < 2e-3


def test_lock_from_area_and_aspect_ratio():
    s = sample_members(parse_spec(tiny_text()))
    rows = s.case_index == 1
    np.testing.assert_allclose(s.lock_length[rows] * s.lock_height[rows], s.area[rows], rtol=1e-14)
    np.testing.assert_allclose(s.lock_height[rows] / s.lock_length[rows], 2.0, rtol=1e-14)


@pytest.mark.parametrize("edit, match", [
    (("slope_deg = 12.0", "slope_deg = [12.0"), "malformed TOML"),
    (("slope_deg = 12.0", "slope_degs = 12.0"), r"unknown key case\[0\]\.'slope_degs' \(did you mean 'slope_deg'\?\)"),
    (("seed = 7", "seed = 7\nbatchsize = 3"), "did you mean 'batch_size'"),
    (("cells_per_lock = 20", "cells_per_lok = 20"), "did you mean 'cells_per_lock'"),
    (("std = 1.0", "std = -1.0"), r"case\[1\]\.slope_deg\.std = -1 is outside the allowed range \(0, inf\)"),
    (("members = 10", "members = 0"), r"case\[0\]\.members = 0 is outside"),
    (("members = 10", "members = -3"), r"case\[0\]\.members = -3 is outside"),
    (('dist = "uniform"', 'dist = "unifrom"'), "did you mean 'uniform'"),
    (("low = 0.08, high = 0.12", "low = 0.12, high = 0.08"), "must be below"),
    (("lock_length = 0.1", "lock_length = 0.1\narea = 0.01"), "give lock_length and lock_height, or area"),
    (('material = "ballotini-100"', 'material = "ballotini-101"'), "did you mean 'ballotini-100'"),
    (("seed = 7", "seed = 7\nmembers = 20"), "differs from the sum over cases"),
    (('precision = "float64"', 'precision = "float16"'), "numerics.precision"),
])
def test_bad_input_is_a_one_line_error_naming_the_key(edit, match):
    old, new = edit
    text = tiny_text()
    assert old in text
    with pytest.raises(ParameterError, match=match) as info:
        parse_spec(text.replace(old, new, 1))
    assert "\n" not in str(info.value)


def test_unphysical_samples_are_refused():
    text = tiny_text().replace("lock_length = 0.1", 'lock_length = { dist = "normal", mean = 0.02, std = 0.02 }')
    with pytest.raises(ParameterError, match=r"case 'b100 12deg': lock_length gives \d+ of 10 sampled values outside \(0, inf\) m"):
        sample_members(parse_spec(text))


def test_bare_number_is_fixed_and_table_needs_dist():
    assert parse_distribution("k", 3).ppf(np.array([0.2, 0.9])).tolist() == [3.0, 3.0]
    with pytest.raises(ParameterError, match="needs 'dist'"):
        parse_distribution("k", {"mean": 1.0})


def test_delta_below_slope_and_above_phi_are_counted():
    text = tiny_text().replace("slope_deg = 12.0", "slope_deg = 21.0").replace(
        'material = "mustard-1500"', 'material = "pvc-140"')
    spec = parse_spec(text)
    s = sample_members(spec)
    lines = friction_warnings(spec, s)
    slides = int(np.count_nonzero((s.delta_deg <= s.slope_deg) & (s.case_index == 0)))
    assert slides > 0
    assert any(f"delta_deg <= slope_deg for {slides} of 10 members" in line and "left_chute" in line
               for line in lines)
    assert any("delta_deg > phi_deg for 9 of 9 members (100%)" in line for line in lines)
