"""``slumpwarp calibrate OBSERVATIONS.toml --out POSTERIOR.zarr``: the posterior of delta and
phi (and eps) from observed deposits (docs/calibration.md)."""

from __future__ import annotations

import json
from pathlib import Path

from ..calibration import calibrate, load_observations, write_posterior
from ..core.parameters import ParameterError


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="posterior of delta and phi from observed deposits",
                       description="Adaptive importance sampling (population Monte Carlo) of the friction "
                                   "angles from an observations file; weighted posterior samples in a zarr "
                                   "store (docs/calibration.md).")
    p.add_argument("observations", help="observations TOML (format: docs/calibration.md)")
    p.add_argument("--out", required=True, metavar="POSTERIOR.zarr", help="posterior store to write")
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N (default cpu)")
    p.add_argument("--members", type=int, help="members per round (overrides [sampler] members)")
    p.add_argument("--rounds", type=int, help="adaptive rounds (overrides [sampler] rounds)")
    p.add_argument("--seed", type=int, help="seed (overrides [sampler] seed)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run_calibrate)


def run_calibrate(args) -> int:
    obs = load_observations(args.observations)
    out = Path(args.out)
    if out.parent != Path("") and not out.parent.is_dir():
        raise ParameterError(f"--out {out}: directory {out.parent} does not exist")
    for name in ("members", "rounds"):
        v = getattr(args, name)
        if v is not None and v < (10 if name == "members" else 1):
            raise ParameterError(f"--{name} = {v} must be at least {10 if name == 'members' else 1}")
    device = None if args.device == "auto" else args.device
    post = calibrate(obs, device, members=args.members, rounds=args.rounds, seed=args.seed)
    write_posterior(out, post)
    summary = post.summary()
    if args.json:
        print(json.dumps({"observations": str(args.observations), "out": str(out), "ess": post.ess,
                          "round_ess": post.round_ess, "members": int(post.weights.size), "summary": summary}))
        return 0
    print(f"{obs.name}: {obs.material}, {len(obs.experiments)} experiment(s), "
          f"{post.weights.size} members x {len(post.round_ess)} rounds; ESS per round "
          + ", ".join(f"{e:.0f}" for e in post.round_ess))
    print(f"{'parameter':<24} {'mean':>9} {'sd':>9} {'5%':>9} {'50%':>9} {'95%':>9}")
    for name, s in summary.items():
        print(f"{name:<24} {s['mean']:9.4f} {s['sd']:9.4f} {s['q05']:9.4f} {s['q50']:9.4f} {s['q95']:9.4f}")
    print(f"posterior samples with weights: {out}")
    return 0
