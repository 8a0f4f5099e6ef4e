"""The cross-checks of the model evidence (issue 28 items 3-4; docs/calibration.md, "Model
evidence: cross-checks"): the quadrature rule and the combination of the PMC's rounds against
an analytic marginal likelihood (a linear stand-in forward model with a Gaussian likelihood),
and the quadrature against the PMC on a small real case, each within its stated error."""

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from slumpwarp.calibration import parse_observations
from slumpwarp.calibration.evidence import (combined_log_evidence, log_normal_prior, model_log_target,
                                            quadrature_log_evidence, standard_rule)
from slumpwarp.calibration.observations import observation_terms
from slumpwarp.calibration.sampler import calibrate, calibrate_many

GEOM = {"lock_length": 0.1, "lock_height": 0.05, "chute_length": 1.5}


def test_combined_log_evidence_is_the_inverse_variance_mean():
    z, se = combined_log_evidence([1.0, 1.0 + math.log(3.0)], [0.1, 0.1])
    assert z == pytest.approx(1.0 + math.log(2.0)) and se == pytest.approx(0.1 / math.sqrt(2))
    z, se = combined_log_evidence([0.0, 5.0, 2.0], [0.1, 0.2, np.inf])  # the last round carries no weight
    lam = np.array([100.0, 25.0]) / 125.0
    assert z == pytest.approx(math.log(lam[0] + lam[1] * math.exp(5.0))) and se == pytest.approx(125 ** -0.5)
    assert combined_log_evidence([-np.inf, np.nan], [np.inf, 0.1]) == (-np.inf, np.inf)


def test_standard_rules_integrate_against_the_normal_density():
    for rule, n, tol in (("gauss_hermite", 5, 1e-12), ("midpoint", 40, 1e-5)):
        z, logw = standard_rule(rule, n, 2)
        w = np.exp(logw)
        assert w.sum() == pytest.approx(1.0, abs=tol)
        assert w @ (z[:, 0] ** 4) == pytest.approx(3.0, abs=1e3 * tol)  # E z^4 = 3
        assert w @ (z[:, 0] ** 2 * z[:, 1] ** 2) == pytest.approx(1.0, abs=1e3 * tol)
    with pytest.raises(ValueError, match="unknown"):
        standard_rule("simpson", 4, 1)


def _linear_gaussian(seed=3):
    """y = G theta + noise, theta ~ N(m0, diag s0^2): the analytic log Z and a log target."""
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(4, 3))
    m0, s0, s = np.array([21.0, 25.5, 11.86]), np.array([0.5, 0.5, 3.0]), np.full(4, 0.05)
    y = G @ (m0 + s0 * rng.normal(size=3)) + s * rng.normal(size=4)
    S = G @ np.diag(s0 ** 2) @ G.T + np.diag(s ** 2)
    r = y - G @ m0
    truth = -0.5 * r @ np.linalg.solve(S, r) - 0.5 * np.linalg.slogdet(2 * np.pi * S)[1]

    def log_target(theta):
        res = theta @ G.T - y
        return (-0.5 * np.sum(res ** 2 / s ** 2, axis=1) - np.sum(0.5 * np.log(2 * np.pi * s ** 2))
                + log_normal_prior(theta, m0, s0))

    P = np.linalg.inv(G.T @ np.diag(s ** -2) @ G + np.diag(s0 ** -2))
    mu = P @ (G.T @ (y / s ** 2) + m0 / s0 ** 2)
    return truth, log_target, mu, P, (G, m0, s0, s, y)


@pytest.mark.parametrize("rule", ["midpoint", "gauss_hermite"])
def test_quadrature_matches_the_analytic_evidence_of_a_linear_gaussian_model(rule):
    """3 parameters, the box off-centre and too wide (as a PMC posterior's estimate would put
    it): the 2n value agrees with the analytic log Z within its stated error, and that error
    is not vacuous."""
    truth, log_target, mu, P, _ = _linear_gaussian()
    off = mu + 0.3 * np.sqrt(np.diag(P))
    q = quadrature_log_evidence(log_target, off, 1.5 * P, rule, 12)
    assert abs(q["log_evidence"] - truth) <= max(q["error"], 1e-9), (q, truth)
    assert q["error"] < 0.1 and q["edge_fraction"] < 1e-3 and q["nodes"] == [12 ** 3, 24 ** 3]
    # a box that misses the posterior is flagged by its edge fraction
    assert quadrature_log_evidence(log_target, mu + 3 * np.sqrt(np.diag(P)), 0.2 * P, rule, 8)["edge_fraction"] > 1e-3


