"""``slumpwarp calibrate OBSERVATIONS.toml --out POSTERIOR.zarr``: the posterior of delta and
phi (and eps) from observed deposits (docs/calibration.md)."""

from __future__ import annotations

import json
from pathlib import Path

from ..calibration import calibrate, load_observations, write_posterior
from ..calibration.observations import MAX_MEMBERS, MIN_MEMBERS
from ..calibration.sampler import check_members
from ..calibration.store import check_posterior_output
from ..core.parameters import ParameterError
from .options import add_device, add_json, add_output


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="posterior of delta and phi from observed deposits",
                       description="Adaptive importance sampling (population Monte Carlo) of the friction "
                                   "angles from an observations file; weighted posterior samples in a zarr "
                                   "store (docs/calibration.md).")
    p.add_argument("observations", help="observations TOML (format: docs/calibration.md)")
    add_output(p, "--out", "POSTERIOR.zarr", "posterior store to write", required=True)
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing posterior store (an ensemble store is never replaced)")
    add_device(p, default="cpu", accepts=("cpu", "cuda", "cuda:N"))
    # parsed here, not by argparse, so that 1e8 is read as a count and refused in one line
    p.add_argument("--members", metavar="N",
                   help=f"members per round, {MIN_MEMBERS} to {MAX_MEMBERS:g} and what fits the memory "
                        "(overrides [sampler] members)")
    p.add_argument("--rounds", type=int, help="adaptive rounds (overrides [sampler] rounds)")
    p.add_argument("--seed", type=int, help="seed (overrides [sampler] seed)")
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
    members = _member_count(args.members)
    if args.rounds is not None and args.rounds < 1:
        raise ParameterError(f"--rounds = {args.rounds} must be at least 1")
    obs = load_observations(args.observations)
    out = Path(args.out)
    # refused before any sampling (calibrate then sizes one round before drawing it)
    check_posterior_output(out, args.overwrite)
    device = None if args.device == "auto" else args.device
    post = calibrate(obs, device, members=members, rounds=args.rounds, seed=args.seed)
    write_posterior(out, post, overwrite=args.overwrite)
    summary = post.summary()
    if args.json:
        print(json.dumps({"observations": str(args.observations), "out": str(out), "ess": post.ess,
                          "round_ess": post.round_ess, "members": int(post.weights.size), "summary": summary,
                          "warnings": post.warnings}))
        return 0
    print(f"{obs.name}: {obs.material}, {len(obs.experiments)} experiment(s), "
          f"{post.weights.size} members x {len(post.round_ess)} rounds; ESS per round "
          + ", ".join(f"{e:.0f}" for e in post.round_ess))
    print(f"{'parameter':<24} {'mean':>9} {'sd':>9} {'5%':>9} {'50%':>9} {'95%':>9}")
    for name, s in summary.items():
        print(f"{name:<24} {s['mean']:9.4f} {s['sd']:9.4f} {s['q05']:9.4f} {s['q50']:9.4f} {s['q95']:9.4f}")
    if post.warnings:
        print(f"{len(post.warnings)} warning(s) above: this posterior may be falsely precise "
              "(docs/calibration.md, \"When the model cannot reach the observations\")")
    print(f"posterior samples with weights: {out}")
    return 0
