"""`slumpwarp calibrate` through the ensemble runner (issue 28 item 1; calibration/forward.py,
calibration/rounds.py): each round solved in chunks, on dask workers or in this process, the
same posterior bitwise whatever the workers and the chunks; a calibration killed (SIGKILL)
mid-round resumes to the uninterrupted posterior bitwise (a deposit profile observed: its
points are stored per chunk too); progress with the time left; bad
--workers / --scheduler refused in one line. Coarse grid (12 cells per lock), tens of members."""

import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import warp as wp
import zarr

from slumpwarp.calibration import parse_observations, read_posterior, rounds
from slumpwarp.calibration.forward import plan_chunk_members, run_calibration
from slumpwarp.calibration.models import parse_models
from slumpwarp.calibration.sampler import calibrate
from slumpwarp.calibration.store import partial_path
from slumpwarp.cli.main import main

CLI = [sys.executable, "-m", "slumpwarp.cli"]
HAS_CUDA = wp.get_cuda_device_count() > 0


def _obs_text(members=40, rounds_=2, seed=3, cells=12) -> str:
    text = (f'name = "runner"\nmaterial = "ballotini-100"\n[sampler]\nmembers = {members}\nrounds = {rounds_}\n'
            f"seed = {seed}\n[numerics]\ncells_per_lock = {cells}\n")
    for slope, h, r in ((15.0, 0.026, 0.68), (10.0, 0.038, 0.41)):
        text += (f'[[experiment]]\nname = "slope {slope:g}deg"\nslope_deg = {slope}\nlock_length = 0.1\n'
                 f"lock_height = 0.05\nchute_length = 1.5\nh_inf_m = {{ value = {h}, sigma = 0.002 }}\n"
                 f"runout_m = {{ value = {r}, sigma = 0.03 }}\n")
        if slope == 15.0:  # a deposit profile too: its points go through the chunks and the resume
            text += "profile = { x_m = [0.1, 0.3, 0.5], h_m = [0.015, 0.0066, 0.0022], sigma_m = [0.002, 0.002, 0.002] }\n"
    return text


def _obs_file(tmp_path, name="obs.toml", **kw) -> Path:
    path = tmp_path / name
    path.write_text(_obs_text(**kw))
    return path


def _arrays(path) -> dict:
    """Every array of the store (root, models/, rounds/), by its path in the store."""
    root = zarr.open_group(str(path), mode="r")
    return {name: a[...] for name, a in root.members(max_depth=None) if isinstance(a, zarr.Array)}


