"""The rounds of a calibration in its store: each PMC round's members and their simulated
observables, chunked along ``member`` (zarr v3), so that a calibration killed mid-round
resumes from its finished chunks (calibration/forward.py runs the chunks as tasks of the
ensemble runner).

Layout, group ``rounds/MODEL/ROUND`` of the calibration store (ROUND = 0, 1, ...):

* ``theta`` (member, parameter) float64: the round's draws, the model's parameters in the
  order of attr ``parameters`` (their ``units`` beside); written by the main process before any chunk runs, then
  attr ``theta_complete = true``;
* one array per observable of OBSERVABLES (member, experiment) float64 [m or s], NaN where
  the member's deposit is not usable (sampler.simulate);
* ``profile_m`` (member, experiment, point) float64 [m], only where some experiment observes a
  deposit profile: the simulated depth at each of its points (NaN past an experiment's points);
* ``ok`` (member,) bool: usable in every experiment;
* ``chunk_done`` (chunk,) int8, one zarr chunk per flag, set to 1 by the task of that chunk
  after its rows of every other array.

Zarr chunks along ``member`` are exactly ``chunk_members`` rows, the tasks' chunks: a task
writes only its own zarr chunks and its own flag's, so tasks on several workers never write
one file, and a chunk without its flag (a kill mid-write) is simply run again.
"""

from __future__ import annotations

import numpy as np
import zarr

from ..ensemble.storage import StoreError
from .observations import OBSERVABLES, PROFILE

GROUP = "rounds"


def round_path(model: str, round_index: int) -> str:
    return f"{GROUP}/{model}/{round_index}"


def n_chunks(members: int, chunk_members: int) -> int:
    return -(-int(members) // int(chunk_members))


def chunk_rows(members: int, chunk_members: int, chunk: int) -> slice:
    """The members (rows) of ``chunk``."""
    return slice(chunk * chunk_members, min((chunk + 1) * chunk_members, members))


def open_round(root: zarr.Group, model: str, round_index: int, theta: np.ndarray, parameters, units,
               n_experiments: int, chunk_members: int, profile_points: int = 0) -> zarr.Group:
    """The group of round ``round_index`` of ``model``, holding ``theta`` (member, parameter):
    the ``parameters`` (names) in ``units``; ``profile_points`` > 0: the simulated profile too
    (member, experiment, point).

    A round whose draws are stored already (a resumed calibration) must hold exactly these
    draws (the sampler replays its rounds from the seed): any difference refuses the resume
    (StoreError, one line), since the stored chunks would then belong to other members. A
    round not yet complete is (re)created, and ``theta`` written."""
    path = round_path(model, round_index)
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    if path in root and root[path].attrs.get("theta_complete", False):
        group = root[path]
        stored = group["theta"][...]
        if stored.shape != theta.shape or not np.array_equal(stored, theta):
            raise StoreError(f"{getattr(root.store, 'root', root.store)}: round {round_index} of model {model} drew other members than "
                             f"the ones stored (another NumPy or SciPy version?); its finished chunks cannot "
                             f"be continued: pass --overwrite to start the calibration again")
        return group
    n = theta.shape[0]
    group = root.require_group(path, overwrite=True)
    rows = (chunk_members,)
    group.create_array("theta", shape=theta.shape, chunks=rows + theta.shape[1:], dtype="float64",
                       dimension_names=["member", "parameter"],
                       attributes={"parameters": list(parameters), "units": list(units)})
    for key in OBSERVABLES:
        group.create_array(key, shape=(n, n_experiments), chunks=(chunk_members, n_experiments), dtype="float64",
                           fill_value=np.nan, dimension_names=["member", "experiment"],
                           attributes={"units": "s" if key.endswith("_s") else "m"})
    if profile_points:
        group.create_array(PROFILE, shape=(n, n_experiments, profile_points),
                           chunks=(chunk_members, n_experiments, profile_points), dtype="float64",
                           fill_value=np.nan, dimension_names=["member", "experiment", "point"],
                           attributes={"units": "m"})
    group.create_array("ok", shape=(n,), chunks=rows, dtype="bool", fill_value=False, dimension_names=["member"])
    group.create_array("chunk_done", shape=(n_chunks(n, chunk_members),), chunks=(1,), dtype="int8",
                       fill_value=0, dimension_names=["chunk"])
    group["theta"][...] = theta
    group.attrs.update({"parameters": list(parameters), "chunk_members": int(chunk_members),
                        "theta_complete": True})
    return group


def done_chunks(group: zarr.Group) -> np.ndarray:
    """Flags, shape (chunk,): True where the chunk's rows are all written."""
    return group["chunk_done"][:].astype(bool)


def done_in(root: zarr.Group, model: str, round_index: int, count: int) -> np.ndarray:
    """The flags of a round that may not exist yet (then all False), shape (count,)."""
    path = round_path(model, round_index)
    if path in root and root[path].attrs.get("theta_complete", False):
        flags = done_chunks(root[path])
        if flags.size == count:
            return flags
    return np.zeros(count, dtype=bool)


def write_chunk(group: zarr.Group, chunk: int, simulated: dict, ok: np.ndarray) -> None:
    """Write one chunk's simulated observables and ``ok`` into its rows, then (last) its flag."""
    n, c = group["ok"].shape[0], int(group.attrs["chunk_members"])
    rows = chunk_rows(n, c, chunk)
    for key in OBSERVABLES:
        group[key][rows] = np.asarray(simulated[key], dtype=np.float64)
    if PROFILE in group:
        group[PROFILE][rows] = np.asarray(simulated[PROFILE], dtype=np.float64)
    group["ok"][rows] = np.asarray(ok, dtype=bool)
    group["chunk_done"][chunk] = 1


def read_round(group: zarr.Group) -> tuple[dict, np.ndarray]:
    """The round's simulated observables {observable: (member, experiment)} and ok (member,),
    as sampler.simulate returns them; every chunk must be done."""
    flags = done_chunks(group)
    if not flags.all():
        raise StoreError(f"{group.path}: chunks {np.flatnonzero(~flags).tolist()} are not written yet")
    keys = OBSERVABLES if PROFILE not in group else (*OBSERVABLES, PROFILE)
    return {key: group[key][...] for key in keys}, group["ok"][...]
