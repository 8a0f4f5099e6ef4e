"""The posterior store: the weighted sample of :func:`calibrate` in a zarr v3 group.

Arrays (dim ``member``; ``experiment`` second where there is one): ``delta_deg``,
``phi_deg``, the model's extra parameters, ``eps``, ``weight`` (normalised),
``log_likelihood``, and the simulated observables ``h_inf_m``, ``runout_m``,
``runout_mass99_m``, ``t_wall_arrest_s``, ``t_stop_s``. Attrs: the observations, the sampler
settings, the per-round ESS, proposals and evidence estimates, the posterior summary, the
sampler's ``warnings``, the ``model`` and ``"kind": "slumpwarp-posterior"``; the root's
``model_evidence`` compares the models fitted (calibration/evidence.py), and a store of
several models holds each one's posterior in group ``models/NAME`` (the root: the selected one).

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


def write_posterior(path, post: Posterior | list[Posterior], overwrite: bool = True,
                    evidence: dict | None = None) -> None:
    """Write the store at ``path`` (check_posterior_output first: by default an existing
    posterior is replaced, nothing else ever is). It is written to ``PATH.partial`` and renamed
    into place, so a failed write leaves any previous posterior as it was.

    ``post`` may be a list of posteriors of several models of the same observations, with
    ``evidence`` their comparison (evidence.compare_models; computed here when not given): the
    root then holds the selected (highest-evidence) model's posterior, so summarize and
    figures read it as any posterior, and group ``models/NAME`` each model's; the root attr
    ``model_evidence`` holds the comparison (also for one model)."""
    from .evidence import compare_models
    path = Path(path)
    check_posterior_output(path, overwrite)
    posts = list(post) if isinstance(post, (list, tuple)) else [post]
    evidence = compare_models(posts) if evidence is None else evidence
    best = next((p for p in posts if p.model == evidence.get("selected")), posts[0])
    partial = path.with_name(path.name + ".partial")
    try:
        if partial.exists():
            shutil.rmtree(partial)
        root = _write(zarr.open_group(str(partial), mode="w", zarr_format=3), best)
        root.attrs["model_evidence"] = evidence
        if len(posts) > 1:
            group = root.create_group("models")
            for p in posts:
                _write(group.create_group(p.model), p, sub=True)
        if path.is_dir():
            shutil.rmtree(path)
        os.replace(partial, path)
    except OSError as err:
        raise storage.write_error(err, path) or err from None


def _write(root, post: Posterior, sub: bool = False):
    from .models import MODELS
    obs = post.observations
    model = MODELS[post.model]
    arrays = {"delta_deg": (post.delta_deg, ["member"], "degree"),
              "phi_deg": (post.phi_deg, ["member"], "degree"),
              **{p.name: (post.extra[p.name], ["member"], p.units) for p in model.extra},
              "eps": (post.eps, ["member", "experiment"], "1"),
              "weight": (post.weights, ["member"], "1"),
              "log_likelihood": (post.log_likelihood, ["member"], "1"),
              **{key: (post.simulated[key], ["member", "experiment"], "s" if key.endswith("_s") else "m")
                 for key in post.simulated}}
    for name, (data, dims, units) in arrays.items():
        data = np.asarray(data, dtype=np.float64)
        a = root.create_array(name, shape=data.shape, dtype="float64", dimension_names=dims)
        a[...] = data
        a.attrs["units"] = units
    root.attrs.update(_jsonable({
        **({} if sub else {"kind": KIND}),
        "model": model.name,
        "model_label": model.label,
        "parameters": list(model.parameters),
        "log_evidence": post.log_evidence if np.isfinite(post.log_evidence) else None,
        "log_evidence_se": post.log_evidence_se if np.isfinite(post.log_evidence_se) else None,
        "round_log_evidence": [z if np.isfinite(z) else None for z in post.round_log_evidence],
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
    return root


def read_posterior(path) -> dict:
    """The store's arrays (NumPy) and attrs."""
    root = zarr.open_group(str(path), mode="r", zarr_format=3)
    if root.attrs.get("kind") != KIND:
        raise ParameterError(f"{path} is not a posterior store written by slumpwarp calibrate")
    out = {name: np.asarray(root[name][...]) for name in root.array_keys()}
    out["attrs"] = dict(root.attrs)
    return out


def read_model_posteriors(path) -> dict:
    """Model name -> that model's arrays and attrs (as :func:`read_posterior`), for a store of
    ``calibrate --models`` (group ``models/``); a store of one model gives just that one."""
    root = zarr.open_group(str(path), mode="r", zarr_format=3)
    if root.attrs.get("kind") != KIND:
        raise ParameterError(f"{path} is not a posterior store written by slumpwarp calibrate")
    if "models" not in root.group_keys():
        return {root.attrs.get("model", "coulomb"): read_posterior(path)}
    out = {}
    for name in root["models"].group_keys():
        g = root["models"][name]
        out[name] = {k: np.asarray(g[k][...]) for k in g.array_keys()}
        out[name]["attrs"] = {**dict(root.attrs), **dict(g.attrs)}
    return out
