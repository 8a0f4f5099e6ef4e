"""Does runout_mass99 converge at first order? (issue 24: "runout_mass99 converges at order
>= 0.9"; docs/mass99_note.md reads the numbers.)

    python scripts/mass99_convergence.py run [--eps 0.3 0.5 0.7 0.8 1.0] [--cells 25 ... 800]
        [--fine-cells 1600 --fine-min-eps 0.5] [--refined-eps 0.3 --refined-cells 100 ... 800]
        [--json docs/mass99_convergence_cpu.json]
    python scripts/mass99_convergence.py table [--json ...]

``run`` solves ``MemberParameters.from_eps([eps])`` with ``Numerics(cells_per_lock=n)``
(default Numerics otherwise: float64, CFL 0.45, start_refinement 1) on the CPU, one member per
solve (a member's result does not depend on the batch: these rows equal docs/validation.md's),
and, at ``--refined-eps``, the same with ``start_refinement = 8`` (docs/numerics.md, "The dry
tip"), which removes most of the lock release's start-up error. Each row is appended to the
JSON as soon as it is done; rows already there are skipped, so an interrupted run resumes and
extra grids (``--eps 0.3 --cells 1600``) can be added later. Besides docs/validation.md's
quantities each row holds the deposit's mass-quantile positions x_f (the position holding the
fraction f of the mass; runout_mass99 is x_0.99) for f = 0.5 ... 0.999, which shows whether an
order below 1 belongs to the thin tail or to the whole deposit.

``table`` prints markdown: per eps and r the values per grid, the observed order of
scripts/validation.py's ``observed`` on each triple of successive grids, and Richardson limits
from 100/200/400, 200/400/800 (and 400/800/1600) with an error estimate, the difference between
the finest two triples' limits.

Default run (2-core VM, niced, one core): about 10 minutes, most of it eps = 0.3 at 800
cells per lock (r = 1 and 8, about 200 s each). eps = 0.2 is left out (400 cells per lock
alone is about 570 s; its 25-400 values are docs/validation.md's).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from start_convergence import load, solve_row  # noqa: E402  (the same solve and JSON rows)
from validation import observed  # noqa: E402  (same order / Richardson definition)

FRACTIONS = (0.5, 0.9, 0.95, 0.99, 0.999)


def quantiles(x: np.ndarray, deposit: np.ndarray) -> dict:
    """x_f for FRACTIONS from a deposit on a uniform grid (cell centres x; NaN outside the
    chute), linear within a cell as results.mass_quantile_position (the same function)."""
    from slumpwarp.core.results import mass_quantile_position
    h = np.nan_to_num(np.asarray(deposit, dtype=np.float64))[None, :]
    dx = float(x[1] - x[0])
    return {f"x_{f:g}": float(mass_quantile_position(h, dx, f)[0]) for f in FRACTIONS}


def solve_one(eps: float, cells: int, r: int, save: str | None = None) -> dict:
    """start_convergence's row with the deposit's mass quantiles (``save``: a folder for the
    deposit itself, not part of the JSON)."""
    out, res = solve_row(eps, cells, r)
    out.update(quantiles(res.x, res.deposit[0]))
    if save:
        np.savez_compressed(os.path.join(save, f"deposit_eps{eps:g}_n{cells}_r{r}.npz"),
                            x=res.x, h=res.deposit[0])
    return out


def run(args) -> None:
    rows = load(args.json)
    done = {(row["eps"], row["cells"], row["r"]) for row in rows}
    jobs = [(e, n, 1) for e in args.eps for n in args.cells]
    jobs += [(e, n, 1) for e in args.eps if e >= args.fine_min_eps for n in args.fine_cells]
    jobs += [(e, n, 8) for e in args.refined_eps for n in args.refined_cells]
    jobs = sorted({j for j in jobs if j not in done}, key=lambda j: (j[1], j[0], j[2]))
    from slumpwarp.core.solver import init_warp
    init_warp()
    solve_one(0.8, 8, 1)  # compile outside the timings
    for eps, cells, r in jobs:
        row = solve_one(eps, cells, r, args.save_deposits)
        rows.append(row)
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
        print(f"eps {eps} cells {cells} r {r}: {row['wall_s']:.1f} s, mass99 "
              f"{row['runout_mass99']:.7g} {row['status']}", file=sys.stderr, flush=True)
    table(args)


def order_and_limit(values: list[float]) -> tuple[float, float]:
    p, limit = observed(values)
    return p, (limit if np.isfinite(p) else float("nan"))


def table(args) -> None:
    rows = load(args.json)
    eps_r = sorted({(row["eps"], row["r"]) for row in rows})
    grids = sorted({row["cells"] for row in rows})
    out = ["| eps | r | quantity | " + " | ".join(map(str, grids)) + " | p per triple (finest grid of the triple) "
           "| Richardson 100/200/400 | 200/400/800 | 400/800/1600 | limit ± error |",
           "|---" * (len(grids) + 8) + "|"]
    quantities = {"mass99": lambda w: w["runout_mass99"],
                  "h_inf/eps^2": lambda w: w["h_inf"] / w["eps"] ** 2,
                  "t_wall*eps^2": lambda w: w["t_wall_arrest"] * w["eps"] ** 2}
    quantities.update({f"x_{f:g}": (lambda w, f=f: w[f"x_{f:g}"]) for f in FRACTIONS if f != 0.99})
    for eps, r in eps_r:
        by_n = {w["cells"]: w for w in rows if w["eps"] == eps and w["r"] == r}
        ns = sorted(by_n)
        for name, f in quantities.items():
            vals = {n: f(by_n[n]) for n in ns}
            if not all(np.isfinite(v) for v in vals.values()):
                continue
            orders, limits = [], {}
            for k in range(len(ns) - 2):
                a, b, c = ns[k:k + 3]
                if not (b == 2 * a and c == 2 * b):
                    continue
                p, lim = order_and_limit([vals[a], vals[b], vals[c]])
                orders.append(f"{p:.2f} ({c})")
                limits[c] = lim
            rich = [limits.get(c, float("nan")) for c in (400, 800, 1600)]
            finite = [(c, limits[c]) for c in sorted(limits) if np.isfinite(limits[c])]
            if len(finite) >= 2 and finite[-1][0] == 2 * finite[-2][0]:
                best = f"{finite[-1][1]:.6g} ± {abs(finite[-1][1] - finite[-2][1]):.1g}"
            else:
                best = "–"
            out.append(f"| {eps} | {r} | {name} | " + " | ".join(f"{vals[n]:.7g}" if n in vals else "" for n in grids)
                       + " | " + ", ".join(orders) + " | "
                       + " | ".join(f"{v:.6g}" if np.isfinite(v) else "–" for v in rich) + f" | {best} |")
    print("\n".join(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "table"):
        p = sub.add_parser(name)
        p.add_argument("--json", default="docs/mass99_convergence_cpu.json")
        if name == "run":
            p.add_argument("--eps", type=float, nargs="+", default=[0.3, 0.5, 0.7, 0.8, 1.0])
            p.add_argument("--cells", type=int, nargs="+", default=[25, 50, 100, 200, 400, 800])
            p.add_argument("--fine-cells", type=int, nargs="*", default=[1600],
                           help="extra grids, only at eps >= --fine-min-eps (cheap there)")
            p.add_argument("--fine-min-eps", type=float, default=0.5)
            p.add_argument("--refined-eps", type=float, nargs="*", default=[0.3])
            p.add_argument("--refined-cells", type=int, nargs="*", default=[100, 200, 400, 800])
            p.add_argument("--save-deposits", metavar="DIR", help="also write each deposit (x, h) as .npz")
    args = ap.parse_args()
    run(args) if args.cmd == "run" else table(args)


if __name__ == "__main__":
    main()
