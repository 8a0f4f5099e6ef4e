"""The retrogressive failure wave of a static layer (issue 29 item 3(b)): the travelling wave of
the solver's equations, with and without the viscous term, that carries the failure of a
uniform layer at rest upslope into it (Russell, Johnson, Edwards, Viroulet, Rocha & Gray 2019,
JFM 869, study such waves; their paper was not available here, so everything below is derived
for this solver's equations and law and nothing of theirs is quoted).

The solver's equations (core/physics.py, core/kernels/viscosity.py), dimensionless in lock
units, plug flow, x downslope:

    h_t + (h u)_x = 0,
    (h u)_t + (h u^2 + h^2 / 2)_x = h (G - F(h, u) sgn u) + (nu h^(3/2) u_x)_x,

G = S tan(theta), F = S mu(h, Fr) with Fr = k |u| / h^(1/2) (deposition_wave.HysteresisLaw:
law ``hysteresis``, docs/model-notes.md H1-H6), nu in lock units (core/viscosity.py: the
solver's nu, no conversion).

**The travelling wave.** A layer h0 at rest (G <= F_s(h0), i.e. h0 <= h_start) fails at its
downslope end; the failure runs upslope at speed c > 0. With xi = x + c t, h(xi), u(xi), the
static layer upslope (xi -> -inf: h = h0, u = 0) and a flow (h_-, u_-) downslope:

    mass:      h (u + c) = m = c h0                                                    (R1)
    momentum:  m u' + h h' = h (G - F) + w',   w = nu h^(3/2) u'  (the viscous stress)  (R2)

(R2 from c (h u)' + (h u^2 + h^2/2)' with (R1): (h u (u + c))' = m u'). With (R1),
u' = -m h' / h^2, so h' = -h^(1/2) w / (m nu): a plane autonomous system in (h, w). Its rest
points are w = 0 where G = F on the line (R1): the static layer (h0, 0), where F is set-valued,
and, on the moving branch, an intermediate point h_e (velocity-weakening branch, F = G at a
small Fr) and the downslope flow h_- (dynamic branch).

**Which law has a wave.** The downslope far field must be a steady uniform flow, G = F(h_-, u_-)
with u_- > 0. With ``static_dynamic`` (constant dynamic friction below G) moving material
always accelerates: no such state, hence **no travelling wave** (the flow behind the front
keeps accelerating; docs/refailure.md measures it). With ``hysteresis`` the dynamic branch has
the steady flows of the flow rule Fr = beta h / h_stop - Gamma (H2) for Fr >= beta_*, and the
flow h_- is where that rule meets (R1): h_- in (h_*, h0) for c > u_* h_* / (h0 - h_*)
(``flowing_state``). It is a saddle of the (h, w) system: linearised, det = (h^(1/2)/(m nu)) h
dF/dh|_(R1) < 0, since along (R1) the dynamic friction falls as h grows (F_h < 0 and F_u > 0,
u falling with h). A saddle is reached along one trajectory, so c is an eigenvalue.

**The head, kappa > 0.** Where the static layer starts to move u = 0, w = 0 (w is continuous,
and zero in the layer), so the wave leaves (h0, 0) at a finite xi_0. There F(h0, 0+) = F_s(h0)
(the intermediate branch H5 is continuous at rest for kappa > 0) and w' = h0 (F_s(h0) - G) > 0:
the viscous pull of the moving material behind overcomes the static friction's excess, and
u grows as (xi - xi_0)^2: a regular point, one trajectory per c. So c(nu) is where the
trajectory from the head meets the saddle's stable manifold. The shooting (R3)
(``viscous_speed``, ``_shoot``) integrates (R2) forward from the head where the flow is
subcritical (h^3 > m^2) and backward from the saddle where it is supercritical, and matches
w at the sonic depth m^(2/3) (or at the head itself when c >= h0^(1/2) and the whole wave is
supercritical). Each half runs in the direction in which the fast viscous mode (rate
~ |h - m^2/h^2| h^(1/2) / (m nu)) decays; a single forward shot would need c to about
exp(-1/nu): it gave a wrong profile at nu = 10^-3 here. With kappa -> 0 (the literature's 10^-3) the
friction drops from F_s to F_d(h0, beta_*) < G at Fr ~ beta_* (1/2)^(1/kappa): w' < 0 at the
head, no trajectory leaves (h0, 0) at finite xi, and this construction does not apply; the
same holds for ``static_dynamic``, whose friction drops at u = 0+ to a value below G.

**The inviscid wave (nu = 0).** (R2) is h' = h^3 (G - F) / (h^3 - m^2), as for the deposition
wave. Behind the head G - F < 0 (static friction's excess) and h falls only if the flow is
subcritical there, h^3 > m^2; once F < G (past h_e) h keeps falling only if the flow is
supercritical. So the wave passes the sonic point h^3 = m^2 exactly where F = G: the regular
critical point condition

    h_e(c)^3 = (c h0)^2                                                                 (R4)

fixes c_0 (``inviscid_speed``); c_0 < h0^(1/2) (the head is subcritical, slower than the
characteristic u - h^(1/2) of the layer), with a corner at the head and the profile of
``RetrogressiveWave.profile``. As kappa -> 0, h_e -> h0 and c_0 -> h0^(1/2): the static layer's
sound speed, the speed the inviscid retrogressive failure of docs/refailure.md has.

Numbers: scipy's solve_ivp (DOP853, rtol 1e-11) and brentq (scipy is a dependency); the friction is
evaluated by ``_friction``, a scalar copy of HysteresisLaw.friction (tests/test_retrogressive_wave.py
compares them). The solver is not used here (scripts/retrogressive_wave.py compares the two).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.parameters import ParameterError
from .deposition_wave import HysteresisLaw

# Relative tolerance of the shooting's ODE integration; how far in xi it may run (the events,
# w = 0 or h = h_-, end it long before: the wave is a few lock lengths wide at most).
ODE_RTOL = 1e-11
XI_MAX = 1e6
# The backward half starts on the saddle's stable eigenvector this fraction of h0 - h_- above
# h_- (the linearisation's error is O(DELTA^2)).
DELTA = 1e-7
# The profile stops where h - h_- is this fraction of h0 - h_- (it approaches h_- only as
# xi -> +inf), and continues beyond as the saddle's exponential.
PROFILE_TAIL = 1e-3


def _friction(law: HysteresisLaw, h: float, u: float) -> float:
    """F(h, u) of HysteresisLaw.friction for one moving state (u > 0), in plain floats (its
    branch chosen here, not by np.where): the shooting evaluates it some 10^4 times per speed."""
    fr = law.froude_scale * u / math.sqrt(h)
    b = law.transition_froude
    if fr >= b:
        return law.dynamic(h, fr)  # the law's branches are plain arithmetic on floats
    f_s = law.static(h)
    f_meet = law.dynamic(h, b)
    if fr <= 0.0:
        return f_s
    return f_s + (fr / b) ** law.hysteresis_exponent * (f_meet - f_s)


def _bisect(f, lo: float, hi: float, iterations: int = 200) -> float:
    """The root of f between lo and hi (f changes sign), to round-off."""
    f_lo = f(lo)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if (f(mid) > 0) == (f_lo > 0):
            lo, f_lo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def minimum_speed(law: HysteresisLaw, layer_depth: float) -> float:
    """The least c for which (R1) meets a steady flow: c h0 = (c + u_*) h_* at h_- = h_*."""
    h_star = law.h_star
    u_star = law.transition_froude * math.sqrt(h_star) / law.froude_scale
    return u_star * h_star / (layer_depth - h_star)


def flowing_state(law: HysteresisLaw, layer_depth: float, speed: float) -> tuple[float, float]:
    """(h_-, u_-): the steady uniform flow of the dynamic branch (G = F_d, the flow rule H2) on
    the mass line (R1) u = c (h0 / h - 1); h_* < h_- < h0 for c above ``minimum_speed``."""
    h0, c = layer_depth, speed
    if not c > minimum_speed(law, h0):
        raise ParameterError(f"c = {c:g} is at or below the least speed {minimum_speed(law, h0):g} "
                             "whose mass line meets a steady flow")

    def excess(h):  # flow rule's velocity minus the mass line's: increasing in h
        flow_rule = math.sqrt(h) / law.froude_scale * (
            law.flow_rule_beta * h / law.h_stop - law.flow_rule_offset)
        return flow_rule - c * (h0 - h) / h

    h = _bisect(excess, law.h_star, h0)
    return h, c * (h0 - h) / h


def _branch_depth(law: HysteresisLaw, layer_depth: float, speed: float) -> float:
    """The depth on the mass line where Fr = beta_* (Fr falls as h rises towards h0)."""
    h0, c = layer_depth, speed
    return _bisect(lambda h: law.froude_scale * c * (h0 - h) / h ** 1.5 - law.transition_froude,
                   1e-12 * h0, h0)


def intermediate_point(law: HysteresisLaw, layer_depth: float, speed: float) -> float:
    """h_e: where the intermediate (velocity-weakening) branch's friction equals G on the mass
    line (R1), between the branch boundary Fr = beta_* and the layer h0 (where F = F_s > G)."""
    h0, c = layer_depth, speed
    h_b = _branch_depth(law, h0, c)
    return _bisect(lambda h: _friction(law, h, c * (h0 / h - 1.0)) - law.gravity_term, h_b, h0)


def inviscid_speed(law: HysteresisLaw, layer_depth: float) -> float:
    """c_0 of (R4): the sonic point h^3 = (c h0)^2 where F = G (the intermediate point)."""
    h0 = layer_depth
    _check_layer(law, h0)
    return _bisect(lambda c: intermediate_point(law, h0, c) ** 3 - (c * h0) ** 2,
                   minimum_speed(law, h0) * (1 + 1e-9), math.sqrt(h0))


def _check_layer(law: HysteresisLaw, h0: float):
    if not law.gravity_term < law.static(h0):
        raise ParameterError(f"the layer h0 = {h0:g} does not hold at rest: G = {law.gravity_term:g} "
                             f">= F_s(h0) = {float(law.static(h0)):g} (h0 must be below h_start = "
                             f"{law.h_start:g})")
    if not h0 > law.h_star:
        raise ParameterError(f"h0 = {h0:g} must exceed h_* = {law.h_star:g}: no steady flow thinner "
                             "than the layer")


def _system(law: HysteresisLaw, h0: float, nu: float, c: float):
    """(R2) as a plane system in xi: h' = -h^(1/2) w / (m nu), w' = h' (h - m^2/h^2) - h (G - F)."""
    m, G = c * h0, law.gravity_term

    def rhs(xi, y):
        h = max(y[0], 1e-6 * h0)  # a trial stage beyond an end (the events end the run there)
        dh = -math.sqrt(h) * y[1] / (m * nu)
        return [dh, dh * (h - m * m / (h * h)) - h * (G - _friction(law, h, m / h - c))]
    return rhs


