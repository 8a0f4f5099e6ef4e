"""Integrity of an ensemble store: what ``slumpwarp verify STORE.zarr`` checks.

    report = verify_store("out.zarr")        # read-only
    report.ok, report.missing, report.damaged
    repair(root, report)                     # clear damaged batches' flags (run resumes them)

Every array the store's schema requires must be there, with the schema's shape, chunks
and dtype (a lost ``zarr.json`` hides an array from zarr; ``repair`` writes the metadata
back and a run refills what its digests then find lost), and the coordinate and case
tables must hold the ensemble's values. Every batch marked done must be readable (every chunk decodes), must hash to
the digest it wrote (any changed, deleted or truncated chunk fails), must hold
a status and a step count (and a refailure count) for each member, and its stored
``eps3`` must be the F - G recomputed from the stored inputs (with the friction law's base
angle, ensemble.solve_inputs). For every member, stored inputs (closure, bed and
variant inputs and the members' ``viscosity`` included) must equal a fresh sample from the stored
ensemble text and seed, and ``K`` and
``eps`` must equal eq. 2.11 and 2.10 recomputed from the stored delta, phi,
theta, x0 and h0.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zarr

from ..core.parameters import ParameterError, earth_pressure_coefficient, eps_cubed
from ..core.solver import Reason, Status
from . import storage
from .sampling import sample_members, solve_group_keys, solve_inputs

log = logging.getLogger(__name__)


@dataclass
class VerifyReport:
    store: str
    batches_total: int
    batches_done: int
    missing: list[int] = field(default_factory=list)  # not marked done
    damaged: dict[int, str] = field(default_factory=dict)  # batch -> first problem found
    damaged_inputs: list[int] = field(default_factory=list)  # batches whose stored inputs are wrong
    damaged_arrays: dict[str, str] = field(default_factory=dict)  # array -> problem (missing, ...)

    @property
    def ok(self) -> bool:
        """Every array there, every batch done and intact."""
        return not self.missing and not self.damaged and not self.damaged_inputs and not self.damaged_arrays

    def as_dict(self) -> dict:
        return {"store": self.store, "ok": self.ok, "batches_total": self.batches_total,
                "batches_done": self.batches_done, "missing": self.missing,
                "damaged": {str(b): why for b, why in self.damaged.items()},
                "damaged_inputs": self.damaged_inputs, "damaged_arrays": self.damaged_arrays}


def open_for_verify(path) -> zarr.Group:
    path = Path(path)
    if not (path / "zarr.json").is_file():
        raise storage.StoreError(f"store {str(path)!r} is not a zarr store")
    try:
        root = zarr.open_group(str(path), mode="r", zarr_format=3)
    except Exception as err:  # noqa: BLE001 - any unreadable root is reported in one line
        raise storage.StoreError(f"store {str(path)!r}: root metadata is unreadable ({type(err).__name__})") from None
    if root.attrs.get("schema") != storage.SCHEMA:
        raise storage.not_an_ensemble_store(path, ", which verify checks")
    if not root.attrs.get("inputs_complete", False):
        raise storage.StoreError(f"store {str(path)!r}: its inputs were never completed; run again")
    return root


def _consistency(root, spec, batch: int, inputs: dict, expected) -> str | None:
    """Problems of one batch's stored inputs: differ from the seeded sample, or K / eps not
    recomputable from delta, phi, theta, x0, h0."""
    for name in storage.INPUTS:
        if not np.array_equal(inputs[name], getattr(expected, name), equal_nan=True):
            return f"input {name} differs from the sample of the stored seed"
    for name in spec.closure_inputs:
        if name not in inputs or not np.array_equal(inputs[name], expected.closure[name], equal_nan=True):
            return f"input {name} differs from the sample of the stored seed"
    if spec.has_variants and ("variant" not in inputs or not np.array_equal(inputs["variant"], expected.variant)):
        return "input variant differs from the ensemble's variant layout"
    # a version-4 store of a viscous ensemble has no viscosity array (its schema does not require it)
    if "viscosity" in inputs and not np.array_equal(inputs["viscosity"], expected.viscosity):
        return "input viscosity differs from the nu the stored seed's sample gives its variant"
    if "has_snapshots" in inputs and not np.array_equal(
            inputs["has_snapshots"], spec.snapshot_mask(expected.member).astype(np.uint8)):
        return "input has_snapshots differs from the ensemble's snapshot request"
    nm = spec.numerics
    try:
        K = np.asarray(earth_pressure_coefficient(inputs["phi_deg"], inputs["delta_deg"], nm.K_mode, nm.K,
                                                  warn=False), dtype=float) * np.ones(inputs["phi_deg"].size)
        eps = np.cbrt(eps_cubed(inputs["lock_length"], inputs["lock_height"], inputs["delta_deg"],
                                inputs["slope_deg"], K))
    except ParameterError as err:
        return f"inputs out of range ({err})"
    if not np.array_equal(K, inputs["K"]):
        return "K differs from eq. 2.11 recomputed from the stored phi, delta"
    if not np.allclose(eps, inputs["eps"], rtol=1e-12, atol=0):
        return "eps differs from eq. 2.10 recomputed from the stored delta, theta, x0, h0, K"
    return None


def _batch_problem(root, spec, batch: int, values: dict) -> str | None:
    """Problems of a done batch's results."""
    if "batch_digest" in root:
        if not np.array_equal(root["batch_digest"][batch], storage.digest(values)):
            return "content differs from the digest written with it (a changed, lost or truncated chunk)"
    status, reason, steps = values["status"], values["reason"], values["steps"]
    if not np.all(np.isin(status, [int(s) for s in Status if s != Status.RUNNING])):
        return "a member has no final status"
    if not np.all(np.isin(reason, [int(r) for r in Reason])) or np.any(steps < 0):
        return "a member has no reason or step count"
    if "refailure_count" in values and np.any(values["refailure_count"] < 0):
        return "a member has no refailure count"
    inputs = {name: values[name] for name in storage.input_names(root)}
    rows = storage.batch_slice(root, batch)
    keys = solve_group_keys(spec, inputs)
    for key in np.unique(keys):
        picked = np.flatnonzero(keys == key)
        try:
            members = solve_inputs(spec, {k: v[picked] for k, v in inputs.items()}, rows.start + picked,
                                   t_max=1.0).members
        except ParameterError as err:
            return f"inputs out of range ({err})"
        if not np.array_equal(members.eps3, values["eps3"][picked]):
            return "eps3 differs from F - G recomputed from the stored inputs"
    return None


