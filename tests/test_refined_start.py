"""The refined start of a lock release (Numerics.start_refinement; core/refined_start.py,
docs/numerics.md "The dry tip ... Landed as an option")."""

import dataclasses

import numpy as np
import pytest

from slumpwarp.core import refined_start
from slumpwarp.core.initial_states import LockRelease, grid_cells
from slumpwarp.core.parameters import MemberParameters, Numerics, ParameterError
from slumpwarp.core.rheology import BedFriction
from slumpwarp.core.solver import SlumpSolver, solve
from slumpwarp.core.state import layer_mass
from slumpwarp.core.status import Status

FIELDS = ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "t_bulk_stop",
          "mass_error", "steps", "status", "reason", "deposit")


def _same_bits(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y, equal_nan=True), name


def ritter_cell_averages(x_faces: np.ndarray, t: float) -> np.ndarray:
    """Cell averages of Ritter's dam break h = (2 - (x - 1)/t)^2 / 9 on 1 - t < x < 1 + 2t
    (h = 1 behind, 0 ahead), t < 1 (before the fan reaches the back wall)."""
    def integral(x):  # of h from 0 to x
        x = np.asarray(x, dtype=float)
        lo, hi = 1.0 - t, 1.0 + 2.0 * t
        xc = np.clip(x, lo, hi)
        fan = (t / 27.0) * (27.0 - (2.0 - (xc - 1.0) / t) ** 3)  # -(t/27)(2 - xi)^3 from xi = -1
        return np.minimum(x, lo) + np.where(x > lo, fan, 0.0)
    return np.diff(integral(x_faces)) / np.diff(x_faces)


def test_parameters_checked():
    assert Numerics().start_refinement == 1 and Numerics().t_start == 0.0
    assert Numerics(cells_per_lock=20, start_refinement=8).t_start == pytest.approx(0.5)
    for bad in (0, 65, 2.0, True):
        with pytest.raises(ParameterError, match=r"start_refinement .*\[1, 64\]"):
            Numerics(start_refinement=bad)
    for bad in (0.0, -1.0, float("nan"), 1e4):
        with pytest.raises(ParameterError, match="start_cells"):
            Numerics(start_cells=bad)
    with pytest.raises(ParameterError, match=r"start_refinement \* cells_per_lock"):
        Numerics(cells_per_lock=5000, start_refinement=64)


def test_default_is_the_solver_as_before():
    """start_refinement = 1 (default, or explicit) is bitwise the solve without the field."""
    members = MemberParameters.from_eps([0.5, 0.8, 1.1])
    base = Numerics(cells_per_lock=20)
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(Numerics)
              if f.name not in ("start_refinement", "start_cells")}
    plain = solve(members, Numerics(**fields), device="cpu", snapshot_times=[0.0, 0.3, 2.0])
    explicit = solve(members, Numerics(**fields, start_refinement=1, start_cells=3.0), device="cpu",
                     snapshot_times=[0.0, 0.3, 2.0])
    _same_bits(plain, explicit)
    assert np.array_equal(plain.snapshots.h, explicit.snapshots.h, equal_nan=True)


@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
def test_mass_and_positivity_through_the_average(geometry, precision):
    members = (MemberParameters.from_eps([0.5, 0.8]) if geometry == "planar"
               else MemberParameters.from_aspect_parameter([2.0, 5.0]))
    numerics = Numerics(cells_per_lock=20, start_refinement=8, precision=precision, geometry=geometry)
    solver = SlumpSolver(members, numerics, device="cpu")
    assert solver.started.all() and np.all(solver.start_steps > 0)
    h0 = solver.h.numpy().astype(np.float64)
    assert np.all(h0 >= 0.0)
    assert np.all(solver.member_state.t.numpy() == pytest.approx(numerics.t_start))
    mass = layer_mass(h0, solver.cell_volume, numerics.dx)
    tol = 1e-6 if precision == "float32" else 1e-13
    np.testing.assert_allclose(mass, solver.lock_mass, rtol=tol)
    result = solver.run()
    assert np.all(result.status == Status.ARRESTED)
    assert np.all(np.abs(result.mass_error) < tol * 10)
    assert np.all(np.nan_to_num(result.deposit) >= 0.0)
    assert np.all(result.t_wall_arrest > numerics.t_start)
    assert np.all(result.t_bulk_stop > numerics.t_start) and np.all(result.t_bulk_stop <= result.t_stop)
    assert np.all(result.steps > solver.start_steps)  # the start's fine steps are counted


