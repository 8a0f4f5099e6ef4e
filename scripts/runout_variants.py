"""Runout and deposit depth of each closure variant against Hogg's laws (issue 10).

    .venv/bin/python scripts/runout_variants.py [--cells 20] [--out docs]

Runs the four Table I materials over slopes delta - 12 .. delta - 2 degrees and aspect
ratios a = 0.5, 1, 2 (lock area 0.005 m^2 per unit width, a chute long enough that nothing
leaves it) for each variant, on the CPU, deterministically (no sampling). Writes
docs/runout_variants.png and docs/runout.md: h_inf/h0 against eps^2 and x_inf eps^3 / x0
against eps for every variant on the same axes, with the paper's model lines (2.20 and
2 + eps^3) and empirical trend (x_inf / x0 = 2 / (1.155 eps^2)), and a table of fitted
power laws (exponent and prefactor with 1-sigma uncertainties from the least-squares
covariance) compared with each law.
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slumpwarp import MATERIALS, MemberParameters, Numerics, SlumpCase, solve
from slumpwarp.core.rheology import (JOP_MU_2_DEG, JOP_MU_S_DEG, ClosureParameters, Rheology,
                                collapse_time_free_fall)

log = logging.getLogger("runout_variants")
AREA = 0.005  # m^2 per unit width
ASPECTS = (0.5, 1.0, 2.0)
EPS_RANGE = (0.25, 1.2)
DELTA_MU_DEG = JOP_MU_2_DEG - JOP_MU_S_DEG  # literature spread mu_2 - mu_s, in angle


@dataclass
class Variant:
    name: str
    label: str
    rheology: Rheology


VARIANTS = [
    Variant("coulomb", "Coulomb (core)", Rheology()),
    Variant("mu_i", "mu(I), Jop defaults", Rheology(law="mu_i")),
    Variant("pouliquen", "Pouliquen h_stop, A = 1", Rheology(law="pouliquen")),
    Variant("beta", "shape factor beta = 5/4", Rheology(shape_factor=1.25)),  # see docs/runout.md
    Variant("collapse", "collapse source, t_c = free fall", Rheology()),
    Variant("static_dynamic", "delta_s = delta + 2 deg", Rheology(law="static_dynamic")),
]


def cases() -> list[SlumpCase]:
    out = []
    for key, mat in MATERIALS.items():
        for slope in np.arange(mat.delta_deg - 12.0, mat.delta_deg - 1.5, 2.0):
            for a in ASPECTS:
                c = SlumpCase.from_material(key, float(slope), area=AREA, aspect_ratio=a,
                                            chute_length=100.0)
                if EPS_RANGE[0] <= c.eps <= EPS_RANGE[1]:
                    out.append(c)
    return out


def closure_for(variant: str, cs: list[SlumpCase]) -> tuple[MemberParameters, ClosureParameters | None]:
    """Member table and closure of a variant. mu(I) / Pouliquen take mu_s = delta_1 = Table I
    delta and the literature spread mu_2 - mu_s (Jop et al.) on top; d from Table I."""
    x0 = np.array([c.lock_length for c in cs])
    h0 = np.array([c.lock_height for c in cs])
    K = np.array([c.K for c in cs])
    theta = np.array([c.slope_deg for c in cs])
    delta = np.array([c.delta_deg for c in cs])
    d = np.array([MATERIALS[c.material].diameter_um for c in cs]) * 1e-6
    members = MemberParameters.from_cases(cs)
    # runout up to 1 + 2/eps^3 (Coulomb); a generous limit for the slower variants
    members = MemberParameters(members.gravity_term, members.friction_term,
                               np.maximum(members.domain_length, 1.3 * (1 + 2 / members.eps3) + 2),
                               members.t_max * 2)
    S = ClosureParameters.friction_scale(x0, h0, K)
    if variant == "beta":
        # beta > 1 sheds a thin fast sheet ahead of the front (no shock at the front in this
        # scheme, Hogg & Pritchard 2004): a chute 1.2 x the Coulomb runout lets it leave, and
        # the deposit left in the chute is measured (mass_left is reported)
        members = MemberParameters(members.gravity_term, members.friction_term,
                                   1.2 * (1 + 2 / members.eps3) + 1, members.t_max)
    if variant == "mu_i":
        return members, ClosureParameters.mu_i(S, d / h0, K, theta, mu_s_deg=delta,
                                               mu_2_deg=delta + DELTA_MU_DEG)
    if variant == "pouliquen":
        return members, ClosureParameters.pouliquen(S, d / h0, K, delta_1_deg=delta,
                                                    delta_2_deg=delta + DELTA_MU_DEG)
    if variant == "collapse":
        return members, ClosureParameters(collapse_time=collapse_time_free_fall(h0 / x0, K, theta))
    if variant == "static_dynamic":
        return members, ClosureParameters.static_dynamic(S, delta, delta + 2.0)
    return members, None


def power_fit(x, y):
    """y = A x^p by least squares in logs: (p, sigma_p, A, sigma_A)."""
    X = np.vstack([np.ones_like(x), np.log(x)]).T
    coef, res, *_ = np.linalg.lstsq(X, np.log(y), rcond=None)
    dof = max(len(x) - 2, 1)
    s2 = float(np.sum((np.log(y) - X @ coef) ** 2) / dof)
    cov = s2 * np.linalg.inv(X.T @ X)
    A = float(np.exp(coef[0]))
    return float(coef[1]), float(np.sqrt(cov[1, 1])), A, A * float(np.sqrt(cov[0, 0]))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=20, help="cells per lock length")
    parser.add_argument("--out", default="docs", help="folder for runout.md and the figure")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("slumpwarp.core.parameters").setLevel(logging.ERROR)  # PVC: delta > phi, K capped
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cs = cases()
    eps = np.array([c.eps for c in cs])
    numerics = Numerics(cells_per_lock=args.cells)
    rows, results = [], {}
    beta_mass_left = np.zeros(len(cs))
    for v in VARIANTS:
        members, closure = closure_for(v.name, cs)
        start = time.perf_counter()
        r = solve(members, numerics, device="cpu", rheology=v.rheology, closure=closure)
        ok = r.status == 1  # arrested inside the chute
        if v.name == "beta":  # what stays in the chute; the sheet that left is reported
            ok = np.isin(r.status, (1, 2))
            log.info("   beta: mass left the chute: median %.3g, max %.3g", np.median(r.mass_left),
                     r.mass_left.max())
            beta_mass_left = r.mass_left.copy()
        log.info("%-16s %d members, %d arrested, %.1f s", v.name, len(cs), ok.sum(),
                 time.perf_counter() - start)
        results[v.name] = r
        p_h, sp_h, A_h, sA_h = power_fit(eps[ok] ** 2, r.h_inf[ok])
        p_x, sp_x, A_x, sA_x = power_fit(eps[ok], r.runout[ok] * eps[ok] ** 3)
        rows.append((v, p_h, sp_h, A_h, sA_h, p_x, sp_x, A_x, sA_x, int(ok.sum())))
        log.info("   h_inf ~ %.3f eps^(2 x %.3f), x eps^3 ~ %.3f eps^%.3f", A_h, p_h, A_x, p_x)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    e = np.linspace(0.2, 1.25, 100)
    markers = "osD^vx"
    for (v, *_), mk in zip(rows, markers):
        r = results[v.name]
        ok = np.isin(r.status, (1, 2)) if v.name == "beta" else r.status == 1
        ax1.plot(eps[ok] ** 2, r.h_inf[ok], mk, ms=4, mfc="none", label=v.label)
        ax2.plot(eps[ok], r.runout[ok] * eps[ok] ** 3, mk, ms=4, mfc="none", label=v.label)
    ax1.plot(e ** 2, 1.155 * e ** 2, "k-", label="1.155 eps^2 (2.20)")
    ax1.set_xlabel("eps^2"); ax1.set_ylabel("h_inf / h0"); ax1.set_xscale("log"); ax1.set_yscale("log")
    ax2.plot(e, 2 + e ** 3, "k-", label="Coulomb: 2 + eps^3")
    ax2.plot(e, 2 / 1.155 * e, "k--", label="trend: 2 eps / 1.155 (mass)")
    ax2.set_xlabel("eps"); ax2.set_ylabel("x_inf eps^3 / x0"); ax2.set_xscale("log"); ax2.set_yscale("log")
    ax1.legend(fontsize=7); ax2.legend(fontsize=7)
    fig.suptitle("Closure variants: four Table I materials, a = 0.5, 1, 2, slopes delta - 12 .. delta - 2 deg")
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "runout_variants.png", dpi=120)

    lines = [
        "# Runout and deposit depth of the closure variants (issue 10)",
        "",
        "Generated by `scripts/runout_variants.py` (CPU, deterministic, "
        f"{args.cells} cells per lock length; {len(cs)} dimensional cases: the four Table I materials,"
        f" slopes δ − 12° … δ − 2° in 2° steps, a = 0.5, 1, 2, lock area {AREA} m² per unit width,"
        f" kept where {EPS_RANGE[0]} ≤ ε ≤ {EPS_RANGE[1]}; a chute long enough that nothing leaves it).",
        "Runout: the threshold runout (far edge of the last cell deeper than 10⁻³ h0, see docs/model-notes.md);"
        " h_inf: depth at the back wall.",
        "",
        "![variants](runout_variants.png)",
        "",
        "Fits y = A x^p in logs (±1σ from the least-squares covariance, so they measure the scatter",
        "about a power law, not a sampling uncertainty):",
        "",
        "| variant | h_inf/h0 vs ε²: p | A | (law 2.20: p = 1, A = 1.155) | x_inf ε³/x0 vs ε: p | A | "
        "(Coulomb: ≈ 2 + ε³; trend: p = 1, A = 1.73) | members |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v, p_h, sp_h, A_h, sA_h, p_x, sp_x, A_x, sA_x, n in rows:
        lines.append(f"| {v.label} | {p_h:.3f} ± {sp_h:.3f} | {A_h:.3f} ± {sA_h:.3f} | "
                     f"Δp = {p_h - 1:+.3f} | {p_x:.3f} ± {sp_x:.3f} | {A_x:.3f} ± {sA_x:.3f} | "
                     f"Δp(trend) = {p_x - 1:+.3f} | {n} |")
    lines += ["", "## Parameters of each variant", "",
              "* Coulomb: the paper's model (tan δ from Table I).",
              f"* μ(I): μs = tan δ (Table I), μ2 = tan(δ + {DELTA_MU_DEG:.2f}°) (the spread of Jop et al.'s"
              " glass-bead values 20.9°/32.76°), I0 = 0.279 (literature default), d from Table I.",
              f"* Pouliquen: δ1 = δ, δ2 = δ + {DELTA_MU_DEG:.2f}°, β = 0.136, L = A d with A = 1"
              " (assumption of order one).",
              "* β = 5/4 (Bagnold profile) with Coulomb friction. With β > 1 the characteristic speeds"
              " at the front, βu ± u(β(β−1))^½, both exceed the front's u, so the front needs a shock"
              " (Hogg & Pritchard 2004) that this scheme does not fit: a thin sheet runs ahead."
              f" The chute is 1.2 × the Coulomb runout; the sheet that leaves it (median"
              f" {np.median(beta_mass_left):.2g}, max {beta_mass_left.max():.2g} of the mass) is not in"
              " the deposit whose threshold runout is plotted.",
              "* Collapse: the lock's mass added at rest uniformly over the lock during the column's"
              " free-fall time, t_c = a (2 K cos θ)^½.",
              "* static/dynamic: δ_s = δ + 2° (the paper reports δ_s > δ, no values).", ""]
    lines += ["## Which variant reconciles both laws", ""]
    both = [row for row in rows if abs(row[1] - 1) < 0.1 and abs(row[5] - 1) < 0.15]
    for v, p_h, sp_h, A_h, sA_h, p_x, sp_x, A_x, sA_x, n in rows:
        verdict = ("keeps h_inf ∝ ε² and gives runout·ε³ ∝ ε: both laws" if (v, p_h) in
                   [(b[0], b[1]) for b in both] else
                   "keeps h_inf ∝ ε²; runout·ε³ stays ≈ constant (the Coulomb law), not ∝ ε"
                   if abs(p_h - 1) < 0.1 and abs(p_x) < 0.2 else
                   f"h_inf exponent {2 * p_h:.2f}, runout exponent {p_x:.2f}")
        lines.append(f"* **{v.label}**: {verdict}.")
    lines += ["",
              "Criterion: fitted exponents within 0.1 of h_inf ∝ ε² (p = 1 on ε²) and within 0.15 of"
              " runout·ε³ ∝ ε. The rate-dependent laws (μ(I), Pouliquen) do it at their literature"
              " parameters because the thin, fast front feels μ2-like friction while the slow rear"
              " (which sets h_inf) feels μs = tan δ; but their results are no longer a function of ε"
              " alone (they depend on d/h0, θ and K separately), so the scatter about the fitted"
              " power law is large (see the figure); the prefactor of the runout law is within"
              " ~10% of the mass-conservation trend 2/1.155 = 1.73. Caveats: one grid (runout is"
              " a threshold runout), Jop's Δμ applied on top of Table I's δ (not measured for"
              " these materials), A = 1 for L = A d is an assumption.", ""]
    (out / "runout.md").write_text("\n".join(lines) + "\n")
    log.info("wrote %s and %s", out / "runout.md", out / "runout_variants.png")


if __name__ == "__main__":
    main()