def array_problems(root: zarr.Group, required: dict | None = None) -> dict[str, str]:
    """The arrays the schema requires that are lost or altered (storage.check_arrays) and
    the coordinate and table arrays whose values are not the ensemble's: name -> problem."""
    required = storage.schema_arrays(root) if required is None else required
    return storage.check_arrays(root, required) | _coordinate_problems(root, storage.spec_of(root), required)


def verify_store(path_or_root, *, resample: bool = True, arrays: tuple[dict, dict] | None = None) -> VerifyReport:
    """Check the store batch by batch (memory: one batch); read-only. ``arrays``: (the
    schema's arrays, their problems) when the caller has them already (the runner)."""
    root = open_for_verify(path_or_root) if not isinstance(path_or_root, zarr.Group) else path_or_root
    spec = storage.spec_of(root)
    if spec.fingerprint != root.attrs.get("ensemble_sha256"):
        raise storage.StoreError("store attrs: ensemble_text does not match ensemble_sha256")
    if arrays is None:
        required = storage.schema_arrays(root)
        arrays = required, array_problems(root, required)
    required, lost = arrays
    done = _done_flags(root, lost)
    report = VerifyReport(store=str(getattr(root.store, "root", root.store)), batches_total=int(done.size),
                          batches_done=int(done.sum()), damaged_arrays=lost)
    schema = _Schema(required)  # the names the schema requires, whether the store has them or not
    input_names = storage.input_names(schema)
    for batch in range(done.size):
        rows = storage.batch_slice(root, batch)
        names = input_names + (storage.result_names(schema) if done[batch] else [])
        values = {}
        for name in names:
            try:
                if name in lost:
                    raise LookupError(lost[name])
                values[name] = root[name][rows]
            except Exception as err:  # noqa: BLE001 - a chunk that does not decode, whatever the codec says
                if name in input_names:
                    report.damaged_inputs.append(batch)
                if done[batch]:
                    why = lost[name] if name in lost else f"unreadable ({type(err).__name__})"
                    report.damaged[batch] = f"{name}: {why}"
                break
        else:
            expected = sample_members(spec, np.arange(rows.start, rows.stop)) if resample else None
            problem = _consistency(root, spec, batch, values, expected) if resample else None
            if problem is not None:
                report.damaged_inputs.append(batch)
                if done[batch]:
                    report.damaged[batch] = problem
            elif done[batch]:
                problem = _batch_problem(root, spec, batch, values)
                if problem is not None:
                    report.damaged[batch] = problem
        if not done[batch]:
            report.missing.append(batch)
    return report


class _Schema(dict):
    """The schema's arrays as a mapping that storage.input_names / result_names accept in
    place of a store group (``name in schema``)."""


