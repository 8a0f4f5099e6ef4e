"""Python API example: the README's Python block as a script, with figures.

    python scripts/example_api.py [--device cpu] [--out DIR] [--no-ensemble]

Runs what the README's block runs (two dimensionless slumps with snapshots, one dimensional
case, the quickstart ensemble through dask, read back with open_results) and writes
DIR/example_profiles.png, DIR/example_evolution.gif and DIR/example_snapshots.nc (netCDF,
when a netCDF engine is installed; otherwise it prints the Dataset only). Run it from the
repository root (the ensemble file is ensembles/quickstart.toml).

The ``if __name__ == "__main__":`` guard at the end is required, here as in the README:
run_ensemble starts dask worker processes, which import this file again.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from slumpwarp import SlumpCase
from slumpwarp.analysis.evolution import ProfileSeries, evolution_animation, profiles_figure, save_animation
from slumpwarp.api import run_slump
from slumpwarp.ensemble.runner import run_ensemble
from slumpwarp.ensemble.storage import open_results


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="auto")
    ap.add_argument("--out", default="out")
    ap.add_argument("--cells-per-lock", type=int, default=50)
    ap.add_argument("--no-ensemble", action="store_true", help="skip the quickstart ensemble (dask)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # as the README: dimensionless members with snapshots
    run = run_slump(eps=[0.5, 0.8], snapshot_times=np.linspace(0.0, 10.0, 11),
                    cells_per_lock=args.cells_per_lock, device=args.device)
    print("h_inf:", run.h_inf, "runout_mass99:", run.runout_mass99, "status:", run.status)
    print("front of member 0 at the snapshot times:", run.snapshots.front[0])
    ds = run.to_dataset()  # dims member, t, x
    print(ds)
    print(ds.sel(t=1.0, method="nearest").snapshot_h)  # the profiles at t = 1

    # as the README: a dimensional case, SI results, snapshot times in s
    case = SlumpCase.from_material("ballotini-100", 10.4, area=0.01, aspect_ratio=1.0)
    run_si = run_slump(case=case, snapshot_times=[0.1, 0.3], device=args.device)
    print("dimensional case: h_inf [m]", run_si.h_inf, "runout [m]", run_si.runout)

    series = [ProfileSeries.from_snapshots(run.snapshots, k, label=f"eps = {e:g}")
              for k, e in enumerate(run.result.eps)]
    profiles_figure(series).savefig(out / "example_profiles.png", dpi=120)
    save_animation(evolution_animation(series[0]), out / "example_evolution.gif")
    try:
        ds.to_netcdf(out / "example_snapshots.nc")
    except (ValueError, ImportError) as err:  # no netCDF engine installed
        print(f"netCDF not written: {err}")

    # as the README: an ensemble file, as `slumpwarp run` (dask worker processes)
    if not args.no_ensemble:
        run_ensemble("ensembles/quickstart.toml", out / "quickstart.zarr", device="cpu", overwrite=True)
        print(open_results(out / "quickstart.zarr"))  # xarray over the zarr store (dask arrays)


if __name__ == "__main__":
    main()
