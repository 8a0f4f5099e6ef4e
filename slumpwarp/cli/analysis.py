"""``slumpwarp summarize`` (statistics of a store) and ``slumpwarp figures`` (every figure the
store's contents allow). See docs/analysis.md."""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from pathlib import Path

from ..core.contract import POSTERIOR_KIND, SUMMARY_SI_NAMES
from ..core.parameters import ParameterError
from ..ensemble import storage
from .main import UsageError
from .options import add_device, add_json, add_output

log = logging.getLogger(__name__)

TEXT_QUANTITIES = ("h_inf", "h_inf_over_h0", "runout", "runout_eps3", "t_stop", "t_bulk_stop", "eps")

#: summarize reports these quantities in SI: under distinct names (docs/data.md), since in the
#: store and the API ``h_inf``, ``runout``, ``t_stop`` and ``t_bulk_stop`` are in the paper's units (h0, x0, T)
SI_NAMES = SUMMARY_SI_NAMES


def contract_names(summary_dict: dict) -> dict:
    """``Summary.to_dict()`` with the SI quantities renamed (h_inf -> h_inf_m, ...), and a
    ``units`` table: each quantity's pint/CF unit string."""
    def rename(d):
        return {SI_NAMES.get(k, k): v for k, v in d.items()}

    out = dict(summary_dict)
    for key in ("cases", "all"):
        groups = out[key] if key == "cases" else [out[key]]
        renamed = []
        for g in groups:
            g = rename(g)
            if "sensitivity" in g:
                g["sensitivity"] = rename(g["sensitivity"])
            renamed.append(g)
        out[key] = renamed if key == "cases" else renamed[0]
    if "membership" in out:
        out["membership"] = rename(out["membership"])
    if "refailure" in out:
        ref = dict(out["refailure"])
        for key, value in ref.items():
            if isinstance(value, list):
                ref[key] = [rename(g) if isinstance(g, dict) else g for g in value]
            elif isinstance(value, dict):
                ref[key] = rename(value)
        out["refailure"] = ref
    out["units"] = {k: v["units"] for k, v in out["all"].items() if isinstance(v, dict) and "units" in v}
    out["unit_contract"] = "docs/data.md"
    return out


