"""What a new user meets on the way from a store to its figures (issue 27, items 9, 10, 11, 13):
the full-model curve at the store's own numerics, with --device; n labels that never overlap
(measured through matplotlib's text extents); no refailure table or figure of zeros for a
store without a bed field; a 0-done store refused; an upper bound where P(refailure) = 0;
no empty velocity panel; readable log ticks; progress of long solves; the README's Python
block a complete script with a __main__ guard."""

import ast
import io
import itertools
import json
import logging
import math
import re
from pathlib import Path

import numpy as np
import pytest
import zarr

from slumpwarp import cli
from slumpwarp.ensemble import storage
from slumpwarp.analysis import evolution, figures, report, statistics
from slumpwarp.ensemble.runner import run_ensemble

ROOT = Path(__file__).resolve().parents[1]

# one case, coarse and float32: a curve at 40 cells/lock float64 would not be this store's
COARSE = """
name = "coarse"
seed = 3
batch_size = 4

[numerics]
cells_per_lock = 8
precision = "float32"

[defaults]
chute_length = 1.5

[[case]]
name = "b100 12deg a=1"
material = "ballotini-100"
members = 4
slope_deg = 12.0
area = { dist = "uniform", low = 0.004, high = 0.006 }
aspect_ratio = 1.0
"""


def crowded_text(n_cases: int = 32) -> str:
    """``n_cases`` cases of one material a quarter degree of slope apart, 2 members each:
    their points sit close together on Figs. 4 and 5, as in the fig4 ensemble."""
    head = ('name = "crowded"\nseed = 9\nbatch_size = 16\n\n[numerics]\ncells_per_lock = 6\n'
            'precision = "float64"\n\n[defaults]\nchute_length = 1.5\nmaterial = "ballotini-100"\nmembers = 2\n'
            'area = 0.005\naspect_ratio = 1.0\n')
    cases = "".join(f'\n[[case]]\nname = "s{k}"\nslope_deg = {8.0 + 0.25 * k:g}\n' for k in range(n_cases))
    return head + cases


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    path = tmp_path_factory.mktemp("coarse") / "coarse.zarr"
    run_ensemble(COARSE, path, device="cpu", workers=0, progress="none")
    return path


@pytest.fixture(scope="module")
def crowded(tmp_path_factory):
    path = tmp_path_factory.mktemp("crowded") / "crowded.zarr"
    run_ensemble(crowded_text(), path, device="cpu", workers=0, progress="none")
    ds = storage.open_results(str(path))
    return path, ds, statistics.summarize(ds, quantile_method="exact")


# --------------------------------------------------------------------------- item 9


@pytest.mark.slow
def test_full_model_curve_uses_the_store_numerics_and_says_so(coarse, tmp_path):
    ds = storage.open_results(str(coarse))
    rep = report.write_store_figures(ds, tmp_path, device="cpu", profile_groups=[])
    assert "full-model curve" not in rep.skipped
    for stem in ("fig4_h_inf", "fig5_runout"):
        side = json.loads((tmp_path / f"{stem}.json").read_text())
        fm = side["full_model"]
        assert fm["cells_per_lock"] == 8 and fm["precision"] == "float32"
        assert fm["numerics_source"] == "store" and fm["numerics"]["cells_per_lock"] == 8
        assert fm["device"] == "cpu" and len(fm["eps"]) == len(fm["h_inf_over_h0"]) > 0
    from slumpwarp.analysis import reference
    curve = reference.full_model_curve(fm["eps"][:2], reference.store_numerics(ds))
    fig = figures.fig4_h_inf(statistics.summarize(ds), curve)
    legend = [t.get_text() for t in fig.axes[0].get_legend().texts]
    assert any("full model" in t and "8 cells/lock" in t and "float32" in t for t in legend), legend


