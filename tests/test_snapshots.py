"""Snapshots (issue 11): the requested times, Ritter fan at eps = 0, exact front, and that
taking snapshots changes no result (interpolated inside a step); the API and the solve CLI."""

import json

import numpy as np
import pytest

from slumpwarp.theory import analytic as an
from slumpwarp.api import run_slump, to_dataset
from slumpwarp.cli import main
from slumpwarp.core.parameters import MemberParameters, Numerics, SlumpCase
from slumpwarp.core.solver import solve

TIMES = [0.0, 0.25, 0.5, 0.8, 1.3, 2.0]


def test_snapshots_at_the_requested_times():
    result = solve(MemberParameters.from_eps([0.4, 0.7]), Numerics(cells_per_lock=16), device="cpu",
                   snapshot_times=[2.0, 0.5, 0.123456789, 1.0])
    snap = result.snapshots
    assert np.array_equal(snap.times, [0.123456789, 0.5, 1.0, 2.0])
    assert snap.h.shape == (2, 4, result.x.size)
    assert np.all(np.isfinite(snap.front)) and np.all(snap.tip >= snap.front)


def test_eps0_snapshots_match_the_ritter_fan_before_the_reflection():
    errors = []
    for cpl in (25, 50):
        members = MemberParameters.from_eps([1e-3], domain_length=6.0, t_max=1.0)
        snap = solve(members, Numerics(cells_per_lock=cpl), device="cpu", snapshot_times=[0.4, 0.8]).snapshots
        err = 0.0
        for j, t in enumerate(snap.times):
            fan = an.ritter_fan(snap.x, t)
            front_region = (snap.x > 1.0) & (snap.x < 1.0 + 1.5 * t)  # ahead of the reservoir, behind the tip
            err = max(err, np.max(np.abs(snap.h[0, j, front_region] - fan.h[front_region])))
        errors.append(err)
    assert errors[-1] < 0.02
    assert errors[1] < errors[0]


def test_front_follows_the_exact_trajectory_with_refinement():
    eps = 0.6
    t = np.array([0.5, 1.0, 2.0, 3.0])
    errors = []
    for cpl in (10, 20, 40):
        snap = solve(MemberParameters.from_eps([eps]), Numerics(cells_per_lock=cpl), device="cpu",
                     snapshot_times=t).snapshots
        errors.append(np.max(np.abs(snap.front[0] - an.front_position(t, eps))))
    # the threshold front sits behind the zero-depth tip (h ~ (x_f - x)^2 there) and
    # converges slowly, at order about 1/2 (docs/model-notes.md): 1.03, 0.88, 0.68 here
    assert errors[2] < errors[1] < errors[0]
    assert errors[2] < 0.7 * errors[0]


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["member", "cell", "cell_split"])
def test_snapshots_change_no_result(shape):
    """Snapshots are interpolated inside the steps that pass them (no step is shortened to
    land on a time), so recording changes no bit of any result (issue 27 item 8: landing
    moved t_wall_arrest at eps = 0.8 by -3.8%). Times after the arrest hold the deposit."""
    members = MemberParameters.from_eps([0.5, 0.8])
    numerics = Numerics(cells_per_lock=20, kernel_shape=shape)
    plain = solve(members, numerics, device="cpu")
    times = np.concatenate([np.linspace(0.1, 12, 25), [2.0 + 1e-9, 500.0]])
    snapped = solve(members, numerics, device="cpu", snapshot_times=times)
    for name in ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "status",
                 "deposit", "mass_error"):
        np.testing.assert_array_equal(getattr(snapped, name), getattr(plain, name), err_msg=name)
    width = plain.deposit.shape[1]
    np.testing.assert_array_equal(snapped.snapshots.h[:, -1, :width], plain.deposit)


def test_snapshot_between_steps_is_interpolated_to_second_order():
    """A snapshot inside a step is the linear interpolation of the step's two ends: compared
    with a run stopped exactly at that time (its last step shortened to reach it), the
    difference is far below the grid error and shrinks with dt."""
    t_snap = 0.3
    diffs = []
    for cpl in (20, 40):
        members = MemberParameters.from_eps([0.5], t_max=t_snap)
        stopped = solve(members, Numerics(cells_per_lock=cpl), device="cpu")
        snap = solve(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=cpl), device="cpu",
                     snapshot_times=[t_snap]).snapshots
        width = stopped.deposit.shape[1]
        diffs.append(np.max(np.abs(snap.h[0, 0, :width] - stopped.deposit[0])))
    assert diffs[1] < 0.6 * diffs[0] and diffs[1] < 0.02, diffs


