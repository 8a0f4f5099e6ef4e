"""The paper's figures from reduced data. Every plot function takes statistics (the
dataclasses of ``statistics``, ``profiles`` and ``reference``) and returns a matplotlib
Figure; nothing here reads a store or solves anything.

Figures are built on ``matplotlib.figure.Figure`` directly (the Agg canvas, no pyplot
state), so they work headless and in worker processes. One style for every figure:
``STYLE`` (an rc dict), applied by the ``styled`` decorator to each plot function (and by
``save_figure``); ``evolution`` uses the same.

Figs. 4 and 5 (``CAPTION_CASES``): per case, the marker is the median over the case's
arrested members; two kinds of bars sit on it:

* thin bars, the 5-95% quantiles of the arrested members: the member spread, what the input
  uncertainty (slope, lock size, friction angles) does to h_inf/h0 or the runout; it does not
  shrink with more members;
* thick short bars, the 95% bootstrap interval of the median
  (``statistics.median_intervals``): the Monte Carlo error of the plotted statistic, which
  shrinks as 1/sqrt(n).

Beside each point, n = arrested / members run (``thin_labels`` leaves out a label that would
overlap another label or a marker, measured on the drawn figure; the sidecar holds every n). An open marker marks a case where fewer than
``DOMINATED_BELOW`` of the members run arrested (the others left the chute or reached the time
limit): its median describes the survivors only and is biased (for the runout, towards short
runouts, since the members that left are the long ones). Cases with no arrested member are
not drawn and are named in the title.

``save_figure`` writes ``stem.json`` beside the images with the plotted values (points,
both kinds of bars, n) when the plot function attached them (``fig.sidecar``).
"""

from __future__ import annotations

import functools
import json
import logging
import textwrap
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox
from matplotlib.ticker import MaxNLocator

from ..core.contract import json_safe
from .profiles import DepositProfiles
from ..theory.constants import PAPER_H_INF_COEFFICIENT
from .reference import (FullModelCurve, RescaledSolution, h_inf_asymptote, runout_mass_conservation,
                        runout_model)
from .statistics import (BOOTSTRAP_LEVEL, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, PROBABILITY_LEVEL, QUANTITIES,
                         GroupStatistics, RefailureSummary, Summary)

log = logging.getLogger(__name__)

FORMATS = ("png", "pdf")
DPI = 150
#: The one figure style (rc parameters) of every slumpwarp figure.
STYLE = {
    "font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 7,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 10,
    "axes.grid": True, "grid.alpha": 0.25, "grid.linewidth": 0.5,
    "lines.linewidth": 1.2, "lines.markersize": 5, "errorbar.capsize": 2,
    "legend.frameon": False, "savefig.dpi": DPI, "figure.dpi": 100, "image.cmap": "viridis",
}
MATERIAL_COLOUR = {  # colour per Table I material
    "ballotini-100": "tab:blue",
    "ballotini-350": "tab:orange",
    "pvc-140": "tab:green",
    "mustard-1500": "tab:red",
}
ASPECT_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")  # one per aspect ratio, ascending
ERROR_BAR = (0.05, 0.95)
DOMINATED_BELOW = 0.5  # open marker: arrested / members run below this
#: the legend entry of the n labels (fixed text: the layout must not depend on how many are left out)
N_LEGEND = "n = arrested / members run\n(left out where it would overlap a label\nor a marker; every n in the .json sidecar)"
CAPTION_CASES = ("Marker: median over the arrested members of each case. Thin bars: 5-95% of the "
                 "arrested members (the spread over the input uncertainty). Thick bars: 95% bootstrap "
                 "interval of the median ({resamples} resamples; the Monte Carlo error). n: arrested / "
                 "members run (left out where it would overlap another label or a marker; every n in the .json sidecar). Open marker: fewer than {dominated:.0%} of the members run arrested (the "
                 "rest left the chute or hit the time limit), so the median is of the survivors only.")


def caption(name: str) -> str:
    """The caption text of a figure (printed by ``slumpwarp figures``, quoted in docs/analysis.md)."""
    if name in ("fig4_h_inf", "fig5_runout"):
        return CAPTION_CASES.format(resamples=BOOTSTRAP_RESAMPLES, dominated=DOMINATED_BELOW)
    return ""


