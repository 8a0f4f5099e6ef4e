"""Reports of a posterior store (``slumpwarp calibrate``, docs/calibration.md): the weighted
posterior summaries printed by ``slumpwarp summarize`` and the two figures written by
``slumpwarp figures``:

* ``posterior_corner``: delta, phi and eps of each experiment; on the diagonal the weighted
  histogram of the posterior (bars) and the prior's density (grey line); below it, each pair's
  weighted 2-D histogram (shading) with the 50% and 90% highest-density credible contours of
  the posterior (solid; the histogram smoothed by one bin) and of the prior (grey, dashed).
* ``posterior_predictive``: per experiment, the weighted posterior predictive of h_inf and
  runout (the stored simulated observables: median, 25-75% thick bar, 5-95% thin bar) beside
  the observation with its 1-sigma error (black) and with the numerical error added in
  quadrature (grey, the sigma the likelihood uses).

Everything here takes the arrays and attrs of the store as a dict (what
``slumpwarp.calibration.read_posterior`` returns; this layer does not import ``calibration``).
Weighted statistics: the members with a finite value and a positive weight, the weights
renormalised; sd is the weighted population sd; quantiles are the left-continuous inverse of
the weighted CDF by the midpoint rule, as in ``ensemble.distributions.weighted_quantile``. The
prior is drawn from ``PRIOR_DRAWS`` seeded samples of the independent normal priors (eps of
each experiment computed from them with K of eq. 2.11); eps's prior density is a histogram
of those draws.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..core.contract import POSTERIOR_KIND
from ..core.parameters import earth_pressure_coefficient, eps_cubed
from ..ensemble.distributions import weighted_quantile
from ..core.contract import json_safe
from .figures import _figure, save_figure, styled

KIND = POSTERIOR_KIND  # core/contract.py
QUANTILES = (0.05, 0.5, 0.95)
PREDICTIVE_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
CREDIBLE = (0.5, 0.9)  # masses of the 2-D contours
BINS_1D = 30
BINS_2D = 24
PRIOR_DRAWS = 20000
PRIOR_SEED = 0
OBSERVABLES = ("h_inf_m", "runout_m")
LABELS = {"delta_deg": r"$\delta$ [deg]", "phi_deg": r"$\phi$ [deg]", "h_inf_m": r"$h_\infty$ [m]",
          "runout_m": "runout [m]"}


def _finite(x, w):
    good = np.isfinite(x) & (w > 0)
    return x[good], w[good] / w[good].sum()


def weighted_stats(x, w, quantiles=QUANTILES) -> dict:
    """n, weighted mean, sd and quantiles (keys q05, q50, ...) of ``x`` (module docstring)."""
    x, w = _finite(np.asarray(x, dtype=float), np.asarray(w, dtype=float))
    mean = float(np.sum(w * x))
    out = {"n": int(x.size), "mean": mean, "sd": float(np.sqrt(np.sum(w * (x - mean) ** 2)))}
    for q, v in zip(quantiles, weighted_quantile(x, w, quantiles)):
        out[f"q{round(100 * q):02d}"] = float(v)
    return out


def is_posterior(attrs: dict) -> bool:
    return attrs.get("kind") == KIND


def _columns(post: dict) -> dict:
    """Plotted variable name -> posterior samples: delta, phi, eps[EXPERIMENT] per experiment."""
    cols = {"delta_deg": post["delta_deg"], "phi_deg": post["phi_deg"]}
    for j, name in enumerate(post["attrs"]["experiments"]):
        cols[f"eps[{name}]"] = post["eps"][:, j]
    return cols


def prior_samples(attrs: dict, n: int = PRIOR_DRAWS, seed: int = PRIOR_SEED) -> dict:
    """Seeded draws of the prior: delta, phi (independent normals) and eps of each experiment."""
    obs = attrs["observations"]
    rng = np.random.default_rng(seed)
    delta = rng.normal(obs["prior_mean"][0], obs["prior_sd"][0], n)
    phi = rng.normal(obs["prior_mean"][1], obs["prior_sd"][1], n)
    out = {"delta_deg": delta, "phi_deg": phi}
    valid = (delta > 0) & (delta < 90) & (phi > 0) & (phi < 90)
    d, p = np.where(valid, delta, np.nan), np.where(valid, phi, np.nan)
    with np.errstate(invalid="ignore"):
        K = earth_pressure_coefficient(np.where(valid, p, 30.0), np.where(valid, d, 1.0),
                                       obs.get("K_mode", "active"), warn=False)
        for e in obs["experiments"]:
            e3 = eps_cubed(e["lock_length"], e["lock_height"], d, e["slope_deg"], K)
            out[f"eps[{e['name']}]"] = np.where(valid & (e3 > 0), np.cbrt(np.where(e3 > 0, e3, 1.0)), np.nan)
    return out


def posterior_summary(post: dict, store: str | None = None) -> dict:
    """The posterior summaries of a posterior store (one JSON-able dict): ESS, the weighted
    statistics of delta and phi, and per experiment those of eps and of the posterior
    predictive h_inf and runout beside the observation."""
    attrs, w = post["attrs"], np.asarray(post["weight"], dtype=float)
    obs = attrs["observations"]
    out = {"kind": KIND, "store": store, "name": obs.get("name"), "material": obs.get("material"),
           "members": int(w.size), "ess": float(1.0 / np.sum(w ** 2)),
           "round_ess": list(attrs.get("round_ess", [])),
           "prior": {k: {"mean": obs["prior_mean"][i], "sd": obs["prior_sd"][i]}
                     for i, k in enumerate(("delta_deg", "phi_deg"))},
           "statistics": "weighted over the members with a finite value (weights renormalised); sd: "
                         "weighted population sd; quantiles: midpoint-rule weighted CDF",
           "units": {"delta_deg": "degree", "phi_deg": "degree", "eps": "1", "h_inf_m": "m", "runout_m": "m"}}
    out["parameters"] = {k: weighted_stats(post[k], w) for k in ("delta_deg", "phi_deg")}
    out["correlation_delta_phi"] = _finite_pair(post["delta_deg"], post["phi_deg"], w)[0]
    exps = []
    for j, e in enumerate(obs["experiments"]):
        pred = {}
        observed_extra = [k for k in e["observed"] if k not in OBSERVABLES and k in post]
        for key in (*OBSERVABLES, *observed_extra):
            s = weighted_stats(post[key][:, j], w, PREDICTIVE_QUANTILES)
            o = e["observed"].get(key)
            if o is not None:
                r = obs.get("numerical_error", {}).get(key, 0.0)
                s.update(observed=o["value"], sigma=o["sigma"],
                         sigma_total=float(np.hypot(o["sigma"], r * o["value"])))
            pred[key] = s
        exps.append({"name": e["name"], "slope_deg": e["slope_deg"], "lock_length": e["lock_length"],
                     "lock_height": e["lock_height"], "eps": weighted_stats(post["eps"][:, j], w),
                     "predictive": pred})
    out["experiments"] = exps
    if attrs.get("model"):
        out["model"] = attrs["model"]
    if attrs.get("model_evidence"):
        out["model_evidence"] = attrs["model_evidence"]
    return out


def _finite_pair(x, y, w):
    """Weighted correlation of x and y over the members where both are finite; (corr, n)."""
    x, y, w = (np.asarray(a, dtype=float) for a in (x, y, w))
    good = np.isfinite(x) & np.isfinite(y) & (w > 0)
    x, y, w = x[good], y[good], w[good] / w[good].sum()
    mx, my = np.sum(w * x), np.sum(w * y)
    cov = np.sum(w * (x - mx) * (y - my))
    return float(cov / np.sqrt(np.sum(w * (x - mx) ** 2) * np.sum(w * (y - my) ** 2))), int(x.size)


def summary_json(s: dict) -> str:
    """:func:`posterior_summary` as one JSON object (non-finite numbers as null)."""
    return json.dumps(json_safe(s))


def format_posterior_summary(s: dict) -> str:
    """Plain-text table of :func:`posterior_summary`."""
    lines = [f"posterior {s['name']!r} ({s['material']}): {s['members']} weighted members, ESS {s['ess']:.0f} "
             f"(per round " + ", ".join(f"{e:.0f}" for e in s["round_ess"]) + ")",
             f"  {'':<28} {'mean':>10} {'sd':>10} {'5%':>10} {'50%':>10} {'95%':>10}   prior"]

    def row(name, q, prior=""):
        return (f"  {name:<28} {q['mean']:10.5g} {q['sd']:10.3g} {q['q05']:10.5g} {q['q50']:10.5g} "
                f"{q['q95']:10.5g}   {prior}").rstrip()
    for k, q in s["parameters"].items():
        pr = s["prior"][k]
        lines.append(row(k, q, f"{pr['mean']:g} +- {pr['sd']:g}"))
    lines.append(f"  correlation(delta, phi) {s['correlation_delta_phi']:+.3f}")
    for e in s["experiments"]:
        lines.append(f"\nexperiment {e['name']!r}: slope {e['slope_deg']:g} deg, lock {e['lock_length']:g} m x "
                     f"{e['lock_height']:g} m")
        lines.append(row("eps", e["eps"]))
        for key, q in e["predictive"].items():
            obs = (f"observed {q['observed']:.4g} +- {q['sigma']:.2g} (with numerical error +- "
                   f"{q['sigma_total']:.2g})" if "observed" in q else "not observed")
            lines.append(row(f"predictive {key}", q, obs))
    lines.append("\ndelta_deg, phi_deg in degrees, h_inf_m, runout_m in m; weighted statistics of the last "
                 "round's sample; predictive: the members' simulated deposits.")
    text = "\n".join(lines) + "\n"
    ev = s.get("model_evidence")
    if ev and len(ev.get("models", [])) > 1:
        text += f"\nthe posterior above is model {s.get('model')!r}'s; " + format_model_evidence(ev)
    return text


# --------------------------------------------------------------------------- figures


def _range(x, w, prior):
    """Axis range: the posterior's 0.1-99.9%, padded 15%, widened towards the prior's 5-95%
    but to at most 4 times the posterior's span."""
    lo, hi = weighted_quantile(*_finite(x, w), [0.001, 0.999])
    span = max(hi - lo, 1e-12)
    lo, hi = lo - 0.15 * span, hi + 0.15 * span
    pf = prior[np.isfinite(prior)]
    if pf.size:
        plo, phi_ = np.quantile(pf, [0.05, 0.95])
        mid, half = 0.5 * (lo + hi), 2.0 * (hi - lo)
        lo, hi = max(min(lo, plo), mid - half), min(max(hi, phi_), mid + half)
    return float(lo), float(hi)


