"""`slumpwarp summarize` and `slumpwarp figures` on a posterior store (docs/calibration.md):
the printed summaries equal weighted statistics computed here from the stored samples and
weights, the figures' sidecars equal those numbers, and the PNGs open. The store is written
directly (synthetic weighted samples, no solver) except in the end-to-end test."""

import json

import numpy as np
import pytest
from matplotlib.image import imread

from slumpwarp.calibration import parse_observations, read_posterior, write_posterior
from slumpwarp.calibration.sampler import Posterior
from slumpwarp.cli.main import main

GEOM = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}
OBS = {15.0: (0.026, 0.68), 10.0: (0.038, 0.41)}


def _obs_file(members=30, rounds=1):
    return {"material": "ballotini-100", "numerics": {"cells_per_lock": 12},
            "sampler": {"members": members, "rounds": rounds, "seed": 3},
            "experiment": [dict(GEOM, name=f"slope {s:g}deg", slope_deg=s, h_inf_m={"value": h, "sigma": 0.001},
                                runout_m={"value": r, "sigma": 0.02}) for s, (h, r) in OBS.items()]}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A posterior store of 300 synthetic weighted members; 10 of them not arrested (NaN
    deposits, weight 0)."""
    obs = parse_observations(_obs_file())
    rng = np.random.default_rng(7)
    n = 300
    delta = rng.normal(21.1, 0.35, n)
    phi = rng.normal(25.4, 0.4, n)
    eps = np.column_stack([0.65 + 0.02 * (delta - 21.1) + rng.normal(0, 0.003, n),
                           0.79 + 0.015 * (delta - 21.1) + rng.normal(0, 0.003, n)])
    w = rng.gamma(2.0, size=n)
    h = np.column_stack([rng.normal(0.0256, 5e-4, n), rng.normal(0.0384, 5e-4, n)])
    r = np.column_stack([rng.normal(0.685, 0.02, n), rng.normal(0.41, 0.007, n)])
    dead = np.arange(10)
    w[dead] = 0.0
    h[dead] = np.nan
    r[dead] = np.nan
    w /= w.sum()
    ll = np.where(w > 0, np.log(np.where(w > 0, w, 1.0)), -np.inf)
    post = Posterior(delta, phi, eps, w, ll, {"h_inf_m": h, "runout_m": r}, [150.0, float(1 / np.sum(w ** 2))],
                     [290, 290], [[21.0, 25.5]], [[[0.25, 0.0], [0.0, 0.25]]], obs)
    path = tmp_path_factory.mktemp("posterior") / "post.zarr"
    write_posterior(path, post)
    return path


def _stats(x, w, qs=(0.05, 0.5, 0.95)):
    """Weighted statistics, computed independently: the finite members with positive weight,
    weights renormalised; population sd; quantile: the midpoint-rule inverse weighted CDF."""
    keep = np.isfinite(x) & (w > 0)
    x, w = x[keep], w[keep] / w[keep].sum()
    mean = float(np.dot(w, x))
    out = {"mean": mean, "sd": float(np.sqrt(np.dot(w, (x - mean) ** 2)))}
    order = np.argsort(x)
    xs, ws = x[order], w[order]
    mid = np.cumsum(ws) - ws / 2
    for q in qs:
        k = np.searchsorted(mid, q)  # linear interpolation between the two bracketing midpoints
        if k == 0:
            v = xs[0]
        elif k == xs.size:
            v = xs[-1]
        else:
            v = xs[k - 1] + (q - mid[k - 1]) / (mid[k] - mid[k - 1]) * (xs[k] - xs[k - 1])
        out[f"q{round(100 * q):02d}"] = float(v)
    return out


def _expected(path):
    d = read_posterior(path)
    w = d["weight"]
    exp = {"delta_deg": _stats(d["delta_deg"], w), "phi_deg": _stats(d["phi_deg"], w)}
    for j, name in enumerate(d["attrs"]["experiments"]):
        exp[f"eps[{name}]"] = _stats(d["eps"][:, j], w)
        for key in ("h_inf_m", "runout_m"):
            exp[f"{key}[{name}]"] = _stats(d[key][:, j], w, (0.05, 0.25, 0.5, 0.75, 0.95))
    return d, exp


def _close(got: dict, want: dict):
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12, abs=1e-14), k


def test_summarize_json_equals_the_weighted_statistics(store, capsys):
    assert main(["summarize", str(store), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    d, exp = _expected(store)
    assert s["kind"] == "slumpwarp-posterior" and s["members"] == 300
    assert s["ess"] == pytest.approx(1 / np.sum(d["weight"] ** 2))
    _close(s["parameters"]["delta_deg"], exp["delta_deg"])
    _close(s["parameters"]["phi_deg"], exp["phi_deg"])
    assert [e["name"] for e in s["experiments"]] == d["attrs"]["experiments"]
    for e, slope in zip(s["experiments"], OBS):
        _close(e["eps"], exp[f"eps[{e['name']}]"])
        for j, key in enumerate(("h_inf_m", "runout_m")):
            q = e["predictive"][key]
            _close(q, exp[f"{key}[{e['name']}]"])
            assert q["n"] == 290
            assert q["observed"] == OBS[slope][j]
    # the store's own summary (written by the sampler's code) agrees
    for name, v in d["attrs"]["summary"].items():
        got = s["parameters"].get(name) or next(e["eps"] for e in s["experiments"] if f"eps[{e['name']}]" == name)
        _close(got, v)


def test_summarize_text_names_every_parameter_and_experiment(store, capsys):
    assert main(["summarize", str(store)]) == 0
    out = capsys.readouterr().out
    _, exp = _expected(store)
    assert "ESS" in out
    for name in ("delta_deg", "phi_deg", "slope 15deg", "slope 10deg", "predictive h_inf_m", "predictive runout_m"):
        assert name in out
    assert f"{exp['delta_deg']['mean']:.5g}" in out


@pytest.mark.slow
def test_figures_sidecars_equal_the_summary_and_pngs_open(store, tmp_path, capsys):
    out = tmp_path / "fig"
    assert main(["figures", str(store), "--outdir", str(out)]) == 0
    d, exp = _expected(store)
    for stem in ("posterior_corner", "posterior_predictive"):
        for ext in ("png", "pdf", "json"):
            assert (out / f"{stem}.{ext}").is_file()
        img = imread(out / f"{stem}.png")
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    corner = json.loads((out / "posterior_corner.json").read_text())
    assert list(corner["variables"]) == ["delta_deg", "phi_deg", "eps[slope 15deg]", "eps[slope 10deg]"]
    w = d["weight"]
    cols = {"delta_deg": d["delta_deg"], "phi_deg": d["phi_deg"],
            "eps[slope 15deg]": d["eps"][:, 0], "eps[slope 10deg]": d["eps"][:, 1]}
    for name, v in corner["variables"].items():
        _close(v, exp[name])
        edges = np.array(v["edges"])
        hist, _ = np.histogram(cols[name], bins=edges, weights=w)
        np.testing.assert_allclose(v["posterior_density"], hist / np.diff(edges), rtol=1e-12)
        assert v["range"][0] < v["q05"] < v["q95"] < v["range"][1]
        prior_mass = np.sum(np.array(v["prior_density"]) * np.diff(edges))
        assert 0.3 < prior_mass <= 1.0 + 1e-12
    assert len(corner["pairs"]) == 6
    for pair in corner["pairs"]:
        p = np.array(pair["probability"])
        h, _, _ = np.histogram2d(cols[pair["x"]], cols[pair["y"]], bins=[pair["x_edges"], pair["y_edges"]], weights=w)
        np.testing.assert_allclose(p, h, rtol=1e-12, atol=1e-15)
        assert pair["contour_levels"][0] >= pair["contour_levels"][1] > 0  # 50% region inside the 90%
    pred = json.loads((out / "posterior_predictive.json").read_text())
    for key in ("h_inf_m", "runout_m"):
        for row, slope in zip(pred["observables"][key], OBS):
            _close(row, exp[f"{key}[{row['experiment']}]"])
            assert row["observed"] == OBS[slope][0 if key == "h_inf_m" else 1]
            assert row["sigma"] == (0.001 if key == "h_inf_m" else 0.02)
            assert row["sigma_total"] >= row["sigma"]


@pytest.mark.slow
def test_end_to_end_calibrate_then_summarize_and_figures(tmp_path, capsys):
    """A real (tiny) calibration: 30 members, 1 round, 12 cells per lock."""
    f = tmp_path / "obs.toml"
    text = 'material = "ballotini-100"\n[numerics]\ncells_per_lock = 12\n[sampler]\nmembers = 30\nrounds = 1\nseed = 3\n'
    for e in _obs_file()["experiment"]:
        text += "[[experiment]]\n" + "".join(
            f"{k} = {{ value = {v['value']}, sigma = {v['sigma']} }}\n" if isinstance(v, dict)
            else f"{k} = {json.dumps(v)}\n" for k, v in e.items())
    f.write_text(text)
    store = tmp_path / "p.zarr"
    assert main(["calibrate", str(f), "--out", str(store), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert main(["summarize", str(store), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    _close(s["parameters"]["delta_deg"], printed["summary"]["delta_deg"])
    assert s["ess"] == pytest.approx(printed["ess"])
    assert main(["figures", str(store), "--outdir", str(tmp_path / "f")]) == 0
    assert imread(tmp_path / "f" / "posterior_corner.png").ndim == 3
