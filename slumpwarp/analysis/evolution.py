"""Figures of a slump's evolution and of the theory curves, from reduced data.

Every plot function takes already computed arrays (a `ProfileSeries`, a
`theory_curves.HInfCurve`, `AxisymmetricSweep`, `PowerLawFit`) and returns a matplotlib
Figure (or, for `evolution_animation`, a FuncAnimation on such a Figure); nothing here
solves anything. Figures use the Agg canvas directly (no pyplot state).

    series = ProfileSeries.from_snapshots(result.snapshots, 0)
    profiles_figure([series]).savefig("profiles.png")
    save_animation(evolution_animation(series), "slump.gif")     # pillow writer; .mp4: ffmpeg
"""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import animation, cm
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..core.parameters import ParameterError
from ..theory.constants import PAPER_H_INF_COEFFICIENT, PAPER_T_S
from .figures import styled

log = logging.getLogger(__name__)

DPI = 150
#: the dimensionless velocity: u over the velocity scale (K g cos(theta) h0)^(1/2) (eq. 2.8)
U_LABEL = r"$u\,/\sqrt{K g \cos\theta\, h_0}$"
T_LABEL = r"$t\,/\,(x_0 / \sqrt{K g \cos\theta\, h_0})$"
ANIMATION_FORMATS = (".gif", ".mp4")


def _figure(width: float = 6.0, height: float = 4.5) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# --------------------------------------------------------------------------- reduced data


@dataclass(frozen=True)
class ProfileSeries:
    """Depth and velocity profiles of one member at several times.

    times: shape (time,); x: cell centres, shape (cell,); h, u: shape (time, cell) (NaN
    outside the chute or at times not reached); front, tip: shape (time,). ``units``: the
    axis labels' units, e.g. {"x": "x / x0", "h": "h / h0", "u": U_LABEL, "t": "t"} or SI
    (U_LABEL: u over the velocity scale (K g cos(theta) h0)^(1/2)).
    ``radial``: x is the radius r (eq. 2.21). ``velocity``: False where u holds no data (a
    final deposit, ``from_deposit``): the figures then draw no velocity panel.
    """

    times: np.ndarray
    x: np.ndarray
    h: np.ndarray
    u: np.ndarray
    front: np.ndarray
    tip: np.ndarray
    label: str = ""
    units: dict | None = None
    radial: bool = False
    velocity: bool = True

    @classmethod
    def from_snapshots(cls, snapshots, k: int, scales=None, label: str = "",
                       radial: bool = False) -> "ProfileSeries":
        """Member ``k`` of a `solver.Snapshots`, in SI units when ``scales`` (a `Scales`) is given."""
        length = depth = velocity = time = 1.0
        units = {"x": "r / r0" if radial else "x / x0", "h": "h / h0", "u": U_LABEL, "t": "t"}
        if scales is not None:
            length, depth = float(scales.length), float(scales.depth)
            velocity, time = float(scales.velocity), float(scales.time)
            units = {"x": "r [m]" if radial else "x [m]", "h": "h [m]", "u": "u [m/s]", "t": "t [s]"}
        return cls(times=snapshots.times * time, x=snapshots.x * length, h=snapshots.h[k] * depth,
                   u=snapshots.u[k] * velocity, front=snapshots.front[k] * length,
                   tip=snapshots.tip[k] * length, label=label, units=units, radial=radial)

    @classmethod
    def from_deposit(cls, result, k: int, scales=None, label: str = "",
                     radial: bool = False) -> "ProfileSeries":
        """Member ``k``'s final deposit of a `solver.SolveResult` as a one-time series
        (at t_stop; velocity zero), in SI units when ``scales`` is given."""
        length = depth = time = 1.0
        units = {"x": "r / r0" if radial else "x / x0", "h": "h / h0", "u": U_LABEL, "t": "t"}
        if scales is not None:
            length, depth, time = float(scales.length), float(scales.depth), float(scales.time)
            units = {"x": "r [m]" if radial else "x [m]", "h": "h [m]", "u": "u [m/s]", "t": "t [s]"}
        h = result.deposit[k][None, :] * depth
        return cls(times=np.array([result.t_stop[k] * time]), x=result.x * length, h=h,
                   u=np.where(np.isfinite(h), 0.0, np.nan),
                   front=np.array([result.runout[k] * length]),
                   tip=np.array([result.runout[k] * length]), label=label, units=units, radial=radial,
                   velocity=False)

    @property
    def labels(self) -> dict:
        return self.units or {"x": "x", "h": "h", "u": "u", "t": "t"}

    def x_extent(self) -> float:
        """Largest wetted position over all times (a little margin), for the axes."""
        reach = np.nanmax(np.where(np.isfinite(self.tip), self.tip, np.nan)) if self.tip.size else np.nan
        return float(1.05 * reach) if np.isfinite(reach) and reach > 0 else float(self.x[-1])


