"""Adaptive importance sampling (population Monte Carlo) of the friction angles.

Round 0 draws ``members`` (delta, phi) from the prior; every later round draws them from a
Student-t proposal (``df`` degrees of freedom) whose mean and covariance are those of the
previous round's weighted sample. Each round's members, times every experiment, are
solved in ONE batch (``slumpwarp.solve``, CPU or CUDA). Weights are exact importance
weights for the posterior, w = L(theta) prior(theta) / proposal(theta), with the Gaussian
likelihood

    log L = -1/2 sum_obs (y_sim - y_obs)^2 / s^2,   s^2 = sigma_obs^2 + (r_num y_obs)^2,

``r_num`` the relative numerical error of that observable (``Observations.numerical_error``).
A member that does not arrest inside the chute (delta <= theta, mass left, time limit,
failure) has L = 0. When a round's effective sample size is below ``members / 10``, the
next proposal is fitted to tempered weights L^beta (beta chosen so that their ESS is
members / 2): only the proposal changes, the reported weights stay exact. The posterior is
the last round's weighted sample.

Before round 0, one round's solve is sized (:func:`check_round_fits`: refused, exit status 2,
when it cannot fit the memory or the work bound). After the last round,
:func:`posterior_warnings` flags a posterior that the observations did not really determine:
its ESS below :func:`ess_floor`, or a posterior predictive more than
``PREDICTIVE_SIGMA_LIMIT`` sigma from an observation (docs/calibration.md, "When the model
cannot reach the observations").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core import memory
from ..core.parameters import (GRAVITY, MemberParameters, ParameterError, check_range,
                               earth_pressure_coefficient, eps_cubed)
from ..core.solver import Status, solve
from ..ensemble.distributions import weighted_quantile
from .models import MODELS, Model
from .observations import (MAX_MEMBERS, MIN_MEMBERS, OBSERVABLES, PROFILE, SOLVER_FIELDS, Observations,
                           observation_terms)

log = logging.getLogger(__name__)

PARAMETERS = ("delta_deg", "phi_deg")

#: the last round's ESS below max(ESS_FLOOR_MIN, ESS_FLOOR_FRACTION x members) is warned of:
#: a weighted sample resting on fewer members gives no usable quantiles, and a smaller fraction
#: means the proposal missed the likelihood (the example's ESS is ~90% of its members)
ESS_FLOOR_MIN = 20
ESS_FLOOR_FRACTION = 0.01
#: a posterior predictive mean further than this from an observation, in units of
#: sqrt(sigma_total^2 + predictive variance), is warned of: the model cannot reach it
PREDICTIVE_SIGMA_LIMIT = 3.0


def ess_floor(members: int) -> float:
    """The ESS below which the posterior of ``members`` weighted members is warned of."""
    return max(ESS_FLOOR_MIN, ESS_FLOOR_FRACTION * members)


def simulate(obs: Observations, delta, phi, device: str | None = "cpu", model: Model | None = None,
             extra: dict | None = None) -> tuple[dict, np.ndarray]:
    """Observables (SI: metres, seconds) for each (delta, phi) and each experiment, from one batch.

    ``model`` (default the paper's Coulomb model): the closure variant (calibration/models.py);
    ``extra``: its extra parameters, name -> (member,) array. Returns ({observable: array
    (member, experiment)} for every observable of OBSERVABLES, ok (member,)): ``ok`` is False
    for a member whose deposit is not usable in some experiment (not arrested inside the
    chute; for ``beta``, not stopped) or whose extra parameters give no law. Where an
    experiment observes a profile, ``PROFILE`` (member, experiment, point) holds the final
    deposit at its points (:func:`profile_at`), NaN past an experiment's points; the key is
    present only when some experiment has a profile."""
    model = MODELS["coulomb"] if model is None else model
    extra = {} if extra is None else extra
    delta = np.atleast_1d(np.asarray(delta, dtype=float))
    phi = np.atleast_1d(np.asarray(phi, dtype=float))
    n, E = delta.size, len(obs.experiments)
    extra = {p.name: np.broadcast_to(np.asarray(extra[p.name], dtype=float), (n,)) for p in model.extra}
    valid = (delta > 0) & (delta < 90) & (phi > 0) & (phi < 90) & model.valid(extra)
    d = np.where(valid, delta, 1.0)  # placeholders, masked below
    p = np.where(valid, phi, 30.0)
    xp = {k: np.where(valid, v, model_extra_mean(model, k)) for k, v in extra.items()}
    K = earth_pressure_coefficient(p, d, obs.K_mode, warn=False)
    cols = {k: [] for k in ("slope", "x0", "h0", "chute", "delta", "K")}
    for e in obs.experiments:
        cols["slope"].append(np.full(n, e.slope_deg))
        cols["x0"].append(np.full(n, e.lock_length))
        cols["h0"].append(np.full(n, e.lock_height))
        cols["chute"].append(np.full(n, e.chute_length))
        cols["delta"].append(d)
        cols["K"].append(K)
    c = {k: np.concatenate(v) for k, v in cols.items()}  # experiment-major: index e * n + k
    eps3 = eps_cubed(c["x0"], c["h0"], c["delta"], c["slope"], c["K"])
    # delta <= theta never arrests: keep it out of the batch (it would run to the chute end)
    run = np.tile(valid, E) & (eps3 > 0)
    out = {k: np.full((n, E), np.nan) for k in OBSERVABLES}
    if obs.profile_points:
        out[PROFILE] = np.full((n, E, obs.profile_points), np.nan)
    ok = np.zeros(n * E, dtype=bool)
    if np.any(run):
        members = MemberParameters.from_dimensional(c["slope"][run], c["x0"][run], c["h0"][run],
                                                    c["delta"][run], c["chute"][run], c["K"][run])
        closure = model.closure({k: np.tile(v, E)[run] for k, v in xp.items()}, slope_deg=c["slope"][run],
                                lock_length=c["x0"][run], lock_height=c["h0"][run], delta_deg=c["delta"][run],
                                K=c["K"][run], material=obs.material)
        res = solve(members, obs.numerics, device, rheology=model.rheology, closure=closure)
        idx = np.flatnonzero(run)
        good = np.isin(res.status, model.usable)
        ok[idx] = good
        scale = {"depth": c["h0"][run], "length": c["x0"][run],
                 "time": c["x0"][run] / np.sqrt(c["K"][run] * GRAVITY * np.cos(np.radians(c["slope"][run]))
                                                * c["h0"][run])}
        for key, (name, kind) in SOLVER_FIELDS.items():
            flat = np.full(n * E, np.nan)
            flat[idx] = np.where(good, getattr(res, name) * scale[kind], np.nan)
            out[key] = flat.reshape(E, n).T
        for j, e in enumerate(obs.experiments):
            if e.profile is None:
                continue
            mine = (idx // n) == j  # this experiment's members among those solved
            if not np.any(mine):
                continue
            points = np.asarray(e.profile.x_m) / e.lock_length
            h = profile_at(res.x, res.deposit[mine], res.h_inf[mine], points, res.runout_threshold)
            out[PROFILE][idx[mine] - j * n, j, :points.size] = np.where(good[mine, None], h * e.lock_height, np.nan)
    return out, ok.reshape(E, n).all(axis=0)


def profile_at(x: np.ndarray, deposit: np.ndarray, h_wall: np.ndarray, points: np.ndarray,
               threshold: float) -> np.ndarray:
    """The final deposit at ``points`` (x / x0), (member, point), in units of h0, from the
    solver's cell averages ``deposit`` (member, cell) on the cell centres ``x`` (NaN past the
    chute's end; every member here shares the chute) and the depth at the back wall
    ``h_wall`` (the solver's h_inf: from the two wall cells): linear between x = 0 (h_wall)
    and the cell centres, the last cell's value from its centre to the chute's end. A cell
    average is the depth at its centre to second order, as linear interpolation is; cells
    no deeper than the runout ``threshold`` count as 0, so h = 0 beyond the deposit (the
    threshold runout's definition of the front), and between the front cell's centre and the
    next centre h falls linearly to 0."""
    inside = np.isfinite(deposit[0])
    xc = np.concatenate([[0.0], np.asarray(x, dtype=float)[inside]])
    depth = np.concatenate([np.asarray(h_wall, dtype=float)[:, None], deposit[:, inside]], axis=1)
    depth = np.where(depth > threshold, depth, 0.0)
    i = np.clip(np.searchsorted(xc, points, side="right") - 1, 0, xc.size - 2)
    w = np.clip((points - xc[i]) / (xc[i + 1] - xc[i]), 0.0, 1.0)
    return (1.0 - w) * depth[:, i] + w * depth[:, i + 1]


def model_extra_mean(model: Model, name: str) -> float:
    return next(p.mean for p in model.extra if p.name == name)


def check_members(members: float, name: str = "--members") -> int:
    """``members`` per round as an int in [MIN_MEMBERS, MAX_MEMBERS] (ParameterError naming
    ``name`` and the range otherwise)."""
    check_range(name, members, MIN_MEMBERS, MAX_MEMBERS, low_open=False, high_open=False)
    if float(members) != int(members):
        raise ParameterError(f"{name} = {members!r} must be a whole number of members in "
                             f"[{MIN_MEMBERS}, {MAX_MEMBERS:g}]")
    return int(members)


def check_round_fits(obs: Observations, members: int, device: str | None = "cpu", calibrations: int = 1,
                     chunk_members: int | None = None, at_once: int = 1) -> dict:
    """Refuse (memory.ResourceError, one line naming --members) a round of ``members`` members
    (times ``calibrations`` run in lockstep) times every experiment that cannot fit the memory
    available or the work bound, sized as the solver sizes it (memory.check_solve_fits) at the
    prior mean; nothing is drawn or solved. Returns the estimate. With ``chunk_members``, the
    round is solved in chunks of that many members, ``at_once`` of them at a time on this host
    (calibration/forward.py): those are sized instead.

    The probe holds a few scalars per member and experiment, a small fraction of what the
    round itself holds (every cell of every member), and ``members`` is at most MAX_MEMBERS."""
    n = check_members(members)
    E = len(obs.experiments)
    if chunk_members is None:
        total = n * int(calibrations)
        what = f"one round of --members {n}" + (f" x {calibrations} calibrations" if calibrations > 1 else "") \
            + f" x {E} experiment(s)"
    else:
        chunk = min(int(chunk_members), n)
        total = chunk * max(1, min(int(at_once), -(-n // chunk)))
        what = (f"one chunk of {chunk} members x {E} experiment(s)" + (f", {total // chunk} at once" if total > chunk
                                                                        else "")
                + f" (a round of --members {n})")
    d, p = obs.prior_mean
    per = lambda f: np.repeat([f(e) for e in obs.experiments], total)  # experiment-major, as simulate
    K = earth_pressure_coefficient(p, d, obs.K_mode, warn=False)
    probe = MemberParameters.from_dimensional(per(lambda e: e.slope_deg), per(lambda e: e.lock_length),
                                              per(lambda e: e.lock_height), np.full(total * E, d),
                                              per(lambda e: e.chute_length), np.full(total * E, K))
    try:
        return memory.check_solve_fits(probe, obs.numerics, device, what=what)
    except memory.ResourceError as err:
        if chunk_members is not None:  # the chunks were sized to fit: this host is short of even those
            raise memory.ResourceError(f"{err}; --members {n} is solved in chunks that fit the memory "
                                       "available, and this host cannot take even those: free memory or use "
                                       "fewer [numerics] cells_per_lock") from None
        raise memory.ResourceError(f"{err}; use fewer --members (or [sampler] members; allowed: "
                                   f"[{MIN_MEMBERS}, {MAX_MEMBERS:g}] and what fits here)") from None


def log_likelihood(obs: Observations, sim: dict, ok: np.ndarray) -> np.ndarray:
    """Gaussian log-likelihood per member (up to a constant); -inf where not ``ok``."""
    ll = np.zeros(ok.size)
    for term in observation_terms(obs):
        ll += -0.5 * (term.simulated(sim) - term.value) ** 2 / term.variance
    return np.where(ok & np.isfinite(ll), ll, -np.inf)


def log_likelihood_constant(obs: Observations) -> float:
    """The Gaussian likelihood's normalisation that :func:`log_likelihood` leaves out,
    -1/2 sum log(2 pi s^2) over every observation (s in SI units): with it, the marginal
    likelihood is a density of the observed values in their SI units. Models fitted to the
    same observations share it, so it cancels in every Bayes factor."""
    total = 0.0
    for term in observation_terms(obs):
        total += -0.5 * np.log(2.0 * np.pi * term.variance)
    return float(total)


def log_evidence(logw: np.ndarray) -> tuple[float, float]:
    """The importance-sampling estimate of the marginal likelihood from one round's
    unnormalised log weights log(L prior / proposal) (proposal = prior in round 0), and its
    Monte Carlo standard error on the log scale:

        Z = (1/N) sum_i u_i,   u_i = L(theta_i) prior(theta_i) / q(theta_i),  theta_i ~ q,

    unbiased for the evidence (given the proposal q); se(log Z) = se(Z) / Z with se(Z) the
    sample sd of u over sqrt(N) (the delta method), which equals ((N / ESS - 1) / (N - 1))^(1/2)
    in terms of Kish's ESS of the normalised weights. It is an estimate from the same weights,
    optimistic where the weights are heavy-tailed (a low ESS): docs/calibration.md compares
    it with the spread over independent seeds. All -inf: (-inf, inf)."""
    logw = np.asarray(logw, dtype=float)
    top = float(np.max(logw)) if logw.size else -np.inf
    if not np.isfinite(top):
        return float("-inf"), float("inf")
    u = np.exp(logw - top)
    N = u.size
    mean = float(u.mean())
    se_rel = float(u.std(ddof=1) / (mean * np.sqrt(N))) if N > 1 else float("inf")
    return top + float(np.log(mean)), se_rel


def normalise(logw: np.ndarray) -> np.ndarray:
    """Weights summing to 1 from log weights (all -inf: ParameterError)."""
    logw = np.asarray(logw, dtype=float)
    top = np.max(logw)
    if not np.isfinite(top):
        raise ParameterError("observations: no member arrested inside the chute with a finite likelihood; "
                             "check slope_deg, the lock and the prior (delta must exceed slope_deg)")
    w = np.exp(logw - top)
    return w / w.sum()


def ess(w: np.ndarray) -> float:
    """Kish effective sample size of normalised weights, in (0, N]."""
    return float(1.0 / np.sum(np.asarray(w) ** 2))


def _tempered_fit_weights(ll: np.ndarray, log_prior_over_q: np.ndarray, target_ess: float) -> np.ndarray:
    """Weights L^beta prior/q with beta in (0, 1] the largest giving ESS >= target_ess."""
    lo, hi = 0.0, 1.0
    finite = np.isfinite(ll)
    llz = np.where(finite, ll, -np.inf)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        w = normalise(np.where(finite, mid * llz, -np.inf) + log_prior_over_q)
        if ess(w) >= target_ess:
            lo = mid
        else:
            hi = mid
    return normalise(np.where(finite, max(lo, 1e-12) * llz, -np.inf) + log_prior_over_q)


@dataclass
class Posterior:
    """The last round's weighted sample and each round's diagnostics."""

    delta_deg: np.ndarray
    phi_deg: np.ndarray
    eps: np.ndarray  # (member, experiment): eps of each experiment's slope and lock
    weights: np.ndarray  # normalised
    log_likelihood: np.ndarray
    simulated: dict  # observable -> (member, experiment), metres
    round_ess: list[float]
    round_arrested: list[int]
    proposal_mean: list[list[float]]
    proposal_cov: list[list[list[float]]]
    observations: Observations = field(repr=False)
    warnings: list[str] = field(default_factory=list)  # posterior_warnings, set by calibrate
    model: str = "coulomb"  # calibration/models.py
    extra: dict = field(default_factory=dict)  # the model's extra parameters, name -> (member,)
    #: per round: the log marginal likelihood estimate and its standard error (log_evidence)
    round_log_evidence: list[float] = field(default_factory=list)
    round_log_evidence_se: list[float] = field(default_factory=list)

    @property
    def log_evidence(self) -> float:
        """The marginal likelihood estimate (log) of the posterior's round, the last."""
        return self.round_log_evidence[-1] if self.round_log_evidence else float("nan")

    @property
    def log_evidence_se(self) -> float:
        return self.round_log_evidence_se[-1] if self.round_log_evidence_se else float("nan")

    @property
    def parameters(self) -> dict:
        """Every sampled parameter, name -> (member,): delta_deg, phi_deg and the model's extras."""
        return {"delta_deg": self.delta_deg, "phi_deg": self.phi_deg, **self.extra}

    @property
    def ess(self) -> float:
        return ess(self.weights)

    def summary(self) -> dict:
        """Posterior mean, sd and 5/50/95% of delta, phi, the model's extra parameters and eps
        (one eps per experiment)."""
        out = {}
        cols = dict(self.parameters)
        for j, e in enumerate(self.observations.experiments):
            cols[f"eps[{e.name}]"] = self.eps[:, j]
        w = self.weights
        for name, x in cols.items():
            good = np.isfinite(x) & (w > 0)
            xx, ww = x[good], w[good] / w[good].sum()
            mean = float(np.sum(ww * xx))
            sd = float(np.sqrt(np.sum(ww * (xx - mean) ** 2)))
            q5, q50, q95 = weighted_quantile(xx, ww, [0.05, 0.5, 0.95])
            out[name] = {"mean": mean, "sd": sd, "q05": float(q5), "q50": float(q50), "q95": float(q95)}
        return out


def calibrate(obs: Observations, device: str | None = "cpu", *, members: int | None = None,
              rounds: int | None = None, seed: int | None = None, progress=None,
              model: Model | str | None = None, forward: "Forward | None" = None) -> Posterior:
    """Run the adaptive importance sampler (module docstring) for ``model`` (default the
    paper's Coulomb model) and return the posterior with its evidence estimate; each of its
    :func:`posterior_warnings` is logged (WARNING) and kept in ``Posterior.warnings``.
    ``forward``: how each round's members are solved (:data:`Forward`; default
    :func:`simulate` here, in one batch)."""
    post = calibrate_many([obs], device, members=members, rounds=rounds,
                          seeds=None if seed is None else [seed], progress=progress, model=model,
                          forward=forward)[0]
    post.warnings = posterior_warnings(post)
    if model is not None:  # named: say which model (calibrate --models fits several)
        post.warnings = [f"model {post.model}: {m}" for m in post.warnings]
    for message in post.warnings:
        log.warning("%s", message)
    return post


def predictive_check(post: Posterior) -> list[dict]:
    """Per experiment and observation: the weighted posterior predictive mean and sd of the
    simulated observable, and its distance from the observation in sigma,
    |mean - value| / sqrt(sigma_total^2 + sd^2), sigma_total the likelihood's (the
    observation's sigma with the numerical error in quadrature). Members with a non-finite
    value or zero weight are left out (none left: mean, sd and sigma NaN)."""
    obs = post.observations
    rows = []
    for term in observation_terms(obs):
        x = term.simulated(post.simulated)
        keep = np.isfinite(x) & (post.weights > 0)
        s_total = term.sigma_total
        mean = sd = z = float("nan")
        if np.any(keep):
            w = post.weights[keep] / post.weights[keep].sum()
            mean = float(w @ x[keep])
            sd = float(np.sqrt(w @ (x[keep] - mean) ** 2))
            z = abs(mean - term.value) / float(np.hypot(s_total, sd))
        rows.append({"experiment": obs.experiments[term.experiment].name, "observable": term.label,
                     "observed": term.value, "sigma_total": s_total, "predictive_mean": mean,
                     "predictive_sd": sd, "sigma": z, **({} if term.x_m is None else {"x_m": term.x_m})})
    return rows


def posterior_warnings(post: Posterior) -> list[str]:
    """Why the posterior may be falsely precise, one line each (none: an empty list): the last
    round's ESS (the posterior's) below :func:`ess_floor`; a posterior predictive further than
    PREDICTIVE_SIGMA_LIMIT sigma from an observation (:func:`predictive_check`). Earlier
    rounds only adapt the proposal: a low ESS there is usual and is recovered from."""
    out = []
    n = int(post.weights.size)
    floor = ess_floor(n)
    last = post.round_ess[-1] if post.round_ess else post.ess
    if last < floor:
        out.append(f"ESS of the posterior (last round) is {last:.1f} of {n} members, below the floor {floor:g} "
                   f"(max({ESS_FLOOR_MIN}, {ESS_FLOOR_FRACTION:g} x members); ESS per round "
                   + ", ".join(f"{e:.1f}" for e in post.round_ess)
                   + "): the weights rest on a few members and the posterior's spread is not to be "
                     "trusted; check the observations (units, values the model can reach) or use more "
                     "--members / --rounds")
    for row in predictive_check(post):
        if row["sigma"] > PREDICTIVE_SIGMA_LIMIT:
            unit = "s" if row["observable"].endswith("_s") else "m"
            out.append(f"experiment {row['experiment']!r}: the posterior predictive {row['observable']} "
                       f"{row['predictive_mean']:.4g} +- {row['predictive_sd']:.2g} {unit} lies {row['sigma']:.1f} "
                       f"sigma from the observed {row['observed']:.4g} +- {row['sigma_total']:.2g} {unit} (limit "
                       f"{PREDICTIVE_SIGMA_LIMIT:g} sigma): the model with this prior cannot reach the "
                       "observation; check its value and units, the geometry and the prior")
    return out


#: how a round's members are solved: forward(theta, round index) -> (simulated, ok) as
#: :func:`simulate` returns them, theta (member, parameter) in the model's parameter order;
#: calibration/forward.py gives one that runs the round in chunks through the ensemble runner
Forward = Callable[[np.ndarray, int], tuple[dict, np.ndarray]]


def calibrate_many(obs_list: list[Observations], device: str | None = "cpu", *, members: int | None = None,
                   rounds: int | None = None, seeds=None, progress=None,
                   model: Model | str | None = None, allow_empty: bool = False,
                   forward: Forward | None = None) -> list[Posterior]:
    """Independent calibrations of one ``model`` in lockstep: each round solves every
    calibration's members in one batch. The calibrations must share the experiments'
    geometry and the numerics (their priors, observations and seeds may differ); used by
    scripts/calibration_coverage.py and scripts/calibration_model_selection.py.
    ``allow_empty``: a calibration none of whose members reaches the observations (every
    likelihood 0) gets zero weights and evidence -inf instead of a ParameterError.
    ``forward``: how each round is solved (:data:`Forward`; default :func:`simulate` of the
    whole round in this process, sized first by :func:`check_round_fits`; a given one sizes
    its own chunks)."""
    model = MODELS["coulomb"] if model is None else (MODELS[model] if isinstance(model, str) else model)
    ref = obs_list[0]
    geom = lambda o: ([(e.slope_deg, e.lock_length, e.lock_height, e.chute_length) for e in o.experiments],
                      o.numerics, o.K_mode)
    for o in obs_list[1:]:
        if geom(o) != geom(ref):
            raise ParameterError("calibrate_many: every calibration needs the same experiments' geometry and numerics")
    N = ref.members if members is None else int(members)
    R = ref.rounds if rounds is None else int(rounds)
    if forward is None:
        # sized before anything is drawn: a round that cannot fit is refused now, not after hours
        check_round_fits(ref, N, device, calibrations=len(obs_list))

        def forward(theta, round_index):
            return simulate(ref, theta[:, 0], theta[:, 1], device, model,
                            {p.name: theta[:, 2 + i] for i, p in enumerate(model.extra)})
    seeds = [o.seed for o in obs_list] if seeds is None else list(seeds)
    from scipy import stats  # here, not at import: it costs every CLI call about a second
    states = []
    P = len(model.parameters)
    for o, sd in zip(obs_list, seeds):
        m0, s0 = model.prior(o)
        states.append({"obs": o, "rng": np.random.default_rng(sd), "m0": m0, "s0": s0,
                       "prior": stats.multivariate_normal(m0, np.diag(s0 ** 2)),
                       "mean": m0.copy(), "cov": np.diag(s0 ** 2), "model": model,
                       "const": log_likelihood_constant(o), "logz": [], "logz_se": [],
                       "ess": [], "ok": [], "means": [], "covs": []})
    for r in range(R):
        for st in states:
            if r == 0:
                st["theta"] = st["rng"].normal(st["m0"], st["s0"], size=(N, P))
                st["lpq"] = np.zeros(N)
            else:
                q = stats.multivariate_t(st["mean"], st["cov"], df=st["obs"].df)
                st["theta"] = q.rvs(size=N, random_state=st["rng"]).reshape(N, P)
                st["lpq"] = st["prior"].logpdf(st["theta"]) - q.logpdf(st["theta"])
            st["means"].append(st["mean"].tolist())
            st["covs"].append(st["cov"].tolist())
        sim_all, ok_all = forward(np.concatenate([st["theta"] for st in states]), r)
        for i, st in enumerate(states):
            part = slice(i * N, (i + 1) * N)
            st["sim"] = {k: v[part] for k, v in sim_all.items()}
            ok = ok_all[part]
            st["ll"] = log_likelihood(st["obs"], st["sim"], ok)
            empty = not np.any(np.isfinite(st["ll"] + st["lpq"]))
            if empty and allow_empty:  # no member can reach the data: Z = 0, the proposal is kept
                st["w"] = np.zeros(N)
            else:
                st["w"] = normalise(st["ll"] + st["lpq"])
            st["ess"].append(0.0 if empty else ess(st["w"]))
            logz, logz_se = log_evidence(st["ll"] + st["lpq"] + st["const"])
            st["logz"].append(logz)
            st["logz_se"].append(logz_se)
            st["ok"].append(int(ok.sum()))
            log.info("round %d: %d of %d members arrested, ESS %.1f", r, ok.sum(), N, st["ess"][-1])
            if r == R - 1 or empty:
                continue
            w = st["w"] if st["ess"][-1] >= N / 10 else _tempered_fit_weights(st["ll"], st["lpq"], N / 2)
            mean = w @ st["theta"]
            dev = st["theta"] - mean
            # keep the proposal proper: at least 1e-4 of the prior's variance in each direction
            st["mean"], st["cov"] = mean, (w[:, None] * dev).T @ dev + np.diag(1e-4 * st["s0"] ** 2)
        if progress is not None:
            progress(r, R, [st["ess"][-1] for st in states])
    return [_posterior(st) for st in states]


def _posterior(st) -> Posterior:
    obs, theta = st["obs"], st["theta"]
    d, p = theta[:, 0], theta[:, 1]
    eps = np.full((d.size, len(obs.experiments)), np.nan)
    valid = (d > 0) & (d < 90) & (p > 0) & (p < 90)
    K = earth_pressure_coefficient(np.where(valid, p, 30.0), np.where(valid, d, 1.0), obs.K_mode, warn=False)
    for j, e in enumerate(obs.experiments):
        e3 = eps_cubed(e.lock_length, e.lock_height, np.where(valid, d, np.nan), e.slope_deg, K)
        eps[:, j] = np.where(e3 > 0, np.cbrt(np.where(e3 > 0, e3, 1.0)), np.nan)
    model = st["model"]
    extra = {par.name: theta[:, 2 + i].copy() for i, par in enumerate(model.extra)}
    return Posterior(d, p, eps, st["w"], st["ll"], st["sim"], st["ess"], st["ok"], st["means"], st["covs"], obs,
                     model=model.name, extra=extra, round_log_evidence=st["logz"],
                     round_log_evidence_se=st["logz_se"])