def test_api_arrays_and_dataset():
    run = run_slump(eps=[0.5, 0.8], snapshot_times=TIMES, cells_per_lock=10, device="cpu")
    assert run.h_inf.shape == (2,) and run.units == "dimensionless"
    assert run.snapshots.h.shape[:2] == (2, len(TIMES))
    ds = run.to_dataset()  # the store's layout (issue 19): dims member, t, x; the store's names
    assert ds.sizes["member"] == 2 and ds.sizes["t"] == len(TIMES)
    assert np.allclose(ds["t"].values, TIMES)
    assert np.allclose(ds["h_inf"].values, run.h_inf)
    assert np.allclose(ds["snapshot_front"].values, run.result.snapshots.front)


def test_api_dimensional_case_uses_seconds():
    case = SlumpCase.from_material("ballotini-100", 10.4, area=0.01, aspect_ratio=1.0)
    run = run_slump(case=case, snapshot_times=[0.1, 0.2], cells_per_lock=10, device="cpu")
    s = case.scales
    assert np.allclose(run.snapshots.times, [0.1, 0.2])
    assert np.allclose(run.result.snapshots.times, np.array([0.1, 0.2]) / s.time)
    assert run.h_inf[0] == pytest.approx(run.result.h_inf[0] * s.depth)
    ds = to_dataset(run.result, run.scales)
    assert np.allclose(ds["t_s"].values, [[0.1, 0.2]]) and ds["t_s"].attrs["units"] == "s"
    assert ds["h_inf_m"].values[0] == pytest.approx(run.h_inf[0]) and ds["h_inf_m"].attrs["units"] == "m"


@pytest.mark.slow
def test_cli_snapshots_json_table_plot_and_animation(tmp_path, capsys):
    png, gif = tmp_path / "p.png", tmp_path / "a.gif"
    assert main(["solve", "--eps", "0.5", "--cells-per-lock", "10", "--device", "cpu", "--snapshots",
                 "0", "1", "2", "--json", "--no-deposit", "--plot", str(png), "--animate", str(gif)]) == 0
    rec = json.loads(capsys.readouterr().out)["members"][0]
    assert [s["t"] for s in rec["snapshots"]] == [0.0, 1.0, 2.0]
    assert set(rec["snapshots"][0]) == {"t", "x", "h", "u", "front", "tip"}
    assert len(rec["snapshots"][1]["x"]) == len(rec["snapshots"][1]["h"]) == len(rec["snapshots"][1]["u"])
    assert png.stat().st_size > 0 and gif.stat().st_size > 0
    assert main(["solve", "--eps", "0.5", "0.7", "--cells-per-lock", "10", "--device", "cpu",
                 "--snapshots", "1", "2"]) == 0
    out = capsys.readouterr().out
    assert "front positions" in out and "member 1" in out


def test_cli_snapshots_in_seconds_for_a_material(capsys):
    assert main(["solve", "--material", "ballotini-100", "--slope-deg", "10.4", "--area", "0.01",
                 "--aspect-ratio", "1", "--cells-per-lock", "10", "--device", "cpu", "--snapshots", "0.1",
                 "--json", "--no-deposit"]) == 0
    snap = json.loads(capsys.readouterr().out)["members"][0]["snapshots"][0]
    assert snap["t"] == pytest.approx(0.1)
    assert 0.1 < snap["front"] < 1.0  # metres: x0 = 0.1 m, front at a few x0


@pytest.mark.parametrize("argv, message", [
    (["--eps", "0.5", "--animate", "a.gif"], "--animate needs --snapshots"),
    (["--eps", "0.5", "--snapshots", "1", "--animate", "a.avi"], "suffix"),
    (["--eps", "0.5", "--snapshots", "-1"], ">= 0"),
    (["--geometry", "axisymmetric", "--eps", "0.5"], "--aspect-parameter"),
    (["--eps", "0.5", "--aspect-parameter", "3", "--geometry", "planar"], "give one of"),
])
def test_cli_bad_snapshot_and_geometry_input(argv, message, capsys):
    assert main(["solve", "--device", "cpu", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
