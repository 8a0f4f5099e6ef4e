"""Initial states besides the lock (issue 29, item 1): a uniform layer (resting or flowing, with
a localized disturbance) and a user profile, built as cell averages (core/initial_states.py).
The lock stays the default bit for bit; a resting layer below its friction stays exactly at rest;
a flowing layer whose gravity balances its friction stays uniform; the built mass is the
description's integral; bad descriptions are one-line ParameterErrors naming the parameter."""

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.initial_states import (Disturbance, LockRelease, Profile, UniformLayer, build_layer,
                                           from_table, grid_cells, layer_integral)
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.solver import SlumpSolver, solve
from slumpwarp.core.state import cell_volumes, layer_mass
from slumpwarp.core.status import Status

SHAPES = ("member", "cell", "cell_split")


def built_mass(initial, cells_per_lock: int, n_cells: int) -> float:
    h, _ = build_layer(initial, np.array([n_cells]), cells_per_lock)
    x = (np.arange(n_cells) + 0.5) / cells_per_lock
    return float(layer_mass(h, cell_volumes(x, 1.0 / cells_per_lock, "planar"), 1.0 / cells_per_lock)[0])


# --------------------------------------------------------------------------- the lock, bit for bit


def test_lock_description_is_todays_default_bit_for_bit():
    members = MemberParameters.from_eps([0.5, 0.8], domain_length=6.0)
    numerics = Numerics(cells_per_lock=20)
    default = solve(members, numerics, device="cpu")
    described = solve(members, numerics, device="cpu", initial=LockRelease())
    h, q = build_layer(LockRelease(), grid_cells(members.domain_length, 20), 20)
    as_arrays = solve(members, numerics, device="cpu", initial_depth=h, initial_discharge=q)
    for other in (described, as_arrays):
        for name in ("deposit", "h_inf", "runout", "t_stop", "t_wall_arrest", "steps", "status", "mass_error"):
            np.testing.assert_array_equal(getattr(other, name), getattr(default, name), err_msg=name)


# --------------------------------------------------------------------------- mass = the integral


@pytest.mark.parametrize("initial", [
    UniformLayer(depth=0.7, velocity=0.3, extent=(0.123, 3.456)),
    UniformLayer(depth=1.0, extent=(0.5, 4.0), disturbance=Disturbance(2.01, 0.13, 0.05)),
    UniformLayer(depth=0.4, disturbance=Disturbance(1.5, 0.337, -0.4, shape="box")),
])
def test_uniform_layer_mass_is_its_integral(initial):
    n_cells = 5 * 37  # a chute 5 lock lengths long, faces not on the extent's ends
    start, end = initial.extent or (0.0, 5.0)
    d = initial.disturbance
    bump = 0.0
    if d is not None:  # the disturbance lies well inside the extent: its whole integral
        bump = d.amplitude * (d.width if d.shape == "box" else d.width * np.sqrt(2 * np.pi))
    exact = initial.depth * (end - start) + bump
    assert built_mass(initial, 37, n_cells) == pytest.approx(exact, rel=1e-13)
    assert layer_integral(initial, 0.0, 5.0) == pytest.approx(exact, rel=1e-13)


def _write(tmp_path, suffix, x, h, u):
    path = tmp_path / f"profile{suffix}"
    if suffix == ".npz":
        np.savez(path, x=x, h=h, u=u)
    elif suffix == ".npy":
        np.save(path, np.stack([x, h, u], axis=1))
    else:
        lines = ["# a test profile", "x,h,u"] + [f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(x, h, u)]
        path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("suffix", [".npz", ".npy", ".csv"])
def test_profile_file_mass_is_the_trapezoid_integral(tmp_path, suffix):
    rng = np.random.default_rng(3)
    x = np.sort(rng.uniform(0.05, 3.9, 23))
    h = rng.uniform(0.0, 1.2, 23)
    u = rng.uniform(-0.5, 0.5, 23)
    initial = Profile.from_file(_write(tmp_path, suffix, x, h, u))
    exact = float(np.sum(0.5 * (h[1:] + h[:-1]) * np.diff(x)))
    assert built_mass(initial, 29, 4 * 29) == pytest.approx(exact, rel=1e-13)
    # the momentum too: cell averages of the linear interpolant of q = h u
    _, q = build_layer(initial, np.array([4 * 29]), 29)
    qn = h * u
    assert q.sum() / 29 == pytest.approx(float(np.sum(0.5 * (qn[1:] + qn[:-1]) * np.diff(x))), rel=1e-12, abs=1e-14)