def _event(function, direction):
    function.terminal, function.direction = True, direction
    return function


@dataclass(frozen=True)
class _Shot:
    """The two halves of one shooting at speed c (``_shoot``): ``miss`` (signed, continuous
    through the wave's c), the forward run from the head and the backward run from the flow's
    saddle (solve_ivp results; forward None where the match is the head itself), the match
    depth, and ``reached``: both halves reached it."""

    miss: float
    forward: object
    backward: object
    match_depth: float
    reached: bool


def _saddle_start(law: HysteresisLaw, h0: float, nu: float, c: float, h_minus: float):
    """A point on the stable manifold of the flow (h_-, 0), a distance DELTA of h0 - h_- above
    it, from the linearised system: eigenvalue lambda < 0 of lambda^2 + a b lambda + a h F_L = 0,
    eigenvector dw = -lambda dh / a (a = h^(1/2) / (m nu), b = h - m^2 / h^2, F_L = dF/dh on the
    mass line (R1), < 0 on the dynamic branch)."""
    m = c * h0
    step = 1e-6 * h_minus
    f_l = (_friction(law, h_minus + step, m / (h_minus + step) - c)
           - _friction(law, h_minus - step, m / (h_minus - step) - c)) / (2 * step)
    a = math.sqrt(h_minus) / (m * nu)
    b = h_minus - m * m / h_minus ** 2
    lam = 0.5 * (-a * b - math.sqrt((a * b) ** 2 - 4.0 * a * h_minus * f_l))
    dh = DELTA * (h0 - h_minus)
    return [h_minus + dh, -lam * dh / a], lam


