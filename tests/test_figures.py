"""Figures checked against the statistics: a tiny ensemble run in-process, its figures made,
and the values each figure's sidecar JSON says it plotted (points, both kinds of bars, n)
compared with medians, quantiles and bootstrap intervals computed here from the raw store."""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest
import zarr

from slumpwarp.ensemble import storage
from slumpwarp.analysis import figures, report, statistics
from slumpwarp.core.solver import Status
from slumpwarp.ensemble.runner import run_ensemble

SPEC = """
name = "figures-tiny"
seed = 5
batch_size = 16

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
name = "b100 18deg a=2"
material = "ballotini-100"
members = 16
slope_deg = 18.0
area = { dist = "uniform", low = 0.004, high = 0.008 }
aspect_ratio = 2.0
delta_deg = { dist = "uniform", low = 18.2, high = 21.0 }
chute_length = 3.0

[[case]]
name = "mustard 30deg a=2"
material = "mustard-1500"
members = 8
slope_deg = 30.0
area = 0.006
aspect_ratio = 2.0
delta_deg = 20.0
"""


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    root = tmp_path_factory.mktemp("figures")
    store = root / "tiny.zarr"
    run_ensemble(SPEC, store, device="cpu", workers=0, progress="none")
    ds = storage.open_results(str(store))
    summary = statistics.summarize(ds, quantile_method="exact")
    rep = report.write_store_figures(ds, root / "figs", summary=summary, full_model=False)
    return store, root / "figs", summary, rep


def raw(store):
    g = zarr.open_group(str(store), mode="r")
    a = {k: g[k][:] for k in ("status", "h_inf", "runout", "eps", "case_index", "chute_length")}
    names = [str(s) for s in g["case_name"][:]]
    return a, names


def bootstrap_oracle(x, resamples=statistics.BOOTSTRAP_RESAMPLES, level=statistics.BOOTSTRAP_LEVEL,
                     seed=statistics.BOOTSTRAP_SEED):
    """The percentile bootstrap written out member by member (one resample a draw)."""
    rng = np.random.default_rng(seed)
    med = [np.median(x[rng.integers(0, x.size, size=x.size)]) for _ in range(resamples)]
    a = (1 - level) / 2
    return np.quantile(med, [a, 1 - a])


@pytest.mark.parametrize("stem, y_of", [("fig4_h_inf", lambda a: a["h_inf"]),
                                        ("fig5_runout", lambda a: a["runout"] * a["eps"] ** 3)])
@pytest.mark.slow
def test_case_figure_sidecar_equals_statistics(made, stem, y_of):
    store, figs, summary, rep = made
    a, names = raw(store)
    side = json.loads((figs / f"{stem}.json").read_text())
    x_of = (lambda e: e * e) if stem == "fig4_h_inf" else (lambda e: e)
    arrested = a["status"] == int(Status.ARRESTED)
    y_all = y_of(a)
    drawn = {p["case"]: p for p in side["points"]}
    for c, name in enumerate(names):
        rows = a["case_index"] == c
        ok = rows & arrested & np.isfinite(y_all)
        if not ok.any():
            assert name not in drawn and name in side["not_plotted"]
            continue
        p = drawn[name]
        y, e = y_all[ok], a["eps"][ok]
        assert p["n_arrested"] == ok.sum() and p["n_run"] == np.count_nonzero(rows & (a["status"] >= 0))
        assert p["dominated_by_not_arrested"] == (ok.sum() / p["n_run"] < figures.DOMINATED_BELOW)
        np.testing.assert_allclose(p["y"], np.median(y), rtol=1e-12)
        np.testing.assert_allclose(p["x"], x_of(np.median(e)), rtol=1e-12)
        np.testing.assert_allclose(p["y_spread"], np.percentile(y, [5, 95]), rtol=1e-12)
        np.testing.assert_allclose(p["x_spread"], x_of(np.percentile(e, [5, 95])), rtol=1e-12)
        np.testing.assert_allclose(p["y_mc"], bootstrap_oracle(y), rtol=1e-12)
        np.testing.assert_allclose(p["x_mc"], x_of(bootstrap_oracle(e)), rtol=1e-12)
        assert p["y_mc"][0] <= p["y"] <= p["y_mc"][1]
    # the case design: one case all arrested, one mostly left the chute (open marker), one none
    assert [p["dominated_by_not_arrested"] for p in side["points"]] == [False, True]
    assert side["not_plotted"] == ["mustard 30deg a=2"]
    assert "bootstrap" in side["caption"] and "5-95%" in side["caption"]
    assert rep.captions[stem] == side["caption"]
    img = mpimg.imread(figs / f"{stem}.png")
    assert img.shape[:2] == (round(4.8 * figures.DPI), round(8.5 * figures.DPI))
    assert img[..., :3].std() > 0.05  # not blank


@pytest.mark.slow
def test_title_names_the_cases_not_drawn(made):
    _, _, summary, _ = made
    fig = figures.fig4_h_inf(summary)
    title = fig.axes[0].get_title().replace("\n", " ")
    assert "2 of 3 cases" in title and "mustard 30deg a=2" in title
    labels = fig.axes[0].get_legend_handles_labels()[1] + [t.get_text() for t in fig.axes[0].get_legend().texts]
    assert any("open" in t for t in labels) and any("5-95%" in t for t in labels)


