"""Deposit-profile observations h(x_i) (issue 28 item 2; docs/calibration.md, "Deposit
profile"): the file's ``profile = {x_m, h_m, sigma_m}`` validated in one line naming the key
(exit status 2 via the CLI), the forward model's interpolation of the solver's cell averages
(exact for a piecewise-linear deposit; h(0) the wall depth; h = 0 beyond the deposit), each
point a Gaussian term of the likelihood with the stated numerical error, and a profile-only
calibration of a synthetic truth that recovers delta. Coarse grid (12 cells per lock), tens of
members: seconds."""

import math

import numpy as np
import pytest

from slumpwarp.calibration import parse_observations
from slumpwarp.calibration.models import parse_models
from slumpwarp.calibration.observations import (DEFAULT_PROFILE_NUMERICAL_ERROR, PROFILE, default_profile_numerical_error,
                                                observation_terms)
from slumpwarp.calibration.sampler import calibrate, log_likelihood, profile_at, simulate
from slumpwarp.cli.main import main
from slumpwarp.core.parameters import ParameterError, earth_pressure_coefficient, eps_cubed

X0, H0, CHUTE = 0.1, 0.05, 1.5


def _file(profile: dict | None = None, **extra) -> dict:
    e = {"name": "slope 15deg", "slope_deg": 15.0, "lock_length": X0, "lock_height": H0, "chute_length": CHUTE}
    if profile is not None:
        e["profile"] = profile
    return {"name": "profile", "material": "ballotini-100", "numerics": {"cells_per_lock": 12},
            "sampler": {"members": 60, "rounds": 3, "seed": 5}, "experiment": [e], **extra}


def _toml(profile_text: str) -> str:
    return (f'name = "profile"\nmaterial = "ballotini-100"\n[[experiment]]\nname = "a"\nslope_deg = 15.0\n'
            f"lock_length = {X0}\nlock_height = {H0}\nchute_length = {CHUTE}\nprofile = {profile_text}\n")


GOOD = {"x_m": [0.1, 0.3, 0.5], "h_m": [0.015, 0.0066, 0.0022], "sigma_m": [0.001, 0.001, 0.001]}


