"""Issue 19: one data contract, and no answer from a damaged store (summarize, figures),
bad inputs refused, output paths checked first, resource bounds, units everywhere."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from slumpwarp import cli
from slumpwarp.ensemble.runner import run_ensemble

from ensemble_fixtures import ClosedStdout, tiny_text

CLI = [sys.executable, "-m", "slumpwarp.cli"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("contract") / "tiny.zarr"
    run_ensemble(tiny_text(4), path, device="cpu", workers=0, progress="none")
    return path


def _copy(store, tmp_path, name="d.zarr"):
    out = tmp_path / name
    shutil.copytree(store, out)
    return out


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("command", ["summarize", "figures"])
@pytest.mark.parametrize("damage", ["deleted", "garbled"])
def test_a_damaged_store_is_refused(store, tmp_path, capsys, command, damage):
    d = _copy(store, tmp_path)
    chunk = d / "h_inf" / "c" / "2"
    if damage == "deleted":
        chunk.unlink()
    else:
        chunk.write_bytes(b"\x00garbled" * 3)
    extra = ["--outdir", str(tmp_path / "figs"), "--no-full-model"] if command == "figures" else []
    assert cli.main([command, str(d), *extra]) == 2
    line = _one_line(capsys)
    assert "damaged" in line and "verify --repair" in line and "(2;" in line
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())


@pytest.mark.slow
def test_damaged_batches_are_excluded_only_when_asked(store, tmp_path, capsys):
    assert cli.main(["summarize", str(store), "--json"]) == 0
    whole = json.loads(capsys.readouterr().out)
    d = _copy(store, tmp_path)
    (d / "h_inf" / "c" / "2").unlink()
    assert cli.main(["summarize", str(d), "--json", "--exclude-damaged"]) == 0
    out = capsys.readouterr()
    got = json.loads(out.out)
    assert "excluding 1 damaged batch(es)" in out.err and "4 members" in out.err
    assert got["all"]["status_counts"]["not_run"] == 4
    assert sum(got["all"]["status_counts"].values()) == sum(whole["all"]["status_counts"].values())
    assert got["all"]["eps"]["count"] == whole["all"]["eps"]["count"] - 4


def test_summarize_of_a_missing_store_says_it_does_not_exist(tmp_path, capsys):
    assert cli.main(["summarize", str(tmp_path / "missing.zarr")]) == 2
    assert "does not exist" in _one_line(capsys)


# ---------------------------------------------------------------- item 4: inputs and outputs


def _cli(*argv, **kw):
    return subprocess.run(CLI + [str(a) for a in argv], capture_output=True, text=True, **kw)


def _assert_one_line(r, rc=2):
    assert r.returncode == rc, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.mark.parametrize("argv, expect", [
    (["--eps", "0.5", "--K", "-1"], "--K applies only with --material"),
    (["--eps", "0.5", "--delta-deg", "30"], "--delta-deg applies only with --material"),
    (["--eps", "0.5", "--chute-length", "2"], "--chute-length applies only with --material"),
    (["--aspect-parameter", "10", "--phi-deg", "30", "--K-mode", "passive"], "--phi-deg, --K-mode apply only"),
    (["--material", "ballotini-100", "--slope-deg", "10", "--area", "0.01", "--aspect-ratio", "1",
      "--K", "0.5", "--K-mode", "passive"], "exclude each other"),
])
def test_solve_refuses_inputs_that_cannot_apply(argv, expect, capsys):
    assert cli.main(["solve", "--device", "cpu", "--cells-per-lock", "8", *argv]) == 2
    assert expect in _one_line(capsys)


def test_solve_checks_the_plot_path_before_solving(capsys):
    assert cli.main(["solve", "--eps", "0.5", "--device", "cpu", "--json", "--plot", "/proc/x.png"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "/proc is not writable" in out.err


def test_a_failing_figure_keeps_the_json(monkeypatch, capsys):
    from slumpwarp.cli import solve as solve_cli

    def broken(*a, **k):
        raise OSError(30, "Read-only file system")
    monkeypatch.setattr(solve_cli, "_write_figures", broken)
    rc = cli.main(["solve", "--eps", "0.5", "--device", "cpu", "--cells-per-lock", "8", "--json",
                   "--no-deposit", "--plot", "x.png"])
    out = capsys.readouterr()
    assert rc == 1 and json.loads(out.out)["members"][0]["status"] == "arrested"
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "x.png could not be written (Read-only file system)" in err[0]


def test_figures_outdir_unwritable_is_one_line(store, tmp_path, capsys):
    (tmp_path / "f").write_text("")
    for outdir, expect in (("/proc/figs", "cannot be created"), (tmp_path / "f", "is a file")):
        assert cli.main(["figures", str(store), "--outdir", str(outdir), "--no-full-model"]) == 2
        assert expect in _one_line(capsys)


@pytest.mark.slow
def test_broken_pipe_is_quiet_and_full_disk_on_stdout_is_one_line(store, monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", ClosedStdout())
    assert cli.main(["status", str(store)]) == 141  # quietly, as a Unix tool (issue 27 item 12)
    monkeypatch.undo()
    assert capsys.readouterr().err == ""
    with open("/dev/full", "w") as full:
        r = subprocess.run(CLI + ["status", str(store)], stdout=full, stderr=subprocess.PIPE, text=True)
    assert "the disk is full" in _assert_one_line(r)


@pytest.mark.slow
def test_unreachable_scheduler_fails_fast(store, tmp_path):
    import time
    toml = tmp_path / "t.toml"
    toml.write_text(tiny_text(4))
    t0 = time.perf_counter()
    r = _cli("run", toml, "--out", tmp_path / "o.zarr", "--scheduler", "tcp://127.0.0.1:1", "--quiet")
    assert "no dask scheduler reachable" in _assert_one_line(r)
    assert not (tmp_path / "o.zarr").exists() and time.perf_counter() - t0 < 20
    r = _cli("summarize", store, "--scheduler", "tcp://127.0.0.1:1")
    assert "no dask scheduler reachable" in _assert_one_line(r)


def test_store_messages_say_what_is_true(tmp_path, capsys):
    assert cli.main(["status", str(tmp_path / "missing.zarr")]) == 2
    assert "does not exist" in _one_line(capsys)
    other = tmp_path / "notstore"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    assert cli.main(["status", str(other)]) == 2
    assert "not a slumpwarp ensemble store" in _one_line(capsys)
    toml = tmp_path / "t.toml"
    toml.write_text(tiny_text(4))
    for extra in ([], ["--overwrite"]):
        assert cli.main(["run", str(toml), "--out", str(other), "--workers", "0", "--quiet", *extra]) == 2
        line = _one_line(capsys)
        assert "not a slumpwarp store" in line and "--overwrite will not delete it" in line
    assert (other / "keep.txt").read_text() == "mine"
    assert cli.main(["run", str(toml), "--out", "/proc/x.zarr", "--workers", "0", "--quiet"]) == 2
    assert "not writable" in _one_line(capsys)


# ---------------------------------------------------------------- item 3: resource bounds


def test_an_ensemble_that_cannot_fit_is_refused_quickly(tmp_path, capsys):
    import time
    toml = tmp_path / "big.toml"
    toml.write_text(tiny_text(4).replace("members = 10\n", "members = 1000000000000\n"))
    t0 = time.perf_counter()
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "big.zarr"), "--workers", "0"]) == 2
    line = _one_line(capsys)
    assert "1000000000009 members need about" in line and "the limit is" in line and "GiB" in line
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "big.zarr").exists() and not (tmp_path / "big.zarr.partial").exists()


def test_run_estimate_refuses_a_full_disk_and_a_batch_too_large(tmp_path, monkeypatch):
    import shutil as sh
    from collections import namedtuple
    from slumpwarp.core import memory
    from slumpwarp.ensemble import runner
    from slumpwarp.ensemble.spec import parse_spec
    spec = parse_spec(tiny_text(4))
    est = runner.check_run_fits(spec, tmp_path / "o.zarr", "cpu")
    assert est["n_x"] >= 20 and est["store_bytes"] > 19 * 8 * 20
    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(sh, "disk_usage", lambda p: Usage(1000, 1000, 100))
    with pytest.raises(memory.ResourceError, match=r"needs up to .* has .* free"):
        runner.check_run_fits(spec, tmp_path / "o.zarr", "cpu")
    monkeypatch.undo()
    monkeypatch.setattr(memory, "available_host_bytes", lambda: 10_000)
    with pytest.raises(memory.ResourceError, match=r"batch_size = 4 needs about|members need about"):
        runner.check_run_fits(spec, tmp_path / "o.zarr", "cpu")


def test_a_solve_that_cannot_fit_is_refused_quickly(capsys, monkeypatch):
    import time
    from slumpwarp.api import run_slump
    from slumpwarp.core import memory
    from slumpwarp.core.memory import ResourceError
    t0 = time.perf_counter()
    assert cli.main(["solve", "--eps", "0.01", "--device", "cpu"]) == 2
    line = _one_line(capsys)
    assert ("cell updates" in line or "of memory" in line) and "the limit is" in line
    with pytest.raises(ResourceError):
        run_slump(eps=0.01, device="cpu")
    monkeypatch.setattr(memory, "available_host_bytes", lambda: 100_000)
    assert cli.main(["solve", "--eps", "0.5", "0.6", "--device", "cpu"]) == 2
    line = _one_line(capsys)
    assert "solve (2 member(s)) needs about" in line and "of memory" in line and "the limit is" in line
    assert time.perf_counter() - t0 < 30


# ---------------------------------------------------------------- item 1: one data contract

SNAP = "times = [0.0, 0.5, 2.0]\nmembers_per_case = 2"


@pytest.fixture(scope="module")
def snap_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("contract_snap") / "snap.zarr"
    run_ensemble(tiny_text(4, SNAP), path, device="cpu", workers=0, progress="none")
    return path


def _parses(units: str) -> bool:
    """pint's parser when installed; otherwise the subset of strings the contract allows."""
    try:
        import pint
    except ImportError:
        import re
        return units == "1" or re.fullmatch(r"(m|s|degree|m\^2|m/s)", units) is not None
    try:
        pint.UnitRegistry().Quantity(1.0, units)
        return True
    except Exception:  # noqa: BLE001
        return False


