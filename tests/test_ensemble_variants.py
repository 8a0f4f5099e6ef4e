"""Closure variants, closure inputs and bed-friction fields in ensemble files: parsing, the
sampling columns (old files unchanged), a store member equals ``solve`` of its inputs, and
the refailure summary equals NumPy on the stored fields."""

import hashlib

import json

import numpy as np
import pytest
import zarr

from slumpwarp.ensemble import storage
from slumpwarp.analysis import statistics
from slumpwarp.cli.analysis import format_summary
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.solver import solve
from slumpwarp.ensemble import Samples, parse_spec, sample_members, solve_group_keys, solve_inputs, verify
from slumpwarp.ensemble.runner import run_ensemble

from ensemble_fixtures import tiny_text

VARIANTS = """
name = "variants"
seed = 11
batch_size = 5

[numerics]
cells_per_lock = 5
precision = "float64"

[[variant]]
name = "sd"
law = "static_dynamic"
refailure_min_rest = 2.0
delta_static_deg = { dist = "uniform", low = 0.0, high = 0.5 }

[[variant]]
name = "mu_i"
law = "mu_i"
mu_2_deg = { dist = "normal", mean = 11.86, std = 1.0 }

[defaults]
material = "ballotini-350"
members = 3
chute_length = 0.6
lock_length = 0.1
lock_height = 0.05

[[case]]
name = "rough"
slope_deg = 17.5
bed = { covariance = "exponential", std_deg = { dist = "uniform", low = 0.5, high = 1.0 }, length = 0.02 }

[[case]]
name = "smooth, collapsing"
slope_deg = 12.0
collapse_factor = 1.0
"""


def _edit(old, new):
    return lambda t: t.replace(old, new, 1)


@pytest.mark.parametrize("edit, match", [
    (_edit('law = "mu_i"', 'law = "mu_j"'), r"variant\[1\]\.law = 'mu_j' is unknown"),
    (_edit('name = "mu_i"\n', 'name = "mu_i"\nshape_factor = { dist = "uniform", low = 1.0, high = 1.2 }\n'),
     r"variant\[1\]\.shape_factor must be a number"),
    (_edit('name = "mu_i"\n', 'name = "mu_i"\nshape_factor = 3.0\n'), r"variant\[1\]\.shape_factor"),
    (_edit('name = "mu_i"\n', 'name = "mu_i"\nflow_rule_beta = 0.1\n'),
     r"variant\[1\]\.flow_rule_beta is not used by law = 'mu_i'"),
    (_edit('name = "mu_i"\n', 'name = "mu_i"\nstop_lenght_factor = 1\n'), r"unknown key variant\[1\]\.'stop_lenght_factor'"),
    (_edit('name = "mu_i"\n', 'name = "mu_i"\nt_max_factor = 0\n'), r"variant\[1\]\.t_max_factor = 0"),
    (_edit('name = "sd"', 'name = "mu_i"'), r"variant name = 'mu_i' is used by 2 variants"),
    (_edit("collapse_factor = 1.0", "collapse_factor = 1.0\ndelta_static_deg = 1.0"),
     r"case\[1\]\.delta_static_deg is also set by variant 'sd'"),
    (_edit("collapse_factor = 1.0", "collapse_factor = 1.0\ndelta_2_deg = 1.0"),
     r"case\[1\]\.delta_2_deg is not used by any variant's law"),
    (_edit('covariance = "exponential"', 'covariance = "matern"'), r"case\[0\]\.bed\.covariance = 'matern'"),
    (_edit(", length = 0.02 }", " }"), r"case\[0\]\.bed\.length is required"),
    (_edit("length = 0.02 }", "length = 0.02, slip_rate = 1.0 }"), r"case\[0\]\.bed: slip events need every one"),
    (_edit("length = 0.02 }", "length = -0.02 }"), r"case\[0\]\.bed\.length = -0.02 is outside"),
    (_edit("length = 0.02 }", "length = 0.02, sigma = 1 }"), r"unknown key case\[0\]\.bed\.'sigma'"),
    (_edit('law = "mu_i"\nmu_2_deg = { dist = "normal", mean = 11.86, std = 1.0 }', 'law = "hysteresis"'),
     r"needs delta_3_deg"),
    (_edit("seed = 11", "seed = 4294967296"), r"seed = 4294967296 must be below 2\^31"),
    (_edit("collapse_factor = 1.0", "collapse_factor = -1.0"), r"collapse_factor gives 3 of 3 sampled values outside"),
    (_edit("mean = 11.86, std = 1.0", "mean = -11.86, std = 1.0"), r"mu_2_deg gives 3 of 3 sampled values"),
])
def test_bad_closure_keys_are_one_line_errors_naming_the_key(edit, match):
    with pytest.raises(ParameterError, match=match) as err:
        sample_members(parse_spec(edit(VARIANTS)))
    assert "\n" not in str(err.value)