def _done_flags(root, lost: dict) -> np.ndarray:
    """batch_done, all zero when the schema's batch_done array is lost (every batch redone)."""
    if "batch_done" in lost:
        return np.zeros(-(-int(root.attrs["n_members"]) // int(root.attrs["batch_size"])), dtype=bool)
    try:
        return storage.done_batches(root)
    except Exception as err:  # noqa: BLE001
        raise storage.StoreError(f"store: batch_done is unreadable ({type(err).__name__}: {err})") from None


def _coordinate_problems(root, spec, required: dict) -> dict[str, str]:
    """The coordinate and table arrays (member, x, case_*, variant_*, time) whose values are
    unreadable or not the ensemble's."""
    from dataclasses import replace
    spec = replace(spec, batch_size=int(root.attrs["batch_size"]))
    out = {}
    for name, want in storage.coordinate_values(spec, storage.store_grid(root, spec)).items():
        if name not in required:
            continue
        try:
            have = root[name][...]
        except KeyError:
            continue  # check_arrays reports it
        except Exception as err:  # noqa: BLE001
            out[name] = f"unreadable ({type(err).__name__})"
            continue
        if want.dtype.kind == "U":  # zarr's strings come back as StringDType or objects
            same = [str(v) for v in np.asarray(have).tolist()] == want.tolist()
        else:
            same = np.array_equal(have, want, equal_nan=want.dtype.kind == "f")
        if not same:
            out[name] = "values differ from the ensemble's"
    return out


def repair_arrays(root: zarr.Group, lost: dict | None = None, required: dict | None = None) -> list[str]:
    """Write back the metadata (and, for coordinates and tables, the values) of every array
    the schema requires that is lost or not as the schema has it (``lost``: array_problems,
    found here when not given). Returns their names. Hold the store's lock."""
    required = storage.schema_arrays(root) if required is None else required
    lost = array_problems(root, required) if lost is None else lost
    if not lost:
        return []
    return storage.recreate_arrays(root, sorted(lost), required)


def repair(root: zarr.Group, report: VerifyReport) -> int:
    """Write back lost arrays, rewrite damaged inputs from the seed and clear the flags of
    damaged batches (a run then redoes them). Returns the number of batches cleared. Hold
    the store's lock."""
    if report.damaged_arrays:
        required = storage.schema_arrays(root)
        repair_arrays(root, report.damaged_arrays, required)
        root = zarr.open_group(root.store, path=root.path, mode="r+", zarr_format=3)
        # with the metadata back, intact chunks hash to their digests again
        report = verify_store(root, arrays=(required, {}))
    spec = storage.spec_of(root)
    for batch in report.damaged_inputs:
        rows = storage.batch_slice(root, batch)
        storage.rewrite_inputs(root, spec, sample_members(spec, np.arange(rows.start, rows.stop)), rows)
    for batch in sorted(report.damaged):
        log.warning("batch %d is damaged (%s): it will be run again", batch, report.damaged[batch])
        root["batch_done"][batch] = 0
    return len(report.damaged)


def ranges(batches) -> str:
    """'0-3, 7, 9-10' for [0, 1, 2, 3, 7, 9, 10]."""
    out, batches = [], sorted(batches)
    i = 0
    while i < len(batches):
        j = i
        while j + 1 < len(batches) and batches[j + 1] == batches[j] + 1:
            j += 1
        out.append(str(batches[i]) if i == j else f"{batches[i]}-{batches[j]}")
        i = j + 1
    return ", ".join(out)


def damaged_batches(path_or_root) -> dict[int, str]:
    """The finished batches whose chunks do not decode or do not hash to their digest
    (batch -> problem): the cheap part of :func:`verify_store` that readers (``summarize``,
    ``figures``) run before answering. Read-only; memory: one batch."""
    root = open_for_verify(path_or_root) if not isinstance(path_or_root, zarr.Group) else path_or_root
    lost = storage.check_arrays(root)
    if lost:
        name = min(lost)
        where = getattr(root.store, "root", root.store)
        raise storage.StoreError(
            f"store {str(where)!r}: {len(lost)} array(s) the schema requires are lost or altered "
            f"({', '.join(sorted(lost))}; {name}: {lost[name]}); run `slumpwarp verify --repair "
            f"{where}` and `slumpwarp run` again")
    try:
        done = storage.done_batches(root)
    except Exception as err:  # noqa: BLE001
        raise storage.StoreError(f"store: batch_done is unreadable ({type(err).__name__})") from None
    has_digest = "batch_digest" in root
    digests = root["batch_digest"][:] if has_digest else None
    names = storage.input_names(root) + storage.result_names(root)
    out: dict[int, str] = {}
    for batch in np.flatnonzero(done):
        rows = storage.batch_slice(root, int(batch))
        values = {}
        for name in names:
            try:
                values[name] = root[name][rows]
            except Exception as err:  # noqa: BLE001 - a chunk that does not decode
                out[int(batch)] = f"{name}: unreadable ({type(err).__name__})"
                break
        else:
            if has_digest and not np.array_equal(digests[batch], storage.digest(values)):
                out[int(batch)] = "content differs from its digest (a changed, lost or truncated chunk)"
    return out