def _hist2d(x, y, w, ex, ey):
    good = np.isfinite(x) & np.isfinite(y) & (w > 0)
    h, _, _ = np.histogram2d(x[good], y[good], bins=[ex, ey], weights=w[good])
    return h / max(w[good].sum(), 1e-300)  # probability per bin (mass outside the range left out)


def _smooth(h):
    from scipy.ndimage import gaussian_filter
    return gaussian_filter(h, 1.0, mode="constant")


def _hpd_levels(h, masses=CREDIBLE):
    """Density thresholds whose superlevel sets hold ``masses`` of ``h`` (highest density)."""
    flat = np.sort(h.ravel())[::-1]
    if flat.sum() <= 0:
        return [float("nan")] * len(masses)
    c = np.cumsum(flat) / flat.sum()
    return [float(flat[min(np.searchsorted(c, m), flat.size - 1)]) for m in masses]


def _contour(ax, h, ex, ey, levels, **kw):
    cx, cy = 0.5 * (ex[1:] + ex[:-1]), 0.5 * (ey[1:] + ey[:-1])
    lv = sorted(v for v in set(levels) if np.isfinite(v) and v > 0)
    if len(lv) and h.max() > lv[0]:
        ax.contour(cx, cy, h.T, levels=lv + ([h.max() * 1.0001] if lv[-1] < h.max() else []), **kw)


