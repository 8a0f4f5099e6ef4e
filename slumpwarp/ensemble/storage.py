"""The zarr v3 results store of an ensemble: schema, template, region writes, resume.

Layout (documented in full in docs/ensembles.md):

* dimensions ``member`` (one per realization), ``x`` (the common dimensionless
  grid x/x0: cell centres (i + 1/2)/cells_per_lock, long enough for the
  longest chute of the ensemble), ``case`` and ``batch``;
* inputs (member,), written by the main process before any solving;
* results (member,) and ``deposit`` (member, x), written by the batch that
  owns those members: chunks along ``member`` are exactly the batches, so a
  batch writes only its own chunks;
* snapshots (when the ensemble asks for them): ``time`` (time,), the flag
  ``has_snapshots`` (member,), ``snapshot_h``/``snapshot_u`` (member, time, x)
  chunked (batch_size, 1, n_x) and ``snapshot_front``/``snapshot_tip``
  (member, time); NaN for members without snapshots;
* ``batch_digest`` (batch, 32): sha256 of every value the batch owns (its
  inputs as it read them, its results, deposit and snapshots), written just
  before the flag, so ``slumpwarp verify`` and a resume find damaged chunks;
* ``batch_done`` (batch,), one chunk per batch, set to 1 after every other
  array of that batch is written. A batch without its flag is redone on resume
  (chunk existence proves nothing: all-fill chunks are never stored).

Writing order: metadata-only template (every array, no data), then the
coordinates and inputs, then root attr ``inputs_complete = true``; then batches.
"""

from __future__ import annotations

import datetime
import errno
import hashlib
import logging
import os
import platform
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr

from ..core.contract import (CF_UNITS, ENSEMBLE_SCHEMA, INPUTS, PAPER_UNITS, POSTERIOR_KIND,  # noqa: F401
                             RESULTS, SCALES, SNAPSHOT_POSITIONS, SNAPSHOT_PROFILES, TIME_UNITS,
                             unit_attrs)
from ..core.initial_states import describe as describe_initial
from ..core.parameters import ParameterError
from ..core.solver import Reason, SolveResult, Status
from .bed_spec import BED_INPUTS
from .closure_spec import CLOSURE_INPUTS
from .sampling import Samples
from .spec import EnsembleSpec, parse_spec, spec_differences

log = logging.getLogger(__name__)

SCHEMA = ENSEMBLE_SCHEMA
SCHEMA_VERSION = 6  # 2: batch_digest, snapshots; 3: refailure results, closure inputs, variants;
#                     4: bed fields as functions of position in metres (bed.smallest_scale),
#                        refailure_count after the front's first arrest only, surge_count;
#                     5: each variant's viscosity closure and steady-depth tolerance
#                        (SCHEMA_5_ARRAYS) and each member's nu, ``viscosity``: a reader of a
#                        version-4 store had to re-parse the ensemble text to know them.
#                        Adds arrays only, so version-4 stores resume (they lack them);
#                     6: the result t_bulk_stop (the grid-converged stop time, SolveResult.t_bulk_stop)
#                        and root attr stop_discharge (its threshold, Numerics.stop_discharge).
#                        Adds one array only, so version-4 and 5 stores resume without it (their
#                        batches, old and new, record no t_bulk_stop; open_results reads it as NaN)
# versions a run may resume: a version-2 store lacks the arrays of version 3, and every
# reader and writer keys off which arrays the store has
# Stores before version 4 drew bed fields cell by cell and counted every event as a
# refailure: resuming one would mix two beds or two meanings of refailure_count in one
# ensemble. They still open, verify and summarize.
RESUMABLE_VERSIONS = (4, 5, 6)


class StoreError(ParameterError):
    """The output store cannot be used (locked by another run, unwritable, disk full, not
    ours): a one-line message; the CLI exits with status 2. Finished batches stay saved."""


# errno values that mean "this output cannot be written", not a bug: reported in one line
WRITE_ERRNOS = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
                errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
                errno.EPERM: "operation not permitted", errno.ENOTDIR: "a parent is not a directory",
                errno.ENOENT: "a parent directory does not exist"}


def write_error(err: BaseException, path) -> StoreError | None:
    """The one-line StoreError for an OSError from writing ``path``; None for other errors."""
    if isinstance(err, OSError) and err.errno in WRITE_ERRNOS:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        return StoreError(f"cannot write {str(path)!r}: {WRITE_ERRNOS[err.errno]}{where}")
    return None


def check_output_path(path) -> None:
    """Refuse an output whose parent is missing, not a directory or not writable."""
    parent = Path(path).absolute().parent
    if not parent.exists():
        raise StoreError(f"output {str(path)!r}: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise StoreError(f"output {str(path)!r}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK) or not probe_writable(parent):
        raise StoreError(f"output {str(path)!r}: directory {str(parent)!r} is not writable")
    if Path(path).exists() and not Path(path).is_dir():
        raise StoreError(f"output {str(path)!r} is a file, not a zarr store directory")


def probe_writable(directory) -> bool:
    """True if a file can be created in ``directory`` (os.access says yes to root everywhere,
    /proc included): creates and removes a small temporary file."""
    import tempfile
    try:
        fd, name = tempfile.mkstemp(prefix=".slumpwarp-probe-", dir=str(directory))
    except OSError:
        return False
    os.close(fd)
    try:
        os.unlink(name)
    except OSError:
        pass
    return True


