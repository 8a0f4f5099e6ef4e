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
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from slumpwarp.calibration.models import MODELS
from slumpwarp.calibration.observations import parse_observations
from slumpwarp.calibration.sampler import calibrate_many, weighted_quantile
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
            row = {"ess": p.ess, "round_ess": p.round_ess}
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


def report(res: dict) -> str:
    n = res["n"]
    lines = [f"collapse model, observing {', '.join(f'{k} (noise {v:g})' for k, v in res['observe'].items())} on "
             f"slopes {', '.join(f'{s:g}' for s in res['slopes'])} deg ({res['material']}); the {n} data sets of "
             f"scripts/calibration_model_selection.py --seed {res['seed']}; {res['cells_per_lock']} cells per lock, "
             f"numerical-error term 0, device {res['device']} ({res['machine']}).", "",
             "| members x rounds | delta 50% covers | delta 90% covers | delta PIT < 0.25 / > 0.75 | "
             "ln c 50% covers | median ESS | ESS < 30 | median sd delta [deg] | wall s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, s in res["settings"].items():
        rows = s["rows"]
        c50 = sum(r["delta_deg"]["in50"] for r in rows)
        c90 = sum(r["delta_deg"]["in90"] for r in rows)
        pit = np.array([r["delta_deg"]["pit"] for r in rows])
        l50 = sum(r["log_collapse_factor"]["in50"] for r in rows)
        ess = np.array([r["ess"] for r in rows])
        z50, z90, zl = binomial(c50, n, 0.5)[1], binomial(c90, n, 0.9)[1], binomial(l50, n, 0.5)[1]
        lines.append(f"| {name} | {c50}/{n} (z {z50:+.1f}) | {c90}/{n} (z {z90:+.1f}) | "
                     f"{int(np.sum(pit < 0.25))} / {int(np.sum(pit > 0.75))} | {l50}/{n} (z {zl:+.1f}) | "
                     f"{np.median(ess):.0f} | {int(np.sum(ess < 30))} | "
                     f"{np.median([r['delta_deg']['sd'] for r in rows]):.3f} | {s['wall_s']:.0f} |")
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
    args = ap.parse_args(argv)
    res = json.load(open(args.report)) if args.report else run(args)
    if args.json and not args.report:
        json.dump(res, open(args.json, "w"))
    print(report(res))


if __name__ == "__main__":
    main()