def test_profile_of_a_linear_function_is_exact_on_cells():
    """Cell averages of a linear h are its values at the cell centres, wherever the nodes are."""
    initial = Profile.from_arrays([0.0, 0.37, 2.0], [1.0, 1.0 - 0.37 / 2, 0.0])
    h, q = build_layer(initial, np.array([60]), 20)
    x = (np.arange(60) + 0.5) / 20
    np.testing.assert_allclose(h[0], np.maximum(1.0 - x / 2, 0.0), rtol=0, atol=1e-14)
    assert np.all(q == 0)


# --------------------------------------------------------------------------- rest and uniform flow


@pytest.mark.parametrize("shape", SHAPES)
def test_resting_layer_below_its_friction_stays_at_rest_bit_for_bit(shape):
    """The whole chute covered, friction beating gravity: the wall's extrapolated ghost and the
    open end's copy give every cell the pressure of its neighbours, so nothing moves."""
    members = MemberParameters(gravity_term=[0.2, 0.5], friction_term=[0.3, 0.9], domain_length=4.0, t_max=5.0)
    numerics = Numerics(cells_per_lock=20, kernel_shape=shape)
    initial = UniformLayer(depth=0.8, at_rest=True)
    solver = SlumpSolver(members, numerics, device="cpu", initial=initial)
    h0 = solver.h.numpy().copy()
    result = solver.run()
    np.testing.assert_array_equal(solver.h.numpy(), h0)
    assert np.all(solver.q.numpy() == 0)
    assert np.all(result.status == Status.ARRESTED) and np.all(result.t_stop == 0.0)
    assert np.all(result.mass_error == 0.0)


@pytest.mark.parametrize("shape", ("member", "cell"))
def test_flowing_layer_with_gravity_balancing_friction_stays_uniform(shape):
    """Coulomb friction with tan(delta) = tan(theta): a uniform layer moving downslope feels no
    net force. Supercritical (u = 2 > sqrt(h)), so the open end sends nothing upstream; the
    wall's rarefaction reaches at most 4 cells a step (two stages, two cells each)."""
    steps = 60
    members = MemberParameters(gravity_term=0.35, friction_term=0.35, domain_length=20.0, t_max=100.0)
    numerics = Numerics(cells_per_lock=20, kernel_shape=shape, max_steps=steps)
    solver = SlumpSolver(members, numerics, device="cpu", initial=UniformLayer(depth=1.0, velocity=2.0))
    result = solver.run()
    assert result.status[0] == Status.LIMIT_REACHED and result.steps[0] == steps
    h, q = solver.h.numpy()[0], solver.q.numpy()[0]
    away = slice(4 * steps + 4, None)
    assert np.all(h[away] == h[away][0]) and np.all(q[away] == q[away][0])  # uniform, exactly
    np.testing.assert_allclose(h[away], 1.0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(q[away], 2.0, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, words", [
    (lambda: UniformLayer(depth=-0.1), "depth = -0.1 is outside the allowed range [0, inf)"),
    (lambda: UniformLayer(depth=1.0, velocity=float("nan")), "velocity"),
    (lambda: UniformLayer(depth=1.0, extent=(2.0, 1.0)), "extent[1]"),
    (lambda: UniformLayer(depth=1.0, extent=(-1.0, 1.0)), "extent[0]"),
    (lambda: UniformLayer(depth=0.1, disturbance=Disturbance(1.0, 0.1, -0.2)), "disturbance.amplitude"),
    (lambda: Disturbance(1.0, 0.0, 0.1), "disturbance.width"),
    (lambda: Disturbance(1.0, 0.1, 0.1, shape="cosine"), "disturbance.shape"),
    (lambda: UniformLayer(depth=1.0, velocity=0.1, at_rest=True), "at_rest"),
    (lambda: Profile.from_arrays([0, 1, 1], [1, 1, 1]), "x[2]"),
    (lambda: Profile.from_arrays([0, 1, 2], [1, -1, 1]), "h[1] = -1 is outside the allowed range [0, inf)"),
    (lambda: Profile.from_arrays([0, 1, 2], [1, np.inf, 1]), "h[1]"),
    (lambda: Profile.from_arrays([0, 1, 2], [1, 1]), "h"),
    (lambda: from_table({"kind": "dam"}), "initial.kind"),
    (lambda: from_table({"kind": "uniform_layer", "depth": 1, "speed": 1}), "initial.'speed'"),
    (lambda: from_table({"kind": "uniform_layer"}), "initial.depth is required"),
    (lambda: from_table({"kind": "uniform_layer", "depth": -2}), "initial.depth = -2"),
    (lambda: from_table({"kind": "profile", "file": "nowhere.npz"}), "does not exist"),
])
def test_bad_descriptions_name_the_parameter(make, words):
    with pytest.raises(ParameterError) as err:
        make()
    assert words in str(err.value)