@styled
def posterior_corner(post: dict) -> Figure:
    """The corner plot (module docstring); ``fig.sidecar``: per variable the weighted statistics,
    range, 1-D histogram (density) and the prior's density; per pair the 2-D histogram
    (probability per bin) and the contour levels."""
    attrs, w = post["attrs"], np.asarray(post["weight"], dtype=float)
    cols, prior = _columns(post), prior_samples(attrs)
    names = list(cols)
    n = len(names)
    fig = _figure(1.9 * n + 0.6, 1.9 * n + 0.4)
    axes = fig.subplots(n, n, squeeze=False)
    ranges = {k: _range(cols[k], w, prior[k]) for k in names}
    edges = {k: np.linspace(*ranges[k], BINS_1D + 1) for k in names}
    edges2 = {k: np.linspace(*ranges[k], BINS_2D + 1) for k in names}
    side = {"figure": "posterior_corner", "name": attrs["observations"].get("name"),
            "ess": float(1.0 / np.sum(w ** 2)), "members": int(w.size), "credible_masses": list(CREDIBLE),
            "prior": {"draws": PRIOR_DRAWS, "seed": PRIOR_SEED, "delta_phi": "independent normals",
                      "mean": attrs["observations"]["prior_mean"], "sd": attrs["observations"]["prior_sd"]},
            "contours": "highest-density regions of the 2-D histogram smoothed by a Gaussian of one bin",
            "variables": {}, "pairs": []}
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axes[i, j]
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                x, ww = _finite(np.asarray(cols[xj], float), w)
                dens, _ = np.histogram(x, bins=edges[xj], weights=ww, density=False)
                width = np.diff(edges[xj])
                dens = dens / width  # density of the whole posterior (mass outside the range left out)
                pf = prior[xj][np.isfinite(prior[xj])]
                pdens, _ = np.histogram(pf, bins=edges[xj])
                pdens = pdens / (max(pf.size, 1) * width)
                ax.stairs(dens, edges[xj], fill=True, color="tab:blue", alpha=0.45, label="posterior")
                ax.stairs(dens, edges[xj], color="tab:blue", lw=0.8)
                ax.stairs(pdens, edges[xj], color="0.45", lw=1.0, label="prior")
                st = weighted_stats(cols[xj], w)
                for q in ("q05", "q50", "q95"):
                    ax.axvline(st[q], color="tab:blue", lw=0.8 if q == "q50" else 0.6,
                               ls="-" if q == "q50" else ":")
                ax.set_title(f"{_label(xj)}\n{st['q50']:.4g} [{st['q05']:.4g}, {st['q95']:.4g}]", fontsize=7)
                ax.set_yticks([])
                ax.set_xlim(ranges[xj])
                side["variables"][xj] = {**st, "range": list(ranges[xj]), "edges": edges[xj],
                                         "posterior_density": dens, "prior_density": pdens}
            else:
                x, y = np.asarray(cols[xj], float), np.asarray(cols[yi], float)
                h = _hist2d(x, y, w, edges2[xj], edges2[yi])
                ax.pcolormesh(edges2[xj], edges2[yi], h.T, cmap="Blues", shading="flat")
                hs = _smooth(h)
                levels = _hpd_levels(hs)
                _contour(ax, hs, edges2[xj], edges2[yi], levels, colors="tab:blue", linewidths=0.9)
                hp = _smooth(_hist2d(prior[xj], prior[yi], np.ones(prior[xj].size), edges2[xj], edges2[yi]))
                plevels = _hpd_levels(hp)
                _contour(ax, hp, edges2[xj], edges2[yi], plevels, colors="0.45", linewidths=0.8,
                         linestyles="--")
                ax.set_xlim(ranges[xj])
                ax.set_ylim(ranges[yi])
                side["pairs"].append({"x": xj, "y": yi, "x_edges": edges2[xj], "y_edges": edges2[yi],
                                      "probability": h, "contour_levels": levels,
                                      "prior_contour_levels": plevels})
            if i == n - 1:
                ax.set_xlabel(_label(xj))
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(_label(yi))
            elif j > 0 or i == 0:
                ax.tick_params(labelleft=False)
            ax.tick_params(labelsize=6)
            ax.xaxis.set_major_locator(_locator())
            if i != j:
                ax.yaxis.set_major_locator(_locator())
    handles = [Line2D([], [], color="tab:blue", lw=4, alpha=0.45, label="posterior (weighted histogram)"),
               Line2D([], [], color="tab:blue", lw=0.9,
                      label=f"posterior {', '.join(f'{m:.0%}' for m in CREDIBLE)} credible regions"),
               Line2D([], [], color="0.45", lw=1.0, ls="--", label="prior (same regions; line: density)"),
               Line2D([], [], color="tab:blue", lw=0.6, ls=":", label="5%, 50%, 95%")]
    fig.legend(handles=handles, loc="upper right", bbox_to_anchor=(0.99, 0.9), fontsize=7)
    fig.suptitle(f"{attrs['observations'].get('name')}: posterior of delta, phi and eps "
                 f"({w.size} members, ESS {side['ess']:.0f})")
    fig.sidecar = side
    return fig