def test_variant_layout_and_closure_columns():
    spec = parse_spec(VARIANTS)
    assert spec.n_members == 12 and spec.n_variants == 2
    s = sample_members(spec)
    np.testing.assert_array_equal(s.case_index, [0] * 6 + [1] * 6)
    np.testing.assert_array_equal(s.variant, [0, 0, 0, 1, 1, 1] * 2)
    assert spec.closure_inputs == ("delta_static_deg", "mu_s_deg", "mu_2_deg", "inertial_number_0",
                                   "diameter_um", "collapse_factor", "bed_std_deg", "bed_length")
    sd, mu = s.variant == 0, s.variant == 1
    assert np.all(np.isnan(s.closure["mu_2_deg"][sd])) and np.all(np.isnan(s.closure["delta_static_deg"][mu]))
    assert np.all(s.closure["diameter_um"][mu] == 350.0)  # Table I
    assert np.all(np.isnan(s.closure["bed_std_deg"][6:])) and np.all(s.closure["bed_length"][:6] == 0.02)
    # the closure inputs take their own columns of the member's stream: a subset draws the same
    sub = sample_members(spec, [4, 9])
    for k, v in sub.closure.items():
        np.testing.assert_array_equal(v, s.closure[k][[4, 9]])


OLD_FILES_SHA256 = "2183917181d573bf04d6985b7193e158049afdb9c633dcd977e93f742b0f6539"


def test_old_ensemble_files_sample_exactly_as_before():
    """sha256 of every sampled input of the shipped pre-closure files and the tiny fixture,
    computed with the sampler before the closure columns were appended."""
    h = hashlib.sha256()
    texts = [open(f"ensembles/{n}.toml").read() for n in ("quickstart", "fig4", "slope_sweep_ballotini100")]
    for text in texts + [tiny_text()]:
        spec = parse_spec(text)
        assert spec.closure_inputs == () and not spec.has_variants
        s = sample_members(spec)
        for f in ("member",) + Samples.FIELDS:
            h.update(np.ascontiguousarray(getattr(s, f)).tobytes())
    assert h.hexdigest() == OLD_FILES_SHA256


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("variants") / "v.zarr"
    run_ensemble(VARIANTS, path, device="cpu", workers=0, progress="none")
    return path


@pytest.mark.slow
def test_stored_members_equal_solve_of_their_inputs(store):
    spec = parse_spec(VARIANTS)
    root = zarr.open_group(str(store), mode="r")
    inputs = {n: root[n][:] for n in storage.input_names(root)}
    assert {"variant", "bed_std_deg", "delta_static_deg", "mu_2_deg", "collapse_factor"} <= inputs.keys()
    assert list(root["variant_law"][:]) == ["static_dynamic", "mu_i"]
    keys = solve_group_keys(spec, inputs)
    for k in (1, 4, 7, 10):  # every (case, variant): bed + static_dynamic, bed + mu(I), collapse + both
        one = solve_inputs(spec, {n: v[[k]] for n, v in inputs.items()}, [k])
        assert (one.bed is not None) == (k < 6) and one.closure is not None
        r = solve(one.members, spec.numerics.numerics, device="cpu", **one.kwargs())
        for name in storage.RESULTS:
            got = root[name][k]
            if name == "mass_error":
                np.testing.assert_allclose(got, r.mass_error[0], rtol=0, atol=1e-15)
            else:
                np.testing.assert_array_equal(got, getattr(r, name)[0], err_msg=f"member {k} {name}")
        n = r.deposit.shape[1]
        np.testing.assert_array_equal(root["deposit"][k, :n], r.deposit[0])
    assert len(set(keys.tolist())) == 4
    assert verify.verify_store(str(store)).ok


