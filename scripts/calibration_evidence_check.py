"""A second estimate of each model's log evidence: deterministic quadrature against the PMC's
importance sampling (issue 28 items 3-4; docs/calibration.md, "Model evidence: cross-checks").

For a model of 2 or 3 parameters, Z = integral of L(theta) prior(theta) d theta is computed by a
tensor-product midpoint rule (calibration.evidence.quadrature_log_evidence) on a box around the
PMC's posterior (its weighted mean and covariance, 2 x wider, +-5 of those widths: +-10 posterior
sd), at n and 2n nodes per direction, through the same forward model (sampler.simulate) and
likelihood; its error is |log Z_2n - log Z_n|. Beside it: the PMC's last-round estimate and the
inverse-variance combination of every round's (evidence.combined_log_evidence), each with its
delta-method se. The box only places the nodes: the quadrature's value does not use the
PMC's weights, and its edge fraction says whether the box holds the posterior.

Validation (the synthetic data sets of scripts/calibration_model_selection.py --seed 0: the first
--sets of its 50 per true model, calibrated with the true model with the same seeds, so the PMC
column is that table's log Z):

    PYTHONPATH=. python scripts/calibration_evidence_check.py --json docs/calibration_model_selection/evidence_check.json
    PYTHONPATH=. python scripts/calibration_evidence_check.py --report docs/calibration_model_selection/evidence_check.json --doc docs/calibration.md

One data set (``--data-set T``) at other settings, or its PMC over many seeds (``--repeat K``):

    PYTHONPATH=. python scripts/calibration_evidence_check.py --models collapse --data-set 4 --members 1000 --rounds 5 --nodes3 24
    PYTHONPATH=. python scripts/calibration_evidence_check.py --models collapse --data-set 4 --repeat 40

An observations file (each of its models, or --models, calibrated as `slumpwarp calibrate` does
with the file's members, rounds and seed; then the quadrature):

    PYTHONPATH=. python scripts/calibration_evidence_check.py --observations ensembles/calibrate_ballotini100.toml --models coulomb
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from slumpwarp.calibration.evidence import RULES, combined_log_evidence, model_log_target, quadrature_log_evidence
from slumpwarp.calibration.models import MODELS, parse_models
from slumpwarp.calibration.observations import load_observations, parse_observations
from slumpwarp.calibration.sampler import calibrate, calibrate_many
from slumpwarp.calibration.validation import base_file, synthetic_data

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibration_model_selection import write_doc  # noqa: E402  (the marker-block writer)

NOISE = {"h_inf_m": 5e-4, "runout_m": 0.01}  # as scripts/calibration_model_selection.py
#: nodes per direction (the coarse rule; the fine one has twice as many), by number of parameters
NODES = {2: 32, 3: 16}
SCALE = 2.0
START, END = "<!-- evidence-check table: start (scripts/calibration_evidence_check.py) -->", \
    "<!-- evidence-check table: end -->"


def check_posterior(post, obs, nodes: dict, device: str, rule: str = "midpoint") -> dict:
    """The three estimates of one posterior's log evidence (module docstring)."""
    model = MODELS[post.model]
    theta = np.column_stack([post.parameters[k] for k in model.parameters])
    keep = post.weights > 0
    w = post.weights[keep] / post.weights[keep].sum()
    mean = w @ theta[keep]
    dev = theta[keep] - mean
    cov = (w[:, None] * dev).T @ dev
    t0 = time.perf_counter()
    q = quadrature_log_evidence(model_log_target(obs, model, device), mean, cov, rule,
                                nodes[len(model.parameters)], SCALE)
    comb, comb_se = combined_log_evidence(post.round_log_evidence, post.round_log_evidence_se)
    return {"model": post.model, "pmc": post.log_evidence, "pmc_se": post.log_evidence_se,
            "rounds": list(post.round_log_evidence), "rounds_se": list(post.round_log_evidence_se),
            "combined": comb, "combined_se": comb_se, "ess": post.ess, "members": int(post.weights.size),
            "quadrature": q, "quadrature_s": time.perf_counter() - t0}


