"""Model evidence (docs/calibration.md, "Model evidence"): marginal likelihoods, Bayes factors,
posterior model probabilities and posterior predictive coverage of the models that
``slumpwarp calibrate --models`` fitted to the same observations.

* Marginal likelihood of each model: the importance-sampling estimate of its PMC's last round
  (:func:`sampler.log_evidence`), Z = mean of L prior / q over that round's N members, with
  the full Gaussian normalisation (a density of the observations in SI units), and
  se(log Z) = sd(u) / (mean(u) sqrt(N)) by the delta method.
* log Bayes factor log B_AB = log Z_A - log Z_B, se = (se_A^2 + se_B^2)^(1/2) (the runs are
  independent given their seeds' streams).
* Posterior model probabilities under equal prior odds, p_m = Z_m / sum Z, with the delta
  method's se: var p_m = sum_k (p_m (1[m = k] - p_k))^2 se_k^2.
* Posterior predictive of each observation: the weighted mixture over the posterior members
  of N(y_sim, sigma_total^2) (sigma_total the likelihood's: the observation's sigma and the
  numerical error in quadrature), so it predicts a *new measurement*. Its PIT is
  P(y_rep <= y_obs) = sum_i w_i Phi((y_obs - y_i) / sigma_total); the observation is covered
  by the central 50% (90%) interval when |PIT - 1/2| <= 0.25 (0.45). The mixture's
  5/25/50/75/95% are found by bisection on its CDF. The observations were used for the fit,
  so this coverage is conservative (too high) for the same data; the validation
  (scripts/calibration_model_selection.py) checks it on a fresh replicate.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.contract import json_safe
from .observations import observation_terms
from .sampler import Posterior

ESTIMATOR = ("importance sampling of the last PMC round: Z = (1/N) sum L prior / proposal (Gaussian "
             "likelihood with its normalisation, SI units); se(log Z) = sd / (mean sqrt(N)) of those "
             "terms (delta method)")
PREDICTIVE_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
INTERVALS = (0.5, 0.9)


def _ndtr(x):
    from scipy.special import ndtr
    return ndtr(x)


def mixture_cdf(y, centres, weights, s) -> float:
    return float(np.sum(weights * _ndtr((y - centres) / s)))


def mixture_quantiles(centres, weights, s, qs=PREDICTIVE_QUANTILES) -> list[float]:
    """Quantiles of sum_i w_i N(centres_i, s^2) by bisection (60 halvings of a bracket 10 s
    beyond the extreme centres: relative precision far below any error here)."""
    lo0, hi0 = float(np.min(centres) - 10 * s), float(np.max(centres) + 10 * s)
    out = []
    for q in qs:
        lo, hi = lo0, hi0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if mixture_cdf(mid, centres, weights, s) < q:
                lo = mid
            else:
                hi = mid
        out.append(0.5 * (lo + hi))
    return out


def predictive_coverage(post: Posterior, replicate: dict | None = None) -> list[dict]:
    """Per experiment and observation: the posterior predictive (module docstring) quantiles,
    the observation's PIT and whether the central 50% / 90% intervals cover it (a profile
    point is a row of its own, observable ``profile_m[i]`` with its ``x_m``). With
    ``replicate`` ({(experiment index, observable): value}), the PIT and coverage are those of
    that value instead (a fresh measurement of the same truth: the validation's check)."""
    obs = post.observations
    rows = []
    for term in observation_terms(obs):
        s = term.sigma_total
        x = term.simulated(post.simulated)
        keep = np.isfinite(x) & (post.weights > 0)
        y = term.value if replicate is None else float(replicate[(term.experiment, term.label)])
        row = {"experiment": obs.experiments[term.experiment].name, "observable": term.label, "observed": y,
               "sigma_total": s, **({} if term.x_m is None else {"x_m": term.x_m})}
        if not np.any(keep):
            row.update(pit=float("nan"), quantiles=[float("nan")] * len(PREDICTIVE_QUANTILES),
                       **{f"in{round(100 * p)}": False for p in INTERVALS})
        else:
            w = post.weights[keep] / post.weights[keep].sum()
            pit = mixture_cdf(y, x[keep], w, s)
            row.update(pit=pit, quantiles=mixture_quantiles(x[keep], w, s),
                       **{f"in{round(100 * p)}": bool(abs(pit - 0.5) <= p / 2) for p in INTERVALS})
        rows.append(row)
    return rows


def model_probabilities(log_z, se) -> tuple[np.ndarray, np.ndarray]:
    """Equal prior odds: p_m = Z_m / sum Z and the delta method's se (module docstring).
    Models with log Z = -inf get 0 (all -inf: NaN)."""
    log_z, se = np.asarray(log_z, dtype=float), np.asarray(se, dtype=float)
    if not np.any(np.isfinite(log_z)):
        return np.full(log_z.size, np.nan), np.full(log_z.size, np.nan)
    top = np.max(log_z[np.isfinite(log_z)])
    z = np.where(np.isfinite(log_z), np.exp(log_z - top), 0.0)
    p = z / z.sum()
    se0 = np.where(np.isfinite(se), se, 0.0)
    jac = p[:, None] * (np.eye(p.size) - p[None, :])  # d p_m / d log Z_k
    return p, np.sqrt((jac ** 2) @ (se0 ** 2))


def compare_models(posts: list[Posterior], labels: dict | None = None) -> dict:
    """The model-evidence table of posteriors of the same observations (module docstring),
    JSON-able (non-finite numbers as None): per model its evidence, probability, ESS,
    parameters' prior and the predictive coverage of every observation; the log Bayes factor
    of every pair; the selected (highest-evidence) model."""
    log_z = [p.log_evidence for p in posts]
    se = [p.log_evidence_se for p in posts]
    prob, prob_se = model_probabilities(log_z, se)
    from .models import MODELS
    rows = []
    for post, p, ps in zip(posts, prob, prob_se):
        m = MODELS[post.model]
        mean, sd = m.prior(post.observations)
        cov = predictive_coverage(post)
        rows.append({"model": m.name, "label": m.label, "parameters": list(m.parameters),
                     "prior_mean": mean.tolist(), "prior_sd": sd.tolist(),
                     "log_evidence": post.log_evidence, "log_evidence_se": post.log_evidence_se,
                     "round_log_evidence": list(post.round_log_evidence),
                     "round_log_evidence_se": list(post.round_log_evidence_se),
                     "probability": float(p), "probability_se": float(ps), "ess": post.ess,
                     "members": int(post.weights.size), "coverage": cov,
                     "covered50": sum(r["in50"] for r in cov), "covered90": sum(r["in90"] for r in cov),
                     "observations": len(cov), "summary": post.summary()})
    bf = {a.model: {b.model: [a.log_evidence - b.log_evidence, math.hypot(a.log_evidence_se, b.log_evidence_se)]
                    for b in posts} for a in posts}
    finite = [i for i, z in enumerate(log_z) if np.isfinite(z)]
    selected = posts[max(finite, key=lambda i: log_z[i])].model if finite else None
    return json_safe({"estimator": ESTIMATOR, "prior_odds": "equal", "selected": selected,
                      "models": rows, "log_bayes_factor": bf,
                      "predictive_quantiles": list(PREDICTIVE_QUANTILES)})