@pytest.mark.slow
def test_verify_finds_a_changed_closure_input(store, tmp_path):
    import shutil
    copy = tmp_path / "c.zarr"
    shutil.copytree(store, copy)
    root = zarr.open_group(str(copy), mode="r+")
    root["mu_2_deg"][3] = root["mu_2_deg"][3] + 1.0
    report = verify.verify_store(str(copy))
    assert report.damaged_inputs == [0] and "mu_2_deg" in report.damaged[0]


def test_refailure_summary_equals_numpy(store):
    ds = storage.open_results(store)
    summary = statistics.summarize(ds, quantile_method="exact")
    ref = summary.refailure
    assert ref is not None and ref.variants == ("sd", "mu_i")
    root = zarr.open_group(str(store), mode="r")
    status, count, surges = root["status"][:], root["refailure_count"][:], root["surge_count"][:]
    ext = root["runout_extension"][:] * root["lock_length"][:]
    rows = [slice(3 * g, 3 * g + 3) for g in range(4)] + [slice(0, 12)]
    for g, r in zip(list(ref.groups) + [ref.all], rows):
        run = status[r] >= 0
        assert g.members == run.sum()
        p = np.mean(count[r][run] > 0)
        assert g.probability == pytest.approx(p, abs=1e-15) and g.refailed == np.sum(count[r][run] > 0)
        for (mean, se), events in ((g.refailures, count[r][run]), (g.surges, surges[r][run])):
            assert mean == pytest.approx(events.mean(), abs=1e-15)
            assert se == pytest.approx(events.std(ddof=1) / np.sqrt(events.size), abs=1e-15)
        e = ext[r][run & np.isfinite(ext[r])]
        assert g.extension.count == e.size
        if e.size:
            assert g.extension.mean == pytest.approx(e.mean(), rel=1e-12, abs=1e-15)
            for q in (0.05, 0.5, 0.95):
                assert g.extension.q(q) == pytest.approx(np.quantile(e, q), rel=1e-12, abs=1e-15)
    assert [(g.case, g.variant) for g in ref.groups] == [("rough", "sd"), ("rough", "mu_i"),
                                                         ("smooth, collapsing", "sd"),
                                                         ("smooth, collapsing", "mu_i")]
    # no member of this store refails since issue 24: the rough bed's 'refailures' were HLL's
    # drain of resting cells; issue 29 brings cases that refail by their physics
    assert ref.all.refailed == 0
    text = format_summary(summary)
    assert "P(refail)" in text and "rough / mu_i" in text and "surges/member" in text
    assert summary.to_dict()["refailure"]["all"]["surges_per_member"]["mean"] == pytest.approx(
        surges[status >= 0].mean(), abs=1e-15)
    assert summary.to_dict()["refailure"]["all"]["members_run"] == 12


@pytest.mark.slow
def test_figures_include_refailure_probability(store, tmp_path):
    from slumpwarp.analysis import report
    rep = report.write_store_figures(storage.open_results(store), tmp_path, full_model=False)
    assert tmp_path / "refailure_probability" in rep.written
    assert (tmp_path / "refailure_probability.png").is_file()
    # the sidecar holds what the panels draw: the summary's values, the events per member
    side = json.loads((tmp_path / "refailure_probability.json").read_text())
    summary = statistics.summarize(storage.open_results(store), quantile_method="exact").refailure
    by_group = {(g.case, g.variant): g for g in summary.groups}
    for row in side["groups"]:
        g = by_group[row["case"], row["variant"]]
        assert row["surges_per_member"] == pytest.approx(list(g.surges), nan_ok=True)
        assert row["refailures_per_member"] == pytest.approx(list(g.refailures), nan_ok=True)
        e = g.extension
        if e.count > 1:
            assert row["extension_mean_standard_error_m"] == pytest.approx(e.std / np.sqrt(e.count))