def run_validation(args) -> dict:
    observe = dict(NOISE)
    out = {"models": args.models, "sets": args.sets, "members": args.members, "rounds": args.rounds,
           "cells_per_lock": args.cells, "slopes": args.slopes, "seed": args.seed, "observe": observe,
           "material": args.material, "device": args.device, "machine": platform.machine(), "nodes": NODES,
           "scale": SCALE, "rule": args.rule, "rows": []}
    t0 = time.perf_counter()
    base = base_file(args.material, tuple(args.slopes), observe, args.cells, args.members, args.rounds)
    for name in args.models:
        index = list(MODELS).index(name)
        # the model-selection script's data sets: the same draw of 50 (truths depend on the count)
        truths, files, _ = synthetic_data(base, name, args.of, observe, args.seed, index, args.device)
        which = range(args.sets) if args.data_set is None else [args.data_set]
        obs_list = [parse_observations(files[t]) for t in which]
        seeds = [args.seed * 100_003 + 1_000 * index + t for t in which]
        if args.repeat:
            out["repeat"] = repeat(obs_list[0], name, seeds[0], args)
            logging.info("%s", json.dumps(out["repeat"]))
            continue
        posts = calibrate_many(obs_list, args.device, members=args.members, rounds=args.rounds, seeds=seeds,
                               model=name, allow_empty=True)
        for t, post, obs in zip(which, posts, obs_list):
            row = dict(check_posterior(post, obs, NODES, args.device, args.rule), data_set=t,
                       truth=truths[t].tolist())
            q = row["quadrature"]
            logging.info("%s data set %d: PMC %.3f +- %.3f, combined %.3f +- %.3f, quadrature %.3f +- %.3f "
                         "(%.0f s)", name, t, row["pmc"], row["pmc_se"], row["combined"], row["combined_se"],
                         q["log_evidence"], q["error"], row["quadrature_s"])
            out["rows"].append(row)
            out["wall_s"] = time.perf_counter() - t0
            if getattr(args, "json", None):  # so far (a long run can be reported before its end)
                Path(args.json).write_text(json.dumps(out))
    return out


def repeat(obs, name: str, seed: int, args) -> dict:
    """The PMC's spread over ``args.repeat`` independent seeds (seed + 7919 r, r = 0, 1, ...; r = 0
    is the validation's own) of one data set: mean, its SE and sd of each round's log Z and of
    the combination, against the median delta-method se."""
    seeds = [seed + 7_919 * r for r in range(args.repeat)]
    posts = calibrate_many([obs] * len(seeds), args.device, members=args.members, rounds=args.rounds, seeds=seeds,
                           model=name, allow_empty=True)
    cols = {f"round {r}": ([p.round_log_evidence[r] for p in posts], [p.round_log_evidence_se[r] for p in posts])
            for r in range(args.rounds)}
    comb = [combined_log_evidence(p.round_log_evidence, p.round_log_evidence_se) for p in posts]
    cols["combined"] = ([c[0] for c in comb], [c[1] for c in comb])
    out = {"model": name, "seeds": len(seeds), "members": args.members, "rounds": args.rounds}
    for k, (z, se) in cols.items():
        z = np.array(z)
        out[k] = {"mean": float(z.mean()), "mean_se": float(z.std(ddof=1) / math.sqrt(z.size)),
                  "sd": float(z.std(ddof=1)), "median_se": float(np.median(se))}
    return out


def _z(a, se_a, b, se_b) -> float:
    return (a - b) / math.hypot(se_a, se_b)