def test_descriptions_past_the_chute_end_are_refused():
    with pytest.raises(ParameterError, match=r"extent\[1\] = 5 is outside the allowed range \(0, 4\]"):
        build_layer(UniformLayer(depth=1.0, extent=(0.0, 5.0)), np.array([80]), 20)
    with pytest.raises(ParameterError, match=r"profile x\[-1\] = 4.5 is outside the allowed range \[0, 4\]"):
        build_layer(Profile.from_arrays([0.0, 4.5], [1.0, 0.0]), np.array([80]), 20)


def test_profile_files_lacking_columns_are_refused(tmp_path):
    csv = tmp_path / "p.csv"
    csv.write_text("x,depth\n0,1\n1,0\n")
    with pytest.raises(ParameterError, match=r"lacks column\(s\) h"):
        Profile.from_file(csv)
    npz = tmp_path / "p.npz"
    np.savez(npz, x=[0.0, 1.0], depth=[1.0, 0.0])
    with pytest.raises(ParameterError, match=r"lacks array\(s\) h"):
        Profile.from_file(npz)
    npy = tmp_path / "p.npy"
    np.save(npy, np.zeros((3, 4)))
    with pytest.raises(ParameterError, match=r"shape \(3, 4\)"):
        Profile.from_file(npy)


def test_initial_and_built_profiles_exclude_each_other():
    members = MemberParameters.from_eps([0.5], domain_length=3.0)
    with pytest.raises(ParameterError, match="not both"):
        SlumpSolver(members, Numerics(cells_per_lock=10), device="cpu", initial=UniformLayer(depth=1.0),
                    initial_depth=np.zeros(30))


# --------------------------------------------------------------------------- the ensemble file

ENSEMBLE = """
name = "initial states"
seed = 3
batch_size = 4

[numerics]
cells_per_lock = 10

[defaults]
chute_length = 0.5
material = "ballotini-100"
lock_length = 0.1
lock_height = 0.05

[[case]]
name = "lock"
members = 3
slope_deg = 12.0

[[case]]
name = "resting layer"
members = 3
slope_deg = 12.0
initial = {{ kind = "uniform_layer", depth = 0.5, at_rest = true }}

[[case]]
name = "profile"
members = 2
slope_deg = 12.0
initial = {{ kind = "profile", {profile} }}
"""


def ensemble_text(profile: str = 'x = [0.0, 2.0], h = [1.0, 0.0]') -> str:
    return ENSEMBLE.format(profile=profile)


def test_ensemble_initial_tables_parse_and_are_checked(tmp_path):
    from slumpwarp.ensemble.spec import load_spec, parse_spec

    spec = parse_spec(ensemble_text())
    assert [c.initial.kind for c in spec.cases] == ["lock", "uniform_layer", "profile"]
    assert spec.cases[1].initial == UniformLayer(depth=0.5, at_rest=True) and not spec.lock_releases_only
    np.savez(tmp_path / "p.npz", x=[0.0, 2.0], h=[1.0, 0.0])
    (tmp_path / "e.toml").write_text(ensemble_text('file = "p.npz"'))
    assert load_spec(tmp_path / "e.toml").cases[2].initial == spec.cases[2].initial  # relative to the file
    with pytest.raises(ParameterError, match=r"case\[1\]\.initial\.depth = -1 is outside"):
        parse_spec(ensemble_text().replace("depth = 0.5", "depth = -1"))
    with pytest.raises(ParameterError, match=r"case\[2\]\.initial\.kind = 'dam'"):
        parse_spec(ensemble_text().replace('kind = "profile"', 'kind = "dam"'))
    with pytest.raises(ParameterError, match=r"collapse_factor"):
        parse_spec(ensemble_text().replace("depth = 0.5,", "depth = 0.5,").replace(
            'name = "resting layer"', 'name = "resting layer"\ncollapse_factor = 1.0'))