def register(sub) -> None:
    p = sub.add_parser("summarize", help="statistics of an ensemble store, per case and overall",
                       description="Count, mean, standard deviation, quantiles and status counts of "
                                   "h_inf, runout, t_stop, t_bulk_stop and eps (SI units), and which input explains "
                                   "the variance of h_inf and runout; with refailure results, the "
                                   "probability of refailure and the runout extension per case "
                                   "(and variant). Lazy dask reductions.")
    p.add_argument("store", metavar="STORE.zarr")
    add_json(p)
    p.add_argument("--histograms", action="store_true",
                   help="include the histograms (with --json in the JSON object, else as text tables)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="reduce on an existing dask cluster")
    _add_damage_argument(p)
    p.set_defaults(func=summarize_command)

    f = sub.add_parser("figures", help="write every figure the store's contents allow (PNG and PDF)",
                       description="Figs. 4 and 5 with the theory, histograms of h_inf and runout, "
                                   "deposit profiles per (material, slope) group (Figs. 3, 6), and "
                                   "the probability of refailure per case when the store has it.")
    f.add_argument("store", metavar="STORE.zarr")
    add_output(f, "--outdir", "DIR", "directory for the figures (created if missing)", required=True)
    f.add_argument("--no-full-model", action="store_true",
                   help="skip the full-model curve (deterministic solves at the store's resolution "
                        "and precision; seconds on a CPU)")
    add_device(f, default="cpu", accepts=FIGURE_DEVICES, what="where the full-model curve is solved")
    f.add_argument("--theory", action="store_true", help="also Fig. 2 (the rescaled problem)")
    f.add_argument("--scheduler", metavar="ADDRESS", help="reduce on an existing dask cluster")
    _add_damage_argument(f)
    f.set_defaults(func=figures_command)


def _add_damage_argument(p) -> None:
    p.add_argument("--exclude-damaged", action="store_true",
                   help="leave out the finished batches whose chunks are lost or changed (found by "
                        "their digests; counted as not_run) instead of refusing the store")


def _open(path: str, exclude_damaged: bool = False, need_members: bool = False):
    """The store as a Dataset, after checking every finished batch against its digest: a
    damaged store is refused (exit 2) unless ``exclude_damaged``, which counts its damaged
    batches as not run. ``need_members``: refuse a store with no finished member (figures
    of nothing)."""
    from ..ensemble import verify
    if not Path(path).exists():
        raise UsageError(f"store {path!r} does not exist")
    if not (Path(path) / "zarr.json").is_file():
        raise UsageError(f"store {path!r} is not a zarr store (no zarr.json)")
    info = storage.store_summary(path)  # raises ParameterError for a store that is not ours
    if need_members and info["members_done"] == 0:
        raise UsageError(f"store {path!r} has no finished member (0 of {info['members_total']} done): "
                         f"nothing to draw; run `slumpwarp run` on it first")
    damaged = verify.damaged_batches(verify.open_for_verify(path))
    if damaged and not exclude_damaged:
        first = min(damaged)
        raise UsageError(f"store {path!r} is damaged: {len(damaged)} finished batch(es) are lost, "
                         f"changed or unreadable ({verify.ranges(damaged)}; batch {first}: {damaged[first]}); run "
                         f"`slumpwarp verify --repair {path}` and `slumpwarp run` again, or pass "
                         f"--exclude-damaged")
    if not info["complete"]:
        log.warning("%s is incomplete: %d of %d members done; not-run members are counted as not_run",
                    path, info["members_done"], info["members_total"])
    # damaged batches are left out as the store is opened: none of their chunks is read
    ds = storage.open_results(path, exclude_batches=sorted(damaged))
    if damaged:
        members = int(sum(min(ds.attrs["batch_size"], ds.sizes["member"] - b * ds.attrs["batch_size"])
                          for b in damaged))
        print(f"slumpwarp: excluding {len(damaged)} damaged batch(es) ({verify.ranges(damaged)}; "
              f"{members} members, counted as not_run)", file=sys.stderr)
    return ds


def _client(address: str | None):
    if address is None:
        return None
    from distributed import Client
    from ..ensemble.runner import SCHEDULER_CONNECT_TIMEOUT_S, check_scheduler
    check_scheduler(address)
    return Client(address, timeout=f"{4 * SCHEDULER_CONNECT_TIMEOUT_S:g}s")


def _posterior_store(path: str):
    """The arrays and attrs of a posterior store (``slumpwarp calibrate``), or None for any
    other path: summarize and figures dispatch on the store's ``kind`` attr."""
    try:
        attrs = json.loads((Path(path) / "zarr.json").read_text()).get("attributes", {})
    except (OSError, ValueError):
        return None
    if attrs.get("kind") != POSTERIOR_KIND:
        return None
    from ..calibration import read_posterior
    return read_posterior(path)


def summarize_command(args) -> int:
    from ..analysis import posterior, statistics
    post = _posterior_store(args.store)
    if post is not None:  # docs/calibration.md
        s = posterior.posterior_summary(post, store=args.store)
        sys.stdout.write(posterior.summary_json(s) + "\n" if args.json else posterior.format_posterior_summary(s))
        return 0
    ds = _open(args.store, args.exclude_damaged)
    client = _client(args.scheduler)
    try:
        summary = statistics.summarize(ds, store=args.store)
    finally:
        if client is not None:
            client.close()
    if args.json:
        json.dump(contract_names(summary.to_dict(histogram=args.histograms)), sys.stdout)
        sys.stdout.write("\n")
        return 0
    sys.stdout.write(format_summary(summary))
    if args.histograms:
        sys.stdout.write(format_histograms(summary))
    return 0


def format_histograms(summary, width: int = 40) -> str:
    """Text histograms (``summarize --histograms`` without --json): per group (each case, then
    all members) and quantity, one line per bin: its edges, its count and a bar of '#'
    scaled to the group's largest bin."""
    from ..analysis.statistics import QUANTITIES
    lines = []
    for group in list(summary.cases) + [summary.all]:
        for name in TEXT_QUANTITIES:
            h = group[name].histogram
            if h is None or len(h.counts) == 0:
                continue
            units = QUANTITIES[name].units
            lines.append(f"\nhistogram of {SI_NAMES.get(name, name)}{f' [{units}]' if units not in ('', '1') else ''}"
                         f", {group.case}: {int(sum(h.counts))} members in {len(h.counts)} bins")
            top = max(int(max(h.counts)), 1)
            for lo, hi, n in zip(h.edges[:-1], h.edges[1:], h.counts):
                lines.append(f"  {_fmt(float(lo)):>10} - {_fmt(float(hi)):<10} {int(n):>6} "
                             f"{'#' * int(round(width * int(n) / top))}")
    if not lines:
        lines.append("\nhistograms: none (no quantity has a finite value)")
    return "\n".join(lines) + "\n"


def _fmt(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"


def format_summary(summary) -> str:
    """Plain-text table: one block per case and one for all members."""
    from ..analysis.statistics import QUANTITIES
    lines = [f"ensemble {summary.ensemble_name!r}: {summary.all.members} members in {len(summary.cases)} cases "
             f"(quantiles: {summary.all.quantile_method}; std with ddof = 1)"]
    for group in list(summary.cases) + [summary.all]:
        counts = ", ".join(f"{k} {v}" for k, v in group.status_counts.items() if v)
        lines.append(f"\n{group.case}: {group.members} members ({counts})")
        lines.append(f"  {'':<14} {'units':>5} {'n':>6} {'mean':>10} {'std':>10} {'q05':>10} "
                     f"{'q50':>10} {'q95':>10}")
        for name in TEXT_QUANTITIES:
            q = group[name]
            lines.append(f"  {SI_NAMES.get(name, name):<14} {QUANTITIES[name].units:>5} {q.count:>6} {_fmt(q.mean):>10} "
                         f"{_fmt(q.std):>10} {_fmt(q.q(0.05)):>10} {_fmt(q.q(0.5)):>10} {_fmt(q.q(0.95)):>10}")
        for target, per in group.sensitivity.items():
            if per:
                ranked = sorted(per.items(), key=lambda kv: -(kv[1].S1 if math.isfinite(kv[1].S1) else -1))
                text = ", ".join(f"{k} {_fmt(s.S1)} (r2 {_fmt(s.r2)})" for k, s in ranked[:3])
                lines.append(f"  variance of {SI_NAMES.get(target, target)} explained (S1): {text}")
    lines.append("\nh_inf_m, runout_m, t_stop_s, t_bulk_stop_s (SI; the store's h_inf, runout, t_stop, "
                 "t_bulk_stop are in h0, x0 and x0/sqrt(K g cos(theta) h0)): arrested members only; eps: "
                 "every member run.")
    stop_discharge = summary.attrs.get("stop_discharge")
    if summary.t_bulk_stop_note:
        lines.append(f"t_bulk_stop_s: {summary.t_bulk_stop_note}")
    elif stop_discharge is not None:
        lines.append(f"t_bulk_stop_s: the end of the last step with a discharge |q| above stop_discharge = "
                     f"{stop_discharge:g} h0 (K g cos(theta) h0)^(1/2).")
    if summary.refailure is not None:
        lines += format_refailure(summary.refailure)
    elif summary.refailure_note:
        lines.append(f"\nrefailure: not reported ({summary.refailure_note})")
    return "\n".join(lines) + "\n"


def format_refailure(refailure) -> list[str]:
    """Lines of the refailure table: P(refailure) and runout extension [m] per (case, variant)."""
    lines = ["\nrefailure (members run; extension = final runout - runout at the front's first arrest)",
             f"  {'group':<44} {'n':>6} {'P(refail)':>10} {'se':>7} {'95% CI':>15} {'ext n':>6} "
             f"{'ext mean':>10} {'se':>9} {'q05':>10} {'q50':>10} {'q95':>10} {'refail/member':>17} "
             f"{'surges/member':>17}"]
    for g in list(refailure.groups) + [refailure.all]:
        label = g.case if g.variant is None else f"{g.case} / {g.variant}"
        e = g.extension
        ci = f"{_fmt(g.interval[0])}-{_fmt(g.interval[1])}"
        events = [f"{_fmt(mean)} ± {_fmt(1.96 * se)}" for mean, se in (g.refailures, g.surges)]
        lines.append(f"  {label[:44]:<44} {g.members:>6} {_fmt(g.probability):>10} {_fmt(g.standard_error):>7} "
                     f"{ci:>15} {e.count:>6} {_fmt(e.mean):>10} {_fmt(e.mean_standard_error):>9} "
                     f"{_fmt(e.q(0.05)):>10} {_fmt(e.q(0.5)):>10} {_fmt(e.q(0.95)):>10} {events[0]:>17} "
                     f"{events[1]:>17}")
    lines.append("95% CI: Clopper-Pearson (exact binomial); where no member refailed it is 0 to an upper "
                 "bound, not 0. Per member: mean ± 1.96 se (refailures after the front's first arrest; "
                 "surges before it); ext se: the standard error of the mean extension.")
    lines.append("runout extension in m; members stopped at the time limit count (a lower bound).")
    return lines


def _check_outdir(outdir: str) -> None:
    """Create ``outdir`` and make sure a file can be written there, before any work."""
    path = Path(outdir)
    if path.exists() and not path.is_dir():
        raise UsageError(f"--outdir {outdir}: is a file, not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--outdir {outdir}: cannot be created ({err.strerror or type(err).__name__})") from None
    if not storage.probe_writable(path):
        raise UsageError(f"--outdir {outdir}: is not writable")


FIGURE_DEVICES = ("cpu", "cuda", "auto")


def _check_device(device: str) -> str:
    """--device of figures: cpu, cuda or auto; cuda without a GPU is refused before any work."""
    if device not in FIGURE_DEVICES:
        raise UsageError(f"--device = {device!r} is unknown; allowed: {', '.join(FIGURE_DEVICES)}")
    from ..core.solver import resolve_device
    try:
        return resolve_device(device)
    except ParameterError:
        raise UsageError(f"--device = {device!r}: no CUDA device is available here; allowed: cpu, auto") from None


def figures_command(args) -> int:
    from ..analysis import posterior, report
    device = _check_device(args.device)
    _check_outdir(args.outdir)
    post = _posterior_store(args.store)
    if post is not None:  # docs/calibration.md
        for stem in posterior.write_posterior_figures(post, args.outdir):
            print(f"{stem}.png, .pdf, .json (plotted values)")
        return 0
    ds = _open(args.store, args.exclude_damaged, need_members=True)
    t0 = time.perf_counter()
    client = _client(args.scheduler)
    try:
        rep = report.write_store_figures(ds, args.outdir, full_model=not args.no_full_model, device=device)
    finally:
        if client is not None:
            client.close()
    if args.theory:
        rep.written += report.write_theory_figures(args.outdir).written
    for stem in rep.written:
        print(f"{stem}.png, .pdf" + (", .json (plotted values)" if stem.with_suffix(".json").is_file() else ""))
        if stem.name in rep.captions and not args.quiet:
            print(f"  {rep.captions[stem.name]}")
    for name, why in rep.skipped.items():
        print(f"skipped {name}: {why}", file=sys.stderr)
    log.info("figures in %.1f s", time.perf_counter() - t0)
    return 0
