"""Every figure a store's contents allow: reduce (statistics, profiles, reference curves), then
plot and save. The one place that joins the compute modules to the plot functions."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import xarray as xr

from . import figures, profiles, reference, statistics

log = logging.getLogger(__name__)


@dataclass
class FigureReport:
    """What :func:`write_store_figures` wrote (path stems) and skipped (name: why)."""

    written: list[Path] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    captions: dict[str, str] = field(default_factory=dict)  # figure stem: caption text


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "_", text).strip("_")


def write_store_figures(ds: xr.Dataset, outdir: str | Path, *, summary: statistics.Summary | None = None,
                        full_model: bool = True, profile_groups=None, device: str = "cpu") -> FigureReport:
    """Figs. 4 and 5, the histograms of h_inf and runout, a deposit-profile figure per
    (material, slope) group (Figs. 3 and 6 are two such groups) and, when the store has the
    refailure results, the probability of refailure per case, as PNG and PDF in ``outdir``.

    Skipped, with the reason in the report: everything but the status counts when no member
    arrested; the profiles when the store has no deposits; Figs. 4 and 5 (the lock's theory
    against eps) when a case starts from another state than the lock (Summary.theory_note). ``full_model``: add the full-model
    curve (deterministic solves over the arrested members' eps, eps >= 0.25) with the store's
    numerics (``reference.store_numerics``: its cells per lock and precision), on ``device``
    (cpu, cuda, auto).
    ``profile_groups``: [(stem, [case names])] to plot instead of every (material, slope) group.
    """
    outdir = Path(outdir)
    report = FigureReport()
    summary = summary or statistics.summarize(ds)

    def save(fig, stem):
        figures.save_figure(fig, outdir / stem)
        report.written.append(outdir / stem)

    if summary.all.members_run == 0:
        for name in ("fig4_h_inf", "fig5_runout", "hist_h_inf", "hist_runout", "deposit_profiles",
                     "refailure_probability"):
            report.skipped[name] = "no member has been run"
        return report
    if summary.refailure is not None:
        save(figures.refailure_probability(summary.refailure), "refailure_probability")
    elif summary.refailure_note:
        report.skipped["refailure_probability"] = summary.refailure_note
    if summary.n_arrested == 0:
        for name in ("fig4_h_inf", "fig5_runout", "hist_h_inf", "hist_runout", "deposit_profiles"):
            report.skipped[name] = "no arrested member"
        return report
    if summary.theory_note:  # eq. 2.20 and the full-model curve are the lock's: nothing to compare
        for name in ("fig4_h_inf", "fig5_runout", "full-model curve"):
            report.skipped[name] = summary.theory_note
    curve = None
    if full_model and not summary.theory_note:
        grid = reference.eps_grid_for(summary)
        if grid.size:
            curve = reference.full_model_curve(grid, reference.store_numerics(ds), device=device)
        else:
            report.skipped["full-model curve"] = f"no arrested member with eps >= {reference.EPS_MIN_FULL_MODEL}"
    intervals = statistics.median_intervals(ds)  # Monte Carlo error of each case's medians
    if not summary.theory_note:
        save(figures.fig4_h_inf(summary, curve, intervals), "fig4_h_inf")
        save(figures.fig5_runout(summary, curve, intervals), "fig5_runout")
        for stem in ("fig4_h_inf", "fig5_runout"):
            report.captions[stem] = figures.caption(stem)
    save(figures.histograms(summary, "h_inf"), "hist_h_inf")
    save(figures.histograms(summary, "runout"), "hist_runout")
    if "deposit" not in ds:
        report.skipped["deposit_profiles"] = "the store has no deposits (output.deposit = false)"
        return report
    if profile_groups is None:
        profile_groups = [(f"deposit_profiles_{_slug(m)}_{s:g}deg", names)
                          for m, s, names in profiles.profile_groups(ds)]
    for stem, names in profile_groups:
        prof = profiles.deposit_profiles(ds, names)
        if prof.count.sum() == 0:
            report.skipped[stem] = "no arrested member in these cases"
            continue
        save(figures.deposit_profiles(prof), stem)
    return report


def write_theory_figures(outdir: str | Path, cell_width: float = 0.01) -> FigureReport:
    """Fig. 2 (the rescaled problem), which needs no store."""
    report = FigureReport()
    fig = figures.fig2_rescaled(reference.rescaled_solution(cell_width))
    figures.save_figure(fig, Path(outdir) / "fig2_rescaled")
    report.written.append(Path(outdir) / "fig2_rescaled")
    return report
