"""Model evidence of `slumpwarp calibrate --models` (issue 28 items 2-4; docs/calibration.md,
"Model evidence"): the evidence estimator against an analytic marginal likelihood, model
selection on synthetic data from a clear-cut pair, bitwise reproducibility from the seed,
models that cannot apply refused in one line (exit 2), the multi-model store and its reports,
and the new observables (t_stop_s, t_wall_arrest_s, runout_mass99_m). Coarse grids (8-12 cells
per lock), tens of members: seconds on a CPU."""

import copy
import json
import math

import numpy as np
import pytest
from matplotlib.image import imread

from slumpwarp.calibration import calibrate, parse_observations, read_posterior
from slumpwarp.calibration.evidence import (compare_models, mixture_quantiles, model_probabilities,
                                            predictive_coverage)
from slumpwarp.calibration.models import MODELS, parse_models
from slumpwarp.calibration.sampler import log_evidence, simulate
from slumpwarp.calibration.store import read_model_posteriors
from slumpwarp.calibration.validation import model_selection
from slumpwarp.cli.main import main
from slumpwarp.core.parameters import GRAVITY, MemberParameters, Numerics, ParameterError, earth_pressure_coefficient
from slumpwarp.core.solver import solve

GEOM = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}


def _file(members=40, rounds=2, extra=None):
    e = dict(GEOM, name="slope 15deg", slope_deg=15.0, h_inf_m={"value": 0.026, "sigma": 0.001},
             runout_m={"value": 0.68, "sigma": 0.02})
    e.update(extra or {})
    return {"name": "models", "material": "ballotini-100", "numerics": {"cells_per_lock": 10},
            "sampler": {"members": members, "rounds": rounds, "seed": 5}, "experiment": [e]}


