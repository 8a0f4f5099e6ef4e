"""``slumpwarp calibrate OBSERVATIONS.toml --out POSTERIOR.zarr [--models coulomb,mu_i,...]``:
the posterior of delta and phi (and eps, and each model's extra parameters) from observed
deposits, and with several models their evidence (docs/calibration.md)."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from ..calibration import load_observations
from ..calibration.forward import run_calibration
from ..calibration.models import MODELS, parse_models, stop_time_warnings
from ..calibration.observations import MAX_MEMBERS, MIN_MEMBERS
from ..calibration.sampler import check_members
from ..calibration.store import check_posterior_output, partial_path
from ..core.parameters import ParameterError
from ..ensemble import runner
from ..ensemble.runner import EnsembleRunError
from .ensemble import dashboard_options, prepare_cluster_run
from .options import add_cluster, add_device, add_json, add_output

log = logging.getLogger(__name__)


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="posterior of delta and phi from observed deposits",
                       description="Adaptive importance sampling (population Monte Carlo) of the friction "
                                   "angles from an observations file; weighted posterior samples in a zarr "
                                   "store (docs/calibration.md). Each round's members are solved in chunks "
                                   "on a dask cluster, as `slumpwarp run` solves batches; re-running the "
                                   "same command after an interruption resumes from the finished chunks.")
    p.add_argument("observations", help="observations TOML (format: docs/calibration.md)")
    add_output(p, "--out", "POSTERIOR.zarr", "posterior store to write", required=True)
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing posterior store (an ensemble store is never replaced)")
    add_device(p, default="cpu", accepts=("cpu", "cuda", "cuda:N"))
    add_cluster(p, "chunks")
    # parsed here, not by argparse, so that 1e8 is read as a count and refused in one line
    p.add_argument("--members", metavar="N",
                   help=f"members per round, {MIN_MEMBERS} to {MAX_MEMBERS:g} and what fits the memory "
                        "(overrides [sampler] members)")
    p.add_argument("--rounds", type=int, help="adaptive rounds (overrides [sampler] rounds)")
    p.add_argument("--seed", type=int, help="seed (overrides [sampler] seed)")
    p.add_argument("--models", metavar="A,B,...",
                   help="models to fit and compare by their marginal likelihood, comma-separated, from: "
                        + ", ".join(MODELS) + " (overrides the file's models; default coulomb)")
    add_json(p, "print the summary as one JSON object")
    p.set_defaults(func=run_calibrate)


def _member_count(text: str | None) -> int | None:
    """--members as a whole number in [MIN_MEMBERS, MAX_MEMBERS]; 1e5 and 100000 alike."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"--members = {text!r} is not a number; allowed: a whole number in "
                             f"[{MIN_MEMBERS}, {MAX_MEMBERS:g}]") from None
    return check_members(value, "--members")


