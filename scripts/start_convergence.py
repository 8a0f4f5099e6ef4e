"""Convergence of docs/validation.md's quantities with and without the refined start
(Numerics.start_refinement; docs/numerics.md, "The dry tip ... Convergence of the validation
quantities with the refined start"): issue 24's done-when items at r = 1 against r = 8.

    python scripts/start_convergence.py run [--eps 0.3 0.5 0.7 0.8] [--cells 50 100 200]
        [--refinements 1 8] [--json docs/start_convergence_cpu.json]
    python scripts/start_convergence.py table [--json ...]

``run`` solves ``MemberParameters.from_eps([eps])`` with ``Numerics(cells_per_lock=n,
start_refinement=r)`` in float64 on the CPU, one member per solve (a member's result does not
depend on the batch), and appends each row to the JSON file as soon as it is done; rows already
there are skipped, so an interrupted run resumes. ``table`` prints the markdown table from the
JSON: h_inf/eps^2, t_wall_arrest*eps^2 and runout_mass99 per grid, their change from 50 to 200
cells/lock, and the observed order and Richardson limit of scripts/validation.py's ``observed``
(the three finest grids on halving dx, and 50/100/200 where 400 exists too).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validation import observed  # noqa: E402  (same order / Richardson definition)

T_S = 1.278  # the paper's t_s eps^2 (issue 24's T_s)
QUANTITIES = {
    "h_inf/eps^2": lambda row: row["h_inf"] / row["eps"] ** 2,
    "t_wall*eps^2": lambda row: row["t_wall_arrest"] * row["eps"] ** 2,
    "mass99": lambda row: row["runout_mass99"],
}


def solve_row(eps: float, cells: int, r: int):
    """(the JSON row, the SolveResult) of one member of ``eps`` at ``cells`` per lock with
    start_refinement ``r`` (float64, CPU)."""
    from slumpwarp import MemberParameters, Numerics
    from slumpwarp.core.solver import SlumpSolver
    t0, c0 = time.perf_counter(), time.thread_time()
    solver = SlumpSolver(MemberParameters.from_eps([eps]),
                         Numerics(cells_per_lock=cells, start_refinement=r), "cpu")
    result = solver.run()
    out = dict(eps=eps, cells=cells, r=r,
               wall_s=time.perf_counter() - t0, thread_cpu_s=time.thread_time() - c0)
    for q in ("h_inf", "t_wall_arrest", "runout", "runout_mass99", "mass_error"):
        out[q] = float(getattr(result, q)[0])
    out.update(steps=int(result.steps[0]), start_steps=int(solver.start_steps[0]),
               status=result.status_names()[0])
    return out, result


def solve_one(eps: float, cells: int, r: int) -> dict:
    return solve_row(eps, cells, r)[0]


def load(path: str) -> list[dict]:
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    return []


def run(args) -> None:
    rows = load(args.json)
    done = {(row["eps"], row["cells"], row["r"]) for row in rows}
    from slumpwarp.core.solver import init_warp
    init_warp()
    solve_one(0.8, 8, 2)  # compile outside the timings
    for cells in args.cells:
        for eps in args.eps:
            for r in args.refinements:
                if (eps, cells, r) in done:
                    continue
                row = solve_one(eps, cells, r)
                rows.append(row)
                with open(args.json, "w") as f:
                    json.dump(rows, f, indent=1)
                print(f"eps {eps} cells {cells} r {r}: {row['wall_s']:.1f} s wall, "
                      f"h_inf {row['h_inf']:.6g} t_wall {row['t_wall_arrest']:.6g} "
                      f"mass99 {row['runout_mass99']:.6g} {row['status']}", flush=True)


def fmt_order(values) -> str:
    if len(values) < 3:
        return "–"
    p, _ = observed(values)
    return "n/m" if np.isnan(p) else f"{p:.2f}"


def table(args) -> str:
    rows = load(args.json)
    by = {(row["eps"], row["cells"], row["r"]): row for row in rows}
    eps_values = sorted({row["eps"] for row in rows})
    cells_all = sorted({row["cells"] for row in rows})
    triples = [tuple(cells_all[i:i + 3]) for i in range(len(cells_all) - 2)]
    lines = ["| eps | r | quantity | " + " | ".join(f"{n}" for n in cells_all) + " | 50→200 | "
             + " | ".join("p " + "/".join(map(str, t)) for t in triples)
             + " | Richardson, finest three (finest − limit) |",
             "|---" * (len(cells_all) + len(triples) + 5) + "|"]
    for eps in eps_values:
        for r in sorted({row["r"] for row in rows}):
            cells = [n for n in cells_all if (eps, n, r) in by]
            if not cells:
                continue
            for name, f in QUANTITIES.items():
                vals = [f(by[(eps, n, r)]) for n in cells]
                cols = [f"{f(by[(eps, n, r)]):.6g}" if (eps, n, r) in by else "" for n in cells_all]
                change = (f"{(vals[cells.index(200)] / vals[cells.index(50)] - 1) * 100:+.3f}%"
                          if 50 in cells and 200 in cells else "–")
                orders = [fmt_order([vals[cells.index(n)] for n in t]) if set(t) <= set(cells) else "–"
                          for t in triples]
                rich = "–"
                if name == "mass99" and len(vals) >= 3:
                    p, limit = observed(vals)
                    rich = f"{limit:.5g} ({vals[-1] - limit:+.2g})" if not np.isnan(p) else "n/m"
                lines.append(f"| {eps} | {r} | {name} | " + " | ".join(cols)
                             + f" | {change} | " + " | ".join(orders) + f" | {rich} |")
    lines.append("")
    lines.append(f"t_wall·eps² > T_s = {T_S} at every row: "
                 + str(all(row["t_wall_arrest"] * row["eps"] ** 2 > T_S for row in rows)))
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("run", "table"))
    ap.add_argument("--eps", type=float, nargs="+", default=[0.3, 0.5, 0.7, 0.8])
    ap.add_argument("--cells", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--refinements", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--json", default="docs/start_convergence_cpu.json")
    args = ap.parse_args(argv)
    if args.mode == "run":
        run(args)
    else:
        print(table(args))


if __name__ == "__main__":
    main()
