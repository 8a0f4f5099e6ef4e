"""The same calibration on the CPU and on CUDA, compared (issue 28: "`--device cuda` gives the
same posterior for the same seed").

    python scripts/calibration_devices.py [--members 200] [--rounds 2] [--models coulomb,mu_i]
                                          [--out DIR]

Runs ``run_calibration`` of ensembles/calibrate_ballotini100.toml through the ensemble runner
(chunks on one dask worker) once per device with the same seed, then prints one JSON object:
per model and device the wall time, and per model the largest differences between the two
posteriors (samples, log-likelihoods, normalised weights, log evidence). The CPU and CUDA
solvers agree to round-off, not bit for bit (scripts/gpu_agreement.py), so the posteriors are
expected to agree to about the solver's round-off times the likelihood's sensitivity; the
samples of a round depend on the previous round's weights only through the proposal's mean
and covariance, so a round-off change there moves every later sample by round-off too.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def largest_difference(a, b, relative: bool = False) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    both = np.isfinite(a) & np.isfinite(b)
    if not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return float("inf")
    d = np.abs(a[both] - b[both])
    if relative:
        d = d / np.maximum(np.abs(a[both]), 1e-300)
    return float(d.max()) if d.size else 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--models", default="coulomb,mu_i")
    ap.add_argument("--devices", default="cpu,cuda")
    ap.add_argument("--out", type=Path, default=Path("/tmp/calibration_devices"))
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from slumpwarp.calibration.forward import run_calibration
    from slumpwarp.calibration.models import parse_models
    from slumpwarp.calibration.observations import load_observations

    obs = load_observations(ROOT / "ensembles" / "calibrate_ballotini100.toml")
    models = list(parse_models(args.models, obs))
    args.out.mkdir(parents=True, exist_ok=True)
    posteriors, report = {}, {"members": args.members, "rounds": args.rounds, "models": {}}
    for device in args.devices.split(","):
        t0 = time.perf_counter()
        result = run_calibration(obs, args.out / f"{device}.zarr", models, members=args.members,
                                 rounds=args.rounds, seed=11, device=device, workers=1,
                                 progress="none", overwrite=True, cluster_options=(None, None))
        posteriors[device] = result.posteriors
        for post in result.posteriors:
            entry = report["models"].setdefault(post.model, {})
            entry[f"{device}_wall_s"] = round(time.perf_counter() - t0, 1)
            entry[f"{device}_log_evidence"] = post.log_evidence
    devices = list(posteriors)
    if len(devices) == 2:
        for a, b in zip(*posteriors.values()):
            entry = report["models"][a.model]
            entry["delta_deg_max_abs"] = largest_difference(a.delta_deg, b.delta_deg)
            entry["phi_deg_max_abs"] = largest_difference(a.phi_deg, b.phi_deg)
            entry["log_likelihood_max_abs"] = largest_difference(a.log_likelihood, b.log_likelihood)
            entry["weights_max_rel"] = largest_difference(a.weights, b.weights, relative=True)
            entry["log_evidence_abs"] = abs(a.log_evidence - b.log_evidence)
            entry["simulated_max_rel"] = {k: largest_difference(a.simulated[k], b.simulated[k], True)
                                          for k in a.simulated}
            entry["bitwise"] = bool(np.array_equal(a.delta_deg, b.delta_deg)
                                    and np.array_equal(a.weights, b.weights))
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