def report(res: dict) -> str:
    obs = ", ".join(f"{k} (noise {v:g})" for k, v in res["observe"].items())
    nodes = ", ".join(f"{(2 * n) ** d} nodes ({2 * n}^{d}) against {n ** d}" for d, n in
                      sorted((int(d), n) for d, n in res["nodes"].items()))
    lines = [f"Observing {obs} on slopes {', '.join(f'{s:g}' for s in res['slopes'])} deg ({res['material']}, lock "
             f"0.1 m x 0.05 m, chute 1.5 m, {res['cells_per_lock']} cells per lock, numerical-error term 0); the first "
             f"{res['sets']} synthetic data sets per true model of scripts/calibration_model_selection.py --seed "
             f"{res['seed']}, each calibrated with its true model ({res['members']} members x {res['rounds']} rounds); "
             f"quadrature: {res.get('rule', 'midpoint').replace('_', '-')} rule, {nodes} (2 and 3 parameters), "
             f"box +-{5 * res['scale']:g} posterior sd; "
             f"device {res['device']} ({res['machine']}), {res['wall_s']:.0f} s.\n",
             "| true model | data set | PMC last round: log Z +- se | all rounds combined +- se | quadrature: log Z "
             "+- refinement error | (last - quad) / sigma | (combined - quad) / sigma | ESS | edge fraction |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        q = r["quadrature"]
        lines.append(f"| {r['model']} | {r['data_set']} | {r['pmc']:.3f} +- {r['pmc_se']:.3f} | {r['combined']:.3f} +- "
                     f"{r['combined_se']:.3f} | {q['log_evidence']:.3f} +- {q['error']:.3f} | "
                     f"{_z(r['pmc'], r['pmc_se'], q['log_evidence'], q['error']):+.1f} | "
                     f"{_z(r['combined'], r['combined_se'], q['log_evidence'], q['error']):+.1f} | {r['ess']:.0f} | "
                     f"{q['edge_fraction']:.0e} |")
    lines += ["", "| true model | data sets | \\|z\\| <= 2: last / combined | rms z: last / combined | mean z: last / "
              "combined | median se: last / combined / quadrature |", "|---|---|---|---|---|---|"]
    models = list(dict.fromkeys(r["model"] for r in res["rows"]))
    for name in models + ["all"]:
        rows = [r for r in res["rows"] if name in ("all", r["model"])]
        zl, zc = (np.array([_z(r[k], r[k + "_se"], r["quadrature"]["log_evidence"], r["quadrature"]["error"])
                            for r in rows]) for k in ("pmc", "combined"))
        med = [np.median([r[k] for r in rows]) for k in ("pmc_se", "combined_se")]
        med.append(np.median([r["quadrature"]["error"] for r in rows]))
        lines.append(f"| {name} | {len(rows)} | {int(np.sum(np.abs(zl) <= 2))} / {int(np.sum(np.abs(zc) <= 2))} | "
                     f"{np.sqrt(np.mean(zl ** 2)):.2f} / {np.sqrt(np.mean(zc ** 2)):.2f} | {zl.mean():+.2f} / "
                     f"{zc.mean():+.2f} | {med[0]:.3f} / {med[1]:.3f} / {med[2]:.3f} |")
    lines.append("\nz = (PMC - quadrature) / sigma, sigma the PMC's se and the quadrature's refinement error in "
                 "quadrature: rms z near 1 and mean z near 0 when the stated errors are right and neither estimate is "
                 "biased.\n")
    return "\n".join(lines)


def run_file(args) -> list[dict]:
    obs = load_observations(args.observations)
    models = parse_models(args.models if args.models else (obs.models or ("coulomb",)), obs)
    rows = []
    for m in models:
        post = calibrate(obs, args.device, model=m)
        row = check_posterior(post, obs, NODES, args.device, args.rule)
        q = row["quadrature"]
        print(f"{m.name:<16} PMC last round {row['pmc']:.3f} +- {row['pmc_se']:.3f}   all rounds "
              f"{row['combined']:.3f} +- {row['combined_se']:.3f}   quadrature {q['log_evidence']:.3f} +- "
              f"{q['error']:.3f} ({q['nodes'][1]} nodes, edge fraction {q['edge_fraction']:.0e})")
        rows.append(row)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--observations", help="an observations TOML: check its models' evidence instead")
    ap.add_argument("--models", nargs="+", default=None, choices=list(MODELS))
    ap.add_argument("--sets", type=int, default=3, help="data sets per true model")
    ap.add_argument("--data-set", type=int, default=None, help="only this data set of each model")
    ap.add_argument("--repeat", type=int, default=0,
                    help="with --data-set: its PMC over this many seeds (the spread of log Z), no quadrature")
    ap.add_argument("--of", type=int, default=50, help="the model-selection script's --n (its draw of truths)")
    ap.add_argument("--members", type=int, default=150)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cells", type=int, default=12, help="cells per lock")
    ap.add_argument("--slopes", type=float, nargs="+", default=[15.0, 10.0])
    ap.add_argument("--material", default="ballotini-100")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nodes2", type=int, default=NODES[2], help="coarse nodes per direction, 2 parameters")
    ap.add_argument("--nodes3", type=int, default=NODES[3], help="coarse nodes per direction, 3 parameters")
    ap.add_argument("--rule", default="midpoint", choices=list(RULES),
                    help="the quadrature rule (gauss_hermite: for comparison; it does not converge on the "
                         "quantised runout's step-function likelihood)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--report", help="print (and with --doc write) the table of this JSON result")
    ap.add_argument("--doc", help="markdown file to write the table into (between the markers)")
    args = ap.parse_args(argv)
    NODES.update({2: args.nodes2, 3: args.nodes3})
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for name in ("slumpwarp.calibration.sampler", "slumpwarp.core.parameters"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if args.report:
        text = report(json.loads(Path(args.report).read_text()))
        print(text)
        if args.doc:
            write_doc(Path(args.doc), text, START, END)
        return
    if args.observations:
        rows = run_file(args)
        if args.json:
            Path(args.json).write_text(json.dumps(rows))
        return
    args.models = args.models or ["coulomb", "mu_i", "pouliquen", "collapse"]
    res = json.loads(json.dumps(run_validation(args)))
    if args.json:
        Path(args.json).write_text(json.dumps(res))
    if res["rows"]:
        print(report(res))


if __name__ == "__main__":
    main()
