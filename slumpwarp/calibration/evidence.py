"""Model evidence (docs/calibration.md, "Model evidence"): marginal likelihoods, Bayes factors,
posterior model probabilities and posterior predictive coverage of the models that
``slumpwarp calibrate --models`` fitted to the same observations.

* Marginal likelihood of each model: the importance-sampling estimate of its PMC's last round
  (:func:`sampler.log_evidence`), Z = mean of L prior / q over that round's N members, with
  the full Gaussian normalisation (a density of the observations in SI units), and
  se(log Z) = sd(u) / (mean(u) sqrt(N)) by the delta method.
* A cross-check of log Z (not used for the selection): every round's estimate combined by
  inverse variance (:func:`combined_log_evidence`, ``log_evidence_all_rounds`` = [log Z, se]
  in each model's row), and, by scripts/calibration_evidence_check.py, a deterministic
  quadrature of Z for models of 2-3 parameters (:func:`quadrature_log_evidence`,
  :func:`model_log_target`).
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
                     "log_evidence_all_rounds": list(combined_log_evidence(post.round_log_evidence,
                                                                           post.round_log_evidence_se)),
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


# --------------------------------------------------------------------------- cross-checks of log Z
#
# Two estimators besides the last round's (docs/calibration.md, "Model evidence: cross-checks"):
# the combination of every round's importance-sampling estimate, and a deterministic quadrature
# of Z = integral of L(theta) prior(theta) d theta for models of few parameters.


def combined_log_evidence(round_log_z, round_se) -> tuple[float, float]:
    """The inverse-variance combination of every PMC round's estimate of the same Z:

        Z = sum_r lam_r Z_r,   lam_r = se_r^-2 / sum_k se_k^-2,   se(log Z) = (sum_r se_r^-2)^(-1/2),

    se_r the rounds' relative (log-scale) standard errors. Each Z_r is unbiased given its
    proposal, so any fixed weights give an unbiased Z; these are the weights of least variance
    when the se_r are right (relative se: every round estimates the same Z, so var Z_r = Z^2
    se_r^2). Rounds are not independent (each proposal is fitted to the previous round), but
    given the proposals their draws are, which is what the se needs. A round with a non-finite
    estimate or se (no member reached the data) gets weight 0; none left: (-inf, inf). The
    weights come from the same draws as the estimates, so a round whose se is too small (a tiny
    ESS) is over-weighted: the se_r here inherit the delta method's optimism."""
    z = np.asarray(round_log_z, dtype=float)
    se = np.asarray(round_se, dtype=float)
    keep = np.isfinite(z) & np.isfinite(se) & (se > 0)
    if not np.any(keep):
        return float("-inf"), float("inf")
    z, se = z[keep], se[keep]
    prec = se ** -2.0
    lam = prec / prec.sum()
    top = float(np.max(z))
    return top + float(np.log(np.sum(lam * np.exp(z - top)))), float(prec.sum() ** -0.5)


#: the quadrature rules of :func:`standard_rule`: each integrates f(z) phi(z) over R^d, phi the
#: standard normal density
RULES = ("gauss_hermite", "midpoint")
#: the midpoint rule's box, |z| <= MIDPOINT_HALF_WIDTH in each direction
MIDPOINT_HALF_WIDTH = 5.0


def standard_rule(rule: str, n: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes z (n^dim, dim) and log weights (n^dim,) of a tensor-product rule for the
    integral of f(z) phi(z) dz over R^dim (phi the standard normal density): ``gauss_hermite``,
    the probabilists' Gauss-Hermite rule (exact for polynomials of degree < 2n in each
    direction, the best rule for a smooth integrand); ``midpoint``, n equal cells of the box
    |z| <= MIDPOINT_HALF_WIDTH, weight (cell volume) x phi(z) (first order, but indifferent to
    steps of the integrand: the quantised runout makes L a step function of theta)."""
    if rule == "gauss_hermite":
        from numpy.polynomial.hermite_e import hermegauss
        x, w = hermegauss(int(n))
        logw1 = np.log(w) - 0.5 * math.log(2.0 * math.pi)
    elif rule == "midpoint":
        h = 2.0 * MIDPOINT_HALF_WIDTH / int(n)
        x = -MIDPOINT_HALF_WIDTH + h * (np.arange(int(n)) + 0.5)
        logw1 = math.log(h) - 0.5 * math.log(2.0 * math.pi) - 0.5 * x * x
    else:
        raise ValueError(f"rule {rule!r} is unknown; allowed: {', '.join(RULES)}")
    grids = np.meshgrid(*([x] * dim), indexing="ij")
    lw = np.meshgrid(*([logw1] * dim), indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1), np.sum([g.ravel() for g in lw], axis=0)


def quadrature_nodes(mean, cov, rule: str, n: int, scale: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rule's nodes theta in parameter space, the log of what each node's value of
    L(theta) prior(theta) is multiplied by, and the nodes' standard coordinates z:
    theta = mean + scale C z (C C^T = cov, by eigendecomposition), so that

        Z = integral L prior d theta = integral [L prior |scale C| / phi(z)] phi(z) dz
          ~ sum_k exp(logw_k) L(theta_k) prior(theta_k).

    ``mean``, ``cov``: where the integrand lives (a posterior's mean and covariance, or the
    prior's); ``scale`` > 1 widens the rule beyond it, so that L prior / phi stays bounded (a
    Gaussian posterior of covariance cov gives exp(-|z|^2 (scale^2 - 1) / 2) times a constant).
    The estimate depends on ``mean`` and ``cov`` only through where the nodes lie: any choice
    that covers the posterior gives the same Z as n grows."""
    mean = np.atleast_1d(np.asarray(mean, dtype=float))
    cov = np.atleast_2d(np.asarray(cov, dtype=float))
    evals, evecs = np.linalg.eigh(0.5 * (cov + cov.T))
    if not np.all(evals > 0):
        raise ValueError(f"quadrature_nodes: cov must be positive definite (eigenvalues {evals})")
    sd = np.sqrt(evals) * scale
    z, logw = standard_rule(rule, n, mean.size)
    theta = mean[None, :] + (z * sd[None, :]) @ evecs.T
    logw = logw + float(np.sum(np.log(sd))) + 0.5 * np.sum(z * z, axis=1) + 0.5 * mean.size * math.log(2.0 * math.pi)
    return theta, logw, z