def test_pmc_rounds_match_the_analytic_evidence_of_a_linear_stand_in_model():
    """The sampler (calibrate_many) with a linear stand-in for the solver (its ``forward``): 4
    observations (h_inf and runout on two slopes), the mu_i model's 3 parameters and priors.
    Over 8 seeds, the last round's log Z and the combination of every round's lie within 4 of
    their se of the analytic log Z, and their mean within 4 standard errors of the mean."""
    rng = np.random.default_rng(11)
    G = rng.normal(size=(4, 3))
    m0, s0 = np.array([21.0, 25.5, 11.86]), np.array([0.5, 0.5, 3.0])  # mu_i's prior (Table I)
    theta_true = m0 + s0 * rng.normal(size=3)
    exps = [dict(GEOM, name=f"slope {slope:g}", slope_deg=slope, h_inf_m={"value": 0.03, "sigma": 0.0005},
                 runout_m={"value": 0.5, "sigma": 0.01}) for slope in (15.0, 10.0)]
    data = {"name": "linear", "material": "ballotini-100", "numerics": {"cells_per_lock": 8},
            "numerical_error": {"h_inf_m": 0.0, "runout_m": 0.0}, "sampler": {"members": 400, "rounds": 3},
            "experiment": exps}
    sig = np.array([t.sigma for t in observation_terms(parse_observations(data))])
    offset = np.array([t.value for t in observation_terms(parse_observations(data))])
    A = 3.0 * sig[:, None] * G / s0[None, :]  # one prior sd moves an observable by ~3 of its sigma

    def stand_in(theta):  # (member, 4), in the order of the terms: h_inf, runout of each slope
        return offset + (theta - m0) @ A.T

    y = stand_in(theta_true[None, :])[0] + sig * rng.normal(size=4)
    for j, e in enumerate(exps):
        e["h_inf_m"]["value"], e["runout_m"]["value"] = float(y[2 * j]), float(y[2 * j + 1])
    obs = parse_observations(data)
    S = A @ np.diag(s0 ** 2) @ A.T + np.diag(sig ** 2)
    r = y - offset
    truth = -0.5 * r @ np.linalg.solve(S, r) - 0.5 * np.linalg.slogdet(2 * np.pi * S)[1]

    def forward(theta, round_index):
        x = stand_in(theta)
        return {"h_inf_m": x[:, [0, 2]], "runout_m": x[:, [1, 3]]}, np.ones(theta.shape[0], bool)

    posts = calibrate_many([obs] * 8, "cpu", seeds=list(range(8)), model="mu_i", forward=forward)
    last = np.array([(p.log_evidence, p.log_evidence_se) for p in posts])
    comb = np.array([combined_log_evidence(p.round_log_evidence, p.round_log_evidence_se) for p in posts])
    for est in (last, comb):
        assert np.all(np.abs(est[:, 0] - truth) < 4 * est[:, 1]), (est, truth)
        assert abs(est[:, 0].mean() - truth) < 4 * est[:, 0].std(ddof=1) / math.sqrt(len(est)), (est, truth)
    assert np.median(comb[:, 1]) < np.median(last[:, 1])  # the combination uses more draws


@pytest.mark.slow
def test_quadrature_and_pmc_agree_on_a_small_real_case():
    """The Coulomb model on one slope (8 cells per lock, h_inf and runout, solver-made data):
    the quadrature through the solver (model_log_target, midpoint rule 16^2 against 8^2 nodes)
    and the PMC's last-round and combined estimates agree within 3 of their combined errors."""
    e = dict(GEOM, name="slope 15deg", slope_deg=15.0, h_inf_m={"value": 0.0262, "sigma": 0.0005},
             runout_m={"value": 0.68, "sigma": 0.01})
    obs = parse_observations({"name": "small", "material": "ballotini-100", "numerics": {"cells_per_lock": 8},
                              "numerical_error": {"h_inf_m": 0.0, "runout_m": 0.0},
                              "sampler": {"members": 200, "rounds": 3, "seed": 4}, "experiment": [e]})
    post = calibrate(obs, "cpu")
    theta = np.column_stack([post.delta_deg, post.phi_deg])
    mean = post.weights @ theta
    cov = (post.weights[:, None] * (theta - mean)).T @ (theta - mean)
    q = quadrature_log_evidence(model_log_target(obs, "coulomb"), mean, cov, "midpoint", 8)
    assert np.isfinite(q["log_evidence"]) and q["edge_fraction"] < 1e-3, q
    comb, comb_se = combined_log_evidence(post.round_log_evidence, post.round_log_evidence_se)
    for z, se in ((post.log_evidence, post.log_evidence_se), (comb, comb_se)):
        assert abs(z - q["log_evidence"]) < 3 * math.hypot(se, q["error"]), (z, se, q)


@pytest.mark.slow
def test_the_evidence_check_script_runs_and_reports(tmp_path):
    """scripts/calibration_evidence_check.py on one data set per model, tiny: every estimate
    finite, and its report's table has a row per model."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import calibration_evidence_check as script
    args = argparse.Namespace(models=["coulomb", "collapse"], sets=1, of=2, members=30, rounds=2, cells=8,
                              data_set=None, repeat=0, rule="midpoint", slopes=[15.0], material="ballotini-100",
                              seed=0, device="cpu")
    old = dict(script.NODES)
    script.NODES.update({2: 6, 3: 4})
    try:
        import json
        res = json.loads(json.dumps(script.run_validation(args)))
    finally:
        script.NODES.update(old)
    assert [r["model"] for r in res["rows"]] == ["coulomb", "collapse"]
    assert all(np.isfinite(r["quadrature"]["log_evidence"]) and np.isfinite(r["combined"]) for r in res["rows"])
    text = script.report(res)
    assert "| coulomb | 0 |" in text and "| collapse | 0 |" in text