def styled(fn):
    """Run a plot function under ``STYLE``."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)
    return wrapper


def _figure(width: float = 6.0, height: float = 4.5) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    fig.sidecar = None
    return fig


def save_figure(fig: Figure, path_stem: str | Path, formats=FORMATS) -> list[Path]:
    """Write ``path_stem.png`` and ``path_stem.pdf`` (parents created), and ``path_stem.json``
    when the figure carries plotted values (``fig.sidecar``); return the image paths."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    with matplotlib.rc_context(STYLE):
        for fmt in formats:
            path = stem.with_name(f"{stem.name}.{fmt}")
            fig.savefig(path, dpi=DPI)
            paths.append(path)
    data = getattr(fig, "sidecar", None)
    if data is not None:
        side = stem.with_name(f"{stem.name}.json")
        side.write_text(json.dumps(json_safe(data), indent=1) + "\n")
        log.info("wrote %s", side)
    log.info("wrote %s", ", ".join(str(p) for p in paths))
    return paths


def _colour(case: GroupStatistics) -> str:
    return MATERIAL_COLOUR.get(case.material, "tab:gray")


def _aspect_markers(summary: Summary) -> dict:
    ratios = sorted({c.aspect_ratio for c in summary.cases if c.aspect_ratio is not None})
    return {a: ASPECT_MARKERS[k % len(ASPECT_MARKERS)] for k, a in enumerate(ratios)}


def _bar(mid, interval, transform):
    lo, hi = (transform(v) for v in interval)
    return [[max(mid - lo, 0.0)], [max(hi - mid, 0.0)]]


def _plot_cases(ax, summary: Summary, x_name: str, y_name: str, intervals: dict | None,
                x_transform=lambda v: v) -> dict:
    """Each case with arrested members: the median, the 5-95% bars (thin, both ways), the
    bootstrap interval of the median (thick) and n; the legend explains every mark. Returns
    the sidecar dict (points and the cases not drawn)."""
    markers = _aspect_markers(summary)
    points, missing, labels = [], [], []
    for case in summary.cases:
        ys, xs = case[y_name], case[x_name]
        n_arr, n_run = ys.count, case.members_run
        if n_arr == 0:
            missing.append(case.case)
            continue
        colour = _colour(case)
        marker = markers.get(case.aspect_ratio, "x")
        dominated = bool(case.arrested_fraction < DOMINATED_BELOW)
        x, y = x_transform(xs.q(0.5)), ys.q(0.5)
        x_spread = [x_transform(xs.q(ERROR_BAR[0])), x_transform(xs.q(ERROR_BAR[1]))]
        y_spread = [ys.q(ERROR_BAR[0]), ys.q(ERROR_BAR[1])]
        ax.errorbar([x], [y], xerr=_bar(x, x_spread, lambda v: v), yerr=_bar(y, y_spread, lambda v: v),
                    fmt="none", ecolor=colour, elinewidth=0.6, capsize=0, alpha=0.6)
        point = {"case": case.case, "material": case.material, "slope_deg": case.slope_deg,
                 "aspect_ratio": case.aspect_ratio, "x": x, "y": y, "x_spread": x_spread, "y_spread": y_spread,
                 "n_arrested": n_arr, "n_run": n_run, "n_members": case.members,
                 "status_counts": dict(case.status_counts), "dominated_by_not_arrested": dominated}
        mc = (intervals or {}).get(case.case)
        if mc is not None:
            x_mc = [x_transform(v) for v in mc[x_name]]
            y_mc = list(mc[y_name])
            ax.errorbar([x], [y], xerr=_bar(x, x_mc, lambda v: v), yerr=_bar(y, y_mc, lambda v: v),
                        fmt="none", ecolor=colour, elinewidth=2.2, capsize=2.5, capthick=1.2)
            point.update(x_mc=x_mc, y_mc=y_mc)
        ax.plot([x], [y], marker, color=colour, mfc="white" if dominated else colour, mew=1.0, ms=5,
                zorder=3)
        label = ax.annotate(f"{n_arr}/{n_run}", (x, y), xytext=(3, 3), textcoords="offset points",
                            fontsize=5, color="0.25", zorder=4)
        label.set_in_layout(False)  # leaving a label out (thin_labels) must not move the axes
        labels.append(label)
        points.append(point)
    return {"points": points, "not_plotted": missing, "markers": markers, "labels": labels}


