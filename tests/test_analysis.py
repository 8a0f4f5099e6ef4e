"""Analysis of ensemble stores: lazy statistics against NumPy on the same numbers, status
counting, every figure from a tiny store, the CLI, and a dask cluster giving the local answer."""

import json
import math
import shutil

import numpy as np
import pytest
import zarr

from slumpwarp import cli
from slumpwarp.ensemble import storage
from slumpwarp.analysis import figures, profiles, reference, report, statistics
from slumpwarp.core.parameters import GRAVITY
from slumpwarp.ensemble.runner import run_ensemble
from slumpwarp.core.solver import Status

TINY = """
name = "analysis-tiny"
seed = 11
batch_size = 8

[numerics]
cells_per_lock = 20
precision = "float64"

[defaults]
chute_length = 1.5

[[case]]
name = "b100 10deg a=0.5"
material = "ballotini-100"
members = 16
slope_deg = 10.0
area = { dist = "uniform", low = 0.004, high = 0.008 }
aspect_ratio = 0.5

[[case]]
name = "b100 10deg a=2"
material = "ballotini-100"
members = 16
slope_deg = 10.0
area = { dist = "uniform", low = 0.004, high = 0.008 }
aspect_ratio = 2.0

[[case]]
name = "mustard 15deg a=2"
material = "mustard-1500"
members = 16
slope_deg = 15.0
area = { dist = "uniform", low = 0.004, high = 0.008 }
aspect_ratio = 2.0
delta_deg = { dist = "truncnormal", mean = 21.0, std = 1.0, low = 18.0, high = 24.0 }
"""


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("analysis") / "tiny.zarr"
    run_ensemble(TINY, path, device="cpu", workers=0, progress="none")
    return str(path)


@pytest.fixture(scope="module")
def summary(store):
    return statistics.summarize(storage.open_results(store), quantile_method="exact")


def eager(store) -> dict[str, np.ndarray]:
    """Every per-member quantity loaded whole, the NumPy oracle's input."""
    root = zarr.open_group(store, mode="r")
    a = {name: root[name][:] for name in list(storage.INPUTS) + list(storage.RESULTS)}
    arrested = a["status"] == int(Status.ARRESTED)
    tscale = a["lock_length"] / np.sqrt(a["K"] * GRAVITY * np.cos(np.radians(a["slope_deg"])) * a["lock_height"])
    values = {"h_inf": a["h_inf"] * a["lock_height"], "h_inf_over_h0": a["h_inf"],
              "runout": a["runout"] * a["lock_length"], "runout_eps3": a["runout"] * a["eps"] ** 3,
              "t_stop": a["t_stop"] * tscale, "t_bulk_stop": a["t_bulk_stop"] * tscale, "eps": a["eps"],
              "eps_arrested": a["eps"]}
    masks = {name: (arrested if q.members == "arrested" else a["status"] >= 0) & np.isfinite(values[name])
             for name, q in statistics.QUANTITIES.items()}
    return {"inputs": a, "values": values, "masks": masks,
            "first": root["case_first_member"][:], "n": root["case_members"][:]}


def groups(e):
    rows = [slice(int(f), int(f + n)) for f, n in zip(e["first"], e["n"])]
    return rows + [slice(0, int(e["n"].sum()))]


@pytest.mark.slow
def test_statistics_equal_numpy(store, summary):
    e = eager(store)
    assert len(summary.cases) == 3
    for group, rows in zip(list(summary.cases) + [summary.all], groups(e)):
        status = e["inputs"]["status"][rows]
        for s in Status:
            assert group.status_counts[s.name.lower()] == np.count_nonzero(status == s)
        assert sum(group.status_counts.values()) == group.members == rows.stop - rows.start
        for name in statistics.QUANTITIES:
            v = e["values"][name][rows][e["masks"][name][rows]]
            got = group[name]
            assert got.count == v.size
            if v.size == 0:
                continue
            np.testing.assert_allclose(got.mean, v.mean(), rtol=1e-12)
            if v.size > 1:
                np.testing.assert_allclose(got.std, v.std(ddof=1), rtol=1e-9)
            assert (got.min, got.max) == (v.min(), v.max())
            np.testing.assert_allclose([got.q(p) for p in statistics.QUANTILES],
                                       np.percentile(v, 100 * np.array(statistics.QUANTILES)), rtol=1e-12)
            counts, _ = np.histogram(v, bins=got.histogram.edges)
            np.testing.assert_array_equal(got.histogram.counts, counts)
    assert summary.all["h_inf"].count == summary.all.status_counts["arrested"] > 0
    assert summary.all.status_counts["left_chute"] > 0  # the mustard case slides off in part


@pytest.mark.slow
def test_sensitivity_equals_numpy(store, summary):
    e = eager(store)
    for group, rows in zip(list(summary.cases) + [summary.all], groups(e)):
        for target, per in group.sensitivity.items():
            mask = e["masks"][target][rows]
            y = e["values"][target][rows][mask]
            for name, s in per.items():
                x = e["inputs"][name][rows]
                r = np.corrcoef(x[mask], y)[0, 1]
                np.testing.assert_allclose(s.r2, r * r, rtol=1e-8)
                n_bins = int(np.clip(y.size // statistics.SENSITIVITY_MEMBERS_PER_BIN, 2,
                                     statistics.SENSITIVITY_MAX_BINS))
                edges = np.linspace(x.min(), x.max(), n_bins + 1)  # the input's range over all members
                which = np.clip(np.searchsorted(edges, x[mask], side="right") - 1, 0, n_bins - 1)
                sst = np.sum((y - y.mean()) ** 2)
                ssb = sum(np.sum(which == b) * (y[which == b].mean() - y.mean()) ** 2
                          for b in range(n_bins) if np.any(which == b))
                b = len(np.unique(which))
                s1 = (ssb - (b - 1) * (sst - ssb) / (y.size - b)) / sst
                np.testing.assert_allclose(s.S1, max(s1, 0.0), rtol=1e-8, atol=1e-12)
                assert 0.0 <= s.S1 <= 1.0 and 0.0 <= s.r2 <= 1.0
    # lock aspect ratio is fixed per case, so it is no input within a case, but is one overall
    assert "aspect_ratio" not in summary.cases[0].sensitivity["h_inf"]
    assert "aspect_ratio" in summary.all.sensitivity["h_inf"]


