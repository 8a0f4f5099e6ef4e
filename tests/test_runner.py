"""Running ensembles on a 2-worker LocalCluster: worker/batch invariance, resume, CLI."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import zarr

from slumpwarp.ensemble import storage
from slumpwarp.ensemble import parse_spec
from slumpwarp.ensemble.runner import EnsembleRunError, run_ensemble

from ensemble_fixtures import tiny_text

CLI = [sys.executable, "-m", "slumpwarp.cli"]
DATA = [n for n in list(storage.INPUTS) + list(storage.RESULTS) + ["deposit", "batch_done"]]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Uninterrupted run in this process, no dask."""
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    run_ensemble(parse_spec(tiny_text(4)), path, device="cpu", workers=0, progress="none")
    return path


def _assert_same(a, b, names=DATA, mass_error_atol=0.0):
    """Bitwise equal; ``mass_error_atol`` where batch sizes differ: the solver sums each member's
    mass over the batch's padded row length, so that one diagnostic moves by round-off."""
    ga, gb = zarr.open_group(str(a), mode="r"), zarr.open_group(str(b), mode="r")
    for name in names:
        if name == "mass_error" and mass_error_atol:
            np.testing.assert_allclose(ga[name][:], gb[name][:], rtol=0, atol=mass_error_atol)
        else:
            np.testing.assert_array_equal(ga[name][:], gb[name][:], err_msg=name)


@pytest.mark.slow
def test_two_workers_on_two_cores_match_a_serial_run(tmp_path, cluster, reference):
    info = cluster.scheduler_info["workers"]
    assert len(info) == 2 and all(w["nthreads"] == 1 for w in info.values())
    path = tmp_path / "d.zarr"
    summary = run_ensemble(tiny_text(4), path, device="cpu", scheduler=cluster.scheduler_address,
                           progress="log")
    assert summary.batches_run == 5 and summary.batches_skipped == 0
    assert summary.workers <= set(info) and len(summary.workers) == 2
    _assert_same(reference, path)


@pytest.mark.slow
def test_batch_size_does_not_change_results(tmp_path, cluster, reference):
    path = tmp_path / "b.zarr"
    run_ensemble(tiny_text(7), path, device="cpu", scheduler=cluster.scheduler_address, progress="none")
    _assert_same(reference, path, [n for n in DATA if n != "batch_done"], mass_error_atol=1e-15)


@pytest.mark.slow
def test_deleted_or_half_written_batches_are_rerun_alone(tmp_path, cluster, reference):
    path = tmp_path / "r.zarr"
    shutil.copytree(reference, path)
    # batch 1: flag and chunks deleted; batch 3: flag deleted, its chunks corrupted (a kill mid-write)
    g = zarr.open_group(str(path), mode="r+")
    (path / "batch_done" / "c" / "1").unlink()
    (path / "batch_done" / "c" / "3").unlink()
    for name in ("h_inf", "status"):
        (path / name / "c" / "1").unlink()
    shutil.rmtree(path / "deposit" / "c" / "1")
    g["h_inf"][12:16] = -99.0
    g["deposit"][12:16, :] = -99.0
    summary = run_ensemble(tiny_text(4), path, device="cpu", scheduler=cluster.scheduler_address,
                           progress="none")
    assert summary.batches_run == 2 and summary.batches_skipped == 3
    _assert_same(reference, path)


@pytest.mark.slow
def test_a_task_raising_mid_run_keeps_the_rest_and_resumes(tmp_path, cluster, reference):
    path = tmp_path / "f.zarr"
    spec = parse_spec(tiny_text(4))
    storage.open_store(path, spec, lambda: (__import__("slumpwarp.ensemble").ensemble.sample_members(spec), []),
                       "cpu")
    # a directory where batch 2's status chunk goes: that task raises after writing some arrays
    (path / "status" / "c" / "2").mkdir(parents=True)
    with pytest.raises(EnsembleRunError, match=r"1 of 5 batches failed \(first: batch-2"):
        run_ensemble(spec, path, device="cpu", scheduler=cluster.scheduler_address, progress="none")
    assert storage.done_batches(zarr.open_group(str(path), mode="r")).tolist() == [1, 1, 0, 1, 1]
    (path / "status" / "c" / "2").rmdir()
    summary = run_ensemble(spec, path, device="cpu", scheduler=cluster.scheduler_address, progress="none")
    assert summary.batches_run == 1
    _assert_same(reference, path)


@pytest.mark.slow
def test_cli_run_status_and_bad_input(tmp_path, cluster, reference):
    toml = tmp_path / "tiny.toml"
    toml.write_text(tiny_text(4))
    out = tmp_path / "c.zarr"
    run = subprocess.run(CLI + ["run", str(toml), "--out", str(out), "--device", "cpu",
                                "--scheduler", cluster.scheduler_address], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stderr.count("INFO slumpwarp.runner: batch") == 5  # not a terminal: a line per batch
    _assert_same(reference, out)
    status = subprocess.run(CLI + ["status", str(out), "--json"], capture_output=True, text=True, check=True)
    info = json.loads(status.stdout)
    assert info["members_done"] == info["members_total"] == 19 and info["batches_done"] == 5
    assert sum(info["status_counts"].values()) == 19
    # same command again: nothing left to do, quiet
    again = subprocess.run(CLI + ["run", str(toml), "--out", str(out), "--device", "cpu", "--quiet",
                                  "--workers", "0"], capture_output=True, text=True)
    assert again.returncode == 0 and "batch" not in again.stderr
    # another ensemble into the same store: refused with exit 2 and one line
    other = tmp_path / "other.toml"
    other.write_text(tiny_text(4).replace("seed = 7", "seed = 9"))
    refused = subprocess.run(CLI + ["run", str(other), "--out", str(out), "--workers", "0"],
                             capture_output=True, text=True)
    assert refused.returncode == 2 and "--overwrite" in refused.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_text(4).replace("slope_deg = 12.0", "slope = 12.0"))
    r = subprocess.run(CLI + ["run", str(bad), "--out", str(tmp_path / "x.zarr"), "--workers", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("slumpwarp run: error: unknown key case[0].'slope'")


@pytest.mark.slow
def test_auto_batch_size_is_resolved_once_and_reused_on_resume(tmp_path):
    """batch_size = "auto": a size from the device's memory and the worker count, stored with
    the store, and the same size (and result) on a resume whatever the machine says then."""
    from slumpwarp.ensemble.runner import run_ensemble
    from slumpwarp.ensemble import storage

    text = """
name = "auto"
seed = 3
batch_size = "auto"
[numerics]
cells_per_lock = 12
[[case]]
name = "a"
material = "ballotini-100"
members = 9
slope_deg = 12.0
lock_length = 0.1
lock_height = 0.1
"""
    store = tmp_path / "auto.zarr"
    first = run_ensemble(text, store, device="cpu", workers=0, progress="none")
    size = int(storage.reopen(store).attrs["batch_size"])
    assert 1 <= size <= 3  # at least 4 batches for the one in-process worker
    assert first.batches_total == -(-9 // size)
    again = run_ensemble(text, store, device="cpu", workers=0, progress="none")
    assert again.batches_run == 0 and again.batches_skipped == first.batches_total