# --------------------------------------------------------------------------- profiles


def _time_colours(n: int):
    return cm.viridis(np.linspace(0.0, 0.95, max(n, 1)))


@styled
def profiles_figure(series: ProfileSeries | list[ProfileSeries], title: str | None = None) -> Figure:
    """h(x) (top) and u(x) (bottom) at each snapshot time, one column per series; the
    threshold front marked on the depth axis. Series without velocity data (final deposits,
    ``ProfileSeries.velocity`` False) get the depth panel only: no empty velocity axes."""
    series = [series] if isinstance(series, ProfileSeries) else list(series)
    if not series:
        raise ParameterError("profiles_figure: no series to draw")
    with_u = any(s.velocity for s in series)
    fig = _figure(4.5 * len(series) + 1.0, 6.0 if with_u else 3.6)
    axes = fig.subplots(2 if with_u else 1, len(series), squeeze=False, sharex="col")
    for col, s in enumerate(series):
        ax_h = axes[0, col]
        ax_u = axes[1, col] if with_u else None
        lab = s.labels
        x_max = s.x_extent()
        keep = s.x <= x_max
        fronts = False
        for j, (t, colour) in enumerate(zip(s.times, _time_colours(len(s.times)))):
            label = f"{lab['t']} = {t:.3g}" if s.velocity else f"final deposit ({lab['t']} = {t:.3g})"
            ax_h.plot(s.x[keep], s.h[j, keep], color=colour, lw=1.0, label=label)
            if ax_u is not None and s.velocity:
                ax_u.plot(s.x[keep], s.u[j, keep], color=colour, lw=1.0)
            if np.isfinite(s.front[j]):
                ax_h.axvline(s.front[j], color=colour, lw=0.5, ls=":")
                fronts = True
        ax_h.set_ylabel(lab["h"])
        if ax_u is not None:
            ax_u.set_ylabel(lab["u"])
            ax_u.set_xlabel(lab["x"])
            if not s.velocity:
                ax_u.set_axis_off()
        else:
            ax_h.set_xlabel(lab["x"])
        ax_h.set_title(s.label, fontsize=9)
        handles, _ = ax_h.get_legend_handles_labels()
        if fronts:
            handles.append(Line2D([], [], color="0.3", lw=0.8, ls=":",
                                  label="front (depth threshold), same colour as its time"))
        ax_h.legend(handles=handles, fontsize=7, ncol=2)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


@styled
def front_figure(series: ProfileSeries | list[ProfileSeries], exact=None) -> Figure:
    """Front (threshold) and tip (wetted edge) against time; ``exact``: optional
    (t, x_f) arrays of a reference trajectory (e.g. 1 + 2t - eps^3 t^2/2)."""
    series = [series] if isinstance(series, ProfileSeries) else list(series)
    fig = _figure(6.0, 4.0)
    ax = fig.subplots()
    for s in series:
        line, = ax.plot(s.times, s.front, "o-", ms=3, label=f"{s.label} front".strip())
        ax.plot(s.times, s.tip, "x--", ms=3, color=line.get_color(), label=f"{s.label} tip".strip())
    if exact is not None:
        ax.plot(*exact, "k-", lw=0.8, label="exact front")
    lab = series[0].labels
    ax.set_xlabel(lab["t"])
    ax.set_ylabel(lab["x"])
    ax.legend(fontsize=8)
    return fig


