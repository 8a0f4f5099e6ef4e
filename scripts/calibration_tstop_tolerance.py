"""Does the rate laws' steady-depth tolerance (4a4636e: Rheology.steady_depth_rate, 1e-8 h0 per
unit time by default for mu_i and pouliquen) change the t_stop observable of the model-selection
validation? (docs/calibration.md, "Validation: model selection".)

Draws members from each rate-law model's prior (the validation's geometry: ballotini-100, lock
0.1 m x 0.05 m, chute 1.5 m, slopes 15 and 10 deg, 12 cells per lock, float64) and solves them
twice through sampler.simulate: with the default tolerance and with steady_depth_rate = 0 (the
solver before 4a4636e: a creeping member runs to its time limit). Counts the usable members
(arrested inside the chute in both experiments) and the members whose t_stop, h_inf or runout differ.

    PYTHONPATH=. python scripts/calibration_tstop_tolerance.py [--members 1500] [--cells 12]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform

import numpy as np

from slumpwarp.calibration import models
from slumpwarp.calibration.observations import parse_observations
from slumpwarp.calibration.sampler import simulate
from slumpwarp.calibration.validation import _with_values, base_file
from slumpwarp.core.rheology import Rheology

OBSERVE = {"h_inf_m": 5e-4, "runout_m": 0.01, "t_stop_s": 0.05}


class WithoutTolerance(models.Model):
    """The same model with steady_depth_rate = 0 (no tolerance: creep runs to the time limit)."""

    @property
    def rheology(self):
        return Rheology(law=self.law, shape_factor=self.shape_factor, steady_depth_rate=0.0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1500)
    ap.add_argument("--cells", type=int, default=12)
    ap.add_argument("--slopes", type=float, nargs="+", default=[15.0, 10.0])
    ap.add_argument("--seed", type=int, default=4)
    args = ap.parse_args(argv)
    base = base_file("ballotini-100", tuple(args.slopes), OBSERVE, args.cells, 150, 3)
    probe = parse_observations(_with_values(base, {(j, k): {"h_inf_m": 0.025, "runout_m": 0.2}.get(k, 1.0)
                                                   for j in range(len(args.slopes)) for k in OBSERVE}, OBSERVE))
    rng = np.random.default_rng(args.seed)
    out = {"members": args.members, "cells_per_lock": args.cells, "slopes": args.slopes, "seed": args.seed,
           "machine": platform.machine(), "models": {}}
    for name in ("mu_i", "pouliquen"):
        m = models.MODELS[name]
        plain = WithoutTolerance(**{f.name: getattr(m, f.name) for f in dataclasses.fields(m)})
        mean, sd = m.prior(probe)
        theta = rng.normal(mean, sd, size=(args.members, mean.size))
        extra = {p.name: theta[:, 2 + i] for i, p in enumerate(m.extra)}
        a, ok_a = simulate(probe, theta[:, 0], theta[:, 1], "cpu", m, extra)
        b, ok_b = simulate(probe, theta[:, 0], theta[:, 1], "cpu", plain, extra)
        both = ok_a & ok_b
        row = {"usable_with_tolerance": int(ok_a.sum()), "usable_without": int(ok_b.sum())}
        for key in OBSERVE:
            diff = a[key][both] != b[key][both]
            row[f"{key}_differs"] = int(np.any(diff, axis=1).sum())
            row[f"{key}_max_abs_diff"] = float(np.max(np.abs(a[key][both] - b[key][both]))) if both.any() else 0.0
        out["models"][name] = row
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
