"""t_bulk_stop as a per-member output like t_stop (store schema version 6): the ensemble store
holds SolveResult.t_bulk_stop bitwise, with its threshold ``[numerics] stop_discharge`` in the
root attrs and the array's; a version-5 store (without it) still verifies, resumes and
summarizes, reading t_bulk_stop as NaN with a note; summarize reports t_bulk_stop_s and
``solve --json`` has t_bulk_stop (and t_bulk_stop_s with --material) with its units."""

import json
import shutil

import numpy as np
import pytest
import zarr

from slumpwarp import cli
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.solver import Status, solve
from slumpwarp.ensemble import parse_spec, storage, verify
from slumpwarp.ensemble.runner import _group_inputs, run_ensemble, solve_groups

from ensemble_fixtures import tiny_text

STOP_DISCHARGE = 0.01  # not the default, so that the store shows the file's value reached the solver
TEXT = tiny_text(4).replace('precision = "float64"\n',
                            f'precision = "float64"\nstop_discharge = {STOP_DISCHARGE}\n')


@pytest.fixture(scope="module")
def bulk_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("bulk_stop") / "b.zarr"
    run_ensemble(TEXT, path, device="cpu", workers=0, progress="none")
    return path


def _direct(spec, root, stop_discharge=None):
    """Every member solved in one solve per group, outside the runner, from the stored inputs."""
    from dataclasses import replace
    inputs = storage.read_inputs(root, slice(None))
    n = int(root.attrs["n_members"])
    numerics = spec.numerics.numerics
    if stop_discharge is not None:
        numerics = replace(numerics, stop_discharge=stop_discharge)
    out = {name: np.full(n, np.nan) for name in ("t_stop", "t_bulk_stop")}
    for picked, snapshots in solve_groups(spec, inputs, np.zeros(n, dtype=bool)):
        members, kwargs = _group_inputs(spec, inputs, np.arange(n), picked, snapshots)
        result = solve(members, numerics, device="cpu", **kwargs)
        for name in out:
            out[name][picked] = getattr(result, name)
    return out


def test_the_store_holds_solve_results_t_bulk_stop_bitwise(bulk_store):
    spec = parse_spec(TEXT)
    assert spec.numerics.numerics.stop_discharge == STOP_DISCHARGE
    root = zarr.open_group(str(bulk_store), mode="r")
    assert root.attrs["schema_version"] == storage.SCHEMA_VERSION == 6
    assert root.attrs["stop_discharge"] == STOP_DISCHARGE
    arr = root["t_bulk_stop"]
    assert arr.metadata.dimension_names == root["t_stop"].metadata.dimension_names == ("member",)
    assert (arr.shape, arr.chunks, arr.dtype) == (root["t_stop"].shape, root["t_stop"].chunks, root["t_stop"].dtype)
    assert arr.attrs["role"] == "result" and arr.attrs["stop_discharge"] == STOP_DISCHARGE
    for key in ("units", "scale", "si_units", "dimensionless_units"):
        assert arr.attrs[key] == root["t_stop"].attrs[key], key
    stored = arr[:]
    direct = _direct(spec, root)
    np.testing.assert_array_equal(stored, direct["t_bulk_stop"])
    np.testing.assert_array_equal(root["t_stop"][:], direct["t_stop"])
    arrested = root["status"][:] == int(Status.ARRESTED)
    assert arrested.any() and np.all(np.isfinite(stored[arrested]))
    assert np.all(stored[arrested] <= root["t_stop"][:][arrested])
    np.testing.assert_array_equal(np.isnan(stored), np.isnan(root["t_stop"][:]))
    # the file's threshold, not the default, reached the solver
    default = _direct(spec, root, stop_discharge=1e-3)["t_bulk_stop"]
    assert np.any(default[arrested] > stored[arrested])
    ds = storage.open_results(bulk_store)
    assert ds.t_bulk_stop.attrs["scale"] == "time_scale" and "absent" not in ds.t_bulk_stop.attrs
    assert verify.verify_store(bulk_store).ok


def test_stop_discharge_in_the_ensemble_file_is_checked():
    with pytest.raises(ParameterError, match=r"numerics.stop_discharge = -0.1 is outside the allowed range"):
        parse_spec(TEXT.replace(f"stop_discharge = {STOP_DISCHARGE}", "stop_discharge = -0.1"))
    with pytest.raises(ParameterError, match=r"numerics.stop_discharge = 'x' must be a number"):
        parse_spec(TEXT.replace(f"stop_discharge = {STOP_DISCHARGE}", 'stop_discharge = "x"'))
    assert parse_spec(tiny_text(4)).numerics.numerics.stop_discharge == 1e-3


def _as_version_5(path):
    """The store as schema version 5 wrote it: without t_bulk_stop and its attr, with digests
    over the arrays that version stored."""
    for name in storage.SCHEMA_6_ARRAYS:
        shutil.rmtree(path / name)
    root = zarr.open_group(str(path), mode="r+")
    root.attrs["schema_version"] = 5
    del root.attrs["stop_discharge"]
    for batch in np.flatnonzero(storage.done_batches(root)):
        rows = storage.batch_slice(root, int(batch))
        values = {n: root[n][rows] for n in storage.input_names(root) + storage.result_names(root)}
        root["batch_digest"][int(batch)] = storage.digest(values)
    return root