def test_figures_device_option(coarse, tmp_path, capsys, monkeypatch):
    seen = {}

    def spy(ds, outdir, **kwargs):
        seen.update(kwargs)
        return report.FigureReport()

    monkeypatch.setattr(report, "write_store_figures", spy)
    assert cli.main(["figures", str(coarse), "--outdir", str(tmp_path), "--device", "cpu"]) == 0
    assert seen["device"] == "cpu"
    capsys.readouterr()
    assert cli.main(["figures", str(coarse), "--outdir", str(tmp_path), "--device", "gpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--device" in err[0] and "cpu, cuda, auto" in err[0]


# --------------------------------------------------------------------------- item 10: labels


def _overlaps(boxes):
    return [(i, j) for (i, a), (j, b) in itertools.combinations(enumerate(boxes), 2) if a.overlaps(b)]


@pytest.mark.slow
@pytest.mark.parametrize("plot", [figures.fig4_h_inf, figures.fig5_runout])
def test_n_labels_never_overlap_with_32_cases(crowded, plot, tmp_path):
    _, ds, summary = crowded
    assert len(summary.cases) == 32
    fig = plot(summary)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    labels = [t for t in ax.texts if re.fullmatch(r"\d+/\d+", t.get_text())]
    boxes = [t.get_window_extent(renderer) for t in labels]
    assert labels and not _overlaps(boxes)
    for bb in boxes:  # inside the axes
        assert ax.bbox.x0 <= bb.x0 and bb.x1 <= ax.bbox.x1 and ax.bbox.y0 <= bb.y0 and bb.y1 <= ax.bbox.y1
    side = fig.sidecar
    drawn = [p for p in side["points"] if p["n_label_drawn"]]
    assert len(drawn) == len(labels) and side["n_labels_left_out"] == len(side["points"]) - len(labels)
    assert side["n_labels_left_out"] > 0  # 32 close points: some labels had to go
    assert all(p["n_arrested"] >= 0 and p["n_run"] == 2 for p in side["points"])  # every n kept here
    # the saved image (another dpi) keeps them apart too
    figures.save_figure(fig, tmp_path / "f", formats=("png",))
    fig.set_dpi(figures.DPI)
    fig.canvas.draw()
    assert not _overlaps([t.get_window_extent(fig.canvas.get_renderer()) for t in labels])


# --------------------------------------------------------------------------- item 10: refailure


@pytest.mark.slow
def test_store_without_bed_field_has_no_refailure_table_or_figure(coarse, tmp_path, caplog):
    ds = storage.open_results(str(coarse))
    with caplog.at_level(logging.INFO, logger="slumpwarp.analysis.statistics"):
        summary = statistics.summarize(ds)
    assert "refailure_count" in ds and summary.refailure is None and "no bed field" in summary.refailure_note
    assert not statistics.has_bed_field(ds)
    assert any("no bed field" in r.getMessage() for r in caplog.records)
    assert "refailure" not in summary.to_dict()
    from slumpwarp.cli.analysis import format_summary
    text = format_summary(summary)
    assert "P(refail)" not in text and "refailure: not reported" in text
    rep = report.write_store_figures(ds, tmp_path, summary=summary, full_model=False, profile_groups=[])
    assert not (tmp_path / "refailure_probability.png").exists()
    assert "no bed field" in rep.skipped["refailure_probability"]


def test_zero_done_store_is_refused_in_one_line(coarse, tmp_path, capsys):
    import shutil
    empty = tmp_path / "empty.zarr"
    shutil.copytree(coarse, empty)
    root = zarr.open_group(str(empty), mode="r+")
    root["batch_done"][:] = 0  # as a run stopped before its first batch
    assert cli.main(["figures", str(empty), "--outdir", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no finished member" in err[0] and "0 of 4" in err[0]
    assert not list((tmp_path / "figs").glob("*.png"))


def _group(case, members, refailed):
    from slumpwarp.analysis.statistics import QUANTILES, QuantityStatistics, RefailureStatistics, binomial_interval
    p = refailed / members
    ext = QuantityStatistics(0, math.nan, math.nan, math.nan, math.nan, {q: math.nan for q in QUANTILES}, None)
    return RefailureStatistics(case, None, members, refailed, p, math.sqrt(p * (1 - p) / members), ext,
                               binomial_interval(refailed, members))


def test_zero_probability_gets_an_upper_bound():
    from scipy.stats import binomtest
    from slumpwarp.analysis.statistics import RefailureSummary, binomial_interval
    n = 20
    lo, hi = binomial_interval(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12)  # 0.168 for n = 20
    assert hi > 3.0 / n  # two-sided 95%: above the rule of three's one-sided 3/n
    for k in (1, 7, 20):  # the exact interval as scipy computes it
        ci = binomtest(k, n).proportion_ci(0.95, method="exact")
        assert binomial_interval(k, n) == pytest.approx((ci.low, ci.high), rel=1e-9)
    groups = (_group("smooth", n, 0), _group("rough", n, 7))
    fig = figures.refailure_probability(RefailureSummary(groups, _group("all", 2 * n, 7), None))
    side = {g["case"]: g for g in fig.sidecar["groups"]}
    assert side["smooth"]["probability"] == 0 and side["smooth"]["interval"][1] == pytest.approx(hi)
    # the drawn bar of the P = 0 case reaches the bound
    bars = [c for c in fig.axes[0].collections if c.get_segments()]
    tops = sorted(seg[:, 1].max() for c in bars for seg in c.get_segments())
    assert any(t == pytest.approx(hi) for t in tops)
    assert "Clopper-Pearson" in fig.axes[0].get_title()
    assert groups[0].to_dict()["interval"] == [0.0, pytest.approx(hi)]


# --------------------------------------------------------------------------- item 10: solve --plot, curve


def test_solve_plot_without_snapshots_draws_no_empty_panel(tmp_path):
    from slumpwarp.core.parameters import MemberParameters, Numerics
    from slumpwarp.core.solver import solve
    result = solve(MemberParameters.from_eps([0.6, 0.9]), Numerics(cells_per_lock=8), device="cpu")
    series = [evolution.ProfileSeries.from_deposit(result, k, label=f"member {k}") for k in range(2)]
    fig = evolution.profiles_figure(series)
    shown = [ax for ax in fig.axes if ax.axison]
    assert len(shown) == 2 and all(ax.has_data() and ax.lines for ax in shown)
    assert all(ax.get_xlabel() for ax in shown)
    png = tmp_path / "deposit.png"
    assert cli.main(["solve", "--eps", "0.6", "--cells-per-lock", "8", "--device", "cpu", "--plot", str(png)]) == 0
    assert png.stat().st_size > 5_000


@pytest.mark.slow
def test_curve_log_axes_have_readable_tick_labels():
    from slumpwarp.theory.theory_curves import HInfCurve
    eps = np.geomspace(0.2, 1.2, 11)
    curve = HInfCurve(eps=eps, h_inf=np.minimum(1.2 * eps ** 2, 1.0), t_wall_arrest=1.3 / eps ** 2,
                      runout=np.full(11, np.nan), runout_mass99=np.full(11, np.nan), status=("arrested",) * 11,
                      cells_per_lock=20)
    fig = evolution.h_inf_curve_figure(curve, 1.1545, 1.2652)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    log_axes = [(ax, axis) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis) if axis.get_scale() == "log"]
    assert len(log_axes) == 5
    for ax, axis in log_axes:
        lo, hi = sorted(axis.get_view_interval())
        ticks = [(v, t) for v, t in zip(axis.get_majorticklocs(), axis.get_ticklabels())
                 if lo <= v <= hi and t.get_text() and t.get_visible()]
        labels = [t for _, t in ticks]
        assert len(ticks) >= 3 and len(labels) >= 3, (ax.get_ylabel(), [t.get_text() for t in labels])
        assert not _overlaps([t.get_window_extent(renderer) for t in labels])
        assert not any(t.get_text() for t in axis.get_ticklabels(minor=True))
    assert "0.2" in [t.get_text() for t in fig.axes[0].xaxis.get_ticklabels()]


# --------------------------------------------------------------------------- item 11: solve progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _solve_argv():
    return ["solve", "--eps", "0.5", "--cells-per-lock", "10", "--device", "cpu"]


def test_solve_shows_progress_on_a_terminal(monkeypatch, capsys):
    from slumpwarp.cli import solve as solve_cli
    monkeypatch.setattr(solve_cli, "PROGRESS_DELAY_S", 0.0)
    term = _Terminal()
    monkeypatch.setattr("sys.stderr", term)
    assert cli.main(_solve_argv()) == 0
    text = term.getvalue()
    assert "solve: t = " in text and "limit" in text and "arrest expected near" in text and "step" in text


def test_solve_progress_quiet_and_off_a_terminal(monkeypatch, caplog):
    from slumpwarp.cli import solve as solve_cli
    monkeypatch.setattr(solve_cli, "PROGRESS_DELAY_S", 0.0)
    monkeypatch.setattr(solve_cli, "PROGRESS_LOG_INTERVAL_S", 0.0)
    term = _Terminal()
    monkeypatch.setattr("sys.stderr", term)
    assert cli.main([*_solve_argv(), "-q"]) == 0
    assert "solve: t = " not in term.getvalue()
    pipe = io.StringIO()  # not a terminal: nothing without -v, log lines with -v
    monkeypatch.setattr("sys.stderr", pipe)
    with caplog.at_level(logging.INFO, logger="slumpwarp.cli.solve"):
        assert cli.main(_solve_argv()) == 0
        assert not [r for r in caplog.records if "solve: t = " in r.getMessage()]
        assert cli.main([*_solve_argv(), "-v"]) == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "slumpwarp.cli.solve"]
    assert lines and all(re.search(r"solve: t = [\d.e+-]+ \(arrest expected near [\d.]+, limit [\d.]+\), step \d+",
                                   m) for m in lines)
    assert "solve: t = " not in pipe.getvalue()  # no bar off a terminal


def test_progress_state_is_the_solver_clock():
    from slumpwarp.cli.solve import SolveProgress, expected_stop_time
    from slumpwarp.core.parameters import MemberParameters, Numerics
    from slumpwarp.core.solver import SlumpSolver
    solver = SlumpSolver(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=8), "cpu")
    prog = SolveProgress(solver, "none")
    states = []
    solver.run(progress=lambda done, n: states.append(prog.state()))
    ts = [s["t"] for s in states]
    assert ts == sorted(ts) and ts[0] == 0.0 and states[-1]["stopped"] == 1
    assert states[0]["expected"] == pytest.approx(max(2 / 0.125, 1.2652 / 0.25))
    assert 0.5 < states[-1]["t"] / states[0]["expected"] < 2.0  # the estimate is the right scale
    assert math.isnan(expected_stop_time([-0.1])[0])


# --------------------------------------------------------------------------- item 13: README block


def _readme_python_block() -> str:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1
    return blocks[0]


def _guarded(tree: ast.Module) -> tuple[set, set]:
    """(names called at module level outside the guard, names called anywhere)."""
    top, every = set(), set()
    for node in tree.body:
        is_guard = (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
                    and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")
        for sub in ast.walk(node):
            if isinstance(sub, ast.Call):
                name = getattr(sub.func, "id", getattr(sub.func, "attr", None))
                every.add(name)
                if not is_guard and not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    top.add(name)
    return top, every


def test_readme_python_block_is_a_complete_guarded_script():
    block = _readme_python_block()
    tree = ast.parse(block)
    assert 'if __name__ == "__main__":' in block
    top, every = _guarded(tree)
    assert "run_ensemble" in every and "run_ensemble" not in top  # dask spawns: under the guard
    assert "run_slump" in every and "open_results" in every
    # every name it imports resolves
    ns = {}
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            exec(compile(ast.Module([node], []), "README", "exec"), ns)


def test_example_api_script_matches_the_readme_block():
    block = _readme_python_block()
    script = (ROOT / "scripts" / "example_api.py").read_text()
    tree = ast.parse(script)
    top, every = _guarded(tree)
    _, readme_calls = _guarded(ast.parse(block))
    wanted = {n for n in readme_calls if n in {"run_slump", "run_ensemble", "open_results", "to_dataset", "sel",
                                                "from_material"}}
    assert wanted <= every, wanted - every
    assert "run_ensemble" not in top and 'if __name__ == "__main__":' in script
    assert "README" in script  # it says it is the README's example