def _shoot(law: HysteresisLaw, h0: float, nu: float, c: float, dense: bool = False) -> _Shot:
    """Shooting from both ends, matched at the sonic depth h_s = m^(2/3) (or at the head when
    the whole wave is supercritical, c >= h0^(1/2)): forward from the head where the flow is
    subcritical, backward from the saddle where it is supercritical. Each direction is the one
    in which the fast viscous mode (rate ~ |b| / (m nu)) decays, so neither half needs c to
    exp(-1/nu) (a single forward shot does: it fails below nu ~ 0.03 in float64).
    miss = (w_forward - w_backward) / (G h0) at h_s; a half that stops (w = 0) short of h_s
    counts as w = 0 there; with the head as match, miss = (h0 - h_turn) / (h0 - h_-) if the
    backward run turns (w = 0) below h0, else -w(h0) / (G h0) (the limit of the sonic match as
    h_s -> h0). Both are negative below the wave's c and positive just above it."""
    from scipy.integrate import solve_ivp  # scipy: a dependency; imported where it is used

    m, G = c * h0, law.gravity_term
    h_minus, _ = flowing_state(law, h0, c)
    span = h0 - h_minus
    rhs = _system(law, h0, nu, c)
    h_match = min(m ** (2.0 / 3.0), h0)
    options = dict(method="DOP853", rtol=ODE_RTOL, atol=[1e-14 * h0, 1e-14 * G * h0], dense_output=dense)
    stops = _event(lambda xi, y: y[1], 0)
    at_match = _event(lambda xi, y: y[0] - h_match, 0)
    start, _ = _saddle_start(law, h0, nu, c, h_minus)
    backward = solve_ivp(rhs, (0.0, -XI_MAX), start, events=(stops, at_match), **options)
    if backward.status == -1:
        raise RuntimeError(f"(R2) backward failed at c = {c!r}: {backward.message}")
    back_turned = backward.t_events[0].size > 0
    if h_match >= h0:  # the head is supercritical: match at the head itself
        # "reached": the backward run meets the head (to within 1e-7 in either measure)
        if back_turned:
            miss = (h0 - backward.y_events[0][0][0]) / span
        else:
            miss = -backward.y_events[1][0][1] / (G * h0)
        return _Shot(miss, None, backward, h0, abs(miss) < 1e-7)
    w_back = 0.0 if back_turned else backward.y_events[1][0][1]
    forward = solve_ivp(rhs, (0.0, XI_MAX), [h0, 0.0], events=(_event(lambda xi, y: y[1], -1), at_match),
                        **options)
    if forward.status == -1:
        raise RuntimeError(f"(R2) forward failed at c = {c!r}: {forward.message}")
    fwd_stopped = forward.t_events[0].size > 0
    w_fwd = 0.0 if fwd_stopped else forward.y_events[1][0][1]
    return _Shot((w_fwd - w_back) / (G * h0), forward, backward, h_match,
                 not (back_turned or fwd_stopped))