def test_a_version_5_store_verifies_resumes_and_summarizes(bulk_store, tmp_path, capsys, caplog):
    old = tmp_path / "v5.zarr"
    shutil.copytree(bulk_store, old)
    root = _as_version_5(old)
    assert verify.verify_store(old).ok  # its schema does not require t_bulk_stop
    # two batches lost: a resume reruns them, without t_bulk_stop, and they come out as before
    root["batch_done"][1] = 0
    root["batch_done"][3] = 0
    with caplog.at_level("WARNING", logger="slumpwarp.ensemble.storage"):
        summary = run_ensemble(TEXT, old, device="cpu", workers=0, progress="none")
    assert summary.batches_run == 2
    assert any("has no t_bulk_stop" in r.getMessage() for r in caplog.records)
    after = zarr.open_group(str(old), mode="r")
    assert after.attrs["schema_version"] == 5 and "t_bulk_stop" not in after
    new = zarr.open_group(str(bulk_store), mode="r")
    for name in ("h_inf", "runout", "t_stop", "steps", "status"):
        np.testing.assert_array_equal(after[name][:], new[name][:], err_msg=name)
    assert verify.verify_store(old).ok
    ds = storage.open_results(old)
    assert ds.t_bulk_stop.dims == ("member",) and bool(ds.t_bulk_stop.isnull().all())
    assert "schema version 5" in ds.t_bulk_stop.attrs["absent"]
    assert ds.t_bulk_stop.attrs["scale"] == "time_scale"
    assert cli.main(["summarize", str(old), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["all"]["t_bulk_stop_s"]["count"] == 0 and out["all"]["t_bulk_stop_s"]["mean"] is None
    assert "schema version 5" in out["t_bulk_stop_note"] and "stop_discharge" not in out
    assert out["all"]["t_stop_s"]["count"] == new["status"][:].tolist().count(int(Status.ARRESTED))
    assert cli.main(["summarize", str(old)]) == 0
    text = capsys.readouterr().out
    assert "t_bulk_stop_s" in text and "schema version 5" in text


def test_summarize_reports_t_bulk_stop_s_in_seconds(bulk_store, capsys):
    from slumpwarp.analysis.statistics import summarize
    ds = storage.open_results(bulk_store)
    s = summarize(ds)
    arrested = ds.status.values == int(Status.ARRESTED)
    seconds = (ds.t_bulk_stop * ds.time_scale).values[arrested]
    q = s.all["t_bulk_stop"]
    assert q.count == arrested.sum() and s.t_bulk_stop_note is None
    assert q.mean == pytest.approx(seconds.mean(), rel=1e-12)
    assert q.max == pytest.approx(seconds.max(), rel=1e-12)
    assert cli.main(["summarize", str(bulk_store), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["units"]["t_bulk_stop_s"] == "s" and out["all"]["t_bulk_stop_s"]["units"] == "s"
    assert "t_bulk_stop" not in out["all"] and out["stop_discharge"] == STOP_DISCHARGE
    assert out["membership"]["t_bulk_stop_s"] == "arrested"
    assert cli.main(["summarize", str(bulk_store)]) == 0
    text = capsys.readouterr().out
    assert "t_bulk_stop_s" in text and f"stop_discharge = {STOP_DISCHARGE:g}" in text


def test_solve_json_and_table_have_t_bulk_stop_with_its_unit(capsys):
    argv = ["solve", "--material", "ballotini-100", "--slope-deg", "10", "--area", "0.01",
            "--aspect-ratio", "1", "--cells-per-lock", "10", "--device", "cpu"]
    assert cli.main(argv + ["--json", "--no-deposit"]) == 0
    got = json.loads(capsys.readouterr().out)
    rec, units = got["members"][0], got["units"]
    assert 0 < rec["t_bulk_stop"] <= rec["t_stop"]
    assert rec["t_bulk_stop_s"] == pytest.approx(rec["t_bulk_stop"] * rec["time_scale"])
    assert units["t_bulk_stop"] == {"units": "1", "scale": "time_scale", "si_units": "s",
                                    "dimensionless_units": storage.TIME_UNITS}
    assert units["t_bulk_stop_s"] == {"units": "s"}
    assert got["definitions"]["stop_discharge"] == 1e-3 and "t_bulk_stop" in got["definitions"]
    # the threshold is an option; 0 gives the last step with any motion (t_bulk_stop = t_stop
    # for the paper's Coulomb model, whose layer comes to exact rest)
    assert cli.main(argv + ["--json", "--no-deposit", "--stop-discharge", "0"]) == 0
    zero = json.loads(capsys.readouterr().out)
    assert zero["definitions"]["stop_discharge"] == 0
    assert zero["members"][0]["t_bulk_stop"] >= rec["t_bulk_stop"]
    assert cli.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[1].split()
    assert "t_bulk_stop_s" in header and "t_stop_s" in header
    row = dict(zip(header, lines[2].split()))
    assert float(row["t_bulk_stop_s"]) == pytest.approx(rec["t_bulk_stop_s"], rel=1e-5)
    assert cli.main(["solve", "--eps", "0.5", "--cells-per-lock", "10", "--device", "cpu", "--json",
                     "--no-deposit"]) == 0
    dimless = json.loads(capsys.readouterr().out)
    assert dimless["members"][0]["t_bulk_stop"] > 0 and "t_bulk_stop_s" not in dimless["units"]
