"""The grid-converged stop time t_bulk_stop (issue 28 item 2; docs/calibration.md, "A
grid-converged stop time") and the resolution-dependent default numerical-error terms
(calibration/observations.py NUMERICAL_ERROR_MODEL; docs/calibration.md, "The
numerical-error terms against a convergence study"): the exact Coulomb front stop 2/eps^3,
the convergence of mu(I)'s t_bulk_stop where its t_stop does not converge, and the default
error terms against a small convergence study (12 to 50 cells per lock against 100)."""

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.calibration import parse_observations
from slumpwarp.calibration.models import MODELS, parse_models, stop_time_warnings
from slumpwarp.calibration.observations import (NUMERICAL_ERROR_CELLS, NUMERICAL_ERROR_MODEL, OBSERVABLES,
                                                default_numerical_error)
from slumpwarp.calibration.sampler import simulate
from slumpwarp.cli.main import main
from slumpwarp.core.parameters import GRAVITY, MemberParameters, Numerics, ParameterError, earth_pressure_coefficient
from slumpwarp.core.solver import solve

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import calibration_observable_error as script  # noqa: E402

GEOM = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}


def _file(cells=25, **numerics):
    return {"material": "ballotini-100", "numerics": {"cells_per_lock": cells, **numerics},
            "experiment": [dict(GEOM, name="slope 15deg", slope_deg=15.0, h_inf_m={"value": 0.026, "sigma": 0.001},
                                t_bulk_stop_s={"value": 0.9, "sigma": 0.05})]}


# --------------------------------------------------------------------------- t_bulk_stop


def test_coulomb_bulk_stop_without_threshold_is_the_exact_front_stop_2_over_eps3():
    """With stop_discharge = 0, t_bulk_stop is the end of the last step with any motion: the
    front's arrest, at t = 2/eps^3 exactly for the paper's model (x_f = 1 + 2t - eps^3 t^2 / 2).
    It approaches it with the grid; the default threshold ends ~12% earlier, a thin tip
    carrying less than 1e-3 of the discharge scale, at the same time on both grids."""
    members = MemberParameters.from_eps([0.6, 0.8])
    exact = 2.0 / members.eps3
    err, bulk = {}, {}
    for cells in (25, 50):
        r = solve(members, Numerics(cells_per_lock=cells, stop_discharge=0.0), "cpu")
        assert (r.t_bulk_stop <= r.t_stop).all() and (r.t_stop - r.t_bulk_stop < 0.05).all()
        err[cells] = np.abs(r.t_bulk_stop / exact - 1.0)
        bulk[cells] = solve(members, Numerics(cells_per_lock=cells), "cpu").t_bulk_stop
    assert (err[50] < err[25]).all() and (err[50] < 0.02).all(), err
    assert err[50][0] < 0.005, err  # eps = 0.6
    np.testing.assert_allclose(bulk[50], bulk[25], rtol=2e-3)
    assert ((bulk[50] / exact > 0.85) & (bulk[50] / exact < 0.9)).all(), bulk[50] / exact


def test_mu_i_bulk_stop_converges_where_its_t_stop_does_not():
    """mu(I) on 15 deg (prior mean, delta 21 deg): t_stop is set by where the creep falls below
    the steady-depth tolerance (0.98 s at 25 cells per lock, 1.90 s at 100); t_bulk_stop
    converges: the 50/100 difference is well below the 25/50 one, and 50 and 100 agree to 0.5%."""
    m = MODELS["mu_i"]
    t, old = {}, {}
    for cells in (25, 50, 100):
        sim, ok = simulate(parse_observations(_file(cells)), [21.0], [25.5], "cpu", m,
                           {p.name: [p.mean] for p in m.extra})
        assert ok.all()
        t[cells], old[cells] = sim["t_bulk_stop_s"][0, 0], sim["t_stop_s"][0, 0]
    assert abs(t[50] - t[100]) < 0.5 * abs(t[25] - t[50]), t
    assert abs(t[50] / t[100] - 1.0) < 0.005, t
    assert t[100] < old[100], (t, old)


