"""Why did the collapse model's 50% credible interval of delta cover the truth in only 14 of 50
synthetic data sets when t_stop is observed? (issue 28 item 4; docs/calibration.md,
"Validation: model selection", the collapse + t_stop row.)

Rebuilds exactly the validation's collapse data sets (slumpwarp.calibration.validation:
the same truths, noise and calibration seeds as scripts/calibration_model_selection.py at the
same --seed and settings), calibrates each with the collapse model at ``--members`` x
``--rounds`` (several settings may be given) and reports per setting: the coverage of delta's
50% / 90% intervals, the truth's posterior PIT (weighted CDF of delta at the truth: uniform
for a correct posterior), the ESS, the posterior sd, and the same for ln c.

    PYTHONPATH=. python scripts/calibration_collapse_tstop.py --settings 150x3 600x5 --json /tmp/ct.json

Two checks of the data and the posterior themselves (printed, one JSON object each):
``--check-truths`` solves each truth alone and gives chi^2 = sum ((y_obs - y_sim) / sigma)^2 at
the truth (6 terms: chi^2_6, mean 6, if the data are the solver's values plus the stated
noise) and each observable's standardised residuals; ``--grid T ...`` computes data set T's
posterior by brute force on a (delta, phi, ln c) grid (41 x 21 x 33 points, prior x likelihood)
beside the PMC's (``--report``'s JSON, its first setting): its delta marginal shows whether the
posterior has several modes, and its mean and sd whether the sampler found it; ``--scan``: the
collapse model's t_stop over delta 20-22 deg (201 points, phi 25.5 deg, ln c 0 and 0.5) on each
slope, its range and its largest step between neighbouring deltas.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from slumpwarp.calibration.models import MODELS
from slumpwarp.calibration.observations import parse_observations
from slumpwarp.calibration.sampler import calibrate_many, log_likelihood, simulate, weighted_quantile
from slumpwarp.calibration.validation import base_file, binomial, synthetic_data

NOISE = {"h_inf_m": 5e-4, "runout_m": 0.01, "t_stop_s": 0.05}


def weighted_cdf(x, w, at) -> float:
    keep = w > 0
    return float(np.sum(w[keep][x[keep] <= at]) / np.sum(w[keep]))


def run(args) -> dict:
    observe = {k: NOISE[k] for k in args.observe}
    index = list(MODELS).index("collapse")
    base = base_file(args.material, args.slopes, observe, args.cells, 150, 3)
    truths, files, _ = synthetic_data(base, "collapse", args.n, observe, args.seed, index, args.device)
    obs_list = [parse_observations(f) for f in files]
    seeds = [args.seed * 100_003 + 1_000 * index + t for t in range(args.n)]
    out = {"observe": observe, "n": args.n, "cells_per_lock": args.cells, "slopes": args.slopes, "seed": args.seed,
           "material": args.material, "device": args.device, "machine": platform.machine(),
           "truths": truths.tolist(), "settings": {}}
    for setting in args.settings:
        members, rounds = (int(v) for v in setting.split("x"))
        t0 = time.perf_counter()
        posts = calibrate_many(obs_list, args.device, members=members, rounds=rounds, seeds=seeds, model="collapse",
                               allow_empty=True)
        rows = []
        for t, p in enumerate(posts):
            w = p.weights
            row = {"ess": p.ess, "round_ess": p.round_ess, "round_arrested": p.round_arrested}
            for name, col in (("delta_deg", 0), ("log_collapse_factor", 2)):
                x = p.parameters[name]
                q = weighted_quantile(x[w > 0], w[w > 0] / w[w > 0].sum(), [0.05, 0.25, 0.5, 0.75, 0.95])
                m = float(np.sum(w * x))
                row[name] = {"q": [float(v) for v in q], "mean": m, "sd": float(np.sqrt(np.sum(w * (x - m) ** 2))),
                             "pit": weighted_cdf(x, w, truths[t, col]), "in50": bool(q[1] <= truths[t, col] <= q[3]),
                             "in90": bool(q[0] <= truths[t, col] <= q[4])}
            rows.append(row)
        out["settings"][setting] = {"members": members, "rounds": rounds, "rows": rows,
                                    "wall_s": time.perf_counter() - t0}
    return out


def data_sets(args):
    observe = {k: NOISE[k] for k in args.observe}
    index = list(MODELS).index("collapse")
    base = base_file(args.material, args.slopes, observe, args.cells, 150, 3)
    truths, files, _ = synthetic_data(base, "collapse", args.n, observe, args.seed, index, args.device)
    return truths, [parse_observations(f) for f in files]


def check_truths(args) -> dict:
    """chi^2 and standardised residuals of the data at their truths."""
    truths, obs_list = data_sets(args)
    chi2, z = [], {k: [] for k in args.observe}
    for t, obs in enumerate(obs_list):
        sim, ok = simulate(obs, truths[t:t + 1, 0], truths[t:t + 1, 1], args.device, MODELS["collapse"],
                           {"log_collapse_factor": truths[t:t + 1, 2]})
        chi2.append(float(-2.0 * log_likelihood(obs, sim, ok)[0]))
        for j, e in enumerate(obs.experiments):
            for k, o in e.observed.items():
                z[k].append((o.value - float(sim[k][0, j])) / o.sigma)
    return {"chi2_mean": float(np.mean(chi2)), "chi2_median": float(np.median(chi2)), "terms": len(z) * len(args.slopes),
            "residuals": {k: {"mean": float(np.mean(v)), "sd": float(np.std(v))} for k, v in z.items()}}


def grid_posterior(args, which) -> list[dict]:
    """Data sets ``which`` by brute force on a grid (the docstring)."""
    truths, obs_list = data_sets(args)
    pmc = json.load(open(args.report)) if args.report else None
    D, P, L = (a.ravel() for a in np.meshgrid(np.linspace(19.6, 22.6, 41), np.linspace(24.0, 27.0, 21),
                                              np.linspace(-1.8, 1.4, 33), indexing="ij"))
    log_prior = -0.5 * (((D - 21.0) / 0.5) ** 2 + ((P - 25.5) / 0.5) ** 2 + (L / 0.5) ** 2)
    out = []
    for t in which:
        sim, ok = simulate(obs_list[t], D, P, args.device, MODELS["collapse"], {"log_collapse_factor": L})
        lp = log_likelihood(obs_list[t], sim, ok) + log_prior
        w = np.exp(lp - lp.max())
        w /= w.sum()
        mean = float(w @ D)
        marginal = [float(w[D == d].sum()) for d in np.unique(D)]
        row = {"data_set": t, "true_delta": float(truths[t, 0]), "grid_mean": mean,
               "grid_sd": float(np.sqrt(w @ (D - mean) ** 2)), "grid_P_delta_below_truth": float(w[D <= truths[t, 0]].sum()),
               "grid_delta_marginal": np.round(marginal, 3).tolist(),
               "grid_local_maxima": int(np.sum((np.diff(np.sign(np.diff(marginal))) < 0)))}
        if pmc:
            first = next(iter(pmc["settings"].values()))["rows"][t]["delta_deg"]
            row.update(pmc_mean=first["mean"], pmc_sd=first["sd"], pmc_pit=first["pit"])
        out.append(row)
    return out


def scan(args) -> list[dict]:
    _, obs_list = data_sets(args)
    delta = np.linspace(20.0, 22.0, 201)
    out = []
    for lnc in (0.0, 0.5):
        sim, ok = simulate(obs_list[0], delta, np.full(delta.size, 25.5), args.device, MODELS["collapse"],
                           {"log_collapse_factor": np.full(delta.size, lnc)})
        for j, slope in enumerate(args.slopes):
            t = sim["t_stop_s"][:, j]
            out.append({"ln_c": lnc, "slope_deg": slope, "usable": int(ok.sum()), "t_stop_at_20": float(t[0]),
                        "t_stop_at_22": float(t[-1]), "largest_step_s": float(np.max(np.abs(np.diff(t))))})
    return out


def report(res: dict) -> str:
    n = res["n"]
    lines = [f"collapse model, observing {', '.join(f'{k} (noise {v:g})' for k, v in res['observe'].items())} on "
             f"slopes {', '.join(f'{s:g}' for s in res['slopes'])} deg ({res['material']}); the {n} data sets of "
             f"scripts/calibration_model_selection.py --seed {res['seed']}; {res['cells_per_lock']} cells per lock, "
             f"numerical-error term 0, device {res['device']} ({res['machine']}).", "",
             "| members x rounds | delta 50% covers | delta 90% covers | delta PIT < 0.25 / > 0.75 | "
             "ln c 50% covers | median ESS | ESS < 30 | median sd delta [deg] | fewest usable members in a round | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in res["settings"].items():
        rows = s["rows"]
        c50 = sum(r["delta_deg"]["in50"] for r in rows)
        c90 = sum(r["delta_deg"]["in90"] for r in rows)
        pit = np.array([r["delta_deg"]["pit"] for r in rows])
        l50 = sum(r["log_collapse_factor"]["in50"] for r in rows)
        ess = np.array([r["ess"] for r in rows])
        z50, z90, zl = binomial(c50, n, 0.5)[1], binomial(c90, n, 0.9)[1], binomial(l50, n, 0.5)[1]
        usable = [min(r["round_arrested"]) / s["members"] for r in rows if "round_arrested" in r]
        lines.append(f"| {name} | {c50}/{n} (z {z50:+.1f}) | {c90}/{n} (z {z90:+.1f}) | "
                     f"{int(np.sum(pit < 0.25))} / {int(np.sum(pit > 0.75))} | {l50}/{n} (z {zl:+.1f}) | "
                     f"{np.median(ess):.0f} | {int(np.sum(ess < 30))} | "
                     f"{np.median([r['delta_deg']['sd'] for r in rows]):.3f} | "
                     + (f"{100 * min(usable):.1f}% |" if usable else "- |") + f" {s['wall_s']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", nargs="+", default=["150x3"], help="members x rounds, e.g. 150x3 600x5")
    ap.add_argument("--observe", nargs="+", default=list(NOISE), choices=list(NOISE))
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--cells", type=int, default=12)
    ap.add_argument("--slopes", type=float, nargs="+", default=[15.0, 10.0])
    ap.add_argument("--material", default="ballotini-100")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json")
    ap.add_argument("--report", help="print the table of this JSON")
    ap.add_argument("--check-truths", action="store_true", help="chi^2 of the data at their truths")
    ap.add_argument("--grid", type=int, nargs="+", metavar="T", help="brute-force posterior of data sets T")
    ap.add_argument("--scan", action="store_true", help="t_stop over delta 20-22 deg")
    args = ap.parse_args(argv)
    if args.scan:
        print(json.dumps(scan(args)))
        return
    if args.check_truths or args.grid:
        if args.check_truths:
            print(json.dumps(check_truths(args)))
        if args.grid:
            print(json.dumps(grid_posterior(args, args.grid)))
        return
    res = json.load(open(args.report)) if args.report else run(args)
    if args.json and not args.report:
        json.dump(res, open(args.json, "w"))
    print(report(res))


if __name__ == "__main__":
    main()