#: gap [pixels at the figure's dpi] kept between two n labels
LABEL_GAP_PX = 2.0


def thin_labels(fig: Figure, labels: list, marker_pt: float = 5.0) -> list[bool]:
    """Leave out every annotation of ``labels`` that would overlap one kept before it (in
    order), cover another annotated point's marker (``marker_pt`` wide) or stick out of its
    axes, measured on the drawn figure (text extents); returns kept flags. The texts must not
    take part in the layout (``set_in_layout(False)``), so that removing one moves nothing else."""
    if not labels:
        return []
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    half = 0.5 * (marker_pt + 1.0) * fig.dpi / 72.0
    centres = [t.axes.transData.transform(t.xy) for t in labels]
    markers = [Bbox([[x - half, y - half], [x + half, y + half]]) for x, y in centres]
    kept, flags = [], []
    for k, text in enumerate(labels):
        bb = text.get_window_extent(renderer)
        padded = bb.padded(LABEL_GAP_PX / 2)
        ax_bb = text.axes.bbox
        inside = bb.x0 >= ax_bb.x0 and bb.x1 <= ax_bb.x1 and bb.y0 >= ax_bb.y0 and bb.y1 <= ax_bb.y1
        ok = (inside and not any(padded.overlaps(o) for o in kept)
              and not any(bb.overlaps(m) for j, m in enumerate(markers) if j != k))
        if ok:
            kept.append(padded)
        else:
            text.remove()
        flags.append(ok)
    return flags


def _legend_handles(summary: Summary, markers: dict, have_mc: bool) -> list:
    materials = list(dict.fromkeys(c.material for c in summary.cases))
    h = [Line2D([], [], ls="", marker="o", color=MATERIAL_COLOUR.get(m, "tab:gray"), label=m) for m in materials]
    h += [Line2D([], [], ls="", marker=mk, color="0.3", label=f"$h_0/x_0$ = {a:g}") for a, mk in markers.items()]
    h.append(Line2D([], [], ls="", marker="o", color="0.3", mfc="white",
                    label=f"open: < {DOMINATED_BELOW:.0%} of members run arrested"))
    h.append(Line2D([], [], color="0.3", lw=0.6, label=f"{100 * ERROR_BAR[0]:g}-{100 * ERROR_BAR[1]:g}% of "
                                                        "arrested members (spread)"))
    if have_mc:
        h.append(Line2D([], [], color="0.3", lw=2.2,
                        label=f"{100 * BOOTSTRAP_LEVEL:g}% bootstrap CI of the median (MC error)"))
    h.append(Line2D([], [], ls="", marker="$n$", color="0.25", label=N_LEGEND))
    return h


