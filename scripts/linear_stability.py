"""Linear growth of small perturbations of a periodic uniform flow (issue 29, item 3(a)), with and
without the viscous term (nu h^(3/2) u_x)_x: the solver against the dispersion relation of
slumpwarp.theory.linear_stability.

    python scripts/linear_stability.py [--viscous]   (prints the markdown tables of docs/refailure.md;
                                                      --viscous: only the viscous ones)

A steady uniform flow h0 = 1, u0 = Fr sqrt(h0) of a rate-dependent law (``pouliquen`` or
``mu_i``, glass-bead angles mu_1 = tan 20.9 deg, mu_2 = tan 32.76 deg, K = 1) on a periodic
chute of one wavelength, plus the least-stable normal mode (h', q') = A (1, omega / k)
exp(i k x), A = 1e-4, as exact cell averages. The depth's projection onto exp(i k x) over
0 <= t <= T_END gives the measured growth rate (the slope of log |h_k|) and phase speed (minus
the slope of arg h_k, over k). Friction scale S = x0 / (K h0) = 100: the length unit is 100
depths, so one wavelength is 100 (k = 2 pi) or 200 (k = pi) depths. tests/test_linear_stability.py
asserts the error at the finest grid and its convergence with measure_mode.

Viscous check (viscous_lines, time_step_lines, time_order_lines): measure_mode(viscosity=nu) gives the solver
ClosureParameters(viscosity=nu) (with the law's parameters) and starts from omega(k; nu)'s mode.
The solver's term is the theory's: kernels/viscosity.py adds (dt / dx^2) [D_{i+1/2} (u_{i+1} -
u_i) - D_{i-1/2} (u_i - u_{i-1})] to h* u, D = nu h_f^(3/2), h_f the harmonic mean of the two
cells' depths, i.e. (nu h^m u_x)_x with m = 3/2 (the theory's default depth_exponent); about a
uniform state the face mean only enters at second order in the amplitude, so the linearised
term is nu h0^(3/2) u'_xx in both. Its "lock units" nu' = nu / (x0 (K g cos theta)^(1/2))
(core/viscosity.py) are the theory module's scaled nu (the same formula): no conversion. The
viscous step (with the friction) is the two-stage L-stable SDIRK2 per time step: second order in
dt (time_step_lines, time_order_lines; it was one backward-Euler step, first order, before).
time_order_lines takes the differences of the growth rate between successive halvings of the CFL
number (the spatial error cancels in them) and fits also from t = FIT_FROM: the step is the
viscous stage after Heun (a Lie splitting), whose eigenvectors differ from the exact ones by
O(dt), so the exact initial mode carries an O(dt) part of the fast-decaying companion mode,
which biases a fit over the first half time unit at first order (scripts/refailure.py prints
viscous_lines and time_step_lines into docs/refailure.md, not time_order_lines)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.boundaries import Boundaries
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import solve
from slumpwarp.theory import linear_stability as ls

MU_1_DEG, MU_2_DEG = 20.9, 32.76  # Jop, Forterre & Pouliquen (2005), glass beads (core/rheology.py)
SCALE = 100.0  # S = x0 / (K h0)
FLOW_RULE_BETA = 0.136  # Pouliquen & Forterre (2002)
I0 = 0.279
AMPLITUDE = 1e-4
T_END = 2.0
SNAPSHOTS = 81  # the phase turns by less than 0.35 rad between two
GRIDS = (16, 32, 64, 128, 256, 512)  # cells per wavelength
LIMITER_THETAS = (1.0, 1.3, 1.9)  # Numerics.limiter_theta: minmod, the default, near MC
#: nu (lock units) of the viscous check at pouliquen Fr = 1, k = 2 pi, where nu_c = 0.0724 (k_c = 2 pi):
#: well inside the unstable band (k_c = 16.9), just inside (k_c = 6.87) and beyond it (k_c = 5.61)
VISCOSITIES = (0.01, 0.06, 0.09)
VISCOUS_GRIDS = (16, 32, 64, 128, 256)
CFLS = (0.45, 0.225, 0.1125, 0.05625)  # Numerics.cfl, halved three times: the time error's order
#: the later fit window of time_order_lines: the companion mode (decaying at about F_u + nu k^2 = 8)
#: that the split step's O(dt) change of the eigenvectors puts into the initial state has decayed
FIT_FROM = 0.5


@dataclass(frozen=True)
class ModeCase:
    """A steady uniform flow (depth 1, Froude number ``froude`` = u0 / sqrt(h0), slope
    ``slope_deg``) of ``law`` and a wavelength (lock lengths; k = 2 pi / wavelength)."""

    law: Literal["pouliquen", "mu_i"]
    froude: float
    slope_deg: float = 25.0
    wavelength: float = 1.0

    @property
    def k(self) -> float:
        return 2.0 * math.pi / self.wavelength

    def friction_numbers(self) -> tuple[float, float, float]:
        """(G, F_1, dF) = S (tan(slope), mu_1, mu_2 - mu_1)."""
        t, m1, m2 = np.tan(np.radians([self.slope_deg, MU_1_DEG, MU_2_DEG]))
        return SCALE * t, SCALE * m1, SCALE * (m2 - m1)

    def rate_scale(self) -> float:
        """c in r = c u / h^(3/2) giving the Froude number at h0 = 1: c = r0 / Fr."""
        g, f1, df = self.friction_numbers()
        return (g - f1) / (f1 + df - g) / self.froude

    def closure(self) -> ClosureParameters:
        """The law's parameters (froude_scale = K^(1/2) = 1)."""
        _, _, df = self.friction_numbers()
        if self.law == "pouliquen":  # c = stop_length froude_scale / beta_P
            return ClosureParameters(friction_increment=df, froude_scale=1.0, flow_rule_beta=FLOW_RULE_BETA,
                                     stop_length=self.rate_scale() * FLOW_RULE_BETA)
        return ClosureParameters(friction_increment=df, inertial_scale=self.rate_scale() * I0,
                                 inertial_number_0=I0)  # c = inertial_scale / I0

    def flow(self) -> ls.UniformFlow:
        g, f1, df = self.friction_numbers()
        c = self.closure()
        if self.law == "pouliquen":
            return ls.pouliquen_flow(1.0, g, f1, df, float(c.froude_scale[0]), float(c.flow_rule_beta[0]),
                                     float(c.stop_length[0]))
        return ls.mu_i_flow(1.0, g, f1, df, float(c.inertial_scale[0]), float(c.inertial_number_0[0]),
                            cutoff=Rheology().mu_i_cutoff)

    def theory(self, viscosity: float = 0.0) -> complex:
        """omega of the least-stable mode."""
        return complex(ls.least_stable_frequency(self.flow(), self.k, viscosity))