def _locator():
    from matplotlib.ticker import MaxNLocator
    return MaxNLocator(3)


def _label(name: str) -> str:
    if name.startswith("eps["):
        return r"$\epsilon$ " + name[3:]
    return LABELS.get(name, name)


@styled
def posterior_predictive(post: dict) -> Figure:
    """Posterior predictive of h_inf and runout per experiment against the observations
    (module docstring); ``fig.sidecar``: the plotted statistics and observations."""
    s = posterior_summary(post)
    exps = s["experiments"]
    fig = _figure(max(2.3 * len(exps) + 0.8, 5.0), 5.2)
    axes = fig.subplots(len(OBSERVABLES), len(exps), squeeze=False)
    side = {"figure": "posterior_predictive", "name": s["name"], "ess": s["ess"],
            "quantiles": list(PREDICTIVE_QUANTILES), "units": "m", "experiments": [e["name"] for e in exps],
            "observables": {}}
    for r, key in enumerate(OBSERVABLES):
        rows = []
        for k, e in enumerate(exps):
            ax, q = axes[r, k], e["predictive"][key]
            ax.errorbar([0], [q["q50"]], yerr=[[q["q50"] - q["q05"]], [q["q95"] - q["q50"]]],
                        fmt="none", ecolor="tab:blue", elinewidth=0.8, capsize=0)
            ax.errorbar([0], [q["q50"]], yerr=[[q["q50"] - q["q25"]], [q["q75"] - q["q50"]]],
                        fmt="o", color="tab:blue", elinewidth=3.0, capsize=0, ms=4)
            if "observed" in q:
                ax.errorbar([1], [q["observed"]], yerr=[q["sigma_total"]], fmt="none", ecolor="0.6",
                            elinewidth=0.8, capsize=3)
                ax.errorbar([1], [q["observed"]], yerr=[q["sigma"]], fmt="s", color="k", ms=4,
                            elinewidth=1.0, capsize=2)
            ax.set_xticks([0, 1], ["predictive", "observed"], fontsize=7)
            ax.set_xlim(-0.6, 1.6)
            if r == 0:
                ax.set_title(e["name"])
            if k == 0:
                ax.set_ylabel(LABELS[key])
            rows.append({"experiment": e["name"], **q})
        side["observables"][key] = rows
    handles = [Line2D([], [], ls="", marker="o", color="tab:blue", label="posterior predictive: median"),
               Line2D([], [], color="tab:blue", lw=3.0, label="25-75%"),
               Line2D([], [], color="tab:blue", lw=0.8, label="5-95%"),
               Line2D([], [], ls="", marker="s", color="k", label="observed +- 1 sigma"),
               Line2D([], [], color="0.6", lw=0.8, label="+- sigma with numerical error")]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=6.5)
    fig.suptitle(f"{s['name']}: posterior predictive vs observations (ESS {s['ess']:.0f})")
    fig.sidecar = side
    return fig