def test_store_and_api_share_one_layout(snap_store):
    from slumpwarp.api import run_slump
    from slumpwarp.ensemble import storage
    store = storage.open_results(snap_store)
    api = run_slump(eps=[0.5, 0.8], snapshot_times=[0.0, 0.5, 2.0], cells_per_lock=10, device="cpu").to_dataset()
    for ds in (store, api):
        assert ds.snapshot_h.dims == ("member", "t", "x") and ds.snapshot_front.dims == ("member", "t")
        assert ds.deposit.dims == ("member", "x")
        assert "t" in ds.indexes and "x" in ds.indexes
        picked = ds.sel(t=0.4, method="nearest")
        assert float(picked.t) == 0.5
        assert ds.status.dtype == np.int8
        for name in ("h_inf", "runout", "t_stop", "t_bulk_stop", "deposit", "snapshot_h", "x", "t"):
            assert ds[name].attrs["units"] == "1" and ds[name].attrs["scale"] in ds.attrs.get(
                "scales", storage.SCALES), name
    assert store.status.attrs["flag_meanings"] == api.status.attrs["flag_meanings"]
    assert store.status.attrs["flag_values"] == api.status.attrs["flag_values"]
    shared = {"h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "t_bulk_stop", "mass_error", "status",
              "deposit", "snapshot_h", "snapshot_u", "snapshot_front", "snapshot_tip"}
    assert shared <= set(store.variables) and shared <= set(api.variables)