def front_errors(members, n: int, reference: np.ndarray) -> dict[int, float]:
    """Largest |h - reference| over x >= 1 at n cells/lock, from the lock (r = 1) and with the
    8x refined start (r = 8)."""
    errors = {}
    for r in (1, 8):
        res = solve(members, Numerics(cells_per_lock=n, start_refinement=r), device="cpu")
        errors[r] = np.abs(np.nan_to_num(res.deposit[0]) - reference)[res.x >= 1.0].max()
    return errors


def test_ritter_front_profile():
    """The frictionless dam break at t = 0.25, 50 cells/lock, against Ritter's exact cell
    averages over x >= 1: the study's 0.0029 with the 8x start to 10 dx (0.0249 from the lock)."""
    n, t = 50, 0.25
    members = MemberParameters(0.0, 0.0, 3.0, t)
    exact = ritter_cell_averages(np.arange(int(grid_cells(members.domain_length, n).max()) + 1) / n, t)
    errors = front_errors(members, n, exact)
    assert errors[1] > 0.02
    assert errors[8] < 0.0035
    assert errors[8] < errors[1] / 6


def test_coulomb_front_profile():
    """eps = 0.5 at t = 0.25, 50 cells/lock, over x >= 1 (the front region; exact front
    x_f = 1 + 2t - eps^3 t^2 / 2 = 1.496), against the 8x start at 800 cells/lock averaged onto
    the cells (within 0.0005 of the study's 1600-cell reference): the study's 0.0030 with the
    8x start to 10 dx, 0.0246 from the lock."""
    eps, t, n, n_ref = 0.5, 0.25, 50, 800
    members = MemberParameters(0.0, eps ** 3, 3.0, t)
    ref = solve(members, Numerics(cells_per_lock=n_ref, start_refinement=8), device="cpu")
    ref_h = np.nan_to_num(ref.deposit[0]).reshape(-1, n_ref // n).mean(axis=1)
    assert ref.runout[0] < 1.0 + 2.0 * t - eps ** 3 * t ** 2 / 2.0 + 2.0 / n_ref
    errors = front_errors(members, n, ref_h)
    assert errors[1] > 0.02
    assert errors[8] < 0.004
    assert errors[8] < errors[1] / 5


def test_wedge_at_rest_untouched():
    """A layer given as a profile (a wedge friction holds) is not a lock release: untouched."""
    n = 20
    x = (np.arange(3 * n) + 0.5) / n
    wedge = np.clip(0.3 - 0.1 * x, 0.0, None)
    members = MemberParameters(0.0, 0.5, 3.0, 5.0)
    out = [solve(members, Numerics(cells_per_lock=n, start_refinement=r), device="cpu",
                 initial_depth=wedge) for r in (1, 8)]
    _same_bits(*out)
    assert out[0].status[0] == Status.ARRESTED and out[0].steps[0] <= 2


def test_collapse_and_lock_description():
    """LockRelease() is the default lock (started); a collapse source is not started."""
    from slumpwarp.core.rheology import ClosureParameters
    members = MemberParameters.from_eps([0.8, 0.8])
    numerics = Numerics(cells_per_lock=20, start_refinement=4)
    described = SlumpSolver(members, numerics, device="cpu", initial=LockRelease())
    assert described.started.all()
    closure = ClosureParameters(collapse_time=np.array([0.0, 0.5]))
    mixed = SlumpSolver(members, numerics, device="cpu", closure=closure)
    assert mixed.started.tolist() == [True, False]
    res = mixed.run()
    alone = solve(members.subset([1]), Numerics(cells_per_lock=20), device="cpu",
                  closure=ClosureParameters(collapse_time=np.array([0.5])))
    for name in ("runout", "h_inf", "t_wall_arrest", "steps"):
        assert getattr(res, name)[1] == getattr(alone, name)[0], name


def test_precisions_and_kernel_shapes_agree(precision):
    members = MemberParameters.from_eps([0.5, 0.8, 1.0])
    out = [solve(members, Numerics(cells_per_lock=16, start_refinement=4, precision=precision,
                                   kernel_shape=shape), device="cpu", snapshot_times=[0.1, 0.5, 1.0])
           for shape in ("member", "cell", "cell_split")]
    for other in out[1:]:
        _same_bits(out[0], other)
        assert np.array_equal(out[0].snapshots.h, other.snapshots.h, equal_nan=True)
    assert np.all(out[0].status == Status.ARRESTED)


def test_snapshots_change_no_result():
    members = MemberParameters.from_eps([0.5, 0.8])
    numerics = Numerics(cells_per_lock=20, start_refinement=8)  # t0 = 0.5
    plain = solve(members, numerics, device="cpu")
    times = [0.0, 0.2, 0.5, 1.0]
    snap = solve(members, numerics, device="cpu", snapshot_times=times)
    _same_bits(plain, snap)
    s = snap.snapshots
    assert np.all(np.isfinite(s.h[:, :, 0]))
    np.testing.assert_array_equal(s.h[:, 0, :20], 1.0)  # t = 0: the lock
    mass = layer_mass(np.nan_to_num(s.h.reshape(-1, s.h.shape[2])), np.ones(s.h.shape[2]), 0.05)
    np.testing.assert_allclose(mass, 1.0, rtol=1e-13)
    assert np.all(np.diff(s.front, axis=1) >= 0)


def test_bed_field_seen_by_the_fine_start(monkeypatch):
    """Each fine cell takes its coarse cell's friction increment; std = 0 is the smooth bed."""
    captured = {}
    share = refined_start._share_bed

    def spy(fine, bed_part, idx, r, n_slip, device):
        share(fine, bed_part, idx, r, n_slip, device)
        captured["fine"] = fine.member_state.friction_field.numpy().copy()
        captured["coarse"] = bed_part["friction_field"].numpy()[idx]
        captured["r"] = r

    monkeypatch.setattr(refined_start, "_share_bed", spy)
    members = MemberParameters.from_eps([0.6, 0.8])
    numerics = Numerics(cells_per_lock=20, start_refinement=4)
    bed = BedFriction(std_deg=1.0, length=0.3, delta_mean_deg=25.0, scale=2.0, seed=3,
                      member_index=np.array([0, 1]))
    rough = solve(members, numerics, device="cpu", bed=bed)
    fine, coarse, r = captured["fine"], captured["coarse"], captured["r"]
    np.testing.assert_array_equal(fine, np.repeat(coarse, r, axis=1)[:, :fine.shape[1]])
    assert np.all(np.abs(rough.mass_error) < 1e-13)
    smooth_bed = dataclasses.replace(bed, std_deg=np.zeros(2))
    _same_bits(solve(members, numerics, device="cpu", bed=smooth_bed), solve(members, numerics, device="cpu"))


def test_short_time_limit_falls_back():
    """A member whose time limit ends before t0 starts from the lock at t = 0, as before."""
    members = MemberParameters.from_eps([0.8, 0.8], t_max=[0.3, 50.0])
    numerics = Numerics(cells_per_lock=20, start_refinement=8)  # t0 = 0.5
    solver = SlumpSolver(members, numerics, device="cpu")
    assert solver.started.tolist() == [False, True]
    res = solver.run()
    alone = solve(members.subset([0]), Numerics(cells_per_lock=20), device="cpu")
    for name in ("runout", "h_inf", "steps", "status"):
        assert getattr(res, name)[0] == getattr(alone, name)[0], name


# --------------------------------------------------------------------------- ensembles and the store


def test_ensemble_numerics_parse_start_refinement():
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from ensemble_fixtures import tiny_text
    from slumpwarp.ensemble import parse_spec

    old = parse_spec(tiny_text(4))
    assert old.numerics.numerics.start_refinement == 1  # a text written before the field
    text = tiny_text(4).replace('precision = "float64"',
                                'precision = "float64"\nstart_refinement = 4\nstart_cells = 5')
    new = parse_spec(text).numerics.numerics
    assert (new.start_refinement, new.start_cells) == (4, 5.0)
    for bad, match in (("start_refinement = 0", "numerics.start_refinement"),
                       ("start_refinement = 100", r"numerics.start_refinement = 100 .*\[1, 64\]"),
                       ("start_cells = -1", "numerics.start_cells")):
        with pytest.raises(ParameterError, match=match):
            parse_spec(tiny_text(4).replace('precision = "float64"', f'precision = "float64"\n{bad}'))


def test_store_records_and_resumes_the_start(tmp_path):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    import zarr
    from ensemble_fixtures import store_arrays, tiny_text
    from slumpwarp.ensemble import parse_spec, sample_members
    from slumpwarp.ensemble import storage
    from slumpwarp.ensemble.runner import run_ensemble

    text = tiny_text(4).replace('precision = "float64"', 'precision = "float64"\nstart_refinement = 4')
    spec = parse_spec(text)
    path = tmp_path / "start.zarr"
    run_ensemble(spec, path, device="cpu", workers=0, progress="none")
    root = zarr.open_group(str(path), mode="r")
    assert root.attrs["start_refinement"] == 4 and root.attrs["start_cells"] == 10.0
    assert storage.spec_of(root).numerics.numerics.start_refinement == 4
    ds = storage.open_results(path).load()
    s = sample_members(spec)
    for k in (0, 13):  # member k alone equals member k of its batch
        one = MemberParameters.from_dimensional(s.slope_deg[k], s.lock_length[k], s.lock_height[k],
                                                s.delta_deg[k], s.chute_length[k], s.K[k])
        r = solve(one, spec.numerics.numerics, device="cpu")
        for name in ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "steps", "status"):
            np.testing.assert_array_equal(ds[name].values[k], getattr(r, name)[0], err_msg=name)
    before = store_arrays(path)
    run_ensemble(spec, path, device="cpu", workers=0, progress="none")  # resume: nothing to do
    after = store_arrays(path)
    for name in before:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)
    # a store written before the fields: its text has none, so it resumes without a start
    old = tmp_path / "old.zarr"
    run_ensemble(parse_spec(tiny_text(4)), old, device="cpu", workers=0, progress="none")
    old_root = zarr.open_group(str(old), mode="r+")
    del old_root.attrs["start_refinement"], old_root.attrs["start_cells"]
    assert storage.spec_of(old_root).numerics.numerics.start_refinement == 1
    run_ensemble(parse_spec(tiny_text(4)), old, device="cpu", workers=0, progress="none")
    assert not np.array_equal(storage.open_results(old).runout.values, ds.runout.values)