def _finish_case_axes(fig, ax, xlabel: str, ylabel: str, summary: Summary, side: dict, intervals) -> None:
    """Labels, origin-anchored limits, title naming the cases not drawn, and the legend
    (outside the axes, on the right) shared by Figs. 4 and 5."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    n, total = len(side["points"]), len(summary.cases)
    title = f"{summary.ensemble_name}: {n} of {total} cases; median of arrested members"
    if side["not_plotted"]:
        title += " - not drawn (no arrested member): " + ", ".join(side["not_plotted"])
    ax.set_title("\n".join(textwrap.wrap(title, 90)), fontsize=8)
    curves, _ = ax.get_legend_handles_labels()
    handles = curves + _legend_handles(summary, side.pop("markers"), intervals is not None)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=6.5)
    flags = thin_labels(fig, side.pop("labels"))
    for point, shown in zip(side["points"], flags):
        point["n_label_drawn"] = shown
    side["n_labels_left_out"] = flags.count(False)
    if flags.count(False):
        log.info("%s: %d of %d n labels left out (they would overlap); every n is in the sidecar",
                 summary.ensemble_name, flags.count(False), len(flags))


def _case_sidecar(name, summary, side, x_label, y_label, intervals, curve=None) -> dict:
    return {"figure": name, "ensemble_name": summary.ensemble_name, "x": x_label, "y": y_label,
            "full_model": None if curve is None or not curve.eps.size else curve.to_dict(),
            "statistic": "median over the arrested members",
            "spread": {"quantiles": list(ERROR_BAR), "of": "arrested members"},
            "mc_interval": None if intervals is None else
            {"method": "percentile bootstrap of the median", "level": BOOTSTRAP_LEVEL,
             "resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED},
            "dominated_below": DOMINATED_BELOW, "caption": caption(name), **side}


@styled
def fig4_h_inf(summary: Summary, curve: FullModelCurve | None = None, intervals: dict | None = None) -> Figure:
    """Fig. 4: h_inf/h0 against eps^2 per case (see the module docstring for the marks), the
    asymptote 1.155 eps^2 (eq. 2.20) and the full model's curve. ``intervals``: the bootstrap
    intervals of the medians (``statistics.median_intervals``); without them no thick bars."""
    fig = _figure(8.5, 4.8)
    ax = fig.add_subplot()
    e2_max = max([c["eps_arrested"].max ** 2 for c in summary.cases if c["eps_arrested"].count] + [0.0])
    e2 = np.linspace(0.0, max(1.1 * e2_max, 0.1), 100)
    ax.plot(e2, h_inf_asymptote(np.sqrt(e2)), "k-", lw=1.2, label=rf"${PAPER_H_INF_COEFFICIENT:g}\,\epsilon^2$ (2.20)")
    if curve is not None and curve.eps.size:
        ax.plot(curve.eps ** 2, curve.h_inf_over_h0, "k--", lw=1.2,
                label=f"full model ({curve.label})")
    side = _plot_cases(ax, summary, "eps_arrested", "h_inf_over_h0", intervals, x_transform=lambda e: e * e)
    _finish_case_axes(fig, ax, r"$\epsilon^2$ (median $\epsilon$ of the arrested members, squared)",
                      r"$h_\infty / h_0$", summary, side, intervals)
    fig.sidecar = _case_sidecar("fig4_h_inf", summary, side, "eps^2", "h_inf/h0", intervals, curve)
    return fig


@styled
def fig5_runout(summary: Summary, curve: FullModelCurve | None = None, intervals: dict | None = None) -> Figure:
    """Fig. 5: runout eps^3/x0 against eps per case (marks as Fig. 4), the model 2 + eps^3 and
    the mass-conservation line 2 eps / 1.155."""
    fig = _figure(8.5, 4.8)
    ax = fig.add_subplot()
    e_max = max([c["eps_arrested"].max for c in summary.cases if c["eps_arrested"].count] + [0.0])
    e = np.linspace(0.0, max(1.1 * e_max, 0.3), 100)
    ax.plot(e, runout_model(e), "k-", lw=1.2, label=r"model $2 + \epsilon^3$")
    ax.plot(e, runout_mass_conservation(e), "k:", lw=1.2, label=rf"mass conservation $2\epsilon/{PAPER_H_INF_COEFFICIENT:g}$")
    if curve is not None and curve.eps.size:
        ax.plot(curve.eps, curve.runout_eps3, "k--", lw=1.0,
                label=f"full model, depth threshold ({curve.label})")
    side = _plot_cases(ax, summary, "eps_arrested", "runout_eps3", intervals)
    _finish_case_axes(fig, ax, r"$\epsilon$ (median of the arrested members)", r"$x_\infty \epsilon^3 / x_0$",
                      summary, side, intervals)
    fig.sidecar = _case_sidecar("fig5_runout", summary, side, "eps", "runout eps^3/x0", intervals, curve)
    return fig


@styled
def deposit_profiles(profiles: DepositProfiles, title: str | None = None) -> Figure:
    """Figs. 3 and 6: h/h_inf against x/runout, median (line) and 5-95% band per case."""
    fig = _figure()
    ax = fig.add_subplot()
    styles = ("-", "--", "-.", ":")
    for k, name in enumerate(profiles.cases):
        if profiles.count[k] == 0:
            continue
        line, = ax.plot(profiles.xi, profiles.median[k], styles[k % len(styles)], lw=1.4,
                        label=f"$h_0/x_0$ = {profiles.aspect_ratio[k]:g} ({profiles.count[k]} members)")
        ax.fill_between(profiles.xi, profiles.low[k], profiles.high[k], color=line.get_color(), alpha=0.25,
                        lw=0)
    ax.set_xlabel(r"$x / x_\infty$")
    ax.set_ylabel(r"$h / h_\infty$")
    ax.set_xlim(0.0, float(profiles.xi[-1]))
    ax.set_ylim(bottom=0.0)
    lo, hi = profiles.band
    ax.set_title(title or f"{profiles.material[0]} {profiles.slope_deg[0]:g} deg: median, "
                          f"{100 * lo:g}-{100 * hi:g}% band", fontsize=9)
    ax.legend(fontsize=8)
    return fig


@styled
def fig2_rescaled(solution: RescaledSolution) -> Figure:
    """Fig. 2: Hh(y, T) and V(y, T) of the rescaled problem at each stored T up to the arrest
    (colour: T, every curve in the legend; the arrest T_s thick black)."""
    fig = _figure(10.0, 4.0)
    ax_h, ax_v = fig.subplots(1, 2)
    p = solution.profiles
    y_max = 2.5
    keep = p.y <= y_max
    colours = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, max(len(p.T) - 1, 1)))
    for k, T in enumerate(p.T):
        final = k == len(p.T) - 1
        kw = {"color": "k" if final else colours[k], "lw": 2.0 if final else 1.0}
        label = f"T = {T:.3g}" + (" (arrest)" if final else "")
        ax_h.plot(p.y[keep], p.H_hat[k, keep], **kw, label=label)
        ax_v.plot(p.y[keep], p.V[k, keep], **kw)
    ax_h.set_xlabel("y = X / T")
    ax_h.set_ylabel(r"$\hat H(y, T)$")
    ax_v.set_xlabel("y = X / T")
    ax_v.set_ylabel(r"$V(y, T) = Q / \hat H$")
    a = solution.arrest
    fig.suptitle(f"rescaled problem (2.18-2.19): arrest at $T_s$ = {a.T_s:.4g}, "
                 f"$h_\\infty$ = {a.h_inf_coefficient:.4g} $\\epsilon^2$ (dy = {a.cell_width:g})")
    ax_h.legend(title="rescaled time T", ncol=2 if len(p.T) > 6 else 1)
    fig.sidecar = {"figure": "fig2_rescaled", "T": list(p.T), "T_s": a.T_s,
                   "h_inf_coefficient": a.h_inf_coefficient}
    return fig


@styled
def histograms(summary: Summary, quantity: str) -> Figure:
    """Histogram of one quantity per case (a panel per case with data; counts of members, integer
    ticks), the median as a line; for the runout the chute end (where the chute truncates the
    runout: members beyond it left the chute and are not counted) as a dashed red line."""
    cases = [c for c in summary.cases if c[quantity].histogram is not None]
    n = max(len(cases), 1)
    cols = min(n, 4)
    rows = -(-n // cols)
    fig = _figure(3.2 * cols, 2.3 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    q = QUANTITIES[quantity]
    chute = quantity == "runout"
    panels = []
    for ax, case in zip(axes, cases):
        st = case[quantity]
        h = st.histogram
        colour = _colour(case)
        ax.stairs(h.counts, h.edges, fill=True, color=colour, alpha=0.7)
        ax.axvline(st.q(0.5), color="k", lw=0.8)
        panel = {"case": case.case, "edges": h.edges, "counts": h.counts, "median": st.q(0.5),
                 "count": st.count, "members_run": case.members_run}
        if chute and "chute_length" in case.input_ranges:
            lo, hi = case.input_ranges["chute_length"]
            ax.axvline(lo, color="tab:red", ls="--", lw=1.0)
            if hi > lo:
                ax.axvspan(lo, hi, color="tab:red", alpha=0.1, lw=0)
            ax.set_xlim(right=max(hi, h.edges[-1]) * 1.03)
            panel["chute_length"] = [lo, hi]
        ax.set_title(f"{case.case}\n(n = {st.count} of {case.members_run} run)", fontsize=7)
        ax.set_xlabel(f"{quantity} [{q.units}]", fontsize=7)
        ax.set_ylabel("members", fontsize=7)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=4))
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        ax.tick_params(labelsize=6)
        panels.append(panel)
    for ax in axes[len(cases):]:
        ax.set_axis_off()
    handles = [Line2D([], [], color="k", lw=0.8, label="median")]
    if chute:
        handles.append(Line2D([], [], color="tab:red", ls="--", lw=1.0, label="chute end (runout truncated)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles))
    fig.suptitle("\n".join(textwrap.wrap(f"{summary.ensemble_name}: {q.long_name} ({q.members} members)",
                                          40 * cols)))
    fig.sidecar = {"figure": f"hist_{quantity}", "quantity": quantity, "units": q.units, "panels": panels}
    return fig


@styled
def refailure_probability(refailure: RefailureSummary) -> Figure:
    """Refailure per case (one series per variant), in three panels: the probability of
    refailure, bars the 95% Clopper-Pearson interval (``statistics.binomial_interval``: where no
    member refailed the bar still reaches the upper bound 1 - 0.025^(1/n), not zero); the mean
    runout extension [m]; the refailures and surges per member; the last two with bars of
    +- 1.96 standard errors (the ensemble's sampling error). Sidecar: every group's values."""
    fig = _figure(max(6.0, 0.5 * len(refailure.groups) + 2.0), 9.0)
    ax, ax_ext, ax_events = fig.subplots(3, 1, sharex=True)
    cases = list(dict.fromkeys(g.case for g in refailure.groups))
    variants = list(refailure.variants) if refailure.variants is not None else [None]
    width = 0.8 / len(variants)
    groups = []
    for j, variant in enumerate(variants):
        sel = [g for g in refailure.groups if g.variant == variant and g.members > 0]
        x = np.array([cases.index(g.case) for g in sel]) + (j - (len(variants) - 1) / 2) * width
        p = np.array([g.probability for g in sel])
        lo = np.array([g.interval[0] for g in sel])
        hi = np.array([g.interval[1] for g in sel])
        line = ax.errorbar(x, p, yerr=[np.maximum(p - lo, 0.0), np.maximum(hi - p, 0.0)], fmt="o", capsize=3,
                           label=variant)
        color = line[0].get_color()
        ext_mean = np.array([g.extension.mean for g in sel])
        ext_se = np.array([g.extension.mean_standard_error for g in sel])
        ax_ext.errorbar(x, ext_mean, yerr=1.96 * ext_se, fmt="o", capsize=3, color=color)
        for k, (name, marker) in enumerate((("refailures", "o"), ("surges", "s"))):
            mean = np.array([getattr(g, name)[0] for g in sel])
            se = np.array([getattr(g, name)[1] for g in sel])
            ax_events.errorbar(x + (k - 0.5) * 0.3 * width, mean, yerr=1.96 * se, fmt=marker, capsize=3,
                               color=color, mfc="none" if k else color,
                               label=f"{name}" + (f" ({variant})" if variant is not None else ""))
        groups += [{"case": g.case, "variant": g.variant, "members_run": g.members, "refailed": g.refailed,
                    "probability": g.probability, "interval": list(g.interval),
                    "standard_error": g.standard_error, "extension_mean_m": g.extension.mean,
                    "extension_mean_standard_error_m": g.extension.mean_standard_error,
                    "refailures_per_member": list(g.refailures), "surges_per_member": list(g.surges)}
                   for g in sel]
    ax_events.set_xticks(range(len(cases)), cases, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("P(refailure)")
    ax_ext.set_ylabel("mean runout extension [m]")
    ax_events.set_ylabel("events per member")
    level = f"{100 * PROBABILITY_LEVEL:g}%"
    chars = int(14 * fig.get_figwidth())  # a title's line at fontsize 8
    for axis, title in (
            (ax, f"Probability of refailure per case (bars: {level} Clopper-Pearson interval; at P = 0 "
                 "the bar is the upper bound)"),
            (ax_ext, "Runout extension after the front's first arrest (bars: mean ± 1.96 se)"),
            (ax_events, "Refailures (after the front's first arrest, filled) and surges (before it, open) "
                        "per member (bars: mean ± 1.96 se; the counts grow with the grid on rough beds)")):
        axis.set_title("\n".join(textwrap.wrap(title, chars)), fontsize=8)
    if refailure.variants is not None:
        ax.legend(title="variant", fontsize=8)
    ax_events.legend(fontsize=7, ncol=2)
    fig.sidecar = {"figure": "refailure_probability", "interval": {"method": "Clopper-Pearson",
                                                                   "level": PROBABILITY_LEVEL},
                   "event_interval": "mean +- 1.96 standard errors", "groups": groups}
    return fig
