"""``slumpwarp bench``: throughput of the solver on fixed workloads (see slumpwarp.bench.workloads)."""

from __future__ import annotations

import json
import sys

from ..bench import workloads
from ..core.contract import json_float
from .options import add_device, add_json


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmark the solver (throughput, bandwidth fraction, NumPy ratio)",
                       description=workloads.__doc__)
    add_device(p, accepts=("auto", "cpu", "cuda"), what="where the workloads run")
    p.add_argument("--workload", choices=("steps", "fig4", "all"), default="steps")
    p.add_argument("--precision", choices=("float32", "float64", "both"), default="both")
    p.add_argument("--members", type=int, default=None,
                   help="fig4 workload: about this many members (>= 1) instead of the file's (CPU-sized runs)")
    p.add_argument("--ensemble", default=None, metavar="PATH",
                   help="fig4 workload: its ensemble file (default: ensembles/fig4.toml of the package's "
                        "repository, wherever the command runs)")
    add_json(p)
    p.set_defaults(func=run_bench)


def json_safe(value):
    """``value`` with every non-finite float (NaN: not measured) as None, which JSON writes
    as null (NaN and Infinity are not JSON)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) or type(value).__module__ == "numpy" and hasattr(value, "dtype") \
            and value.dtype.kind == "f":
        return json_float(value)
    return value


def run_bench(args) -> int:
    precisions = ("float32", "float64") if args.precision == "both" else (args.precision,)
    report = workloads.run(args.device, args.workload, precisions, args.members, args.ensemble)
    if args.json:
        json.dump(json_safe(report), sys.stdout, indent=1, default=float, allow_nan=False)
        sys.stdout.write("\n")
        return 0
    print(f"# {report['card_or_cpu']} ({report['device']}), warp {report['warp']}")
    print(f"{'variant':<34}{'precision':<10}{'workload':<9}{'updates/s':>12}{'members/s':>12}"
          f"{'wall s':>9}{'of limit':>10}")
    for v in report["variants"]:
        frac = v["fraction_of_bandwidth_limit"]
        print(f"{v['name']:<34}{v['precision']:<10}{v['workload']:<9}{v['member_cell_updates_per_s']:>12.3g}"
              f"{v['members_per_s']:>12.4g}{v['wall_s']:>9.3f}{'' if frac is None else f'{frac:>10.1%}'}")
        if "speedup_vs_numpy_per_core" in v["extra"]:
            e = v["extra"]
            print(f"  NumPy baseline {e['numpy_member_cell_updates_per_s']:.3g} updates/s; "
                  f"Warp/NumPy per core {e['speedup_vs_numpy_per_core']:.2f}x; "
                  f"equal results: {e['numpy_equal_to_solver']}")
        if "speedup_vs_numba_per_core" in v["extra"]:
            e = v["extra"]
            print(f"  numba loop {e['numba_member_cell_updates_per_s']:.3g} updates/s; "
                  f"Warp/numba per core {e['speedup_vs_numba_per_core']:.2f}x; "
                  f"bitwise equal to NumPy: {e['numba_equal_to_numpy']}")
    return 0