@pytest.mark.slow
def test_failed_and_unfinished_members_are_counted(store, tmp_path):
    broken = tmp_path / "broken.zarr"
    shutil.copytree(store, broken)
    root = zarr.open_group(str(broken), mode="r+")
    status = root["status"][:]
    h_inf = root["h_inf"][:]
    status[[0, 1]] = int(Status.FAILED)
    h_inf[[0, 1]] = np.nan
    status[2] = int(Status.LIMIT_REACHED)
    status[8:16] = -1  # batch 1 not run
    h_inf[8:16] = np.nan
    root["status"][:] = status
    root["h_inf"][:] = h_inf
    root["batch_done"][1] = 0
    # a run that had ended this way would have written batch 0's digest over these values
    # (summarize refuses a batch whose content differs from its digest, issue 19)
    rows = storage.batch_slice(root, 0)
    root["batch_digest"][0] = storage.digest(
        {n: root[n][rows] for n in storage.input_names(root) + storage.result_names(root)})
    s = statistics.summarize(storage.open_results(str(broken)))
    c0 = s.cases[0].status_counts
    assert c0["failed"] == 2 and c0["limit_reached"] == 1 and c0["not_run"] == 8
    assert c0["arrested"] == 16 - 11
    assert s.cases[0]["h_inf"].count == 5 and s.cases[0]["eps"].count == 16 - 8
    assert s.all.status_counts["not_run"] == 8
    assert sum(s.all.status_counts.values()) == 48
    # the CLI reports them too, and still makes the figures
    assert cli.main(["summarize", str(broken), "--json"]) == 0


@pytest.mark.slow
def test_every_figure_is_a_nonempty_image(store, summary, tmp_path):
    import matplotlib.image as mpimg
    ds = storage.open_results(store)
    rep = report.write_store_figures(ds, tmp_path, summary=summary)
    names = {p.name for p in rep.written}
    assert {"fig4_h_inf", "fig5_runout", "hist_h_inf", "hist_runout",
            "deposit_profiles_ballotini_100_10deg", "deposit_profiles_mustard_1500_15deg"} <= names
    rep.written += report.write_theory_figures(tmp_path, cell_width=0.05).written
    for stem in rep.written:
        png, pdf = stem.with_suffix(".png"), stem.with_suffix(".pdf")
        assert pdf.stat().st_size > 5_000
        img = mpimg.imread(png)
        assert img.shape[0] > 200 and img.std() > 0.05, stem
    # the plot functions themselves: every axes with data
    curve = reference.full_model_curve([0.3, 0.6])
    prof = profiles.deposit_profiles(ds, ["b100 10deg a=0.5", "b100 10deg a=2"])
    assert np.all(prof.count == 16) and np.allclose(prof.median[:, 0], 1.0)
    for fig in (figures.fig4_h_inf(summary, curve), figures.fig5_runout(summary, curve),
                figures.deposit_profiles(prof), figures.histograms(summary, "h_inf")):
        used = [ax for ax in fig.axes if ax.axison]
        assert used and all(ax.has_data() for ax in used)
    assert np.all(np.isfinite(curve.h_inf_over_h0))


@pytest.mark.slow
def test_summarize_cli_json_and_text(store, capsys):
    assert cli.main(["summarize", store, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["case"] for c in out["cases"]] == ["b100 10deg a=0.5", "b100 10deg a=2", "mustard 15deg a=2"]
    case = out["cases"][2]
    assert case["members"] == 16 and set(case["status_counts"]) >= {"arrested", "left_chute", "failed"}
    # SI under distinct names (issue 19): h_inf is in h0 in the store, h_inf_m in m here
    for name in ("h_inf_m", "runout_m", "eps", "t_stop_s"):
        assert {"mean", "std", "q05", "q25", "q50", "q75", "q95", "count"} <= set(case[name])
    assert out["all"]["h_inf_m"]["units"] == "m" and 0 < out["all"]["h_inf_m"]["q50"] < 0.2
    assert out["units"]["t_stop_s"] == "s" and "h_inf" not in out["all"]
    assert cli.main(["summarize", store]) == 0
    assert "variance of h_inf_m explained" in capsys.readouterr().out
    assert cli.main(["summarize", "/nonexistent.zarr"]) == 2


@pytest.mark.slow
def test_approximate_quantiles_are_close(store, summary):
    approx = statistics.summarize(storage.open_results(store), quantile_method="approximate")
    assert approx.all.quantile_method == "approximate"
    for name in ("h_inf", "runout"):
        exact, got = summary.all[name], approx.all[name]
        spread = exact.max - exact.min
        for p in statistics.QUANTILES:
            assert abs(got.q(p) - exact.q(p)) <= 0.1 * spread


def _same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    else:
        assert a == b


@pytest.mark.slow
def test_summary_through_a_dask_cluster_equals_local(store, summary):
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster):
        remote = statistics.summarize(storage.open_results(store), quantile_method="exact")
    _same(summary.to_dict(), remote.to_dict())
