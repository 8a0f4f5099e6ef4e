"""The zarr store: template and inputs before solving, round trip, refusal, equality with solve."""

import json
import subprocess
import sys

import dask.array as da
import numpy as np
import pytest
import zarr

from slumpwarp.ensemble import storage
from slumpwarp.ensemble import parse_spec, sample_members
from slumpwarp.core.parameters import MemberParameters, ParameterError
from slumpwarp.ensemble.runner import run_ensemble
from slumpwarp.core.solver import solve

from ensemble_fixtures import tiny_text


@pytest.fixture(scope="module")
def spec():
    return parse_spec(tiny_text(4))


@pytest.fixture(scope="module")
def store(tmp_path_factory, spec):
    path = tmp_path_factory.mktemp("store") / "tiny.zarr"
    run_ensemble(spec, path, device="cpu", workers=0, progress="none")
    return path


def _sample(spec):
    return lambda: (sample_members(spec), [])


def test_template_and_inputs_come_before_any_solving(tmp_path, spec):
    root = storage.open_store(tmp_path / "t.zarr", spec, _sample(spec), "cpu")
    assert root.attrs["inputs_complete"] is True
    assert not storage.done_batches(root).any()
    s = sample_members(spec)
    np.testing.assert_array_equal(root["delta_deg"][:], s.delta_deg)
    np.testing.assert_array_equal(root["case_index"][:], s.case_index)
    assert np.all(np.isnan(root["h_inf"][:])) and np.all(root["status"][:] == -1)
    # only input chunks exist: no result was written
    assert not list((tmp_path / "t.zarr" / "h_inf").glob("c/*"))


def test_round_trip_dims_coords_attrs_units(store, spec):
    ds = storage.open_results(store)
    assert dict(ds.sizes) == {"member": 19, "x": ds.sizes["x"], "case": 2, "batch": 5,
                                "digest_byte": 32}
    np.testing.assert_array_equal(ds.member.values, np.arange(19))
    np.testing.assert_allclose(ds.x.values, (np.arange(ds.sizes["x"]) + 0.5) / 20)
    assert ds.sizes["x"] == int(np.rint(1.0 / sample_members(spec).lock_length.min() * 20))
    assert ds.attrs["ensemble_text"] == spec.text and ds.attrs["seed"] == 7
    assert ds.attrs["precision"] == "float64" and ds.attrs["device"] == "cpu"
    assert {"package_version", "warp_version", "ensemble_sha256"} <= ds.attrs.keys()
    assert list(ds.case_name.values) == ["b100 12deg", "mustard 15deg a=2"]
    assert list(ds.case_material.values) == ["ballotini-100", "mustard-1500"]
    np.testing.assert_array_equal(ds.case_slope_deg.values, [12.0, 15.0])
    np.testing.assert_allclose(ds.case_aspect_ratio.values, [1.0, 2.0])
    for name in list(storage.INPUTS) + list(storage.RESULTS) + ["deposit"]:
        assert "units" in ds[name].attrs, name
        assert ds[name].dims[0] == "member"
        assert ds[name].encoding["chunks"][0] == spec.batch_size, name
    assert ds.deposit.dims == ("member", "x") and ds.deposit.attrs["units"] == "1" and ds.deposit.attrs["scale"] == "lock_height"
    assert ds.status.dtype == np.int8 and set(ds.status.values) <= {1, 2}
    assert ds.batch_done.values.tolist() == [1] * 5
    np.testing.assert_array_equal(da.from_zarr(str(store), component="h_inf").compute(), ds.h_inf.values)
    for name, arr in zarr.open_group(str(store), mode="r").arrays():
        assert arr.metadata.dimension_names is not None, name


