"""CPU against CUDA for every feature the CUDA tests do not reach: the causality rule, rough beds,
the boundaries, the rate laws' steady-depth tolerance, the viscosity closure, the hysteresis law,
the refined start, t_bulk_stop, a member whose state goes bad, each in every kernel shape.

    python scripts/gpu_agreement.py --out DIR        (needs a CUDA device)

The CPU reference is the member shape. For each case and CUDA shape it writes whether statuses,
reasons and step counts are equal and the largest relative difference of h_inf, runout and the
deposit (DIR/gpu_agreement.json), and prints a markdown table. Differences are reported, not
asserted: CUDA may contract a multiply-add that the CPU keeps apart, so a marginal cell can rest
on one and move on the other.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from slumpwarp import MemberParameters, Numerics, solve
from slumpwarp.core.boundaries import Boundaries
from slumpwarp.core.initial_states import Disturbance, UniformLayer
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.core.status import Reason, Status

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rough_bed_rest  # noqa: E402

SHAPES = ("member", "cell", "cell_split")


def retrogressive_case():
    """scripts/retrogressive_failure.py's static layer failing upslope (static_dynamic)."""
    cpl = 20
    x = (np.arange(16 * cpl) + 0.5) / cpl
    members = MemberParameters(np.full(1, 2.0), np.full(1, 1.8), 16.0, 3.0)
    return members, {"cells_per_lock": cpl}, dict(
        initial_depth=np.where(x < 4.0, 1.0, 0.0)[None, :], rheology=Rheology(law="static_dynamic"),
        initial_deposit=True, closure=ClosureParameters(static_increment=np.array([0.25])))


def rough_bed_case():
    cases = rough_bed_rest.cases(12)
    return (rough_bed_rest.members_of(cases, 3.0), {"cells_per_lock": 10},
            dict(bed=rough_bed_rest.bed_for(cases, 0.5)))


def boundary_case(boundaries, initial=None):
    members = MemberParameters([0.3, 0.5], [0.5, 0.5], 3.0, 3.0)
    return members, {"cells_per_lock": 20, "boundaries": boundaries}, dict(initial=initial)


CASES = {
    "lock": lambda: (MemberParameters.from_eps(np.array([0.3, 0.5, 0.8])), {"cells_per_lock": 20}, {}),
    "retrogressive": retrogressive_case,
    "rough_bed": rough_bed_case,
    "periodic": lambda: boundary_case(Boundaries(left="periodic", right="periodic"),
                                      UniformLayer(depth=0.5, velocity=0.7,
                                                   disturbance=Disturbance(2.0, 0.3, 0.05))),
    "inflow": lambda: boundary_case(Boundaries(left="inflow", inflow_depth=0.4, inflow_velocity=0.8,
                                               inflow_until=0.8)),
    "open_wall": lambda: boundary_case(Boundaries(left="open", right="wall")),
    "mu_i_creep": lambda: (MemberParameters(0.0, np.array([0.125, 0.5]), 14.0, 300.0),
                           {"cells_per_lock": 16},
                           dict(rheology=Rheology(law="mu_i"),
                                closure=ClosureParameters(friction_increment=0.3, inertial_scale=0.05))),
    "refined_start": lambda: (MemberParameters.from_eps(np.array([0.3, 0.5, 0.8])),
                              {"cells_per_lock": 20, "start_refinement": 8}, {}),
    "viscous": lambda: (MemberParameters.from_eps(np.array([0.5, 0.8])), {"cells_per_lock": 20},
                        dict(closure=ClosureParameters(viscosity=0.01))),
    "hysteresis": lambda: (MemberParameters(0.0, np.array([0.125, 0.5]), 14.0, 300.0),
                           {"cells_per_lock": 16},
                           dict(rheology=Rheology(law="hysteresis"),
                                closure=ClosureParameters(friction_increment=0.3, static_increment=0.05,
                                                          stop_length=0.05))),
}


