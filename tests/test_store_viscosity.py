"""The store records each variant's viscosity closure and steady-depth tolerance and each
member's nu (schema version 5): ``variant_viscosity``, ``variant_viscosity_nu``,
``variant_steady_depth_rate`` and the input ``viscosity``; a version-4 store (without them)
still resumes, verifies and summarizes; verify finds a corrupted ``viscosity``."""

import shutil

import numpy as np
import pytest
import zarr

from slumpwarp.ensemble import parse_spec, storage, verify
from slumpwarp.ensemble.runner import run_ensemble
from slumpwarp.ensemble.sampling import member_viscosity, sample_members, solve_inputs

# two variants: inviscid mu(I) (its steady-depth tolerance is the law's default) and Coulomb
# with a constant nu and a steady_depth_rate set in the file; slopes and locks vary so that
# each member's nu in lock units is its own
TWO_VARIANTS = """
name = "store viscosity"
seed = 11
batch_size = 2

[numerics]
cells_per_lock = 8
precision = "float64"
t_max = 4.0

[[variant]]
name = "inviscid"
law = "mu_i"

[[variant]]
name = "viscous"
viscosity = "constant"
viscosity_nu = 0.004
steady_depth_rate = 1e-6

[defaults]
material = "ballotini-100"
members = 3
chute_length = 0.6
lock_length = { dist = "uniform", low = 0.08, high = 0.12 }
lock_height = 0.05

[[case]]
name = "18-20deg"
slope_deg = { dist = "uniform", low = 18.0, high = 20.0 }
"""


@pytest.fixture(scope="module")
def viscous_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("store_viscosity") / "v.zarr"
    run_ensemble(TWO_VARIANTS, path, device="cpu", workers=0, progress="none")
    return path


def _copy(store, tmp_path, name="copy.zarr"):
    out = tmp_path / name
    shutil.copytree(store, out)
    return out


def _stored_inputs(root, rows=slice(None)):
    return {n: root[n][rows] for n in storage.input_names(root)}


def test_the_store_holds_each_variants_closure_and_each_members_nu(viscous_store):
    spec = parse_spec(TWO_VARIANTS)
    root = zarr.open_group(str(viscous_store), mode="r")
    assert root.attrs["schema_version"] == storage.SCHEMA_VERSION >= 5
    assert [str(v) for v in root["variant_viscosity"][:].tolist()] == [v.viscosity.form for v in spec.variants]
    nu = root["variant_viscosity_nu"][:]
    assert np.isnan(nu[0]) and nu[1] == spec.variants[1].viscosity.nu
    np.testing.assert_array_equal(root["variant_steady_depth_rate"][:],
                                  [v.rheology.depth_rate_tolerance for v in spec.variants])
    assert root["variant_steady_depth_rate"][0] > 0  # mu_i's default, not "unset"
    inputs = _stored_inputs(root)
    stored = inputs["viscosity"]
    for j, variant in enumerate(spec.variants):
        rows = np.flatnonzero(inputs["variant"] == j)
        picked = {n: v[rows] for n, v in inputs.items()}
        solved = solve_inputs(spec, picked, rows)  # what the runner gave the solver
        if variant.viscosity.form == "none":
            np.testing.assert_array_equal(stored[rows], 0.0)
            assert solved.closure is None or not np.any(solved.closure.viscosity)
            continue
        np.testing.assert_array_equal(stored[rows], member_viscosity(variant, picked))
        np.testing.assert_array_equal(stored[rows], solved.closure.viscosity)
        assert np.all(stored[rows] > 0) and np.unique(stored[rows]).size == rows.size
    np.testing.assert_array_equal(stored, sample_members(spec).viscosity)
    attrs = root["viscosity"].attrs
    assert attrs["role"] == "input" and attrs["units"] == "1" and "lock units" in attrs["long_name"]
    for name in storage.SCHEMA_5_ARRAYS:
        assert root[name].attrs["long_name"], name
    assert verify.verify_store(viscous_store).ok