def test_profile_past_a_sampled_chute_end_is_refused_before_any_batch():
    from slumpwarp.ensemble.sampling import sample_members
    from slumpwarp.ensemble.spec import parse_spec

    spec = parse_spec(ensemble_text('x = [0.0, 6.0], h = [1.0, 0.0]'))  # the chute is 5 lock lengths
    with pytest.raises(ParameterError, match=r"case 'profile': initial\.profile x\[-1\] = 6 is outside"):
        sample_members(spec)


def test_ensemble_run_stores_the_initial_states_and_skips_the_lock_theory(tmp_path):
    from slumpwarp.analysis import report, statistics
    from slumpwarp.ensemble.runner import run_ensemble
    from slumpwarp.ensemble.storage import open_results

    path = tmp_path / "s.zarr"
    run_ensemble(ensemble_text(), path, device="cpu", workers=0, progress="none")
    ds = open_results(path)
    assert ds.attrs["case_initial_states"] == ["lock", "uniform_layer depth=0.5 velocity=0 at_rest",
                                               "profile arrays (2 nodes)"]
    assert ds.attrs["lock_releases_only"] is False
    status = ds["status"].values
    case = ds["case_index"].values
    assert np.all(status[case == 1] == Status.ARRESTED)  # 12 deg below ballotini's delta: at rest
    np.testing.assert_array_equal(ds["deposit"].values[case == 1][:, :50], 0.5)
    # the lock members are the same bits as an ensemble of the lock case alone
    lock_only = tmp_path / "lock.zarr"
    text = ensemble_text()
    run_ensemble(text[:text.index('[[case]]\nname = "resting')], lock_only, device="cpu", workers=0,
                 progress="none")
    np.testing.assert_array_equal(open_results(lock_only)["h_inf"].values, ds["h_inf"].values[case == 0])
    summary = statistics.summarize(ds)
    assert "not a lock release" in summary.theory_note and "'resting layer'" in summary.theory_note
    rep = report.write_store_figures(ds, tmp_path / "figs", summary=summary, full_model=True)
    assert "not a lock release" in rep.skipped["fig4_h_inf"]
    assert not any(p.name.startswith("fig4") for p in rep.written)


# --------------------------------------------------------------------------- the CLI and the API


def _solve_json(capsys, *argv):
    import json

    from slumpwarp.cli.main import main
    code = main(["solve", *argv, "--device", "cpu", "--cells-per-lock", "10", "--json", "--no-deposit"])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if code == 0 else out.err)


def test_cli_initial_uniform_layer_and_toml_file(tmp_path, capsys):
    code, doc = _solve_json(capsys, "--eps", "0.9", "--initial", "uniform_layer", "--initial-depth", "0.3",
                            "--at-rest")
    assert code == 0
    rec = doc["members"][0]
    assert rec["initial_state"] == "uniform_layer depth=0.3 velocity=0 at_rest"
    assert rec["status"] == "arrested" and rec["t_stop"] == 0.0 and rec["h_inf"] == 0.3
    toml = tmp_path / "start.toml"
    toml.write_text('initial = { kind = "uniform_layer", depth = 0.3, at_rest = true }\n')
    code, again = _solve_json(capsys, "--eps", "0.9", "--initial", str(toml))
    assert code == 0 and again["members"][0]["h_inf"] == rec["h_inf"]
    code, err = _solve_json(capsys, "--eps", "0.9", "--initial", "uniform_layer", "--initial-depth", "-1")
    assert code == 2 and "--initial: depth = -1 is outside the allowed range [0, inf)" in err
    code, err = _solve_json(capsys, "--eps", "0.9", "--disturbance", "1", "0.1", "0.1")
    assert code == 2 and "--disturbance applies only with --initial uniform_layer" in err


def test_api_profile_mass_is_conserved():
    from slumpwarp.api import Profile, run_slump

    run = run_slump(eps=[0.9], cells_per_lock=10, device="cpu",
                    initial=Profile.from_arrays([0.0, 1.5], [1.0, 0.0], [0.5, 0.5]))
    assert run.status == ["arrested"] and abs(run.mass_error[0]) < 1e-13