def test_the_accuracy_script_runs_quick(tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "refined_start_accuracy.py"
    spec = importlib.util.spec_from_file_location("refined_start_accuracy", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "rows.json"
    script.main(["--eps", "0.8", "--cells", "8", "--refinements", "1", "2", "--reference", "16",
                 "--json", str(out)])
    rows = json.loads(out.read_text())
    assert [(r["cells"], r["r"]) for r in rows] == [(16, 8), (16, 1), (8, 1), (8, 2)]
    assert rows[3]["start_steps"] > 0 and rows[2]["start_steps"] == 0
    assert "| 0.8 | 8 | 2 |" in capsys.readouterr().out


def test_solve_command_start_refinement(capsys):
    import json
    from slumpwarp.cli.main import main as cli
    rc = cli(["solve", "--eps", "0.8", "--cells-per-lock", "20", "--start-refinement", "8", "--json"])
    assert rc == 0
    member = json.loads(capsys.readouterr().out)["members"][0]
    assert member["runout"] == pytest.approx(4.5)
    assert member["runout_mass99"] == pytest.approx(3.5395, abs=1e-4)
    assert cli(["solve", "--eps", "0.8", "--start-refinement", "0"]) == 2
    assert "start_refinement = 0 is outside the allowed range [1, 64]" in capsys.readouterr().err