def test_every_units_attr_parses_and_conversion_is_one_multiplication(snap_store):
    from slumpwarp.ensemble import storage
    ds = storage.open_results(snap_store)
    for name, var in ds.variables.items():
        if "units" in var.attrs:
            assert _parses(var.attrs["units"]), (name, var.attrs["units"])
    h_inf_m = ds.h_inf * ds[ds.h_inf.attrs["scale"]]
    np.testing.assert_allclose(h_inf_m.values, ds.h_inf.values * ds.lock_height.values)
    t_stop_s = (ds.t_stop * ds[ds.t_stop.attrs["scale"]]).values
    T = ds.lock_length.values / np.sqrt(ds.K.values * 9.81 * np.cos(np.radians(ds.slope_deg.values))
                                        * ds.lock_height.values)
    np.testing.assert_allclose(t_stop_s, ds.t_stop.values * T)


def test_an_old_store_opens_in_the_contract_layout(snap_store, tmp_path):
    import zarr
    from slumpwarp.ensemble import storage
    old = tmp_path / "old.zarr"
    shutil.copytree(snap_store, old)
    root = zarr.open_group(str(old), mode="r+")
    for name, units in (("h_inf", "h0"), ("runout", "x0"), ("t_stop", storage.TIME_UNITS), ("area", "m2"),
                        ("x", "x0"), ("time", storage.TIME_UNITS)):  # units as stores of schema <= 3 wrote them
        attrs = {k: v for k, v in root[name].attrs.asdict().items()
                 if k not in ("scale", "si_units", "dimensionless_units")}
        root[name].attrs.clear()
        root[name].attrs.update({**attrs, "units": units})
    ds = storage.open_results(old)
    assert ds.h_inf.attrs["units"] == "1" and ds.h_inf.attrs["scale"] == "lock_height"
    assert ds.t_stop.attrs["scale"] == "time_scale" and ds.area.attrs["units"] == "m^2"
    assert ds.sel(t=2.0).snapshot_h.dims == ("member", "x")


