"""Per-case and overall statistics of an ensemble store, as lazy dask reductions.

    ds = storage.open_results("fig4.zarr")
    summary = summarize(ds)          # two dask.compute passes over the member arrays
    summary.to_dict()                # the JSON of ``slumpwarp summarize --json``

Nothing here loads a member-dimension array whole: every statistic is a dask
reduction over the store's member chunks (so a store larger than memory works,
and a dask.distributed client, when one is active, does the work). The only
eager reads are the (case,) arrays.

Which members enter each statistic (``QUANTITIES``): the deposit quantities
(h_inf, runout, t_stop and their scaled forms) use ARRESTED members only, with
a finite value; ``eps`` uses every member that was run (status >= 0), so left-
chute members (delta <= theta: eps < 0) are in it. Every status is counted
(``status_counts``, plus ``not_run`` for members of unfinished batches) and
every statistic reports its own ``count``.

Quantiles (linear interpolation, NumPy's default): exact when a group has at
most ``EXACT_QUANTILE_MAX_MEMBERS`` members -- the group's column is gathered
into one chunk (8 bytes a member) and passed to ``np.nanpercentile``;
approximate above that (``dask.array.percentile``, which merges per-chunk
percentiles). ``GroupStatistics.quantile_method`` says which was used.

Sensitivity (which sampled input explains the variance of h_inf and runout):
``S1``, a first-order variance-based (Sobol) index estimated as the bias-
corrected correlation ratio: the input's range is cut into equal-width bins,
S1 = (SS_between - (B - 1) SS_within / (N - B)) / SS_total over the B occupied
bins (clipped at 0); and ``r2``, the squared Pearson correlation (the share of
variance a straight line in that input explains). Both are reported for every
input that varies within the group; inputs derived from each other (area and
aspect ratio vs. lock length and height) are not independent, so the indices
need not sum to 1.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import dask
import dask.array as da
import numpy as np
import xarray as xr

from ..parameters import GRAVITY
from ..solver import Status

log = logging.getLogger(__name__)

QUANTILES = (0.05, 0.25, 0.50, 0.75, 0.95)
EXACT_QUANTILE_MAX_MEMBERS = 1 << 22  # ~4M members: 32 MiB for one gathered column
HISTOGRAM_BINS = 20
SENSITIVITY_MAX_BINS = 16
SENSITIVITY_MEMBERS_PER_BIN = 20

Membership = Literal["arrested", "run"]
QuantileMethod = Literal["auto", "exact", "approximate"]


@dataclass(frozen=True)
class Quantity:
    units: str
    long_name: str
    members: Membership


#: Statistics computed for each group. Dimensional ones in SI units.
QUANTITIES: dict[str, Quantity] = {
    "h_inf": Quantity("m", "deposit depth at the back wall", "arrested"),
    "h_inf_over_h0": Quantity("1", "h_inf / h0", "arrested"),
    "runout": Quantity("m", "runout from the back wall (depth-threshold front)", "arrested"),
    "runout_eps3": Quantity("1", "runout eps^3 / x0", "arrested"),
    "t_stop": Quantity("s", "time the whole layer came to rest", "arrested"),
    "eps": Quantity("1", "friction number eps (eq. 2.10), every member run", "run"),
    "eps_arrested": Quantity("1", "friction number eps of the arrested members", "arrested"),
}

#: Sampled inputs considered for the sensitivity indices (those that vary in a group are used).
SAMPLED_INPUTS = ("slope_deg", "lock_length", "lock_height", "area", "aspect_ratio",
                  "chute_length", "delta_deg", "phi_deg")
SENSITIVITY_TARGETS = ("h_inf", "runout")

STATUS_NAMES = tuple(s.name.lower() for s in Status)
NOT_RUN = "not_run"


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Histogram:
    """Counts per bin, shape (bin,), and the bin edges, shape (bin + 1,)."""

    edges: np.ndarray
    counts: np.ndarray


@dataclass(frozen=True)
class QuantityStatistics:
    """One quantity over one group's members (those named by ``Quantity.members``, finite).

    ``std`` is the sample standard deviation (ddof = 1); NaN where count < 2.
    ``quantiles`` maps each of ``QUANTILES`` to its value.
    """

    count: int
    mean: float
    std: float
    min: float
    max: float
    quantiles: dict[float, float]
    histogram: Histogram | None

    def q(self, p: float) -> float:
        return self.quantiles[p]

    def to_dict(self, units: str, members: str, histogram: bool = True) -> dict:
        out = {"count": self.count, "mean": _num(self.mean), "std": _num(self.std),
               "min": _num(self.min), "max": _num(self.max)}
        out.update({_qname(p): _num(v) for p, v in self.quantiles.items()})
        out["units"] = units
        out["members"] = members
        if histogram and self.histogram is not None:
            out["histogram"] = {"edges": [float(e) for e in self.histogram.edges],
                                "counts": [int(c) for c in self.histogram.counts]}
        return out


@dataclass(frozen=True)
class Sensitivity:
    """Share of a target's variance explained by one input: S1 (binned first-order
    variance-based index, bias corrected) and r2 (squared Pearson correlation)."""

    S1: float
    r2: float
    bins: int


@dataclass(frozen=True)
class GroupStatistics:
    """Statistics of one case (``case`` its name) or of the whole ensemble (case "all")."""

    case: str
    material: str | None
    slope_deg: float | None
    aspect_ratio: float | None
    members: int
    status_counts: dict[str, int]
    quantities: dict[str, QuantityStatistics]
    sensitivity: dict[str, dict[str, Sensitivity]]
    quantile_method: Literal["exact", "approximate"]

    def __getitem__(self, name: str) -> QuantityStatistics:
        return self.quantities[name]

    def to_dict(self, histogram: bool = True) -> dict:
        out = {"case": self.case, "members": self.members, "status_counts": dict(self.status_counts)}
        if self.material is not None:
            out.update(material=self.material, slope_deg=self.slope_deg, aspect_ratio=self.aspect_ratio)
        for name, q in self.quantities.items():
            out[name] = q.to_dict(QUANTITIES[name].units, QUANTITIES[name].members, histogram)
        out["sensitivity"] = {t: {i: {"S1": _num(s.S1), "r2": _num(s.r2), "bins": s.bins}
                                  for i, s in per.items()} for t, per in self.sensitivity.items()}
        out["quantile_method"] = self.quantile_method
        return out


@dataclass(frozen=True)
class Summary:
    """Statistics per case and over all members, with the store's provenance."""

    ensemble_name: str
    store: str | None
    cases: tuple[GroupStatistics, ...]
    all: GroupStatistics
    attrs: dict = field(default_factory=dict)

    @property
    def n_arrested(self) -> int:
        return self.all.status_counts.get("arrested", 0)

    def to_dict(self, histogram: bool = True) -> dict:
        return {"ensemble_name": self.ensemble_name, "store": self.store,
                "quantiles": list(QUANTILES), "std_ddof": 1,
                "membership": {n: q.members for n, q in QUANTITIES.items()},
                "cases": [c.to_dict(histogram) for c in self.cases], "all": self.all.to_dict(histogram),
                **{k: self.attrs[k] for k in ("seed", "precision", "device", "cells_per_lock") if k in self.attrs}}


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _qname(p: float) -> str:
    return f"q{round(100 * p):02d}"