CASES = (ModeCase("pouliquen", 0.5), ModeCase("pouliquen", 0.8), ModeCase("pouliquen", 1.0),
         ModeCase("pouliquen", 1.0, wavelength=2.0), ModeCase("pouliquen", 1.5),
         ModeCase("mu_i", 1.0, slope_deg=28.0))


def measure_mode(case: ModeCase, cells_per_wavelength: int, amplitude: float = AMPLITUDE,
                 t_end: float = T_END, snapshots: int = SNAPSHOTS,
                 limiter_theta: float = Numerics().limiter_theta, viscosity: float = 0.0,
                 cfl: float = Numerics().cfl, fit_from: float = 0.0) -> complex:
    """The measured frequency omega (Re: k times the phase speed, Im: the growth rate) of the
    mode on a grid of ``cells_per_wavelength`` cells (float64, CPU, default Numerics but for
    ``limiter_theta`` and ``cfl``). ``viscosity``: nu of the term (nu h^(3/2) u_x)_x, lock
    units, given to the solver (ClosureParameters.viscosity, with the law's parameters) and to
    the theory (the initial mode is omega(k; nu)'s eigenvector): the solver's lock units are the
    theory's scaled units (both nu_SI / (x0 (K g cos theta)^(1/2)); core/viscosity.py).
    ``fit_from``: the fits take the snapshots at t >= fit_from only (time_order_lines)."""
    cells_per_lock = cells_per_wavelength / case.wavelength
    if cells_per_lock != int(cells_per_lock):
        raise ValueError(f"cells_per_wavelength = {cells_per_wavelength} is not a whole number of cells "
                         f"per lock length at wavelength {case.wavelength:g}")
    n, k = cells_per_wavelength, case.k
    flow, omega = case.flow(), case.theory(viscosity)
    faces = np.arange(n + 1) * case.wavelength / n
    h, q = ls.mode_cell_averages(flow, omega, k, amplitude, faces)
    g, f1, _ = case.friction_numbers()
    members = MemberParameters(g, f1, case.wavelength, t_end)
    times = np.linspace(0.0, t_end, snapshots)
    result = solve(members, Numerics(cells_per_lock=int(cells_per_lock), limiter_theta=limiter_theta,
                                     cfl=cfl, boundaries=Boundaries(left="periodic", right="periodic")),
                   device="cpu", initial_depth=h[None, :], initial_discharge=q[None, :],
                   rheology=Rheology(law=case.law), closure=case.closure().with_viscosity(viscosity),
                   snapshot_times=times)
    x = 0.5 * (faces[1:] + faces[:-1])
    projection = result.snapshots.h[0] @ np.exp(-1j * k * x)
    fitted = times >= fit_from
    times, projection = times[fitted], projection[fitted]
    growth = np.polyfit(times, np.log(np.abs(projection)), 1)[0]
    frequency = -np.polyfit(times, np.unwrap(np.angle(projection)), 1)[0]
    return complex(frequency, growth)


