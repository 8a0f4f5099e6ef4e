"""The dry tip of issue 24's front profile: what makes it first order, and what fixes it.

    python scripts/dry_tip_study.py [--quick] [--tips 0,18] [--skip ritter,slump,runout,cost,kernels,rest]

A NumPy study, outside the package: the scheme of slumpwarp.bench.numpy_baseline (the
kernels' scheme, bitwise; checked at the start for the baseline treatment) with the
reconstruction at the wet/dry tip and the start of the release swappable (``Tip``). For each
treatment: the frictionless Ritter dam break at t = 0.25 on 50-400 cells per lock against the
exact cell averages (max and L1 error, observed orders, front position, the tip's velocity),
the frictional slump (eps = 0.5) at t = 0.25 against a converged run, runouts at 20 and 40
cells per lock against 160, the refined start's accuracy against its cost, and the checks:
h >= 0, mass to round-off, a wedge inside the Coulomb bound exactly at rest. Prints the
markdown tables of docs/numerics.md's section "The dry tip" (about 12 min on one core).

Nothing here is called by the package or its tests.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from slumpwarp.bench import numpy_baseline as nb
from slumpwarp.bench.numpy_baseline import (_friction, _ghosted, _hll, _limited_slope,
                                            _pressure_seen, _velocity, _wet_face, _with_ghosts)
from slumpwarp.core.results import mass_quantile_position

THETA = nb.DEFAULT_LIMITER_THETA
H_DRY = 1e-10
CFL = 0.45


@dataclass(frozen=True)
class Tip:
    """A treatment of the reconstruction (the HLL faces only: rest_flux and resting_face_flux
    faces are untouched, so rest is what it is in the baseline).

    variables: what MUSCL reconstructs: "hu" (h and u, q = h u at faces: the baseline),
      "hq" (h and q, u = q / h at faces; ``desingularise``: Kurganov & Petrova 2007's
      u = sqrt(2) h q / sqrt(h^4 + max(h^4, (k dx)^4)) at faces and cells),
      "cu" (c = sqrt(h) and u, h = c^2 at faces: in the Ritter fan and near a Coulomb front c
      and u are linear in x, so a linear reconstruction holds them exactly).
    tip: the slopes in the last wet cell before a dry one: "limited" (the dry cell's values,
      u = 0 and h = 0, enter the limiter: the velocity slope is 0, an extremum), "one_sided"
      (both variables' slopes from the wet side only; the depth (or c) face clipped at 0),
      "one_sided_u" (the velocity's only), "flat" (slope 0 in both: first order at the tip).
    h_dry: the dry depth (Numerics.dry_depth): below it a cell's velocity is 0.
    bounded: with "hq", each face velocity q / h clipped to the range of the cell's and its wet
      neighbours' velocities (the face speeds then stay below the CFL speed: h >= 0).
    draining: Bollermann, Chen, Kurganov & Noelle (2013)'s draining time step: a cell's
      outgoing mass fluxes act only for the time the cell takes to empty.
    start: how the lock's release is begun: "lock" (the lock at rest, stepped from t = 0: the
      baseline), "exact" (the exact dam break at t0 = start_cells * dx: Ritter's fan in the
      frame decelerated by the friction, u clipped at 0, averaged onto the cells), "refined"
      (the lock stepped to t0 on a grid ``refine`` times finer, then averaged onto the cells).
    """

    name: str
    variables: Literal["hu", "hq", "cu"] = "hu"
    tip: Literal["limited", "one_sided", "one_sided_u", "flat"] = "limited"
    desingularise: float | None = None
    bounded: bool = False
    draining: bool = False
    h_dry: float = H_DRY
    start: Literal["lock", "exact", "refined"] = "lock"
    start_cells: float = 10.0
    refine: int = 8


BASELINE = Tip("baseline (h, u; limited at the tip)")
TIPS = (
    BASELINE,
    Tip("h, u; u one-sided at the tip", tip="one_sided_u"),
    Tip("h, u; one-sided at the tip", tip="one_sided"),
    Tip("h, u; flat tip cell", tip="flat"),
    Tip("h, q", variables="hq"),
    Tip("h, q; KP07 desingularised (dx)", variables="hq", desingularise=1.0),
    Tip("h, q; KP07 desingularised (dx / 10)", variables="hq", desingularise=0.1),
    Tip("h, q; face velocity bounded", variables="hq", bounded=True),
    Tip("h, u; h_dry = 1e-6", h_dry=1e-6),
    Tip("h, u; h_dry = 1e-4", h_dry=1e-4),
    Tip("h, u; draining time step", draining=True),
    Tip("sqrt(h), u", variables="cu"),
    Tip("sqrt(h), u; u one-sided at the tip", variables="cu", tip="one_sided_u"),
    Tip("sqrt(h), u; one-sided at the tip", variables="cu", tip="one_sided"),
    Tip("baseline; exact start at t0 = 5 dx", start="exact", start_cells=5),
    Tip("baseline; exact start at t0 = 10 dx", start="exact", start_cells=10),
    Tip("baseline; 4x refined start to t0 = 10 dx", start="refined", refine=4),
    Tip("baseline; 8x refined start to t0 = 5 dx", start="refined", start_cells=5),
    Tip("baseline; 8x refined start to t0 = 10 dx", start="refined", refine=8),
    Tip("baseline; 16x refined start to t0 = 10 dx", start="refined", refine=16),
    Tip("h, q bounded; 8x refined start to t0 = 10 dx", variables="hq", bounded=True,
        start="refined"),
    Tip("sqrt(h), u; 8x refined start to t0 = 10 dx", variables="cu", start="refined"),
)


# --------------------------------------------------------------------------- the scheme


def _slopes(v, theta, last_wet, first_dry, tip, h_like):
    """Limited slopes of ghosted cell values v at cells 1 .. n+2 (those that have both
    neighbours), with the tip treatment at the last wet cell before a dry one."""
    a = v[:, 1:-1] - v[:, :-2]
    b = v[:, 2:] - v[:, 1:-1]
    s = _limited_slope(a, b, theta)
    if tip == "limited":
        return s
    tip_cell = last_wet[:, 1:-1] & first_dry[:, 2:]
    if tip == "flat":
        return np.where(tip_cell, 0.0, s)
    if tip == "one_sided_u" and h_like:
        return s
    one = a  # the wet side's difference
    if h_like:  # the face toward the dry cell, v + s/2, not below 0
        one = np.maximum(one, -2.0 * v[:, 1:-1])
    return np.where(tip_cell, one, s)


def interface_fluxes(h, q, crossed, depth_before, h_dry, tip: Tip, dx, theta=THETA):
    """numpy_baseline.interface_fluxes with the reconstruction of ``tip``; the same bits
    for BASELINE."""
    h_g, q_g = _with_ghosts(h, q, h_dry)
    crossed_g = _ghosted(crossed, True)
    before_g = _ghosted(depth_before, 0)
    u_g = _velocity(h_g, q_g, h_dry)
    half = h.dtype.type(0.5)
    zero = h.dtype.type(0)
    n = h.shape[1]
    hb, hc = h_g[:, 1:n + 2], h_g[:, 2:n + 3]
    ub, uc = u_g[:, 1:n + 2], u_g[:, 2:n + 3]
    qb, qc = q_g[:, 1:n + 2], q_g[:, 2:n + 3]
    wet = h_g > h_dry
    last_wet = wet & ~np.concatenate([wet[:, 1:], wet[:, -1:]], axis=1)
    first_dry = ~wet
    if tip.variables == "hq" and tip.desingularise is not None:
        u_g = _desingularised(h_g, q_g, tip.desingularise * dx)
        q_g_rec = h_g * u_g
    else:
        q_g_rec = q_g
    depth = np.sqrt(np.maximum(h_g, 0)) if tip.variables == "cu" else h_g
    second = q_g_rec if tip.variables == "hq" else u_g
    s_d = _slopes(depth, theta, last_wet, first_dry, tip.tip, True)  # cells 1 .. n+2
    s_v = _slopes(second, theta, last_wet, first_dry, tip.tip, False)
    # interface i: left face of ghosted cell i+2 (slope index i+1), right face of cell i+1 (i)
    d_l = depth[:, 1:n + 2] + half * s_d[:, 0:n + 1]
    d_r = depth[:, 2:n + 3] - half * s_d[:, 1:n + 2]
    v_l = second[:, 1:n + 2] + half * s_v[:, 0:n + 1]
    v_r = second[:, 2:n + 3] - half * s_v[:, 1:n + 2]
    if tip.variables == "cu":
        d_l, d_r = np.maximum(d_l, 0) ** 2, np.maximum(d_r, 0) ** 2
    if tip.variables == "hq":
        v_l = _face_velocity(d_l, v_l, h_dry, tip, dx)
        v_r = _face_velocity(d_r, v_r, h_dry, tip, dx)
        if tip.bounded:
            lo, hi = _wet_range(u_g, wet)
            v_l = np.clip(v_l, lo[:, 0:n + 1], hi[:, 0:n + 1])
            v_r = np.clip(v_r, lo[:, 1:n + 2], hi[:, 1:n + 2])
    hl, ul = _wet_face(hb, ub, d_l, v_l, h_dry)
    hr, ur = _wet_face(hc, uc, d_r, v_r, h_dry)
    fm, fq = _hll(hl, ul, hr, ur, h_dry)
    h_mean = half * (hb + hc)
    seen_b, seen_c = _pressure_seen(h_mean, hb), _pressure_seen(h_mean, hc)
    rest = (qb == 0) & (qc == 0)
    b_rests = (qb == 0) & (hb > h_dry)
    c_rests = (qc == 0) & (hc > h_dry)
    mixed = ~rest & (b_rests | c_rests)
    fm_mixed = np.where(b_rests, np.where(uc < 0, hc * uc, zero), np.where(ub > 0, hb * ub, zero))
    advected = fm_mixed * np.where(b_rests, uc, ub)
    mixed_b = np.where(b_rests & ~crossed_g[:, 2:n + 3],
                       _pressure_seen(half * (hb + before_g[:, 2:n + 3]), hb), seen_b)
    mixed_c = np.where(c_rests & ~crossed_g[:, 1:n + 2],
                       _pressure_seen(half * (before_g[:, 1:n + 2] + hc), hc), seen_c)
    fm = np.where(rest, zero, np.where(mixed, fm_mixed, fm))
    fq_b = np.where(rest, seen_b, np.where(mixed, advected + mixed_b, fq))
    fq_c = np.where(rest, seen_c, np.where(mixed, advected + mixed_c, fq))
    fm[:, 0] = zero  # no mass through the back wall
    return fm, fq_b, fq_c


def _wet_range(u, wet):
    """(min, max) of the velocity over each ghosted cell 1 .. n+2 and its wet neighbours."""
    big = np.inf
    lo = np.minimum.reduce([np.where(wet[:, k:k + u.shape[1] - 2], u[:, k:k + u.shape[1] - 2], big)
                            for k in range(3)])
    hi = np.maximum.reduce([np.where(wet[:, k:k + u.shape[1] - 2], u[:, k:k + u.shape[1] - 2], -big)
                            for k in range(3)])
    centre = u[:, 1:-1]
    return np.minimum(lo, centre), np.maximum(hi, centre)


def _desingularised(h, q, length):
    """Kurganov & Petrova (2007): u = sqrt(2) h q / sqrt(h^4 + max(h^4, eps)), eps = length^4."""
    h4 = h ** 4
    den = np.sqrt(h4 + np.maximum(h4, length ** 4))
    return np.where(den > 0, np.sqrt(2.0) * h * q / np.where(den > 0, den, 1.0), 0.0)


def _face_velocity(h_face, q_face, h_dry, tip, dx):
    if tip.desingularise is not None:
        return _desingularised(h_face, q_face, tip.desingularise * dx)
    return _velocity(h_face, q_face, h_dry)


def _drained(h, fm, ratio):
    """Bollermann et al. (2013): each face's mass flux scaled by the draining-time fraction of
    its upwind cell, min(1, h / (ratio * outflow))."""
    out = np.maximum(fm[:, 1:], 0) + np.maximum(-fm[:, :-1], 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(ratio * out > h, h / (ratio * out), 1.0)
    frac_g = np.concatenate([frac[:, :1], frac, frac[:, -1:]], axis=1)
    up = np.where(fm >= 0, frac_g[:, :-1], frac_g[:, 1:])
    return up


def heun_step(h, q, motion, t, G, F, dx, tip: Tip, h_dry=H_DRY, cfl=CFL, theta=THETA):
    """numpy_baseline.heun_step with interface_fluxes of ``tip``."""
    moving_since, start_depth = motion
    half = h.dtype.type(0.5)
    speed = nb.cell_speeds(h, q, h_dry)
    dt64 = cfl * dx / speed.max(axis=1).astype(np.float64)
    t_end = t + dt64
    crossing, depth_before = nb.disturbances(h, q, speed, moving_since, start_depth, dx)
    crossed = crossing <= t_end[:, None]
    dt = dt64.astype(h.dtype)[:, None]
    ratio = dt / dx

    def fluxes(hs, qs):
        fm, fq_b, fq_c = interface_fluxes(hs, qs, crossed, depth_before, h_dry, tip, dx, theta)
        if tip.draining:
            scale = _drained(hs, fm, ratio)
            fm, fq_b, fq_c = fm * scale, fq_b * scale, fq_c * scale
        return fm, fq_b, fq_c

    fm, fq_b, fq_c = fluxes(h, q)
    h1 = h - ratio * (fm[:, 1:] - fm[:, :-1])
    drive0 = -ratio * (fq_b[:, 1:] - fq_c[:, :-1]) + dt * G * h
    q1 = _friction(q + drive0, dt * F * h)
    held = (q == 0) & (h > h_dry)
    q1 = np.where((h1 <= h_dry) | held, 0, q1)
    fm, fq_b, fq_c = fluxes(h1, q1)
    h_new = half * (h + h1 - ratio * (fm[:, 1:] - fm[:, :-1]))
    drive1 = -ratio * (fq_b[:, 1:] - fq_c[:, :-1]) + dt * G * h1
    q_new = _friction(q + half * (drive0 + drive1), dt * F * (half * (h + h1)))
    q_new = np.where(h_new <= h_dry, 0, q_new)
    motion = nb.motion_start_after(h, q, q_new, moving_since, start_depth, crossing, t, t_end)
    return h_new, q_new, motion, dt64


@dataclass
class Run:
    """One member from the lock (h = 1 on [0, 1], at rest) or a given state, stepped on the
    cells up to 3 beyond the last wet one (the rest are dry and receive nothing in a step:
    the same bits as the whole chute)."""

    tip: Tip
    cells_per_lock: int
    gravity: float
    friction: float
    length: float
    h: np.ndarray = None
    q: np.ndarray = None
    t: float = 0.0
    steps: int = 0
    min_h: float = 0.0

    def __post_init__(self):
        n = int(round(self.length * self.cells_per_lock))
        self.dx = 1.0 / self.cells_per_lock
        if self.h is None and self.tip.start == "lock":
            self.h = np.zeros((1, n))
            self.h[0, :self.cells_per_lock] = 1.0
        elif self.h is None:
            self.t = self.tip.start_cells * self.dx
            self.h, self.q = self.started(n)
        self.q = np.zeros_like(self.h) if self.q is None else self.q
        if self.tip.start == "refined" and self.t == 0.0 and self.moves_at_once():
            self.t = self.tip.start_cells * self.dx
            self.h, self.q = self.started(n, self.h, self.q)
        self.motion = nb.initial_motion(self.h, self.q)
        self.mass0 = self.h.sum()  # from the start on (an exact start: its quadrature)

    def started(self, n, h=None, q=None):
        """(h, q) at t0 = self.t (Tip.start) of the lock's release, or of a given state (h, q)
        (refined start only: prolonged with the scheme's limited slopes, which keeps the lock
        exact and h >= 0)."""
        if self.tip.start == "exact":
            return dam_break_cells(n, self.dx, self.t, self.friction - self.gravity)
        r = self.tip.refine
        given = {} if h is None else dict(h=prolonged(h, r), q=prolonged(q, r))
        fine = Run(replace(self.tip, start="lock"), r * self.cells_per_lock, self.gravity,
                   self.friction, n / self.cells_per_lock, **given).until(self.t)
        self.start_steps = fine.steps  # on r times the cells of [0, 1 + 2 t0 + 4 dx] (h <= 1)
        return fine.h.reshape(1, n, r).mean(axis=2), fine.q.reshape(1, n, r).mean(axis=2)

    def moves_at_once(self):
        """Whether one coarse step from the given state changes it: a state that friction holds
        (an exact discrete steady state) is not started on the finer grid, so it stays at rest
        bit for bit."""
        trial = Run(replace(self.tip, start="lock"), self.cells_per_lock, self.gravity,
                    self.friction, self.length, h=self.h.copy(), q=self.q.copy())
        trial.step()
        return not (np.array_equal(trial.h, self.h) and np.array_equal(trial.q, self.q))

    def window(self):
        wet = np.flatnonzero(self.h[0] > 0)
        return self.h.shape[1] if wet.size == 0 else min(self.h.shape[1], wet[-1] + 4)

    def step(self, t_stop=None):
        m = self.window()
        h, q = self.h[:, :m], self.q[:, :m]
        motion = tuple(a[:, :m] for a in self.motion)
        G = np.full((1, 1), self.gravity)
        F = np.full((1, 1), self.friction)
        cfl = CFL
        if t_stop is not None:  # a last, shorter step lands on t_stop
            speed = nb.cell_speeds(h, q, self.tip.h_dry).max()
            cfl = min(CFL, (t_stop - self.t) * speed / self.dx)
        h_new, q_new, motion, dt = heun_step(h, q, motion, np.array([self.t]), G, F, self.dx,
                                             self.tip, h_dry=self.tip.h_dry, cfl=cfl)
        self.h[:, :m], self.q[:, :m] = h_new, q_new
        for full, part in zip(self.motion, motion):
            full[:, :m] = part
        self.t += float(dt[0])
        self.steps += 1
        self.min_h = min(self.min_h, float(h_new.min()))

    def until(self, t_end):
        while self.t < t_end * (1 - 1e-14):
            self.step(t_end)
        return self

    def to_rest(self, t_max=1e4):
        self.step()
        while np.any(self.q != 0) and self.t < t_max:
            self.step()
        return self

    @property
    def mass_error(self):
        return abs(self.h.sum() - self.mass0) / self.mass0


def prolonged(a, r, theta=THETA):
    """Cell values a (1, n) on r sub-cells each: a_i + s_i ((j + 1/2) / r - 1/2), s_i the
    generalized-minmod slope; at the wall the one-sided difference (the wall ghost's linear
    extrapolation) within +-2 a_0, at the chute end 0; conservative, and >= 0 where a >= 0."""
    d = np.diff(a, axis=1)
    s = np.zeros_like(a)
    s[:, 1:-1] = _limited_slope(d[:, :-1], d[:, 1:], theta)
    s[:, 0] = np.clip(d[:, 0], -2 * np.abs(a[:, 0]), 2 * np.abs(a[:, 0]))
    offsets = (np.arange(r) + 0.5) / r - 0.5
    return (a[:, :, None] + s[:, :, None] * offsets[None, None, :]).reshape(1, -1)


def check_baseline_bits(n_steps=200):
    """The study's scheme with BASELINE is numpy_baseline's, bit for bit (the slump, eps = 0.5,
    20 cells per lock, windowed against the whole chute)."""
    run = Run(BASELINE, 20, 0.0, 0.125, 4.0)
    h = run.h.copy()
    q = np.zeros_like(h)
    G, F = np.zeros((1, 1)), np.full((1, 1), 0.125)
    motion = nb.initial_motion(h, q)
    t = np.zeros(1)
    for _ in range(n_steps):
        run.step()
        h, q, motion, dt = nb.heun_step(h, q, motion, t, G, F, 0.05, CFL, H_DRY)
        t = t + dt
    assert np.array_equal(run.h, h) and np.array_equal(run.q, q) and run.t == t[0]


# --------------------------------------------------------------------------- exact solutions


def ritter_cell_averages(n_cells, dx, t, x_dam=1.0):
    """Cell averages of the exact Ritter depth (h0 = 1, dam at x_dam, wall not yet reached)."""

    def H(x):  # antiderivative of h
        xi = np.clip(x - x_dam, -t, 2 * t)
        fan = -(2 * t - xi) ** 3 / (27 * t * t)
        reservoir = np.minimum(x - x_dam, -t)  # h = 1 behind the fan's head
        return reservoir + fan

    edges = np.arange(n_cells + 1) * dx
    return np.diff(H(edges)) / dx


def dam_break_cells(n, dx, t, decel, sub=64):
    """(h, q) cell averages of the lock's dam break at t before the fan reaches the wall: Ritter's
    solution in the frame decelerated by ``decel`` = F - G (x' = x + decel t^2 / 2, u = u' -
    decel t), the velocity clipped at 0 (friction holds what would move backwards: a region
    of O(decel t) at the fan's head, inside one cell for t = O(dx))."""
    x = (np.arange(n * sub) + 0.5) * dx / sub
    xi = np.clip((x + 0.5 * decel * t * t - 1.0) / t, -1.0, 2.0)
    h = np.where(xi >= 2.0, 0.0, ((2.0 - xi) / 3.0) ** 2)
    u = np.where((xi > -1.0) & (xi < 2.0), np.maximum(2.0 / 3.0 * (1.0 + xi) - decel * t, 0.0), 0.0)
    return (h.reshape(n, sub).mean(axis=1)[None, :], (h * u).reshape(n, sub).mean(axis=1)[None, :])


def ritter_velocity(x, t, x_dam=1.0):
    xi = (x - x_dam) / t
    return np.where((xi > -1) & (xi < 2), 2.0 / 3.0 * (1 + xi), 0.0)


def front_of(h, dx, threshold):
    """Far edge of the last cell deeper than threshold."""
    deep = np.flatnonzero(h > threshold)
    return (deep[-1] + 1) * dx if deep.size else 0.0


def order(e1, e2):
    return float(np.log2(e1 / e2)) if e1 > 0 and e2 > 0 else float("nan")


# --------------------------------------------------------------------------- studies


def ritter(tip, grids, t=0.25):
    rows = []
    for n in grids:
        run = Run(tip, n, 0.0, 0.0, 2.0).until(t)
        dx = run.dx
        exact = ritter_cell_averages(run.h.shape[1], dx, t)
        err = run.h[0] - exact
        x = (np.arange(run.h.shape[1]) + 0.5) * dx
        front_exact_1e3 = 1 + 2 * t - 3 * t * np.sqrt(1e-3)  # h = ((x_f - x) / 3t)^2 = 1e-3
        rows.append(dict(n=n, max=float(np.abs(err).max()), at=float(x[np.argmax(np.abs(err))]),
                         max_front=float(np.abs(err[x >= 1.0]).max()),
                         l1=float(np.abs(err).sum() * dx),
                         front_1e3=front_of(run.h[0], dx, 1e-3) - front_exact_1e3,
                         front_1e6=front_of(run.h[0], dx, 1e-6) - (1 + 2 * t),
                         mass=run.mass_error, min_h=run.min_h, run=run))
    return rows


def self_similar_errors(tip=BASELINE):
    """Ritter's problem has no length scale before the fan reaches the wall: the run on n
    cells/lock at t is the run on 2n at t/2, stretched (the CFL step scales with dx), so the
    error depends on dx / t alone: (n, t, max error, max error over x >= 1)."""
    out = []
    for n, t in ((25, 1.0), (50, 0.5), (100, 0.25), (200, 0.125)):
        run = Run(tip, n, 0.0, 0.0, 3.5).until(t)
        exact = ritter_cell_averages(run.h.shape[1], run.dx, t)
        x = (np.arange(run.h.shape[1]) + 0.5) * run.dx
        err = np.abs(run.h[0] - exact)
        out.append((n, t, float(err.max()), float(err[x >= 1.0].max())))
    return out


def tip_profile(run, t=0.25, cells=8):
    """Velocity of the last ``cells`` cells deeper than 1e-6 against the exact one at their
    centres, and depths against the exact averages."""
    h = run.h[0]
    last = np.flatnonzero(h > 1e-6)[-1]
    idx = np.arange(last - cells + 1, last + 1)
    x = (idx + 0.5) * run.dx
    u = run.q[0, idx] / h[idx]
    return x, u, ritter_velocity(x, t), h[idx], ritter_cell_averages(h.size, run.dx, t)[idx]


def slump_profile(tip, n, reference, eps=0.5, t=0.25):
    """Max |h - reference| at t over all cells and over x >= 1 (the reference averaged onto
    the cells), the 1e-3 front against the reference's, the exact front 1 + 2t - eps^3 t^2/2
    against the last wet cell's far edge."""
    run = Run(tip, n, 0.0, eps ** 3, 2.0).until(t)
    k = reference.size // run.h.shape[1]
    ref = reference.reshape(-1, k).mean(axis=1)
    err = run.h[0] - ref
    x = (np.arange(ref.size) + 0.5) * run.dx
    dx_ref = run.dx / k
    front = 1 + 2 * t - eps ** 3 * t * t / 2
    return dict(n=n, max=float(np.abs(err).max()), at=float(x[np.argmax(np.abs(err))]),
                max_front=float(np.abs(err[x >= 1.0]).max()),
                max_back=float(np.abs(err[x < 1.0]).max()),
                l1=float(np.abs(err).sum() * run.dx),
                front_1e3=front_of(run.h[0], run.dx, 1e-3) - front_of(reference, dx_ref, 1e-3),
                tip=front_of(run.h[0], run.dx, 1e-6) - front,
                mass=run.mass_error, min_h=run.min_h)


def runout(tip, eps, n):
    length = 1.1 * (1.0 + 2.0 / eps ** 3) + 0.5
    run = Run(tip, n, 0.0, eps ** 3, length).to_rest()
    h = run.h
    r99 = float(nb_mass99(h[0], run.dx))
    start_cells = (1 + 2 * run.tip.start_cells * run.dx + 4 * run.dx) * n * run.tip.refine
    start_cost = (getattr(run, "start_steps", 0) * start_cells) / (run.steps * h.shape[1])
    return dict(runout=front_of(h[0], run.dx, 1e-3), runout_mass99=r99, start_cost=start_cost,
                h_inf=float(max(1.5 * h[0, 0] - 0.5 * h[0, 1], 0.0)),  # results.wall_depth
                t_stop=run.t, steps=run.steps, mass=run.mass_error, min_h=run.min_h)


def nb_mass99(h, dx):
    return mass_quantile_position(h[None, :], dx, 0.99)[0]


def rest_check(tip, n=40):
    """A wedge h = s (2.5 - x), 1% inside the Coulomb bound (G = 0.3, F = 0.5: eps^3 = 0.2), stays
    bit for bit at rest for 200 steps; 1% outside it fails in the first step in every cell but
    the tip's (with a refined start: the first step on the finer grid, every fine cell but the
    tip's coarse cell)."""
    x = (np.arange(5 * n) + 0.5) / n
    out = []
    for factor in (0.99, 1.01):
        h0 = np.where(x < 2.5, factor * 0.2 * (2.5 - x), 0.0)[None, :]
        wet = int(np.count_nonzero(h0))
        if factor < 1:
            run = Run(tip, n, 0.3, 0.5, 5.0, h=h0.copy())
            for _ in range(200):
                run.step()
            out.append(np.array_equal(run.h, h0) and not np.any(run.q))
        elif tip.start == "refined":
            r = tip.refine
            fine = Run(replace(tip, start="lock"), r * n, 0.3, 0.5, 5.0, h=prolonged(h0, r),
                       q=np.zeros((1, r * h0.shape[1])))
            fine.step()
            out.append(bool(np.all(fine.q[0, :r * (wet - 1)] > 0)))
        else:
            run = Run(tip, n, 0.3, 0.5, 5.0, h=h0.copy())
            run.step()
            out.append(bool(np.all(run.q[0, :wet - 1] > 0)))
    return out


# --------------------------------------------------------------------------- report


def fmt(v, spec=".4f"):
    return "—" if v is None or (isinstance(v, float) and np.isnan(v)) else format(v, spec)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer grids and treatments")
    parser.add_argument("--tips", default=None, help="comma-separated indices into TIPS")
    parser.add_argument("--skip", default="", help="comma-separated: ritter,slump,runout,cost,kernels,rest")
    args = parser.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    tips = TIPS if args.tips is None else [TIPS[int(k)] for k in args.tips.split(",")]
    grids = (50, 100) if args.quick else (50, 100, 200, 400)
    t0 = time.perf_counter()
    check_baseline_bits()
    print("baseline treatment = numpy_baseline, bitwise: yes\n")
    if "ritter" not in skip:
        ritter_tables(tips, grids)
    if "slump" not in skip:
        slump_table(tips, 200 if args.quick else 1600)
    if "runout" not in skip:
        runout_table(tips if args.tips is not None else [TIPS[k] for k in RUNOUT_TIPS], args.quick)
    if "cost" not in skip:
        start_cost_table(80 if args.quick else 160)
    if "kernels" not in skip:
        kernel_check()
    if "rest" not in skip:
        print("| treatment | wedge 1% inside at rest, 200 steps, bit for bit | 1% outside fails at step 1 |")
        print("|---|---|---|")
        for tip in tips:
            inside, outside = rest_check(tip)
            print(f"| {tip.name} | {'yes' if inside else 'NO'} | {'yes' if outside else 'NO'} |")
        print()
    print(f"({time.perf_counter() - t0:.0f} s)")


def ritter_tables(tips, grids):
    print("Ritter dam break, t = 0.25 (exact cell averages; front x_f = 1.5):\n")
    head = " / ".join(f"{n}" for n in grids)
    print(f"| treatment | max error at {head} cells/lock | orders | max over x ≥ 1 | orders "
          f"| L1 error | orders | 1e-3 front − exact, {grids[1]} | mass error, min h |")
    print("|---|---|---|---|---|---|---|---|---|")
    profiles = {}
    for tip in tips:
        rows = ritter(tip, grids)
        mx = [r["max"] for r in rows]
        l1 = [r["l1"] for r in rows]
        o_mx = [order(a, b) for a, b in zip(mx, mx[1:])]
        mf = [r["max_front"] for r in rows]
        o_mf = [order(a, b) for a, b in zip(mf, mf[1:])]
        o_l1 = [order(a, b) for a, b in zip(l1, l1[1:])]
        mass = max(r["mass"] for r in rows)
        min_h = min(r["min_h"] for r in rows)
        print(f"| {tip.name} | {' / '.join(fmt(v) for v in mx)} | {' / '.join(fmt(v, '.2f') for v in o_mx)} "
              f"| {' / '.join(fmt(v) for v in mf)} | {' / '.join(fmt(v, '.2f') for v in o_mf)} "
              f"| {' / '.join(fmt(v, '.5f') for v in l1)} | {' / '.join(fmt(v, '.2f') for v in o_l1)} "
              f"| {rows[1]['front_1e3']:+.4f} | {mass:.1e}, {min_h:.1e} |")
        profiles[tip.name] = rows[1]["run"]
    print("\nSelf-similarity (baseline): the error depends on dx / t only, i.e. on how many "
          "cells the fan has spanned since the release:\n")
    print("| cells/lock | t | dx / t | max error | max over x ≥ 1 |")
    print("|---|---|---|---|---|")
    for n, t, e, ef in self_similar_errors():
        print(f"| {n} | {t:g} | {1 / (n * t):.3f} | {e:.5f} | {ef:.5f} |")
    print("\nThe tip's velocity at 100 cells/lock (the last cells deeper than 1e-6, front last), "
          "against the exact u = 2 (1 + xi) / 3 at their centres:\n")
    print("| treatment | u of the last 8 cells | exact |")
    print("|---|---|---|")
    for name, run in profiles.items():
        x, u, ue, h, he = tip_profile(run)
        print(f"| {name} | {' '.join(f'{v:.2f}' for v in u)} | {' '.join(f'{v:.2f}' for v in ue)} |")
    print()


RUNOUT_TIPS = (0, 1, 7, 11, 18, 19, 20, 21)  # the runout table's treatments (indices into TIPS)
REFINED = Tip("baseline; 8x refined start to t0 = 10 dx", start="refined", refine=8)


def slump_table(tips, n_ref):
    """The frictional slump eps = 0.5 at t = 0.25: each treatment at 50 and 100 cells/lock
    against the refined-start run at n_ref (the baseline at n_ref / 2 and n_ref, and the
    refined start at n_ref / 2, say how converged that is)."""
    eps3, t = 0.125, 0.25
    refs = {(name, n): Run(tip, n, 0.0, eps3, 2.0).until(t).h[0]
            for name, tip in (("baseline", BASELINE), ("refined", REFINED))
            for n in (n_ref // 2, n_ref)}
    ref = refs[("refined", n_ref)]
    print(f"Slump eps = 0.5 at t = 0.25 against the 8x-refined start at {n_ref} cells/lock "
          "(averaged onto the cells); exact front 1 + 2t − eps³t²/2 = 1.4961. The reference's "
          "own error: max |difference| (over all x; over x ≥ 1) from")
    for key, h in refs.items():
        if key != ("refined", n_ref):
            k = ref.size // h.size
            d = np.abs(h - ref.reshape(-1, k).mean(axis=1))
            x = (np.arange(h.size) + 0.5) / key[1]
            print(f"- {key[0]} at {key[1]} cells/lock: {d.max():.5f}; {d[x >= 1].max():.5f}")
    print()
    print("| treatment | max error, 100 cells/lock (at x) | max over x ≥ 1 | max over x < 1 | L1 | "
          "1e-3 front − reference's | 1e-6 front − exact front | 50 cells: max, over x ≥ 1 |")
    print("|---|---|---|---|---|---|---|---|")
    for tip in tips:
        r = slump_profile(tip, 100, ref)
        r50 = slump_profile(tip, 50, ref)
        print(f"| {tip.name} | {r['max']:.4f} ({r['at']:.3f}) | {r['max_front']:.4f} | {r['max_back']:.4f} | {r['l1']:.5f} "
              f"| {r['front_1e3']:+.3f} | {r['tip']:+.3f} | {r50['max']:.4f}, {r50['max_front']:.4f} |")
    print()


def runout_table(tips, quick):
    """Runouts at 20 and 40 cells/lock against the 8x-refined start at the fine grid (the
    baseline at the fine grid beside it)."""
    fine = 80 if quick else 160
    print(f"Runouts (threshold 1e-3, and 99% of the mass) and h_inf at 20 and 40 cells/lock, "
          f"relative to the 8x-refined start at {fine} cells/lock:\n")
    print("| treatment | eps | runout 20 / 40 (error) | runout_mass99 20 / 40 (error) | h_inf 20 / 40 (error) "
          "| start's cost 20 / 40 |")
    print("|---|---|---|---|---|---|")
    for eps in (0.8, 0.5, 0.3):
        ref = runout(REFINED, eps, fine)
        base = runout(BASELINE, eps, fine)
        for name, r in (("8x refined start (reference)", ref), ("baseline", base)):
            print(f"| {name}, {fine} cells/lock | {eps} | {r['runout']:.3f} | {r['runout_mass99']:.3f} "
                  f"| {r['h_inf']:.4f} | |")
        for tip in tips:
            rs = [runout(tip, eps, n) for n in (20, 40)]
            cols = []
            for key, spec in (("runout", ".3f"), ("runout_mass99", ".3f"), ("h_inf", ".4f")):
                rel = [r[key] / ref[key] - 1 for r in rs]
                cols.append(f"{rs[0][key]:{spec}} / {rs[1][key]:{spec}} ({rel[0]:+.1%} / {rel[1]:+.1%})")
            cost = " / ".join(f"{r['start_cost']:.0%}" for r in rs) if tip.start == "refined" else "—"
            print(f"| {tip.name} | {eps} | " + " | ".join(cols) + f" | {cost} |", flush=True)
    print()


def kernel_check(r=8, start_cells=10):
    """The refined start through the package's own kernels (CPU, float64, no kernel changed):
    the lock on r x n cells/lock to t0 (each member's t_max: the kernels end its last step on
    it), averaged onto n cells, then solved from there (its clock restarts at 0, which moves no
    runout); against the same numbers from this study's NumPy scheme."""
    from slumpwarp import MemberParameters, Numerics, solve
    from slumpwarp.core.solver import SlumpSolver
    print("The refined start through the kernels (slumpwarp.solve on the averaged state) against "
          "this study's NumPy runs:\n")
    print("| eps | cells/lock | kernels: runout, runout_mass99, h_inf | study: the same | "
          "kernels from the lock (today) |")
    print("|---|---|---|---|---|")
    tip = Tip("", start="refined", refine=r, start_cells=start_cells)
    for eps in (0.8, 0.5):
        base = MemberParameters.from_eps([eps])
        for n in (20, 40):
            numerics = Numerics(cells_per_lock=n)
            fine = SlumpSolver(MemberParameters(base.gravity_term, base.friction_term,
                                                base.domain_length, [start_cells / n]),
                               Numerics(cells_per_lock=r * n), device="cpu")
            fine.run()
            n_coarse = SlumpSolver(base, numerics, device="cpu").h.shape[1]
            state = []
            for a in (fine.h.numpy()[0], fine.q.numpy()[0]):
                whole = a.size // r
                state.append(np.pad(a[:whole * r].reshape(whole, r).mean(axis=1), (0, n_coarse - whole)))
            k = solve(base, numerics, device="cpu", initial_depth=state[0], initial_discharge=state[1])
            today = solve(base, numerics, device="cpu")
            s = runout(tip, eps, n)
            print(f"| {eps} | {n} | {k.runout[0]:.3f}, {k.runout_mass99[0]:.4f}, {k.h_inf[0]:.4f} "
                  f"| {s['runout']:.3f}, {s['runout_mass99']:.4f}, {s['h_inf']:.4f} "
                  f"| {today.runout[0]:.3f}, {today.runout_mass99[0]:.4f}, {today.h_inf[0]:.4f} |")
    print()


def start_cost_table(fine=160):
    """Error against cost of the refined start: runout and runout_mass99 at 20 and 40 cells/lock
    (relative to the 8x-refined start at ``fine``) and the start's cost, for refinements 2-8 and
    t0 = 5 or 10 dx."""
    print("The refined start's accuracy against its cost (fine-grid cell-steps on [0, 1 + 2 t0 + "
          "4 dx] over the coarse run's cell-steps on the whole chute; the baseline at 40 cells/lock "
          "costs +300%):\n")
    print("| eps | refinement, t0 | runout error 20 / 40 | runout_mass99 error 20 / 40 | cost 20 / 40 |")
    print("|---|---|---|---|---|")
    for eps in (0.8, 0.5):
        ref = runout(REFINED, eps, fine)
        rows = [("baseline", BASELINE)] + [
            (f"{r}x, {k} dx", Tip("", start="refined", refine=r, start_cells=k))
            for r, k in ((2, 10), (4, 5), (4, 10), (8, 5), (8, 10))]
        for name, tip in rows:
            rs = [runout(tip, eps, n) for n in (20, 40)]
            e = [r["runout"] / ref["runout"] - 1 for r in rs]
            e99 = [r["runout_mass99"] / ref["runout_mass99"] - 1 for r in rs]
            cost = " / ".join(f"+{r['start_cost']:.0%}" for r in rs) if tip.start == "refined" else "—"
            print(f"| {eps} | {name} | {e[0]:+.1%} / {e[1]:+.1%} | {e99[0]:+.2%} / {e99[1]:+.2%} "
                  f"| {cost} |", flush=True)
    print()


if __name__ == "__main__":
    main()
