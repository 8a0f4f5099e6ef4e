"""Closures of the depth-averaged model beyond constant Coulomb friction and plug flow.

The solver's default is the paper's model (Sec. II): constant bed friction tan(delta)
and a plug velocity profile. The options here change one closure each, as solver
options (no copy of the scheme):

* ``Rheology`` (shared by every member of a solve): the friction law, the momentum
  shape factor beta (int u^2 dz = beta u_bar^2 h) and the covariance of bed-friction
  fields.
* ``ClosureParameters`` (one value per member, arrays of shape (member,)): the
  dimensionless parameters of the chosen law, the collapse time of the
  initial-collapse model and the viscosity nu of the viscous term
  d/dx (nu h^(3/2) du/dx) (lock units; its forms in slumpwarp.core.viscosity; 0: inviscid).
* ``BedFriction`` (one value per member): a stochastic bed-friction field
  delta(x) = delta_mean + sigma xi(x), drawn on the device (slumpwarp.core.friction_fields).

Dimensionless friction numbers. With S = x0 / (K h0) the momentum source is
``S tan(theta) - S mu sgn(u)`` (gravity_term G = S tan(theta), friction term F = S mu);
every law below is written for F = S mu:

``"coulomb"``        F = friction_term (the paper; default).
``"static_dynamic"`` material exactly at rest (q = 0, h > h_dry at the start of a step)
                     needs F_s = friction_term + static_increment to start
                     (static_increment = S (tan delta_s - tan delta) >= 0); moving
                     material feels F = friction_term.
``"mu_i"``           Jop et al. (2006): mu = mu_s + (mu_2 - mu_s) I / (I0 + I) with
                     I = |u| d / (g h^3)^(1/2). Dimensionless (u by (K g cos(theta) h0)^(1/2),
                     h by h0): I = inertial_scale |u| / h^(3/2),
                     inertial_scale = (d / h0) (K cos(theta))^(1/2).
                     friction_term = S mu_s, friction_increment = S (mu_2 - mu_s).
                     Literature defaults (glass beads, Jop, Forterre & Pouliquen 2005):
                     mu_s = tan 20.9 deg, mu_2 = tan 32.76 deg, I0 = 0.279.
``"pouliquen"``      Pouliquen & Forterre (2002) flow rule without hysteresis:
                     mu(h, Fr) = mu_1 + (mu_2 - mu_1) / (1 + beta_P h / (L Fr)) for
                     Fr >= beta_P, and mu_stop(h) = mu_1 + (mu_2 - mu_1) / (1 + h / L)
                     (its value at Fr = beta_P) for 0 <= Fr < beta_P, so a layer at rest
                     needs tan(theta) > mu_stop(h): it stays at rest for
                     h <= h_stop(theta) = L (mu_2 - tan theta) / (tan theta - mu_1).
                     Fr = |u| / (g cos(theta) h)^(1/2) = froude_scale |u| / h^(1/2),
                     froude_scale = K^(1/2); L = A d, stop_length = L / h0.
                     friction_term = S mu_1, friction_increment = S (mu_2 - mu_1),
                     flow_rule_beta = beta_P. Literature defaults (glass beads,
                     Pouliquen & Forterre 2002; Forterre & Pouliquen 2003):
                     delta_1 = 20.9 deg, delta_2 = 32.76 deg, beta_P = 0.136, A = 1.0
                     (the order of magnitude of their fitted L / d; not a Table I value).
``"hysteresis"``     Edwards, Viroulet, Kokelaar & Gray (2017, JFM 823) / Edwards et al.
                     (2019, JFM 875), docs/model-notes.md H1-H6: static, intermediate
                     (velocity-weakening) and dynamic (velocity-strengthening) regimes,
                     mu_s(h) = mu_3 + (mu_2 - mu_1) / (1 + h / L) (mu_3 > mu_1: h_start),
                     mu_d(h, Fr) = mu_1 + (mu_2 - mu_1) / (1 + beta h / (L (Fr + Gamma))),
                     Fr >= beta_*:  mu = mu_d(h, Fr) (steady flow: Fr = beta h / h_stop - Gamma),
                     0 < Fr < beta_*: mu = mu_s + (Fr / beta_*)^kappa (mu_d(h, beta_*) - mu_s),
                     Fr = 0: at rest while tan(theta) <= mu_s(h),
                     with static_increment = S (mu_3 - mu_1), flow_rule_offset = Gamma,
                     transition_froude = beta_* and kappa = hysteresis_exponent (1e-3:
                     Pouliquen & Forterre 2002; Edwards et al. 2017). mu_1 = tan(zeta_1) is
                     the measured bed friction angle (Table I's delta; ``hysteresis``
                     builder). Defaults Gamma = 0, beta_* = beta_P = 0.136 give Pouliquen &
                     Forterre's (2002) hysteretic law (glass beads), for which mu_d(h, beta_*)
                     = mu_stop(h). A layer between h_stop(theta) and h_start(theta) can stay
                     at rest, or be eroded by a flow arriving from upslope: the law that
                     supports retrogressive failures and deposition waves
                     (theory/deposition_wave.py).

Each law reduces to ``"coulomb"`` exactly (same bits) in its limit: static_increment = 0,
friction_increment = 0 (mu_2 = mu_s, delta_2 = delta_1).

Shape factor beta (Hogg & Pritchard 2004): momentum flux beta h u^2 + h^2 / 2; plug
flow beta = 1 (default, the core scheme's fluxes unchanged), Bagnold profile 5/4,
linear shear 4/3. Characteristic speeds beta u +- (h + beta (beta - 1) u^2)^(1/2).

Initial collapse (after Larrieu, Staron & Hinch 2006): instead of the dam-break
rectangle, the lock's material is added to the flowing layer as a spatially
distributed source of mass at rest, uniform over the lock 0 < x < 1 and in time over
the collapse time t_c (``collapse_time``, dimensionless; 0 = the dam break). The
column's free-fall time sqrt(2 h0 / g) is, in the paper's time unit,
``collapse_time_free_fall(a, K, theta) = a (2 K cos(theta))^(1/2)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from .parameters import ParameterError, check_range

FrictionLaw = Literal["coulomb", "static_dynamic", "mu_i", "pouliquen", "hysteresis"]
FieldCovariance = Literal["exponential", "gaussian"]

# Integer codes of the laws inside the kernels (StepConstants.friction_law).
FRICTION_LAW_CODES: dict[str, int] = {"coulomb": 0, "static_dynamic": 1, "mu_i": 2, "pouliquen": 3,
                                      "hysteresis": 4}
FIELD_COVARIANCE_CODES: dict[str, int] = {"exponential": 0, "gaussian": 1}
# laws whose friction grows with the flow rate near rest, and the steady-depth rate for them
RATE_DEPENDENT_LAWS = ("mu_i", "pouliquen", "hysteresis")
RATE_LAW_DEPTH_RATE = 1.0e-8  # h0 per unit time: Rheology.steady_depth_rate's default for them
DEFAULT_SMALLEST_SCALE_FRACTION = 0.1  # BedFriction.smallest_scale when not given: length / 10

# Literature defaults (labelled as such; not measured for Table I's materials).
JOP_MU_S_DEG = 20.9  # Jop, Forterre & Pouliquen (2005), glass beads
JOP_MU_2_DEG = 32.76
JOP_I0 = 0.279
POULIQUEN_BETA = 0.136  # Pouliquen & Forterre (2002)
POULIQUEN_A = 1.0  # L = A d: order of magnitude of the fitted L/d (assumption, see docstring)
EDWARDS_KAPPA = 1.0e-3  # Pouliquen & Forterre (2002), Edwards et al. (2017)
POULIQUEN_GAMMA = 0.0  # flow-rule offset Gamma: Pouliquen & Forterre's (2002) rule passes the origin
TRANSITION_FROUDE = POULIQUEN_BETA  # beta_*: with Gamma = 0, Pouliquen & Forterre's law


@dataclass(frozen=True)
class Rheology:
    """Closure choices shared by every member of a solve.

    ``law``: one of FrictionLaw; ``shape_factor``: beta >= 1 (1: plug flow);
    ``refailure_min_rest``: a cell counts as deposited (for refailure detection) once it
    has been at rest this long (dimensionless time), so flicker at the edge of the
    moving region is not a refailure; ``refailure_min_discharge``: a deposited cell that moves
    counts as remobilised (a refailure or a surge) only with |q| above this (in h0 (K g cos
    theta h0)^(1/2)); slower, it creeps and stays deposited. 0: any q != 0. Above 0 it sets
    apart creep (a Coulomb deposit at its bound creeps at |q| ~ 1e-6 in grid-scale stick-slip);
    creep then no longer restarts a cell's rest clock either, so with static_dynamic and
    hysteresis the count of strong remobilisations can rise (docs/numerics.md, "How strong
    are the refailures"). The solution and the front's arrest do not change;
    ``track_refailure``: keep the per-cell rest/motion
    bookkeeping (two (member, cell) arrays) that refailure detection needs;
    ``mu_i_cutoff``: I / (I0 + I) below which mu(I) is taken as mu_s (so a marginal
    deposit arrests instead of creeping at I ~ 1e-10; see physics.mu_i_friction);
    ``steady_depth_time``: a member none of whose cell depths has changed (bitwise) for
    this long (dimensionless time) has arrested (status arrested, reason no_mass_moving)
    even if some cells keep q != 0: with a closed back wall, unchanged depths mean no mass
    crosses any face. ``steady_depth_rate``: a depth change slower than this (in h0 per unit
    of dimensionless time) counts as no change for that rule; None: 0 for coulomb and
    static_dynamic, whose deposits reach q = 0 exactly in finite time, RATE_LAW_DEPTH_RATE
    for the rate-dependent laws, whose friction's rate term is a linear drag near u = 0: a
    deposit at its friction slope then approaches rest exponentially and never reaches q = 0
    (a mu(I) front creeps with an e-folding time of ~12 time units, docs/numerics.md). A diagnostic, counted as its own reason: since issue 24 (no mass out
    of a resting cell, rest through a step's first stage) no member of the rough-bed
    ensembles of docs/refailure.md needs it, where before the scheme held cells on patches
    with delta(x) < theta at a fixed point with q != 0 for ever; 0 turns the rule off.
    Members that come to rest exactly arrest by the exact-rest rule first (results
    unchanged bit for bit)."""

    law: FrictionLaw = "coulomb"
    shape_factor: float = 1.0
    refailure_min_rest: float = 1.0
    refailure_min_discharge: float = 0.0
    track_refailure: bool = True
    mu_i_cutoff: float = 1.0e-6
    steady_depth_time: float = 10.0
    steady_depth_rate: float | None = None

    def __post_init__(self):
        if self.law not in FRICTION_LAW_CODES:
            raise ParameterError(f"friction law = {self.law!r} is unknown; allowed: "
                                 f"{', '.join(FRICTION_LAW_CODES)}")
        check_range("shape_factor", self.shape_factor, 1.0, 2.0, low_open=False)
        check_range("mu_i_cutoff", self.mu_i_cutoff, 0.0, 1.0, low_open=False)
        check_range("refailure_min_rest", self.refailure_min_rest, 0.0, None, low_open=False)
        check_range("refailure_min_discharge", self.refailure_min_discharge, 0.0, None, low_open=False)
        check_range("steady_depth_time", self.steady_depth_time, 0.0, None, low_open=False)
        if self.steady_depth_rate is not None:
            check_range("steady_depth_rate", self.steady_depth_rate, 0.0, None, low_open=False)

    @property
    def law_code(self) -> int:
        return FRICTION_LAW_CODES[self.law]

    @property
    def depth_rate_tolerance(self) -> float:
        """steady_depth_rate, or its default for the law: RATE_LAW_DEPTH_RATE for a
        rate-dependent law, 0 (any change counts) for coulomb and static_dynamic."""
        if self.steady_depth_rate is not None:
            return float(self.steady_depth_rate)
        return RATE_LAW_DEPTH_RATE if self.law in RATE_DEPENDENT_LAWS else 0.0


_CLOSURE_FIELDS = ("static_increment", "friction_increment", "inertial_scale", "inertial_number_0",
                   "froude_scale", "flow_rule_beta", "stop_length", "hysteresis_exponent",
                   "collapse_time", "flow_rule_offset", "transition_froude",
                   "viscosity")


@dataclass(frozen=True)
class ClosureParameters:
    """Per-member dimensionless closure parameters, each an array of shape (member,).

    See the module docstring for each law. Defaults give the core model whatever the
    law: zero increments (so every law is Coulomb), no collapse source."""

    static_increment: np.ndarray = 0.0  # S (tan delta_s - tan delta) or S (mu_3 - mu_1), >= 0
    friction_increment: np.ndarray = 0.0  # S (mu_2 - mu_s) or S (mu_2 - mu_1), >= 0
    inertial_scale: np.ndarray = 0.0  # (d / h0) (K cos theta)^(1/2)
    inertial_number_0: np.ndarray = JOP_I0
    froude_scale: np.ndarray = 1.0  # K^(1/2)
    flow_rule_beta: np.ndarray = POULIQUEN_BETA
    stop_length: np.ndarray = 1.0  # L / h0
    hysteresis_exponent: np.ndarray = EDWARDS_KAPPA
    collapse_time: np.ndarray = 0.0  # t_c (dimensionless); 0: dam break
    flow_rule_offset: np.ndarray = POULIQUEN_GAMMA  # Gamma of Fr = beta h / h_stop - Gamma
    transition_froude: np.ndarray = TRANSITION_FROUDE  # beta_* (hysteresis)
    viscosity: np.ndarray = 0.0  # nu of d/dx (nu h^(3/2) du/dx), lock units (core/viscosity.py); 0: inviscid
    n_members: int = field(default=0)

    def __post_init__(self):
        arrays = {name: np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
                  for name in _CLOSURE_FIELDS}
        n = max([a.size for a in arrays.values()] + [int(self.n_members)])
        for name, a in arrays.items():
            if a.size not in (1, n):
                raise ParameterError(f"{name} has {a.size} values; expected 1 or {n} (one per member)")
            object.__setattr__(self, name, np.broadcast_to(a, (n,)).copy())
        object.__setattr__(self, "n_members", n)
        check_range("static_increment", self.static_increment, 0.0, None, low_open=False)
        check_range("friction_increment", self.friction_increment, 0.0, None, low_open=False)
        check_range("inertial_scale", self.inertial_scale, 0.0, None, low_open=False)
        check_range("inertial_number_0", self.inertial_number_0, 0.0, None)
        check_range("froude_scale", self.froude_scale, 0.0, None)
        check_range("flow_rule_beta", self.flow_rule_beta, 0.0, None)
        check_range("stop_length", self.stop_length, 0.0, None)
        check_range("hysteresis_exponent", self.hysteresis_exponent, 0.0, None)
        check_range("collapse_time", self.collapse_time, 0.0, None, low_open=False)
        check_range("flow_rule_offset", self.flow_rule_offset, 0.0, None, low_open=False)
        check_range("transition_froude", self.transition_froude, 0.0, None)
        check_range("viscosity", self.viscosity, 0.0, None, low_open=False)

    def for_members(self, n: int) -> "ClosureParameters":
        """The same parameters broadcast to n members (a single value each is allowed)."""
        if self.n_members == n:
            return self
        if self.n_members != 1:
            raise ParameterError(f"closure parameters have {self.n_members} members; the solve has {n}")
        return ClosureParameters(**{k: getattr(self, k) for k in _CLOSURE_FIELDS}, n_members=n)

    def subset(self, index) -> "ClosureParameters":
        return ClosureParameters(**{k: getattr(self, k)[index] for k in _CLOSURE_FIELDS})

    # ------------------------------------------------------------------ builders

    @staticmethod
    def friction_scale(lock_length, lock_height, K):
        """S = x0 / (K h0): a friction coefficient mu becomes the friction number S mu."""
        return np.asarray(lock_length, dtype=float) / (np.asarray(K, dtype=float)
                                                       * np.asarray(lock_height, dtype=float))

    @classmethod
    def static_dynamic(cls, scale, delta_deg, delta_static_deg) -> "ClosureParameters":
        """F_s - F = S (tan delta_s - tan delta); needs delta_s >= delta."""
        delta_deg, delta_static_deg = np.asarray(delta_deg, float), np.asarray(delta_static_deg, float)
        if np.any(delta_static_deg < delta_deg):
            raise ParameterError("delta_static_deg must be >= delta_deg (static friction >= dynamic)")
        return cls(static_increment=np.asarray(scale) * (np.tan(np.radians(delta_static_deg))
                                                         - np.tan(np.radians(delta_deg))))

    @classmethod
    def mu_i(cls, scale, diameter_over_h0, K, slope_deg, mu_s_deg=JOP_MU_S_DEG,
             mu_2_deg=JOP_MU_2_DEG, I0=JOP_I0) -> "ClosureParameters":
        """mu(I) parameters; MemberParameters.friction_term must be S tan(mu_s_deg)."""
        return cls(friction_increment=np.asarray(scale) * (np.tan(np.radians(mu_2_deg))
                                                           - np.tan(np.radians(mu_s_deg))),
                   inertial_scale=np.asarray(diameter_over_h0)
                   * np.sqrt(np.asarray(K) * np.cos(np.radians(slope_deg))),
                   inertial_number_0=I0)

    @classmethod
    def pouliquen(cls, scale, diameter_over_h0, K, delta_1_deg, delta_2_deg=None, beta=POULIQUEN_BETA,
                  A=POULIQUEN_A, delta_3_deg=None, kappa=EDWARDS_KAPPA) -> "ClosureParameters":
        """h_stop law (and, with delta_3_deg, the hysteresis law with Gamma = 0 and beta_* = beta:
        see ``hysteresis``); MemberParameters.friction_term must be S tan(delta_1_deg).
        ``delta_1_deg``: the measured bed friction angle (Table I's delta), no glass-bead default
        (20.9 deg would make h_stop infinite on Hogg's 18 deg whatever the material);
        ``delta_2_deg`` None: delta_1 + the literature spread 11.86 deg (JOP_MU_2_DEG - JOP_MU_S_DEG)."""
        if delta_3_deg is not None:
            return cls.hysteresis(scale, diameter_over_h0, K, delta_1_deg, delta_3_deg, delta_2_deg,
                                  beta=beta, A=A, kappa=kappa, transition_froude=beta)
        scale = np.asarray(scale, dtype=float)
        delta_2_deg = _spread_default(delta_1_deg, delta_2_deg)
        return cls(friction_increment=scale * (np.tan(np.radians(delta_2_deg))
                                               - np.tan(np.radians(delta_1_deg))),
                   froude_scale=np.sqrt(np.asarray(K, dtype=float)), flow_rule_beta=beta,
                   stop_length=A * np.asarray(diameter_over_h0, dtype=float))

    @classmethod
    def hysteresis(cls, scale, diameter_over_h0, K, delta_1_deg, delta_3_deg, delta_2_deg=None,
                   beta=POULIQUEN_BETA, gamma=POULIQUEN_GAMMA, transition_froude=TRANSITION_FROUDE,
                   A=POULIQUEN_A, kappa=EDWARDS_KAPPA) -> "ClosureParameters":
        """The hysteresis law (module docstring, docs/model-notes.md H1-H6); MemberParameters.
        friction_term must be S tan(delta_1_deg). ``delta_1_deg`` (zeta_1): the measured bed
        friction angle, Table I's delta (required: no glass-bead default); ``delta_3_deg``
        (zeta_3 > zeta_1): the h_start curve; ``delta_2_deg`` (zeta_2) None: zeta_1 + 11.86 deg;
        ``beta``, ``gamma``: the flow rule Fr = beta h / h_stop - gamma; ``transition_froude``:
        beta_*, where the intermediate and dynamic branches meet (> 0); L = A d."""
        scale = np.asarray(scale, dtype=float)
        delta_2_deg = _spread_default(delta_1_deg, delta_2_deg)
        if np.any(np.asarray(delta_3_deg, float) <= np.asarray(delta_1_deg, float)):
            raise ParameterError("delta_3_deg must exceed delta_1_deg (h_start > h_stop)")
        t1, t2, t3 = (np.tan(np.radians(np.asarray(a, dtype=float)))
                      for a in (delta_1_deg, delta_2_deg, delta_3_deg))
        return cls(friction_increment=scale * (t2 - t1), static_increment=scale * (t3 - t1),
                   froude_scale=np.sqrt(np.asarray(K, dtype=float)), flow_rule_beta=beta,
                   stop_length=A * np.asarray(diameter_over_h0, dtype=float), hysteresis_exponent=kappa,
                   flow_rule_offset=gamma, transition_froude=transition_froude)

    def with_collapse_time(self, collapse_time) -> "ClosureParameters":
        values = {k: getattr(self, k) for k in _CLOSURE_FIELDS}
        values["collapse_time"] = collapse_time
        return ClosureParameters(**values)

    def with_viscosity(self, viscosity) -> "ClosureParameters":
        """The same parameters with nu (lock units, core/viscosity.py) replaced."""
        values = {k: getattr(self, k) for k in _CLOSURE_FIELDS}
        values["viscosity"] = viscosity
        return ClosureParameters(**values)


def _spread_default(delta_1_deg, delta_2_deg):
    """delta_2 in degrees: as given, or delta_1 + the literature spread (Jop et al. 2005)."""
    if delta_2_deg is None:
        return np.asarray(delta_1_deg, dtype=float) + (JOP_MU_2_DEG - JOP_MU_S_DEG)
    return np.asarray(delta_2_deg, dtype=float)


def collapse_time_free_fall(aspect_ratio, K, slope_deg, factor: float = 1.0):
    """Free-fall time of the column, factor (2 h0 / g)^(1/2), in the paper's time unit
    x0 / (K g cos(theta) h0)^(1/2): factor a (2 K cos(theta))^(1/2)."""
    return factor * np.asarray(aspect_ratio, dtype=float) * np.sqrt(
        2.0 * np.asarray(K, dtype=float) * np.cos(np.radians(slope_deg)))


def h_stop(slope_deg, delta_1_deg, delta_2_deg, stop_length):
    """Thickness (same unit as stop_length) below which a layer stays at rest under the
    Pouliquen law: L (tan d2 - tan theta) / (tan theta - tan d1); inf at or below delta_1,
    0 at or above delta_2."""
    t, t1, t2 = (np.tan(np.radians(np.asarray(v, dtype=float)))
                 for v in (slope_deg, delta_1_deg, delta_2_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = stop_length * (t2 - t) / (t - t1)
    return np.where(t <= t1, np.inf, np.maximum(out, 0.0))


def h_start(slope_deg, delta_1_deg, delta_2_deg, delta_3_deg, stop_length):
    """Thickness (same unit as stop_length) above which a layer at rest starts to flow under
    the hysteresis law, tan(theta) = mu_s(h_start): L (tan d2 - tan d1 + tan d3 - tan theta) /
    (tan theta - tan d3); inf at or below delta_3, 0 at or above delta_3 + (delta_2 - delta_1)
    in tangent."""
    t, t1, t2, t3 = (np.tan(np.radians(np.asarray(v, dtype=float)))
                     for v in (slope_deg, delta_1_deg, delta_2_deg, delta_3_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = stop_length * (t2 - t1 + t3 - t) / (t - t3)
    return np.where(t <= t3, np.inf, np.maximum(out, 0.0))


# --------------------------------------------------------------------------- bed fields


@dataclass(frozen=True)
class BedFriction:
    """Per-member stochastic bed friction delta(x) = delta_mean + std xi(x) [degrees].

    xi: stationary, zero-mean, unit-variance Gaussian field with correlation
    exp(-r / length) ("exponential") or exp(-(r / length)^2) ("gaussian"); ``length``
    in lock lengths (dimensionless). ``smallest_scale`` (lock lengths, <= length): the spacing
    of the fixed reference grid the field is drawn on (its smallest length scale; default
    None: length / 10; the ensemble's default is 5 grain diameters of the case's material);
    a solver cell gets the field's average over the cell, so the bed is the same function at
    any resolution (slumpwarp.core.friction_fields). ``scale``: S = x0 / (K h0), turning tan(delta) into
    the friction number. The field is stored as the increment
    S (tan delta(x) - tan delta_mean) added to the member's friction_term (and static
    threshold), so std = 0 gives exactly the core solver. Member k draws its field from
    (seed, member_index[k]) only, whatever the batch.

    Slip events (optional, ``slip_rate`` > 0): in each member, events arrive as a
    Poisson process of rate slip_rate (per unit time and per lock length of chute)
    up to ``slip_window``; each lowers the bed friction by ``slip_drop_deg`` over a
    patch of width ``slip_size`` centred at a uniform position for ``slip_duration``.
    At most ``max_slip_events`` per member (further ones are dropped, logged).
    ``events``: instead of random events, an explicit table (member, event, 5) of
    (start, end, x_low, x_high, drop of the friction number) in dimensionless units.
    """

    std_deg: np.ndarray
    length: np.ndarray
    delta_mean_deg: np.ndarray
    scale: np.ndarray
    covariance: FieldCovariance = "exponential"
    seed: int = 0
    member_index: np.ndarray | None = None
    slip_rate: np.ndarray = 0.0
    slip_size: np.ndarray = 0.1
    slip_duration: np.ndarray = 1.0
    slip_drop_deg: np.ndarray = 0.0
    slip_window: np.ndarray = 0.0
    max_slip_events: int = 8
    events: np.ndarray | None = None
    smallest_scale: np.ndarray | None = None

    def __post_init__(self):
        names = ("std_deg", "length", "delta_mean_deg", "scale", "slip_rate", "slip_size",
                 "slip_duration", "slip_drop_deg", "slip_window")
        arrays = {k: np.atleast_1d(np.asarray(getattr(self, k), dtype=float)) for k in names}
        n = max(a.size for a in arrays.values())
        if self.member_index is not None:
            n = max(n, np.atleast_1d(self.member_index).size)
        if self.events is not None and np.ndim(self.events) == 3:
            n = max(n, np.shape(self.events)[0])
        for k, a in arrays.items():
            if a.size not in (1, n):
                raise ParameterError(f"{k} has {a.size} values; expected 1 or {n}")
            object.__setattr__(self, k, np.broadcast_to(a, (n,)).copy())
        if self.smallest_scale is None:
            scale = arrays["length"] * DEFAULT_SMALLEST_SCALE_FRACTION
        else:
            scale = np.atleast_1d(np.asarray(self.smallest_scale, dtype=float))
            if scale.size not in (1, n):
                raise ParameterError(f"smallest_scale has {scale.size} values; expected 1 or {n}")
        object.__setattr__(self, "smallest_scale", np.broadcast_to(scale, (n,)).copy())
        index = np.arange(n) if self.member_index is None else np.atleast_1d(
            np.asarray(self.member_index, dtype=np.int64))
        if index.size != n or np.any(index < 0) or np.any(index >= 2**31):
            raise ParameterError("member_index: one global index per member, in [0, 2^31)")
        object.__setattr__(self, "member_index", index.astype(np.int32))
        if self.covariance not in FIELD_COVARIANCE_CODES:
            raise ParameterError(f"covariance = {self.covariance!r} is unknown; allowed: "
                                 f"{', '.join(FIELD_COVARIANCE_CODES)}")
        if not isinstance(self.seed, (int, np.integer)) or not 0 <= int(self.seed) < 2**31:
            raise ParameterError(f"seed = {self.seed!r} must be an integer in [0, 2^31)")
        check_range("std_deg", self.std_deg, 0.0, 30.0, low_open=False, unit="degrees")
        check_range("length", self.length, 0.0, None, unit="lock lengths")
        check_range("smallest_scale", self.smallest_scale, 0.0, None, unit="lock lengths")
        above = self.smallest_scale > self.length * (1 + 1e-12)
        if np.any(above):
            k = int(np.argmax(above))
            raise ParameterError(f"smallest_scale = {self.smallest_scale[k]:g} exceeds the correlation length "
                                 f"{self.length[k]:g} (lock lengths, member {k}); allowed: (0, length]")
        check_range("delta_mean_deg", self.delta_mean_deg, 0.0, 90.0, unit="degrees")
        check_range("scale", self.scale, 0.0, None)
        check_range("slip_rate", self.slip_rate, 0.0, None, low_open=False)
        check_range("slip_size", self.slip_size, 0.0, None)
        check_range("slip_duration", self.slip_duration, 0.0, None)
        check_range("slip_drop_deg", self.slip_drop_deg, 0.0, 90.0, low_open=False, unit="degrees")
        check_range("slip_window", self.slip_window, 0.0, None, low_open=False)
        check_range("max_slip_events", self.max_slip_events, 1, 4096, low_open=False, high_open=False)
        if self.events is not None:
            ev = np.asarray(self.events, dtype=float)
            if ev.ndim != 3 or ev.shape[0] not in (1, n) or ev.shape[2] != 5:
                raise ParameterError("events must have shape (member, event, 5): start, end, "
                                     "x_low, x_high, friction-number drop")
            if np.any(ev[:, :, 4] < 0) or np.any(ev[:, :, 1] < ev[:, :, 0]):
                raise ParameterError("events: drops must be >= 0 and end >= start")
            object.__setattr__(self, "events", np.broadcast_to(ev, (n,) + ev.shape[1:]).copy())

    @property
    def n_members(self) -> int:
        return int(self.std_deg.size)

    def for_members(self, n: int) -> "BedFriction":
        """A one-member spec broadcast to members 0..n-1 (each its own field)."""
        if self.n_members == n:
            return self
        if self.n_members != 1:
            raise ParameterError(f"bed friction has {self.n_members} members; the solve has {n}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["member_index"] = None
        for k, v in values.items():
            if isinstance(v, np.ndarray):
                values[k] = np.broadcast_to(v, (n,)).copy()
        return BedFriction(**values)

    @property
    def covariance_code(self) -> int:
        return FIELD_COVARIANCE_CODES[self.covariance]

    @property
    def has_slips(self) -> bool:
        if self.events is not None:
            return self.events.shape[1] > 0
        return bool(np.any((self.slip_rate > 0) & (self.slip_window > 0) & (self.slip_drop_deg > 0)))


__all__ = ["FrictionLaw", "FieldCovariance", "Rheology", "ClosureParameters", "BedFriction",
           "collapse_time_free_fall", "h_stop", "JOP_MU_S_DEG", "JOP_MU_2_DEG", "JOP_I0",
           "h_start", "POULIQUEN_BETA", "POULIQUEN_A", "POULIQUEN_GAMMA", "TRANSITION_FROUDE",
           "EDWARDS_KAPPA"]
