"""``slumpwarp asymptotic`` and ``slumpwarp curve``: the constants of eq. 2.20 from the
rescaled problem, and the full-model curve h_inf(eps), t_wall_arrest(eps) (Fig. 4's dashed
line) from one batched solve."""

from __future__ import annotations

import json
import sys

import numpy as np

from ..api import member_records
from ..core import initial_states
from ..core.parameters import ParameterError
from ..theory import theory_curves as tc
from .options import add_json, add_output
from .solve import _check_output_path, add_numerics_arguments, numerics_from


def register(sub) -> None:
    p = sub.add_parser("asymptotic", help="the eps -> 0 constants T_s and h_inf / eps^2 (eq. 2.20)",
                       description="Solve the rescaled arrest problem (2.18-2.19) at a fast resolution "
                                   "and report T_s, Hh(0, T_s), h_inf_coefficient = Hh(0,T_s)/T_s and "
                                   "t_s_coefficient = T_s with an error estimate against the converged "
                                   "values of docs/theory.md.")
    p.add_argument("--cell-width", type=float, default=tc.FAST_CELL_WIDTH,
                   help=f"dy of the rescaled grid (default {tc.FAST_CELL_WIDTH})")
    p.add_argument("--T0", type=float, default=tc.FAST_T0, help=f"start time (default {tc.FAST_T0})")
    add_json(p)
    add_output(p, "--plot", "FILE.png", "draw Fig. 2 (Hh and V up to the arrest)")
    p.set_defaults(func=run_asymptotic)

    c = sub.add_parser("curve", help="full-model h_inf(eps) and t_wall_arrest(eps) (Fig. 4, dashed)",
                       description="One batched solve of the dimensionless problem, one member per eps "
                                   f"(geometric grid), with the asymptotes {tc.H_INF_COEFFICIENT:.4f} eps^2 and "
                                   f"{tc.T_S:.4f}/eps^2.")
    c.add_argument("--eps-min", type=float, default=0.2)
    c.add_argument("--eps-max", type=float, default=1.2)
    c.add_argument("--count", type=int, default=11, help="number of eps values (default 11)")
    add_numerics_arguments(c)
    c.set_defaults(cells_per_lock=20)
    add_json(c, "print the member records (as `solve --json`)")
    c.add_argument("--no-deposit", action="store_true", help="leave the deposit profiles out of --json")
    add_output(c, "--plot", "FILE.png", "draw h_inf, t_wall_arrest and their ratios")
    c.set_defaults(func=run_curve)


def run_asymptotic(args) -> int:
    _check_output_path(args.plot, "--plot", (".png", ".pdf", ".svg"))
    consts = tc.asymptotic_constants(args.cell_width, args.T0)
    if args.plot:
        from ..analysis import figures, reference
        from ..theory import rescaled

        arrest, profiles = rescaled.arrest_profiles(
            rescaled.RescaledNumerics(cell_width=args.cell_width, T0=args.T0))
        figures.fig2_rescaled(reference.RescaledSolution(arrest, profiles)).savefig(args.plot, dpi=150)
    if args.json:
        out = {k: getattr(consts, k) for k in ("T_s", "H_hat_wall", "h_inf_coefficient", "t_s_coefficient")}
        out["error_estimate"] = consts.error_estimate
        out["resolution"] = {"cell_width": consts.cell_width, "T0": consts.T0}
        out["paper"] = {"t_s_coefficient": tc.PAPER_T_S, "h_inf_coefficient": tc.PAPER_H_INF_COEFFICIENT}
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    err = consts.error_estimate
    print(f"# rescaled problem (2.18-2.19), dy = {consts.cell_width:g}, T0 = {consts.T0:g}")
    for key, label in (("T_s", "T_s"), ("H_hat_wall", "Hh(0, T_s)"), ("h_inf_coefficient", "h_inf / eps^2"),
                       ("t_s_coefficient", "t_s eps^2")):
        print(f"{label:>14} = {getattr(consts, key):.6f} +- {err[key]:.1e}   "
              f"(converged {err['converged'][key]:.5f})")
    print(f"# paper: t_s = {tc.PAPER_T_S}/eps^2, h_inf = {tc.PAPER_H_INF_COEFFICIENT} eps^2")
    return 0


def run_curve(args) -> int:
    if not (args.eps_min > 0 and args.eps_max >= args.eps_min):
        raise ParameterError(f"--eps-min = {args.eps_min:g}, --eps-max = {args.eps_max:g}: "
                             "need 0 < eps-min <= eps-max")
    if args.count < 1 or (args.count == 1 and args.eps_max != args.eps_min):
        raise ParameterError(f"--count = {args.count} must be >= 1 (>= 2 when eps-min < eps-max)")
    _check_output_path(args.plot, "--plot", (".png", ".pdf", ".svg"))
    eps = np.geomspace(args.eps_min, args.eps_max, args.count)
    curve, result = tc.h_inf_curve(eps, numerics_from(args), device=args.device)
    if args.plot:
        from ..analysis import evolution

        evolution.h_inf_curve_figure(curve, tc.H_INF_COEFFICIENT, tc.T_S,
                                     paper=(tc.PAPER_H_INF_COEFFICIENT, tc.PAPER_T_S)).savefig(args.plot, dpi=150)
    records = member_records(result, include_deposit=not args.no_deposit)
    numerics = numerics_from(args)
    for rec in records:  # the records of `solve --json`, which name the initial state and ends
        rec["initial_state"] = initial_states.describe(initial_states.LockRelease())
        rec["boundaries"] = numerics.boundaries.describe()
    if args.json:
        json.dump({"units": "dimensionless", "precision": result.precision, "device": result.device,
                   "geometry": result.geometry, "cells_per_lock": curve.cells_per_lock,
                   "asymptotes": {"h_inf_coefficient": tc.H_INF_COEFFICIENT, "t_s_coefficient": tc.T_S},
                   "members": records}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"# full model, {curve.cells_per_lock} cells/lock, {result.precision} on {result.device}; "
          f"ratios to h_inf = {tc.H_INF_COEFFICIENT} eps^2 and t_s = {tc.T_S}/eps^2")
    print("  ".join(f"{h:>13}" for h in ("eps", "h_inf", "h_inf ratio", "t_wall_arrest", "t ratio", "status")))
    for k in range(eps.size):
        cells = [eps[k], curve.h_inf[k], curve.h_inf_ratio[k], curve.t_wall_arrest[k], curve.t_wall_ratio[k]]
        print("  ".join(f"{c:13.6g}" for c in cells) + f"  {curve.status[k]:>13}")
    for name, ratio in (("h_inf", curve.h_inf_ratio), ("t_wall_arrest", curve.t_wall_ratio)):
        for d in tc.departures(curve.eps, ratio):
            where = ("never on this grid" if d.eps is None else
                     f"already at eps = {d.eps:.3g} (grid start)" if d.below_grid else f"eps = {d.eps:.3g}")
            print(f"# {name} departs from its asymptote by {100 * d.threshold:g}%: {where}")
    return 0