# --------------------------------------------------------------------------- lazy member quantities


def member_quantities(ds: xr.Dataset) -> dict[str, da.Array]:
    """Each quantity as a lazy (member,) dask array, NaN for members outside its membership.

    Results are stored dimensionless (lengths / x0, depths / h0, the paper's time):
    h_inf [m] = h_inf h0, runout [m] = runout x0, t_stop [s] = t_stop x0 / (K g cos(theta) h0)^(1/2).
    """
    status = _dask(ds["status"])
    arrested = status == int(Status.ARRESTED)
    run = status >= 0
    x0, h0 = _dask(ds["lock_length"]), _dask(ds["lock_height"])
    eps = _dask(ds["eps"])
    time_scale = x0 / da.sqrt(_dask(ds["K"]) * GRAVITY * da.cos(da.deg2rad(_dask(ds["slope_deg"]))) * h0)
    h_inf, runout, t_stop = _dask(ds["h_inf"]), _dask(ds["runout"]), _dask(ds["t_stop"])
    values = {
        "h_inf": h_inf * h0,
        "h_inf_over_h0": h_inf,
        "runout": runout * x0,
        "runout_eps3": runout * eps ** 3,
        "t_stop": t_stop * time_scale,
        "eps": eps,
        "eps_arrested": eps,
    }
    masks = {"arrested": arrested, "run": run}
    return {name: da.where(masks[QUANTITIES[name].members], v, np.nan) for name, v in values.items()}


