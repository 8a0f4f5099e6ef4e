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

Refailure (stores with the refailure results, ``summarize_refailure``): per (case,
variant) group and over all members, the probability of refailure (refailure_count > 0)
among the members run (status >= 0), its standard error (p (1 - p) / n)^(1/2) and its 95%
Clopper-Pearson interval (an upper bound above 0 where no member refailed), and the
distribution of ``runout_extension`` [m] (final runout minus the runout when the front
first came to rest, times x0) over the members run whose front came to rest (finite
value). Members stopped at the time limit are in both (their extension is a lower bound).
A store without a bed field in which no member refailed gets no refailure summary
(``Summary.refailure`` None, ``refailure_note`` says why): refailure was not modelled there.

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

from ..core.boundaries import Boundaries
from ..core.contract import json_float
from ..core.parameters import GRAVITY
from ..core.solver import Status

log = logging.getLogger(__name__)

QUANTILES = (0.05, 0.25, 0.50, 0.75, 0.95)
DEFAULT_BOUNDARIES = Boundaries().describe()  # the paper's chute, as a store's attrs name it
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
    "t_bulk_stop": Quantity("s", "end of the last step with a discharge above stop_discharge "
                                 "(grid-converged stop time)", "arrested"),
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

    @property
    def mean_standard_error(self) -> float:
        """The standard error of the mean, std / count^(1/2); NaN where count < 2."""
        return self.std / math.sqrt(self.count) if self.count > 1 else math.nan

    def to_dict(self, units: str, members: str, histogram: bool = True) -> dict:
        out = {"count": self.count, "mean": json_float(self.mean), "std": json_float(self.std),
               "min": json_float(self.min), "max": json_float(self.max)}
        out.update({_qname(p): json_float(v) for p, v in self.quantiles.items()})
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
    #: (min, max) over the group's members of each sampled input (e.g. chute_length [m])
    input_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def members_run(self) -> int:
        """Members with a result (every status but not_run)."""
        return self.members - self.status_counts.get(NOT_RUN, 0)

    @property
    def arrested_fraction(self) -> float:
        """Arrested members over members run (NaN when none was run)."""
        run = self.members_run
        return self.status_counts.get("arrested", 0) / run if run else math.nan

    def __getitem__(self, name: str) -> QuantityStatistics:
        return self.quantities[name]

    def to_dict(self, histogram: bool = True) -> dict:
        out = {"case": self.case, "members": self.members, "status_counts": dict(self.status_counts)}
        if self.material is not None:
            out.update(material=self.material, slope_deg=self.slope_deg, aspect_ratio=self.aspect_ratio)
        for name, q in self.quantities.items():
            out[name] = q.to_dict(QUANTITIES[name].units, QUANTITIES[name].members, histogram)
        out["sensitivity"] = {t: {i: {"S1": json_float(s.S1), "r2": json_float(s.r2), "bins": s.bins}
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
    refailure: "RefailureSummary | None" = None  # when the store has the refailure results
    refailure_note: str | None = None  # why ``refailure`` is None although the store has the fields
    t_bulk_stop_note: str | None = None  # why t_bulk_stop has no values (a store before schema 6)

    @property
    def n_arrested(self) -> int:
        return self.all.status_counts.get("arrested", 0)

    @property
    def lock_releases_only(self) -> bool:
        """Does every case start from the lock (stores before issue 29 all do)? The paper's
        theory (eq. 2.20, the full-model curve against eps) describes only the lock's release."""
        return bool(self.attrs.get("lock_releases_only", True))

    @property
    def boundaries(self) -> str:
        """The chute's boundaries (stores before issue 29 have the paper's: a wall, an open end)."""
        return str(self.attrs.get("boundaries", DEFAULT_BOUNDARIES))

    @property
    def theory_note(self) -> str | None:
        """Why the theory comparisons are left out (None: they apply)."""
        if self.boundaries != DEFAULT_BOUNDARIES:
            return (f"not the paper's chute: the theory curves against eps describe a lock released "
                    f"against a back wall on an open chute, and this ensemble's boundaries are "
                    f"{self.boundaries}")
        if self.lock_releases_only:
            return None
        states = self.attrs.get("case_initial_states", [])
        names = self.attrs.get("case_names", [])
        others = [f"{n!r} ({s})" for n, s in zip(names, states) if s != "lock"]
        return ("not a lock release: the theory curves against eps describe the lock's release, and "
                f"case(s) {', '.join(others) or '?'} start from another initial state")

    def to_dict(self, histogram: bool = True) -> dict:
        return {"ensemble_name": self.ensemble_name, "store": self.store,
                "quantiles": list(QUANTILES), "std_ddof": 1,
                "membership": {n: q.members for n, q in QUANTITIES.items()},
                "cases": [c.to_dict(histogram) for c in self.cases], "all": self.all.to_dict(histogram),
                **({"refailure": self.refailure.to_dict()} if self.refailure is not None else {}),
                **{k: self.attrs[k] for k in ("seed", "precision", "device", "cells_per_lock", "stop_discharge",
                                              "case_initial_states", "boundaries") if k in self.attrs},
                **({"theory_note": self.theory_note} if self.theory_note else {}),
                **({"t_bulk_stop_note": self.t_bulk_stop_note} if self.t_bulk_stop_note else {})}


def _qname(p: float) -> str:
    return f"q{round(100 * p):02d}"


# --------------------------------------------------------------------------- lazy member quantities

QUANTITY_NAMES = tuple(QUANTITIES)
_MEMBER_ARRAYS = ("status", "lock_length", "lock_height", "K", "slope_deg", "eps", "h_inf", "runout", "t_stop",
                  "t_bulk_stop")


def _quantity_block(status, x0, h0, K, slope_deg, eps, h_inf, runout, t_stop, t_bulk_stop) -> np.ndarray:
    """One chunk of members -> (member, quantity) in QUANTITY_NAMES order, NaN outside membership.

    Results are stored dimensionless (lengths / x0, depths / h0, the paper's time):
    h_inf [m] = h_inf h0, runout [m] = runout x0, t_stop [s] = t_stop x0 / (K g cos(theta) h0)^(1/2),
    t_bulk_stop [s] likewise.
    """
    time_scale = x0 / np.sqrt(K * GRAVITY * np.cos(np.radians(slope_deg)) * h0)
    values = {"h_inf": h_inf * h0, "h_inf_over_h0": h_inf, "runout": runout * x0,
              "runout_eps3": runout * eps ** 3, "t_stop": t_stop * time_scale,
              "t_bulk_stop": t_bulk_stop * time_scale, "eps": eps, "eps_arrested": eps}
    masks = {"arrested": status == int(Status.ARRESTED), "run": status >= 0}
    return np.stack([np.where(masks[QUANTITIES[n].members], values[n].astype(float), np.nan)
                     for n in QUANTITY_NAMES], axis=1)


def member_table(ds: xr.Dataset) -> da.Array:
    """Every quantity of every member, lazy, shape (member, quantity) in QUANTITY_NAMES order
    (one task per member chunk), NaN outside each quantity's membership."""
    # a Dataset without t_bulk_stop (not opened by open_results, which adds it as NaN to a store
    # of schema 5 or older): NaN, so its statistics have count 0
    arrays = [_dask(ds[n]) if n in ds else da.full(ds.sizes["member"], np.nan) for n in _MEMBER_ARRAYS]
    chunks = arrays[0].chunks[0]
    arrays = [a.rechunk((chunks,)) for a in arrays]
    return da.map_blocks(_quantity_block, *arrays, new_axis=1, chunks=(chunks, (len(QUANTITY_NAMES),)),
                         dtype=float)


def member_quantities(ds: xr.Dataset) -> dict[str, da.Array]:
    """Each quantity as a lazy (member,) dask array (a column of :func:`member_table`)."""
    table = member_table(ds)
    return {n: table[:, k] for k, n in enumerate(QUANTITY_NAMES)}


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


# --------------------------------------------------------------------------- per-chunk partials
# Groups: g = 0 .. n_case - 1 the cases (from each member's case_index), g = n_case all members.
# Each chunk returns its partial sums for every group; partials combine exactly across chunks.

_STATUS_CODES = (-1,) + tuple(int(s) for s in Status)


def _groups_in(case: np.ndarray, n_case: int):
    yield n_case, np.ones(case.size, dtype=bool)
    for g in np.unique(case):
        yield int(g), case == g


def _moments_block(values, inputs, case, status, n_case: int) -> dict:
    """Count, mean, M2 (sum of squared deviations), min, max of the finite values, per group;
    the same for the inputs (every member); the count of each status."""
    G, Q, I = n_case + 1, values.shape[1], inputs.shape[1]
    out = {"n": np.zeros((G, Q + I)), "mean": np.zeros((G, Q + I)), "M2": np.zeros((G, Q + I)),
           "min": np.full((G, Q + I), np.inf), "max": np.full((G, Q + I), -np.inf),
           "status": np.zeros((G, len(_STATUS_CODES)), dtype=np.int64)}
    both = np.concatenate([values, inputs], axis=1)
    for g, rows in _groups_in(case, n_case):
        x = both[rows]
        ok = np.isfinite(x)
        n = ok.sum(axis=0)
        xs = np.where(ok, x, 0.0)
        mean = np.divide(xs.sum(axis=0), n, out=np.zeros(n.shape), where=n > 0)
        out["n"][g], out["mean"][g] = n, mean
        out["M2"][g] = np.sum(np.where(ok, (x - mean) ** 2, 0.0), axis=0)
        out["min"][g] = np.min(np.where(ok, x, np.inf), axis=0)
        out["max"][g] = np.max(np.where(ok, x, -np.inf), axis=0)
        out["status"][g] = [np.count_nonzero(status[rows] == s) for s in _STATUS_CODES]
    return out


def _combine_moments(parts: list[dict]) -> dict:
    """Chan et al.'s pairwise update of (n, mean, M2); min, max and counts directly."""
    total = {k: v.copy() for k, v in parts[0].items()}
    for p in parts[1:]:
        n = total["n"] + p["n"]
        delta = p["mean"] - total["mean"]
        safe = np.where(n > 0, n, 1.0)
        total["mean"] = total["mean"] + delta * p["n"] / safe
        total["M2"] = total["M2"] + p["M2"] + delta ** 2 * total["n"] * p["n"] / safe
        total["n"] = n
        total["min"] = np.minimum(total["min"], p["min"])
        total["max"] = np.maximum(total["max"], p["max"])
        total["status"] = total["status"] + p["status"]
    return total


def _sums_block(values, inputs, case, n_case: int, hist_edges, targets, sens) -> dict:
    """Histogram counts per group and quantity; per group, target and input the sensitivity
    sums: members and sum of (y - mean y) per input bin, and sum x', x'^2, x' y' (centred)."""
    G, Q = n_case + 1, values.shape[1]
    B = hist_edges.shape[2] - 1
    out = {"hist": np.zeros((G, Q, B))}
    n_inputs = inputs.shape[1]
    for key in ("count", "sum"):
        out[key] = np.zeros((G, len(targets), n_inputs, SENSITIVITY_MAX_BINS))
    for key in ("sx", "sxx", "sxy"):
        out[key] = np.zeros((G, len(targets), n_inputs))
    for g, rows in _groups_in(case, n_case):
        v = values[rows]
        for q in range(Q):
            col = v[:, q]
            col = col[np.isfinite(col)]
            if col.size:
                out["hist"][g, q] = np.histogram(col, bins=hist_edges[g, q])[0]
        x_all = inputs[rows]
        for t, q in enumerate(targets):
            y = v[:, q]
            ok = np.isfinite(y)
            if not ok.any():
                continue
            yc = y[ok] - sens["y_mean"][g, t]
            for i in range(n_inputs):
                b = int(sens["bins"][g, t, i])
                if b == 0:
                    continue  # input fixed in this group, or too few members
                x = x_all[ok, i]
                edges = np.linspace(sens["x_min"][g, i], sens["x_max"][g, i], b + 1)
                out["count"][g, t, i, :b] = np.histogram(x, bins=edges)[0]
                out["sum"][g, t, i, :b] = np.histogram(x, bins=edges, weights=yc)[0]
                xc = x - sens["x_mean"][g, i]
                out["sx"][g, t, i] = xc.sum()
                out["sxx"][g, t, i] = (xc * xc).sum()
                out["sxy"][g, t, i] = (xc * yc).sum()
    return out


def _add(parts: list[dict]) -> dict:
    return {k: sum(p[k] for p in parts) for k in parts[0]}


# --------------------------------------------------------------------------- the reductions


def summarize(ds: xr.Dataset, *, quantile_method: QuantileMethod = "auto",
              histogram_bins: int = HISTOGRAM_BINS, store: str | None = None) -> Summary:
    """Statistics of every case and of all members (see the module docstring for membership,
    quantile method and sensitivity). Two ``dask.compute`` calls over per-chunk partials (one
    task per member chunk and pass): moments and status counts, then histograms and
    sensitivity sums (whose bins and centres need the first pass), with the quantiles."""
    table = member_table(ds)
    chunks = table.chunks[0]
    input_names = [n for n in SAMPLED_INPUTS if n in ds]
    inputs = da.stack([_dask(ds[n]).rechunk((chunks,)) for n in input_names], axis=1).rechunk((chunks, -1))
    case = _dask(ds["case_index"]).rechunk((chunks,))
    status = _dask(ds["status"]).rechunk((chunks,))
    cases = case_table(ds)
    n_case, Q = len(cases), len(QUANTITY_NAMES)
    blocks = list(zip(table.to_delayed().ravel(), inputs.to_delayed().ravel(), case.to_delayed().ravel(),
                      status.to_delayed().ravel()))

    parts = [dask.delayed(_moments_block)(v, x, c, s, n_case) for v, x, c, s in blocks]
    (m,) = dask.compute(dask.delayed(_combine_moments)(parts))

    rows = [c["rows"] for c in cases] + [slice(0, ds.sizes["member"])]
    lo, hi = m["min"][:, :Q], m["max"][:, :Q]
    hist_edges = np.empty((n_case + 1, Q, histogram_bins + 1))
    for g in range(n_case + 1):
        for q in range(Q):
            a, b = _bin_range(lo[g, q], hi[g, q]) if m["n"][g, q] > 0 else (0.0, 1.0)
            hist_edges[g, q] = np.linspace(a, b, histogram_bins + 1)
    targets = [QUANTITY_NAMES.index(t) for t in SENSITIVITY_TARGETS]
    n_target = m["n"][:, targets]
    bins = np.clip(n_target // SENSITIVITY_MEMBERS_PER_BIN, 2, SENSITIVITY_MAX_BINS).astype(int)
    x_min, x_max = m["min"][:, Q:], m["max"][:, Q:]
    varies = x_max > x_min
    sens = {"y_mean": m["mean"][:, targets], "x_mean": m["mean"][:, Q:], "x_min": x_min, "x_max": x_max,
            "bins": np.where((n_target[:, :, None] >= 3) & varies[:, None, :], bins[:, :, None], 0)}
    sums = [dask.delayed(_sums_block)(v, x, c, n_case, hist_edges, targets, sens) for v, x, c, _ in blocks]
    exact = [quantile_method == "exact" or (quantile_method == "auto" and r.stop - r.start
                                            <= EXACT_QUANTILE_MAX_MEMBERS) for r in rows]
    quantiles = [_quantiles(table[r], e) for r, e in zip(rows, exact)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN, reported as such
        s, quantiles = dask.compute(dask.delayed(_add)(sums), quantiles)

    out = []
    for g, (r, meta) in enumerate(zip(rows, cases + [None])):
        name = meta["name"] if meta else "all"
        out.append(_group(g, name, r, meta, m, s, quantiles[g], exact[g], hist_edges, input_names, sens))
    attrs = dict(ds.attrs)
    refailure = summarize_refailure(ds, quantile_method=quantile_method)
    note = None
    if refailure is not None and not has_bed_field(ds) and refailure.all.refailed == 0:
        note = ("the store has no bed field (no case has a [bed] table) and no member refailed: "
                "refailure was not modelled, so there is no refailure table or figure")
        log.info("%s: %s", attrs.get("ensemble_name", "store"), note)
        refailure = None
    return Summary(ensemble_name=str(attrs.get("ensemble_name", "")), store=store,
                   cases=tuple(out[:-1]), all=out[-1], attrs=attrs, refailure=refailure,
                   refailure_note=note, t_bulk_stop_note=t_bulk_stop_note(ds))


def t_bulk_stop_note(ds: xr.Dataset) -> str | None:
    """Why the store has no t_bulk_stop values (None: it records them): a store of schema 5 or
    older, which open_results reads with t_bulk_stop all NaN (attr ``absent``)."""
    if "t_bulk_stop" not in ds:
        return "not recorded: the dataset has no t_bulk_stop"
    return ds["t_bulk_stop"].attrs.get("absent")


def has_bed_field(ds: xr.Dataset) -> bool:
    """Whether a case of the store has a stochastic bed-friction field: the store holds the
    bed inputs (bed_std_deg, ...) only when one has a [bed] table (EnsembleSpec.closure_inputs)."""
    from ..ensemble.bed_spec import BED_INPUTS
    return any(stored in ds for stored, _, _ in BED_INPUTS.values())


def _quantiles(table: da.Array, exact: bool) -> da.Array:
    """QUANTILES of the finite values of each column of ``table``, shape (quantile, column)."""
    q = 100.0 * np.asarray(QUANTILES)
    if exact:
        gathered = table.rechunk((-1, -1))
        return gathered.map_blocks(lambda b: np.nanpercentile(b, q, axis=0), chunks=((q.size,), table.chunks[1]),
                                   dtype=float)
    columns = []
    for k in range(table.shape[1]):
        col = table[:, k]
        columns.append(da.percentile(col[da.isfinite(col)], q))
    return da.stack(columns, axis=1)


def _bin_range(lo, hi) -> tuple[float, float]:
    lo, hi = float(lo), float(hi)
    if hi > lo:
        return lo, hi
    pad = 0.5 * abs(lo) * 1e-3 if lo != 0 else 0.5
    return lo - pad, hi + pad


def _group(g, name, rows, meta, m, s, quantiles, exact, hist_edges, input_names, sens) -> GroupStatistics:
    Q = len(QUANTITY_NAMES)
    quantities = {}
    for q, qname in enumerate(QUANTITY_NAMES):
        count = int(m["n"][g, q])
        if count == 0:
            quantities[qname] = QuantityStatistics(0, math.nan, math.nan, math.nan, math.nan,
                                                   {p: math.nan for p in QUANTILES}, None)
            continue
        quantities[qname] = QuantityStatistics(
            count=count, mean=float(m["mean"][g, q]),
            std=math.sqrt(m["M2"][g, q] / (count - 1)) if count > 1 else math.nan,
            min=float(m["min"][g, q]), max=float(m["max"][g, q]),
            quantiles={p: float(v) for p, v in zip(QUANTILES, np.asarray(quantiles)[:, q])},
            histogram=Histogram(hist_edges[g, q].copy(), np.rint(s["hist"][g, q]).astype(np.int64)))
    sensitivity = {}
    for t, target in enumerate(SENSITIVITY_TARGETS):
        q = QUANTITY_NAMES.index(target)
        n = int(m["n"][g, q])
        if n < 3:
            continue
        sensitivity[target] = {
            inp: _sensitivity(s["count"][g, t, i, :b], s["sum"][g, t, i, :b], s["sx"][g, t, i],
                              s["sxx"][g, t, i], s["sxy"][g, t, i], n, float(m["M2"][g, q]), b)
            for i, inp in enumerate(input_names) if (b := int(sens["bins"][g, t, i])) > 0}
    counts = dict(zip(STATUS_NAMES, (int(c) for c in m["status"][g, 1:])))
    counts[NOT_RUN] = int(m["status"][g, 0])
    return GroupStatistics(
        case=name, material=meta["material"] if meta else None,
        slope_deg=meta["slope_deg"] if meta else None, aspect_ratio=meta["aspect_ratio"] if meta else None,
        members=rows.stop - rows.start, status_counts=counts, quantities=quantities,
        sensitivity=sensitivity, quantile_method="exact" if exact else "approximate",
        input_ranges={inp: (float(m["min"][g, Q + i]), float(m["max"][g, Q + i]))
                      for i, inp in enumerate(input_names) if m["n"][g, Q + i] > 0})


def _sensitivity(counts, sums, sx, sxx, sxy, n: int, sst: float, n_bins: int) -> Sensitivity:
    """S1 from the binned conditional means (bias corrected) and r2 from the centred sums
    (y is centred on its own mean, so sum y' = 0; x on the group's all-member mean)."""
    if not sst > 0:
        return Sensitivity(math.nan, math.nan, n_bins)
    occupied = counts > 0.5
    b = int(occupied.sum())
    ssb = float(np.sum(sums[occupied] ** 2 / counts[occupied]))
    ssw = max(sst - ssb, 0.0)
    s1 = (ssb - (b - 1) * ssw / (n - b)) / sst if n > b else math.nan
    mx = sx / n
    vx = sxx / n - mx * mx
    r2 = (sxy / n) ** 2 / (vx * sst / n) if vx > 0 else math.nan
    return Sensitivity(max(s1, 0.0) if math.isfinite(s1) else s1, min(r2, 1.0), n_bins)


# --------------------------------------------------------------------------- Monte Carlo error

#: The Monte Carlo error of a case's median: a percentile-bootstrap interval (resampling the
#: case's members with replacement, ``BOOTSTRAP_RESAMPLES`` times, fixed seed, so the same
#: store gives the same interval). It says how well the finite ensemble pins the median down;
#: the 5-95% quantiles say how much the members differ (the spread over the input
#: uncertainty), which does not shrink with more members. Cases with more than
#: ``BOOTSTRAP_MAX_MEMBERS`` values use the distribution-free order-statistic interval of the
#: median instead (the binomial normal approximation; bootstrap resamples would cost
#: resamples x members there).
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_LEVEL = 0.95
BOOTSTRAP_SEED = 20
BOOTSTRAP_MAX_MEMBERS = 100_000
MEDIAN_INTERVAL_QUANTITIES = ("h_inf_over_h0", "runout_eps3", "eps_arrested")


def median_interval(values, *, resamples: int = BOOTSTRAP_RESAMPLES, level: float = BOOTSTRAP_LEVEL,
                    seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """``level`` confidence interval of the median of the finite ``values`` (see above):
    (NaN, NaN) without values; the value itself for one."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return math.nan, math.nan
    if n == 1:
        return float(x[0]), float(x[0])
    alpha = (1.0 - level) / 2.0
    if n > BOOTSTRAP_MAX_MEMBERS:
        from scipy.stats import norm
        x = np.sort(x)
        half = norm.ppf(1.0 - alpha) * math.sqrt(n) / 2.0
        lo, hi = int(max(math.floor(n / 2 - half), 0)), int(min(math.ceil(n / 2 + half), n - 1))
        return float(x[lo]), float(x[hi])
    rng = np.random.default_rng(seed)
    medians = np.empty(resamples)
    step = max(1, (1 << 22) // n)  # resamples per draw: at most ~4M indices at once
    for start in range(0, resamples, step):
        k = min(step, resamples - start)
        medians[start:start + k] = np.median(x[rng.integers(0, n, size=(k, n))], axis=1)
    lo, hi = np.quantile(medians, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def median_intervals(ds: xr.Dataset, quantities=MEDIAN_INTERVAL_QUANTITIES, **kwargs) -> dict:
    """{case name: {quantity: (low, high)}}: :func:`median_interval` of each quantity over
    each case's members (the quantity's membership, as in :func:`summarize`). One dask
    compute gathers each case's columns (8 bytes a member and quantity)."""
    table = member_table(ds)
    cols = [QUANTITY_NAMES.index(q) for q in quantities]
    cases = case_table(ds)
    (gathered,) = dask.compute([table[c["rows"]][:, cols] for c in cases])
    return {c["name"]: {q: median_interval(np.asarray(block)[:, j], **kwargs) for j, q in enumerate(quantities)}
            for c, block in zip(cases, gathered)}


# --------------------------------------------------------------------------- refailure

REFAILURE_COLUMNS = ("refailed", "runout_extension", "refailure_count", "surge_count")
EXTENSION = Quantity("m", "runout extension after the front's first arrest", "run")


@dataclass(frozen=True)
class RefailureStatistics:
    """Refailure in one (case, variant) group, or over all members (case "all").

    ``members``: members run (status >= 0); ``refailed``: those with refailure_count > 0;
    ``probability`` = refailed / members, ``standard_error`` = (p (1 - p) / members)^(1/2);
    ``interval``: the Clopper-Pearson (exact binomial) ``PROBABILITY_LEVEL`` interval of the
    probability, which stays honest where the standard error does not: at p = 0 its upper
    bound is 1 - ((1 - level)/2)^(1/n) (about 3.7/n at 95%; the rule of three's 3/n is the
    one-sided bound); ``extension``: runout_extension [m] over the members run with a finite
    value; ``refailures`` and ``surges``: (mean, standard error) per member run of
    refailure_count and surge_count (NaN where the store has no surge_count); their 95%
    interval is mean +- 1.96 se (the counts' own spread, not the grid's: docs/refailure.md)."""

    case: str
    variant: str | None
    members: int
    refailed: int
    probability: float
    standard_error: float
    extension: QuantityStatistics
    interval: tuple[float, float] = (math.nan, math.nan)
    refailures: tuple[float, float] = (math.nan, math.nan)
    surges: tuple[float, float] = (math.nan, math.nan)

    def to_dict(self) -> dict:
        out = {"case": self.case, "members_run": self.members, "refailed": self.refailed,
               "probability": json_float(self.probability), "standard_error": json_float(self.standard_error),
               "interval": [json_float(v) for v in self.interval], "interval_level": PROBABILITY_LEVEL,
               "interval_method": "Clopper-Pearson",
               "runout_extension": self.extension.to_dict(EXTENSION.units, EXTENSION.members, False),
               "extension_mean_standard_error": json_float(self.extension.mean_standard_error),
               "refailures_per_member": _mean_and_interval(*self.refailures),
               "surges_per_member": _mean_and_interval(*self.surges)}
        if self.variant is not None:
            out["variant"] = self.variant
        return out


@dataclass(frozen=True)
class RefailureSummary:
    groups: tuple[RefailureStatistics, ...]  # (case, variant) in store order
    all: RefailureStatistics
    variants: tuple[str, ...] | None  # None: the ensemble has no [[variant]] tables

    def to_dict(self) -> dict:
        return {"groups": [g.to_dict() for g in self.groups], "all": self.all.to_dict()}


def _mean_and_interval(mean: float, se: float) -> dict:
    return {"mean": json_float(mean), "standard_error": json_float(se),
            "interval": [json_float(mean - 1.96 * se), json_float(mean + 1.96 * se)],
            "interval_method": "normal approximation, mean +- 1.96 se"}


#: level of the refailure probability's interval (``binomial_interval``)
PROBABILITY_LEVEL = 0.95


def binomial_interval(k: int, n: int, level: float = PROBABILITY_LEVEL) -> tuple[float, float]:
    """Clopper-Pearson interval of a probability from ``k`` successes in ``n`` trials: the
    (1-level)/2 and (1+level)/2 quantiles of Beta(k, n-k+1) and Beta(k+1, n-k); [0, upper]
    at k = 0 with upper = 1 - ((1-level)/2)^(1/n), [lower, 1] at k = n; NaN for n = 0."""
    if n <= 0:
        return (math.nan, math.nan)
    from scipy.stats import beta
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return (lo, hi)


def _refailure_block(status, count, extension, x0, surges) -> np.ndarray:
    """One chunk -> (member, 4): refailed (1/0), runout extension [m], refailures and surges
    (counts), NaN if not run."""
    run = status >= 0
    refailed = np.where(run, (count > 0).astype(float), np.nan)
    ext = np.where(run, extension * x0, np.nan)
    return np.stack([refailed, ext, np.where(run, count, np.nan), np.where(run, surges, np.nan)], axis=1)


def refailure_table(ds: xr.Dataset) -> da.Array:
    """Lazy (member, 4) table of REFAILURE_COLUMNS (one task per member chunk); surge_count
    NaN in a store that predates it (schema version 3)."""
    arrays = [_dask(ds[n]) for n in ("status", "refailure_count", "runout_extension", "lock_length")]
    chunks = arrays[0].chunks[0]
    arrays = [a.rechunk((chunks,)) for a in arrays]
    surges = (_dask(ds["surge_count"]).rechunk((chunks,)).astype(float) if "surge_count" in ds
              else da.full(arrays[0].shape, np.nan, chunks=(chunks,)))
    return da.map_blocks(_refailure_block, *arrays, surges, new_axis=1, chunks=(chunks, (4,)), dtype=float)


def summarize_refailure(ds: xr.Dataset, *, quantile_method: QuantileMethod = "auto") -> RefailureSummary | None:
    """Refailure statistics per (case, variant) and overall (see the module docstring); None
    when the store has no refailure results. One pass of per-chunk moments (the probability
    is the mean of the 0/1 column) and the quantiles of the extension."""
    if "refailure_count" not in ds or "runout_extension" not in ds:
        return None
    table = refailure_table(ds)
    chunks = table.chunks[0]
    cases = case_table(ds)
    has_variants = "variant" in ds
    names = [str(v) for v in ds["variant_name"].values] if has_variants else [None]
    V = len(names)
    case = _dask(ds["case_index"]).rechunk((chunks,)).astype(np.int64)
    group = case * V + (_dask(ds["variant"]).rechunk((chunks,)).astype(np.int64) if has_variants else 0)
    status = _dask(ds["status"]).rechunk((chunks,))
    none = da.zeros((table.shape[0], 0), chunks=(chunks, 0))
    n_group = len(cases) * V
    parts = [dask.delayed(_moments_block)(t, x, g, st, n_group) for t, x, g, st in
             zip(table.to_delayed().ravel(), none.to_delayed().ravel(), group.to_delayed().ravel(),
                 status.to_delayed().ravel())]
    rows = []
    for meta in cases:
        r, per = meta["rows"], (meta["rows"].stop - meta["rows"].start) // V
        rows += [slice(r.start + v * per, r.start + (v + 1) * per) for v in range(V)]
    rows.append(slice(0, ds.sizes["member"]))
    exact = [quantile_method == "exact" or (quantile_method == "auto" and r.stop - r.start
                                            <= EXACT_QUANTILE_MAX_MEMBERS) for r in rows]
    quantiles = [_quantiles(table[r, 1:2], e) for r, e in zip(rows, exact)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m, quantiles = dask.compute(dask.delayed(_combine_moments)(parts), quantiles)
    out = []
    for g, r in enumerate(rows):
        name = cases[g // V]["name"] if g < n_group else "all"
        variant = names[g % V] if g < n_group else None
        out.append(_refailure_group(m, g, name, variant, np.asarray(quantiles[g])[:, 0]))
    return RefailureSummary(groups=tuple(out[:-1]), all=out[-1],
                            variants=tuple(names) if has_variants else None)


def _refailure_group(m, g, name, variant, quantiles) -> RefailureStatistics:
    n = int(m["n"][g, 0])
    p = float(m["mean"][g, 0]) if n else math.nan
    count = int(m["n"][g, 1])
    if count:
        ext = QuantityStatistics(count, float(m["mean"][g, 1]),
                                 math.sqrt(m["M2"][g, 1] / (count - 1)) if count > 1 else math.nan,
                                 float(m["min"][g, 1]), float(m["max"][g, 1]),
                                 {q: float(v) for q, v in zip(QUANTILES, quantiles)}, None)
    else:
        ext = QuantityStatistics(0, math.nan, math.nan, math.nan, math.nan, {q: math.nan for q in QUANTILES}, None)
    refailed = int(round(p * n)) if n else 0
    return RefailureStatistics(case=name, variant=variant, members=n, refailed=refailed,
                               probability=p, standard_error=math.sqrt(p * (1 - p) / n) if n else math.nan,
                               extension=ext, interval=binomial_interval(refailed, n),
                               refailures=_count_mean(m, g, 2), surges=_count_mean(m, g, 3))


def _count_mean(m, g, column) -> tuple[float, float]:
    """(mean, standard error) of a per-member count column of the refailure table."""
    n = int(m["n"][g, column])
    if n == 0:
        return (math.nan, math.nan)
    se = math.sqrt(m["M2"][g, column] / (n - 1)) / math.sqrt(n) if n > 1 else math.nan
    return (float(m["mean"][g, column]), se)
