"""The refined start (Numerics.start_refinement) through the package's solver: runout,
runout_mass99, h_inf and t_wall_arrest at a few grids and refinements against a fine
reference, with the cost (docs/numerics.md, "The dry tip ... Landed as an option").

    python scripts/refined_start_accuracy.py [--eps 0.3 0.5 0.8] [--cells 20 40]
        [--refinements 1 4 8] [--reference 160] [--json OUT.json]

Each row is ``slumpwarp.solve(MemberParameters.from_eps([eps]), Numerics(cells_per_lock=n,
start_refinement=r), device="cpu")`` in float64; the reference is the 8x start at
``--reference`` cells/lock (and the plain solver there, for the reference's own error). Cost:
thread-CPU seconds of the whole solve (the start included; time.thread_time, the machine is
shared; the best of a few
repeats) and steps (the result's, which count the start's fine steps; the start's alone in
brackets).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.solver import SlumpSolver

QUANTITIES = ("runout", "runout_mass99", "h_inf", "t_wall_arrest")


def run(eps: float, cells: int, r: int, min_seconds: float = 2.0) -> dict:
    """One solve; its thread-CPU time the best of repeats (up to 5, until
    ``min_seconds`` in all, once for a solve longer than that)."""
    best, total, repeats = np.inf, 0.0, 0
    while repeats < 5 and total < min_seconds or repeats == 0:
        t0 = time.thread_time()
        solver = SlumpSolver(MemberParameters.from_eps([eps]),
                             Numerics(cells_per_lock=cells, start_refinement=r), "cpu")
        result = solver.run()
        seconds = time.thread_time() - t0
        best, total, repeats = min(best, seconds), total + seconds, repeats + 1
    seconds = best
    out = {q: float(getattr(result, q)[0]) for q in QUANTITIES}
    out.update(seconds=seconds, steps=int(result.steps[0]), start_steps=int(solver.start_steps[0]),
               status=result.status_names()[0], mass_error=float(result.mass_error[0]))
    return out


def table(eps_values, cells_values, refinements, reference: int) -> list[dict]:
    rows = []
    run(0.8, 8, 2)  # compile the kernels outside the timings
    for eps in eps_values:
        ref = run(eps, reference, 8)
        rows.append(dict(eps=eps, cells=reference, r=8, reference=True, **ref))
        plain = run(eps, reference, 1)
        rows.append(dict(eps=eps, cells=reference, r=1, reference=False, **plain,
                         **{f"{q}_error": plain[q] / ref[q] - 1.0 for q in QUANTITIES}))
        for cells in cells_values:
            for r in refinements:
                res = run(eps, cells, r)
                rows.append(dict(eps=eps, cells=cells, r=r, reference=False, **res,
                                 **{f"{q}_error": res[q] / ref[q] - 1.0 for q in QUANTITIES}))
    return rows


def markdown(rows: list[dict], reference: int) -> str:
    lines = [f"| eps | cells/lock | r | runout | runout_mass99 | h_inf | t_wall_arrest | "
             f"thread-CPU ms | steps (start's) |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        if row["reference"]:
            vals = [f"{row[q]:.4f}" for q in QUANTITIES]
            label = f"**{row['cells']}** (reference)"
        else:
            vals = [f"{row[q + '_error'] * 100:+.2f}%" for q in QUANTITIES]
            label = str(row["cells"])
        lines.append(f"| {row['eps']} | {label} | {row['r']} | " + " | ".join(vals)
                     + f" | {row['seconds'] * 1e3:.3g} | {row['steps']} ({row['start_steps']}) |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eps", type=float, nargs="+", default=[0.3, 0.5, 0.8])
    ap.add_argument("--cells", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--refinements", type=int, nargs="+", default=[1, 4, 8])
    ap.add_argument("--reference", type=int, default=160)
    ap.add_argument("--json", default=None, help="also write the rows here")
    args = ap.parse_args(argv)
    rows = table(args.eps, args.cells, args.refinements, args.reference)
    print(markdown(rows, args.reference))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