@styled
def evolution_animation(series: ProfileSeries, interval_ms: int = 200) -> animation.FuncAnimation:
    """One frame per snapshot time: h(x) and u(x) with the front; the earlier frames faint."""
    fig = _figure(6.0, 5.0)
    ax_h, ax_u = fig.subplots(2, 1, sharex=True)
    lab = series.labels
    x_max = series.x_extent()
    keep = series.x <= x_max
    x = series.x[keep]
    h_top = np.nanmax(series.h[:, keep]) if np.isfinite(series.h).any() else 1.0
    u_fin = series.u[:, keep][np.isfinite(series.u[:, keep])]
    u_lo, u_hi = (float(u_fin.min()), float(u_fin.max())) if u_fin.size else (0.0, 1.0)
    ax_h.set_xlim(0.0, x_max)
    ax_h.set_ylim(0.0, 1.05 * h_top)
    ax_u.set_ylim(u_lo - 0.05 * (u_hi - u_lo + 1e-12), u_hi + 0.05 * (u_hi - u_lo + 1e-12))
    ax_h.set_ylabel(lab["h"])
    ax_u.set_ylabel(lab["u"])
    ax_u.set_xlabel(lab["x"])
    trail_h = [ax_h.plot([], [], color="0.8", lw=0.6)[0] for _ in series.times]
    line_h, = ax_h.plot([], [], "k-", lw=1.5)
    line_u, = ax_u.plot([], [], "k-", lw=1.5)
    front = ax_h.axvline(0.0, color="tab:red", lw=0.8, ls=":")
    title = ax_h.set_title("", fontsize=9)

    def draw(j):
        for i in range(j):
            trail_h[i].set_data(x, series.h[i, keep])
        line_h.set_data(x, series.h[j, keep])
        line_u.set_data(x, series.u[j, keep])
        f = series.front[j]
        front.set_xdata([f, f] if np.isfinite(f) else [np.nan, np.nan])
        title.set_text(f"{series.label}  {lab['t']} = {series.times[j]:.4g}".strip())
        return [line_h, line_u, front, title, *trail_h]

    return animation.FuncAnimation(fig, draw, frames=len(series.times), interval=interval_ms, blit=False)


