"""t_wall_arrest eps^2 on halving grids, with the observed order on every triple
(docs/numerics.md, "the wall-arrest time, resolved inside the step").

    python scripts/wall_arrest_convergence.py [--eps 0.2 0.3 0.5 0.7 0.8]
        [--cells 25 50 100 200 400] [--precision float64] [--device cpu] [--json FILE]

Each grid solves the eps members in one batch and stops them at t = 1.75 / eps^2, soon after
their wall cell stopped (t_wall_arrest does not depend on t_max beyond it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.solver import SlumpSolver

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validation import triple_orders  # noqa: E402  (validation.md's order of a grid triple)


def wall_arrest_times(eps: np.ndarray, cells: int, precision: str, device: str) -> np.ndarray:
    """t_wall_arrest of the members ``eps`` at ``cells`` per lock, shape (member,)."""
    solver = SlumpSolver(MemberParameters.from_eps(eps, t_max=1.75 / eps ** 2),
                         Numerics(cells_per_lock=cells, precision=precision), device)
    solver.run()
    return solver.member_state.t_wall_arrest.numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eps", type=float, nargs="+", default=[0.2, 0.3, 0.5, 0.7, 0.8])
    ap.add_argument("--cells", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--precision", default="float64", choices=("float32", "float64"))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", help="write the times and orders here")
    args = ap.parse_args()
    eps = np.array(args.eps)
    rows = []
    for n in args.cells:
        t0 = time.perf_counter()
        rows.append(wall_arrest_times(eps, n, args.precision, args.device) * eps ** 2)
        print(f"{n:5d} cells/lock: " + " ".join(f"{v:.6f}" for v in rows[-1])
              + f"  ({time.perf_counter() - t0:.1f} s)", flush=True)
    table = np.array(rows)
    result = {"eps": args.eps, "cells": args.cells, "precision": args.precision,
              "device": args.device, "t_wall_eps2": table.tolist(),
              "orders": [triple_orders(table[:, k]) for k in range(eps.size)]}
    for e, p in zip(args.eps, result["orders"]):
        print(f"eps = {e}: orders " + ", ".join(f"{x:.2f}" for x in p))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