def test_an_inviscid_ensemble_stores_no_viscosity_input():
    """Like the closure inputs, ``viscosity`` is stored only when some variant is viscous; the
    variant tables still say every variant is inviscid."""
    text = TWO_VARIANTS.replace('viscosity = "constant"\nviscosity_nu = 0.004\n', "")
    spec = parse_spec(text)
    assert not spec.is_viscous and sample_members(spec).viscosity is None
    grid = storage.Grid.of(spec, sample_members(spec))
    root = storage.create_template(zarr.storage.MemoryStore(), spec, None, grid, "cpu")
    assert "viscosity" not in root and "variant_viscosity" in root
    assert "viscosity" not in storage.input_values(spec, sample_members(spec))
    values = storage.coordinate_values(spec, grid)
    assert values["variant_viscosity"].tolist() == ["none", "none"]
    assert np.all(np.isnan(values["variant_viscosity_nu"]))


def _as_version_4(path):
    """The store as schema version 4 wrote it: without the arrays of versions 5 on (the
    version-5 arrays, version 6's t_bulk_stop) and with digests over the arrays that version stored."""
    for name in [n for n, v in storage.ADDED_IN.items() if v > 4 and (path / n).exists()]:
        shutil.rmtree(path / name)
    root = zarr.open_group(str(path), mode="r+")
    root.attrs["schema_version"] = 4
    for batch in np.flatnonzero(storage.done_batches(root)):
        rows = storage.batch_slice(root, int(batch))
        values = {n: root[n][rows] for n in storage.input_names(root) + storage.result_names(root)}
        root["batch_digest"][int(batch)] = storage.digest(values)
    return root


def test_a_version_4_store_still_verifies_repairs_resumes_and_reads(viscous_store, tmp_path):
    from slumpwarp.analysis.statistics import summarize
    old = _copy(viscous_store, tmp_path, "v4.zarr")
    root = _as_version_4(old)
    report = verify.verify_store(old)
    assert report.ok, report.as_dict()  # its schema does not require the version-5 arrays
    # damaged inputs of a version-4 store are rewritten without the arrays it never had
    delta = root["delta_deg"][0]
    root["delta_deg"][0] = delta + 1.0
    report = verify.verify_store(old)
    assert report.damaged_inputs == [0]
    verify.repair(zarr.open_group(str(old), mode="r+"), report)
    assert root["delta_deg"][0] == delta and "viscosity" not in zarr.open_group(str(old), mode="r")
    # resumed: only the batch the repair unmarked runs again, and its members come out as before
    summary = run_ensemble(TWO_VARIANTS, old, device="cpu", workers=0, progress="none")
    assert (summary.batches_run, summary.batches_skipped) == (1, 2)
    after = zarr.open_group(str(old), mode="r")
    assert after.attrs["schema_version"] == 4
    assert not any(name in after for name in storage.SCHEMA_5_ARRAYS)
    new = zarr.open_group(str(viscous_store), mode="r")
    for name in ("h_inf", "runout", "t_stop", "steps", "status"):
        np.testing.assert_array_equal(after[name][:], new[name][:], err_msg=name)
    assert verify.verify_store(old).ok
    ds = storage.open_results(old)
    assert "viscosity" not in ds and "variant_viscosity" not in ds
    assert summarize(ds).all.members == new["member"].shape[0]


def test_verify_finds_a_corrupted_viscosity_and_repair_restores_it(viscous_store, tmp_path):
    path = _copy(viscous_store, tmp_path)
    root = zarr.open_group(str(path), mode="r+")
    viscous = int(np.flatnonzero(root["viscosity"][:] > 0)[-1])
    good = root["viscosity"][viscous]
    root["viscosity"][viscous] = 1.01 * good
    batch = viscous // int(root.attrs["batch_size"])
    report = verify.verify_store(path)
    assert not report.ok and report.damaged_inputs == [batch]
    assert "viscosity" in report.damaged[batch]
    verify.repair(root, report)
    assert root["viscosity"][viscous] == good
    again = verify.verify_store(path)
    assert again.missing == [batch] and not again.damaged_inputs and not again.damaged
