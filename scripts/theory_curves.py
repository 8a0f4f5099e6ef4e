"""Full-model h_inf(eps), t_wall_arrest(eps) against the asymptotes (eq. 2.20), and the
axisymmetric h_inf(A) with its fitted exponent (eq. 2.21-2.22), with convergence over the
resolution. Writes docs/theory_curves.json, docs/theory_curves.md (tables) and the figures
docs/fig4_full_model_curve.png, docs/axisymmetric_h_inf.png, docs/slump_evolution.png.

    python scripts/theory_curves.py --device cuda            # production (GPU: small eps)
    python scripts/theory_curves.py --quick --device cpu     # smoke run (seconds)
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import time
from pathlib import Path

import numpy as np

from slumpwarp.theory import theory_curves as tc
from slumpwarp.analysis import evolution
from slumpwarp.api import run_slump
from slumpwarp.core.parameters import Numerics

log = logging.getLogger("theory_curves")


def _curve_dict(c: tc.HInfCurve) -> dict:
    return {"cells_per_lock": c.cells_per_lock, "wall_only": c.wall_only, "eps": c.eps.tolist(),
            "h_inf": c.h_inf.tolist(), "t_wall_arrest": c.t_wall_arrest.tolist(),
            "h_inf_ratio": c.h_inf_ratio.tolist(), "t_wall_ratio": c.t_wall_ratio.tolist(),
            "status": list(c.status)}


def _merge(a: tc.HInfCurve, b: tc.HInfCurve) -> tc.HInfCurve:
    """Small-eps (wall-only) curve a and full curve b at the same resolution, sorted by eps."""
    eps = np.concatenate((a.eps, b.eps))
    o = np.argsort(eps)
    cat = lambda f: np.concatenate((getattr(a, f), getattr(b, f)))[o]  # noqa: E731
    return tc.HInfCurve(eps=eps[o], h_inf=cat("h_inf"), t_wall_arrest=cat("t_wall_arrest"),
                        runout=cat("runout"), runout_mass99=cat("runout_mass99"),
                        status=tuple(np.array(a.status + b.status)[o]), cells_per_lock=a.cells_per_lock)


def _dep_dict(deps) -> list[dict]:
    return [{"threshold": d.threshold, "eps": d.eps, "bracket": d.bracket, "below_grid": d.below_grid}
            for d in deps]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--quick", action="store_true", help="tiny grids (smoke test)")
    ap.add_argument("--out", default="docs")
    ap.add_argument("--resolutions", type=int, nargs="+", default=[20, 40, 80])
    ap.add_argument("--small-resolutions", type=int, nargs="+", default=None,
                    help="resolutions of the wall-only runs eps < 0.2 (default: the two coarsest)")
    ap.add_argument("--eps-small-min", type=float, default=0.1)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = [10, 20] if args.quick else args.resolutions
    small_res = res[:2] if args.small_resolutions is None else args.small_resolutions
    eps_full = np.geomspace(0.2, 1.2, 6 if args.quick else 26)
    eps_small = np.geomspace(0.12 if args.quick else args.eps_small_min, 0.2, 3 if args.quick else 10)[:-1]
    A = np.geomspace(1.0, 100.0 if args.quick else 1000.0, 5 if args.quick else 19)
    report: dict = {"device": args.device, "host": platform.machine()}

    t0 = time.time()
    consts = tc.asymptotic_constants()
    report["asymptotic"] = consts.to_dict() | {"seconds": time.time() - t0}

    curves, timings = {}, {}
    for cpl in res:
        num = Numerics(cells_per_lock=cpl)
        t0 = time.time()
        full, _ = tc.h_inf_curve(eps_full, num, device=args.device)
        t1 = time.time()
        if cpl in small_res:
            small, _ = tc.h_inf_curve(eps_small, num, device=args.device, wall_only=True)
            full = _merge(small, full)
        t2 = time.time()
        curves[cpl] = full
        timings[cpl] = {"full_s": t1 - t0, "wall_only_s": t2 - t1}
        log.info("planar %d cells/lock: %.1f s + %.1f s", cpl, t1 - t0, t2 - t1)
    finest = curves[res[-1]]
    if res[-1] not in small_res and small_res:  # finest full-range curve + the finest small-eps runs
        finest_small = curves[max(small_res)]
        keep = finest_small.eps < finest.eps.min()
        finest = _merge(tc.HInfCurve(eps=finest_small.eps[keep], h_inf=finest_small.h_inf[keep],
                                     t_wall_arrest=finest_small.t_wall_arrest[keep],
                                     runout=finest_small.runout[keep], runout_mass99=finest_small.runout_mass99[keep],
                                     status=tuple(np.array(finest_small.status)[keep]),
                                     cells_per_lock=finest.cells_per_lock), finest)
        report_note = f"eps < 0.2 at {max(small_res)} cells/lock"
    else:
        report_note = ""
    report["planar"] = {
        "curves": {str(k): _curve_dict(c) for k, c in curves.items()}, "seconds": timings,
        "finest_note": report_note, "small_resolutions": small_res,
        "departures_h_inf": _dep_dict(tc.departures(finest.eps, finest.h_inf_ratio)),
        "departures_t_wall": _dep_dict(tc.departures(finest.eps, finest.t_wall_ratio)),
        "departures_h_inf_paper": _dep_dict(tc.departures(
            finest.eps, finest.h_inf / (tc.PAPER_H_INF_COEFFICIENT * finest.eps**2))),
        "departures_t_wall_paper": _dep_dict(tc.departures(
            finest.eps, finest.t_wall_arrest * finest.eps**2 / tc.PAPER_T_S)),
        "departures_by_resolution": {str(k): {"h_inf": _dep_dict(tc.departures(c.eps, c.h_inf_ratio)),
                                              "t_wall": _dep_dict(tc.departures(c.eps, c.t_wall_ratio))}
                                     for k, c in curves.items()},
    }
    fig = evolution.h_inf_curve_figure(finest, tc.H_INF_COEFFICIENT, tc.T_S,
                                       paper=(tc.PAPER_H_INF_COEFFICIENT, tc.PAPER_T_S),
                                       others=[curves[k] for k in res[:-1]])
    fig.savefig(out / "fig4_full_model_curve.png", dpi=150)

    sweeps, fits = {}, {}
    for cpl in res:
        t0 = time.time()
        sweeps[cpl] = tc.axisymmetric_sweep(A, cpl, device=args.device)
        fits[cpl] = {name: tc.fit_power_law(A, sweeps[cpl].h_inf, lo) for name, lo in
                     (("A>=10", 10.0), ("A>=100", 100.0 if not args.quick else 10.0))}
        log.info("axisymmetric %d cells/lock: %.1f s", cpl, time.time() - t0)
    fine = sweeps[res[-1]]
    mid_A, local = tc.local_exponents(A, fine.h_inf)
    report["axisymmetric"] = {
        "A": A.tolist(),
        "by_resolution": {str(k): {"h_inf": s.h_inf.tolist(), "h_inf_A": (s.h_inf * A).tolist(),
                                   "t_wall_arrest": s.t_wall_arrest.tolist(),
                                   "t_wall_over_sqrtA": (s.t_wall_arrest / np.sqrt(A)).tolist(),
                                   "status": list(s.status),
                                   "fits": {n: f.__dict__ for n, f in fits[k].items()}}
                          for k, s in sweeps.items()},
        "local_exponent": {"A": mid_A.tolist(), "exponent": local.tolist()},
    }
    for name in fits[res[-1]]:
        f_fine, f_prev = fits[res[-1]][name], fits[res[-2]][name]
        report["axisymmetric"][f"exponent_{name}"] = {
            "exponent": f_fine.exponent, "fit_error": f_fine.exponent_error,
            "resolution_change": f_fine.exponent - f_prev.exponent,
            "total_error": f_fine.exponent_error + abs(f_fine.exponent - f_prev.exponent)}
    evolution.axisymmetric_figure([sweeps[k] for k in res], fits[res[-1]]["A>=10"]).savefig(
        out / "axisymmetric_h_inf.png", dpi=150)

    run = run_slump(eps=[0.5], snapshot_times=[0, 0.5, 1, 2, 4, 8, 12, 16],
                    cells_per_lock=res[-1], device=args.device)
    series = evolution.ProfileSeries.from_snapshots(run.snapshots, 0, label="eps = 0.5")
    evolution.profiles_figure(series).savefig(out / "slump_evolution.png", dpi=150)

    (out / "theory_curves.json").write_text(json.dumps(report, indent=1, default=float))
    (out / "theory_curves.md").write_text(markdown(report, res))
    log.info("wrote %s", out)


def _fmt(v, spec=".4g"):
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def markdown(rep: dict, res: list[int]) -> str:
    lines = ["# Theory curves: tables", "",
             f"Generated by `scripts/theory_curves.py` (device {rep['device']}). Dimensionless units.", ""]
    p = rep["planar"]
    lines += ["## Full-model h_inf(eps), t_wall_arrest(eps)", "",
              "Ratios to h_inf = 1.15452 eps^2 and t_s = 1.26521/eps^2; eps < 0.2 from wall-only runs "
              "(stopped at 4/eps^2).", "",
              "| eps | " + " | ".join(f"h_inf/(c eps²) @{k}" for k in res) + " | "
              + " | ".join(f"t_wall eps²/T_s @{k}" for k in res) + " |",
              "|---|" + "---|" * (2 * len(res))]
    cur = p["curves"]

    def at(k, name, e):
        c = cur[str(k)]
        return c[name][c["eps"].index(e)] if e in c["eps"] else None

    all_eps = sorted(set().union(*(cur[str(k)]["eps"] for k in res)))
    for e in all_eps:
        lines.append(f"| {e:.4g} | " + " | ".join(_fmt(at(k, "h_inf_ratio", e), ".5f") for k in res)
                     + " | " + " | ".join(_fmt(at(k, "t_wall_ratio", e), ".4f") for k in res) + " |")
    lines += ["", "Departure from the asymptote (first eps where |ratio − 1| exceeds the threshold; "
              "linear interpolation between grid points):", "",
              "| quantity | resolution | 1 % | 5 % | 10 % |", "|---|---|---|---|---|"]
    for k in res:
        for q in ("h_inf", "t_wall"):
            deps = p["departures_by_resolution"][str(k)][q]
            lines.append(f"| {q} | {k} | " + " | ".join(
                ("< " if d["below_grid"] else "") + _fmt(d["eps"], ".3f") for d in deps) + " |")
    a = rep["axisymmetric"]
    lines += ["", "## Axisymmetric h_inf(A) (eq. 2.21)", "",
              "| A | " + " | ".join(f"h_inf·A @{k}" for k in res) + " | "
              + " | ".join(f"t_wall/√A @{k}" for k in res) + " |", "|---|" + "---|" * (2 * len(res))]
    br = a["by_resolution"]
    for j, A in enumerate(a["A"]):
        lines.append(f"| {A:.4g} | " + " | ".join(_fmt(br[str(k)]["h_inf_A"][j], ".5f") for k in res)
                     + " | " + " | ".join(_fmt(br[str(k)]["t_wall_over_sqrtA"][j], ".4f") for k in res) + " |")
    lines += ["", "| fit range | " + " | ".join(f"exponent @{k}" for k in res) + " |", "|---|" + "---|" * len(res)]
    for name in br[str(res[-1])]["fits"]:
        lines.append(f"| {name} | " + " | ".join(
            f"{br[str(k)]['fits'][name]['exponent']:.5f} ± {br[str(k)]['fits'][name]['exponent_error']:.1e}"
            for k in res) + " |")
    lines += ["", "Local exponent d ln h_inf / d ln A (finest): " + ", ".join(
        f"{x:.3g}: {y:.4f}" for x, y in zip(a["local_exponent"]["A"], a["local_exponent"]["exponent"])), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
