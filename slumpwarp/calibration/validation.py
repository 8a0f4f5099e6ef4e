"""Validation of the model evidence (docs/calibration.md, "Validation: model selection"): synthetic
observations from a known model must select it, and its posterior must cover the truth at the
nominal rates. Used by scripts/calibration_model_selection.py and tests/test_calibration_models.py.

For each true model A: ``n`` truths are drawn from A's prior (seeded by (seed, A's index)),
solved with A, and observed with Gaussian noise of the given sigmas (a second, independent
noise draw is the *replicate*, a fresh measurement of the same truth). Each synthetic data set
is calibrated with every candidate model (one lockstep batch per candidate and round,
``calibrate_many``), with the numerical-error term 0 (the data come from the same solver and
numerics). Selected: the candidate of the highest log evidence. Coverage, for A's own
posterior: the central 50% / 90% weighted credible interval of delta_deg covers the truth; the
posterior predictive 50% / 90% interval covers the replicate (evidence.predictive_coverage).
Everything is reproducible from ``seed``: the truths, the noise and each calibration's stream.

A deposit profile is observed with ``observe["profile_m"] = sigma`` (per point, metres) and
``profile_x``: one list of points x_m per experiment (slope). Its noisy depths are clipped to
[0, lock_height] (the observations file refuses others); choose points inside every deposit
of the priors so that the clip never acts (scripts/calibration_model_selection.py's do). The
replicate of point i is ``(experiment, "profile_m[i]")``, the label of its likelihood term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.parameters import ParameterError
from .evidence import predictive_coverage
from .models import MODELS
from .observations import PROFILE, observation_terms, parse_observations
from .sampler import calibrate_many, simulate, weighted_quantile

GEOMETRY = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}


@dataclass
class SelectionResult:
    true_model: str
    candidates: tuple[str, ...]
    truths: np.ndarray  # (n, P of the true model)
    log_evidence: np.ndarray  # (n, candidate)
    log_evidence_se: np.ndarray  # (n, candidate)
    selected: list[str]
    delta_covered: dict  # 50 / 90 -> (n,) bool
    replicate_covered: dict  # 50 / 90 -> (n, observation) bool
    observations: list = None  # the synthetic Observations, one per experiment
    seeds: list = None  # their calibrations' seeds


def base_file(material: str, slopes, observe: dict, cells: int, members: int, rounds: int,
              profile_x=None) -> dict:
    """An observations table without values: the experiments (GEOMETRY at each slope; with
    ``profile_x``, experiment j's profile points profile_x[j], depths 0 until filled)."""
    exps = [dict(GEOMETRY, name=f"slope {s:g}deg", slope_deg=float(s)) for s in slopes]
    if PROFILE in observe:
        if profile_x is None or len(profile_x) != len(exps):
            raise ParameterError(f"observing {PROFILE} needs profile_x: one list of points per slope")
        for e, xs in zip(exps, profile_x):
            e["profile"] = {"x_m": [float(x) for x in xs], "h_m": [0.0] * len(xs),
                            "sigma_m": [float(observe[PROFILE])] * len(xs)}
    return {"name": "synthetic", "material": material, "numerics": {"cells_per_lock": cells},
            "sampler": {"members": members, "rounds": rounds, "seed": 0},
            "numerical_error": {("profile" if k == PROFILE else k): 0.0 for k in observe},
            "experiment": exps}


def synthetic_data(base: dict, model_name: str, n: int, observe: dict, seed: int, index: int, device="cpu"):
    """``n`` truths from the model's prior that give a usable deposit in every experiment, and
    their noisy observations and replicates: (truths (n, P), [observations dict], [replicate
    {(experiment, observable): value}])."""
    model = MODELS[model_name]
    probe = parse_observations(_with_values(base, {(j, k): _placeholder(e, k) for j, e in
                                                   enumerate(base["experiment"]) for k in observe
                                                   if k != PROFILE}, observe))
    mean, sd = model.prior(probe)
    rng = np.random.default_rng([seed, index])
    truths, sims = [], []
    while len(truths) < n:  # redraw the (rare) truths that do not stop inside the chute
        theta = rng.normal(mean, sd, size=(2 * n, mean.size))
        sim, ok = simulate(probe, theta[:, 0], theta[:, 1], device, model,
                           {p.name: theta[:, 2 + i] for i, p in enumerate(model.extra)})
        for i in np.flatnonzero(ok):
            if len(truths) < n:
                truths.append(theta[i])
                sims.append({k: sim[k][i] for k in observe})
    files, replicates = [], []
    for t in range(n):
        values, rep = {}, {}
        for j, e in enumerate(base["experiment"]):
            for k, s in observe.items():
                if k == PROFILE:  # one noise draw per point, then the replicate's
                    y = sims[t][k][j][:len(e["profile"]["x_m"])]
                    values[(j, k)] = np.clip(y + s * rng.standard_normal(y.size), 0.0, e["lock_height"])
                    for i, v in enumerate(np.clip(y + s * rng.standard_normal(y.size), 0.0, e["lock_height"])):
                        rep[(j, f"{k}[{i}]")] = v
                    continue
                y = sims[t][k][j]
                values[(j, k)] = y + s * rng.standard_normal()
                rep[(j, k)] = y + s * rng.standard_normal()
        files.append(_with_values(base, values, observe))
        replicates.append(rep)
    return np.array(truths), files, replicates


def _placeholder(e: dict, key: str) -> float:
    """An allowed value of ``key`` (only to parse the geometry before the truths are solved)."""
    return {"h_inf_m": 0.5 * e["lock_height"], "runout_m": e["lock_length"],
            "runout_mass99_m": e["lock_length"]}.get(key, 1.0)


def _with_values(base: dict, values: dict, observe: dict) -> dict:
    out = dict(base, experiment=[dict(e) for e in base["experiment"]])
    for (j, k), v in values.items():
        if k == PROFILE:
            out["experiment"][j]["profile"] = dict(out["experiment"][j]["profile"], h_m=[float(x) for x in v])
        else:
            out["experiment"][j][k] = {"value": float(v), "sigma": float(observe[k])}
    return out


def model_selection(true_model: str, candidates, n: int, *, material="ballotini-100", slopes=(15.0, 10.0),
                    observe=None, cells=12, members=100, rounds=2, seed=0, device="cpu",
                    profile_x=None) -> SelectionResult:
    """The synthetic experiments of ``true_model`` calibrated with every candidate (module
    docstring; ``profile_x``: the profile's points per slope, when ``observe`` has one). A
    synthetic observation that the observations file refuses (e.g. a noisy h_inf above the
    lock) is a ParameterError: choose smaller noise."""
    observe = observe or {"h_inf_m": 5e-4, "runout_m": 0.01}
    candidates = tuple(candidates)
    index = list(MODELS).index(true_model)
    base = base_file(material, slopes, observe, cells, members, rounds, profile_x)
    truths, files, replicates = synthetic_data(base, true_model, n, observe, seed, index, device)
    obs_list = [parse_observations(f) for f in files]
    seeds = [seed * 100_003 + 1_000 * index + t for t in range(n)]
    logz = np.full((n, len(candidates)), -np.inf)
    logz_se = np.full((n, len(candidates)), np.inf)
    delta_cov = {50: np.zeros(n, bool), 90: np.zeros(n, bool)}
    rep_cov = {50: None, 90: None}
    for c, name in enumerate(candidates):
        posts = calibrate_many(obs_list, device, members=members, rounds=rounds, seeds=seeds, model=name,
                               allow_empty=True)
        logz[:, c] = [p.log_evidence for p in posts]
        logz_se[:, c] = [p.log_evidence_se for p in posts]
        if name != true_model:
            continue
        rows = []
        for t, p in enumerate(posts):
            if not np.any(p.weights > 0):
                rows.append([{"in50": False, "in90": False}] * len(observation_terms(p.observations)))
                continue
            keep = p.weights > 0
            q = weighted_quantile(p.delta_deg[keep], p.weights[keep] / p.weights[keep].sum(),
                                  [0.05, 0.25, 0.75, 0.95])
            delta_cov[50][t] = q[1] <= truths[t, 0] <= q[2]
            delta_cov[90][t] = q[0] <= truths[t, 0] <= q[3]
            rows.append(predictive_coverage(p, replicates[t]))
        for level in (50, 90):
            rep_cov[level] = np.array([[r[f"in{level}"] for r in row] for row in rows], dtype=bool)
    best = np.argmax(logz, axis=1)
    selected = [candidates[b] if np.isfinite(logz[t, b]) else None for t, b in enumerate(best)]
    return SelectionResult(true_model, candidates, truths, logz, logz_se, selected, delta_cov, rep_cov,
                           obs_list, seeds)


def binomial(k: int, n: int, p: float) -> tuple[float, float]:
    """(SE at the nominal rate, z) of k successes in n at nominal rate p."""
    se = math.sqrt(p * (1 - p) / n) if n else float("nan")
    return se, ((k / n - p) / se if n and se > 0 else float("nan"))


__all__ = ["SelectionResult", "model_selection", "binomial", "synthetic_data", "base_file", "ParameterError"]