def observed_order(errors, grids) -> np.ndarray:
    """log2 of successive error ratios (grids doubling), NaN for the first grid."""
    errors = np.abs(np.asarray(errors, dtype=float))
    ratio = np.log(errors[:-1] / errors[1:]) / np.log(np.asarray(grids[1:]) / np.asarray(grids[:-1]))
    return np.concatenate([[np.nan], ratio])


def study(cases=CASES, grids=GRIDS, viscosity: float = 0.0) -> list[dict]:
    """One row per (case, grid): theory and measured growth rate and phase speed, relative errors
    and observed orders (``viscosity``: nu, lock units, in the solver and the theory)."""
    rows = []
    for case in cases:
        omega = case.theory(viscosity)
        measured = [measure_mode(case, n, viscosity=viscosity) for n in grids]
        e_growth = [(m.imag - omega.imag) / abs(omega.imag) for m in measured]
        e_speed = [(m.real - omega.real) / omega.real for m in measured]
        for n, m, eg, es, pg, ps in zip(grids, measured, e_growth, e_speed, observed_order(e_growth, grids),
                                        observed_order(e_speed, grids)):
            rows.append(dict(case=case, cells=n, theory=omega, measured=m, error_growth=eg, error_speed=es,
                             order_growth=pg, order_speed=ps, wave=case.k * math.sqrt(case.flow().depth)))
    return rows