def max_rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    both = np.isfinite(a) & np.isfinite(b)
    if np.any(np.isfinite(a) != np.isfinite(b)):
        return float("inf")
    if not np.any(both):
        return 0.0
    scale = np.maximum(np.abs(a[both]), 1e-300)
    return float(np.max(np.abs(a[both] - b[both]) / scale))


def compare(ref, other) -> dict:
    return {"status_equal": bool(np.array_equal(ref.status, other.status)),
            "reason_equal": bool(np.array_equal(ref.reason, other.reason)),
            "steps_equal": bool(np.array_equal(ref.steps, other.steps)),
            "max_rel_h_inf": max_rel(ref.h_inf, other.h_inf),
            "max_rel_runout": max_rel(ref.runout, other.runout),
            "max_rel_t_bulk_stop": max_rel(ref.t_bulk_stop, other.t_bulk_stop),
            "max_abs_deposit": float(np.nanmax(np.abs(ref.deposit - other.deposit))),
            "status": other.status_names()}


def case_rows(precisions, device: str) -> list[dict]:
    rows = []
    for name, build in CASES.items():
        for precision in precisions:
            members, numerics_args, kwargs = build()
            kwargs = {k: v for k, v in kwargs.items() if v is not None}
            ref = solve(members, Numerics(precision=precision, kernel_shape="member", **numerics_args),
                        device="cpu", **kwargs)
            for shape in SHAPES:
                got = solve(members, Numerics(precision=precision, kernel_shape=shape, **numerics_args),
                            device=device, **kwargs)
                rows.append({"case": name, "precision": precision, "shape": shape,
                             "cpu_status": ref.status_names(), **compare(ref, got)})
                print(json.dumps(rows[-1]), flush=True)
    return rows


def fault_rows(device: str) -> list[dict]:
    """A NaN / -0.5 written into one cell of one member after 20 steps, on ``device``."""
    rows = []
    members = MemberParameters.from_eps(np.array([0.8, 0.9, 1.1]), domain_length=6.0)
    for shape in SHAPES:
        for fault, reason in ((float("nan"), Reason.NOT_FINITE), (-0.5, Reason.NEGATIVE_DEPTH)):
            solver = SlumpSolver(members, Numerics(cells_per_lock=8, kernel_shape=shape,
                                                   steps_per_sync=1), device=device)
            solver.advance(20)
            solver.sync()
            h = solver.h.numpy()
            h[1, 3] = fault
            solver.h.assign(h)
            r = solver.run()
            rows.append({"case": f"fault {fault}", "shape": shape,
                         "failed_with_reason": bool(r.status[1] == Status.FAILED and r.reason[1] == reason),
                         "status": r.status_names(), "reason": r.reason_names()})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="folder for gpu_agreement.json")
    ap.add_argument("--precisions", default="float64,float32")
    ap.add_argument("--device", default="cuda", help="against the CPU reference (cpu: the shapes alone)")
    args = ap.parse_args(argv)
    rows = case_rows(args.precisions.split(","), args.device)
    faults = fault_rows(args.device)
    Path(args.out, "gpu_agreement.json").write_text(json.dumps({"cases": rows, "faults": faults}, indent=1))
    print("| case | precision | shape | status/reason/steps equal | max rel h_inf | max rel runout | max abs deposit"
          " | max rel t_bulk_stop |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        equal = "/".join("yes" if r[k] else "no" for k in ("status_equal", "reason_equal", "steps_equal"))
        print(f"| {r['case']} | {r['precision']} | {r['shape']} | {equal} | {r['max_rel_h_inf']:.1e} |"
              f" {r['max_rel_runout']:.1e} | {r['max_abs_deposit']:.1e} | {r['max_rel_t_bulk_stop']:.1e} |")
    for f in faults:
        print(f"| {f['case']} | | {f['shape']} | failed with its reason: {f['failed_with_reason']} | | | | |")


if __name__ == "__main__":
    main()
