"""``slumpwarp solve``: deterministic runs, dimensionless (--eps) or dimensional (--material)."""

from __future__ import annotations

import argparse
import json
import sys

from .parameters import MATERIALS, MemberParameters, Numerics, ParameterError, SlumpCase
from .solver import solve

RESULT_KEYS = ("eps", "h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop",
               "mass_error", "status")


def add_numerics_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cells-per-lock", type=int, default=100, help="grid cells per lock length")
    p.add_argument("--cfl", type=float, default=0.45, help="CFL number, in (0, 0.5]")
    p.add_argument("--precision", choices=("float32", "float64"), default="float64")
    p.add_argument("--device", default="auto", help="auto (CUDA if present), cpu, cuda, cuda:N")


def numerics_from(args) -> Numerics:
    return Numerics(cells_per_lock=args.cells_per_lock, cfl=args.cfl, precision=args.precision)


def register(sub) -> None:
    p = sub.add_parser("solve", help="solve one or more deterministic slumps",
                       description="Dimensionless problem (2.8-2.9) with --eps, or a dimensional "
                                   "case with --material (SI units in the output).")
    p.add_argument("--eps", type=float, nargs="+", help="dimensionless runs, one member per eps")
    p.add_argument("--material", choices=sorted(MATERIALS), help="a Table I material")
    p.add_argument("--slope-deg", type=float, help="slope angle theta [deg]")
    p.add_argument("--lock-length", type=float, help="x0 [m]")
    p.add_argument("--lock-height", type=float, help="h0 [m]")
    p.add_argument("--area", type=float, help="lock area per unit width x0*h0 [m^2] (with --aspect-ratio)")
    p.add_argument("--aspect-ratio", type=float, help="a = h0/x0 (with --area)")
    p.add_argument("--chute-length", type=float, default=3.0, help="chute length [m] (default 3)")
    p.add_argument("--delta-deg", type=float, help="override the material's bed friction angle")
    p.add_argument("--phi-deg", type=float, help="override the material's internal friction angle")
    p.add_argument("--K", type=float, help="fixed Earth-pressure coefficient (default: eq. 2.11)")
    p.add_argument("--K-mode", choices=("active", "passive"), default="active",
                   help="branch of eq. 2.11 when --K is not given")
    add_numerics_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-deposit", action="store_true", help="leave the deposit profile out of --json")
    p.set_defaults(func=run_solve)


def run_solve(args) -> int:
    numerics = numerics_from(args)
    if (args.eps is None) == (args.material is None):
        raise ParameterError("give either --eps (dimensionless) or --material (dimensional)")
    extra = []
    scales = None
    if args.eps is not None:
        members = MemberParameters.from_eps(args.eps)
    else:
        for name in ("slope_deg",):
            if getattr(args, name) is None:
                raise ParameterError(f"--{name.replace('_', '-')} is required with --material")
        case = SlumpCase.from_material(
            args.material, args.slope_deg, lock_length=args.lock_length,
            lock_height=args.lock_height, area=args.area, aspect_ratio=args.aspect_ratio,
            delta_deg=args.delta_deg, phi_deg=args.phi_deg, chute_length=args.chute_length,
            K_mode="fixed" if args.K is not None else args.K_mode, K_value=args.K)
        members = MemberParameters.from_cases([case])
        scales = [case.scales]
        extra = [{"K": case.K, "eps": case.eps, "material": case.material}]
    result = solve(members, numerics, device=args.device)
    records = result.records(scales, include_deposit=not args.no_deposit)
    for rec, more in zip(records, extra):
        rec.update(more)
    if args.json:
        json.dump({"units": "SI" if scales else "dimensionless", "precision": result.precision,
                   "device": result.device, "members": records}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    units = "m, s" if scales else "dimensionless"
    print(f"# {len(records)} member(s), {result.precision} on {result.device}; units: {units}")
    header = ("eps", "h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "mass_error", "status")
    print("  ".join(f"{h:>13}" for h in header))
    for rec in records:
        cells = [rec[k] for k in header]
        print("  ".join(f"{c:>13}" if isinstance(c, str) else
                        (f"{'-':>13}" if c is None else f"{c:13.6g}") for c in cells))
    return 0