def log_normal_prior(theta, mean, sd) -> np.ndarray:
    """log of the independent normal prior N(mean, sd^2) at each row of theta (member, parameter)."""
    theta, mean, sd = (np.asarray(a, dtype=float) for a in (theta, mean, sd))
    return np.sum(-0.5 * ((theta - mean) / sd) ** 2 - np.log(sd) - 0.5 * math.log(2.0 * math.pi), axis=-1)


#: a node with some |z| beyond this counts as the rule's edge (quadrature_log_evidence)
EDGE_Z = 3.0


def quadrature_log_evidence(log_target, mean, cov, rule: str = "midpoint", n: int = 16,
                            scale: float = 2.0) -> dict:
    """log Z by the tensor-product rule (:func:`quadrature_nodes`) at n and at 2n nodes per
    direction; ``log_target(theta)`` is log L + log prior at each row of theta (member,
    parameter; -inf where L = 0), L with its normalisation as in the PMC's estimate. Returns
    {"log_evidence": the 2n value, "log_evidence_n": the n value, "error": their difference's
    magnitude (the refinement's estimate of the n value's error, so an upper estimate of the 2n
    value's for a converging rule), "edge_fraction": the share of the 2n sum from nodes with
    some |z| > EDGE_Z, beyond EDGE_Z x scale sd of ``cov`` (a truncation diagnostic: more
    than ~1e-3 means the nodes do not cover the posterior: widen ``scale``), "nodes"}."""
    res = {}
    for m in (int(n), 2 * int(n)):
        theta, logw, z = quadrature_nodes(mean, cov, rule, m, scale)
        terms = logw + np.asarray(log_target(theta), dtype=float)
        top = float(np.max(terms))
        if not np.isfinite(top):
            res[m] = (float("-inf"), float("nan"), theta.shape[0])
            continue
        u = np.exp(terms - top)
        edge = np.any(np.abs(z) > EDGE_Z, axis=1)
        res[m] = (top + float(np.log(u.sum())), float(u[edge].sum() / u.sum()), theta.shape[0])
    (z1, _, k1), (z2, edge2, k2) = res[int(n)], res[2 * int(n)]
    err = abs(z2 - z1) if np.isfinite(z1) and np.isfinite(z2) else float("inf")
    return {"log_evidence": z2, "log_evidence_n": z1, "error": err, "edge_fraction": edge2,
            "rule": rule, "n": [int(n), 2 * int(n)], "scale": float(scale), "nodes": [k1, k2]}


#: members per solve of :func:`model_log_target` (bounds its memory; members are independent
#: in the solver, so the batch does not change a value)
QUADRATURE_BATCH = 20_000


def model_log_target(obs, model, device: str | None = "cpu", batch: int = QUADRATURE_BATCH):
    """log L(theta) + log prior(theta) of ``model`` (calibration/models.py) for the
    observations ``obs``, as a function of theta (member, parameter) in the model's parameter
    order: solved by sampler.simulate (the forward model of every PMC round; the runner's chunks
    call it too) in batches of ``batch`` members, the likelihood of sampler.log_likelihood with
    its normalisation (sampler.log_likelihood_constant), the prior the model's independent
    normals: the integrand whose integral the PMC's log Z estimates."""
    from .models import MODELS
    from .sampler import log_likelihood, log_likelihood_constant, simulate
    model = MODELS[model] if isinstance(model, str) else model
    mean, sd = model.prior(obs)
    const = log_likelihood_constant(obs)

    def log_target(theta):
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        out = np.empty(theta.shape[0])
        for a in range(0, theta.shape[0], int(batch)):
            t = theta[a:a + int(batch)]
            sim, ok = simulate(obs, t[:, 0], t[:, 1], device, model,
                               {p.name: t[:, 2 + i] for i, p in enumerate(model.extra)})
            out[a:a + t.shape[0]] = log_likelihood(obs, sim, ok) + const
        return out + log_normal_prior(theta, mean, sd)

    return log_target
