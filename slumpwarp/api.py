"""Python API: one call from parameters to results and snapshots as NumPy or xarray.

    from slumpwarp.api import run_slump
    run = run_slump(eps=[0.5, 0.8], snapshot_times=[0.5, 1, 2, 4, 8], cells_per_lock=50)
    run.h_inf                    # (member,) NumPy array, dimensionless
    run.snapshots.h              # (member, time, cell)
    ds = run.to_dataset()        # xarray Dataset: dims member, time, cell

Three kinds of run, as on the command line (``slumpwarp solve``): dimensionless planar
slumps (``eps``), axisymmetric slumps over a horizontal plane (``aspect_parameter``,
eq. 2.21) and one dimensional case (``case``, a `SlumpCase`; results in SI units,
``snapshot_times`` in seconds).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .core.parameters import MemberParameters, Numerics, ParameterError, Scales, SlumpCase
from .core.solver import Snapshots, SolveResult, solve
from .core import memory

#: Per-member result arrays carried into records and datasets.
RESULT_FIELDS = ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "mass_error",
                 "mass_left")
_KIND = {"h_inf": "depth", "runout": "length", "runout_mass99": "length", "t_wall_arrest": "time",
         "t_stop": "time", "mass_error": None, "mass_left": None}


@dataclass
class SlumpRun:
    """A finished run: the dimensionless `SolveResult` plus what is needed to report it.

    ``scales``: one `Scales` per member for a dimensional case (None: dimensionless).
    Attribute access (``run.h_inf``, ``run.runout``, ...) gives arrays of shape (member,)
    in the run's units (SI for a case); ``run.snapshots`` a `Snapshots` in the same units.
    """

    result: SolveResult
    scales: list[Scales] | None = None
    aspect_parameter: np.ndarray | None = None

    @property
    def units(self) -> str:
        return "SI" if self.scales else "dimensionless"

    @property
    def geometry(self) -> str:
        return self.result.geometry

    def _factor(self, kind: str | None) -> np.ndarray:
        if kind is None or self.scales is None:
            return np.ones(self.result.n_members)
        return np.array([float(getattr(s, kind)) for s in self.scales])

    def __getattr__(self, name):
        if name in RESULT_FIELDS:
            return getattr(self.result, name) * self._factor(_KIND[name])
        raise AttributeError(name)

    @property
    def status(self) -> list[str]:
        return self.result.status_names()

    @property
    def snapshots(self) -> Snapshots | None:
        """Snapshots in the run's units (for a case: one member, so one set of scales)."""
        snap = self.result.snapshots
        if snap is None or self.scales is None:
            return snap
        s = self.scales[0]
        L, D, V, T = (float(v) for v in (s.length, s.depth, s.velocity, s.time))
        return Snapshots(times=snap.times * T, x=snap.x * L, h=snap.h * D, u=snap.u * V,
                         front=snap.front * L, tip=snap.tip * L)

    def records(self, include_deposit: bool = True, include_snapshots: bool = True) -> list[dict]:
        """One dict per member, the same as ``slumpwarp solve --json`` prints."""
        return member_records(self.result, self.scales, self.aspect_parameter, include_deposit,
                              include_snapshots)

    def to_dataset(self):
        """The run as an xarray Dataset (see `to_dataset`)."""
        return to_dataset(self.result, self.scales, self.aspect_parameter)


def member_records(result: SolveResult, scales=None, aspect_parameter=None, include_deposit=True,
                   include_snapshots=True) -> list[dict]:
    """`SolveResult.records` plus geometry, A (axisymmetric: eps is then None) and snapshots."""
    records = result.records(scales, include_deposit=include_deposit)
    for k, rec in enumerate(records):
        rec["geometry"] = result.geometry
        if aspect_parameter is not None:
            rec["eps"] = None  # eq. 2.21 has no slope and no eps; A is its parameter
            rec["aspect_parameter"] = float(aspect_parameter[k])
        if include_snapshots and result.snapshots is not None:
            s = scales[k] if scales else None
            kw = {} if s is None else {"length": float(s.length), "depth": float(s.depth),
                                       "velocity": float(s.velocity), "time": float(s.time)}
            rec["snapshots"] = result.snapshots.records(k, **kw)
    return records


