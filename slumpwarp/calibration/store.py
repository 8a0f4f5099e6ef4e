"""The posterior store: the weighted sample of :func:`calibrate` in a zarr v3 group.

Arrays (dim ``member``; ``experiment`` second where there is one): ``delta_deg``,
``phi_deg``, the model's extra parameters, ``eps``, ``weight`` (normalised),
``log_likelihood``, and the simulated observables ``h_inf_m``, ``runout_m``,
``runout_mass99_m``, ``t_wall_arrest_s``, ``t_stop_s`` (and ``profile_m``, member x experiment x
point, where a deposit profile is observed). Attrs: the observations, the sampler
settings, the per-round ESS, proposals and evidence estimates, the posterior summary, the
sampler's ``warnings``, the ``model`` and ``"kind": "slumpwarp-posterior"``; the root's
``model_evidence`` compares the models fitted (calibration/evidence.py), and a store of
several models holds each one's posterior in group ``models/NAME`` (the root: the selected one).

An existing output is checked before any work (:func:`check_posterior_output`): a posterior
store is replaced only with ``overwrite``; an ensemble store, another zarr store or a
non-empty directory never is.

`slumpwarp calibrate` builds its store in ``PATH.partial`` (:func:`open_run_store`): the
settings first (attr ``settings``: the observations as parsed, the models, members, rounds
and seed), then each round's chunks (group ``rounds``, calibration/rounds.py), then the
posterior (:func:`finish_posterior`), and renames it to ``PATH`` at the end, so a calibration
killed meanwhile leaves any previous posterior at ``PATH`` as it was and resumes from
``PATH.partial`` when run again with the same settings.
"""

from __future__ import annotations

import dataclasses
import json
import logging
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

log = logging.getLogger(__name__)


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
    path = Path(path)
    check_posterior_output(path, overwrite)
    partial = partial_path(path)
    try:
        if partial.exists():
            shutil.rmtree(partial)
        _fill(zarr.open_group(str(partial), mode="w", zarr_format=3), post, evidence)
        _replace(partial, path)
    except OSError as err:
        raise storage.write_error(err, path) or err from None


def partial_path(path) -> Path:
    """Where the store at ``path`` is built before it is renamed into place."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def _replace(partial: Path, path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    os.replace(partial, path)


def _fill(root, post, evidence: dict | None):
    """The posterior arrays and attrs (write_posterior's docstring) into ``root``."""
    from .evidence import compare_models
    posts = list(post) if isinstance(post, (list, tuple)) else [post]
    evidence = compare_models(posts) if evidence is None else evidence
    best = next((p for p in posts if p.model == evidence.get("selected")), posts[0])
    root = _write(root, best)
    root.attrs["model_evidence"] = evidence
    if len(posts) > 1:
        group = root.create_group("models")
        for p in posts:
            _write(group.create_group(p.model), p, sub=True)
    return root


def run_settings(obs, models, members: int, rounds: int, seed: int) -> dict:
    """What a calibration's result depends on, JSON-able: a store holding other settings is
    not resumed (the device, the workers and the chunks change no result)."""
    return _jsonable({"observations": dataclasses.asdict(obs), "models": [m.name for m in models],
                      "members": int(members), "rounds": int(rounds), "seed": int(seed)})


def _differences(a: dict, b: dict) -> list[str]:
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    if "observations" in keys:  # name the observations' own keys (seed, experiments, ...)
        oa, ob = a.get("observations") or {}, b.get("observations") or {}
        keys.remove("observations")
        keys += [f"observations.{k}" for k in sorted(set(oa) | set(ob)) if oa.get(k) != ob.get(k)]
    return keys


def open_run_store(path, settings: dict, chunk_members, device: str, overwrite: bool = False):
    """The store a calibration with ``settings`` builds, ``PATH.partial``: reopened to resume
    when it holds a calibration of the same settings (its chunk size kept, whatever
    ``chunk_members`` says), created otherwise (``chunk_members()`` -> the chunk size of a
    new store). One of other settings is refused (StoreError, one line naming the
    differences) unless ``overwrite``, which starts again. Call check_posterior_output for
    ``path`` first, and hold the store's lock (ensemble/store_lock.py)."""
    partial = partial_path(path)
    try:
        if partial.exists():
            root = storage._existing_store(partial)
            ours = root is not None and root.attrs.get("kind") == KIND and "settings" in root.attrs
            if ours:  # "complete" too: killed between writing the posterior and the rename
                differences = _differences(dict(root.attrs["settings"]), settings)
                if not differences:
                    root.attrs["state"] = "running"
                    if root.attrs.get("device") != device:
                        log.warning("%s was started on %s; resuming on %s", partial, root.attrs.get("device"),
                                    device)
                        root.attrs["devices_used"] = sorted(set(root.attrs.get("devices_used", [])) | {device})
                    return root
                if not overwrite:
                    name = (root.attrs["settings"].get("observations") or {}).get("name")
                    raise storage.StoreError(
                        f"{str(partial)!r} holds an unfinished calibration of {name!r} with other settings "
                        f"(they differ in: {', '.join(differences)}); run its command again to resume it, "
                        "or pass --overwrite to discard it")
            shutil.rmtree(partial)
        root = zarr.open_group(str(partial), mode="w", zarr_format=3)
        root.attrs.update({"kind": KIND, "state": "running", "settings": settings,
                           "chunk_members": int(chunk_members()), "device": device, "devices_used": [device]})
        return root
    except OSError as err:
        raise storage.write_error(err, path) or err from None


def finish_posterior(path, post, evidence: dict | None = None, overwrite: bool = False) -> None:
    """Write the posterior (as :func:`write_posterior`) into the calibration's ``PATH.partial``
    beside its rounds (a posterior left by a run killed while writing it is replaced), then
    rename it to ``path``."""
    path = Path(path)
    check_posterior_output(path, overwrite)
    partial = partial_path(path)
    try:
        root = zarr.open_group(str(partial), mode="r+", zarr_format=3)
        for name in list(root.array_keys()):
            del root[name]
        if "models" in root.group_keys():
            del root["models"]
        _fill(root, post, evidence)
        root.attrs["state"] = "complete"
        _replace(partial, path)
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
              **{key: (post.simulated[key], ["member", "experiment", "point"][:np.ndim(post.simulated[key])],
                       "s" if key.endswith("_s") else "m") for key in post.simulated}}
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