def _assert_same_posterior(a, b):
    """Bitwise the same arrays and posterior attrs (the chunk size of the two may differ)."""
    xa, xb = _arrays(a), _arrays(b)
    assert sorted(xa) == sorted(xb)
    for name in xa:
        if name.endswith("chunk_done"):
            assert xa[name].all() and xb[name].all(), name
            continue
        np.testing.assert_array_equal(xa[name], xb[name], err_msg=name)
    ra, rb = read_posterior(a)["attrs"], read_posterior(b)["attrs"]
    for key in ("summary", "model_evidence", "ess", "round_ess", "proposal_mean", "proposal_cov", "settings"):
        assert ra[key] == rb[key], key


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted calibration, chunks in this process."""
    tmp = tmp_path_factory.mktemp("ref")
    obs = _obs_file(tmp)
    out = tmp / "ref.zarr"
    assert main(["calibrate", str(obs), "--out", str(out), "--workers", "0", "-q"]) == 0
    return obs, out


def test_chunks_in_this_process_give_the_one_batch_posterior(reference, tmp_path):
    """The runner's path (4 chunks a round) and the sampler alone (one batch a round) agree
    bitwise: members are independent in the solver."""
    obs_path, out = reference
    post = calibrate(parse_observations(__import__("tomllib").loads(obs_path.read_text())))
    stored = read_posterior(out)
    assert stored["attrs"]["chunk_members"] == 10  # 40 members in 4 chunks
    np.testing.assert_array_equal(stored["weight"], post.weights)
    np.testing.assert_array_equal(stored["delta_deg"], post.delta_deg)
    np.testing.assert_array_equal(stored["runout_m"], post.simulated["runout_m"])
    np.testing.assert_array_equal(stored["profile_m"], post.simulated["profile_m"])
    assert stored["profile_m"].shape == (40, 2, 3) and np.isnan(stored["profile_m"][:, 1]).all()
    root = zarr.open_group(str(out), mode="r")
    assert sorted(root["rounds/coulomb"].group_keys()) == ["0", "1"]
    r1 = root["rounds/coulomb/1"]
    assert r1["theta"].chunks == (10, 2) and r1["h_inf_m"].chunks == (10, 2) and r1["chunk_done"].chunks == (1,)
    assert r1["profile_m"].chunks == (10, 2, 3)
    assert r1["theta"].attrs["parameters"] == ["delta_deg", "phi_deg"]
    np.testing.assert_array_equal(r1["theta"][:, 0], post.delta_deg)
    assert root.attrs["state"] == "complete" and not partial_path(out).exists()


def test_progress_lines_give_the_time_left(tmp_path, caplog):
    """Off a terminal, a log line per chunk (the runner's tracker, as `run` prints per batch)."""
    obs = _obs_file(tmp_path, members=20, rounds_=1)
    with caplog.at_level(logging.INFO, logger="slumpwarp.runner"):
        assert main(["calibrate", str(obs), "--out", str(tmp_path / "p.zarr"), "--workers", "0"]) == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "slumpwarp.runner" and "chunk" in r.getMessage()]
    assert len(lines) == 4, lines  # 20 members in chunks of 5
    assert all("s left" in line and "members/s" in line for line in lines)
    assert "20/20 members (100% of the expected cost)" in lines[-1]


@pytest.mark.slow
def test_one_and_two_workers_give_the_same_posterior_bitwise(tmp_path, reference):
    """Two models through a LocalCluster of 1 and of 2 workers (chunks of 10 and 5 members)
    against the models alone in this process: the same posterior, bitwise."""
    obs, _ = reference
    stores = {}
    for workers in ("0", "1", "2"):
        stores[workers] = tmp_path / f"w{workers}.zarr"
        assert main(["calibrate", str(obs), "--out", str(stores[workers]), "--workers", workers,
                     "--models", "coulomb,collapse", "--no-dashboard", "-q"]) == 0
    assert zarr.open_group(str(stores["2"]), mode="r").attrs["chunk_members"] == 5
    assert "models/collapse/log_collapse_factor" in _arrays(stores["2"])
    _assert_same_posterior(stores["0"], stores["1"])
    _assert_same_posterior(stores["0"], stores["2"])


@pytest.mark.slow
def test_an_existing_scheduler_takes_the_chunks(tmp_path, reference):
    """--scheduler ADDRESS: the chunks sized for that cluster's 2 workers, the same posterior."""
    from distributed import LocalCluster
    obs, ref = reference
    out = tmp_path / "s.zarr"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main(["calibrate", str(obs), "--out", str(out), "--scheduler", cluster.scheduler_address,
                     "-q"]) == 0
    assert zarr.open_group(str(out), mode="r").attrs["chunk_members"] == 5
    _assert_same_posterior(ref, out)


@pytest.mark.slow
def test_two_workers_share_the_chunks(tmp_path):
    """Both workers of a 2-worker LocalCluster run chunks (the runner's summary)."""
    obs = parse_observations(__import__("tomllib").loads(_obs_text(members=40, rounds_=1)))
    result = run_calibration(obs, tmp_path / "p.zarr", parse_models("coulomb", obs), workers=2, progress="none")
    assert result.summary.batches_run == 8 and result.summary.batches_skipped == 0
    assert len(result.summary.workers) == 2 and "main" not in result.summary.workers


# --------------------------------------------------------------------------- resume after SIGKILL

