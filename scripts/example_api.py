"""Python API example: one slump from a script, results and snapshots as NumPy / xarray.

    python scripts/example_api.py [--device cpu] [--out DIR]

Writes DIR/example_profiles.png, DIR/example_evolution.gif and DIR/example_snapshots.nc
(netCDF, when a netCDF engine is installed; otherwise it prints the Dataset only).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from slumpwarp.analysis.evolution import ProfileSeries, evolution_animation, profiles_figure, save_animation
from slumpwarp.api import run_slump


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="auto")
    ap.add_argument("--out", default="out")
    ap.add_argument("--cells-per-lock", type=int, default=50)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    run = run_slump(eps=[0.5, 0.8], snapshot_times=np.linspace(0.0, 10.0, 11),
                    cells_per_lock=args.cells_per_lock, device=args.device)
    print("h_inf:", run.h_inf, "runout_mass99:", run.runout_mass99, "status:", run.status)
    print("front of member 0 at the snapshot times:", run.snapshots.front[0])
    ds = run.to_dataset()  # dims member, time, cell
    print(ds)

    series = [ProfileSeries.from_snapshots(run.snapshots, k, label=f"eps = {e:g}")
              for k, e in enumerate(run.result.eps)]
    profiles_figure(series).savefig(out / "example_profiles.png", dpi=120)
    save_animation(evolution_animation(series[0]), out / "example_evolution.gif")
    try:
        ds.to_netcdf(out / "example_snapshots.nc")
    except (ValueError, ImportError) as err:  # no netCDF engine installed
        print(f"netCDF not written: {err}")


if __name__ == "__main__":
    main()
