"""The paper's figures from reduced data. Every plot function takes statistics (the
dataclasses of ``statistics``, ``profiles`` and ``reference``) and returns a
matplotlib Figure; nothing here reads a store or solves anything.

Figures are built on ``matplotlib.figure.Figure`` directly (the Agg canvas, no
pyplot state), so they work headless and in worker processes.

Error bars of Figs. 4 and 5: the marker is the case's median and the bars span
its 5-95% quantiles (in both directions), over the arrested members.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .profiles import DepositProfiles
from .reference import (FullModelCurve, RescaledSolution, h_inf_asymptote, runout_mass_conservation,
                        runout_model)
from .statistics import QUANTITIES, GroupStatistics, RefailureSummary, Summary

log = logging.getLogger(__name__)

FORMATS = ("png", "pdf")
DPI = 150
MATERIAL_STYLE = {  # colour and marker per Table I material
    "ballotini-100": ("tab:blue", "o"),
    "ballotini-350": ("tab:orange", "s"),
    "pvc-140": ("tab:green", "^"),
    "mustard-1500": ("tab:red", "D"),
}
ERROR_BAR = (0.05, 0.95)


def _figure(width: float = 6.0, height: float = 4.5) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path_stem: str | Path, formats=FORMATS) -> list[Path]:
    """Write ``path_stem.png`` and ``path_stem.pdf`` (parents created); return the paths."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = stem.with_name(f"{stem.name}.{fmt}")
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    log.info("wrote %s", ", ".join(str(p) for p in paths))
    return paths


def _style(case: GroupStatistics) -> tuple[str, str]:
    return MATERIAL_STYLE.get(case.material, ("tab:gray", "x"))


def _median_and_bars(stats, transform=lambda v: v):
    lo, mid, hi = (transform(stats.q(p)) for p in (ERROR_BAR[0], 0.5, ERROR_BAR[1]))
    return mid, [[mid - lo], [hi - mid]]


def _plot_cases(ax, summary: Summary, x_name: str, y_name: str, x_transform=lambda v: v) -> int:
    """Median and 5-95% bars of each case with arrested members; one legend entry per material
    (filled: the larger aspect ratio of the store, open: the others)."""
    seen, plotted = set(), 0
    ratios = [c.aspect_ratio for c in summary.cases if c.aspect_ratio is not None]
    a_max = max(ratios) if ratios else None
    for case in summary.cases:
        if case[y_name].count == 0:
            continue
        colour, marker = _style(case)
        x, xerr = _median_and_bars(case[x_name], x_transform)
        y, yerr = _median_and_bars(case[y_name])
        label = case.material if case.material not in seen else None
        seen.add(case.material)
        filled = case.aspect_ratio == a_max
        ax.errorbar([x], [y], xerr=xerr, yerr=yerr, fmt=marker, color=colour, ms=5, capsize=2, lw=0.8,
                    mfc=colour if filled else "white", label=label)
        plotted += 1
    return plotted


def fig4_h_inf(summary: Summary, curve: FullModelCurve | None = None) -> Figure:
    """Fig. 4: h_inf/h0 against eps^2 per case (median, 5-95% bars both ways), the asymptote
    1.155 eps^2 (eq. 2.20) and the full model's curve."""
    fig = _figure()
    ax = fig.add_subplot()
    n = _plot_cases(ax, summary, "eps_arrested", "h_inf_over_h0", x_transform=lambda e: e * e)
    e2_max = max([c["eps_arrested"].max ** 2 for c in summary.cases if c["eps_arrested"].count] + [0.0])
    e2 = np.linspace(0.0, max(1.1 * e2_max, 0.1), 100)
    ax.plot(e2, h_inf_asymptote(np.sqrt(e2)), "k-", lw=1.2, label=r"$1.155\,\epsilon^2$ (2.20)")
    if curve is not None and curve.eps.size:
        ax.plot(curve.eps ** 2, curve.h_inf_over_h0, "k--", lw=1.2,
                label=f"full model ({curve.cells_per_lock} cells/lock)")
    _finish_case_axes(ax, r"$\epsilon^2$", r"$h_\infty / h_0$", summary.ensemble_name, n)
    return fig