def run_calibrate(args) -> int:
    if args.scheduler is None and args.workers is not None:
        kind = "cuda" if args.device.startswith("cuda") or (
            args.device == "auto" and runner.resolve_device("auto").startswith("cuda")) else "cpu"
        runner.check_workers(args.workers, kind, name="--workers", what="chunks")
    members = _member_count(args.members)
    if args.rounds is not None and args.rounds < 1:
        raise ParameterError(f"--rounds = {args.rounds} must be at least 1")
    obs = load_observations(args.observations)
    models = parse_models(args.models if args.models is not None else (obs.models or ("coulomb",)), obs)
    for line in stop_time_warnings(models, obs):
        log.warning("%s", line)
    out = Path(args.out)
    # refused before any sampling (calibrate then sizes its chunks before drawing a round)
    check_posterior_output(out, args.overwrite)
    dashboard, on_cluster = dashboard_options(args)
    progress = prepare_cluster_run(args)
    try:
        result = run_calibration(obs, out, models, members=members, rounds=args.rounds, seed=args.seed,
                                 device=args.device, workers=args.workers, scheduler=args.scheduler,
                                 progress=progress, overwrite=args.overwrite,
                                 cluster_options=(dashboard, on_cluster))
    except KeyboardInterrupt:
        where = partial_path(out)
        if where.exists():
            print(f"slumpwarp calibrate: interrupted; finished chunks are saved in {where}. Run the same "
                  f"command again to resume.", file=sys.stderr)
        else:
            print(f"slumpwarp calibrate: interrupted before anything was written to {where}", file=sys.stderr)
        return 130
    except EnsembleRunError as err:
        print(f"slumpwarp calibrate: error: {err}", file=sys.stderr)
        return 1
    posts, evidence = result.posteriors, result.evidence
    warnings = [w for p in posts for w in p.warnings]
    run = result.summary
    chunks = {"members": result.chunk_members, "total": run.batches_total, "run": run.batches_run,
              "already_done": run.batches_skipped, "workers": len(run.workers), "wall_s": run.wall_s}
    if not args.quiet:  # as `run` says what it ran
        print(f"{out}: {len(posts)} model(s) x {len(posts[0].round_ess)} rounds in {run.batches_total} chunks of "
              f"{result.chunk_members} members ({run.batches_run} run now, {run.batches_skipped} already done) "
              f"in {run.wall_s:.1f} s", file=sys.stderr)
    if args.json:
        best = next(p for p in posts if p.model == (evidence["selected"] or posts[0].model))
        print(json.dumps({"observations": str(args.observations), "out": str(out), "ess": best.ess,
                          "round_ess": best.round_ess, "members": int(best.weights.size),
                          "model": best.model, "summary": best.summary(),
                          "models": {p.model: {"ess": p.ess, "round_ess": p.round_ess, "summary": p.summary()}
                                     for p in posts},
                          "model_evidence": evidence, "warnings": warnings, "chunks": chunks}))
        return 0
    for post in posts:
        head = f"{obs.name}: {obs.material}" + (f", model {post.model}" if len(posts) > 1 else "")
        print(f"{head}, {len(obs.experiments)} experiment(s), "
              f"{post.weights.size} members x {len(post.round_ess)} rounds; ESS per round "
              + ", ".join(f"{e:.0f}" for e in post.round_ess))
        print(f"{'parameter':<24} {'mean':>9} {'sd':>9} {'5%':>9} {'50%':>9} {'95%':>9}")
        for name, s in post.summary().items():
            print(f"{name:<24} {s['mean']:9.4f} {s['sd']:9.4f} {s['q05']:9.4f} {s['q50']:9.4f} {s['q95']:9.4f}")
    print(format_evidence(evidence))
    if warnings:
        print(f"{len(warnings)} warning(s) above: this posterior may be falsely precise "
              "(docs/calibration.md, \"When the model cannot reach the observations\")")
    print(f"posterior samples with weights: {out}" + (f" (root: model {evidence['selected']}; every model "
                                                       "under models/)" if len(posts) > 1 else ""))
    return 0


def _num(x, fmt):
    return "-inf" if x is None else format(x, fmt)


def format_evidence(ev: dict) -> str:
    """The model-evidence table of the CLI summary (docs/calibration.md)."""
    rows = ev["models"]
    lines = [f"{'model':<16} {'log Z':>10} {'+-se':>7} {'log B vs best':>14} {'P(model)':>9} {'+-se':>6} "
             f"{'ESS':>6}  covered 50% / 90%"]
    best = ev["selected"]
    for r in rows:
        bf, bse = ev["log_bayes_factor"][r["model"]][best] if best else (None, None)
        lines.append(f"{r['model']:<16} {_num(r['log_evidence'], '10.3f')} {_num(r['log_evidence_se'], '7.3f')} "
                     f"{_num(bf, '14.3f')} {_num(r['probability'], '9.3f')} {_num(r['probability_se'], '6.3f')} "
                     f"{r['ess']:6.0f}  {r['covered50']}/{r['observations']} / {r['covered90']}/{r['observations']}")
    lines.append("log Z: log marginal likelihood (last PMC round, importance weights; se by the delta method); "
                 "P(model): equal prior odds")
    return "\n".join(lines)
