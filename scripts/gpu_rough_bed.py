"""Why the rough-bed case of scripts/gpu_agreement.py differs between CPU and CUDA by more than
round-off (h_inf up to 0.49% in float64 on an H200, 2026-12-21), while every other case agrees
to 1e-15.

    python scripts/gpu_rough_bed.py [--device cuda]

Prints one JSON object: (1) the bed's friction field (core/friction_fields.py, computed by
Warp kernels on the solve's device) on CUDA against the CPU's: largest difference; (2) per
member, CPU and CUDA h_inf, steps and status; (3) the same CUDA solve with the CPU's field
copied to the card: if (3) agrees with the CPU to round-off, the field is the cause; (4) for
scale, the CPU solve with one unit in the last place added to 30% of the field's cells.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gpu_agreement  # noqa: E402

from slumpwarp import Numerics  # noqa: E402
from slumpwarp.core import friction_fields, state  # noqa: E402
from slumpwarp.core.solver import SlumpSolver  # noqa: E402


def solve(device: str, field_from=None, perturb: float = 0.0):
    """The rough-bed case on ``device``; ``field_from``: compute the bed field there instead
    (copied to ``device``); ``perturb``: the fraction of field cells moved by one ulp."""
    members, numerics, kwargs = gpu_agreement.rough_bed_case()
    original = friction_fields.friction_increment_field
    rng = np.random.default_rng(0)

    def field(bed, n_cells, dx, dev="cpu"):
        values = original(bed, n_cells, dx, field_from or dev).numpy()
        if perturb:
            moved = rng.random(values.shape) < perturb
            values = np.where(moved, np.nextafter(values, np.where(rng.random(values.shape) < 0.5,
                                                                    -np.inf, np.inf)), values)
        return wp.array(values, dtype=wp.float64, device=dev)

    state.friction_fields.friction_increment_field = field
    try:
        return SlumpSolver(members, Numerics(precision="float64", **numerics), device, **kwargs).run()
    finally:
        state.friction_fields.friction_increment_field = original


def per_member(result) -> dict:
    return {"h_inf": np.asarray(result.h_inf).tolist(), "steps": np.asarray(result.steps).tolist(),
            "status": np.asarray(result.status).tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda")
    args = ap.parse_args(argv)
    members, numerics, kwargs = gpu_agreement.rough_bed_case()
    bed = kwargs["bed"]
    n_cells = int(round(float(np.max(members.domain_length)) * numerics["cells_per_lock"]))
    dx = 1.0 / numerics["cells_per_lock"]
    field_cpu = friction_fields.friction_increment_field(bed, n_cells, dx, "cpu").numpy()
    field_dev = friction_fields.friction_increment_field(bed, n_cells, dx, args.device).numpy()
    cpu = solve("cpu")
    report = {
        "field_max_abs_difference": float(np.max(np.abs(field_cpu - field_dev))),
        "field_cells_differing": int(np.sum(field_cpu != field_dev)),
        "field_cells": int(field_cpu.size),
        "cpu": per_member(cpu),
        "device": per_member(solve(args.device)),
        "device_with_cpu_field": per_member(solve(args.device, field_from="cpu")),
        "cpu_with_one_ulp_on_30pc": per_member(solve("cpu", perturb=0.3)),
    }
    for key in ("device", "device_with_cpu_field", "cpu_with_one_ulp_on_30pc"):
        other = np.asarray(report[key]["h_inf"])
        ref = np.asarray(report["cpu"]["h_inf"])
        report[f"{key}_max_rel_h_inf"] = float(np.nanmax(np.abs(other - ref) / np.abs(ref)))
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