def _finish_case_axes(ax, xlabel: str, ylabel: str, ensemble_name: str, n_cases: int) -> None:
    """Labels, origin-anchored limits, title and legend shared by Figs. 4 and 5."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.set_title(f"{ensemble_name}: {n_cases} cases, median and 5-95% of arrested members", fontsize=9)
    ax.legend(fontsize=8)


def fig5_runout(summary: Summary, curve: FullModelCurve | None = None) -> Figure:
    """Fig. 5: runout eps^3/x0 against eps per case, the model 2 + eps^3 and the
    mass-conservation line 2 eps / 1.155."""
    fig = _figure()
    ax = fig.add_subplot()
    n = _plot_cases(ax, summary, "eps_arrested", "runout_eps3")
    e_max = max([c["eps_arrested"].max for c in summary.cases if c["eps_arrested"].count] + [0.0])
    e = np.linspace(0.0, max(1.1 * e_max, 0.3), 100)
    ax.plot(e, runout_model(e), "k-", lw=1.2, label=r"model $2 + \epsilon^3$")
    ax.plot(e, runout_mass_conservation(e), "k:", lw=1.2, label=r"mass conservation $2\epsilon/1.155$")
    if curve is not None and curve.eps.size:
        ax.plot(curve.eps, curve.runout_eps3, "k--", lw=1.0,
                label=f"full model, depth threshold ({curve.cells_per_lock} cells/lock)")
    _finish_case_axes(ax, r"$\epsilon$", r"$x_\infty \epsilon^3 / x_0$", summary.ensemble_name, n)
    return fig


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


def fig2_rescaled(solution: RescaledSolution) -> Figure:
    """Fig. 2: Hh(y, T) and V(y, T) of the rescaled problem up to the arrest (thick last line)."""
    fig = _figure(9.0, 4.0)
    ax_h, ax_v = fig.subplots(1, 2)
    p = solution.profiles
    y_max = 2.5
    keep = p.y <= y_max
    for k, T in enumerate(p.T):
        final = k == len(p.T) - 1
        kw = {"color": "k", "lw": 2.0 if final else 0.9}
        ax_h.plot(p.y[keep], p.H_hat[k, keep], **kw)
        ax_v.plot(p.y[keep], p.V[k, keep], **kw, label=f"T = {T:.3g}" if final else None)
    ax_h.set_xlabel("y = X/T")
    ax_h.set_ylabel(r"$\hat H(y, T)$")
    ax_v.set_xlabel("y = X/T")
    ax_v.set_ylabel(r"$V(y, T) = Q/\hat H$")
    a = solution.arrest
    fig.suptitle(f"rescaled problem: arrest at T_s = {a.T_s:.4g}, h_inf = {a.h_inf_coefficient:.4g} eps^2 "
                 f"(dy = {a.cell_width:g})", fontsize=9)
    ax_v.legend(fontsize=8)
    return fig


def histograms(summary: Summary, quantity: str) -> Figure:
    """Histogram of one quantity per case (a panel per case with data; counts, not densities)."""
    cases = [c for c in summary.cases if c[quantity].histogram is not None]
    n = max(len(cases), 1)
    cols = min(n, 4)
    rows = -(-n // cols)
    fig = _figure(3.0 * cols, 2.4 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    q = QUANTITIES[quantity]
    for ax, case in zip(axes, cases):
        h = case[quantity].histogram
        colour, _ = _style(case)
        ax.stairs(h.counts, h.edges, fill=True, color=colour, alpha=0.7)
        ax.axvline(case[quantity].q(0.5), color="k", lw=0.8)
        ax.set_title(f"{case.case} (n = {case[quantity].count})", fontsize=8)
        ax.set_xlabel(f"{quantity} [{q.units}]", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[len(cases):]:
        ax.set_axis_off()
    fig.suptitle(f"{summary.ensemble_name}: {q.long_name} ({q.members} members; line: median)", fontsize=9)
    return fig


def refailure_probability(refailure: RefailureSummary) -> Figure:
    """Probability of refailure per case (one series per variant), bars one standard error."""
    fig = _figure(max(6.0, 0.5 * len(refailure.groups) + 2.0), 4.5)
    ax = fig.add_subplot()
    cases = list(dict.fromkeys(g.case for g in refailure.groups))
    variants = list(refailure.variants) if refailure.variants is not None else [None]
    width = 0.8 / len(variants)
    for j, variant in enumerate(variants):
        sel = [g for g in refailure.groups if g.variant == variant]
        x = np.array([cases.index(g.case) for g in sel]) + (j - (len(variants) - 1) / 2) * width
        ax.errorbar(x, [g.probability for g in sel], yerr=[g.standard_error for g in sel], fmt="o",
                    capsize=3, label=variant)
    ax.set_xticks(range(len(cases)), cases, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("P(refailure)")
    ax.set_title("Probability of refailure per case (bars: one standard error)")
    if refailure.variants is not None:
        ax.legend(title="variant", fontsize=8)
    return fig