@pytest.mark.slow
def test_summarize_and_solve_json_name_si_apart(store, capsys):
    assert cli.main(["summarize", str(store), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["units"]["h_inf_m"] == "m" and out["units"]["runout_m"] == "m" and out["units"]["t_stop_s"] == "s"
    assert out["units"]["t_bulk_stop_s"] == "s"
    assert not {"h_inf", "runout", "t_stop", "t_bulk_stop"} & set(out["all"]) and set(out["all"]["sensitivity"]) == {"h_inf_m", "runout_m"}
    assert all(_parses(u) for u in out["units"].values())
    assert cli.main(["solve", "--material", "ballotini-100", "--slope-deg", "10", "--area", "0.01",
                     "--aspect-ratio", "1", "--cells-per-lock", "10", "--device", "cpu", "--json",
                     "--no-deposit"]) == 0
    got = json.loads(capsys.readouterr().out)
    rec, units = got["members"][0], got["units"]
    assert rec["h_inf_m"] == pytest.approx(rec["h_inf"] * rec["lock_height"])
    assert rec["runout_m"] == pytest.approx(rec["runout"] * rec["lock_length"])
    assert rec["t_stop_s"] == pytest.approx(rec["t_stop"] * rec["time_scale"])
    assert rec["t_bulk_stop_s"] == pytest.approx(rec["t_bulk_stop"] * rec["time_scale"])
    assert units["h_inf"]["units"] == "1" and units["h_inf"]["scale"] == "lock_height"
    assert units["h_inf_m"]["units"] == "m" and units["t_stop_s"]["units"] == "s"
    assert units["t_bulk_stop"]["scale"] == "time_scale" and units["t_bulk_stop_s"]["units"] == "s"
    assert all(_parses(u["units"]) for u in units.values())


# ---------------------------------------------------------------- item 5: axisymmetric runout


def test_axisymmetric_solve_leads_with_the_mass_based_runout(capsys):
    argv = ["solve", "--geometry", "axisymmetric", "--aspect-parameter", "100", "--cells-per-lock", "8",
            "--device", "cpu"]
    assert cli.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[1].split()
    assert header.index("runout_mass99") < header.index("runout")
    row = dict(zip(header, lines[2].split()))
    assert float(row["runout_mass99"]) > 10 * float(row["runout"])  # the threshold sits inside the mass
    assert any("runout_mass99 as the axisymmetric runout" in line for line in lines)
    assert cli.main(argv + ["--json", "--no-deposit"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert "runout_mass99" in got["definitions"]["runout_axisymmetric"]


def test_store_api_cli_and_figures_read_one_contract_table():
    """core/contract.py is the one table (issue 25 item 3): the store's tables are its objects,
    the API's and the CLI's SI names and units come from it, the two store kinds are its."""
    from slumpwarp import api
    from slumpwarp.analysis import posterior
    from slumpwarp.calibration import store as posterior_store
    from slumpwarp.cli import analysis as cli_analysis
    from slumpwarp.core import contract
    from slumpwarp.ensemble import storage as st
    for name in ("INPUTS", "RESULTS", "SNAPSHOT_PROFILES", "SNAPSHOT_POSITIONS", "SCALES", "PAPER_UNITS",
                 "TIME_UNITS", "unit_attrs", "POSTERIOR_KIND"):
        assert getattr(st, name) is getattr(contract, name), name
    assert st.SCHEMA == contract.ENSEMBLE_SCHEMA == contract.STORE_KINDS["ensemble"][1]
    assert posterior_store.KIND == posterior.KIND == contract.STORE_KINDS["posterior"][1]
    assert {name: si for name, (_, si, _) in api.PAPER_FIELDS.items()} == {
        "h_inf": "h_inf_m", "runout": "runout_m", "runout_mass99": "runout_mass99_m",
        "t_wall_arrest": "t_wall_arrest_s", "t_stop": "t_stop_s", "t_bulk_stop": "t_bulk_stop_s"}
    assert cli_analysis.SI_NAMES == {k: contract.SI_NAMES[k] for k in ("h_inf", "runout", "t_stop",
                                                                      "t_bulk_stop", "runout_extension")}
    # the units solve --json reports are the store's for the same quantity
    units = api.json_units(si=False)
    for name in ("h_inf", "runout", "t_stop", "t_bulk_stop"):
        assert units[name] == contract.unit_attrs(contract.RESULTS[name][2])
