"""Calibration (slumpwarp.calibration, docs/calibration.md): weights, recovery of a synthetic
truth, bad observation files. Coarse grid (12 cells per lock), few members: seconds on a CPU."""

import copy

import numpy as np
import pytest

from slumpwarp.calibration import calibrate, parse_observations, read_posterior, write_posterior
from slumpwarp.calibration.sampler import ess, normalise, simulate
from slumpwarp.cli.main import main
from slumpwarp.core.parameters import ParameterError

GEOM = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}


def _file(values=None, sigma=(0.001, 0.02), members=120, rounds=2):
    values = values or {15.0: (0.026, 0.68), 10.0: (0.038, 0.41)}
    return {"material": "ballotini-100", "numerics": {"cells_per_lock": 12},
            "sampler": {"members": members, "rounds": rounds, "seed": 3},
            "experiment": [dict(GEOM, slope_deg=s, h_inf_m={"value": h, "sigma": sigma[0]},
                                runout_m={"value": r, "sigma": sigma[1]}) for s, (h, r) in values.items()]}


def test_weights_normalise_and_ess_in_range():
    w = normalise(np.array([0.0, -1.0, -np.inf, -3.0]))
    assert w.sum() == pytest.approx(1.0) and w[2] == 0
    assert 0 < ess(w) <= 4
    assert ess(np.full(10, 0.1)) == pytest.approx(10)
    post = calibrate(parse_observations(_file()))
    assert post.weights.sum() == pytest.approx(1.0) and np.all(post.weights >= 0)
    assert all(0 < e <= 120 for e in post.round_ess)


@pytest.mark.slow
def test_tiny_error_concentrates_delta_near_the_truth(tmp_path):
    truth = (21.4, 25.0)
    probe = parse_observations(_file())
    sim, ok = simulate(probe, [truth[0]], [truth[1]])
    assert ok.all()
    values = {s: (sim["h_inf_m"][0, j], sim["runout_m"][0, j]) for j, s in enumerate((15.0, 10.0))}
    data = _file(values, sigma=(2e-5, 2e-3), members=200, rounds=3)
    data["numerical_error"] = {"h_inf_m": 0.0, "runout_m": 0.0}
    post = calibrate(parse_observations(data))
    s = post.summary()["delta_deg"]
    assert s["sd"] < 0.25  # prior sd 0.5
    assert abs(s["mean"] - truth[0]) < max(4 * s["sd"], 0.05)
    write_posterior(tmp_path / "p.zarr", post)
    back = read_posterior(tmp_path / "p.zarr")
    np.testing.assert_allclose(back["weight"], post.weights)
    assert back["attrs"]["ess"] == pytest.approx(post.ess)


@pytest.mark.parametrize("edit, names", [
    (lambda d: d.update(material="sand"), "material"),
    (lambda d: d["experiment"][0]["h_inf_m"].update(sigma=-0.001), "experiment[0].h_inf_m.sigma"),
    (lambda d: [d["experiment"][0].pop(k) for k in ("h_inf_m", "runout_m")], "h_inf_m / runout_m"),
    (lambda d: d["experiment"][1].pop("slope_deg"), "experiment[1].slope_deg"),
    (lambda d: d["experiment"][0]["runout_m"].pop("value"), "experiment[0].runout_m.value"),
    (lambda d: d.pop("experiment"), "experiment"),
    (lambda d: d["experiment"][0].update(h_inf=0.02), "h_inf"),
    (lambda d: d.update(prior={"delta_deg": {"mean": 21.0, "sd": -1.0}}), "prior.delta_deg.sd"),
])
def test_bad_input_names_the_parameter(edit, names):
    data = copy.deepcopy(_file())
    edit(data)
    with pytest.raises(ParameterError, match=r".*".join(map(__import__("re").escape, [names]))):
        parse_observations(data)


def test_cli_bad_file_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('material = "ballotini-100"\n[[experiment]]\nslope_deg = 15.0\nlock_length = 0.1\n'
                   'lock_height = 0.05\nh_inf_m = { value = 0.02, sigma = -1 }\n')
    assert main(["calibrate", str(bad), "--out", str(tmp_path / "p.zarr")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "experiment[0].h_inf_m.sigma" in err
    assert main(["calibrate", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "p.zarr")]) == 2