def table_lines(cases=CASES, grids=GRIDS) -> list[str]:
    """The markdown table of docs/refailure.md's section on linear growth."""
    lines = ["| law | Fr | k | cells/λ | growth rate: theory | measured | error | order |"
             " phase speed: theory | measured | error | order | growth error / (k √h0) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in study(cases, grids):
        c, k = r["case"], r["case"].k

        def order(p):
            return "" if not np.isfinite(p) else f"{p:.2f}"
        lines.append(f"| {c.law} | {c.froude:g} | {k:.4g} | {r['cells']} | {r['theory'].imag:+.5f} |"
                     f" {r['measured'].imag:+.5f} | {r['error_growth']:+.2e} | {order(r['order_growth'])} |"
                     f" {r['theory'].real / k:.5f} | {r['measured'].real / k:.5f} | {r['error_speed']:+.2e} |"
                     f" {order(r['order_speed'])} |"
                     f" {(r['measured'].imag - r['theory'].imag) / r['wave']:+.1e} |")
    return lines


def viscous_lines(case: ModeCase = CASES[2], viscosities=VISCOSITIES, grids=VISCOUS_GRIDS) -> list[str]:
    """The table of the viscous check: growth rate and phase speed against omega(k; nu) at each
    nu (lock units), with the cut-off k_c (growth for k < k_c, decay above)."""
    k = case.k
    lines = ["| ν | k_c | cells/λ | growth rate: theory | measured | error | order | phase speed: theory |"
             " measured | error | order | growth error / (k √h0) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for nu in viscosities:
        k_c = ls.cutoff_wavenumber(case.flow(), nu)
        for r in study((case,), grids, viscosity=nu):

            def order(p):
                return "" if not np.isfinite(p) else f"{p:.2f}"
            lines.append(f"| {nu:g} | {k_c:.3f} | {r['cells']} | {r['theory'].imag:+.5f} |"
                         f" {r['measured'].imag:+.5f} | {r['error_growth']:+.2e} | {order(r['order_growth'])} |"
                         f" {r['theory'].real / k:.5f} | {r['measured'].real / k:.5f} | {r['error_speed']:+.2e} |"
                         f" {order(r['order_speed'])} |"
                         f" {(r['measured'].imag - r['theory'].imag) / r['wave']:+.1e} |")
    return lines


def time_step_lines(case: ModeCase = CASES[2], viscosities=(0.0,) + VISCOSITIES, grids=(32, 64, 128, 256),
                    cfls=CFLS) -> list[str]:
    """The growth rate's absolute error (measured - theory) against the time step (Numerics.cfl)
    at each nu, and relative to |Im omega|."""
    lines = ["| ν | cells/λ | growth-rate error at CFL " + " / ".join(f"{c:g}" for c in cfls)
             + " | relative |", "|---|---|---|---|"]
    for nu in viscosities:
        omega = case.theory(nu)
        for n in grids:
            errors = [measure_mode(case, n, viscosity=nu, cfl=c).imag - omega.imag for c in cfls]
            lines.append(f"| {nu:g} | {n} | " + " / ".join(f"{e:+.2e}" for e in errors) + " | "
                         + " / ".join(f"{e / abs(omega.imag):+.2e}" for e in errors) + " |")
    return lines


def time_order(case: ModeCase, cells: int, viscosity: float, cfls=CFLS, fit_from: float = 0.0):
    """(the growth rates at each CFL, the differences between successive halvings, the observed
    order in dt: log2 of successive differences' ratios; the spatial error cancels in the
    differences, so they are the time error's)."""
    growth = np.array([measure_mode(case, cells, viscosity=viscosity, cfl=c, fit_from=fit_from).imag
                       for c in cfls])
    differences = growth[:-1] - growth[1:]
    return growth, differences, np.log2(np.abs(differences[:-1] / differences[1:]))


def time_order_lines(case: ModeCase = CASES[2], viscosities=(0.0,) + VISCOSITIES, grids=(64, 128, 256),
                     cfls=CFLS, fit_froms=(0.0, FIT_FROM)) -> list[str]:
    """The order in dt of the growth rate: the differences of the growth rate between successive
    halvings of the CFL number and log2 of their ratios, with the fit over 0 <= t <= T_END and
    over FIT_FROM <= t <= T_END."""
    lines = ["| ν | cells/λ | fit from t = | growth-rate differences, CFL " + " / ".join(
        f"{a:g}-{b:g}" for a, b in zip(cfls[:-1], cfls[1:])) + " | order in dt |", "|---|---|---|---|---|"]
    for nu in viscosities:
        for n in grids:
            for t0 in fit_froms:
                _, differences, order = time_order(case, n, nu, cfls, t0)
                lines.append(f"| {nu:g} | {n} | {t0:g} | " + " / ".join(f"{d:+.2e}" for d in differences)
                             + " | " + " / ".join(f"{p:.2f}" for p in order) + " |")
    return lines


def cutoff_lines(cases=CASES, viscosities=(1e-3, 1e-2, 1e-1)) -> list[str]:
    """The viscous cut-off k_c (and wavelength 2 pi / k_c) of each unstable flow of ``cases``."""
    lines = ["| law | Fr | F_u | c_k | c_2 | k_c at ν = " + " / ".join(f"{v:g}" for v in viscosities)
             + " | λ_c = 2π/k_c |", "|---|---|---|---|---|---|---|"]
    seen = set()
    for case in cases:
        flow = case.flow()
        key = (case.law, case.froude, case.slope_deg)
        if key in seen:
            continue
        seen.add(key)
        k_c = [ls.cutoff_wavenumber(flow, v) for v in viscosities]
        if max(k_c) == 0:
            cutoffs = wavelengths = "stable at every k"
        else:
            cutoffs = " / ".join(f"{k:.3f}" for k in k_c)
            wavelengths = " / ".join(f"{2 * math.pi / k:.3f}" for k in k_c)
        lines.append(f"| {case.law} | {case.froude:g} | {flow.friction_u:.4f} | {flow.kinematic_wave_speed:.4f} |"
                     f" {ls.long_wave_growth_coefficient(flow):+.4f} | {cutoffs} | {wavelengths} |")
    return lines


def limiter_lines(case: ModeCase = CASES[2], grids=GRIDS[:3], thetas=LIMITER_THETAS) -> list[str]:
    """The growth rate's relative error against the limiter parameter (Numerics.limiter_theta)."""
    omega = case.theory()
    lines = ["| limiter θ | growth-rate error at " + " / ".join(f"{n}" for n in grids) + " cells/λ |"
             " phase-speed error |", "|---|---|---|"]
    for theta in thetas:
        measured = [measure_mode(case, n, limiter_theta=theta) for n in grids]
        growth = " / ".join(f"{(m.imag - omega.imag) / abs(omega.imag):+.2e}" for m in measured)
        speed = " / ".join(f"{(m.real - omega.real) / omega.real:+.2e}" for m in measured)
        lines.append(f"| {theta:g} | {growth} | {speed} |")
    return lines


if __name__ == "__main__":
    import sys
    if "--viscous" not in sys.argv[1:]:
        print("\n".join(table_lines()))
        print()
        print("\n".join(limiter_lines()))
        print()
        print("\n".join(cutoff_lines()))
        print()
    print("\n".join(viscous_lines()))
    print()
    print("\n".join(time_step_lines()))
    print()
    print("\n".join(time_order_lines()))