def test_member_in_store_equals_solve_of_its_inputs(store, spec):
    ds = storage.open_results(store).load()
    s = sample_members(spec)
    for k in (0, 13):
        one = MemberParameters.from_dimensional(s.slope_deg[k], s.lock_length[k], s.lock_height[k],
                                                s.delta_deg[k], s.chute_length[k], s.K[k])
        r = solve(one, spec.numerics.numerics, device="cpu")
        for name in storage.RESULTS:
            if name == "mass_error":  # summed over the batch's padded row: round-off only
                np.testing.assert_allclose(ds[name].values[k], r.mass_error[0], rtol=0, atol=1e-15)
            else:
                np.testing.assert_array_equal(ds[name].values[k], getattr(r, name)[0], err_msg=name)
        n = r.deposit.shape[1]
        np.testing.assert_array_equal(ds.deposit.values[k, :n], r.deposit[0])
        assert np.all(np.isnan(ds.deposit.values[k, n:]))


@pytest.mark.slow
def test_member_in_store_equals_the_solve_command(store):
    ds = storage.open_results(store).load()
    k = 3
    v = {name: float(ds[name].values[k]) for name in ("slope_deg", "lock_length", "lock_height",
                                                       "delta_deg", "phi_deg", "chute_length")}
    cmd = [sys.executable, "-m", "slumpwarp.cli", "solve", "--material", "ballotini-100",
           "--slope-deg", repr(v["slope_deg"]), "--lock-length", repr(v["lock_length"]),
           "--lock-height", repr(v["lock_height"]), "--delta-deg", repr(v["delta_deg"]),
           "--phi-deg", repr(v["phi_deg"]), "--chute-length", repr(v["chute_length"]),
           "--cells-per-lock", "20", "--precision", "float64", "--device", "cpu", "--json", "--no-deposit"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    rec = json.loads(out.stdout)["members"][0]
    x0, h0 = v["lock_length"], v["lock_height"]
    assert rec["status"] == "arrested" and ds.status.values[k] == 1
    np.testing.assert_allclose(rec["K"], ds.K.values[k], rtol=1e-14)
    # the data contract (issue 19): h_inf is in h0 everywhere, h_inf_m in m
    np.testing.assert_allclose(rec["h_inf"], ds.h_inf.values[k], rtol=1e-13)
    np.testing.assert_allclose(rec["h_inf_m"], ds.h_inf.values[k] * h0, rtol=1e-13)
    np.testing.assert_allclose(rec["runout_m"], ds.runout.values[k] * x0, rtol=1e-13)
    np.testing.assert_allclose(rec["runout_mass99_m"], ds.runout_mass99.values[k] * x0, rtol=1e-13)
    np.testing.assert_allclose(rec["t_stop_s"], ds.t_stop.values[k] * ds.time_scale.values[k], rtol=1e-12)
    assert rec["steps"] == ds.steps.values[k]


def test_another_ensemble_is_refused_unless_overwrite(tmp_path, spec):
    path = tmp_path / "s.zarr"
    storage.open_store(path, spec, _sample(spec), "cpu")
    other = parse_spec(tiny_text(4).replace("seed = 7", "seed = 8"))
    with pytest.raises(ParameterError, match=r"holds ensemble 'tiny' from another ensemble text \(seed 7\); pass --overwrite"):
        storage.open_store(path, other, _sample(other), "cpu")
    root = storage.open_store(path, other, _sample(other), "cpu", overwrite=True)
    assert root.attrs["seed"] == 8
    same = storage.open_store(path, other, _sample(other), "cpu")  # resume: reopened, not rebuilt
    assert same.attrs["created"] == root.attrs["created"]


def test_a_directory_that_is_not_a_store_is_never_deleted(tmp_path, spec):
    path = tmp_path / "data"
    path.mkdir()
    (path / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ParameterError, match="output"):
            storage.open_store(path, spec, _sample(spec), "cpu", overwrite=overwrite)
    assert (path / "notes.txt").read_text() == "keep me"


def test_summary_counts_only_done_batches(tmp_path, store, spec):
    info = storage.store_summary(store)
    assert info["members_done"] == 19 and info["complete"]
    assert sum(info["status_counts"].values()) == 19
    zarr.open_array(str(store / "batch_done"), mode="r+")  # readable on its own
    with pytest.raises(ParameterError, match="not a slumpwarp ensemble store"):
        storage.store_summary(tmp_path)


SNAPSHOTS = "times = [0.0, 0.5, 2.0]\nmembers_per_case = 2"


@pytest.mark.slow
def test_snapshots_for_the_first_members_of_each_case(tmp_path):
    spec = parse_spec(tiny_text(4, SNAPSHOTS))
    path = tmp_path / "snap.zarr"
    run_ensemble(spec, path, device="cpu", workers=0, progress="none")
    ds = storage.open_results(path)
    # the data contract's layout (issue 19): the zarr arrays' dim "time" is opened as "t"
    assert ds.t.values.tolist() == [0.0, 0.5, 2.0] and ds.t.attrs["dimensionless_units"] == storage.TIME_UNITS
    assert ds.t.attrs["units"] == "1" and ds.t.attrs["scale"] == "time_scale"
    assert np.flatnonzero(ds.has_snapshots.values).tolist() == [0, 1, 10, 11]
    assert ds.snapshot_h.dims == ("member", "t", "x") and ds.snapshot_front.dims == ("member", "t")
    assert ds.snapshot_h.encoding["chunks"] == (4, 1, ds.sizes["x"])
    assert ds.snapshot_tip.encoding["chunks"] == (4, 3)
    s = sample_members(spec)
    for k in (1, 5, 11):
        one = MemberParameters.from_dimensional(s.slope_deg[k], s.lock_length[k], s.lock_height[k],
                                                s.delta_deg[k], s.chute_length[k], s.K[k])
        wants = bool(ds.has_snapshots.values[k])
        r = solve(one, spec.numerics.numerics, device="cpu",
                  snapshot_times=spec.snapshots.times if wants else None)
        for name in ("h_inf", "runout", "t_stop", "steps", "status"):
            np.testing.assert_array_equal(ds[name].values[k], getattr(r, name)[0], err_msg=name)
        if not wants:
            assert np.all(np.isnan(ds.snapshot_h.values[k])) and np.all(np.isnan(ds.snapshot_front.values[k]))
            continue
        n = r.snapshots.h.shape[2]
        np.testing.assert_array_equal(ds.snapshot_h.values[k, :, :n], r.snapshots.h[0])
        np.testing.assert_array_equal(ds.snapshot_u.values[k, :, :n], r.snapshots.u[0])
        np.testing.assert_array_equal(ds.snapshot_front.values[k], r.snapshots.front[0])
        np.testing.assert_array_equal(ds.snapshot_tip.values[k], r.snapshots.tip[0])
        np.testing.assert_array_equal(ds.snapshot_h.values[k, 0, :20], 1.0)  # t = 0: the lock
        assert np.all(ds.snapshot_h.values[k, :, :n] >= 0)
    from slumpwarp.ensemble import verify
    assert verify.verify_store(path).ok


@pytest.mark.slow
def test_snapshots_for_every_member_and_the_batching_does_not_matter(tmp_path):
    paths = []
    for batch_size in (4, 7):
        paths.append(tmp_path / f"all{batch_size}.zarr")
        run_ensemble(tiny_text(batch_size, "times = [1.0, 3.0]"), paths[-1], device="cpu", workers=0,
                     progress="none")
    a, b = (storage.open_results(p) for p in paths)
    assert a.has_snapshots.values.all()
    for name in ("snapshot_h", "snapshot_u", "snapshot_front", "snapshot_tip"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert np.isfinite(a.snapshot_front.values).all()


def test_a_store_of_an_older_schema_is_not_resumed(tmp_path):
    """Before schema 4 bed fields were drawn per cell and every event counted as a refailure:
    continuing such a store would mix two beds or two meanings in one ensemble."""
    text = tiny_text(4).replace('name = "b100 12deg"',
                                'name = "b100 12deg"\nbed = { std_deg = 0.5, length = 0.02 }')
    for name, body in (("bed", text), ("plain", tiny_text(4))):
        spec = parse_spec(body)
        path = tmp_path / f"{name}.zarr"
        root = storage.open_store(path, spec, _sample(spec), "cpu")
        assert storage.open_store(path, spec, _sample(spec), "cpu").attrs["schema_version"] == storage.SCHEMA_VERSION
        root.attrs["schema_version"] = 3
        with pytest.raises(storage.StoreError, match="cannot be continued"):
            storage.open_store(path, spec, _sample(spec), "cpu")
