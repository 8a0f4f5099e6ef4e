"""Deposit profiles h/h_inf against x/runout (Figs. 3 and 6), reduced chunk by chunk.

Each arrested member's stored deposit h/h0 on the grid x/x0 is interpolated
onto the common grid xi = x/runout (linear; h/h_inf), one dask block of
members at a time; the median and the 5-95% band are then taken across the
members of a case at each xi. The quantiles are exact: a case's interpolated
profiles, (members of the case) x (len(xi)) floats, are gathered into one
chunk (320 members x 121 points = 0.3 MB for the Fig. 4 ensemble).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import dask
import dask.array as da
import numpy as np
import xarray as xr

from ..core.solver import Status
from .statistics import case_table

#: The common grid x/runout: the deposit and a little beyond its threshold front.
XI = np.linspace(0.0, 1.2, 121)
BAND = (0.05, 0.95)


@dataclass(frozen=True)
class DepositProfiles:
    """Median and band of h/h_inf on ``xi`` = x/runout, one row per case.

    xi: shape (xi,). median, low, high: shape (case, xi) (low/high the ``band`` quantiles).
    count: arrested members per case that enter, shape (case,).
    """

    cases: tuple[str, ...]
    aspect_ratio: tuple[float, ...]
    material: tuple[str, ...]
    slope_deg: tuple[float, ...]
    xi: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray
    count: np.ndarray
    band: tuple[float, float] = BAND


def _interpolate_block(deposit, h_inf, runout, status, *, x, xi):
    """One block of members: deposit (m, x); h_inf, runout, status (m, 1)."""
    h_inf, runout, status = h_inf[:, 0], runout[:, 0], status[:, 0]
    out = np.full((deposit.shape[0], xi.size), np.nan)
    for k in range(deposit.shape[0]):
        if status[k] != int(Status.ARRESTED) or not (h_inf[k] > 0 and runout[k] > 0):
            continue
        h = deposit[k]
        wet = np.isfinite(h)
        out[k] = np.interp(xi, x[wet] / runout[k], h[wet] / h_inf[k], left=1.0, right=0.0)
    return out


def normalised_profiles(ds: xr.Dataset, rows: slice, xi: np.ndarray = XI) -> da.Array:
    """Lazy (member, xi) h/h_inf on x/runout for ``rows`` (NaN rows for non-arrested members)."""
    dep = ds["deposit"].data[rows]
    dep = dep.rechunk({1: -1})
    x = ds["x"].values
    members = dep.chunks[0]
    h_inf = ds["h_inf"].data[rows].rechunk((members,))
    runout = ds["runout"].data[rows].rechunk((members,))
    status = ds["status"].data[rows].rechunk((members,))
    return da.map_blocks(_interpolate_block, dep, h_inf[:, None], runout[:, None], status[:, None],
                         x=x, xi=xi, dtype=float, chunks=(members, (xi.size,)))


def deposit_profiles(ds: xr.Dataset, case_names=None, xi: np.ndarray = XI,
                     band: tuple[float, float] = BAND) -> DepositProfiles:
    """Median and band of h/h_inf on x/runout for the named cases (default: every case)."""
    if "deposit" not in ds:
        raise ValueError("the store has no deposit profiles (output.deposit = false)")
    table = {c["name"]: c for c in case_table(ds)}
    names = list(table) if case_names is None else list(case_names)
    q = 100.0 * np.array([band[0], 0.5, band[1]])
    lazy = []
    for name in names:
        p = normalised_profiles(ds, table[name]["rows"], xi).rechunk({0: -1})
        stats = p.map_blocks(lambda b: _nanpercentile(b, q), chunks=((3,), (xi.size,)), dtype=float)
        lazy.append((stats, da.isfinite(p[:, 0]).sum()))
    (computed,) = dask.compute(lazy)
    stats = np.array([s for s, _ in computed]).reshape(len(names), 3, xi.size)
    return DepositProfiles(
        cases=tuple(names), aspect_ratio=tuple(table[n]["aspect_ratio"] for n in names),
        material=tuple(table[n]["material"] for n in names),
        slope_deg=tuple(table[n]["slope_deg"] for n in names), xi=xi,
        median=stats[:, 1], low=stats[:, 0], high=stats[:, 2],
        count=np.array([int(c) for _, c in computed]), band=band)


def _nanpercentile(block, q):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a case without arrested members: NaN
        return np.nanpercentile(block, q, axis=0)


def profile_groups(ds: xr.Dataset) -> list[tuple[str, float, list[str]]]:
    """Cases grouped by (material, nominal slope): the sets one profile figure compares
    (e.g. the two aspect ratios of Figs. 3 and 6). Sorted by aspect ratio within a group."""
    groups: dict[tuple[str, float], list[dict]] = {}
    for c in case_table(ds):
        groups.setdefault((c["material"], c["slope_deg"]), []).append(c)
    return [(m, s, [c["name"] for c in sorted(cs, key=lambda c: c["aspect_ratio"])])
            for (m, s), cs in groups.items()]
