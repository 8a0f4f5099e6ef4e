"""The deposition wave behind a shut-off steady flow (issue 29 item 3(c)): the exact inviscid
travelling wave of the solver's equations with the ``hysteresis`` friction law.

The solver's equations (core/physics.py), dimensionless, plug flow (shape factor 1):

    h_t + (h u)_x = 0,
    (h u)_t + (h u^2 + h^2 / 2)_x = h (G - F(h, u) sgn u),

with gravity G = S tan(theta) and friction F = S mu(h, Fr), Fr = k |u| / h^(1/2)
(k = ``froude_scale`` = K^(1/2): the package's velocity unit is (K g cos(theta) h0)^(1/2), so
its characteristic speeds are u -/+ h^(1/2)), mu the law of docs/model-notes.md (H1-H6).

**The travelling wave.** A steady uniform flow (h_*, u_*) at the minimum of the dynamic
friction, Fr_* = k u_* / h_*^(1/2) = beta_* (G = F_d(h_*, beta_*)), is shut off at x = 0. In
the frame xi = x - c t of a wave of speed c that leaves a deposit h_d at rest behind it:

    mass:       h (u - c) = m = -c h_d                        (u = 0 where h = h_d),
    momentum:   m u' + h h' = h (G - F)   (using the mass equation in -c (h u)' + (h u^2)'),

and with u' = -m h' / h^2,

    h' = h^3 (G - F(h, Fr(h))) / (h^3 - m^2),    Fr(h) = k c (h - h_d) / h^(3/2).       (W1)

Along the wave 0 < Fr < beta_*: the intermediate branch, where F > F_d(h, beta_*) > G for
h < h_* (mu_d falls with h and equals tan(theta) at h_*), so the numerator of (W1) is negative
and h rising from h_d to h_* needs h^3 < m^2 throughout: the flow through the wave is
supercritical, |u - c| > h^(1/2). At h_* that is c >= u_* + h_*^(1/2). The wave is made by the
shut-off, and nothing moves into the uniform flow ahead faster than its characteristic
u_* + h_*^(1/2); so

    c   = u_* + h_*^(1/2),                                                              (W2)
    h_d = h_* - u_* h_* / c = h_* / (1 + u_* / h_*^(1/2)) = h_* / (1 + beta_* / k),       (W3)

m^2 = h_*^3: the sonic point is the wave's head, where the numerator and the denominator of
(W1) vanish together, so the wave meets the uniform flow with a finite slope (a weak
discontinuity on the C+ characteristic) and has a finite width (W1 integrated,
``DepositionWave.profile``). The deposit stays at rest where G <= F_s(h_d), i.e. h_d <= h_start.
Only the signs of G - F were used: (W2) and (W3) hold for any friction that exceeds gravity
between the deposit and the flow. Edwards, Russell, Johnson & Gray (2019, JFM 875) derive the
same kind of inviscid wave for their law (K = 1, k = 1: h_d = h_* / (1 + beta_*)).

Pure NumPy; the solver is not used here (scripts/deposition_wave.py compares the two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.parameters import ParameterError
from ..core.rheology import ClosureParameters


@dataclass(frozen=True)
class HysteresisLaw:
    """One member's hysteresis law in the solver's friction numbers (S = x0 / (K h0) times mu;
    rheology.ClosureParameters' fields of the same names), and its gravity term G."""

    gravity_term: float  # G = S tan(theta)
    friction_term: float  # S mu_1 (MemberParameters.friction_term)
    friction_increment: float  # S (mu_2 - mu_1)
    static_increment: float  # S (mu_3 - mu_1)
    froude_scale: float  # k = K^(1/2)
    flow_rule_beta: float  # beta
    flow_rule_offset: float  # Gamma
    transition_froude: float  # beta_*
    stop_length: float  # L / h0
    hysteresis_exponent: float  # kappa

    @classmethod
    def from_closure(cls, gravity_term: float, friction_term: float, closure: ClosureParameters,
                     member: int = 0) -> "HysteresisLaw":
        """The law of member ``member`` of a ClosureParameters."""
        names = ("friction_increment", "static_increment", "froude_scale", "flow_rule_beta",
                 "flow_rule_offset", "transition_froude", "stop_length", "hysteresis_exponent")
        return cls(float(gravity_term), float(friction_term),
                   **{n: float(getattr(closure, n)[member]) for n in names})

    def closure(self) -> ClosureParameters:
        """The same law as solver input (one member)."""
        names = ("friction_increment", "static_increment", "froude_scale", "flow_rule_beta",
                 "flow_rule_offset", "transition_froude", "stop_length", "hysteresis_exponent")
        return ClosureParameters(**{n: getattr(self, n) for n in names})

    # ------------------------------------------------------------------ the law (H1-H6)

    def froude(self, h, u):
        """Fr = k |u| / h^(1/2)."""
        return self.froude_scale * np.abs(u) / np.sqrt(np.maximum(h, 1e-30))

    def dynamic(self, h, froude):
        """F_d(h, Fr) = S mu_1 + S (mu_2 - mu_1) / (1 + beta h / (L (Fr + Gamma)))   (H3)."""
        return self.friction_term + self.friction_increment / (
            1.0 + self.flow_rule_beta * h / (self.stop_length * (froude + self.flow_rule_offset)))

    def static(self, h):
        """F_s(h) = S mu_3 + S (mu_2 - mu_1) / (1 + h / L)   (H4)."""
        return (self.friction_term + self.static_increment
                + self.friction_increment / (1.0 + h / self.stop_length))

    def intermediate(self, h, u):
        """The intermediate branch F_s + (Fr / beta_*)^kappa (F_d(h, beta_*) - F_s) as a smooth
        function of (h, u) on Fr > 0, also where another branch applies (for its derivatives
        at Fr = beta_*: :func:`pulled_front_speed`)."""
        ratio = (self.froude(h, u) / self.transition_froude) ** self.hysteresis_exponent
        f_s = self.static(h)
        return f_s + ratio * (self.dynamic(h, self.transition_froude) - f_s)

    def friction(self, h, u):
        """F(h, Fr): dynamic for Fr >= beta_*, intermediate for 0 < Fr < beta_*, static at rest (H5)."""
        h, fr = np.broadcast_arrays(np.asarray(h, dtype=float), self.froude(h, u))
        with np.errstate(divide="ignore"):  # F_d at Fr = 0 with Gamma = 0: a branch not taken
            dynamic = self.dynamic(h, fr)
        return np.where(fr >= self.transition_froude, dynamic, self.intermediate(h, u))

    # ------------------------------------------------------------------ thicknesses

    def steady_depth(self, froude) -> float:
        """The depth of the steady uniform flow at Froude number ``froude`` (>= beta_*):
        G = F_d(h, Fr), i.e. the flow rule Fr = beta h / h_stop - Gamma    (H2)."""
        return (froude + self.flow_rule_offset) / self.flow_rule_beta * self.h_stop

    @property
    def h_stop(self) -> float:
        """G = F_stop(h_stop): L (mu_2 - tan theta) / (tan theta - mu_1)   (H1); inf if G <= S mu_1."""
        excess = self.gravity_term - self.friction_term
        if excess <= 0:
            return np.inf
        return max(self.stop_length * (self.friction_increment - excess) / excess, 0.0)

    @property
    def h_start(self) -> float:
        """G = F_s(h_start): L (mu_2 - mu_1 + mu_3 - tan theta) / (tan theta - mu_3)   (H4)."""
        excess = self.gravity_term - self.friction_term - self.static_increment
        if excess <= 0:
            return np.inf
        return max(self.stop_length * (self.friction_increment - excess) / excess, 0.0)

    @property
    def h_star(self) -> float:
        """h_*: the steady flow at Fr = beta_*, G = F_d(h_*, beta_*) (the point of minimum
        dynamic friction on this slope)."""
        return self.steady_depth(self.transition_froude)


@dataclass(frozen=True)
class DepositionWave:
    """The inviscid deposition wave (module docstring, W1-W3): the flow (h_*, u_*) ahead, the
    deposit h_d at rest behind, the speed c, the mass flux through the wave m = -c h_d."""

    law: HysteresisLaw
    flow_depth: float  # h_*
    flow_velocity: float  # u_*
    deposit_depth: float  # h_d (W3)
    speed: float  # c (W2)

    @property
    def mass_flux(self) -> float:
        """m = h (u - c), the same through the whole wave."""
        return -self.speed * self.deposit_depth

    @property
    def deposit_holds(self) -> bool:
        """The deposit stays at rest: G <= F_s(h_d) (h_d <= h_start)."""
        return bool(self.law.gravity_term <= self.law.static(self.deposit_depth))

    def slope(self, h):
        """h'(h) of (W1) on h_d < h < h_*."""
        h = np.asarray(h, dtype=float)
        law, c, m = self.law, self.speed, self.mass_flux
        u = c + m / h
        return h ** 3 * (law.gravity_term - law.friction(h, u)) / (h ** 3 - m ** 2)

    def profile(self, n: int = 200):
        """The wave's profile: (xi, h, u) at n + 1 depths from h_d to h_*, xi = x - c t measured
        from the deposit's edge (where u = 0): d xi / d h = 1 / h'(h) of (W1) integrated by an
        8-point Gauss-Legendre rule on each of n intervals (the integrand is finite at both
        ends, the sonic head included, and is never evaluated there)."""
        edges = np.linspace(self.deposit_depth, self.flow_depth, n + 1)
        nodes, weights = np.polynomial.legendre.leggauss(8)
        half = 0.5 * np.diff(edges)[:, None]
        h = half * nodes[None, :] + 0.5 * (edges[1:] + edges[:-1])[:, None]
        steps = np.sum(half * weights[None, :] / self.slope(h), axis=1)
        xi = np.concatenate([[0.0], np.cumsum(steps)])
        return xi, edges, self.speed + self.mass_flux / edges

    @property
    def width(self) -> float:
        """xi(h_*) - xi(h_d): the length over which the flow comes to rest."""
        return float(self.profile()[0][-1])


def deposition_wave(law: HysteresisLaw) -> DepositionWave:
    """The deposition wave behind the steady flow at h_* (Fr = beta_*) shut off (W2, W3)."""
    h_star = law.h_star
    if not np.isfinite(h_star) or h_star <= 0:
        raise ParameterError(f"no steady flow at Fr = beta_* on this slope (h_* = {h_star:g}): "
                         "G must exceed S mu_1 and the flow rule give h_* > 0")
    u_star = law.transition_froude * np.sqrt(h_star) / law.froude_scale
    speed = u_star + np.sqrt(h_star)
    return DepositionWave(law, h_star, u_star, h_star * np.sqrt(h_star) / speed, speed)


@dataclass(frozen=True)
class PulledFront:
    """The linear spreading speed of a deceleration into the steady flow ahead of the wave,
    with the viscous term (:func:`pulled_front_speed`): ``speed`` v*, ``decay`` lambda* (the
    leading edge's profile exp(-lambda* (x - v* t))), and the friction's one-sided derivatives
    at the flow (F_u, F_h: the intermediate branch's, which a deceleration feels)."""

    speed: float
    decay: float
    friction_u: float
    friction_h: float

    def window_speed(self, t_start: float, t_end: float) -> float:
        """The slope of a least-squares line through the front's position over [t_start,
        t_end] (times since the front started), for a pulled front's approach x(t) = v* t -
        (3 / (2 lambda*)) ln t (Bramson's correction; the slope of ln t over uniformly spaced
        times of the window, integrated exactly)."""
        t = np.linspace(t_start, t_end, 2001)
        return float(self.speed - 1.5 / self.decay * np.polyfit(t, np.log(t), 1)[0])


def pulled_front_speed(law: HysteresisLaw, viscosity: float,
                       depth_exponent: float = 1.5) -> PulledFront:
    """The speed at which a deceleration spreads into the steady flow (h_*, u_*) at Fr = beta_*
    with the viscous term (nu h^m u_x)_x (m = ``depth_exponent``, Gray & Edwards' 3/2), from
    the linearised equations (theory/linear_stability.py's plug-flow relation, here for a
    profile exp(-lambda (x - v t))): the flow sits at the minimum of the friction, where a
    deceleration raises it (the intermediate branch: F_u < 0), so it is unstable to slowing
    down and the deposition wave is a front pulled into an unstable state. For k = i lambda
    the relation Omega^2 + i a Omega - h k^2 + i h F_h k = 0 (a = F_u + nu h^(m-1) k^2) has real
    roots: a perturbation ~ exp(-lambda x + sigma t) grows at sigma = lambda u_* + S(lambda),

        S = (-a + (a^2 + 4 h lambda^2 - 4 h F_h lambda)^(1/2)) / 2,   a = F_u - nu h^(m-1) lambda^2,

    and moves at v(lambda) = sigma / lambda; the front's speed is the minimum over lambda,
    v* = v(lambda*) (the marginal-stability criterion of pulled fronts, van Saarloos 2003).
    Inviscid, v(lambda) falls to u_* + h_*^(1/2) as lambda -> infinity: (W2), the
    characteristic. With nu > 0, v grows again like nu h^(m-1/2) lambda, so v* exceeds it, by
    about nu^(1/2) for small nu. A pulled front approaches v* slowly, as -3 / (2 lambda* t)
    (:meth:`PulledFront.window_speed`)."""
    if viscosity <= 0:
        raise ParameterError(f"viscosity = {viscosity:g}: the pulled front's speed needs nu > 0 "
                             "(nu = 0: the characteristic u_* + h_*^(1/2), deposition_wave)")
    wave = deposition_wave(law)
    h, u = wave.flow_depth, wave.flow_velocity
    step_u, step_h = 1e-6 * u, 1e-6 * h
    f_u = float(law.intermediate(h, u + step_u) - law.intermediate(h, u - step_u)) / (2 * step_u)
    f_h = float(law.intermediate(h + step_h, u) - law.intermediate(h - step_h, u)) / (2 * step_h)
    if -f_u - np.sqrt(h) * f_h <= 0:
        raise ParameterError("the flow ahead is stable to deceleration (-F_u - h^(1/2) F_h <= 0): "
                             "no pulled front")

    def v(lam):
        a = f_u - viscosity * h ** (depth_exponent - 1.0) * lam ** 2
        return u + (-a + np.sqrt(a * a + 4 * h * lam * lam - 4 * h * f_h * lam)) / (2 * lam)

    # v(lambda) is convex near its minimum: a coarse logarithmic scan, then scipy's bounded
    # minimisation between the scan's neighbours of its smallest value
    from scipy.optimize import minimize_scalar
    lam = np.geomspace(1e-3, 1e6, 4001)
    i = int(np.argmin(v(lam)))
    lo, hi = lam[max(i - 1, 0)], lam[min(i + 1, lam.size - 1)]
    lam_star = float(minimize_scalar(v, bounds=(lo, hi), method="bounded",
                                     options={"xatol": 1e-12 * hi}).x)
    return PulledFront(float(v(lam_star)), lam_star, f_u, f_h)


__all__ = ["HysteresisLaw", "DepositionWave", "deposition_wave", "PulledFront", "pulled_front_speed"]
