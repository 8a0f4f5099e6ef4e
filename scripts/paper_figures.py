"""Reproduce the paper's Figs. 2-6 end to end from ensembles/fig4.toml.

    python scripts/paper_figures.py                     # reduced, CPU: a few minutes on 2 cores
    python scripts/paper_figures.py --full              # the file as written (10,240 members), GPU

Steps: run the ensemble into a zarr store (resumes if the store holds the same
ensemble text), summarise it (summary.json), then write as PNG and PDF:
Fig. 2 (rescaled problem), Fig. 3 (ballotini-100 deposit profiles, both aspect
ratios, at the slope of the ensemble nearest the paper's 10.4 deg), Fig. 4
(h_inf/h0 against eps^2), Fig. 5 (runout eps^3/x0 against eps), Fig. 6
(ballotini-350 profiles, nearest 18 deg), and the histograms of h_inf and runout.

Reduced size (the default) rewrites the ensemble text: ``--members-per-case``
members in every case (default 8) and ``--cells-per-lock`` (default 20). The
cases, distributions and seed are the file's; a member's inputs come from the
stream (seed, global member index), so the reduced ensemble is a smaller sample
of the same distributions, not a subset of the full run.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from pathlib import Path

from slumpwarp.ensemble import storage
from slumpwarp.analysis import profiles, report, statistics
from slumpwarp.ensemble import parse_spec
from slumpwarp.ensemble.runner import run_ensemble

log = logging.getLogger("paper_figures")

REPO = Path(__file__).resolve().parents[1]
ENSEMBLE = REPO / "ensembles" / "fig4.toml"
#: (figure stem, material, the paper's slope in degrees) of the deposit-profile figures.
PROFILE_FIGURES = (("fig3_deposit_profiles", "ballotini-100", 10.4),
                   ("fig6_deposit_profiles", "ballotini-350", 18.0))


def reduced_text(text: str, members_per_case: int, cells_per_lock: int, batch_size: int) -> str:
    """The ensemble text with every case's ``members``, the total, ``cells_per_lock`` and
    ``batch_size`` replaced (line by line, so the rest of the file stays as written)."""
    n_cases = len(parse_spec(text).cases)
    text = re.sub(r"(?m)^(\s*)members\s*=\s*\d+", rf"\g<1>members = {members_per_case}", text)
    header, sep, rest = text.partition("[")
    header = re.sub(r"(?m)^members\s*=\s*\d+", f"members = {members_per_case * n_cases}", header)
    text = header + sep + rest
    text = re.sub(r"(?m)^cells_per_lock\s*=\s*\d+", f"cells_per_lock = {cells_per_lock}", text)
    text = re.sub(r"(?m)^batch_size\s*=\s*\d+", f"batch_size = {batch_size}", text)
    parse_spec(text)  # still valid
    return text


def profile_groups(ds) -> list[tuple[str, list[str]]]:
    """Figs. 3 and 6: per material, the (material, slope) group nearest the paper's slope."""
    groups = profiles.profile_groups(ds)
    out = []
    for stem, material, slope in PROFILE_FIGURES:
        mine = [g for g in groups if g[0] == material]
        if mine:
            _, s, names = min(mine, key=lambda g: abs(g[1] - slope))
            log.info("%s: %s at %g deg (paper: %g deg), cases %s", stem, material, s, slope, names)
            out.append((stem, names))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--full", action="store_true", help="the ensemble as written (a GPU is advised)")
    p.add_argument("--members-per-case", type=int, default=8, help="reduced size: members per case")
    p.add_argument("--cells-per-lock", type=int, default=20, help="reduced size: cells per lock length")
    p.add_argument("--ensemble", default=str(ENSEMBLE), help="ensemble file (default ensembles/fig4.toml)")
    p.add_argument("--store", help="zarr store (default OUTDIR/fig4[_reduced].zarr)")
    p.add_argument("--outdir", default="paper_figures", help="figures, summary.json and the store")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                   help="default: auto with --full, cpu otherwise")
    p.add_argument("--workers", type=int, default=None, help="dask workers (default: one per core/GPU)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    for name in ("paper_figures", "slumpwarp.runner", "slumpwarp.analysis"):
        logging.getLogger(name).setLevel(logging.INFO)

    outdir = Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    text = Path(args.ensemble).read_text()
    if not args.full:
        text = reduced_text(text, args.members_per_case, args.cells_per_lock,
                            batch_size=max(args.members_per_case * 4, 16))
    store = args.store or str(outdir / ("fig4.zarr" if args.full else "fig4_reduced.zarr"))
    device = args.device or ("auto" if args.full else "cpu")

    t0 = time.perf_counter()
    run = run_ensemble(text, store, device=device, workers=args.workers, progress="log")
    t_run = time.perf_counter() - t0
    ds = storage.open_results(store)
    t1 = time.perf_counter()
    summary = statistics.summarize(ds, store=store)
    (outdir / "summary.json").write_text(json.dumps(summary.to_dict(), indent=1))
    t_stats = time.perf_counter() - t1
    rep = report.write_store_figures(ds, outdir, summary=summary, profile_groups=profile_groups(ds),
                                     device="cpu" if device == "cpu" else "auto")
    rep.written += report.write_theory_figures(outdir).written
    t_total = time.perf_counter() - t0
    for stem in rep.written:
        print(f"{stem}.png, .pdf")
    for name, why in rep.skipped.items():
        print(f"skipped {name}: {why}")
    counts = ", ".join(f"{k} {v}" for k, v in summary.all.status_counts.items() if v)
    print(f"{store}: {summary.all.members} members ({counts}); run {t_run:.1f} s "
          f"({run.batches_run} batches run), statistics {t_stats:.1f} s, total {t_total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
