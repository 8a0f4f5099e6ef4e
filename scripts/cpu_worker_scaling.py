"""Wall time of a reduced Fig. 4 ensemble with 1 and 2 dask workers on the CPU.

    python scripts/cpu_worker_scaling.py [--members 256]

Prints one JSON object: wall seconds per worker count and the speed-up (two workers
on two cores should give about 2x one).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from slumpwarp.bench.workloads import resized_spec
from slumpwarp.ensemble import load_spec
from slumpwarp.ensemble.runner import run_ensemble


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=256)
    ap.add_argument("--ensemble", default="ensembles/fig4.toml")
    args = ap.parse_args()
    spec = resized_spec(load_spec(args.ensemble), "float64", args.members)
    from dataclasses import replace

    spec = replace(spec, batch_size=max(1, spec.n_members // 16))
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t0 = time.perf_counter()
            run_ensemble(spec, Path(tmp) / f"w{workers}.zarr", device="cpu", workers=workers, progress="none")
            walls[workers] = time.perf_counter() - t0
    print(json.dumps({"members": spec.n_members, "batches": spec.n_batches, "wall_s": walls,
                      "speedup_2_vs_1": walls[1] / walls[2]}))


if __name__ == "__main__":
    main()