# The inputs', results' and snapshots' names, units and long names (INPUTS, RESULTS,
# SNAPSHOT_PROFILES, SNAPSHOT_POSITIONS), the unit contract (unit_attrs) and the store kinds
# are core/contract.py's, imported above.

# closure and bed inputs, stored only when the ensemble uses them (EnsembleSpec.closure_inputs):
# name: (units, long name); float64 (member,), NaN where the member's law does not use it
CLOSURE_INPUT_ATTRS = {**{k: (ci.units, ci.long_name) for k, ci in CLOSURE_INPUTS.items()},
                       **{name: (units, long_name) for name, units, long_name in BED_INPUTS.values()}}
VARIANT_ARRAYS = ("variant_name", "variant_law", "variant_shape_factor", "variant_refailure_min_rest",
                  "variant_t_max_factor", "variant_viscosity", "variant_viscosity_nu",
                  "variant_steady_depth_rate")
# the arrays schema version 5 added (ADDED_IN): readers key off whether a store has them
SCHEMA_5_ARRAYS = ("variant_viscosity", "variant_viscosity_nu", "variant_steady_depth_rate", "viscosity")
# the per-member nu as the solver uses it: lock units, nu' = nu / (x0 (K g cos(theta))^(1/2))
VISCOSITY_LOCK_UNITS = "x0 (K g cos(theta))^(1/2)"
# SI units of a viscosity nu (m^(3/2)/s), spelled so that pint parses it
VISCOSITY_SI_UNITS = "m^1.5/s"
# the arrays schema version 6 added (ADDED_IN)
SCHEMA_6_ARRAYS = ("t_bulk_stop",)

CASE_ARRAYS = ("case_name", "case_material", "case_slope_deg", "case_aspect_ratio",
               "case_members", "case_first_member")


@dataclass(frozen=True)
class Grid:
    """The common deposit grid: ``n_x`` cell centres x/x0 = (i + 1/2) / cells_per_lock."""

    cells_per_lock: int
    n_x: int

    @property
    def x(self) -> np.ndarray:
        return (np.arange(self.n_x) + 0.5) / self.cells_per_lock

    @classmethod
    def of(cls, spec: EnsembleSpec, samples: Samples) -> "Grid":
        """As many cells as the solver gives the longest chute (in lock lengths) of the ensemble."""
        cpl = spec.numerics.numerics.cells_per_lock
        cells = np.maximum(np.rint(samples.chute_length / samples.lock_length * cpl), cpl)
        return cls(cpl, int(cells.max()))


def _array(group, name, shape, chunks, dtype, fill, dims, attrs):
    if "units" in attrs:
        attrs = {**attrs, **unit_attrs(attrs["units"])}
    return group.create_array(name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
                              dimension_names=dims, attributes=attrs)