@pytest.mark.parametrize("profile_text, names", [
    ("{ x_m = [0.3, 0.1, 0.5], h_m = [0.01, 0.01, 0.01], sigma_m = [0.001, 0.001, 0.001] }",
     ["experiment[0].profile.x_m must be strictly increasing", "x_m[1] = 0.1 follows x_m[0] = 0.3"]),
    ("{ x_m = [0.1, 0.1], h_m = [0.01, 0.01], sigma_m = [0.001, 0.001] }",
     ["experiment[0].profile.x_m must be strictly increasing"]),
    ("{ x_m = [0.1, 0.3], h_m = [0.01, 0.01], sigma_m = [0.001, -0.001] }",
     ["experiment[0].profile.sigma_m[1] = -0.001 is outside the allowed range (0, inf) m"]),
    ("{ x_m = [0.1, 0.3], h_m = [0.01], sigma_m = [0.001, 0.001] }",
     ["experiment[0].profile.h_m has 1 values but experiment[0].profile.x_m has 2"]),
    ("{ x_m = [0.1, 0.3], h_m = [0.01, 0.01], sigma_m = [0.001] }",
     ["experiment[0].profile.sigma_m has 1 values"]),
    ("{ x_m = [0.1, 2.0], h_m = [0.01, 0.0], sigma_m = [0.001, 0.001] }",
     ["experiment[0].profile.x_m[1] = 2 is outside the allowed range [0, 1.5] m", "chute_length = 1.5 m"]),
    ("{ x_m = [-0.1, 0.3], h_m = [0.01, 0.0], sigma_m = [0.001, 0.001] }",
     ["experiment[0].profile.x_m[0] = -0.1 is outside the allowed range [0, 1.5] m"]),
    ("{ x_m = [0.1], h_m = [0.06], sigma_m = [0.001] }",
     ["experiment[0].profile.h_m[0] = 0.06 is outside the allowed range [0, 0.05] m", "lock_height"]),
    ("{ x_m = [0.1], h_m = [0.01] }", ["experiment[0].profile.sigma_m is missing"]),
    ("{ x_m = [], h_m = [], sigma_m = [] }", ["experiment[0].profile.x_m = [] must be a non-empty list"]),
    ('{ x_m = [0.1], h_m = ["deep"], sigma_m = [0.001] }', ["experiment[0].profile.h_m[0] = 'deep' must be a number"]),
    ("{ x_m = [0.1], h_m = [0.01], sigma_m = [0.001], z_m = [1] }", ["unknown key experiment[0].profile.'z_m'"]),
    ("[0.1, 0.2]", ["experiment[0].profile must be a table"]),
])
def test_bad_profiles_are_one_line_exit_2(tmp_path, capsys, profile_text, names):
    path = tmp_path / "obs.toml"
    path.write_text(_toml(profile_text))
    assert main(["calibrate", str(path), "--out", str(tmp_path / "p.zarr")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for name in names:
        assert name in err, err
    assert not (tmp_path / "p.zarr").exists()


def test_bad_profile_numerical_error_names_its_key():
    with pytest.raises(ParameterError, match=r"numerical_error.profile = -0.1 is outside the allowed range \[0, 1\)"):
        parse_observations(_file(GOOD, numerical_error={"profile": -0.1}))


def test_beta_cannot_apply_to_a_profile(tmp_path, capsys):
    path = tmp_path / "obs.toml"
    path.write_text(_toml("{ x_m = [0.1], h_m = [0.01], sigma_m = [0.001] }"))
    assert main(["calibrate", str(path), "--out", str(tmp_path / "p.zarr"), "--models", "coulomb,beta"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "model 'beta' cannot apply to experiment[0].profile" in err, err


def test_a_profile_alone_is_an_observation_and_its_terms_carry_the_numerical_error():
    obs = parse_observations(_file(GOOD))
    assert obs.profile_points == 3 and not obs.experiments[0].observed
    terms = observation_terms(obs)
    assert [t.label for t in terms] == ["profile_m[0]", "profile_m[1]", "profile_m[2]"]
    # the default at 12 cells per lock: 0.01 h0 at 25 cells, first order in the cell size
    assert obs.profile_numerical_error == pytest.approx(DEFAULT_PROFILE_NUMERICAL_ERROR * 25 / 12, rel=1e-15)
    assert default_profile_numerical_error(50) == pytest.approx(0.005, rel=1e-15)
    s_num = obs.profile_numerical_error * H0
    assert terms[1].variance == pytest.approx(0.001 ** 2 + s_num ** 2, rel=1e-15)
    assert terms[1].sigma_total == pytest.approx(math.hypot(0.001, s_num), rel=1e-15)
    # the likelihood: one Gaussian term per point
    sim = {PROFILE: np.array([[[0.015, 0.0066, 0.0022]], [[0.016, 0.0066, 0.0]]])}
    ll = log_likelihood(obs, sim, np.array([True, True]))
    expected = -0.5 * (0.001 ** 2 / terms[0].variance + 0.0022 ** 2 / terms[2].variance)
    assert ll[0] == 0.0 and ll[1] == pytest.approx(expected, rel=1e-12)


def test_profile_at_interpolates_cell_averages_linearly_with_the_wall_depth_and_zero_beyond():
    """A deposit linear in x, h = 1 - x/4 for x < 4 and 0 beyond, cut into cell averages on
    dx = 0.5: the interpolation through the centres and h(0) = 1 is exact inside; beyond the
    front cell's centre it falls to 0 over one cell; past the chute's end (NaN cells) is not
    used; cells at the threshold count as 0."""
    dx = 0.5
    x = (np.arange(12) + 0.5) * dx
    h = np.where(x < 4.0, 1.0 - x / 4.0, 0.0)
    h[9] = 1e-4  # a film below the threshold: 0
    deposit = np.vstack([h, 2 * h])
    deposit[:, 10:] = np.nan  # the chute ends at x = 5
    points = np.array([0.0, 0.1, 1.3, 3.75, 4.0, 4.5, 5.0])
    out = profile_at(x, deposit, np.array([1.0, 2.0]), points, 1e-3)
    line = np.where(points <= 3.75, 1.0 - points / 4.0, 0.0)
    line[4] = 0.5 * (1.0 - 3.75 / 4.0)  # between the front centre 3.75 (h 1/16) and 4.25 (0)
    np.testing.assert_allclose(out[0], line, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[1], 2 * line, rtol=0, atol=1e-15)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_simulated_profile_starts_at_h_inf_and_is_zero_past_the_runout(precision):
    obs = parse_observations(_file({"x_m": [0.0, 0.2, 0.4, 1.2, 1.5], "h_m": [0.02, 0.01, 0.005, 0.0, 0.0],
                                    "sigma_m": [0.001] * 5}, numerics={"cells_per_lock": 12, "precision": precision}))
    sim, ok = simulate(obs, [20.6, 21.4], [25.5, 25.5], "cpu")
    assert ok.all()
    p = sim[PROFILE][:, 0, :]
    np.testing.assert_array_equal(p[:, 0], sim["h_inf_m"][:, 0])
    assert np.all(sim["runout_m"][:, 0] < 1.2) and np.all(p[:, 3:] == 0.0)
    assert np.all(np.diff(p[:, :3], axis=1) < 0)  # a lock-release deposit thins downslope


def test_a_dense_simulated_profile_holds_the_lock_s_mass():
    """The profile in metres integrates to the lock's area x0 h0 (mass conservation, planar):
    a wrong scale of x or h, or a deposit read off the wrong cells, fails this."""
    x = np.round(np.arange(0.0, CHUTE + 1e-9, 0.005), 6)
    obs = parse_observations(_file({"x_m": x.tolist(), "h_m": [0.0] * x.size, "sigma_m": [0.001] * x.size}))
    sim, ok = simulate(obs, [20.8, 21.5], [25.5, 25.0], "cpu")
    assert ok.all()
    area = np.trapezoid(sim[PROFILE][:, 0, :], x, axis=1)
    np.testing.assert_allclose(area, X0 * H0, rtol=0.02)


def test_a_profile_only_calibration_recovers_delta():
    """Synthetic truth: the profile of delta = 21.4, phi = 25.3 deg (12 cells per lock) at six
    points with 0.5 mm noise (seeded); calibrated from the profile alone (numerical-error term 0), the posterior's
    5-95% interval of delta holds the truth and its mean moves from the prior's 21 towards
    it; eps (what a deposit sees of delta and phi, eq. 2.10) is pinned: its posterior sd is
    below half its prior's and its mean within 2 sd of the truth's."""
    x = [0.05, 0.15, 0.25, 0.35, 0.5, 0.65]
    probe = parse_observations(_file({"x_m": x, "h_m": [0.0] * 6, "sigma_m": [1.0] * 6}))
    truth = (21.4, 25.3)
    sim, ok = simulate(probe, [truth[0]], [truth[1]], "cpu")
    noise = np.random.default_rng(11).normal(0.0, 5e-4, len(x))
    h = np.clip(sim[PROFILE][0, 0] + noise, 0.0, None)
    # numerical error 0: data and model are the same solver (as scripts/calibration_coverage.py)
    obs = parse_observations(_file({"x_m": x, "h_m": h.tolist(), "sigma_m": [5e-4] * 6},
                                   numerical_error={"profile": 0.0}))
    post = calibrate(obs)
    s = post.summary()["delta_deg"]
    assert s["q05"] <= truth[0] <= s["q95"], s
    assert abs(s["mean"] - truth[0]) < abs(21.0 - truth[0]), s
    K = earth_pressure_coefficient(truth[1], truth[0])
    true_eps = float(np.cbrt(eps_cubed(X0, H0, truth[0], 15.0, K)))
    rng = np.random.default_rng(0)
    d, p = rng.normal(21.0, 0.5, 4000), rng.normal(25.5, 0.5, 4000)
    prior_eps_sd = float(np.std(np.cbrt(eps_cubed(X0, H0, d, 15.0, earth_pressure_coefficient(p, d)))))
    e = post.summary()["eps[slope 15deg]"]
    assert e["sd"] < 0.5 * prior_eps_sd and abs(e["mean"] - true_eps) < 2 * e["sd"], (e, prior_eps_sd, true_eps)
    assert post.simulated[PROFILE].shape == (60, 1, 6)


def test_the_profile_error_script_converges_and_the_default_bounds_it():
    """scripts/calibration_profile_error.py (docs/calibration.md's measurement), small: the
    largest |h_N(x_i) - h_48(x_i)| / h0 over every model, delta and point on the 15 deg slope
    falls with each doubling of the cells, and at 12 cells per lock the default numerical error
    (0.01 x 25 / 12 of h0) bounds it."""
    import argparse
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import calibration_profile_error as script
    res = script.run(argparse.Namespace(cells=[6, 12, 24, 48], slopes=[15.0], precision="float64"))
    assert all(c["ok"] for c in res["cases"]) and len(res["cases"]) == 4 * 3
    worst = {n: max(np.max(np.abs(np.array(c["h_m"][n]) - np.array(c["h_m"][48]))) / H0 for c in res["cases"])
             for n in (6, 12, 24)}
    assert worst[6] > worst[12] > worst[24] > 0, worst
    assert worst[12] < default_profile_numerical_error(12), worst
    assert "| coulomb | 15 | 12 |" in script.report(json_roundtrip(res))


def json_roundtrip(res):
    import json
    return json.loads(json.dumps(res))
