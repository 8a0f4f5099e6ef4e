"""Retrogressive failure of a static layer with the hysteresis law (issue 29 item 3(b), with and
without viscosity): the solver's failure front against the travelling wave of
slumpwarp/theory/retrogressive_wave.py.

    python scripts/retrogressive_wave.py            (the markdown table of docs/refailure.md)
    python scripts/retrogressive_wave.py --static-dynamic   (the static_dynamic check: no wave)

Law ``hysteresis`` (docs/model-notes.md H1-H6) with zeta_1 = delta = 19 deg (Table I, 350 um
ballotini), zeta_2 = zeta_1 + 11.86 deg, zeta_3 = zeta_1 + 2 deg, beta = beta_* = 0.136, Gamma = 0,
kappa = 1, K = 0.845 (eq. 2.11), S = x0 / (K h0) = 10, on 23 deg, L / h0 such that h_stop = 0.5
(as scripts/deposition_wave.py): h_start = 1.212, so a layer h0 = 1 holds at rest. It fills
[0, 24] at rest (x = 0 a wall), dry beyond to the open end at 28; its downslope edge collapses
and the failure runs upslope. Measured over t = 8 ... 16 (17 snapshots; the start-up has
left by t = 8): the front's position x_m(t), where the depth first falls through
(h0 + h_-) / 2 going downslope (linear between cell centres), fitted by a line (minus its
slope: the speed c); the head x_b(t), the upslope face of the first moving cell, likewise; the
flow's depth h_-: the mean over x_m + 4 ... x_m + 7 at t = 16; the profile's error: the largest
|h - h_wave| over x_m - 1 ... x_m + 3 at t = 16, the wave placed at x_m, over h0 - h_-."""

from __future__ import annotations

import sys

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.initial_states import UniformLayer
from slumpwarp.core.materials import get_material
from slumpwarp.core.parameters import earth_pressure_coefficient
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import solve
from slumpwarp.theory.deposition_wave import HysteresisLaw
from slumpwarp.theory.retrogressive_wave import RetrogressiveWave, retrogressive_wave

GRIDS = (20, 40, 80, 160, 320)
VISCOSITIES = (0.0, 0.01, 0.03, 0.1)
SCALE = 10.0  # S = x0 / (K h0)
SLOPE_DEG = 23.0
H_STOP = 0.5  # h_stop [h0]: sets L / h0
ZETA_3_OFFSET_DEG = 2.0  # zeta_3 - zeta_1: h_start = 1.212 h0
LAYER_END = 24.0  # the layer fills [0, LAYER_END] at rest
CHUTE = 28.0
T_END = 16.0
TIMES = np.linspace(0.5 * T_END, T_END, 17)


def law(kappa: float = 1.0) -> HysteresisLaw:
    """The module docstring's hysteresis law in the solver's friction numbers."""
    mat = get_material("ballotini-350")
    K = float(earth_pressure_coefficient(mat.phi_deg, mat.delta_deg))
    zeta_1 = mat.delta_deg
    t, t1, t2 = np.tan(np.radians([SLOPE_DEG, zeta_1, zeta_1 + 11.86]))
    stop_length = H_STOP * (t - t1) / (t2 - t)  # h_stop = L (mu_2 - tan) / (tan - mu_1)
    closure = ClosureParameters.hysteresis(SCALE, stop_length, K, zeta_1, zeta_1 + ZETA_3_OFFSET_DEG,
                                           beta=0.136, gamma=0.0, transition_froude=0.136, A=1.0,
                                           kappa=kappa)
    return HysteresisLaw.from_closure(SCALE * t, SCALE * t1, closure)


def run(hysteresis: HysteresisLaw, cells_per_lock: int, viscosity: float, rheology=None,
        closure=None):
    """The solver's snapshots (h, u) at TIMES and the cell centres."""
    members = MemberParameters(hysteresis.gravity_term, hysteresis.friction_term, CHUTE, T_END)
    r = solve(members, Numerics(cells_per_lock=cells_per_lock), device="cpu",
              rheology=rheology or Rheology(law="hysteresis"),
              closure=(closure or hysteresis.closure()).with_viscosity(viscosity),
              initial=UniformLayer(depth=1.0, extent=(0.0, LAYER_END), at_rest=True),
              snapshot_times=TIMES)
    x = (np.arange(r.snapshots.h.shape[2]) + 0.5) / cells_per_lock
    return r.snapshots.h[0], r.snapshots.u[0], x


def measure(cells_per_lock: int, viscosity: float, wave: RetrogressiveWave | None = None) -> dict:
    """The module docstring's measures at one grid and nu, with the wave's values."""
    hysteresis = law()
    wave = wave or retrogressive_wave(hysteresis, 1.0, viscosity)
    h, u, x = run(hysteresis, cells_per_lock, viscosity)
    level = 0.5 * (wave.layer_depth + wave.flow_depth)
    position = np.array([_first_fall(x, hk, level) for hk in h])
    head = np.array([np.flatnonzero(uk != 0.0)[0] / cells_per_lock for uk in u])
    speed = -np.polyfit(TIMES, position, 1)[0]
    head_speed = -np.polyfit(TIMES, head, 1)[0]
    x_m = position[-1]
    flow = (x > x_m + 4.0) & (x < x_m + 7.0)
    flow_depth = float(np.mean(h[-1][flow]))
    xi_prof, h_prof, _, _ = wave.profile(800)
    xi_mid = float(np.interp(-level, -h_prof, xi_prof))  # the wave's own x_m, from its head
    near = (x > x_m - 1.0) & (x < x_m + 3.0)
    theory = wave.depth_at(x[near] - x_m + xi_mid)
    profile_error = float(np.max(np.abs(h[-1][near] - theory)) / (wave.layer_depth - wave.flow_depth))
    return dict(speed=float(speed), head_speed=float(head_speed), flow_depth=flow_depth,
                head_to_mid=float(np.mean(position - head)), head_to_mid_theory=xi_mid,
                profile_error=profile_error, wave=wave)