def provenance(spec: EnsembleSpec, device: str) -> dict:
    from .. import __version__
    import warp
    return {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
        "ensemble_name": spec.name, "ensemble_description": spec.description,
        "ensemble_text": spec.text, "ensemble_sha256": spec.fingerprint, "seed": spec.seed,
        "n_members": spec.n_members, "batch_size": spec.batch_size, "n_batches": spec.n_batches,
        "case_names": [c.name for c in spec.cases],
        # the initial state of each case ("lock": the paper's lock release, which the theory
        # comparisons of the summary and figures assume) and where relative profile files are
        "case_initial_states": [describe_initial(c.initial) for c in spec.cases],
        "lock_releases_only": spec.lock_releases_only,
        # the chute's ends (core/boundaries.py; "left=wall right=open": the paper's chute)
        "boundaries": spec.boundaries.describe(),
        "ensemble_dir": spec.base_dir,
        "precision": spec.numerics.numerics.precision,
        "cells_per_lock": spec.numerics.numerics.cells_per_lock,
        # the refined start of lock releases (Numerics.start_refinement; 1: none); a store
        # written before these attrs had none (its text has no start_refinement: 1 on resume)
        "start_refinement": spec.numerics.numerics.start_refinement,
        "start_cells": spec.numerics.numerics.start_cells,
        "K_mode": spec.numerics.K_mode,
        # the discharge threshold of t_bulk_stop (Numerics.stop_discharge, in h0 (K g cos(theta)
        # h0)^(1/2)); schema 6 on (an older store has neither the attr nor the array)
        "stop_discharge": spec.numerics.numerics.stop_discharge,
        "device": device, "package_version": __version__, "warp_version": warp.__version__,
        "numpy_version": np.__version__, "zarr_version": zarr.__version__,
        "python_version": platform.python_version(), "host": platform.node(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "units": "results in the paper's dimensionless units; inputs SI and degrees",
        "unit_contract": "docs/data.md: units attrs parse in pint and CF; a result with units '1' "
                         "and attr scale = V is in SI once multiplied by V (open_results adds "
                         "time_scale and velocity_scale)",
        "scales": {k: v[0] for k, v in SCALES.items()},
        "status_values": {s.name.lower(): int(s) for s in Status},
        "reason_values": {r.name.lower(): int(r) for r in Reason},
        "inputs_complete": False,
    }


def create_template(path: str | Path, spec: EnsembleSpec, samples: Samples, grid: Grid,
                    device: str, warnings: list[str] = ()) -> zarr.Group:
    """Metadata-only store: every array, no data. Then :func:`write_inputs` fills the inputs.
    ``path``: a directory, or a zarr Store (:func:`schema_arrays` builds one in memory)."""
    target = path if isinstance(path, zarr.abc.store.Store) else str(path)
    root = zarr.open_group(target, mode="w", zarr_format=3)
    attrs = provenance(spec, device)
    attrs["sampling_warnings"] = list(warnings)
    root.attrs.update(attrs)
    n, b = spec.n_members, spec.batch_size
    _array(root, "member", (n,), (b,), "int64", 0, ["member"],
           {"long_name": "global member index (the sampling stream is (seed, member))", "units": "1"})
    _array(root, "x", (grid.n_x,), (grid.n_x,), "float64", np.nan, ["x"],
           {"long_name": "cell centre x/x0 of the deposit grid", "units": "x0",
            "cells_per_lock": grid.cells_per_lock})
    n_case = len(spec.cases)
    _array(root, "case", (n_case,), (n_case,), "int32", 0, ["case"], {"long_name": "case index", "units": "1"})
    _array(root, "case_name", (n_case,), (n_case,), str, "", ["case"], {"long_name": "case name"})
    _array(root, "case_material", (n_case,), (n_case,), str, "", ["case"],
           {"long_name": "Table I material key"})
    _array(root, "case_slope_deg", (n_case,), (n_case,), "float64", np.nan, ["case"],
           {"long_name": "nominal slope (centre of its distribution)", "units": "degree"})
    _array(root, "case_aspect_ratio", (n_case,), (n_case,), "float64", np.nan, ["case"],
           {"long_name": "nominal aspect ratio h0/x0 (from the centres of the lock distributions)",
            "units": "1"})
    _array(root, "case_members", (n_case,), (n_case,), "int64", 0, ["case"],
           {"long_name": "members of the case", "units": "1"})
    _array(root, "case_first_member", (n_case,), (n_case,), "int64", 0, ["case"],
           {"long_name": "first member of the case (members are contiguous per case)", "units": "1"})
    for name, (dtype, units, long_name) in INPUTS.items():
        fill = -1 if dtype.startswith("int") else np.nan
        _array(root, name, (n,), (b,), dtype, fill, ["member"],
               {"long_name": long_name, "units": units, "role": "input"})
    for name in spec.closure_inputs:
        units, long_name = CLOSURE_INPUT_ATTRS[name]
        _array(root, name, (n,), (b,), "float64", np.nan, ["member"],
               {"long_name": long_name + " (NaN: not used by the member's law)", "units": units,
                "role": "input"})
    if spec.is_viscous:  # like the closure inputs: stored only when some variant uses it
        _array(root, "viscosity", (n,), (b,), "float64", np.nan, ["member"],
               {"long_name": "viscosity nu in lock units as the solver uses it, nu [m^(3/2)/s] / "
                             "(x0 (K g cos(theta))^(1/2)) (0: the member's variant is inviscid)",
                "units": "1", "si_units": VISCOSITY_SI_UNITS, "dimensionless_units": VISCOSITY_LOCK_UNITS,
                "role": "input"})
    if spec.has_variants:
        _array(root, "variant", (n,), (b,), "int32", -1, ["member"],
               {"long_name": "index of the member's closure variant along dimension variant",
                "units": "1", "role": "input"})
        n_var = spec.n_variants
        for name, dtype, fill, attrs in (
                ("variant_name", str, "", {"long_name": "variant name"}),
                ("variant_law", str, "", {"long_name": "friction law (slumpwarp.rheology.FrictionLaw)"}),
                ("variant_shape_factor", "float64", np.nan, {"long_name": "momentum shape factor beta",
                                                             "units": "1"}),
                ("variant_refailure_min_rest", "float64", np.nan,
                 {"long_name": "rest time before a cell counts as deposited", "units": TIME_UNITS}),
                ("variant_t_max_factor", "float64", np.nan,
                 {"long_name": "time limit / default time limit", "units": "1"}),
                ("variant_viscosity", str, "",
                 {"long_name": "viscosity closure (slumpwarp.core.viscosity.VISCOSITY_FORMS: none, "
                               "constant, gray_edwards)"}),
                ("variant_viscosity_nu", "float64", np.nan,
                 {"long_name": "the constant closure's viscosity nu (NaN unless viscosity = constant)",
                  "units": VISCOSITY_SI_UNITS}),
                ("variant_steady_depth_rate", "float64", np.nan,
                 {"long_name": "depth change per unit time below which a depth counts as unchanged "
                               "(no_mass_moving rule; Rheology.depth_rate_tolerance, in h0 per "
                               "x0/sqrt(K g cos(theta) h0))", "units": "1",
                  "dimensionless_units": "h0 / (x0/sqrt(K g cos(theta) h0))"})):
            _array(root, name, (n_var,), (n_var,), dtype, fill, ["variant"], attrs)
    for name, (dtype, fill, units, long_name) in RESULTS.items():
        attrs = {"long_name": long_name, "units": units, "role": "result"}
        if name in ("status", "reason"):
            enum = Status if name == "status" else Reason
            attrs["flag_values"] = [int(e) for e in enum]
            attrs["flag_meanings"] = " ".join(e.name.lower() for e in enum)
        if name == "t_bulk_stop":
            attrs["stop_discharge"] = spec.numerics.numerics.stop_discharge
        _array(root, name, (n,), (b,), dtype, fill, ["member"], attrs)
    dtype = spec.numerics.numerics.precision
    if spec.store_deposit:
        _array(root, "deposit", (n, grid.n_x), (b, grid.n_x), dtype, np.nan, ["member", "x"],
               {"long_name": "final depth h/h0 on x (NaN beyond the member's chute end)",
                "units": "h0", "role": "result"})
    if spec.snapshots is not None:
        n_t = len(spec.snapshots.times)
        _array(root, "time", (n_t,), (n_t,), "float64", np.nan, ["time"],
               {"long_name": "snapshot time (dimensionless, the same for every member)",
                "units": TIME_UNITS})
        _array(root, "has_snapshots", (n,), (b,), "uint8", 0, ["member"],
               {"long_name": "1 where the member records snapshots", "units": "1", "role": "input",
                "members_per_case": spec.snapshots.members_per_case or "all"})
        for name, (units, long_name) in SNAPSHOT_PROFILES.items():
            _array(root, name, (n, n_t, grid.n_x), (b, 1, grid.n_x), dtype, np.nan,
                   ["member", "time", "x"], {"long_name": long_name + " (NaN: no snapshot, beyond the "
                                             "chute end, or a time the member did not reach)",
                                             "units": units, "role": "result"})
        for name, (units, long_name) in SNAPSHOT_POSITIONS.items():
            _array(root, name, (n, n_t), (b, n_t), "float64", np.nan, ["member", "time"],
                   {"long_name": long_name, "units": units, "role": "result"})
    _array(root, "batch_digest", (spec.n_batches, 32), (1, 32), "uint8", 0, ["batch", "digest_byte"],
           {"long_name": "sha256 of the batch's inputs and results as written (see storage.digest)",
            "units": "1"})
    _array(root, "batch_done", (spec.n_batches,), (1,), "uint8", 0, ["batch"],
           {"long_name": "1 once every array of the batch is written (written last)", "units": "1",
            "batch_size": b})
    return root


def coordinate_values(spec: EnsembleSpec, grid: Grid) -> dict[str, np.ndarray]:
    """The arrays of the store that do not depend on the sample: the ``member`` and ``x``
    coordinates, the case and variant tables and the snapshot times, name -> values."""
    offsets = spec.case_offsets
    out = {"member": np.arange(spec.n_members, dtype=np.int64), "x": grid.x,
           "case": np.arange(len(spec.cases), dtype=np.int32),
           "case_name": np.array([c.name for c in spec.cases]),
           "case_material": np.array([c.material for c in spec.cases]),
           "case_slope_deg": np.array([c.slope_deg.nominal for c in spec.cases]),
           "case_aspect_ratio": np.array([c.nominal_aspect_ratio for c in spec.cases]),
           "case_members": np.diff(offsets), "case_first_member": offsets[:-1]}
    if spec.has_variants:
        variants = spec.variants
        out["variant_name"] = np.array([v.name for v in variants])
        out["variant_law"] = np.array([v.rheology.law for v in variants])
        out["variant_shape_factor"] = np.array([v.rheology.shape_factor for v in variants])
        out["variant_refailure_min_rest"] = np.array([v.rheology.refailure_min_rest for v in variants])
        out["variant_t_max_factor"] = np.array([v.t_max_factor for v in variants])
        out["variant_viscosity"] = np.array([v.viscosity.form for v in variants])
        out["variant_viscosity_nu"] = np.array([v.viscosity.nu if v.viscosity.form == "constant" else np.nan
                                                for v in variants], dtype=np.float64)
        out["variant_steady_depth_rate"] = np.array([v.rheology.depth_rate_tolerance for v in variants],
                                                    dtype=np.float64)
    if spec.snapshots is not None:
        out["time"] = np.asarray(spec.snapshots.times, dtype=np.float64)
    return out


def input_values(spec: EnsembleSpec, samples: Samples) -> dict[str, np.ndarray]:
    """The (member,) input arrays of ``samples`` as the store holds them, name -> values."""
    out = {name: getattr(samples, name) for name in INPUTS}
    out.update({name: samples.closure[name] for name in spec.closure_inputs})
    if spec.is_viscous:
        out["viscosity"] = samples.viscosity
    if spec.has_variants:
        out["variant"] = samples.variant
    if spec.snapshots is not None:
        out["has_snapshots"] = spec.snapshot_mask(samples.member).astype(np.uint8)
    return out


def write_inputs(root: zarr.Group, spec: EnsembleSpec, samples: Samples, grid: Grid) -> None:
    write_coordinates(root, spec, grid)
    for name, values in input_values(spec, samples).items():
        root[name][:] = values
    root.attrs["inputs_complete"] = True


def write_coordinates(root: zarr.Group, spec: EnsembleSpec, grid: Grid, names=None) -> None:
    """Write the coordinate and table arrays (all, or only ``names``)."""
    for name, values in coordinate_values(spec, grid).items():
        if names is None or name in names:
            root[name][:] = values


def rewrite_inputs(root: zarr.Group, spec: EnsembleSpec, samples: Samples, rows: slice) -> None:
    """Write the seeded inputs of ``rows`` again (repair of damaged input chunks); only those
    the store has (a version-4 store has no ``viscosity``)."""
    for name, values in input_values(spec, samples).items():
        if name in root:
            root[name][rows] = values


# --------------------------------------------------------------------------- the schema's arrays

# arrays that stores of older schema versions never had: name -> the version that added it
# (version 3: refailure results, closure inputs and variants; 4: surge_count; 5: the variants'
# viscosity and steady-depth tolerance, the members' viscosity; 6: t_bulk_stop)
ADDED_IN = {**{name: 3 for name in list(RESULTS)[list(RESULTS).index("refailure_count"):]},
            **{name: 3 for name in list(CLOSURE_INPUT_ATTRS) + ["variant", *VARIANT_ARRAYS]},
            "surge_count": 4,
            **{name: 5 for name in SCHEMA_5_ARRAYS},
            **{name: 6 for name in SCHEMA_6_ARRAYS}}


def store_grid(root: zarr.Group, spec: EnsembleSpec) -> Grid:
    """The store's deposit grid: from its ``x`` array, else from an array along ``x``, else
    recomputed from its inputs (or, lacking those too, the seeded sample)."""
    cpl = spec.numerics.numerics.cells_per_lock
    for name, axis in (("x", 0), ("deposit", 1), ("snapshot_h", 2)):
        try:
            return Grid(cpl, int(root[name].shape[axis]))
        except Exception:  # noqa: BLE001 - missing or unreadable metadata: try the next
            continue
    try:
        from types import SimpleNamespace
        return Grid.of(spec, SimpleNamespace(chute_length=root["chute_length"][:],
                                             lock_length=root["lock_length"][:]))
    except Exception:  # noqa: BLE001
        from .sampling import sample_members
        return Grid.of(spec, sample_members(spec))


def schema_arrays(root: zarr.Group) -> dict[str, "zarr.Array"]:
    """Every array the store's schema requires, name -> its metadata-only template array
    (built in memory by :func:`create_template` from the store's ensemble text, batch size
    and grid): what :func:`check_arrays` compares and :func:`recreate_arrays` writes back."""
    from dataclasses import replace
    spec = replace(spec_of(root), batch_size=int(root.attrs["batch_size"]))
    grid = store_grid(root, spec)
    template = create_template(zarr.storage.MemoryStore(), spec, None, grid, str(root.attrs.get("device")))
    version = int(root.attrs.get("schema_version", SCHEMA_VERSION))
    return {name: arr for name, arr in sorted(template.arrays())
            if ADDED_IN.get(name, 0) <= version}


def check_arrays(root: zarr.Group, required: dict | None = None) -> dict[str, str]:
    """The arrays the schema requires that the store lacks or holds with another shape,
    chunking or dtype (name -> problem); metadata only, no chunk is read."""
    required = schema_arrays(root) if required is None else required
    problems = {}
    for name, want in required.items():
        try:
            have = root[name]
        except KeyError:
            problems[name] = "missing (its metadata, zarr.json, is lost)"
            continue
        except Exception as err:  # noqa: BLE001 - metadata that does not parse
            problems[name] = f"its metadata is unreadable ({type(err).__name__})"
            continue
        if not isinstance(have, zarr.Array):
            problems[name] = "is a group, not an array"
        elif (have.shape, have.chunks, have.dtype) != (want.shape, want.chunks, want.dtype):
            problems[name] = (f"shape {have.shape}, chunks {have.chunks}, dtype {have.dtype} differ from "
                              f"the schema's {want.shape}, {want.chunks}, {want.dtype}")
    return problems


def recreate_arrays(root: zarr.Group, names, required: dict | None = None) -> list[str]:
    """Write the schema's metadata of ``names`` back into the store (their chunks, where
    they survive, are kept: a run's digests then tell which batches still hold), and the
    values of those that are coordinates or tables. Returns the names written."""
    from zarr.core.buffer import default_buffer_prototype
    required = schema_arrays(root) if required is None else required
    names = [n for n in names if n in required]
    base = getattr(root.store, "root", None)
    for name in names:
        meta = required[name].metadata.to_buffer_dict(default_buffer_prototype())["zarr.json"].to_bytes()
        if base is not None:  # a local store: the metadata file only, chunks untouched
            where = Path(base) / root.path / name
            if where.exists() and not where.is_dir():
                where.unlink()
            where.mkdir(parents=True, exist_ok=True)
            (where / "zarr.json").write_bytes(meta)
        else:
            want = required[name]
            root.create_array(name, shape=want.shape, chunks=want.chunks, dtype=want.dtype,
                              fill_value=want.fill_value, dimension_names=want.metadata.dimension_names,
                              attributes=dict(want.attrs), overwrite=True)
        log.warning("array %s recreated from the store's schema", name)
    root = zarr.open_group(root.store, path=root.path, mode="r+", zarr_format=3)
    from dataclasses import replace
    spec = replace(spec_of(root), batch_size=int(root.attrs["batch_size"]))
    write_coordinates(root, spec, store_grid(root, spec), names)
    return names


def existing_batch_size(path: str | Path, spec: EnsembleSpec) -> int | None:
    """Batch size of the store at ``path`` if it holds this very ensemble (for a resume)."""
    path = Path(path)
    if not path.exists():
        return None
    root = _existing_store(path)
    if root is None or root.attrs.get("schema") != SCHEMA or ensemble_differences(root, spec):
        return None
    return int(root.attrs["batch_size"])


def ensemble_differences(root: zarr.Group, spec: EnsembleSpec) -> list[str]:
    """``[]`` when the store holds the ensemble of ``spec`` (the same text, or a text that
    parses to the same spec: comments, spacing, key order), else the keys that differ
    (spec.spec_differences). ``spec``'s batch size is compared as its text writes it."""
    if root.attrs.get("ensemble_sha256") == spec.fingerprint:
        return []
    try:
        stored = spec_of(root)
    except ParameterError as err:
        return [f"the stored ensemble text ({err})"]
    return spec_differences(stored, parse_spec(spec.text, source="the ensemble file", base_dir=spec.base_dir))


def open_store(path: str | Path, spec: EnsembleSpec, samples_factory, device: str,
               overwrite: bool = False) -> zarr.Group:
    """The store for ``spec`` at ``path``: reopened for resume when it holds the same ensemble
    spec (spec.spec_differences), created otherwise. ``samples_factory()`` -> (Samples, warnings) is called only when
    the inputs must be written. Refuses a path holding anything else unless ``overwrite``.

    A new store is built (template and inputs) in ``PATH.partial`` and renamed to ``path``
    once its inputs are complete, so a run killed meanwhile leaves nothing at ``path``.
    Call it under the store's lock (:mod:`slumpwarp.ensemble.store_lock`)."""
    path = Path(path)
    check_output_path(path)
    if path.exists():
        root = _existing_store(path)
        ours = root is not None and root.attrs.get("schema") == SCHEMA
        differences = ensemble_differences(root, spec) if ours else None
        same = differences == []
        if same and root.attrs.get("ensemble_sha256") != spec.fingerprint and not overwrite:
            log.info("the ensemble file differs from the text stored in %s only in its writing "
                     "(comments, spacing, order): the same ensemble, resumed", path)
        if root is None and path.is_dir() and any(path.iterdir()):
            raise StoreError(f"output {str(path)!r} is a non-empty directory that is not a slumpwarp "
                             "store; --overwrite will not delete it: choose another --out")
        if same and not overwrite and root.attrs.get("inputs_complete", False):
            version = root.attrs.get("schema_version")
            if version not in RESUMABLE_VERSIONS:
                raise StoreError(f"output {str(path)!r} was written with store schema version {version} "
                                 f"(this is version {SCHEMA_VERSION}: bed fields as functions of "
                                 "position, refailures counted after the front's first arrest), so its "
                                 "finished batches cannot be continued; pass --overwrite to rebuild it")
            _note_device(root, device)
            if "t_bulk_stop" not in root:
                log.warning("%s: store schema version %s has no t_bulk_stop (added in version 6); "
                            "the batches this run adds do not record it either, and open_results "
                            "reads it as NaN; pass --overwrite to rebuild the store with it", path, version)
            return root
        empty_dir = root is None and path.is_dir()
        if not same and not overwrite and not empty_dir:
            what = (f"ensemble {root.attrs.get('ensemble_name')!r} from another ensemble text "
                    f"(seed {root.attrs.get('seed')})" if ours
                    else _other_kind(path) or "something other than a slumpwarp ensemble store")
            why = f" (the ensembles differ in: {_listed(differences)})" if differences else ""
            raise StoreError(f"output {str(path)!r} holds {what}; pass --overwrite to replace it{why}")
    partial = path.with_name(path.name + ".partial")
    try:
        if partial.exists():
            shutil.rmtree(partial)
        samples, warnings = samples_factory()
        grid = Grid.of(spec, samples)
        create_template(partial, spec, samples, grid, device, warnings)
        write_inputs(zarr.open_group(str(partial), mode="r+", zarr_format=3), spec, samples, grid)
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        os.replace(partial, path)
    except OSError as err:
        raise write_error(err, path) or err from None
    return zarr.open_group(str(path), mode="r+", zarr_format=3)


def _listed(keys, most: int = 6) -> str:
    return ", ".join(keys[:most]) + (f" and {len(keys) - most} more" if len(keys) > most else "")




def posterior_info(path) -> dict | None:
    """What a posterior store (written by ``slumpwarp calibrate``) holds, or None for a path
    that is not one: samples, experiments, ESS."""
    root = _existing_store(Path(path), mode="r")
    if root is None or root.attrs.get("kind") != POSTERIOR_KIND:
        return None
    try:
        samples = int(root["weight"].shape[0])
    except Exception:  # noqa: BLE001
        samples = None
    return {"store": str(path), "kind": POSTERIOR_KIND, "samples": samples,
            "experiments": list(root.attrs.get("experiments", [])), "ess": root.attrs.get("ess"),
            "state": root.attrs.get("state", "complete")}  # "running": calibrate's PATH.partial


def _other_kind(path) -> str | None:
    info = posterior_info(path)
    if info is None:
        return None
    return f"a posterior store written by `slumpwarp calibrate` ({info['samples']} weighted samples)"


def not_an_ensemble_store(path, what: str = "") -> StoreError:
    """The one-line StoreError for a path that is no ensemble store, saying what it is when
    it is a posterior store; ``what``: the command's view of it (", which verify checks")."""
    info = posterior_info(path)
    if info is None:
        return StoreError(f"store {str(path)!r} is not a slumpwarp ensemble store")
    return StoreError(f"store {str(path)!r} is a posterior store written by `slumpwarp calibrate` "
                      f"({info['samples']} weighted samples, experiments {', '.join(info['experiments'])}), "
                      f"not an ensemble store{what}; `slumpwarp summarize` and `slumpwarp figures` read it")


def _note_device(root: zarr.Group, device: str) -> None:
    if root.attrs.get("device") != device:
        log.warning("store was started on %s; resuming on %s", root.attrs.get("device"), device)
        used = set(root.attrs.get("devices_used", [root.attrs.get("device")]))
        root.attrs["devices_used"] = sorted(used | {device})


def _existing_store(path: Path, mode: str = "r+") -> zarr.Group | None:
    if not (path / "zarr.json").is_file():
        return None
    try:
        return zarr.open_group(str(path), mode=mode, zarr_format=3)
    except Exception:  # noqa: BLE001 - any unreadable store is "not ours"
        return None


def done_batches(root: zarr.Group) -> np.ndarray:
    """Flags, shape (batch,): True where the batch finished (every chunk written)."""
    return root["batch_done"][:].astype(bool)


def batch_slice(root: zarr.Group, batch: int) -> slice:
    b, n = int(root.attrs["batch_size"]), int(root.attrs["n_members"])
    return slice(batch * b, min((batch + 1) * b, n))


def input_names(root: zarr.Group) -> list[str]:
    """The (member,) input arrays of the store: the sampled inputs, the closure inputs, the
    members' viscosity and the variant index when the ensemble uses them (and the store's
    schema has them), the snapshot flag when present."""
    extra = [n for n in list(CLOSURE_INPUT_ATTRS) + ["viscosity", "variant"] if n in root]
    return list(INPUTS) + extra + (["has_snapshots"] if "has_snapshots" in root else [])


def result_names(root: zarr.Group) -> list[str]:
    """Every array a batch writes, along ``member`` (a version-2 store has no refailure results)."""
    names = [n for n in RESULTS if n in root] + (["deposit"] if "deposit" in root else [])
    if "time" in root:
        names += list(SNAPSHOT_PROFILES) + list(SNAPSHOT_POSITIONS)
    return names


def read_inputs(root: zarr.Group, rows: slice) -> dict[str, np.ndarray]:
    return {name: root[name][rows] for name in input_names(root)}


def digest(values: dict[str, np.ndarray]) -> np.ndarray:
    """sha256 over the arrays (sorted by name; name, dtype, shape and bytes), shape (32,) uint8."""
    h = hashlib.sha256()
    for name in sorted(values):
        a = np.ascontiguousarray(values[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint8).copy()


def _padded(values: np.ndarray, width: int, dtype, batch: int, what: str) -> np.ndarray:
    if values.shape[-1] > width:
        raise RuntimeError(f"batch {batch}: {what} has {values.shape[-1]} cells, store grid {width}")
    out = np.full(values.shape[:-1] + (width,), np.nan, dtype=dtype)
    out[..., : values.shape[-1]] = values
    return out


def batch_values(root: zarr.Group, batch: int, result: SolveResult, snapshot_rows=None) -> dict[str, np.ndarray]:
    """The values one batch writes, name -> array in the store's dtype and region shape.
    ``result`` covers every member of the batch; ``result.snapshots`` only the members at
    positions ``snapshot_rows`` of the batch (default: all of them)."""
    rows = batch_slice(root, batch)
    n = rows.stop - rows.start
    out = {name: np.asarray(getattr(result, name)).astype(RESULTS[name][0]) for name in RESULTS
           if name in root}
    if "deposit" in root:
        out["deposit"] = _padded(result.deposit, root["deposit"].shape[1], root["deposit"].dtype,
                                 batch, "deposit")
    if "time" in root:
        _, n_t, n_x = root["snapshot_h"].shape
        snap = result.snapshots
        picked = np.arange(n) if snapshot_rows is None else np.asarray(snapshot_rows, dtype=np.int64)
        for name, field in (("snapshot_h", "h"), ("snapshot_u", "u")):
            full = np.full((n, n_t, n_x), np.nan, dtype=root[name].dtype)
            if picked.size:
                full[picked] = _padded(getattr(snap, field), n_x, root[name].dtype, batch, name)
            out[name] = full
        for name, field in (("snapshot_front", "front"), ("snapshot_tip", "tip")):
            full = np.full((n, n_t), np.nan)
            if picked.size:
                full[picked] = getattr(snap, field)
            out[name] = full
    return out


def write_batch(root: zarr.Group, batch: int, result: SolveResult, inputs: dict[str, np.ndarray],
                snapshot_rows=None) -> None:
    """Write one batch's results into its own chunks, then its digest (over ``inputs``, as the
    batch read them, and the results), then (last) its completion flag."""
    rows = batch_slice(root, batch)
    values = batch_values(root, batch, result, snapshot_rows)
    for name, v in values.items():
        root[name][rows] = v
    root["batch_digest"][batch] = digest({**inputs, **values})
    root["batch_done"][batch] = 1


def open_results(path: str | Path, exclude_batches=()):
    """The store as an xarray Dataset (lazy dask arrays; ``consolidated=False``) in the data
    contract's layout (docs/data.md), for stores of every schema version: dims ``member``,
    ``x`` and ``t`` (the zarr arrays' ``time``) with index coordinates; ``units`` attrs that
    pint and CF parse, with ``scale`` naming the per-member SI variable that converts a
    dimensionless result (one multiplication); ``time_scale`` [s] and ``velocity_scale``
    [m/s] added (lazily, from lock_length, lock_height, K and slope_deg).

    ``exclude_batches``: finished batches to leave out, damaged ones (verify.damaged_batches):
    their members read as not run (status -1, results NaN or -1) and their inputs as the
    seeded sample gives them, and none of their chunks is read (a chunk that does not decode
    never reaches the reader)."""
    import xarray as xr
    if not len(exclude_batches):
        return contract_layout(xr.open_zarr(str(path), consolidated=False))
    # dask chunks = zarr chunks: every block along member is exactly one batch
    ds = xr.open_zarr(str(path), consolidated=False, chunks={})
    return contract_layout(_without_batches(ds, path, sorted(int(b) for b in exclude_batches)))


def _without_batches(ds, path, batches):
    """``ds`` (opened with its zarr chunks) with the blocks of ``batches`` replaced, along
    ``member``, by not-run results and the seeded inputs; the replaced blocks are never read."""
    import dask.array as da
    from dataclasses import replace
    from .sampling import sample_members
    root = zarr.open_group(str(path), mode="r", zarr_format=3)
    b = int(root.attrs["batch_size"])
    spec = replace(spec_of(root), batch_size=b)
    samples = {k: input_values(spec, sample_members(spec, np.arange(spec.batch_range(k).start,
                                                                      spec.batch_range(k).stop)))
               for k in batches}
    out = ds.copy()
    for name, var in ds.variables.items():
        if "member" not in var.dims or name == "member" or var.attrs.get("role") not in ("input", "result"):
            continue
        axis = var.dims.index("member")
        data = var.data if isinstance(var.data, da.Array) else da.from_array(np.asarray(var.data))
        data = data.rechunk({axis: b}) if data.chunks[axis][:-1] != (b,) * (len(data.chunks[axis]) - 1) else data
        blocks = []
        for k in range(data.numblocks[axis]):
            index = tuple(k if i == axis else slice(None) for i in range(data.ndim))
            block = data.blocks[index]
            if k in samples:
                if var.attrs.get("role") == "input" and name in samples[k]:
                    values = np.asarray(samples[k][name], dtype=data.dtype)
                    block = da.from_array(values.reshape(block.shape), chunks=block.chunks)
                else:
                    fill = np.nan if np.issubdtype(data.dtype, np.floating) else -1
                    block = da.full(block.shape, fill, dtype=data.dtype, chunks=block.chunks)
            blocks.append(block)
        out[name] = var.copy(data=da.concatenate(blocks, axis=axis))
    return out


def absent_note(version) -> str:
    """Why a store of schema ``version`` (before 6) reads ``t_bulk_stop`` as NaN."""
    return (f"not recorded: the store was written with schema version {version}, before t_bulk_stop "
            "was stored (version 6); every value is NaN (rerun with --overwrite to record it)")


def contract_layout(ds):
    """A store Dataset in the contract's layout (see open_results). A store of schema version
    5 or older has no ``t_bulk_stop``: it is added as NaN, with attr ``absent`` saying why."""
    from ..core.parameters import GRAVITY
    if "time" in ds.dims:
        ds = ds.rename({"time": "t"})
    if "t_bulk_stop" not in ds and "t_stop" in ds:
        import xarray as xr
        dtype, fill, units, long_name = RESULTS["t_bulk_stop"]
        ds["t_bulk_stop"] = xr.full_like(ds["t_stop"], np.nan, dtype=dtype).assign_attrs(
            long_name=long_name, units=units, role="result",
            absent=absent_note(ds.attrs.get("schema_version", "?")))
    for var in ds.variables.values():
        units = var.attrs.get("units")
        if isinstance(units, str) and (units in PAPER_UNITS or units in CF_UNITS) and "scale" not in var.attrs:
            var.attrs.update(unit_attrs(units))
    if all(k in ds for k in ("lock_length", "lock_height", "K", "slope_deg")):
        speed = np.sqrt(ds["K"] * GRAVITY * np.cos(np.radians(ds["slope_deg"])) * ds["lock_height"])
        if "velocity_scale" not in ds:
            ds["velocity_scale"] = speed.assign_attrs(units="m/s", long_name=SCALES["velocity_scale"][1],
                                                      role="scale")
        if "time_scale" not in ds:
            ds["time_scale"] = (ds["lock_length"] / speed).assign_attrs(
                units="s", long_name=SCALES["time_scale"][1], role="scale")
    return ds


def store_summary(path: str | Path) -> dict:
    """Members and batches done, and the count per status among done members."""
    path = Path(path)
    if not path.exists():
        raise StoreError(f"store {str(path)!r} does not exist")
    root = _existing_store(path, mode="r")
    if root is None or root.attrs.get("schema") != SCHEMA:
        raise not_an_ensemble_store(path)
    try:
        done = done_batches(root)
        status = root["status"][:]
    except Exception as err:  # noqa: BLE001 - lost metadata or a chunk that does not decode
        raise StoreError(f"store {str(path)!r}: its batch flags or statuses are unreadable "
                         f"({type(err).__name__}: {err}); run `slumpwarp verify {path}`") from None
    b, n = int(root.attrs["batch_size"]), int(root.attrs["n_members"])
    member_done = np.repeat(done, b)[:n]
    status = status[member_done]
    counts = {s.name.lower(): int(np.count_nonzero(status == s)) for s in Status}
    return {"store": str(path), "ensemble_name": root.attrs["ensemble_name"], "seed": root.attrs["seed"],
            "members_done": int(member_done.sum()), "members_total": n,
            "batches_done": int(done.sum()), "batches_total": int(done.size),
            "complete": bool(done.all()), "status_counts": counts,
            "precision": root.attrs["precision"], "device": root.attrs["device"]}


def reopen(path: str | Path) -> zarr.Group:
    """The store for writing batches (workers call this)."""
    return zarr.open_group(str(path), mode="r+", zarr_format=3)


def spec_of(root: zarr.Group) -> EnsembleSpec:
    return parse_spec(root.attrs["ensemble_text"], source="store attrs", base_dir=root.attrs.get("ensemble_dir"))
