"""Issue 27, items 4-7 and the store/runner parts of 12: a Ctrl-C while the cluster starts,
verify of every array the schema requires, --exclude-damaged on a chunk that does not decode,
an edited ensemble file, and the run/status/verify conventions (workers, lock holder,
posterior stores, dask's port warning, broken pipes)."""

import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import zarr

from slumpwarp import cli
from slumpwarp.cli.main import BROKEN_PIPE_STATUS
from slumpwarp.core.parameters import ParameterError
from slumpwarp.ensemble import runner, spec as spec_module, storage, store_lock, verify
from slumpwarp.ensemble.runner import run_ensemble

from ensemble_fixtures import assert_same_store, ClosedStdout, tiny_text

CLI = [sys.executable, "-m", "slumpwarp.cli"]




@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny ensemble (19 members) in 5 batches of 4, run here without dask."""
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    run_ensemble(tiny_text(4), path, device="cpu", workers=0, progress="none")
    return path


@pytest.fixture
def copy(reference, tmp_path):
    path = tmp_path / "s.zarr"
    shutil.copytree(reference, path)
    return path


# --------------------------------------------------------------------------- item 4


class _SlowCluster:
    """Stands in for LocalCluster: a Ctrl-C reaches this process in the middle of its start."""

    instances = []

    def __init__(self, **kwargs):
        self.blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.3)  # time for any handler to run: the start must go on regardless
        self.started = True
        self.closed = False
        _SlowCluster.instances.append(self)

    def close(self):
        self.closed = True


def test_ctrl_c_while_the_cluster_starts_is_deferred_then_stops_the_run(monkeypatch):
    import distributed
    monkeypatch.setattr(distributed, "LocalCluster", _SlowCluster)
    _SlowCluster.instances.clear()
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        runner._start_local_cluster(1)
    (cluster,) = _SlowCluster.instances
    assert cluster.started and cluster.closed  # the start finished, then the cluster was closed
    assert cluster.blocked  # SIGINT blocked while workers spawn: they inherit the mask
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # and unblocked after
    assert signal.getsignal(signal.SIGINT) is before


@pytest.mark.slow
def test_ctrl_c_during_the_cluster_start_of_slumpwarp_run_exits_130(tmp_path):
    """SIGINT to the process group (as a terminal sends it) the moment the run logs that the
    cluster is starting: deferred, then the run stops as for any Ctrl-C (message, 130), with
    no traceback from the main process or the worker."""
    toml = tmp_path / "t.toml"
    toml.write_text(tiny_text(19))
    out = tmp_path / "i.zarr"
    proc = subprocess.Popen(CLI + ["run", str(toml), "--out", str(out), "--device", "cpu", "--workers", "1",
                                   "--no-dashboard"], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, start_new_session=True)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "starting a local dask cluster" in line:
            os.killpg(proc.pid, signal.SIGINT)
            break
    lines += proc.stderr.readlines()
    proc.wait(timeout=120)
    err = "".join(lines)
    assert proc.returncode == 130, err
    assert "Ctrl-C arrived while the cluster started" in err
    assert "Run the same command again to resume" in err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert not store_lock.lock_path(out).exists()
    assert verify.verify_store(out).missing == [0]  # the inputs are saved, the batch not run


# --------------------------------------------------------------------------- item 5


@pytest.mark.slow
def test_verify_sees_an_array_whose_metadata_is_lost_and_a_resume_recreates_it(copy, reference, capsys):
    (copy / "h_inf" / "zarr.json").unlink()
    report = verify.verify_store(copy)
    assert not report.ok and "h_inf" in report.damaged_arrays
    assert cli.main(["verify", str(copy)]) == 1
    assert "array h_inf: missing" in capsys.readouterr().out
    # readers refuse it in one line instead of a KeyError
    with pytest.raises(storage.StoreError, match="h_inf"):
        verify.damaged_batches(copy)
    # its chunks survived: --repair writes the metadata back, and the digests then hold
    assert cli.main(["verify", str(copy), "--repair"]) == 1
    assert verify.verify_store(copy).ok
    assert_same_store(reference, copy)


@pytest.mark.slow
def test_a_resume_recreates_lost_arrays_and_refills_them(copy, reference):
    shutil.rmtree(copy / "h_inf")  # metadata and chunks
    (copy / "x" / "zarr.json").unlink()
    (copy / "slope_deg" / "zarr.json").unlink()
    report = verify.verify_store(copy)
    assert {"h_inf", "x", "slope_deg"} <= report.damaged_arrays.keys()
    summary = run_ensemble(tiny_text(4), copy, device="cpu", workers=0, progress="none")
    assert summary.batches_run == 5  # every batch lost its h_inf
    assert verify.verify_store(copy).ok
    assert_same_store(reference, copy)


# --------------------------------------------------------------------------- item 6


@pytest.mark.slow
def test_exclude_damaged_leaves_out_a_chunk_that_does_not_decode(copy, reference, capsys):
    (copy / "h_inf" / "c" / "1").write_bytes(b"not a zstd frame at all")
    assert cli.main(["summarize", str(copy)]) == 2  # refused without the flag
    capsys.readouterr()
    assert cli.main(["summarize", str(copy), "--exclude-damaged", "--json"]) == 0
    out = capsys.readouterr()
    summary = json.loads(out.out)
    assert summary["all"]["status_counts"]["not_run"] == 4
    assert "excluding 1 damaged batch" in out.err and "Traceback" not in out.err
    ds = storage.open_results(copy, exclude_batches=[1])
    ref = storage.open_results(reference)
    h = ds["h_inf"].values
    assert np.isnan(h[4:8]).all() and (ds["status"].values[4:8] == -1).all()
    np.testing.assert_array_equal(h[:4], ref["h_inf"].values[:4])
    np.testing.assert_array_equal(h[8:], ref["h_inf"].values[8:])
    np.testing.assert_array_equal(ds["slope_deg"].values, ref["slope_deg"].values)  # inputs kept


def test_exclude_damaged_with_an_unreadable_input_chunk_gives_the_seeded_inputs(copy, reference):
    (copy / "lock_height" / "c" / "2").write_bytes(b"garbage")
    assert verify.damaged_batches(copy).keys() == {2}
    ds = storage.open_results(copy, exclude_batches=[2])
    ref = storage.open_results(reference)
    np.testing.assert_array_equal(ds["lock_height"].values, ref["lock_height"].values)
    np.testing.assert_array_equal(ds["time_scale"].values, ref["time_scale"].values)
    assert (ds["status"].values[8:12] == -1).all()


# --------------------------------------------------------------------------- item 7


def test_an_edit_that_keeps_the_ensemble_resumes(copy):
    text = tiny_text(4)
    edited = ("# the tiny ensemble, commented\n" + text.replace("seed = 7", "seed   =   7   # fixed")
              .replace('name = "tiny"', "name = 'tiny'"))
    assert edited != text
    assert spec_module.spec_differences(spec_module.parse_spec(text), spec_module.parse_spec(edited)) == []
    summary = run_ensemble(edited, copy, device="cpu", workers=0, progress="none")
    assert summary.batches_skipped == 5 and summary.batches_run == 0
    assert zarr.open_group(str(copy), mode="r").attrs["ensemble_text"] == text  # what the store holds


def test_a_real_change_names_the_keys_that_differ(copy):
    other = tiny_text(4).replace("seed = 7", "seed = 8").replace("std = 1.0", "std = 1.5")
    with pytest.raises(storage.StoreError, match=r"from another ensemble text \(seed 7\); pass --overwrite "
                                                 r".*differ in: seed, case\[1\]\.slope_deg\.std\)"):
        run_ensemble(other, copy, device="cpu", workers=0, progress="none")
    assert verify.verify_store(copy).ok


# --------------------------------------------------------------------------- item 12


def test_more_workers_than_cores_is_refused_with_the_allowed_range(tmp_path, monkeypatch, capsys):
    cores = runner.default_workers("cpu")
    monkeypatch.setattr(runner, "_run_locked", lambda *a, **k: pytest.fail("ran"))
    with pytest.raises(ParameterError, match=rf"workers = {cores + 1} is outside the allowed range "
                                             rf"\[0, {cores}\]: at most one worker per CPU core"):
        run_ensemble(tiny_text(4), tmp_path / "w.zarr", device="cpu", workers=cores + 1, progress="none")
    toml = tmp_path / "t.toml"
    toml.write_text(tiny_text(4))
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "w.zarr"), "--device", "cpu",
                     "--workers", "64"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--workers = 64 is outside the allowed range [0, {cores}]" in err[0]


def test_status_and_verify_of_a_store_a_run_holds_say_so(copy, capsys):
    root = zarr.open_group(str(copy), mode="r+")
    root["batch_done"][4] = 0
    lock = store_lock.lock_path(copy)
    lock.write_text(json.dumps({"pid": os.getpid(), "host": platform.node(), "started": time.time() - 5}))
    try:
        assert cli.main(["status", str(copy)]) == 0
        out = capsys.readouterr().out
        assert f"in progress: a run holds its lock (pid {os.getpid()}" in out and "run again" not in out
        assert cli.main(["status", str(copy), "--json"]) == 0
        assert f"pid {os.getpid()}" in json.loads(capsys.readouterr().out)["running"]
        assert cli.main(["verify", str(copy)]) == 1
        assert "in progress: a run holds its lock" in capsys.readouterr().out
    finally:
        lock.unlink()
    assert cli.main(["status", str(copy)]) == 0
    assert "incomplete: run the same command again" in capsys.readouterr().out


def _posterior(path):
    root = zarr.open_group(str(path), mode="w", zarr_format=3)
    root.create_array("weight", shape=(5,), dtype="float64")[...] = 0.2
    root.attrs.update({"kind": "slumpwarp-posterior", "experiments": ["b100 a", "b100 b"], "ess": 3.5})


def test_status_and_verify_of_a_posterior_store_say_what_it_is(tmp_path, capsys):
    path = tmp_path / "post.zarr"
    _posterior(path)
    assert cli.main(["status", str(path)]) == 0
    out = capsys.readouterr().out
    assert "posterior store written by `slumpwarp calibrate`: 5 weighted samples" in out
    assert cli.main(["verify", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a posterior store written by `slumpwarp calibrate`" in err[0]
    assert "not a slumpwarp ensemble store" not in err[0]


def test_a_toml_error_comes_alone_without_the_dashboard_warning(tmp_path, monkeypatch, capsys, caplog):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "bokeh" else real(name, *a))
    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_text(4) + "\n[[case\n")
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "b.zarr"), "--device", "cpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "malformed TOML" in err[0], err
    assert not [r for r in caplog.records if "dashboard" in r.getMessage()]  # logged, not only printed


@pytest.mark.slow
def test_quiet_run_without_dashboard_prints_nothing_when_port_8787_is_taken(tmp_path):
    """dask's HTTP server wants port 8787 even without a dashboard: with it taken (held here
    unless someone else already holds it), `run --no-dashboard -q` must stay silent."""
    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:
        pass  # taken already: the same situation
    toml = tmp_path / "t.toml"
    toml.write_text(tiny_text(19))
    try:
        r = subprocess.run(CLI + ["run", str(toml), "--out", str(tmp_path / "q.zarr"), "--device", "cpu",
                                  "--workers", "1", "--no-dashboard", "-q"], capture_output=True, text=True,
                           timeout=300)
    finally:
        holder.close()
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert verify.verify_store(tmp_path / "q.zarr").ok


@pytest.mark.slow
def test_a_broken_pipe_exits_quietly(reference, monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", ClosedStdout())
    assert cli.main(["status", str(reference)]) == BROKEN_PIPE_STATUS == 141
    monkeypatch.undo()
    assert capsys.readouterr().err == ""
    proc = subprocess.Popen(CLI + ["status", str(reference)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == "", err