def _first_fall(x: np.ndarray, h: np.ndarray, level: float) -> float:
    """Where the depth first falls through ``level`` going downslope (linear between centres)."""
    i = np.flatnonzero(h < level)[0]
    return float(x[i - 1] + (h[i - 1] - level) / (h[i - 1] - h[i]) * (x[i] - x[i - 1]))


def _orders(values: list[float]) -> list[str]:
    """log2 of successive ratios of |values| (grids double)."""
    out = ["–"]
    for a, b in zip(values[:-1], values[1:]):
        out.append(f"{np.log2(abs(a) / abs(b)):.2f}" if a != 0 and b != 0 else "–")
    return out


def table_lines(viscosities=VISCOSITIES, grids=GRIDS) -> list[str]:
    """Per nu and grid: c measured against the wave's, its error and order, the order of c's
    self-convergence (log2 of successive differences), the head's speed, h_-, the head-to-x_m
    distance against the wave's and the profile error."""
    lines = ["| ν | cells/lock | c measured (wave) | error | order | order (self) | head speed |"
             " h_- measured (wave) | error | head → x_m measured (wave) | profile error |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for nu in viscosities:
        wave = retrogressive_wave(law(), 1.0, nu)
        rows = [measure(n, nu, wave) for n in grids]
        errors = [r["speed"] / wave.speed - 1.0 for r in rows]
        speeds = [r["speed"] for r in rows]
        self_orders = ["–"] + _orders([b - a for a, b in zip(speeds[:-1], speeds[1:])])
        for n, r, e, o, so in zip(grids, rows, errors, _orders(errors), self_orders):
            lines.append(
                f"| {nu:g} | {n} | {r['speed']:.5f} ({wave.speed:.5f}) | {e:+.2e} | {o} | {so} |"
                f" {r['head_speed']:.4f} | {r['flow_depth']:.5f} ({wave.flow_depth:.5f}) |"
                f" {r['flow_depth'] / wave.flow_depth - 1:+.1e} | {r['head_to_mid']:.3f}"
                f" ({r['head_to_mid_theory']:.3f}) | {r['profile_error']:.1e} |")
    return lines


def theory_lines(viscosities=(0.0, 1e-4, 1e-3, 0.01, 0.03, 0.1, 0.3), kappas=(1.0, 0.3, 0.1, 0.03)):
    """The wave's c(nu) and h_- (kappa = 1), and the inviscid c_0 against kappa (R4)."""
    from slumpwarp.theory.retrogressive_wave import inviscid_speed
    lines = ["| ν | c | c − c_0 | h_- | u_- | width (h0 → h_- + 10⁻³ (h0 − h_-)) |", "|---|---|---|---|---|---|"]
    c0 = inviscid_speed(law(), 1.0)
    for nu in viscosities:
        w = retrogressive_wave(law(), 1.0, nu)
        lines.append(f"| {nu:g} | {w.speed:.6f} | {w.speed - c0:.3e} | {w.flow_depth:.5f} |"
                     f" {w.flow_velocity:.5f} | {w.profile(400)[0][-1]:.3f} |")
    lines += ["", "| κ | c_0 (inviscid) | c_0 / h0^(1/2) − 1 |", "|---|---|---|"]
    for kappa in kappas:
        c = inviscid_speed(law(kappa), 1.0)
        lines.append(f"| {kappa:g} | {c:.6f} | {c - 1:+.2e} |")
    return lines


def static_dynamic_lines(viscosities=(0.0, 0.001, 0.003), grids=(20, 40, 80)) -> list[str]:
    """The same layer with law static_dynamic (static friction F_s(h0) of the hysteresis law at
    h0 = 1, dynamic friction S mu_1 below G): the head x_b at t = 2 and 6, its speed between
    them, and the largest velocity at t = 6 (the flow behind keeps accelerating: no steady
    flow, no travelling wave). Snapshots at t = 2, 4, 6; the run stops at 6."""
    hysteresis = law()
    closure = ClosureParameters(static_increment=np.array([float(hysteresis.static(1.0))
                                                           - hysteresis.friction_term]))
    times = np.array([2.0, 4.0, 6.0])
    members = MemberParameters(hysteresis.gravity_term, hysteresis.friction_term, CHUTE, times[-1])
    lines = ["| ν | cells/lock | x_b at t = 2 / 6 | head speed | largest u at t = 4 / 6 |", "|---|---|---|---|---|"]
    for nu in viscosities:
        for n in grids:
            r = solve(members, Numerics(cells_per_lock=n), device="cpu",
                      rheology=Rheology(law="static_dynamic"), closure=closure.with_viscosity(nu),
                      initial=UniformLayer(depth=1.0, extent=(0.0, LAYER_END), at_rest=True),
                      snapshot_times=times)
            u = r.snapshots.u[0]
            head = [np.flatnonzero(uk != 0.0)[0] / n for uk in u]
            lines.append(f"| {nu:g} | {n} | {head[0]:.2f} / {head[2]:.2f} |"
                         f" {(head[0] - head[2]) / (times[2] - times[0]):.3f} |"
                         f" {u[1].max():.2f} / {u[2].max():.2f} |")
    return lines


if __name__ == "__main__":
    if "--static-dynamic" in sys.argv:
        print("\n".join(static_dynamic_lines()))
    elif "--theory" in sys.argv:
        print("\n".join(theory_lines()))
    else:
        print("\n".join(table_lines()))