def test_bulk_stop_is_the_solver_field_in_si_and_its_threshold_is_the_files():
    obs = parse_observations(_file(10, stop_discharge=0.01))
    assert obs.numerics.stop_discharge == 0.01
    delta, phi = np.array([21.0, 21.4]), np.array([25.5, 25.0])
    sim, ok = simulate(obs, delta, phi)
    assert ok.all()
    K = earth_pressure_coefficient(phi, delta, "active", warn=False)
    members = MemberParameters.from_dimensional(np.full(2, 15.0), np.full(2, 0.1), np.full(2, 0.05), delta,
                                                np.full(2, 1.5), K)
    res = solve(members, Numerics(cells_per_lock=10, stop_discharge=0.01), "cpu")
    tscale = 0.1 / np.sqrt(K * GRAVITY * np.cos(np.radians(15.0)) * 0.05)
    np.testing.assert_array_equal(sim["t_bulk_stop_s"][:, 0], res.t_bulk_stop * tscale)
    default = solve(members, Numerics(cells_per_lock=10), "cpu")
    assert (default.t_bulk_stop > res.t_bulk_stop).all()  # a lower threshold: later
    np.testing.assert_array_equal(default.t_stop, res.t_stop)  # the threshold changes nothing else
    np.testing.assert_array_equal(default.deposit, res.deposit)


@pytest.mark.parametrize("numerics, names", [
    ({"stop_discharge": -0.1}, r"numerics.stop_discharge = -0.1 is outside the allowed range \[0, 1\)"),
    ({"stop_discharge": "x"}, r"numerics.stop_discharge = 'x' must be a number"),
])
def test_a_bad_stop_discharge_names_the_key(numerics, names):
    with pytest.raises(ParameterError, match=names):
        parse_observations(_file(**numerics))


def test_bad_bulk_stop_observation_is_one_line_exit_2(tmp_path, capsys):
    obs = tmp_path / "o.toml"
    obs.write_text('material = "ballotini-100"\n[[experiment]]\nslope_deg = 15.0\nlock_length = 0.1\n'
                   'lock_height = 0.05\nt_bulk_stop_s = { value = -1.0, sigma = 0.05 }\n')
    assert main(["calibrate", str(obs), "--out", str(tmp_path / "p.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "experiment[0].t_bulk_stop_s.value = -1" in err[0], err


def test_a_rate_law_observing_t_stop_is_warned_of():
    data = _file()
    data["experiment"][0]["t_stop_s"] = {"value": 1.0, "sigma": 0.05}
    obs = parse_observations(data)
    lines = stop_time_warnings(parse_models("coulomb,mu_i,pouliquen,collapse", obs), obs)
    assert len(lines) == 2 and "'mu_i'" in lines[0] and "'pouliquen'" in lines[1] and "t_bulk_stop_s" in lines[0]
    assert stop_time_warnings(parse_models("mu_i", parse_observations(_file())), parse_observations(_file())) == []


# --------------------------------------------------------------------------- the default error terms


def test_default_numerical_error_scales_with_the_resolution_and_an_explicit_value_wins():
    for cells in (12, 25, 50, 100):
        obs = parse_observations(_file(cells))
        for key, (c, p) in NUMERICAL_ERROR_MODEL.items():
            assert obs.numerical_error[key] == pytest.approx(c * (NUMERICAL_ERROR_CELLS / cells) ** p, rel=1e-15)
    assert set(NUMERICAL_ERROR_MODEL) == set(OBSERVABLES)
    data = _file(50)
    data["numerical_error"] = {"h_inf_m": 0.005, "t_bulk_stop_s": 0.0}
    obs = parse_observations(data)
    assert obs.numerical_error["h_inf_m"] == 0.005 and obs.numerical_error["t_bulk_stop_s"] == 0.0
    assert obs.numerical_error["runout_m"] == default_numerical_error(50)["runout_m"]
    bad = copy.deepcopy(data)
    bad["numerical_error"] = {"t_bulk_stop_s": -0.01}
    with pytest.raises(ParameterError, match=r"numerical_error.t_bulk_stop_s = -0.01 is outside the allowed range"):
        parse_observations(bad)


@pytest.mark.slow
def test_the_default_numerical_error_bounds_a_convergence_study():
    """scripts/calibration_observable_error.py, small: every observable of every model (at its
    prior mean, three deltas, slopes 15 and 10 deg) at 12, 25 and 50 cells per lock against
    100; the default error term at each resolution bounds the largest relative difference
    (t_stop_s: without the rate laws, whose t_stop does not converge; t_bulk_stop_s: every
    model). The former constants (h_inf 0.5%, runout 5%, t_wall_arrest 1%) fail this."""
    res = script.run(argparse.Namespace(cells=[12, 25, 50, 100], slopes=[15.0, 10.0], precision="float64"))
    for key in OBSERVABLES:
        errs = script.relative_errors(res, key)
        for cells in (12, 25, 50):
            worst, model = errs[cells][:2]
            assert 0 < worst <= default_numerical_error(cells)[key], (key, cells, worst, model)
    old = {"h_inf_m": 0.005, "runout_m": 0.05, "t_wall_arrest_s": 0.01}
    assert any(script.relative_errors(res, k)[25][0] > v for k, v in old.items())
    assert "| t_bulk_stop_s |" in script.report(res)
