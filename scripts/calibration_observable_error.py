"""The numerical error of each scalar observable of `slumpwarp calibrate` against the default
error terms (docs/calibration.md, "The numerical-error terms against a convergence study";
calibration/observations.py NUMERICAL_ERROR_MODEL): the calibration's forward model
(sampler.simulate) at several resolutions against the finest, for the calibration example's
geometry (ballotini-100, lock 0.1 m x 0.05 m, chute 1.5 m, slopes 15 and 10 deg), each model at
its prior mean with delta at Table I's value and +- 1 sd (20.5, 21, 21.5 deg), phi 25.5 deg.

Reported per observable and resolution N: the largest relative difference |y_N / y_finest - 1|
over every model, slope and delta (the model where it is largest), beside the default error
term at N, C (25 / N)^p (a relative 1-sigma error added in quadrature to each observation's
sigma); then the fit that gives C and p: the error against the limit, estimated as the measured
one plus the finest grid's own, |y_penultimate / y_finest - 1| (first order: the finest grid is
that far from the limit), and p the least-squares slope of its logarithm against log(25 / N);
C the smallest value for which C (25 / N)^p bounds it at every N, times SAFETY. t_stop_s is
fitted over the models where it converges (not the rate laws, whose deposit creeps to rest:
docs/calibration.md); then t_stop and t_bulk_stop themselves per model at delta = 21 deg.

    PYTHONPATH=. python scripts/calibration_observable_error.py [--cells 12 25 50 100 200 400] [--json out.json]
    PYTHONPATH=. python scripts/calibration_observable_error.py --report out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from calibration_profile_error import MODEL_NAMES  # the same models as the profile's error study
from slumpwarp.calibration.models import MODELS
from slumpwarp.calibration.observations import (NUMERICAL_ERROR_CELLS, NUMERICAL_ERROR_MODEL, OBSERVABLES,
                                                default_numerical_error, parse_observations)
from slumpwarp.calibration.sampler import simulate

DELTAS = np.array([20.5, 21.0, 21.5])  # Table I: 21 +- 0.5 deg
#: the factor on the fitted C: the study sees three deltas at each model's prior mean, and a
#: prior draw elsewhere may find a larger error: the jagged observables (the threshold runout,
#: t_wall_arrest, t_bulk_stop: a cell or a step more or less) change by up to 2-3x between the
#: three deltas of one model, their largest over the models by up to 1.6x (t_bulk_stop at 25
#: cells per lock: pouliquen 0.0142, 0.0087, 0.0076 at delta 20.5, 21, 21.5 on 15 deg)
SAFETY = 1.5
#: models left out of an observable's fit, and why (they are reported apart)
NOT_CONVERGED = {"t_stop_s": ("mu_i", "pouliquen")}


def observations(cells: int, precision: str, slopes) -> object:
    return parse_observations({
        "material": "ballotini-100", "numerics": {"cells_per_lock": cells, "precision": precision},
        "experiment": [{"name": f"slope {s:g}", "slope_deg": s, "lock_length": 0.1, "lock_height": 0.05,
                        "chute_length": 1.5, "h_inf_m": {"value": 0.02, "sigma": 0.001}} for s in slopes]})


def run(args) -> dict:
    """Every observable of every model at every resolution: {model: {cells: {key: (member,
    experiment) list}}}, with ok per member."""
    t0 = time.perf_counter()
    phi = np.full(DELTAS.size, 25.5)
    out = {"cells": list(args.cells), "slopes": list(args.slopes), "deltas": DELTAS.tolist(),
           "precision": args.precision, "machine": platform.machine(), "models": {}}
    for name in MODEL_NAMES:
        model = MODELS[name]
        extra = {p.name: np.full(DELTAS.size, p.mean) for p in model.extra}
        per = out["models"][name] = {}
        for cells in args.cells:
            sim, ok = simulate(observations(cells, args.precision, args.slopes), DELTAS, phi, "cpu", model, extra)
            per[str(cells)] = {"ok": ok.tolist(), **{k: np.where(ok[:, None], sim[k], np.nan).tolist()
                                                     for k in OBSERVABLES}}
    out["wall_s"] = time.perf_counter() - t0
    return out


def relative_errors(res: dict, key: str, models=None) -> dict:
    """{cells: (largest |y_N / y_finest - 1|, its model, largest estimated error against the
    limit, its model)} over ``models`` (default every model but those NOT_CONVERGED for key)."""
    cells = sorted(res["cells"])
    finest, penult = cells[-1], cells[-2]
    models = [m for m in res["models"] if m not in NOT_CONVERGED.get(key, ())] if models is None else models
    out = {}
    for n in cells[:-1]:
        worst, where, worst_lim, where_lim = 0.0, "-", 0.0, "-"
        for name in models:
            runs = res["models"][name]
            a, b, c = (np.asarray(runs[str(k)][key], dtype=float) for k in (n, finest, penult))
            both = np.isfinite(a) & np.isfinite(b) & np.isfinite(c) & (b != 0)
            if not both.any():
                continue
            e = np.abs(a[both] / b[both] - 1.0)
            lim = e + np.abs(c[both] / b[both] - 1.0)
            if e.max() > worst:
                worst, where = float(e.max()), name
            if lim.max() > worst_lim:
                worst_lim, where_lim = float(lim.max()), name
        out[n] = (worst, where, worst_lim, where_lim)
    return out


def fit(errors: dict, safety: float = SAFETY) -> tuple[float, float]:
    """(C, p): p the least-squares slope of log(error against the limit) against
    log(NUMERICAL_ERROR_CELLS / N), rounded to 0.05; C the smallest value with C (25 / N)^p >=
    every one of them, times ``safety``, rounded up to two significant digits."""
    n = np.array(sorted(errors), dtype=float)
    e = np.array([errors[int(k)][2] for k in n])
    x = np.log(NUMERICAL_ERROR_CELLS / n)
    p = float(np.polyfit(x, np.log(e), 1)[0])
    p = round(p / 0.05) * 0.05
    c = safety * float(np.max(e / np.exp(p * x)))
    digits = -int(np.floor(np.log10(c))) + 1
    return float(np.ceil(c * 10 ** digits) / 10 ** digits), p


def report(res: dict) -> str:
    cells = sorted(res["cells"])
    finest, coarse = cells[-1], cells[:-1]
    lines = [f"Generated by `scripts/calibration_observable_error.py` ({res['precision']}, CPU {res['machine']}, "
             f"{res['wall_s']:.0f} s): ballotini-100, lock 0.1 m x 0.05 m, chute 1.5 m, slopes "
             f"{', '.join(f'{s:g}' for s in res['slopes'])} deg; models {', '.join(res['models'])} at their prior "
             f"means, delta {', '.join(f'{d:g}' for d in res['deltas'])} deg, phi 25.5 deg. Each cell: the largest "
             f"|y_N / y_{finest} - 1| (the model where it is largest) / the default error term at N, "
             f"C ({NUMERICAL_ERROR_CELLS} / N)^p (calibration/observations.py NUMERICAL_ERROR_MODEL).", "",
             "| observable | C, p | " + " | ".join(f"{c} cells/lock" for c in coarse) + " | bounded |",
             "|---|---|" + "---|" * (len(coarse) + 1)]
    fits = {}
    for key in OBSERVABLES:
        errs = relative_errors(res, key)
        fits[key] = fit(errs)
        C, p = NUMERICAL_ERROR_MODEL[key]
        bound = {n: default_numerical_error(n)[key] for n in coarse}
        ok = all(errs[n][0] <= bound[n] for n in coarse)
        cols = [f"{errs[n][0]:.2e} ({errs[n][1]}) / {bound[n]:.2e}" for n in coarse]
        skip = NOT_CONVERGED.get(key)
        note = f" (without {', '.join(skip)})" if skip else ""
        lines.append(f"| {key}{note} | {C:g}, {p:g} | " + " | ".join(cols) + f" | {'yes' if ok else 'NO'} |")
    for key, skip in NOT_CONVERGED.items():
        errs = relative_errors(res, key, list(skip))
        bound = {n: default_numerical_error(n)[key] for n in coarse}
        lines.append(f"| {key} ({', '.join(skip)} only) | - | "
                     + " | ".join(f"{errs[n][0]:.2e} ({errs[n][1]}) / {bound[n]:.2e}" for n in coarse) + " | NO |")
    lines += ["", f"The fit (error against the limit: the measured one plus |y_{cells[-2]} / y_{finest} - 1|; p "
                  f"the least-squares order, C the smallest bound times {SAFETY:g}):", "",
              "| observable | " + " | ".join(f"{c} cells/lock" for c in coarse) + " | fitted C, p |",
              "|---|" + "---|" * (len(coarse) + 1)]
    for key in OBSERVABLES:
        errs = relative_errors(res, key)
        C, p = fits[key]
        lines.append(f"| {key} | " + " | ".join(f"{errs[n][2]:.2e}" for n in coarse) + f" | {C:g}, {p:g} |")
    slopes = " / ".join(f"{x:g}" for x in res["slopes"])
    for key, what in (("t_stop_s", "t_stop [s] (the whole layer at rest)"),
                      ("t_bulk_stop_s", "t_bulk_stop [s] (no discharge above stop_discharge = 1e-3)")):
        lines += ["", f"{what} at delta = {res['deltas'][1]:g} deg (slope {slopes} deg):", "",
                  "| model | " + " | ".join(f"{c} cells/lock" for c in cells) + " |", "|---|" + "---|" * len(cells)]
        for name, runs in res["models"].items():
            cols = [" / ".join(f"{v:.3f}" for v in np.asarray(runs[str(c)][key], dtype=float)[1]) for c in cells]
            lines.append(f"| {name} | " + " | ".join(cols) + " |")
    unusable = {f"{n}@{c}": int(np.sum(~np.asarray(r["ok"]))) for n, runs in res["models"].items()
                for c, r in runs.items() if not all(r["ok"])}
    lines += ["", f"members not usable (not arrested inside the chute in some experiment): {unusable or 'none'}"]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[12, 25, 50, 100, 200, 400])
    ap.add_argument("--slopes", type=float, nargs="+", default=[15.0, 10.0])
    ap.add_argument("--precision", default="float64", choices=["float32", "float64"])
    ap.add_argument("--json", help="write the measured observables here")
    ap.add_argument("--report", help="report a --json file instead of solving")
    args = ap.parse_args(argv)
    res = json.load(open(args.report)) if args.report else json.loads(json.dumps(run(args)))
    if args.json and not args.report:
        json.dump(res, open(args.json, "w"))
    print(report(res))


if __name__ == "__main__":
    main()