def _dask(var: xr.DataArray) -> da.Array:
    data = var.data
    return data if isinstance(data, da.Array) else da.from_array(np.asarray(data), chunks=-1)


def case_table(ds: xr.Dataset) -> list[dict]:
    """The (case,) arrays, eagerly (small): name, material, nominal slope and aspect ratio, members."""
    first = ds["case_first_member"].values.astype(int)
    n = ds["case_members"].values.astype(int)
    names = [str(s) for s in ds["case_name"].values]
    materials = [str(s) for s in ds["case_material"].values]
    slopes = ds["case_slope_deg"].values.astype(float)
    aspects = ds["case_aspect_ratio"].values.astype(float)
    return [{"name": names[c], "material": materials[c], "slope_deg": float(slopes[c]),
             "aspect_ratio": float(aspects[c]), "rows": slice(int(first[c]), int(first[c] + n[c]))}
            for c in range(len(names))]


# --------------------------------------------------------------------------- the reductions


def summarize(ds: xr.Dataset, *, quantile_method: QuantileMethod = "auto",
              histogram_bins: int = HISTOGRAM_BINS, store: str | None = None) -> Summary:
    """Statistics of every case and of all members (see the module docstring for membership,
    quantile method and sensitivity). Two ``dask.compute`` calls: moments, then quantiles,
    histograms and sensitivity sums (whose bins and centres need the first pass)."""
    values = member_quantities(ds)
    status = _dask(ds["status"])
    inputs = {name: _dask(ds[name]) for name in SAMPLED_INPUTS if name in ds}
    cases = case_table(ds)
    groups = [(c["name"], c["rows"]) for c in cases] + [("all", slice(0, ds.sizes["member"]))]

    first = [_first_pass(values, status, inputs, rows) for _, rows in groups]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN groups give NaN, reported as such
        (first,) = dask.compute(first)
    second = [_second_pass(values, inputs, rows, f, quantile_method, histogram_bins)
              for (_, rows), f in zip(groups, first)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        (second,) = dask.compute(second)

    out = []
    for (name, rows), f, s, meta in zip(groups, first, second, cases + [None]):
        out.append(_group(name, rows, f, s, meta))
    attrs = dict(ds.attrs)
    return Summary(ensemble_name=str(attrs.get("ensemble_name", "")), store=store,
                   cases=tuple(out[:-1]), all=out[-1], attrs=attrs)


def _first_pass(values, status, inputs, rows) -> dict:
    st = status[rows]
    out = {"status": {name: (st == int(s)).sum() for name, s in zip(STATUS_NAMES, Status)}}
    out["status"][NOT_RUN] = (st < 0).sum()
    out["q"] = {}
    for name, v in values.items():
        v = v[rows]
        out["q"][name] = {"count": da.isfinite(v).sum(), "mean": da.nanmean(v), "std": da.nanstd(v, ddof=1),
                          "min": da.nanmin(v), "max": da.nanmax(v)}
    out["inputs"] = {name: {"mean": x[rows].mean(), "min": x[rows].min(), "max": x[rows].max()}
                     for name, x in inputs.items()}
    return out


def _second_pass(values, inputs, rows, first, method: QuantileMethod, bins: int) -> dict:
    n_rows = rows.stop - rows.start
    exact = method == "exact" or (method == "auto" and n_rows <= EXACT_QUANTILE_MAX_MEMBERS)
    out = {"exact": exact, "quantiles": {}, "hist": {}, "sens": {}}
    for name, v in values.items():
        v = v[rows]
        f = first["q"][name]
        if f["count"] == 0:
            continue
        out["quantiles"][name] = _quantiles(v, exact)
        lo, hi = _bin_range(f["min"], f["max"])
        finite = da.isfinite(v)
        out["hist"][name] = da.histogram(da.where(finite, v, lo), bins=bins, range=(lo, hi),
                                         weights=finite.astype(float))[0]
    for target in SENSITIVITY_TARGETS:
        f = first["q"][target]
        n = int(f["count"])
        if n < 3:
            continue
        y = values[target][rows]
        valid = da.isfinite(y)
        yc = da.where(valid, y - f["mean"], 0.0)
        n_bins = int(np.clip(n // SENSITIVITY_MEMBERS_PER_BIN, 2, SENSITIVITY_MAX_BINS))
        per = {}
        for name, x in inputs.items():
            fi = first["inputs"][name]
            if not fi["max"] > fi["min"]:
                continue  # fixed within the group
            x = x[rows]
            xc = da.where(valid, x - fi["mean"], 0.0)
            w = valid.astype(float)
            per[name] = {
                "n_bins": n_bins,
                "count": da.histogram(x, bins=n_bins, range=(fi["min"], fi["max"]), weights=w)[0],
                "sum": da.histogram(x, bins=n_bins, range=(fi["min"], fi["max"]), weights=yc)[0],
                "sx": xc.sum(), "sxx": (xc * xc).sum(), "sxy": (xc * yc).sum(),
            }
        out["sens"][target] = per
    return out


def _quantiles(v: da.Array, exact: bool) -> da.Array:
    """The QUANTILES of the finite values of v, shape (quantile,)."""
    q = 100.0 * np.asarray(QUANTILES)
    if exact:
        gathered = v.rechunk(-1)
        return gathered.map_blocks(lambda b: np.nanpercentile(b, q), chunks=((q.size,),), dtype=float)
    return da.percentile(v[da.isfinite(v)], q)


def _bin_range(lo, hi) -> tuple[float, float]:
    lo, hi = float(lo), float(hi)
    if hi > lo:
        return lo, hi
    pad = 0.5 * abs(lo) * 1e-3 if lo != 0 else 0.5
    return lo - pad, hi + pad


def _group(name, rows, first, second, meta) -> GroupStatistics:
    quantities = {}
    for qname in QUANTITIES:
        f = first["q"][qname]
        count = int(f["count"])
        if count == 0:
            quantities[qname] = QuantityStatistics(0, math.nan, math.nan, math.nan, math.nan,
                                                   {p: math.nan for p in QUANTILES}, None)
            continue
        qs = np.asarray(second["quantiles"][qname], dtype=float)
        lo, hi = _bin_range(f["min"], f["max"])
        edges = np.linspace(lo, hi, len(second["hist"][qname]) + 1)
        quantities[qname] = QuantityStatistics(
            count=count, mean=float(f["mean"]), std=float(f["std"]) if count > 1 else math.nan,
            min=float(f["min"]), max=float(f["max"]),
            quantiles={p: float(v) for p, v in zip(QUANTILES, qs)},
            histogram=Histogram(edges, np.rint(np.asarray(second["hist"][qname])).astype(np.int64)))
    sensitivity = {}
    for target, per in second["sens"].items():
        f = first["q"][target]
        n = int(f["count"])
        sst = float(f["std"]) ** 2 * (n - 1)
        sensitivity[target] = {inp: _sensitivity(s, n, sst) for inp, s in per.items()}
    return GroupStatistics(
        case=name, material=meta["material"] if meta else None,
        slope_deg=meta["slope_deg"] if meta else None, aspect_ratio=meta["aspect_ratio"] if meta else None,
        members=rows.stop - rows.start,
        status_counts={k: int(v) for k, v in first["status"].items()},
        quantities=quantities, sensitivity=sensitivity,
        quantile_method="exact" if second["exact"] else "approximate")


def _sensitivity(s: dict, n: int, sst: float) -> Sensitivity:
    if not sst > 0:
        return Sensitivity(math.nan, math.nan, s["n_bins"])
    counts, sums = np.asarray(s["count"]), np.asarray(s["sum"])
    occupied = counts > 0.5
    b = int(occupied.sum())
    ssb = float(np.sum(sums[occupied] ** 2 / counts[occupied]))
    ssw = max(sst - ssb, 0.0)
    s1 = (ssb - (b - 1) * ssw / (n - b)) / sst if n > b else math.nan
    # Pearson on centred sums (x centred by the group's all-member mean, y by its own mean)
    mx = float(s["sx"]) / n
    vx = float(s["sxx"]) / n - mx * mx
    cov = float(s["sxy"]) / n  # y is centred exactly: sum(yc) = 0
    r2 = cov * cov / (vx * sst / n) if vx > 0 else math.nan
    return Sensitivity(max(s1, 0.0) if math.isfinite(s1) else s1, min(r2, 1.0), b)


def quantity_values(ds: xr.Dataset, name: str, rows: slice | None = None) -> da.Array:
    """One quantity's lazy (member,) values (NaN outside its membership) for ``rows``."""
    v = member_quantities(ds)[name]
    return v if rows is None else v[rows]