def save_animation(anim: animation.FuncAnimation, path: str | Path, fps: int = 5) -> Path:
    """Write ``path``: .gif with the pillow writer, .mp4 with ffmpeg (which must be installed)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ParameterError(f"animation {path}: .mp4 needs ffmpeg, which is not installed; "
                                 "write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ParameterError(f"animation {path}: suffix {path.suffix!r} is unknown; allowed: "
                             + ", ".join(ANIMATION_FORMATS))
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(path), writer=writer, dpi=100)
    log.info("wrote %s", path)
    return path


# --------------------------------------------------------------------------- theory curves


@styled
def h_inf_curve_figure(curve, h_inf_coefficient: float, t_s_coefficient: float,
                       paper=(PAPER_H_INF_COEFFICIENT, PAPER_T_S), others=(), thresholds=(0.01, 0.05, 0.10)) -> Figure:
    """Three panels against eps: h_inf with c eps^2; t_wall_arrest with T_s/eps^2; and the two
    ratios to the asymptotes with the +-1/5/10% bands. ``curve``: a `theory_curves.HInfCurve`;
    ``others``: more curves (other resolutions), drawn thin; ``paper``: the printed
    (1.155, 1.278) (theory/constants.py), dashed."""
    fig = _figure(13.0, 4.2)
    ax_h, ax_t, ax_r = fig.subplots(1, 3)
    e = np.geomspace(min(np.nanmin(c.eps) for c in (curve, *others)),
                     max(np.nanmax(c.eps) for c in (curve, *others)), 200)
    for c in others:
        ax_h.plot(c.eps, c.h_inf, "-", lw=0.7, color="0.6", label=f"{c.cells_per_lock} cells/lock")
        ax_t.plot(c.eps, c.t_wall_arrest, "-", lw=0.7, color="0.6")
    ax_h.plot(curve.eps, curve.h_inf, "k.-", ms=4, label=f"full model ({curve.cells_per_lock} cells/lock)")
    ax_h.plot(e, h_inf_coefficient * e**2, "tab:blue", lw=1.0, label=f"{h_inf_coefficient:.5g} eps^2")
    ax_h.plot(e, paper[0] * e**2, "tab:blue", ls="--", lw=0.8, label=f"paper {paper[0]:g} eps^2")
    ax_h.axhline(1.0, color="0.5", lw=0.5)
    ax_h.set_xscale("log")
    ax_h.set_yscale("log")
    ax_h.set_xlabel(r"$\epsilon$")
    ax_h.set_ylabel(r"$h_\infty / h_0$")
    ax_h.legend(fontsize=7)
    ax_t.plot(curve.eps, curve.t_wall_arrest, "k.-", ms=4, label="full model (wall cell at rest)")
    ax_t.plot(e, t_s_coefficient / e**2, "tab:red", lw=1.0, label=f"{t_s_coefficient:.5g} / eps^2")
    ax_t.plot(e, paper[1] / e**2, "tab:red", ls="--", lw=0.8, label=f"paper {paper[1]:g} / eps^2")
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel(r"$\epsilon$")
    ax_t.set_ylabel("wall arrest time " + T_LABEL)
    ax_t.legend(fontsize=7)
    # members whose wall material never moved (h_inf = 1, no wall arrest time: large eps) say
    # nothing about the asymptotes: left out of the ratios, named in the legend
    moved = np.isfinite(curve.t_wall_arrest) & (curve.h_inf < 1.0)
    still = ", ".join(f"{e:.3g}" for e in curve.eps[~moved])
    ax_r.plot(curve.eps[moved], (curve.h_inf / (h_inf_coefficient * curve.eps**2))[moved], "b.-", ms=4,
              label=r"$h_\infty / (c\,\epsilon^2)$")
    ax_r.plot(curve.eps[moved], (curve.t_wall_arrest * curve.eps**2 / t_s_coefficient)[moved], "r.-", ms=4,
              label=r"$t_{wall}\,\epsilon^2 / T_s$")
    if still:
        ax_r.plot([], [], " ", label=f"left out (never moved): eps = {still}")
    for k, thr in enumerate(thresholds):
        ax_r.axhspan(1 - thr, 1 + thr, color="0.5", alpha=0.12, lw=0, label="+-1/5/10 %" if k == 0 else None)
    ax_r.axhline(1.0, color="k", lw=0.5)
    ax_r.set_xscale("log")
    ax_r.set_xlabel(r"$\epsilon$")
    ax_r.set_ylabel("ratio to the asymptote")
    ax_r.set_ylim(0.6, 1.4)
    for ax in (ax_h, ax_t, ax_r):
        readable_log_ticks(ax.xaxis, *ax.get_xlim())
    for ax in (ax_h, ax_t):
        readable_log_ticks(ax.yaxis, *ax.get_ylim())
    ax_r.legend(fontsize=7)
    return fig


def log_tick_subs(lo: float, hi: float) -> tuple[float, ...]:
    """Mantissas of the labelled ticks of a log axis over [lo, hi]: 1, 2, 3, 5, 7 per decade
    within one decade, 1, 2, 5 up to two, 1 and 3 up to four, decades only beyond (three or
    more labels whatever the range, none colliding)."""
    decades = np.log10(hi / lo) if lo > 0 and hi > lo else 0.0
    if decades <= 1.0:
        return (1.0, 2.0, 3.0, 5.0, 7.0)
    return (1.0, 2.0, 5.0) if decades <= 2.0 else (1.0, 3.0) if decades <= 4.0 else (1.0,)


def readable_log_ticks(axis, lo: float, hi: float) -> None:
    """Labelled major ticks on a log axis whose view is [lo, hi] (``log_tick_subs``), as plain
    numbers (0.2, 0.5, 1, 2; 1e-05 below 1e-3), unlabelled minor ticks: a matplotlib log axis
    over less than a decade otherwise shows one label or none."""
    axis.set_major_locator(LogLocator(base=10, subs=log_tick_subs(lo, hi), numticks=30))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.0e}"))
    axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 1.0, numticks=30))
    axis.set_minor_formatter(NullFormatter())


@styled
def axisymmetric_figure(sweeps, fit=None) -> Figure:
    """h_inf against A (log-log) with the fitted power law, and h_inf A against A. ``sweeps``:
    `theory_curves.AxisymmetricSweep` objects (one per resolution); ``fit``: a `PowerLawFit`."""
    sweeps = list(sweeps)
    fig = _figure(10.0, 4.2)
    ax, ax_c = fig.subplots(1, 2)
    for s in sweeps:
        ax.plot(s.A, s.h_inf, ".-", ms=4, lw=0.8, label=f"{s.cells_per_lock} cells/lock")
        ax_c.plot(s.A, s.h_inf * s.A, ".-", ms=4, lw=0.8, label=f"{s.cells_per_lock} cells/lock")
    if fit is not None:
        a = np.geomspace(fit.A_min, fit.A_max, 50)
        ax.plot(a, fit.prefactor * a**fit.exponent, "k--", lw=1.0,
                label=f"fit {fit.prefactor:.4g} A^({fit.exponent:.4f} +- {fit.exponent_error:.1g})")
    a_all = np.concatenate([s.A for s in sweeps])
    ax.axhline(1.0, color="0.5", lw=0.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("A = K h0 / (r0 tan delta)")
    ax.set_ylabel("h_inf / h0 (on the axis)")
    ax.legend(fontsize=7)
    ax_c.set_xscale("log")
    ax_c.set_xlim(a_all.min(), a_all.max())
    ax_c.set_xlabel("A")
    ax_c.set_ylabel("h_inf A / h0")
    ax_c.legend(fontsize=7)
    return fig
