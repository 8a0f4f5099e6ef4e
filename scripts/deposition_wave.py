"""The deposition wave behind a shut-off steady flow (issue 29 item 3(c), inviscid): the solver
against the exact travelling wave of slumpwarp/theory/deposition_wave.py.

    python scripts/deposition_wave.py            (prints the markdown table of docs/refailure.md)
    python scripts/deposition_wave.py --viscous  (kappa = 1e-3 with nu > 0: the second table)
    python scripts/deposition_wave.py --pulled   (the viscous wave's speed against the pulled
                                                  front's, theory.pulled_front_speed)

A steady uniform flow (h_*, u_*) on the hysteresis law's minimum-friction point (Fr = beta_*)
fills the chute and enters it through an inflow at x = 0 until t_off = 1; then x = 0 is a wall,
the right end is open. Behind the shut-off a deposit h_d is left at rest and a deposition wave
runs downslope at c = u_* + sqrt(h_*) (W2); h_d = h_* / (1 + beta_* / K^(1/2)) (W3). Measured
at t_off + T/2 ... t_off + T (T = 20): the wave's position x_m(t), where the depth crosses
(h_d + h_*) / 2 (linear between cells), fitted by a line (its slope: the speed); the deposit
depth, the mean depth over 0.4 x_m < x < 0.8 x_m at t_off + T, far from the wall's start-up
and from the wave; and the fraction of those cells at rest."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.boundaries import Boundaries
from slumpwarp.core.initial_states import UniformLayer
from slumpwarp.core.materials import get_material
from slumpwarp.core.parameters import earth_pressure_coefficient
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import solve
from slumpwarp.theory.deposition_wave import (DepositionWave, HysteresisLaw, deposition_wave,
                                              pulled_front_speed)

GRIDS = (10, 20, 40, 80, 160, 320)
T_OFF = 1.0  # the inflow shuts off
DURATION = 20.0  # measured over the last half of [T_OFF, T_OFF + DURATION]
CHUTE = 22.0  # lock lengths: the wave runs about 17 of them
SCALE = 10.0  # S = x0 / (K h0)
SLOPE_DEG = 23.0  # above delta: a steady flow exists (on 18 deg, below delta, none does)
H_STAR = 0.5  # h_* [h0]: sets L / h0


@dataclass(frozen=True)
class Case:
    """A row group of the table: the law's offset Gamma, regime boundary beta_*, exponent
    kappa and h_start angle zeta_3 - zeta_1 (zeta_1 = Table I's delta of 350 um ballotini)."""

    name: str
    gamma: float
    transition_froude: float
    kappa: float
    delta_3_offset_deg: float

    def law(self) -> HysteresisLaw:
        mat = get_material("ballotini-350")
        K = float(earth_pressure_coefficient(mat.phi_deg, mat.delta_deg))
        zeta_1 = mat.delta_deg
        t, t1, t2 = np.tan(np.radians([SLOPE_DEG, zeta_1, zeta_1 + 11.86]))
        h_stop_per_L = (t2 - t) / (t - t1)
        # L / h0 such that h_* = (beta_* + Gamma) / beta h_stop is H_STAR
        beta = 0.136
        stop_length = H_STAR * beta / ((self.transition_froude + self.gamma) * h_stop_per_L)
        closure = ClosureParameters.hysteresis(
            SCALE, stop_length, K, zeta_1, zeta_1 + self.delta_3_offset_deg, beta=beta,
            gamma=self.gamma, transition_froude=self.transition_froude, A=1.0, kappa=self.kappa)
        return HysteresisLaw.from_closure(SCALE * t, SCALE * t1, closure)


CASES = (Case("Γ = 0, β* = β (Pouliquen & Forterre 2002), κ = 1", 0.0, 0.136, 1.0, 1.0),
         Case("Γ = 0.05, β* = 0.2, κ = 1", 0.05, 0.2, 1.0, 2.0),
         Case("Γ = 0, β* = β, κ = 10⁻³ (the literature's)", 0.0, 0.136, 1.0e-3, 1.0))


def solve_shut_off(case: Case, cells_per_lock: int, viscosity: float, snapshot_times, chute: float):
    """The steady flow at Fr = beta_* filling a chute of ``chute`` lock lengths and entering it
    until t_off, then shut off (x = 0 a wall), solved to the last snapshot time (float64, CPU)."""
    law = case.law()
    wave = deposition_wave(law)
    members = MemberParameters(law.gravity_term, law.friction_term, chute, float(snapshot_times[-1]))
    inflow = Boundaries(left="inflow", inflow_depth=wave.flow_depth, inflow_velocity=wave.flow_velocity,
                        inflow_until=T_OFF)
    return solve(members, Numerics(cells_per_lock=cells_per_lock, boundaries=inflow), device="cpu",
                 rheology=Rheology(law="hysteresis"), closure=law.closure().with_viscosity(viscosity),
                 initial=UniformLayer(depth=wave.flow_depth, velocity=wave.flow_velocity),
                 snapshot_times=snapshot_times)


def measure(case: Case, cells_per_lock: int, viscosity: float = 0.0) -> dict:
    """Deposit depth, wave speed and the deposit's fraction at rest, measured (see module
    docstring), with the theory's values and the relative errors; ``viscosity``: nu of the
    viscous term d/dx (nu h^(3/2) du/dx) in lock units (core/viscosity.py; 0: inviscid).
    ``refailures``: rest-to-motion transitions of deposit cells between successive snapshots
    (a cell in 0.4 x_m < x < 0.8 x_m at both, at rest at the first, moving at the second);
    ``depth_spread``: the deposit's standard deviation of depth over its mean at t_off + T."""
    wave: DepositionWave = deposition_wave(case.law())
    times = T_OFF + np.linspace(0.5 * DURATION, DURATION, 41)
    r = solve_shut_off(case, cells_per_lock, viscosity, times, CHUTE)
    h, u = r.snapshots.h[0], r.snapshots.u[0]
    x = (np.arange(h.shape[1]) + 0.5) / cells_per_lock
    middle = 0.5 * (wave.deposit_depth + wave.flow_depth)
    position = np.array([_crossing(x, hk, middle) for hk in h])
    speed = np.polyfit(times, position, 1)[0]
    window = (x > 0.4 * position[-1]) & (x < 0.8 * position[-1])
    deposit = float(np.mean(h[-1][window]))
    inside = (x[None, :] > 0.4 * position[:, None]) & (x[None, :] < 0.8 * position[:, None])
    both = inside[1:] & inside[:-1]
    refailures = int(np.sum(both & (u[:-1] == 0.0) & (u[1:] != 0.0)))
    return dict(deposit=deposit, speed=float(speed), deposit_theory=wave.deposit_depth,
                speed_theory=wave.speed, deposit_error=deposit / wave.deposit_depth - 1.0,
                speed_error=speed / wave.speed - 1.0, at_rest=float(np.mean(u[-1][window] == 0.0)),
                width=wave.width, steps=int(r.steps[0]), refailures=refailures,
                depth_spread=float(np.std(h[-1][window]) / deposit))


def gray_edwards_nu(case: Case) -> float:
    """Gray & Edwards' nu of the set-up in lock units (core/viscosity.gray_edwards_viscosity with
    the law's zeta_1, zeta_2 = zeta_1 + 11.86 deg, beta and L; x0 = 1 m, h0 = x0 / (S K))."""
    from slumpwarp.core.viscosity import gray_edwards_viscosity
    law = case.law()
    K = law.froude_scale ** 2
    zeta_1 = get_material("ballotini-350").delta_deg
    return float(gray_edwards_viscosity(1.0, K, SLOPE_DEG, zeta_1, zeta_1 + 11.86, law.flow_rule_beta,
                                        law.stop_length / (SCALE * K))[0])


VISCOUS_GRIDS = (20, 40, 80, 160, 320)
VISCOUS_NU = ("gray_edwards", 0.01, 0.003, 0.001)  # with 0.0: the inviscid rows for comparison


def viscous_table_lines(nus=(0.0,) + VISCOUS_NU, grids=VISCOUS_GRIDS) -> list[str]:
    """kappa = 1e-3 (CASES[2]) with the viscous term: per nu and grid the deposit and speed,
    their errors against the inviscid wave, the observed order of self-convergence (log2 of
    successive differences of the speed), the deposit's fraction at rest, the re-failures
    (rest-to-motion transitions) and the depth spread."""
    case = CASES[2]
    lines = ["| ν | cells/lock | h_d measured (inviscid) | error | c measured (inviscid) | error |"
             " order of c (self) | deposit at rest | re-failures | depth spread |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for nu in nus:
        value = gray_edwards_nu(case) if nu == "gray_edwards" else float(nu)
        label = f"{value:.4f} (Gray & Edwards)" if nu == "gray_edwards" else f"{value:g}"
        rows = [measure(case, n, value) for n in grids]
        speeds = [r["speed"] for r in rows]
        diffs = [b - a for a, b in zip(speeds[:-1], speeds[1:])]
        orders = ["–", "–"] + _orders(diffs)[1:]
        for n, r, o in zip(grids, rows, orders):
            lines.append(f"| {label} | {n} | {r['deposit']:.5f} ({r['deposit_theory']:.5f}) |"
                         f" {r['deposit_error']:+.2e} | {r['speed']:.5f} ({r['speed_theory']:.5f}) |"
                         f" {r['speed_error']:+.2e} | {o} | {r['at_rest']:.2f} | {r['refailures']} |"
                         f" {r['depth_spread']:.1e} |")
    return lines


PULLED_WINDOWS = ((5.0, 10.0), (10.0, 20.0), (20.0, 40.0))  # time since the shut-off
PULLED_CHUTE = 45.0  # lock lengths: the viscous wave runs about 39 of them in 40 time units


def front_track(case: Case, cells_per_lock: int, viscosity: float, duration: float = 40.0,
                chute: float = PULLED_CHUTE):
    """(times since the shut-off, positions x_m where h crosses (h_d + h_*)/2) of the wave
    behind the shut-off flow, snapshots every 0.25 time units from t_off + 2."""
    wave = deposition_wave(case.law())
    times = T_OFF + np.arange(2.0, duration + 1e-9, 0.25)
    r = solve_shut_off(case, cells_per_lock, viscosity, times, chute)
    x = (np.arange(r.snapshots.h.shape[2]) + 0.5) / cells_per_lock
    middle = 0.5 * (wave.deposit_depth + wave.flow_depth)
    return times - T_OFF, np.array([_crossing(x, hk, middle) for hk in r.snapshots.h[0]])


def window_speeds(elapsed: np.ndarray, position: np.ndarray, windows=PULLED_WINDOWS) -> list[float]:
    """The slope of a least-squares line through the front's positions in each window."""
    out = []
    for t0, t1 in windows:
        inside = (elapsed >= t0) & (elapsed <= t1)
        out.append(float(np.polyfit(elapsed[inside], position[inside], 1)[0]))
    return out


PULLED_ROWS = ((2, "gray_edwards", (40, 80)), (2, 0.01, (40, 80, 160)), (2, 0.003, (80, 160)),
               (0, 0.01, (80,)))  # (case index, nu, grids)


def pulled_front_lines(rows=PULLED_ROWS) -> list[str]:
    """The viscous wave as a pulled front: per case, nu and grid, the speed measured over
    each window of PULLED_WINDOWS against theory.pulled_front_speed's window speed (v* with
    Bramson's -3 / (2 lambda* t) approach) and v*, as excesses over the inviscid c."""
    heads = " | ".join(f"t = {a:g}…{b:g}: measured (predicted)" for a, b in PULLED_WINDOWS)
    lines = [f"| case | ν | cells/lock | {heads} | v* | λ* |",
             "|---|---|---|" + "---|" * len(PULLED_WINDOWS) + "---|---|"]
    for index, nu, grids in rows:
        case = CASES[index]
        value = gray_edwards_nu(case) if nu == "gray_edwards" else float(nu)
        label = f"{value:.4f} (Gray & Edwards)" if nu == "gray_edwards" else f"{value:g}"
        c0 = deposition_wave(case.law()).speed
        front = pulled_front_speed(case.law(), value)
        predicted = [front.window_speed(a, b) / c0 - 1.0 for a, b in PULLED_WINDOWS]
        for n in grids:
            measured = [v / c0 - 1.0 for v in window_speeds(*front_track(case, n, value))]
            cells = " | ".join(f"{m:+.2%} ({p:+.2%})" for m, p in zip(measured, predicted))
            lines.append(f"| {case.name} | {label} | {n} | {cells} | {front.speed / c0 - 1.0:+.2%} |"
                         f" {front.decay:.2f} |")
    return lines


def _crossing(x: np.ndarray, h: np.ndarray, level: float) -> float:
    """Where the depth last rises through ``level`` (linear between cell centres)."""
    below = np.flatnonzero(h < level)
    i = below[-1]
    return float(x[i] + (level - h[i]) / (h[i + 1] - h[i]) * (x[i + 1] - x[i]))


def _orders(errors: list[float]) -> list[str]:
    """log2 of successive error ratios (grids double)."""
    out = ["–"]
    for a, b in zip(errors[:-1], errors[1:]):
        out.append(f"{np.log2(abs(a) / abs(b)):.2f}" if a != 0 and b != 0 else "–")
    return out


def table_lines() -> list[str]:
    """The markdown table: per case and grid, the measured deposit and speed, their errors
    against the travelling wave and the observed orders."""
    lines = ["| case | cells/lock | h_d measured (theory) | error | order | c measured (theory) |"
             " error | order | deposit at rest |", "|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        rows = [measure(case, n) for n in GRIDS]
        dep_orders = _orders([r["deposit_error"] for r in rows])
        speed_orders = _orders([r["speed_error"] for r in rows])
        for n, r, od, os in zip(GRIDS, rows, dep_orders, speed_orders):
            lines.append(f"| {case.name} | {n} | {r['deposit']:.5f} ({r['deposit_theory']:.5f}) |"
                         f" {r['deposit_error']:+.2e} | {od} | {r['speed']:.5f} ({r['speed_theory']:.5f}) |"
                         f" {r['speed_error']:+.2e} | {os} | {r['at_rest']:.2f} |")
    return lines


if __name__ == "__main__":
    import sys
    if "--pulled" in sys.argv:
        print("\n".join(pulled_front_lines()))
    else:
        print("\n".join(viscous_table_lines() if "--viscous" in sys.argv else table_lines()))