@pytest.mark.slow
def test_histograms_counts_integer_ticks_and_chute_end(made):
    store, figs, summary, _ = made
    a, names = raw(store)
    side = json.loads((figs / "hist_runout.json").read_text())
    for panel in side["panels"]:
        c = names.index(panel["case"])
        ok = (a["case_index"] == c) & (a["status"] == int(Status.ARRESTED)) & np.isfinite(a["runout"])
        assert sum(panel["counts"]) == panel["count"] == ok.sum()
        chute = a["chute_length"][a["case_index"] == c]
        assert panel["chute_length"] == [chute.min(), chute.max()]
    fig = figures.histograms(summary, "runout")
    for ax in fig.axes:
        if not ax.axison:
            continue
        assert ax.get_ylabel() == "members"
        ticks = ax.get_yticks()
        assert np.allclose(ticks, np.round(ticks))
        assert any(line.get_linestyle() == "--" and line.get_xdata()[0] in (1.5, 3.0) for line in ax.lines)
    fig.canvas.draw()  # constrained layout: every title inside the figure
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    for text in [ax.title for ax in fig.axes] + [fig._suptitle]:
        bb = text.get_window_extent(renderer)
        assert bb.x0 >= 0 and bb.x1 <= W and bb.y1 <= H


@pytest.mark.slow
def test_one_style_everywhere(made):
    _, _, summary, _ = made
    fig = figures.fig4_h_inf(summary)
    assert fig.axes[0].xaxis.label.get_fontsize() == figures.STYLE["axes.labelsize"]
    assert fig.axes[0].xaxis._major_tick_kw.get("gridOn", True)


# --------------------------------------------------------------------------- solve --plot, curve --plot


def test_profiles_figure_defines_u_and_explains_the_fronts():
    from slumpwarp.analysis import evolution
    x = np.linspace(0.0, 3.0, 31)
    h = np.vstack([np.clip(1.0 - x / (1 + t), 0, None) for t in (0.0, 1.0)])
    s = evolution.ProfileSeries(times=np.array([0.0, 1.0]), x=x, h=h, u=0.1 * h, front=np.array([1.0, 2.0]),
                                tip=np.array([1.0, 2.0]), label="eps = 0.5",
                                units={"x": "x / x0", "h": "h / h0", "u": evolution.U_LABEL, "t": "t"})
    fig = evolution.profiles_figure(s)
    ax_h, ax_u = fig.axes[0], fig.axes[1]
    assert "K g" in ax_u.get_ylabel() and "h_0" in ax_u.get_ylabel() and "U" not in ax_u.get_ylabel()
    assert any("front" in t.get_text() for t in ax_h.get_legend().texts)


@pytest.mark.slow
def test_curve_figure_drops_the_member_that_never_moved():
    from slumpwarp.analysis import evolution
    from slumpwarp.theory.theory_curves import HInfCurve
    eps = np.array([0.1, 0.2, 0.4, 1.2])
    curve = HInfCurve(eps=eps, h_inf=np.array([1.155 * 0.01, 1.155 * 0.04, 1.2 * 0.16, 1.0]),
                      t_wall_arrest=np.array([1.27 / 0.01, 1.27 / 0.04, 1.3 / 0.16, np.nan]),
                      runout=np.full(4, np.nan), runout_mass99=np.full(4, np.nan),
                      status=("arrested",) * 4, cells_per_lock=20)
    fig = evolution.h_inf_curve_figure(curve, 1.1545, 1.2652)
    ax_h, ax_t, ax_r = fig.axes
    ratio = [line for line in ax_r.lines if line.get_label().startswith("$h")][0]
    assert 1.2 not in ratio.get_xdata() and np.min(ratio.get_ydata()) > 0.9
    assert any("never moved" in t.get_text() and "1.2" in t.get_text() for t in ax_r.get_legend().texts)
    assert "time" in ax_t.get_ylabel() and ax_t.get_xlabel()
    fig.canvas.draw()
    for ax in fig.axes:  # only decade labels: no minor tick labels to collide
        assert not any(t.get_text() for t in ax.get_xticklabels(minor=True))


def test_fig2_labels_every_curve():
    from types import SimpleNamespace
    T = np.array([0.5, 0.8, 1.27])
    y = np.linspace(0, 3, 40)
    prof = SimpleNamespace(T=T, y=y, H_hat=np.ones((3, 40)), V=np.ones((3, 40)))
    arrest = SimpleNamespace(T_s=1.27, h_inf_coefficient=1.155, cell_width=0.05)
    fig = figures.fig2_rescaled(SimpleNamespace(profiles=prof, arrest=arrest))
    texts = [t.get_text() for t in fig.axes[0].get_legend().texts]
    assert len(texts) == 3 and all(f"T = {t:.3g}" in s for t, s in zip(T, texts))


@pytest.mark.slow
def test_figures_command_prints_the_captions(made, tmp_path, capsys):
    import importlib
    store = made[0]
    rc = importlib.import_module("slumpwarp.cli.main").main(
        ["figures", str(store), "--outdir", str(tmp_path), "--no-full-model"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "fig4_h_inf.png, .pdf, .json (plotted values)" in out
    assert out.count("bootstrap interval of the median") == 2  # Figs. 4 and 5
