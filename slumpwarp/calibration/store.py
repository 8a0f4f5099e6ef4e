"""The posterior store: the weighted sample of :func:`calibrate` in a zarr v3 group.

Arrays (dim ``member``; ``experiment`` second where there is one): ``delta_deg``,
``phi_deg``, ``eps``, ``weight`` (normalised), ``log_likelihood``, ``h_inf_m``,
``runout_m`` (simulated). Attrs: the observations, the sampler settings, the per-round
ESS and proposals, the posterior summary, the sampler's ``warnings`` and
``"kind": "slumpwarp-posterior"``.

An existing output is checked before any work (:func:`check_posterior_output`): a posterior
store is replaced only with ``overwrite``; an ensemble store, another zarr store or a
non-empty directory never is.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np
import zarr

from ..core.contract import POSTERIOR_KIND
from ..core.parameters import ParameterError
from ..ensemble import storage
from .sampler import Posterior

KIND = POSTERIOR_KIND  # core/contract.py


def check_posterior_output(path, overwrite: bool = False) -> None:
    """Refuse (storage.StoreError, one line, exit status 2) an output that calibrate must not
    write: a missing, non-directory or unwritable parent, a file (storage.check_output_path);
    an ensemble store written by `slumpwarp run`, a zarr store of another kind or a non-empty
    directory that is no store (never replaced: --overwrite is for posteriors only); an
    existing posterior store unless ``overwrite``. An empty directory is used."""
    path = Path(path)
    storage.check_output_path(path)
    if not path.exists() or not any(path.iterdir()):
        return
    root = storage._existing_store(path, mode="r")
    if root is None:
        raise storage.StoreError(f"output {str(path)!r} is a non-empty directory that is not a slumpwarp "
                                 "posterior store; --overwrite will not delete it: choose another --out")
    if root.attrs.get("schema") == storage.SCHEMA:
        raise storage.StoreError(f"output {str(path)!r} holds ensemble {root.attrs.get('ensemble_name')!r} "
                                 f"(a store of `slumpwarp run`); calibrate never replaces an ensemble store, "
                                 "not even with --overwrite: choose another --out")
    if root.attrs.get("kind") != KIND:
        raise storage.StoreError(f"output {str(path)!r} holds a zarr store that is not a slumpwarp posterior; "
                                 "--overwrite replaces posterior stores only: choose another --out")
    if not overwrite:
        name = (root.attrs.get("observations") or {}).get("name")
        raise storage.StoreError(f"output {str(path)!r} holds the posterior of {name!r}; pass --overwrite "
                                 "to replace it")


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def write_posterior(path, post: Posterior, overwrite: bool = True) -> None:
    """Write the store at ``path`` (check_posterior_output first: by default an existing
    posterior is replaced, nothing else ever is). It is written to ``PATH.partial`` and renamed
    into place, so a failed write leaves any previous posterior as it was."""
    path = Path(path)
    check_posterior_output(path, overwrite)
    partial = path.with_name(path.name + ".partial")
    try:
        if partial.exists():
            shutil.rmtree(partial)
        _write(partial, post)
        if path.is_dir():
            shutil.rmtree(path)
        os.replace(partial, path)
    except OSError as err:
        raise storage.write_error(err, path) or err from None


def _write(path: Path, post: Posterior) -> None:
    root = zarr.open_group(str(path), mode="w", zarr_format=3)
    obs = post.observations
    arrays = {"delta_deg": (post.delta_deg, ["member"], "degree"),
              "phi_deg": (post.phi_deg, ["member"], "degree"),
              "eps": (post.eps, ["member", "experiment"], "1"),
              "weight": (post.weights, ["member"], "1"),
              "log_likelihood": (post.log_likelihood, ["member"], "1"),
              "h_inf_m": (post.simulated["h_inf_m"], ["member", "experiment"], "m"),
              "runout_m": (post.simulated["runout_m"], ["member", "experiment"], "m")}
    for name, (data, dims, units) in arrays.items():
        a = root.create_array(name, shape=data.shape, dtype="float64", dimension_names=dims)
        a[...] = np.asarray(data, dtype=np.float64)
        a.attrs["units"] = units
    root.attrs.update(_jsonable({
        "kind": KIND,
        "observations": dataclasses.asdict(obs),
        "experiments": [e.name for e in obs.experiments],
        "ess": post.ess,
        "round_ess": post.round_ess,
        "round_arrested": post.round_arrested,
        "proposal_mean": post.proposal_mean,
        "proposal_cov": post.proposal_cov,
        "summary": post.summary(),
        "warnings": list(post.warnings),
        "sampler": "population Monte Carlo: prior, then Student-t proposals refitted to the weighted sample",
    }))


def read_posterior(path) -> dict:
    """The store's arrays (NumPy) and attrs."""
    root = zarr.open_group(str(path), mode="r", zarr_format=3)
    if root.attrs.get("kind") != KIND:
        raise ParameterError(f"{path} is not a posterior store written by slumpwarp calibrate")
    out = {name: np.asarray(root[name][...]) for name in root.array_keys()}
    out["attrs"] = dict(root.attrs)
    return out
