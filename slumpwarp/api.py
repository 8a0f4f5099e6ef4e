"""Python API: one call from parameters to results and snapshots as NumPy or xarray.

    from slumpwarp.api import run_slump
    run = run_slump(eps=[0.5, 0.8], snapshot_times=[0.5, 1, 2, 4, 8], cells_per_lock=50)
    run.h_inf                    # (member,) NumPy array, dimensionless
    run.snapshots.h              # (member, time, cell)
    ds = run.to_dataset()        # xarray Dataset: dims member, t, x (the store's layout)
    ds.sel(t=2, method="nearest").snapshot_h

Three kinds of run, as on the command line (``slumpwarp solve``): dimensionless planar
slumps (``eps``), axisymmetric slumps over a horizontal plane (``aspect_parameter``,
eq. 2.21) and one dimensional case (``case``, a `SlumpCase`; results in SI units,
``snapshot_times`` in seconds). Each starts from the lock unless ``initial`` says otherwise:

    from slumpwarp.api import Disturbance, Profile, UniformLayer
    run_slump(eps=[0.8], initial=UniformLayer(depth=0.5, extent=(0, 2),
                                              disturbance=Disturbance(1.0, 0.2, 0.1)))
    run_slump(eps=[0.8], initial=Profile.from_file("profile.npz"))   # x, h[, u] in lock units

and on a chute whose ends are not the default wall and open end (``boundaries``):

    from slumpwarp.api import Boundaries
    run_slump(eps=[0.5], initial=UniformLayer(depth=0.5, velocity=0.3),
              boundaries=Boundaries(left="periodic", right="periodic"))
    run_slump(eps=[0.5], boundaries=Boundaries(left="inflow", inflow_depth=0.2,
                                               inflow_velocity=1.0, inflow_until=3.0))

and with the viscous term d/dx (nu h^(3/2) du/dx) (core/viscosity.py; nu in lock units):

    run_slump(eps=[0.5], viscosity=0.02)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .core.contract import (PAPER_UNIT_OF_KIND, RESULT_KINDS, RESULTS, SCALE_OF_KIND, SNAPSHOT_POSITIONS,
                            SNAPSHOT_PROFILES, SOLVE_SI_FIELDS, TIME_UNITS, VELOCITY_UNITS, unit_attrs)
from .core.boundaries import Boundaries
from .core.parameters import MemberParameters, Numerics, ParameterError, Scales, SlumpCase
from .core.initial_states import Disturbance, InitialCondition, LockRelease, Profile, UniformLayer  # noqa: F401
from .core.rheology import ClosureParameters
from .core.solver import Snapshots, SolveResult, solve
from .core.viscosity import solve_viscosity
from .core import memory

#: Per-member result arrays carried into records and datasets.
RESULT_FIELDS = tuple(RESULT_KINDS)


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
            return getattr(self.result, name) * self._factor(RESULT_KINDS[name])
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
              device: str | None = None, numerics: Numerics | None = None,
              initial: InitialCondition | None = None, boundaries: Boundaries | None = None,
              viscosity=None) -> SlumpRun:
    """Solve slumps and keep snapshots.

    Give exactly one of ``eps`` (dimensionless planar, one member per value),
    ``aspect_parameter`` (A = K h0 / (r0 tan delta), axisymmetric, one member per value)
    or ``case`` (a dimensional `SlumpCase`; snapshot_times in seconds, results in SI).
    ``snapshot_times``: times at which h and u are recorded (dimensionless, or s for a case).
    ``numerics`` overrides cells_per_lock, cfl and precision (its geometry is set here).
    ``device``: None/"auto" (CUDA when present), "cpu", "cuda:N".
    ``initial``: the initial state (`LockRelease`, the default; `UniformLayer`; `Profile`), in
    lock units x/x0, h/h0 (also for a case), built as cell averages (core/initial_states.py).
    ``boundaries``: the chute's ends (`Boundaries`; default: a wall at x = 0 and an open end),
    dimensionless (inflow depth in h0, velocity in the velocity scale, ``inflow_until`` in the
    paper's time unit, also for a case); replaces ``numerics.boundaries``.
    ``viscosity``: the viscous term d/dx (nu h^(3/2) du/dx) (core/viscosity.py): a number >= 0
    or one per member, a constant nu in lock units (also for a case), or "gray_edwards" (a
    ``case`` of a Table I material: Gray & Edwards' nu from its slope and delta); None: none.
    """
    given = [v is not None for v in (eps, aspect_parameter, case)]
    if sum(given) != 1:
        raise ParameterError("run_slump: give exactly one of eps, aspect_parameter, case")
    if numerics is None:
        numerics = Numerics(cells_per_lock=cells_per_lock, cfl=cfl, precision=precision)
    geometry = "axisymmetric" if aspect_parameter is not None else "planar"
    numerics = replace(numerics, geometry=geometry,
                       boundaries=numerics.boundaries if boundaries is None else boundaries)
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
    closure = None
    if viscosity is not None:
        closure = ClosureParameters(viscosity=solve_viscosity(viscosity, case, members.n_members))
    memory.check_solve_fits(members, numerics, device, 0 if times is None else times.size,
                            what=f"run_slump ({members.n_members} member(s))", viscous=closure is not None)
    result = solve(members, numerics, device=device, snapshot_times=times, initial=initial, closure=closure)
    return SlumpRun(result=result, scales=scales, aspect_parameter=A)



def to_dataset(result: SolveResult, scales=None, aspect_parameter=None):
    """xarray Dataset of a `SolveResult` in the data contract's layout (docs/data.md), the
    store's (``storage.open_results``): dims ``member``, ``x`` (cell centres x/x0, r/r0 when
    axisymmetric) and ``t`` (snapshot times), both index coordinates, so that
    ``ds.sel(t=0.5, method="nearest")`` works; the store's variable names (``h_inf``, ``runout``,
    ..., ``deposit`` (member, x), ``snapshot_h``, ``snapshot_u`` (member, t, x),
    ``snapshot_front``, ``snapshot_tip`` (member, t)) in the paper's dimensionless units
    (``units = "1"``, ``scale`` naming the SI factor); ``status`` and ``reason`` int8 with CF
    ``flag_values``/``flag_meanings``, as in the store.

    With ``scales`` (one `Scales` per member): the scale variables ``lock_length``,
    ``lock_height`` [m], ``time_scale`` [s], ``velocity_scale`` [m/s] (member,), the SI
    variants ``h_inf_m``, ``runout_m``, ``runout_mass99_m``, ``t_wall_arrest_s``, ``t_stop_s``, ``t_bulk_stop_s``
    and the coordinates ``x_m`` (member, x) and ``t_s`` (member, t).
    """
    import xarray as xr

    from .core.solver import Reason, Status

    n = result.n_members
    si = scales is not None
    radial = result.geometry == "axisymmetric"
    paper = PAPER_UNIT_OF_KIND

    def attrs(name, kind):
        a = {"long_name": RESULTS[name][3]} if name in RESULTS else {}
        return {**a, **(unit_attrs(paper[kind]) if kind else {"units": "1"})}

    data = {}
    for name in RESULT_FIELDS:
        data[name] = ("member", np.asarray(getattr(result, name), dtype=float), attrs(name, RESULT_KINDS[name]))
    for name, enum in (("status", Status), ("reason", Reason)):
        data[name] = ("member", np.asarray(getattr(result, name)).astype(np.int8),
                      {"long_name": RESULTS[name][3], "units": "1", "flag_values": [int(e) for e in enum],
                       "flag_meanings": " ".join(e.name.lower() for e in enum)})
    data["steps"] = ("member", np.asarray(result.steps, dtype=np.int64), {"units": "1"})
    data["deposit"] = (("member", "x"), result.deposit,
                       {"long_name": "final depth h/h0 on x", **unit_attrs("h0")})
    coords = {"member": np.arange(n),
              "x": ("x", result.x.copy(), {"long_name": "cell centre r/r0" if radial else "cell centre x/x0",
                                           **unit_attrs("x0")})}
    if aspect_parameter is not None:
        coords["A"] = ("member", np.asarray(aspect_parameter, dtype=float), {"units": "1"})
    else:
        coords["eps"] = ("member", result.eps, {"units": "1"})
    snap = result.snapshots
    if snap is not None:
        coords["t"] = ("t", snap.times.copy(), {"long_name": "snapshot time", **unit_attrs(paper["time"])})
        for name, field, kind in (("snapshot_h", "h", "depth"), ("snapshot_u", "u", "velocity")):
            data[name] = (("member", "t", "x"), getattr(snap, field),
                          {"long_name": SNAPSHOT_PROFILES[name][1], **unit_attrs(paper[kind])})
        for name, field in (("snapshot_front", "front"), ("snapshot_tip", "tip")):
            data[name] = (("member", "t"), getattr(snap, field),
                          {"long_name": SNAPSHOT_POSITIONS[name][1], **unit_attrs("x0")})
    if si:
        fac = {kind: np.array([float(getattr(sc, kind)) for sc in scales])
               for kind in ("length", "depth", "velocity", "time")}
        for kind, var in SCALE_OF_KIND.items():
            data[var] = ("member", fac[kind], {"units": unit_attrs(paper[kind]).get("si_units", "m"),
                                               "role": "scale"})
        for name, (si_name, kind) in SOLVE_SI_FIELDS.items():
            data[si_name] = ("member", data[name][1] * fac[kind],
                             {"long_name": f"{name} in SI", "units": unit_attrs(paper[kind])["si_units"]})
        coords["x_m"] = (("member", "x"), result.x[None, :] * fac["length"][:, None], {"units": "m"})
        if snap is not None:
            coords["t_s"] = (("member", "t"), snap.times[None, :] * fac["time"][:, None], {"units": "s"})
    return xr.Dataset(data, coords=coords,
                      attrs={"geometry": result.geometry, "precision": result.precision,
                             "device": result.device, "units": "dimensionless, SI variants *_m, *_s"
                             if si else "dimensionless", "unit_contract": "docs/data.md",
                             "runout_threshold": result.runout_threshold})


#: per-member fields of solve --json in the paper's units (docs/data.md) and their SI variants
#: (core/contract.py): name -> (paper's unit, SI name, scale kind)
PAPER_FIELDS = {name: (PAPER_UNIT_OF_KIND[kind], si_name, kind)
                for name, (si_name, kind) in SOLVE_SI_FIELDS.items()}


def contract_records(result, scales, A, include_deposit: bool = True) -> list[dict]:
    """The per-member records of solve --json: ``h_inf``, ``runout``, ... in the paper's units
    (h0, x0, T) as in the store and the API dataset; with --material also ``h_inf_m``,
    ``runout_m``, ``runout_mass99_m``, ``t_wall_arrest_s``, ``t_stop_s``, ``t_bulk_stop_s`` and the scales
    ``lock_length``, ``lock_height`` [m], ``time_scale`` [s], ``velocity_scale`` [m/s]
    (deposit and snapshots in SI then, as --plot draws them)."""
    records = member_records(result, scales, A, include_deposit=include_deposit)
    if not scales:
        return records
    for k, rec in enumerate(records):
        s = scales[k]
        for name, (_, si_name, kind) in PAPER_FIELDS.items():
            v = getattr(result, name)[k]
            rec[name] = None if not np.isfinite(v) else float(v)
            rec[si_name] = None if not np.isfinite(v) else float(v) * float(getattr(s, kind))
        rec.update(lock_length=float(s.length), lock_height=float(s.depth), time_scale=float(s.time),
                   velocity_scale=float(s.velocity))
    return records


def json_units(si: bool) -> dict:
    """Per-field units (pint/CF strings) of solve --json; "scale" fields name the SI factor."""
    units = {name: unit_attrs(paper) for name, (paper, _, _) in PAPER_FIELDS.items()}
    units.update({n: {"units": "1"} for n in ("eps", "aspect_parameter", "mass_error", "mass_left", "K",
                                             "steps", "viscosity")})
    if si:
        units.update({si_name: {"units": unit_attrs(paper)["si_units"]}
                      for paper, si_name, _ in PAPER_FIELDS.values()})
        units.update(lock_length={"units": "m"}, lock_height={"units": "m"}, time_scale={"units": "s"},
                     velocity_scale={"units": "m/s"})
        units.update({"deposit.x": {"units": "m"}, "deposit.h": {"units": "m"}, "snapshots.t": {"units": "s"},
                      "snapshots.x": {"units": "m"}, "snapshots.h": {"units": "m"},
                      "snapshots.u": {"units": "m/s"}, "snapshots.front": {"units": "m"},
                      "snapshots.tip": {"units": "m"}})
    else:
        units.update({"deposit.x": unit_attrs("x0"), "deposit.h": unit_attrs("h0"),
                      "snapshots.t": unit_attrs(TIME_UNITS), "snapshots.x": unit_attrs("x0"),
                      "snapshots.h": unit_attrs("h0"), "snapshots.u": unit_attrs(VELOCITY_UNITS),
                      "snapshots.front": unit_attrs("x0"), "snapshots.tip": unit_attrs("x0")})
    return units