def viscous_speed(law: HysteresisLaw, layer_depth: float, viscosity: float) -> float:
    """c(nu): the speed whose two halves of (R2) (``_shoot``) meet, by a scan for a sign change
    of the miss and brentq."""
    from scipy.optimize import brentq

    h0, nu = layer_depth, viscosity
    _check_layer(law, h0)
    if not nu > 0:
        raise ParameterError(f"viscosity = {nu:g} must be > 0 (nu = 0: inviscid_speed)")
    if not _friction(law, h0, 0.0) > law.gravity_term:
        raise ParameterError("the static friction at rest must exceed G")
    # the first sign change - to + above c_0 (c(nu) > c_0 in every case computed; further up
    # the miss changes sign again where both halves no longer reach, which is no wave)
    c_start = max(minimum_speed(law, h0) * 1.001, inviscid_speed(law, h0) * (1 - 1e-3))
    speeds = c_start + 2e-3 * (1.2 ** np.arange(40) - 1.0)
    previous = _shoot(law, h0, nu, speeds[0]).miss
    if previous > 0:
        raise ParameterError(f"the miss is positive at c = {speeds[0]:g}: no bracket above c_0")
    for k in range(1, speeds.size):
        miss = _shoot(law, h0, nu, speeds[k]).miss
        if miss > 0:
            c = float(brentq(lambda v: _shoot(law, h0, nu, v).miss, speeds[k - 1], speeds[k],
                             xtol=1e-14, rtol=1e-13))
            shot = _shoot(law, h0, nu, c)
            if not shot.reached or abs(shot.miss) > 1e-8:
                raise RuntimeError(f"the shooting's sign change at c = {c!r} is not a wave "
                                   f"(miss {shot.miss:g}, both halves reached: {shot.reached})")
            return c
    raise ParameterError(f"no wave: the miss keeps its sign for c in [{speeds[0]:g}, {speeds[-1]:g}] "
                         "(kappa too small? module docstring)")