MODEL_LABELS = {"h_inf_m": r"$h_\infty$ [m]", "runout_m": "runout [m]", "runout_mass99_m": "99%-mass runout [m]",
                "t_wall_arrest_s": "wall arrest time [s]", "t_stop_s": "stop time [s]"}


@styled
def model_comparison(post: dict) -> Figure:
    """Each model's posterior predictive of each observation (the root attr ``model_evidence``
    of ``calibrate --models``: the mixture of N(y_sim, sigma_total^2) over the weighted
    members, a new measurement's distribution; median, 25-75% thick, 5-95% thin) beside the
    observation (black line, grey band: +- sigma_total); the x labels give each model's
    posterior probability under equal prior odds. ``fig.sidecar``: the plotted numbers."""
    ev = post["attrs"]["model_evidence"]
    models = ev["models"]
    cells = [(r["experiment"], r["observable"]) for r in models[0]["coverage"]]
    exps = list(dict.fromkeys(e for e, _ in cells))
    keys = list(dict.fromkeys(k for _, k in cells))
    fig = _figure(max(2.0 + 0.45 * len(models), 2.4) * len(exps) + 0.8, 2.3 * len(keys) + 1.4)
    axes = fig.subplots(len(keys), len(exps), squeeze=False)
    colors = [f"C{i}" for i in range(len(models))]
    side = {"figure": "model_comparison", "selected": ev.get("selected"), "estimator": ev.get("estimator"),
            "quantiles": ev.get("predictive_quantiles"), "models": [], "cells": []}
    for m in models:
        side["models"].append({k: m[k] for k in ("model", "label", "log_evidence", "log_evidence_se",
                                                 "probability", "probability_se", "covered50", "covered90",
                                                 "observations")})
    for r, key in enumerate(keys):
        for c, exp in enumerate(exps):
            ax = axes[r, c]
            rows = [next((row for row in m["coverage"] if row["experiment"] == exp and row["observable"] == key),
                         None) for m in models]
            if rows[0] is None:
                ax.set_visible(False)
                continue
            obs_v, s = rows[0]["observed"], rows[0]["sigma_total"]
            ax.axhspan(obs_v - s, obs_v + s, color="0.88", lw=0)
            ax.axhline(obs_v, color="k", lw=1.0)
            cell = {"experiment": exp, "observable": key, "observed": obs_v, "sigma_total": s, "models": []}
            for i, (m, row) in enumerate(zip(models, rows)):
                q = [np.nan if v is None else v for v in row["quantiles"]]
                ax.plot([i, i], [q[0], q[4]], color=colors[i], lw=0.9)
                ax.plot([i, i], [q[1], q[3]], color=colors[i], lw=3.5)
                ax.plot([i], [q[2]], "o", color=colors[i], ms=4, mfc="white")
                cell["models"].append({"model": m["model"], "quantiles": row["quantiles"], "pit": row["pit"],
                                       "in50": row["in50"], "in90": row["in90"]})
            side["cells"].append(cell)
            p_txt = ["?" if m["probability"] is None else f"{m['probability']:.2f}" for m in models]
            ax.set_xticks(range(len(models)), [f"{m['model']}\n{p}" for m, p in zip(models, p_txt)],
                          fontsize=6.5, rotation=0)
            ax.set_xlim(-0.6, len(models) - 0.4)
            ax.yaxis.set_major_locator(_locator())
            if r == 0:
                ax.set_title(exp)
            if c == 0:
                ax.set_ylabel(MODEL_LABELS.get(key, key))
    handles = [Line2D([], [], color="k", lw=1.0, label="observed"),
               Line2D([], [], color="0.8", lw=6, label="+- sigma (with numerical error)"),
               Line2D([], [], color="0.3", lw=3.5, label="predictive 25-75%"),
               Line2D([], [], color="0.3", lw=0.9, label="5-95%")]
    fig.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=6.5)
    fig.suptitle(f"{post['attrs']['observations'].get('name')}: each model's predictive vs the observations\n"
                 f"(under each model: P(model), equal prior odds; selected {ev.get('selected')})", fontsize=8)
    fig.sidecar = side
    return fig