def _toml(path, data):
    lines = [f'name = "{data["name"]}"', f'material = "{data["material"]}"']
    if "models" in data:
        lines.append("models = [" + ", ".join(f'"{m}"' for m in data["models"]) + "]")
    lines += ["[sampler]"] + [f"{k} = {v}" for k, v in data["sampler"].items()]
    lines += ["[numerics]", f"cells_per_lock = {data['numerics']['cells_per_lock']}"]
    for e in data["experiment"]:
        lines.append("[[experiment]]")
        for k, v in e.items():
            if isinstance(v, dict):
                lines.append(f"{k} = {{ value = {v['value']!r}, sigma = {v['sigma']!r} }}")
            elif isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            else:
                lines.append(f"{k} = {v!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------- the estimator


def test_log_evidence_matches_an_analytic_marginal_likelihood():
    """theta ~ N(0, 1) (proposal = prior), L = N(y; theta, s^2): Z = N(y; 0, 1 + s^2). The
    estimate lies within 4 of its own se of the truth, and that se agrees with the sd over
    independent repeats to 30%."""
    y, s, N = 1.3, 0.4, 4000
    truth = -0.5 * math.log(2 * math.pi * (1 + s * s)) - 0.5 * y * y / (1 + s * s)
    est, ses = [], []
    for seed in range(40):
        theta = np.random.default_rng(seed).standard_normal(N)
        logw = -0.5 * math.log(2 * math.pi * s * s) - 0.5 * (y - theta) ** 2 / (s * s)
        z, se = log_evidence(logw)
        est.append(z)
        ses.append(se)
    assert abs(est[0] - truth) < 4 * ses[0]
    assert abs(np.mean(est) - truth) < 4 * np.std(est) / math.sqrt(len(est))
    assert np.std(est, ddof=1) == pytest.approx(np.median(ses), rel=0.3)
    assert log_evidence(np.full(5, -np.inf)) == (-np.inf, np.inf)


def test_model_probabilities_and_mixture_quantiles():
    p, se = model_probabilities([0.0, math.log(3.0), -np.inf], [0.1, 0.1, np.inf])
    np.testing.assert_allclose(p, [0.25, 0.75, 0.0])
    assert se[0] == pytest.approx(math.hypot(0.25 * 0.75 * 0.1, 0.25 * 0.75 * 0.1)) and se[2] == 0
    q = mixture_quantiles(np.array([0.0]), np.array([1.0]), 2.0, (0.5, 0.8413447460685429))
    np.testing.assert_allclose(q, [0.0, 2.0], atol=1e-9)


# --------------------------------------------------------------------------- selection


def test_synthetic_data_select_their_model_in_a_clear_cut_pair():
    """coulomb vs mu_i observing the runout (mu_i's front stops ~30% earlier at the literature
    mu_2): 8 synthetic data sets per model, 40 members x 2 rounds, 8 cells per lock. Each model
    must be selected in at least 7 of 8; a broken evidence (e.g. the prior / proposal ratio
    left out, or the normalisation of one model wrong) fails this."""
    for true in ("coulomb", "mu_i"):
        r = model_selection(true, ("coulomb", "mu_i"), 8, slopes=(15.0,), cells=8, members=40, rounds=2, seed=2)
        assert r.selected.count(true) >= 7, (true, r.selected, r.log_evidence)
        assert np.all(np.isfinite(r.log_evidence_se[:, r.candidates.index(true)]))


def test_evidence_is_bitwise_reproducible_from_the_seed():
    a = model_selection("collapse", ("coulomb", "collapse"), 3, slopes=(15.0,), cells=8, members=30, rounds=2,
                        seed=4)
    b = model_selection("collapse", ("coulomb", "collapse"), 3, slopes=(15.0,), cells=8, members=30, rounds=2,
                        seed=4)
    assert a.log_evidence.tobytes() == b.log_evidence.tobytes()
    assert a.truths.tobytes() == b.truths.tobytes() and a.selected == b.selected
    c = model_selection("collapse", ("coulomb", "collapse"), 3, slopes=(15.0,), cells=8, members=30, rounds=2,
                        seed=5)
    assert c.log_evidence.tobytes() != a.log_evidence.tobytes()


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("models, names", [
    ("coulomb,granite", "'granite' is unknown"),
    ("coulomb,,mu_i", "comma-separated"),
    ("mu_i,mu_i", "twice"),
    ("coulomb,beta", "'beta' cannot apply to experiment[0].runout_m"),
])
def test_models_that_cannot_apply_are_one_line_exit_2(tmp_path, capsys, models, names):
    obs = _toml(tmp_path / "o.toml", _file())
    assert main(["calibrate", str(obs), "--out", str(tmp_path / "p.zarr"), "--models", models]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and names in err[0], err
    assert not (tmp_path / "p.zarr").exists()


def test_models_key_of_the_file_is_checked_too(tmp_path, capsys):
    data = _file()
    data["models"] = ["coulomb", "nope"]
    assert main(["calibrate", str(_toml(tmp_path / "o.toml", data)), "--out", str(tmp_path / "p.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "models: model 'nope' is unknown" in err[0]
    with pytest.raises(ParameterError, match="cannot apply"):
        parse_models("beta", parse_observations(_file()))
    # beta predicts the back-wall deposit: allowed when only h_inf is observed
    only_h = _file()
    del only_h["experiment"][0]["runout_m"]
    assert [m.name for m in parse_models("coulomb,beta", parse_observations(only_h))] == ["coulomb", "beta"]


@pytest.mark.parametrize("edit, names", [
    (lambda e: e.update(t_stop_s={"value": -1.0, "sigma": 0.05}), "experiment[0].t_stop_s.value"),
    (lambda e: e.update(t_wall_arrest_s={"value": 0.5, "sigma": 0.0}), "experiment[0].t_wall_arrest_s.sigma"),
    (lambda e: e.update(runout_mass99_m={"value": 2.0, "sigma": 0.01}), "experiment[0].runout_mass99_m.value"),
])
def test_bad_time_and_mass_observations_name_the_key(edit, names):
    data = copy.deepcopy(_file())
    edit(data["experiment"][0])
    with pytest.raises(ParameterError, match=names.replace("[", r"\[").replace("]", r"\]")):
        parse_observations(data)


def test_prior_of_an_extra_parameter_from_the_file():
    data = _file()
    data["prior"] = {"mu_2_offset_deg": {"mean": 8.0, "sd": 1.0}}
    obs = parse_observations(data)
    mean, sd = MODELS["mu_i"].prior(obs)
    assert mean.tolist() == [21.0, 25.5, 8.0] and sd.tolist() == [0.5, 0.5, 1.0]
    data["prior"] = {"mu_2_offset_deg": {"mean": 8.0, "sd": -1.0}}
    with pytest.raises(ParameterError, match=r"prior\.mu_2_offset_deg\.sd"):
        parse_observations(data)


# --------------------------------------------------------------------------- observables


def test_time_and_mass_observables_are_the_solver_fields_in_si():
    obs = parse_observations(_file())
    delta, phi = np.array([21.0, 21.4]), np.array([25.5, 25.0])
    sim, ok = simulate(obs, delta, phi)
    assert ok.all()
    K = earth_pressure_coefficient(phi, delta, "active", warn=False)
    res = solve(MemberParameters.from_dimensional(np.full(2, 15.0), np.full(2, 0.1), np.full(2, 0.05), delta,
                                                  np.full(2, 1.5), K), Numerics(cells_per_lock=10), "cpu")
    tscale = 0.1 / np.sqrt(K * GRAVITY * np.cos(np.radians(15.0)) * 0.05)
    np.testing.assert_array_equal(sim["t_stop_s"][:, 0], res.t_stop * tscale)
    np.testing.assert_array_equal(sim["t_wall_arrest_s"][:, 0], res.t_wall_arrest * tscale)
    np.testing.assert_array_equal(sim["runout_mass99_m"][:, 0], res.runout_mass99 * 0.1)
    np.testing.assert_array_equal(sim["h_inf_m"][:, 0], res.h_inf * 0.05)


# --------------------------------------------------------------------------- store and reports


@pytest.fixture(scope="module")
def models_store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("models")
    obs = _toml(tmp / "o.toml", _file(extra={"t_stop_s": {"value": 1.05, "sigma": 0.05}}))
    out = tmp / "p.zarr"
    assert main(["calibrate", str(obs), "--out", str(out), "--models", "coulomb,mu_i,collapse"]) == 0
    return out


def test_store_holds_every_model_and_the_root_is_the_selected_one(models_store):
    root = read_posterior(models_store)
    ev = root["attrs"]["model_evidence"]
    assert [m["model"] for m in ev["models"]] == ["coulomb", "mu_i", "collapse"]
    zs = [m["log_evidence"] for m in ev["models"]]
    assert ev["selected"] == ev["models"][int(np.argmax(zs))]["model"] == root["attrs"]["model"]
    assert sum(m["probability"] for m in ev["models"]) == pytest.approx(1.0)
    a, b = ev["models"][0], ev["models"][1]
    assert ev["log_bayes_factor"]["coulomb"]["mu_i"][0] == pytest.approx(a["log_evidence"] - b["log_evidence"])
    assert ev["log_bayes_factor"]["coulomb"]["mu_i"][1] == pytest.approx(
        math.hypot(a["log_evidence_se"], b["log_evidence_se"]))
    per = read_model_posteriors(models_store)
    assert set(per) == {"coulomb", "mu_i", "collapse"}
    assert "mu_2_offset_deg" in per["mu_i"] and "log_collapse_factor" in per["collapse"]
    assert per["collapse"]["t_stop_s"].shape == (40, 1)
    for m in ev["models"]:  # the stored evidence is the stored round's, recomputable from the store
        assert per[m["model"]]["attrs"]["log_evidence"] == pytest.approx(m["log_evidence"])
        assert m["observations"] == 3 and 0 <= m["covered50"] <= m["covered90"] <= 3
    np.testing.assert_array_equal(per[root["attrs"]["model"]]["weight"], root["weight"])


def test_summarize_and_figures_show_the_comparison(models_store, tmp_path, capsys):
    assert main(["summarize", str(models_store)]) == 0
    out = capsys.readouterr().out
    assert "model evidence (equal prior odds" in out and "mu_i" in out and "predictive t_stop_s" in out
    assert main(["figures", str(models_store), "--outdir", str(tmp_path)]) == 0
    side = json.loads((tmp_path / "model_comparison.json").read_text())
    ev = read_posterior(models_store)["attrs"]["model_evidence"]
    assert [m["model"] for m in side["models"]] == ["coulomb", "mu_i", "collapse"]
    assert len(side["cells"]) == 3  # h_inf, runout, t_stop of the one experiment
    cell = side["cells"][2]
    assert cell["observable"] == "t_stop_s" and cell["observed"] == 1.05
    assert cell["models"][1]["quantiles"] == ev["models"][1]["coverage"][2]["quantiles"]
    assert imread(tmp_path / "model_comparison.png").ndim == 3


def test_predictive_coverage_is_the_mixture_pit():
    post = calibrate(parse_observations(_file(members=30, rounds=1)))
    rows = predictive_coverage(post)
    assert [r["observable"] for r in rows] == ["h_inf_m", "runout_m"]
    from scipy.stats import norm
    keep = post.weights > 0
    w = post.weights[keep] / post.weights[keep].sum()
    r = rows[1]
    pit = float(np.sum(w * norm.cdf((0.68 - post.simulated["runout_m"][keep, 0]) / r["sigma_total"])))
    assert r["pit"] == pytest.approx(pit) and r["in90"] == (abs(pit - 0.5) <= 0.45)
    ev = compare_models([post])
    assert ev["selected"] == "coulomb" and ev["models"][0]["probability"] == 1.0
