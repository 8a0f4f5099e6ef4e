"""Does the model evidence of `slumpwarp calibrate --models` select the model that made the data?
(issue 28 item 4; docs/calibration.md, "Validation: model selection").

For each true model, N synthetic data sets (truths from that model's prior, solved with it,
Gaussian noise added; slumpwarp.calibration.validation) are calibrated with every candidate
model; the candidate of the highest log evidence is selected. Reported: how often each true
model is selected (with its binomial SE), the confusion counts, the coverage of the true
model's 50% / 90% credible interval of delta and of its 50% / 90% posterior predictive
interval of a fresh replicate measurement, and the Monte Carlo error of log Z (the
delta-method se against the sd over independent seeds). Reproducible from --seed (the table
is bitwise the same on a rerun).

    PYTHONPATH=. python scripts/calibration_model_selection.py --json /tmp/ms.json
    PYTHONPATH=. python scripts/calibration_model_selection.py --observe h_inf_m runout_m t_stop_s --json /tmp/mst.json
    PYTHONPATH=. python scripts/calibration_model_selection.py --observe h_inf_m runout_m profile_m --json /tmp/msp.json
    PYTHONPATH=. python scripts/calibration_model_selection.py --report /tmp/ms.json /tmp/mst.json --doc docs/calibration.md

``profile_m`` observes the deposit depth at PROFILE_X[slope] (noise NOISE["profile_m"] per point).
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import time
from pathlib import Path

import numpy as np

from slumpwarp.calibration.models import MODELS
from slumpwarp.calibration.sampler import calibrate_many
from slumpwarp.calibration.validation import binomial, model_selection

NOISE = {"h_inf_m": 5e-4, "runout_m": 0.01, "runout_mass99_m": 0.01, "t_wall_arrest_s": 0.05, "t_stop_s": 0.05,
         "t_bulk_stop_s": 0.05,
         "profile_m": 5e-4}
#: the deposit profile's points [m] per slope [deg]: from half a lock length off the back wall
#: to the deposit's middle, inside the deposit of every prior draw of every model (the
#: thinnest of 200 draws per model at 12 cells per lock: 4.1 mm at 0.35 m on 15 deg, 8.3 mm at
#: 0.2 m on 10 deg, > 8 sigma), so the depth's noise never meets the bound h >= 0 (the front is
#: the runout's to observe); 0.5 mm per point, as scripts/calibration_coverage.py
PROFILE_X = {15.0: [0.05, 0.15, 0.25, 0.35], 10.0: [0.05, 0.1, 0.15, 0.2]}
START, END = "<!-- model-selection tables: start (scripts/calibration_model_selection.py) -->", \
    "<!-- model-selection tables: end -->"


def run(args) -> dict:
    observe = {k: NOISE[k] for k in args.observe}
    profile_x = None
    if "profile_m" in observe:
        missing = [s for s in args.slopes if s not in PROFILE_X]
        if missing:
            raise SystemExit(f"--observe profile_m: no PROFILE_X for slope(s) {missing}; known: {sorted(PROFILE_X)}")
        profile_x = [PROFILE_X[s] for s in args.slopes]
    out = {"models": args.models, "n": args.n, "members": args.members, "rounds": args.rounds,
           "cells_per_lock": args.cells, "slopes": args.slopes, "seed": args.seed, "observe": observe,
           "material": args.material, "device": args.device, "machine": platform.machine(), "true": {},
           **({"profile_x": profile_x} if profile_x else {})}
    t0 = time.perf_counter()
    for A in args.models:
        t = time.perf_counter()
        r = model_selection(A, args.models, args.n, material=args.material, slopes=tuple(args.slopes),
                            observe=observe, cells=args.cells, members=args.members, rounds=args.rounds,
                            seed=args.seed, device=args.device, profile_x=profile_x)
        row = {"selected": r.selected, "log_evidence": r.log_evidence.tolist(),
               "log_evidence_se": r.log_evidence_se.tolist(),
               "delta_covered": {k: v.tolist() for k, v in r.delta_covered.items()},
               "replicate_covered": {k: v.tolist() for k, v in r.replicate_covered.items()}}
        if args.repeats > 1:  # the sd of log Z over independent seeds, for the first few data sets
            k = min(args.repeat_sets, args.n)
            reps = []
            for rep in range(1, args.repeats):
                posts = calibrate_many(r.observations[:k], args.device, members=args.members, rounds=args.rounds,
                                       seeds=[s + 7_919 * rep for s in r.seeds[:k]], model=A, allow_empty=True)
                reps.append([p.log_evidence for p in posts])
            c = args.models.index(A)
            all_z = np.vstack([r.log_evidence[:k, c], np.array(reps)])
            row["repeat_sd"] = np.std(all_z, axis=0, ddof=1).tolist()
            row["repeat_se"] = r.log_evidence_se[:k, c].tolist()
        row["wall_s"] = time.perf_counter() - t
        logging.info("%s: selected %s (%.0f s)", A, {m: r.selected.count(m) for m in args.models}, row["wall_s"])
        out["true"][A] = row
    out["wall_s"] = time.perf_counter() - t0
    return out


def _cov(flags, p):
    flags = np.asarray(flags, dtype=bool).ravel()
    k, n = int(flags.sum()), flags.size
    se, z = binomial(k, n, p)
    return f"{k}/{n} = {k / n:.2f} (SE {se:.3f}, z {z:+.1f})"


def report(results: list[dict]) -> str:
    lines = []
    for res in results:
        models = res["models"]
        obs = ", ".join(f"{k} (noise {v:g}" + (" per point at x = " + "; ".join(
            f"{', '.join(f'{x:g}' for x in xs)} m" for xs in res["profile_x"]) if k == "profile_m" else "") + ")"
            for k, v in res["observe"].items())
        lines.append(f"Observing {obs} on slopes {', '.join(f'{s:g}' for s in res['slopes'])} deg "
                     f"({res['material']}, lock 0.1 m x 0.05 m, chute 1.5 m); N = {res['n']} synthetic data "
                     f"sets per true model, {res['members']} members x {res['rounds']} rounds per calibration, "
                     f"{res['cells_per_lock']} cells per lock, numerical-error term 0, seed {res['seed']}, "
                     f"device {res['device']} ({res['machine']}), {res['wall_s']:.0f} s.\n")
        lines.append("| true model | selected true (SE at that rate) | " + " | ".join(f"-> {m}" for m in models)
                     + " | median log B (true vs best other) |")
        lines.append("|---|---|" + "---|" * len(models) + "---|")
        for A in models:
            row = res["true"][A]
            n = len(row["selected"])
            k = row["selected"].count(A)
            p = k / n
            se = np.sqrt(p * (1 - p) / n)
            z = np.array([[np.nan if v is None else v for v in r] for r in row["log_evidence"]], dtype=float)
            c = models.index(A)
            others = np.delete(z, c, axis=1)
            lb = np.median(z[:, c] - np.max(others, axis=1)) if others.size else float("nan")
            lines.append(f"| {A} | {k}/{n} = {p:.2f} (SE {se:.2f}) | "
                         + " | ".join(str(row["selected"].count(m)) for m in models) + f" | {lb:+.1f} |")
        lines.append("")
        lines.append("| true model | delta 50% CI covers | delta 90% CI covers | replicate in 50% predictive "
                     "| replicate in 90% predictive | log Z: median delta-method se | log Z: median sd over seeds |")
        lines.append("|---|---|---|---|---|---|---|")
        for A in models:
            row = res["true"][A]
            rse = np.median(row["repeat_se"]) if "repeat_se" in row else float("nan")
            rsd = np.median(row["repeat_sd"]) if "repeat_sd" in row else float("nan")
            lines.append(f"| {A} | {_cov(row['delta_covered']['50'], 0.5)} | {_cov(row['delta_covered']['90'], 0.9)} | "
                         f"{_cov(row['replicate_covered']['50'], 0.5)} | {_cov(row['replicate_covered']['90'], 0.9)} | "
                         f"{rse:.3f} | {rsd:.3f} |")
        n_rep = len(next(iter(res["true"].values())).get("repeat_sd", []))
        lines.append(f"\nSE = sqrt(p (1 - p) / n) at the nominal rate, z = (observed - nominal) / SE. The replicate "
                     "columns pool every observation of every data set (not independent within a data set). "
                     f"Seeds: log Z of the true model over {n_rep} data sets, each calibrated with "
                     "independent seeds.\n")
    return "\n".join(lines)


def write_doc(path: Path, text: str, start: str = START, end: str = END) -> None:
    """Put ``text`` between the markers ``start`` and ``end`` of the document ``path`` (replacing
    what was there; appended with its markers where the document has none)."""
    doc = path.read_text()
    block = f"{start}\n{text}\n{end}"
    if start in doc:
        doc = doc[:doc.index(start)] + block + doc[doc.index(end) + len(end):]
    else:
        doc = doc.rstrip() + "\n\n" + block + "\n"
    path.write_text(doc)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["coulomb", "mu_i", "pouliquen", "collapse"], choices=list(MODELS))
    ap.add_argument("--n", type=int, default=50, help="synthetic data sets per true model")
    ap.add_argument("--members", type=int, default=150)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cells", type=int, default=12, help="cells per lock")
    ap.add_argument("--slopes", type=float, nargs="+", default=[15.0, 10.0])
    ap.add_argument("--observe", nargs="+", default=["h_inf_m", "runout_m"], choices=list(NOISE))
    ap.add_argument("--material", default="ballotini-100")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=4, help="independent seeds for the log Z spread (1: none)")
    ap.add_argument("--repeat-sets", type=int, default=10, help="data sets per true model that are repeated")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--report", nargs="+", help="print (and with --doc write) the tables of these JSON results")
    ap.add_argument("--doc", help="markdown file to write the tables into (between the markers)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for name in ("slumpwarp.calibration.sampler", "slumpwarp.core.parameters"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if args.report:
        text = report([json.loads(Path(p).read_text()) for p in args.report])
        print(text)
        if args.doc:
            write_doc(Path(args.doc), text)
        return
    res = json.loads(json.dumps(run(args)))  # the keys as in a --report of the JSON
    if args.json:
        Path(args.json).write_text(json.dumps(res))
    print(report([res]))


if __name__ == "__main__":
    main()