def format_model_evidence(ev: dict) -> str:
    """The evidence table (the CLI's) for ``summarize``."""
    lines = [f"model evidence ({ev.get('prior_odds')} prior odds; selected {ev.get('selected')}):",
             f"  {'model':<16} {'log Z':>10} {'+-se':>7} {'log B vs best':>14} {'P(model)':>9} {'+-se':>6}"
             "  covered 50% / 90%"]
    best = ev.get("selected")
    f = lambda x, fmt: "-inf" if x is None else format(x, fmt)
    for m in ev["models"]:
        bf = ev["log_bayes_factor"][m["model"]][best][0] if best else None
        lines.append(f"  {m['model']:<16} {f(m['log_evidence'], '10.3f')} {f(m['log_evidence_se'], '7.3f')} "
                     f"{f(bf, '14.3f')} {f(m['probability'], '9.3f')} {f(m['probability_se'], '6.3f')}  "
                     f"{m['covered50']}/{m['observations']} / {m['covered90']}/{m['observations']}")
    return "\n".join(lines) + "\n"


def write_posterior_figures(post: dict, outdir: str | Path) -> list[Path]:
    """Write ``posterior_corner`` and ``posterior_predictive`` (PNG, PDF, JSON sidecar) into
    ``outdir``, and ``model_comparison`` where the store holds a model comparison (the
    ``model_evidence`` attr of ``calibrate``, also written for one model); return the path stems."""
    outdir = Path(outdir)
    stems = []
    figs = [("posterior_corner", posterior_corner), ("posterior_predictive", posterior_predictive)]
    if post["attrs"].get("model_evidence", {}).get("models"):
        figs.append(("model_comparison", model_comparison))
    for name, fn in figs:
        fig = fn(post)
        save_figure(fig, outdir / name)
        stems.append(outdir / name)
    return stems