def run_slump(eps=None, *, aspect_parameter=None, case: SlumpCase | None = None, snapshot_times=None,
              cells_per_lock: int = 100, cfl: float = 0.45, precision: str = "float64",
              device: str | None = None, numerics: Numerics | None = None) -> SlumpRun:
    """Solve slumps and keep snapshots.

    Give exactly one of ``eps`` (dimensionless planar, one member per value),
    ``aspect_parameter`` (A = K h0 / (r0 tan delta), axisymmetric, one member per value)
    or ``case`` (a dimensional `SlumpCase`; snapshot_times in seconds, results in SI).
    ``snapshot_times``: times at which h and u are recorded (dimensionless, or s for a case).
    ``numerics`` overrides cells_per_lock, cfl and precision (its geometry is set here).
    ``device``: None/"auto" (CUDA when present), "cpu", "cuda:N".
    """
    given = [v is not None for v in (eps, aspect_parameter, case)]
    if sum(given) != 1:
        raise ParameterError("run_slump: give exactly one of eps, aspect_parameter, case")
    if numerics is None:
        numerics = Numerics(cells_per_lock=cells_per_lock, cfl=cfl, precision=precision)
    geometry = "axisymmetric" if aspect_parameter is not None else "planar"
    numerics = replace(numerics, geometry=geometry)
    scales, A = None, None
    times = None if snapshot_times is None else np.atleast_1d(np.asarray(snapshot_times, dtype=float))
    if eps is not None:
        members = MemberParameters.from_eps(eps)
    elif aspect_parameter is not None:
        A = np.atleast_1d(np.asarray(aspect_parameter, dtype=float))
        members = MemberParameters.from_aspect_parameter(A)
    else:
        members = MemberParameters.from_cases([case])
        scales = [case.scales]
        if times is not None:
            times = times / float(case.scales.time)
    memory.check_solve_fits(members, numerics, device, 0 if times is None else times.size,
                            what=f"run_slump ({members.n_members} member(s))")
    result = solve(members, numerics, device=device, snapshot_times=times)
    return SlumpRun(result=result, scales=scales, aspect_parameter=A)


def to_dataset(result: SolveResult, scales=None, aspect_parameter=None):
    """xarray Dataset of a `SolveResult`: per-member results (member,), ``deposit`` (member, cell)
    and, with snapshots, ``h``, ``u`` (member, time, cell), ``front``, ``tip`` (member, time).

    Dimensionless: coordinates ``x`` (cell,) and ``t`` (time,). With ``scales`` (one `Scales`
    per member) everything is in SI and ``x``, ``t`` become (member, cell) and (member, time)
    coordinates, since each member has its own x0 and time scale. Units are in each variable's
    ``units`` attribute.
    """
    import xarray as xr

    n = result.n_members
    si = scales is not None
    fac = {kind: (np.array([float(getattr(s, kind)) for s in scales]) if si else np.ones(n))
           for kind in ("length", "depth", "velocity", "time")}
    unit = {"length": "m" if si else "x0", "depth": "m" if si else "h0",
            "velocity": "m/s" if si else "(K g cos(theta) h0)^(1/2)",
            "time": "s" if si else "x0 / (K g cos(theta) h0)^(1/2)"}
    data = {}
    for name in RESULT_FIELDS:
        kind = _KIND[name]
        values = getattr(result, name) * (fac[kind] if kind else 1.0)
        data[name] = ("member", values, {"units": unit[kind] if kind else "1"})
    data["status"] = ("member", np.array(result.status_names()))
    data["deposit"] = (("member", "cell"), result.deposit * fac["depth"][:, None], {"units": unit["depth"]})
    coords = {"member": np.arange(n), "cell": np.arange(result.x.size)}
    if aspect_parameter is not None:
        coords["A"] = ("member", np.asarray(aspect_parameter, dtype=float))
    else:
        coords["eps"] = ("member", result.eps)
    if si:
        coords["x"] = (("member", "cell"), result.x[None, :] * fac["length"][:, None], {"units": "m"})
    else:
        coords["x"] = ("cell", result.x.copy(), {"units": unit["length"]})
    snap = result.snapshots
    if snap is not None:
        coords["time"] = np.arange(snap.times.size)
        if si:
            coords["t"] = (("member", "time"), snap.times[None, :] * fac["time"][:, None], {"units": "s"})
        else:
            coords["t"] = ("time", snap.times.copy(), {"units": unit["time"]})
        data["h"] = (("member", "time", "cell"), snap.h * fac["depth"][:, None, None], {"units": unit["depth"]})
        data["u"] = (("member", "time", "cell"), snap.u * fac["velocity"][:, None, None],
                     {"units": unit["velocity"]})
        data["front"] = (("member", "time"), snap.front * fac["length"][:, None], {"units": unit["length"]})
        data["tip"] = (("member", "time"), snap.tip * fac["length"][:, None], {"units": unit["length"]})
    return xr.Dataset(data, coords=coords,
                      attrs={"geometry": result.geometry, "precision": result.precision,
                             "device": result.device, "units": "SI" if si else "dimensionless",
                             "runout_threshold": result.runout_threshold})
