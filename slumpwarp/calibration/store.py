"""The posterior store: the weighted sample of :func:`calibrate` in a zarr v3 group.

Arrays (dim ``member``; ``experiment`` second where there is one): ``delta_deg``,
``phi_deg``, ``eps``, ``weight`` (normalised), ``log_likelihood``, ``h_inf_m``,
``runout_m`` (simulated). Attrs: the observations, the sampler settings, the per-round
ESS and proposals, the posterior summary and ``"kind": "slumpwarp-posterior"``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import zarr

from ..core.parameters import ParameterError
from .sampler import Posterior

KIND = "slumpwarp-posterior"


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def write_posterior(path, post: Posterior) -> None:
    path = Path(path)
    if path.exists() and not (path / "zarr.json").exists():
        raise ParameterError(f"--out {path} exists and is not a zarr store; refusing to overwrite it")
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