@dataclass(frozen=True)
class RetrogressiveWave:
    """The retrogressive failure wave: the layer h0 at rest upslope, the flow (h_-, u_-)
    downslope, speed c (upslope), nu (0: inviscid), the mass flux m = c h0 (R1)."""

    law: HysteresisLaw
    layer_depth: float  # h0
    viscosity: float  # nu
    speed: float  # c
    flow_depth: float  # h_-
    flow_velocity: float  # u_-

    @property
    def mass_flux(self) -> float:
        return self.speed * self.layer_depth

    def velocity(self, h):
        """u on the mass line (R1)."""
        return self.mass_flux / np.asarray(h, dtype=float) - self.speed

    def profile(self, n: int = 400):
        """(xi, h, u, w) from the head (xi = 0, h = h0, u = 0) to where h - h_- is PROFILE_TAIL
        of h0 - h_-; w = nu h^(3/2) u' (0 when inviscid). Viscous: the two halves of the shooting (R3)
        read at n + 1 depths; inviscid: d xi / dh = (h^3 - m^2) / (h^3 (G - F)) by an
        8-point Gauss-Legendre rule on n intervals, split at the sonic point (the integrand is
        finite there and is never evaluated at it)."""
        h_end = self.flow_depth + PROFILE_TAIL * (self.layer_depth - self.flow_depth)
        if self.viscosity > 0:
            return self._viscous_profile(h_end, n)
        return self._inviscid_profile(h_end, n)

    def _inviscid_profile(self, h_end: float, n: int):
        law, m, h0 = self.law, self.mass_flux, self.layer_depth
        h_sonic = m ** (2.0 / 3.0)
        n_head = max(n // 4, 1)
        # graded towards h_-, where the integrand grows as 1 / (h - h_-)
        tail = self.flow_depth + (h_sonic - self.flow_depth) * np.geomspace(
            1.0, (h_end - self.flow_depth) / (h_sonic - self.flow_depth), n - n_head + 1)
        edges = np.concatenate([np.linspace(h0, h_sonic, n_head + 1), tail[1:]])
        nodes, weights = np.polynomial.legendre.leggauss(8)
        half = 0.5 * np.diff(edges)[:, None]
        h = half * nodes[None, :] + 0.5 * (edges[1:] + edges[:-1])[:, None]
        u = m / h - self.speed
        friction = np.vectorize(lambda hh, uu: _friction(law, hh, uu))(h, u)
        dxi_dh = (h ** 3 - m ** 2) / (h ** 3 * (law.gravity_term - friction))
        xi = np.concatenate([[0.0], np.cumsum(np.sum(half * weights[None, :] * dxi_dh, axis=1))])
        return xi, edges, m / edges - self.speed, np.zeros_like(edges)

    def _viscous_profile(self, h_end: float, n: int):
        """(R2) from the head at n + 1 depths, equally spaced from h0 to h_end, read off the
        two halves' dense outputs (xi where the depth is each, by bisection), the backward half
        shifted to meet the forward one at the match depth."""
        shot = _shoot(self.law, self.layer_depth, self.viscosity, self.speed, dense=True)
        back = shot.backward
        xi_back_match = back.t[-1]  # where its first event (the match, or w = 0 at it) ended it
        if shot.forward is None:  # matched at the head: xi = 0 there
            halves = []
            shift = -xi_back_match
        else:
            fwd = shot.forward
            xi_fwd_match = fwd.t_events[1][0]
            halves = [(fwd.sol, 0.0, xi_fwd_match)]
            shift = xi_fwd_match - xi_back_match
        halves.append((back.sol, back.t[-1], back.t[0]))  # xi rising from the match
        if back.sol(back.t[0])[0] > h_end:
            raise RuntimeError("the saddle's start is above h_end (DELTA too large)")
        h = np.linspace(self.layer_depth, h_end, n + 1)
        xi, w = np.zeros_like(h), np.zeros_like(h)
        for j in range(1, n + 1):
            for k, (sol, lo, hi) in enumerate(halves):
                shift_k = 0.0 if (k == 0 and len(halves) == 2) else shift
                if sol(hi)[0] <= h[j] or k == len(halves) - 1:
                    x = _bisect(lambda v: sol(v)[0] - h[j], lo, hi)
                    xi[j], w[j] = x + shift_k, sol(x)[1]
                    break
        return xi, h, self.mass_flux / h - self.speed, w

    def depth_at(self, xi, n: int = 800):
        """h(xi) (xi from the head): h0 upslope of the head, the profile, and beyond it the
        saddle's exponential approach to h_- fitted to the profile's last part."""
        xs, hs, _, _ = self.profile(n)
        xi = np.asarray(xi, dtype=float)
        out = np.interp(xi, xs, hs)
        # the tail: log(h - h_-) linear in xi near the end of the profile
        k = max(len(xs) // 20, 2)
        slope = np.polyfit(xs[-k:], np.log(hs[-k:] - self.flow_depth), 1)[0]
        beyond = xi > xs[-1]
        out[beyond] = self.flow_depth + (hs[-1] - self.flow_depth) * np.exp(slope * (xi[beyond] - xs[-1]))
        out[xi < 0] = self.layer_depth
        return out


def retrogressive_wave(law: HysteresisLaw, layer_depth: float = 1.0,
                       viscosity: float = 0.0) -> RetrogressiveWave:
    """The wave of the module docstring: inviscid (R4) for nu = 0, else the shooting of (R3)."""
    h0 = float(layer_depth)
    c = inviscid_speed(law, h0) if viscosity == 0 else viscous_speed(law, h0, float(viscosity))
    h_minus, u_minus = flowing_state(law, h0, c)
    return RetrogressiveWave(law, h0, float(viscosity), float(c), h_minus, u_minus)


__all__ = ["RetrogressiveWave", "retrogressive_wave", "flowing_state", "intermediate_point",
           "inviscid_speed", "viscous_speed", "minimum_speed"]