#: runs the CLI, SIGKILLing itself right after the first chunk of round 2 (index 1) is written
KILL_AFTER_FIRST_CHUNK_OF_ROUND_2 = textwrap.dedent("""
    import os, signal, sys
    from slumpwarp.calibration import rounds
    from slumpwarp.cli.main import main
    write = rounds.write_chunk
    def write_then_die(group, chunk, simulated, ok):
        write(group, chunk, simulated, ok)
        if group.path.endswith("/1") and chunk == 0:
            os.kill(os.getpid(), signal.SIGKILL)
    rounds.write_chunk = write_then_die
    sys.exit(main(sys.argv[1:]))
""")


def _flags(out, model="coulomb", round_index=1):
    group = zarr.open_group(str(partial_path(out)), mode="r")[rounds.round_path(model, round_index)]
    return rounds.done_chunks(group)


@pytest.mark.slow
def test_sigkill_after_the_first_chunk_of_round_2_resumes_bitwise(tmp_path, reference, capsys):
    obs, ref = reference
    out = tmp_path / "killed.zarr"
    args = ["calibrate", str(obs), "--out", str(out), "--workers", "0", "-q"]
    r = subprocess.run([sys.executable, "-c", KILL_AFTER_FIRST_CHUNK_OF_ROUND_2, *args], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert not out.exists()
    np.testing.assert_array_equal(_flags(out, round_index=0), [True] * 4)
    np.testing.assert_array_equal(_flags(out), [True, False, False, False])  # mid-round 2
    assert main(["status", str(partial_path(out))]) == 0
    assert "an unfinished calibration" in capsys.readouterr().out
    assert main(args + ["--json"]) == 0  # the same command again: resumed
    chunks = __import__("json").loads(capsys.readouterr().out)["chunks"]
    assert (chunks["total"], chunks["already_done"], chunks["run"]) == (8, 5, 3)
    assert not partial_path(out).exists()
    _assert_same_posterior(ref, out)


@pytest.mark.slow
def test_sigkill_of_a_two_worker_calibration_mid_round_resumes_bitwise(tmp_path, reference):
    """The whole process group (the command and its dask workers) killed as soon as the
    store shows a finished chunk of round 2 (polled), then the same command again."""
    obs, ref = reference
    out = tmp_path / "killed.zarr"
    args = ["calibrate", str(obs), "--out", str(out), "--workers", "2", "--no-dashboard", "-q"]
    flags = partial_path(out) / "rounds" / "coulomb" / "1" / "chunk_done" / "c"
    proc = subprocess.Popen(CLI + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not (flags.is_dir() and any(flags.iterdir())):
            assert proc.poll() is None, "the calibration finished before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.002)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = _flags(out)
    assert 0 < done.sum() < done.size, done  # killed mid-round
    assert main(args) == 0
    _assert_same_posterior(ref, out)


# --------------------------------------------------------------------------- CUDA

@pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device")
def test_cuda_takes_the_same_path_and_gives_the_cpu_posterior(tmp_path, reference):
    """--device cuda: the same chunks and stores as the CPU; one worker and this process agree
    bitwise, and the CPU's posterior within round-off of the solvers' arithmetic."""
    obs, ref = reference
    for workers in ("0", "1"):
        assert main(["calibrate", str(obs), "--out", str(tmp_path / f"c{workers}.zarr"), "--device", "cuda",
                     "--workers", workers, "--no-dashboard", "-q"]) == 0
    _assert_same_posterior(tmp_path / "c0.zarr", tmp_path / "c1.zarr")
    gpu, cpu = read_posterior(tmp_path / "c1.zarr"), read_posterior(ref)
    assert gpu["attrs"]["device"].startswith("cuda")
    np.testing.assert_array_equal(_arrays(tmp_path / "c1.zarr")["rounds/coulomb/0/theta"],
                                  _arrays(ref)["rounds/coulomb/0/theta"])  # drawn on the host
    for name in ("delta_deg", "phi_deg"):
        assert gpu["attrs"]["summary"][name]["mean"] == pytest.approx(cpu["attrs"]["summary"][name]["mean"],
                                                                       rel=1e-6)


# --------------------------------------------------------------------------- bad input, other settings

def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("workers", ["-1", "999"])
def test_workers_out_of_range_is_one_line_exit_2(tmp_path, capsys, workers):
    obs = _obs_file(tmp_path)
    assert main(["calibrate", str(obs), "--out", str(tmp_path / "p.zarr"), "--workers", workers]) == 2
    err = _one_line(capsys)
    cores = len(os.sched_getaffinity(0))
    assert f"--workers = {workers} is outside the allowed range [0, {cores}]" in err
    assert not (tmp_path / "p.zarr").exists() and not partial_path(tmp_path / "p.zarr").exists()


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    import socket
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    obs = _obs_file(tmp_path)
    out = tmp_path / "p.zarr"
    assert main(["calibrate", str(obs), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    err = _one_line(capsys)
    assert f"--scheduler tcp://127.0.0.1:{port}: no dask scheduler reachable there" in err
    assert "tcp://HOST:PORT" in err
    assert not out.exists() and not partial_path(out).exists()


def test_an_unfinished_calibration_of_other_settings_is_kept_unless_overwrite(tmp_path, capsys):
    obs = _obs_file(tmp_path, members=20, rounds_=1)
    out = tmp_path / "p.zarr"
    partial = partial_path(out)
    assert main(["calibrate", str(obs), "--out", str(out), "--workers", "0", "-q"]) == 0
    out.rename(partial)  # as if killed before the rename: an unfinished calibration of seed 3
    assert main(["calibrate", str(obs), "--out", str(out), "--workers", "0", "--seed", "4"]) == 2
    err = _one_line(capsys)
    assert "unfinished calibration of 'runner' with other settings" in err and "seed" in err
    assert "--overwrite" in err and partial.exists() and not out.exists()
    assert main(["calibrate", str(obs), "--out", str(out), "--workers", "0", "--seed", "4", "--overwrite",
                 "-q"]) == 0
    assert read_posterior(out)["attrs"]["settings"]["seed"] == 4 and not partial.exists()


def test_chunks_fit_the_memory_of_the_workers_at_once(monkeypatch):
    """A round larger than the memory is solved in chunks that fit, every worker's at once."""
    from slumpwarp.core import memory
    from slumpwarp.calibration.sampler import check_round_fits
    obs = parse_observations(__import__("tomllib").loads(_obs_text()))
    monkeypatch.setattr(memory, "available_host_bytes", lambda: 2 ** 30)
    monkeypatch.setattr(memory, "free_device_bytes", lambda device=None: 2 ** 30)
    chunk = plan_chunk_members(obs, 200_000, 2, "cpu")
    assert 1000 < chunk < 200_000 // 8
    est = check_round_fits(obs, 200_000, "cpu", chunk_members=chunk, at_once=2)
    assert est["members"] == 2 * chunk * 2  # two chunks at once, two experiments each
    assert plan_chunk_members(obs, 40, 2, "cpu") == 5  # the balance: 4 chunks a worker


@pytest.mark.slow
def test_the_worker_scaling_script_runs_on_a_tiny_round(tmp_path):
    """scripts/calibration_worker_scaling.py (docs/calibration.md's measurement), tiny: in this
    process and on one worker, the same posterior."""
    obs = _obs_file(tmp_path, members=20, rounds_=1)
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, str(root / "scripts" / "calibration_worker_scaling.py"), "--observations",
                        str(obs), "--members", "20", "--rounds", "1", "--workers", "0", "1"],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(root)})
    assert r.returncode == 0, r.stderr
    out = __import__("json").loads(r.stdout)
    assert out["posterior_bitwise_equal"] and out["runs"]["1"]["workers_used"] == 1
    assert set(out["runs"]["0"]) >= {"wall_s", "rounds_s", "chunk_members", "others_cpu_share", "workers_cpu_s"}
    assert out["cores_available"] >= 1 and out["cpu"]
