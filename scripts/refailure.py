"""Refailure of 350 um ballotini on an 18 degree slope over a rough bed (issue 7).

    .venv/bin/python scripts/refailure.py [--members 12] [--cells 10] [--out docs]

A small ensemble run through the solver directly (not the ensemble store): for each
setting of the bed-friction field's standard deviation sigma, correlation length l
(exponential covariance) and static-dynamic gap delta_s - delta, ``--members`` members
with their own fields (seed 7, global member index). Lock: area 0.005 m^2 per unit
width, a = h0/x0 = 0.5 (x0 = 0.1 m), chute 6 m; Table I: delta = 19 deg, phi = 22.5 deg.
Writes docs/refailure.md (probability of refailure with its binomial standard error,
runout extension statistics, where and when refailure starts) and docs/refailure.png.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import time
from pathlib import Path

import numpy as np

from slumpwarp import MemberParameters, Numerics, SlumpCase, solve
from slumpwarp.core.rheology import BedFriction, ClosureParameters, Rheology

log = logging.getLogger("refailure")
SIGMAS = (0.0, 0.25, 0.5, 1.0)  # degrees
LENGTHS = (0.02, 0.1)  # m
GAPS = (0.0, 0.5)  # delta_s - delta, degrees
SEED = 7
SMALLEST_SCALE = 5 * 350e-6  # m: the bed field's smallest length scale, 5 grain diameters (issue 16)
MIN_REST = 5.0  # time units (x0 / U = 0.14 s) at rest before a cell counts as deposited


BED_MODEL = [
    "## The bed model (issue 16, item 1)",
    "",
    "δ(x) is one function of position along the chute, the same at every `cells_per_lock`."
    " ξ is drawn on a fixed reference grid starting at the back wall, of spacing ℓmin (the"
    " field's smallest length scale; `BedFriction.smallest_scale`, ensemble key"
    " `bed.smallest_scale` in metres, default 5 grain diameters of the case's material, Table I:"
    " 1.75 mm for 350 µm ballotini), piecewise constant on it: an AR(1) chain"
    " ξ_j = a ξ_{j−1} + (1 − a²)^½ η_j with a = exp(−ℓmin/l) for the exponential covariance"
    " exp(−r/l), or white noise convolved with a Gaussian kernel for exp(−(r/l)²). η_j comes"
    " from (seed, global member index, j) only, so a member's function depends on (seed, member,"
    " l, ℓmin) and never on the batch or the grid. A solver cell holds the exact average over"
    " the cell of S (tan δ(x) − tan δ̄) (the friction number the momentum balance integrates;"
    " `unit_field` gives the cell averages of ξ). A coarse cell is therefore the mean of the"
    " finer cells it contains, to round-off (tests/test_bed_field_grid.py checks 20/40/80/160"
    " cells per lock); cells coarser than l see a smoothed bed (the variance of the average),"
    " cells finer than ℓmin resolve the same steps ever more finely. σ = 0 gives an increment"
    " of exactly 0, the core solver bit for bit. Before issue 16 the field was drawn per cell"
    " (ℓmin = dx), so refining the grid multiplied and shrank the weak patches.",
]


def sibling_script(name: str):
    """The validation script scripts/NAME.py as a module: each section's table comes from it."""
    import importlib
    import sys
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    return importlib.import_module(name)


def bed_grid_lines(members: int = 256) -> list[str]:
    """The bed alone against the grid: weak patches (delta(x) < theta = delta - 2 sigma, here
    sigma = 0.5 deg, l = 0.02 m) of the same members' cell-averaged fields, x0 = 0.1 m."""
    from slumpwarp.core.friction_fields import unit_field
    x0, ds = 0.1, SMALLEST_SCALE / 0.1
    lines = [f"Weak patches (cells with δ < θ = δ̄ − 2σ, σ = 0.5°, l = 0.02 m, ℓmin = 1.75 mm) of the same"
             f" {members} members' beds, chute 60 x0, x0 = 0.1 m:", "",
             "| cells/lock | exponential: weak fraction | patches per x0 | mean patch [cm] |"
             " gaussian: weak fraction | patches per x0 | mean patch [cm] |", "|---|---|---|---|---|---|---|"]
    rows = {}
    for cov in ("exponential", "gaussian"):
        bed = BedFriction(std_deg=0.5, length=0.02 / x0, delta_mean_deg=19.0, scale=1.0, seed=SEED,
                          covariance=cov, member_index=np.arange(members), smallest_scale=ds)
        for c in (10, 20, 40, 80, 160, 640):
            weak = unit_field(bed, 60 * c, 1.0 / c).numpy() < -2.0
            starts = (np.sum(weak[:, 1:] & ~weak[:, :-1], axis=1) + weak[:, 0]).mean()
            rows.setdefault(c, []).append(f"{weak.mean():.4f} | {starts / 60:.3f} | "
                                          f"{weak.sum(1).mean() / starts / c * x0 * 100:.2f}")
    lines += [f"| {c} | {' | '.join(v)} |" for c, v in rows.items()]
    lines += ["", "The bed now has a limit: the exponential field (rough down to ℓmin) converges once"
              " dx ≤ ℓmin (160 cells/lock here), the Gaussian one by 40. With the earlier per-cell"
              " field the patches per x0 grew without limit (issue 16: 0.16 → 0.59 from 10 to 80"
              " cells/lock, patches 1.3 → 0.38 cm)."]
    return lines


def rest_lines() -> list[str]:
    """Rest on the rough bed (issue 24, scripts/rough_bed_rest.py): does every member end
    exactly at rest, without the no_mass_moving diagnostic, at what cost?"""
    rough_bed_rest = sibling_script("rough_bed_rest")
    lines = ["## Rest on the rough bed (issue 24)", "",
             "`scripts/rough_bed_rest.py`: 32 members, δ ~ N(19°, 0.5°) per member, Coulomb"
             " friction on the bed field (l = 0.02 m), 10 cells per lock, 3 × the time limit, CPU,"
             " float64. 'exactly at rest': q = 0 in every cell at the end; 'cost': the steps of all"
             " members over those of the same members on a smooth bed.", "",
             "| σ [°] | arrested | left chute | time limit | failed | no_mass_moving |"
             " stopped exactly at rest | cost |", "|---|---|---|---|---|---|---|---|"]
    for r in rough_bed_rest.summary_rows():
        lines.append(f"| {r['sigma']:g} | {r['arrested']} | {r['left']} | {r['limit']} | {r['failed']} |"
                     f" {r['no_mass_moving']} | {r['exact']} of {r['arrested'] + r['left']} |"
                     f" {r['cost']:.2f} |")
    lines += ["", "Before issue 24 (HLL between resting and moving cells), at σ = 0.5°: 18 stopped, 13 of"
              " them only by the no_mass_moving diagnostic, 14 at the time limit, 5 exactly at rest,"
              " cost 10.1; at σ = 1°: 2 stopped (both no_mass_moving), 30 at the time limit, cost 16.0."]
    return lines


def linear_stability_lines() -> list[str]:
    """Linear growth of a periodic uniform flow (scripts/linear_stability.py)."""
    linear_stability = sibling_script("linear_stability")
    return ["## Validation: linear growth of a uniform flow (issue 29 item 3(a))",
            "", "`slumpwarp/theory/linear_stability.py` derives, for the solver's dimensionless equations"
            " h_t + q_x = 0, q_t + (β q²/h + h²/2)_x = h (G − F(h, u)) + (ν h^{3/2} u_x)_x (K in the"
            " velocity scale: the gravity-wave speed is √h; the viscous term of Gray & Edwards 2014,"
            " the solver's viscosity closure, ν = 0 but in the last two tables), the steady uniform"
            " flow and the dispersion"
            " relation of normal modes exp(i(kx − ωt)). Both rate-dependent laws are, on their dynamic"
            " branch, F = F_1 + ΔF r/(1 + r) with r ∝ u/h^{3/2} (`pouliquen`: r = L Fr/(β_P h), for"
            " Fr ≥ β_P; `mu_i`: r = I/I0); constant Coulomb friction (and `static_dynamic`) has no"
            " steady flow. Steady: r0 = (G − F_1)/(F_1 + ΔF − G) (tan θ between μ1 and μ2), i.e."
            " Pouliquen's flow rule Fr = β_P h0/h_stop, with F_u = ΔF r0/(u0 (1 + r0)²) and"
            " F_h = −(3/2)(u0/h0) F_u. Plug flow (β = 1), Ω = ω − k u0, a = F_u + ν h0^{1/2} k²:",
            "", "    Ω² + i a Ω − h0 k² + i h0 F_h k = 0,   ω = k u0 + [−i a ± √(4 h0 k² − a² − 4 i h0 F_h k)]/2,",
            "", "with eigenvector q' = (ω/k) h' (mass); for β ≠ 1 the eigenvalues of k A + i J − i k² D"
            " (the module docstring). Long waves: ω = c_k k + i c_2 k² + O(k³), the kinematic wave"
            " c_k = u0 − h0 F_h/F_u = (5/2) u0, c_2 = ((c_k − u0)² − h0)/F_u: growth where"
            " c_k − u0 > √h0 (Whitham). Short waves (ν = 0): ω/k → u0 ± √h0, the growth rate → "
            " (−F_u ∓ √h0 F_h)/2, bounded but with no cut-off. Neutral modes travel at u0 + √h0 with"
            " a = −√h0 F_h: inviscid, the condition does not involve k, and the flow is unstable at"
            " every wavelength above u0/√h0 = 2/3 — Forterre & Pouliquen (2003)'s Fr_c = 2/3 for plug"
            " flow, i.e. a physical Froude number u0/(g cos θ h0)^{1/2} = (2/3) K^{1/2}. With ν > 0"
            " only 0 < k < k_c grows, k_c² = F_u ((3/2) Fr − 1)/(ν h0^{1/2}).",
            "", "`scripts/linear_stability.py`: h0 = 1, u0 = Fr, glass-bead angles (μ1 = tan 20.9°,"
            " μ2 = tan 32.76°, K = 1), S = x0/(K h0) = 100 (one lock length is 100 depths), on 25°"
            " (`mu_i`: 28°); a periodic chute of one wavelength; the least-stable mode of depth"
            " amplitude 10⁻⁴ as exact cell averages; the depth's projection onto exp(ikx) at 81 times"
            " in 0 ≤ t ≤ 2 gives the growth rate (slope of log |h_k|) and the phase speed (slope of"
            " −arg h_k, over k). Fr = u0/√h0 (K = 1: also the physical Froude number). Errors relative to the theory; order: log2 of successive error ratios;"
            " last column: the growth rate's error over the gravity-wave frequency k √h0. Inviscid,"
            " float64, CPU, default numerics (limiter θ = 1.3, CFL 0.45):", "",
            *linear_stability.table_lines(), "",
            "The phase speed converges at second order (orders 1.8–2.1 from 64 to 512 cells per"
            " wavelength) and is within 0.5% at 32 in every case. The growth rate's error is the"
            " scheme's numerical damping: the limiter clips the slopes at the mode's extrema, which"
            " damps it, an error that falls at order 3–7 between 16 and 64 cells per wavelength (−17%"
            " to −59% at 16); under it lies a smooth error of about second order, positive for the"
            " growing modes, so that the two cancel between 64 and 128 where the mode grows (the"
            " successive orders there are not the scheme's), negative for the decaying Fr = 0.5 mode"
            " (orders 3.0 / 3.0 / 2.6 / 2.3 / 2.1). From 256 to 512 every growth-rate error falls at"
            " order 1.5–2.5. The issue's target of 2% at 32 cells per wavelength is met for the phase"
            " speed everywhere and for the growth rate at Fr = 1 with k = π (1.0%), Fr = 1.5 (1.1%)"
            " and μ(I) (1.7%); it is just missed at Fr = 1, k = 2π (2.04%) and missed for the decaying"
            " Fr = 0.5 mode (2.9%) and the weakly growing Fr = 0.8 one (5.8%), where the growth rate"
            " is a smaller fraction of the wave frequency: the absolute error, 0.2–0.5% of k √h0 at 32"
            " cells, is alike in every case. From 64 cells per wavelength every growth rate is within"
            " 0.36%. The limiter, Fr = 1, k = 2π (`Numerics.limiter_theta`):", "",
            *linear_stability.limiter_lines(), "",
            "Minmod (θ = 1) misses by 14% at 32 cells per wavelength, θ = 1.9 by 0.6%: the growth"
            " rate's error at coarse grids is the limiter's. `tests/test_linear_stability.py` checks"
            " the relation against independent limits and asserts the solver's convergence (errors"
            " falling at each refinement 16 → 128, growth within 1% and phase speed within 0.2% at 64"
            " cells per wavelength, within 3.5% and 0.5% at 32, phase-speed order above 1.7). The"
            " viscous cut-off of these flows (k_c at three ν; the long-wave coefficients):", "",
            *linear_stability.cutoff_lines(), "",
            *linear_stability_viscous_lines(linear_stability)]


VISCOUS_INTRO = (
    "With ν (the viscosity closure, `ClosureParameters(viscosity=ν)`; docs/numerics.md"
    " 'Viscosity'): the kernel (`slumpwarp/core/kernels/viscosity.py`) integrates h* u_t ="
    " (1/Δx²)[D_{i+1/2}(u_{i+1} − u_i) − D_{i−1/2}(u_i − u_{i−1})] with the friction over each"
    " step after Heun's stage two, by the two-stage L-stable SDIRK2 (γ = 1 − 1/√2; until"
    " 2026-12-22 one backward-Euler step, first order in Δt), with D = ν h_f^{3/2}, h_f the"
    " harmonic mean of the two cells' depths: the theory's (ν h^m u_x)_x with m = 3/2 (its"
    " default `depth_exponent`); about the uniform state the face mean enters only at second"
    " order in the amplitude, so both linearise to ν h0^{3/2} u'_xx. The solver's lock units, ν'"
    " = ν/(x0 (K g cos θ)^{1/2}) (`core/viscosity.py`), are the theory's scaled ν: no conversion."
    " `measure_mode(viscosity=ν)` gives ν to both (the law's closure parameters"
    " `.with_viscosity(ν)`) and starts from ω(k; ν)'s mode. `pouliquen`, Fr = 1, k = 2π, where"
    " ν_c = F_u ((3/2) Fr − 1)/(k² h0^{1/2}) = 0.0724 puts k_c at k: ν = 0.01 well inside the"
    " unstable band, 0.06 just inside, 0.09 beyond (CFL 0.45; the table's columns as above, k_c"
    " the cut-off at that ν; `python scripts/linear_stability.py --viscous` prints this section's"
    " tables):")
VISCOUS_MIDDLE = (
    "The sign changes at the cut-off as the theory says: from 32 cells per wavelength ν = 0.06"
    " grows (+0.159 to +0.171 against +0.171) and ν = 0.09 decays (−0.229 to −0.242 against"
    " −0.2295); at 16 the limiter's damping (−3% of k √h0, as inviscid) makes the ν = 0.06 mode"
    " decay too. The phase speed converges at second order (1.99–2.01 from 64 to 256) and is"
    " within 0.5% at 32 cells. From 64 cells per wavelength every viscous growth rate is within"
    " 0.21% (ν = 0.06: +0.095% / +0.21% / +0.081% at 64 / 128 / 256; ν = 0.09: +0.066% / +0.17% /"
    " +0.070%; ν = 0.01: −0.018% / +0.024% / +0.009%): the issue's 2% is met at 64 cells and"
    " beyond for every ν. At 32 cells it is met for ν = 0.01 (1.7%) and missed for ν = 0.06"
    " (−7.0%) and 0.09 (−5.4%): that error is the limiter's damping (−1.2 × 10⁻² absolute, −2 ×"
    " 10⁻³ k √h0; the inviscid mode's is −2.2 × 10⁻², the inviscid 2.04% at 32 cells of the first"
    " table), a large fraction of these small growth rates. With backward Euler its positive"
    " first-order time error had cancelled part of it (−3.3% and +0.5% at 32 cells), and was"
    " itself 2.1% and 3.1% at 64. Before and after, relative growth-rate error at CFL 0.45:")
BACKWARD_EULER_COMPARISON = [  # measured with the commit before 11fb615 (one backward-Euler step) and after
    "| ν | 32 cells/λ: backward Euler | SDIRK2 | 64: backward Euler | SDIRK2 | 128: backward Euler | SDIRK2 | 256: backward Euler | SDIRK2 |",
    "|---|---|---|---|---|---|---|---|---|",
    "| 0.01 | −1.66% | −1.68% | −0.0075% | −0.018% | +0.030% | +0.024% | +0.012% | +0.009% |",
    "| 0.06 | −3.29% | −7.03% | +2.11% | +0.095% | +1.23% | +0.21% | +0.59% | +0.081% |",
    "| 0.09 | +0.50% | −5.38% | +3.12% | +0.066% | +1.71% | +0.17% | +0.84% | +0.070% |",
]
VISCOUS_TIME_STEP = (
    "The growth-rate error against the time step (`Numerics.cfl`; measured − theory, and relative"
    " to |Im ω|):")
VISCOUS_TIME_ORDER = (
    "From 64 cells the time step matters about as much with ν as without: the growth rate changes"
    " between CFL 0.45 and 0.05625 by 1.0–1.4 × 10⁻³ at 64 cells at every ν (inviscid 1.0 ×"
    " 10⁻³), against 2.7 × 10⁻³ and 4.5 × 10⁻³ from 0.45 to 0.225 alone with backward Euler at ν"
    " = 0.06 and 0.09; at 32 cells by 5 × 10⁻³ at ν = 0.06 and 0.09 (inviscid 1.2 × 10⁻³),"
    " falling by 4 at each halving. The order in Δt, from the differences between successive"
    " halvings of the CFL number (the spatial error cancels in them; `time_order_lines`), with"
    " the fit over 0 ≤ t ≤ 2 and over 0.5 ≤ t ≤ 2 (`FIT_FROM`):")
VISCOUS_END = (
    "Fitted from t = 0.5 every growth rate is second order in Δt (orders 1.96–2.12), and from 128"
    " cells its differences are Heun's inviscid ones to 3% (22% at 64; at 128 cells 2.29 × 10⁻⁴"
    " and 2.22 × 10⁻⁴ at ν = 0.06 and 0.09 against 2.26 × 10⁻⁴ from CFL 0.45 to 0.225). Backward"
    " Euler's were first order at ν = 0.06 and 0.09 (orders 1.02–1.16 with either fit) and 5 and"
    " 9 times as large at 128 cells (1.10 × 10⁻³, 1.99 × 10⁻³ from 0.45 to 0.225, fitted from"
    " 0.5). Fitted from t = 0 the order falls to 1.4–1.8 at ν = 0.06 and 0.09 from 128 cells: the"
    " step is the viscous stage after Heun (a Lie splitting), whose propagator is conjugate by"
    " half a viscous step to the symmetric (Strang) one, so its eigenvalues -- the growth rates"
    " -- are second order but its eigenvectors move by O(Δt); the exact mode the run starts from"
    " then carries an O(Δt) part of the companion mode, which decays at about F_u + ν k² ≈ 8 and"
    " biases a fit that includes the first half time unit (at 256 cells, ν = 0.06, CFL 0.45:"
    " +1.39 × 10⁻⁴ fitted from 0, +0.97 × 10⁻⁴ from 0.5). `tests/test_linear_stability.py`"
    " asserts, with ν: 2% at 32 cells and 0.1% at 64 / 128 for ν = 0.01; for ν = 0.06 and 0.09"
    " the sign on 32–256 cells, 0.5% at 64, 128 and 256, a negative error within 10% at 32, the"
    " phase speed within 0.2% at 64; and at 128 cells, fitted from t = 0.5, the order in Δt"
    " within 1.7–2.3 over CFL 0.45 / 0.225 / 0.1125 and the differences within 10% of the"
    " inviscid ones (`test_solver_viscous_growth_rate_is_second_order_in_the_time_step`).")


def linear_stability_viscous_lines(linear_stability) -> list[str]:
    """The viscous part of the linear-growth section (scripts/linear_stability.py's viscous_lines,
    time_step_lines, time_order_lines; the backward-Euler column of the before/after table is a
    constant: that step is no longer in the code)."""
    return [VISCOUS_INTRO, "", *linear_stability.viscous_lines(), "", VISCOUS_MIDDLE, "",
            *BACKWARD_EULER_COMPARISON, "", VISCOUS_TIME_STEP, "", *linear_stability.time_step_lines(), "",
            VISCOUS_TIME_ORDER, "", *linear_stability.time_order_lines(), "", VISCOUS_END]


def retrogressive_lines() -> list[str]:
    """The retrogressive failure of a static layer (scripts/retrogressive_failure.py)."""
    retrogressive_failure = sibling_script("retrogressive_failure")
    return ["## Validation: retrogressive failure of a static layer (issue 29 item 3(b), inviscid)",
            "", "`scripts/retrogressive_failure.py`: a uniform layer h = 1 on [0, 4] at rest, static"
            " friction `gap` above gravity G = 2 and dynamic friction 0.2 below it (law"
            " `static_dynamic`), fails at its open edge and the failure retrogresses upslope. Nothing"
            " can reach the resting material ahead of the characteristic x = 4 − √h0 t (the fan's"
            " gradient at its head, (2/3) √h0 / t, is above every gap here but 0.3 at t = 2, so"
            " the exact boundary is the characteristic). x_b − (4 − t) in lock lengths (x_b: the"
            " upslope face of the first moving cell; negative: ahead), float64, CPU:", "",
            *retrogressive_failure.table_lines(), "",
            "With the causality rule (docs/numerics.md) the boundary stays within one cell of the"
            " characteristic and converges to it at first order, whatever the gap; without it a"
            " supersonic ramp runs ahead at a speed that the gap sets and the grid does not change."
            " `tests/test_rest.py::test_a_retrogressive_failure_never_outruns_the_characteristic`"
            " asserts the bound and the convergence. The viscous case is the next section; still to"
            " do: the lag behind the characteristic once the fan's gradient falls below the gap."]


def deposition_wave_lines() -> list[str]:
    """The deposition wave behind a shut-off steady flow (scripts/deposition_wave.py)."""
    deposition_wave = sibling_script("deposition_wave")
    return ["## Validation: deposition wave behind a shut-off steady flow (issue 29 item 3(c))",
            "", "`scripts/deposition_wave.py`: law `hysteresis` (docs/model-notes.md H1-H6) with"
            " ζ1 = δ = 19° (Table I, 350 µm ballotini), ζ2 = ζ1 + 11.86°, β = 0.136, K = 0.845"
            " (eq. 2.11), S = x0/(K h0) = 10, on 23° (above δ: on 18° no steady flow exists). A"
            " steady uniform flow at the minimum of the dynamic friction, Fr = β* (h_* = 0.5, which"
            " sets L/h0), fills the chute and enters it at x = 0 until t_off = 1; then x = 0 is a"
            " wall, the end is open. Theory (`slumpwarp/theory/deposition_wave.py`): in the wave's"
            " frame the mass flux is m = −c h_d and h' = h³ (G − F)/(h³ − m²); friction exceeds"
            " gravity inside the wave, so the flow through it is supercritical, c ≥ u_* + √h_*, and"
            " nothing outruns the characteristic of the flow ahead: c = u_* + √h_*, h_d = h_*/(1 +"
            " β*/√K) (the head is sonic, with a finite slope; κ and Γ do not enter). Measured over"
            " t_off + 10 … t_off + 20: c from a line through x_m(t), where h crosses (h_d + h_*)/2;"
            " h_d the mean depth over 0.4 x_m < x < 0.8 x_m; the fraction of those cells exactly at"
            " rest. Float64, CPU (44 s for the table):", "",
            *deposition_wave.table_lines(), "",
            "With κ = 1 (a bounded velocity weakening) the deposit is at rest everywhere and depth"
            " and speed converge to the travelling wave; observed order (least squares of log|error|"
            " over 10-320 cells/lock) 1.6 for h_d and c with Γ = 0, 1.3 with Γ = 0.05, β* = 0.2;"
            " 1e-4 and 8e-4 at 320 cells/lock. The speed's error is the numerical diffusion of the"
            " sonic head (+18 % at 10 cells/lock). The run must be long enough: measured over"
            " t_off + 5 … t_off + 10 the start-up at the wall still biased the Γ > 0 case by −4e-4."
            " With the literature's κ = 10⁻³ the friction jumps from μ_d(h, β*) to μ_s(h) as u → 0,"
            " a velocity weakening without bound: up to 40 cells/lock the scheme's diffusion damps"
            " it and the deposit matches the wave to 6e-4, but from 80 cells/lock the layer behind"
            " the wave is grid-scale stick-slip, not a deposit: 51-62 % of its cells at rest, the"
            " others sliding at a few per cent of u_*, its depth varying by 1-3 % (standard"
            " deviation) and deposited cells failing again (9 / 26 / 31 surges at 80 / 160 / 320"
            " cells/lock, counted before the static friction margin of docs/numerics.md). Its mean depth and the wave's speed, set by the flow ahead, still"
            " approach the theory. That is the ill-posedness of issue 29 (Barker et al. 2015): the"
            " inviscid model with κ = 10⁻³ has no converged deposit; the viscous term of item 2 is"
            " what should restore it: it does, see the viscous table below. `tests/test_deposition_wave.py`"
            " asserts the wave's equations and the convergence (κ = 1, with and without Γ).", "",
            "With viscosity (`python scripts/deposition_wave.py --viscous`, κ = 10⁻³, ∂x(ν h^{3/2} ∂x u) of docs/numerics.md 'Viscosity'; Gray & Edwards' ν of this set-up, core/viscosity.gray_edwards_viscosity with ζ1 = 19°, ζ2 = 30.86°, β = 0.136, L = 0.232 h0 on 23°, is 0.0447 in lock units; re-failures: rest-to-motion transitions of deposit cells between the 41 snapshots; depth spread: std/mean of the deposit's depth; order of c (self): log2 of successive differences of c):", "",
            *deposition_wave.viscous_table_lines(), "",
            "Every ν > 0 cures the stick-slip: the whole deposit is at rest, nothing fails again and its depth is uniform to 3e-4-3e-3 at every grid, and h_d and c converge under refinement (self-convergence order about 2 at ν = 0.0447 and 0.01; at ν = 0.001 the wave is resolved only from about 320 cells/lock). But they converge to a faster wave than the inviscid one: c exceeds u_* + √h_* by +15.6 / +7.2 / +3.8 % at ν = 0.0447 / 0.01 / 0.003 (320 cells/lock), an excess about ∝ ν^{1/2} (exponents 0.52 and 0.53 between those ν), and h_d follows from mass, h_d = h_*(1 − u_*/c), to 4e-4. The inviscid wave is therefore the ν → 0 limit, reached slowly (∝ ν^{1/2}), not the viscous wave's: the argument that the viscous flux vanishes in the uniform states on both sides holds, but it only leaves the mass jump (which does not involve ν at all) and the momentum-flux jump unchanged; momentum is not conserved through the wave (∫ h (G − F) dξ ≠ 0 inside it), so no jump condition fixes c. The inviscid c comes from the characteristic (sonic-head) argument, and viscosity lets momentum diffuse ahead of the C+ characteristic. The flow ahead sits at the friction minimum Fr = β*, where slowing down raises the friction, so it is unstable to deceleration and a diffusive front runs into it: a pulled front (below). The viscous wave is not yet steady over the window: at 40 cells/lock and ν = 0.01, c is +4.7 / +6.6 / +7.4 % above u_* + √h_* over the second halves of t_off + 10 / 20 / 40 (ν = 0.0447: +12.4 / +15.5 / +17.4 %; inviscid: +0.35 / +0.23 / +0.20 %), so the tabulated c is the speed over t_off + 10 … 20, not an asymptote (the asymptote, v*, is below). The excess depends on κ: with κ = 1 and ν = 0.01 it is +16 % (80 cells/lock) against +7 % with κ = 10⁻³. `tests/test_deposition_wave.py::test_viscosity_cures_the_stick_slip_of_kappa_1e_3` asserts the deposit at rest, no re-failures, the self-convergence, the mass relation and the measured excess (ν = 0.0447 and 0.01).", "",
            '**The viscous wave is a pulled front** (`slumpwarp/theory/deposition_wave.py`, `pulled_front_speed`). The flow ahead sits at the minimum of the friction, Fr = β*: a deceleration moves it onto the intermediate branch, where friction rises as the flow slows (F_u < 0; −F_u − √h_* F_h > 0), so the uniform flow is linearly unstable to slowing down, and the wave is a front running into an unstable state. Such a front is pulled: its speed is the linear spreading speed of the perturbation (the marginal-stability criterion, van Saarloos 2003). For a leading edge exp(−λ(x − v t)), the plug-flow dispersion relation of `theory/linear_stability.py` with k = iλ has real roots, growth σ(λ) = λ u_* + S(λ) with S = (−a + (a² + 4 h_* λ² − 4 h_* F_h λ)^½)/2, a = F_u − ν h_*^½ λ², so v(λ) = σ/λ and v* = min_λ v(λ). Inviscid, v(λ) falls to u_* + √h_* as λ → ∞: the characteristic, (W2); with ν > 0 it rises again like ν h_*^½ λ, so v* > u_* + √h_*, by ∝ ν^½ for small ν (the measured exponent, 0.52–0.53), with λ* ∝ ν^(−½). A pulled front approaches v* from below, slowly: x(t) = v* t − (3/(2λ*)) ln t (Bramson\'s correction), which is why the window speeds above kept rising. `python scripts/deposition_wave.py --pulled`: the measured speed over three windows (time since the shut-off; a line through x_m(t), snapshots every 0.25) against the window slope of that law ("predicted"), as excesses over the inviscid c; float64, CPU:', "",
            *deposition_wave.pulled_front_lines(), "",
            "Every measured speed rises from window to window, stays below v*, and approaches the prediction with time and grid: over t = 20…40 at the finest grid the gap is 0.3 % of c at ν = 0.0447, 0.2 % at 0.01 and 0.3 % at 0.003 (κ = 1, ν = 0.01: 0.7 %), from 1–2 % over t = 5…10 (where the next, t^(−3/2), term of the approach is not small). So the viscous deposition wave's asymptotic speed is v*, not the inviscid c: viscosity lets the deceleration diffuse ahead of the C+ characteristic into a flow that amplifies it. `tests/test_deposition_wave.py` checks the theory (v* → c with exponent ½ as ν → 0, λ* ∝ ν^(−½), zero growth in the moving frame at λ*) and the solver's window speeds at 40 cells/lock (ν = 0.01) against it."]


def retrogressive_viscous_lines() -> list[str]:
    """The retrogressive failure with viscosity (scripts/retrogressive_wave.py)."""
    retrogressive_wave = sibling_script("retrogressive_wave")
    return ['## Validation: retrogressive failure with viscosity (issue 29 item 3(b))',
            "", "Theory (`slumpwarp/theory/retrogressive_wave.py`, derivation in its docstring; Russell et al. 2019, JFM 869, was not available, so nothing of theirs is compared). A layer h0 at rest (G ≤ F_s(h0)) fails at its downslope end and the failure runs upslope at c; in ξ = x + c t mass gives h (u + c) = m = c h0 (R1), and momentum m u' + h h' = h (G − F) + w', w = ν h^{3/2} u' (R2): with (R1) a plane system h' = −h^{1/2} w/(m ν), w' = h'(h − m²/h²) − h (G − F). The downslope far field must be a steady uniform flow (w = 0, G = F). **`static_dynamic` has none** (moving material always accelerates), so it has no travelling wave, with or without ν (measured below). **`hysteresis` has one**: the flow rule's steady flow h_- ∈ (h_*, h0) on the mass line, a saddle of the system (dF/dh < 0 along (R1) on the dynamic branch), so c is an eigenvalue. For κ > 0 the intermediate branch is continuous at rest, F(h0, 0+) = F_s(h0) > G, so the static layer's edge (h0, w = 0) is a regular point (w' = h0 (F_s − G) > 0: the viscous pull of the moving material overcomes the static excess, u ∝ (ξ − ξ0)²) and the motion has a sharp upslope edge. c(ν) comes from shooting (R2) forward from the head through the subcritical part and backward from the saddle through the supercritical part, matched at the sonic depth m^{2/3} (or at the head when c ≥ √h0); each half runs where the fast viscous mode decays (a single forward shot needs c to ~exp(−1/ν) and gave a wrong profile at ν = 10⁻³). Inviscid, h' = h³(G − F)/(h³ − m²) and the wave is smooth only if it passes the sonic point h³ = m² exactly where F = G on the velocity-weakening branch (h_e): h_e(c)³ = (c h0)² (R4) fixes c_0 < √h0. As κ → 0 h_e → h0 and c_0 → √h0, the sound speed of the inviscid section above; with the literature's κ = 10⁻³ (and with `static_dynamic`) the friction falls below G at u = 0+, no trajectory leaves the layer at a finite ξ and the construction fails.",
            "", "Set-up (`scripts/retrogressive_wave.py`): the hysteresis law of the deposition-wave section (ζ1 = δ = 19°, ζ2 = ζ1 + 11.86°, β = β* = 0.136, Γ = 0, K = 0.845, S = 10, 23°, h_stop = 0.5) with κ = 1 and ζ3 = ζ1 + 2°: h_start = 1.212, so h0 = 1 holds at rest (F_s(1) − G = 0.070). The layer fills [0, 24] (wall at 0), dry to the open end at 28. Measured over t = 8 … 16 (17 snapshots): x_m(t), where h first falls through (h0 + h_-)/2 going downslope; c = −slope of a line through it; head speed likewise from x_b (upslope face of the first moving cell); h_- the mean over x_m + 4 … x_m + 7 at t = 16; head → x_m the mean of x_m − x_b (the wave's: ξ of the mid level); profile error max |h − h_wave| over x_m − 1 … x_m + 3 at t = 16, the wave placed at x_m, over h0 − h_-. The wave, `python scripts/retrogressive_wave.py --theory` (width: from the head to h_- + 10⁻³ (h0 − h_-)):",
            "", *retrogressive_wave.theory_lines(),
            "", 'c rises with ν (c − c_0 ≈ 4.2e-6 / 6.9e-4 / 2.6e-2 / 0.18 at ν = 10⁻⁴ / 10⁻³ / 10⁻² / 10⁻¹, faster than linear at small ν), passes √h0 near ν = 0.02 (the head turns supercritical) and the flow behind thickens with it (h_- from mass and the flow rule); the viscous profiles tend to the inviscid one (width 0.949 at ν = 10⁻⁴ against 0.946). The solver against the wave, `python scripts/retrogressive_wave.py`, float64, CPU (AMD EPYC, 2 cores shared with other jobs; a few minutes for the table); order: log2 of successive error ratios; order (self): log2 of successive differences of the measured c:',
            "", *retrogressive_wave.table_lines(),
            "", 'With ν > 0 the front converges to the viscous travelling wave: at 320 cells/lock c is within 4.7e-5 / 7.7e-6 / 1.1e-5 of c(ν) at ν = 0.01 / 0.03 / 0.1, h_- within 7e-6, and the profile within 3.6e-4–5.3e-4 of h0 − h_-. The table is the viscous step\'s SDIRK2 (docs/numerics.md, "Viscosity"; measured 2026-12-22, all grids 20–320 cells/lock). At ν = 0.1 the error falls at orders 2.31 / 1.93 to 80 cells/lock and 1.40 / 1.46 from 80 to 320 (self-convergence 2.42 / 2.18 / 1.36); at ν = 0.03 it changes sign between 40 and 80 and falls at 1.52 / 2.17 from 80 to 320 (self 1.10 / 1.26); at ν = 0.01 it changes sign between 40 and 80 too and stays positive, +2.1e-4 / +1.5e-4 / +4.7e-5 at 80 / 160 / 320 (orders 0.49 / 1.64). With the viscous step\'s backward Euler (until 2026-12-22) the error at ν = 0.03 and 0.1 fell at first order (orders 0.94–1.04 from 80 to 320; −1.31e-4 and −3.35e-4 at 320), as for the viscous growth rates of item 3(a): SDIRK2\'s is 5 / 7 / 17 times smaller at 80 / 160 / 320 for ν = 0.03 and 17 / 22 / 30 times for ν = 0.1. At ν = 0.01 backward Euler\'s was smaller (−9.0e-5 / +3.0e-5 / −1.8e-6 at 80 / 160 / 320, changing sign twice): its negative first-order time error cancelled part of a positive error that SDIRK2 leaves (as at 32 cells per wavelength in the linear-growth section; a reading of the signs, not tested). The head speed agrees with c (to the cell size over the window): the wave is steady and keeps a sharp upslope edge; head → x_m approaches the wave\'s distance from below (0.311 vs 0.313 at ν = 0.03). Unlike the viscous deposition wave (the section below), which ran ∝ ν^{1/2} faster than its inviscid limit and was not steady, this wave has a well-defined c(ν) that the solver reproduces at every ν tried (the viscous deposition wave\'s speed has no theory here yet). Inviscid (ν = 0) the front converges to c_0 only from 160 cells/lock (−2.0e-3, then −2.5e-5 at 320): at 20–80 it is 0.9–1.9 % slow, not monotonically, and the profile error is 6–15 % up to 160 (2 % at 320): the inviscid wave has a corner at the head and passes a sonic point on the velocity-weakening branch, which the scheme resolves only slowly (a diagnosis, not tested); κ = 1 at Fr ≪ β* is a steep weakening (F falls by F_s − G over Fr ≈ 0.02).',
            "", '`static_dynamic` (`python scripts/retrogressive_wave.py --static-dynamic`: the same layer, static friction F_s(1) of the law above, dynamic friction S μ1 = 3.44 < G = 4.24; head x_b at t = 2 and 6 and its speed between them; largest u in the flow):',
            "", *retrogressive_wave.static_dynamic_lines(),
            "", "Inviscid the head runs at the sound speed √h0 = 1 (1.019 at 80 cells/lock, converging), as in the inviscid section, and the flow behind keeps accelerating (largest u 2.96 → 3.32 from t = 4 to 6): no steady flow, no travelling wave. With ν > 0 the head speed **grows with refinement without converging** (ν = 0.003: 1.23 / 1.73 / 2.73 at 20 / 40 / 80 cells/lock; ν = 0.001: 1.05 / 1.12 / 1.42): the friction drops at u = 0+ from F_s > G to S μ1 < G, so once viscosity drags a cell into motion, however little, it accelerates; in the continuum no motion can start at a finite edge (w' < 0 there), and each grid's cell size is what holds the failure back. This is the viscous model's ill-posedness for an unbounded velocity weakening at rest (as κ → 0 in `hysteresis`), not a scheme error; a continuous friction at rest (`hysteresis`, κ > 0, above) is what makes the viscous retrogressive wave exist and converge. `tests/test_retrogressive_wave.py` asserts the inviscid sonic condition (R4), the viscous profile's momentum integral (∫ h (G − F) dξ against m u + (h² − h0²)/2 − w, to 2e-5 of G h0 × width; measured 8e-7) and w = ν h^{3/2} u', c(ν) → c_0, and the solver's front at ν = 0.03 (within 0.05 % at 40 cells/lock; measured −0.004 %, −0.14 % with backward Euler; falling by more than 3 from 20; h_- within 0.01 %, measured −6e-6).",
            "", "Not done: κ = 10⁻³ (the literature's) with viscosity, where the head is no longer a regular point (the wave would leave an intermediate rest point at Fr ~ β* 2^{−1/κ}, below float64's range; the solver's behaviour there is not measured); float32; slopes and layers other than h0 = 1 on 23°; Russell et al.'s own law and numbers."]


def refailure_study_lines() -> list[str]:
    """The refailure study (scripts/refailure_study.py): its tables recomputed from the stored
    raw results (docs/refailure_study_cpu.json, docs/refailure_study_h100.json; no solving)."""
    refailure_study = sibling_script("refailure_study")
    docs = Path(__file__).resolve().parents[1] / "docs"
    cpu = refailure_study.load_records([docs / "refailure_study_cpu.json"])
    gpu = refailure_study.load_records([docs / "refailure_study_h100.json"])
    after = refailure_study.load_records([docs / "refailure_study_h200.json"])
    return ['## The refailure study (issue 29 item 4)',
            "", "`scripts/refailure_study.py` runs the issue's design: σ ∈ {0.25, 0.5, 1}°, ℓ ∈ {0.5, 2, 5} cm,\nthe laws coulomb, static_dynamic (δs − δ = 0.5°) and hysteresis, ν' ∈ {0, 0.0284}, each point\nat four grids (default 20 / 40 / 80 / 160 cells per lock), `--members` per point (default 256).\nThe case is this page's (350 µm ballotini on 18°, x0 = 0.1 m, a = 0.5, chute 6 m, δ = 19°,\n3 × the default time limit, refailure_min_rest 5). The members of a point differ only by their\nbeds; member k's bed comes from (seed 7, global index k), so it has the same unit field ξ at\nevery σ and the same δ(x) at every grid. One solve per (law, ν, grid) holds all its points'\nmembers; a member's record does not depend on its batch. `--out DIR` writes DIR/study.json,\nevery member's raw results; `--tables FILE…` recomputes and merges the tables from such files.",
            "", 'Choices, and why:',
            "", '- **hysteresis**: ζ1 = δ = 19°, ζ3 − ζ1 = 0.5° (the same static excess as static_dynamic, so\n  the two laws differ by the rate dependence), and the law\'s literature defaults for the rest\n  (ζ2 = ζ1 + 11.86°, β = β* = 0.136, Γ = 0, L = d, κ = 10⁻³; Table I measures none of them).\n  With these defaults the rate term is large (h/L ≈ 140 h/h0), so the hysteresis slumps run out\n  about 0.7 m against about 3.9 m for Coulomb friction.\n- **ν\' = 0.0284** (lock units) is |ν_GE| on 18°: the size of Gray & Edwards\' (2014) viscosity\n  with the hysteresis law\'s ζ1, ζ2, β and L (`positive_viscosity`). On 18°, below ζ1 = 19°, the\n  physical ν is negative and the closure refuses it (docs/numerics.md, "Viscosity"), so any\n  ν > 0 is a regularisation. This one has the closure\'s size one degree from ζ1: its value on\n  20° is 0.0269.\n- **ℓmin**: the bed field\'s smallest length scale (`BedFriction.smallest_scale`). The design\n  uses ℓmin = min(ℓ, 5 mm) (`--smallest-scale-mm`), which is 14 grain diameters: 5 mm for ℓ = 2\n  and 5 cm, and ℓ itself for ℓ = 0.5 cm. The package default, 1.75 mm, would need 229 cells per\n  lock for 4 cells per ℓmin. With 5 mm the bed is resolved (≥ 4 cells per ℓmin) at 80 and 160\n  cells per lock, the two finest grids. The script prints which points are not resolved there.\n- **Statistics** (`point_statistics`), per point and grid:\n  - P(refailure): the fraction of members with at least one refailure, with a 95% percentile\n    bootstrap interval over members (numpy `default_rng(2029)`, 2000 resamples; it is [0, 0]\n    when no member refails).\n  - Refailures and surges per member.\n  - The runout extension (final runout − runout at the front\'s first arrest, in whole cells),\n    with the bootstrap interval of its mean and its 10/50/90% quantiles. "extended" counts the\n    members with an extension > 0.\n  - Members at the time limit, by scripts/rough_bed_rest.py\'s classification\n    (`limit_cause_indices`). "mean": the bed\'s mean friction is below the slope. "end": a weak\n    cell at the chute end that the material reached. This study added the "reached" condition;\n    the rest table above has no member at the limit, so it does not change. "none": no bed cause.\n    With ν > 0 "none" is the viscous creep of docs/numerics.md.',
            "", "**The run on this CPU (reduced).** The subset: σ ∈ {0.5, 1}°; ℓ = 5 cm only, with\nℓmin = 12.5 mm = ℓ/4, so the bed is resolved with 5 and 10 cells per ℓmin at 40 and 80 cells\nper lock; all three laws; ν' ∈ {0, 0.0284}; grids 10 / 20 / 40 / 80; **8 members per point**\n(not 256). Float64, on the CPU of this 2-core machine, which three other jobs were also using.\nThe run was three processes side by side:",
            "", '    PYTHONPATH=. nice -n 10 .venv/bin/python scripts/refailure_study.py --members 8 --grids 10,20,40,80 \\\n        --sigmas 0.5,1 --lengths-cm 5 --smallest-scale-mm 12.5 --device cpu --precision float64 \\\n        --part 1/2 --out /tmp/rs_cpu1          # and --part 2/2 --out /tmp/rs_cpu2\n    ... --grids 80 --laws static_dynamic --viscosities positive --out /tmp/rs_cpu3\n    .venv/bin/python scripts/refailure_study.py --tables docs/refailure_study_cpu.json',
            "", "Part 2 was stopped after its 12th solve; its 13th, static_dynamic with ν > 0 at 80 cells per\nlock, ran as the third process. The solves took 1672 s in all and the run 24 minutes of wall\ntime. That is over the 15-minute aim: the viscous members creep to their time limit, and the\ntwo viscous solves at 80 cells per lock took 544 and 494 s. `docs/refailure_study_cpu.json`\nholds every member's raw results (the three files merged). The table, from `--tables`:",
            "", *refailure_study.table_lines(cpu),
            "", *refailure_study.convergence_lines(cpu),
            "", '**What moves with the grid and what converges** (8 members per point: a bootstrap interval is\n±0.3 wide at p = 0.5, so only large changes are resolved):',
            "", "- The **runout extension** is exactly 0 for coulomb and static_dynamic in every member, at every\n  grid, with and without ν: refailures never move the front. The runout median (3.69–4.02 m)\n  moves by less than 2% from 20 to 80 cells per lock. For hysteresis (ν = 0) a few members\n  extend, by up to 2.65 cm at 20 cells per lock and by at most 0.20 cm at the 90% quantile at 80.\n  The mean is 1.06 / 0.09 / 0.06 cm at 20 / 40 / 80 for σ = 1°, shrinking with the grid.\n- **P(refailure)**, inviscid, is the same at 40 and 80 cells per lock, the two grids that resolve\n  this bed: coulomb 0.88 and 1.00 at σ = 0.5° and 1°, static_dynamic 0.62 and 1.00. At 10 and 20\n  cells per lock it is lower (0.12–0.75). Hysteresis moves from 0.25 to 0.38 and from 1.00 to\n  0.88, within its intervals.\n- **Refailures per member do not converge.** They grow 2.1–2.7× with the doubling from 40\n  to 80 cells per lock: coulomb 13 → 31 and 36 → 88, static_dynamic 3.6 → 7.5 and 20 → 52,\n  hysteresis at σ = 1° 6.3 → 18. These are repeated small events on the resolved bed steps.\n  Each one remobilises a few cells and never moves the front. Surges per member (1–10) do not\n  converge cleanly either.\n- **With ν' = 0.0284** refailure is rare. At 80 cells per lock P is 0.25 for coulomb and 0 for\n  static_dynamic and hysteresis, with ≤ 0.75 refailures per member. But 4–8 of 8 coulomb and\n  static_dynamic members reach the time limit with no bed cause, which is the viscous creep of\n  docs/numerics.md. The number grows with the grid: 2–7 of 8 at 20 cells per lock, 6–8 at 40,\n  4–8 at 80. Their P counts only refailures within the limit, and a creeping deposit's cells\n  rarely rest the 5 time units that make them deposited. Hysteresis members with ν > 0 all\n  arrest, and none refails.\n- Inviscid coulomb and static_dynamic have one to three members at the limit at 40–80 cells per\n  lock, with no bed cause.",
            "", '**Item 5: does a rough bed\'s refailure significantly extend the flow?** Not in this model, at\nthis reduced size. Refailure is common on the resolved bed (P ≈ 0.6–1 at σ = 0.5–1°, ν = 0),\nbut it is local: the front never moves again under Coulomb or static–dynamic friction. The\nextension is exactly 0 in all 8 members of every point and grid, against runouts of about 3.9 m.\nHysteresis extends a front by 0.06 cm on average at 80 cells per lock, against a runout of\n0.71 m. Viscosity removes refailure almost entirely. Hogg\'s 350 µm ballotini on 18° show a wave\nthat reworks the deposit and "significantly" extends the flow. No setting here shows a front\nmoving after its first arrest by more than 2.65 cm (one hysteresis member at 20 cells per lock).\nCaveats:\n- 8 members per point: an extension in a few per cent of members would be missed.\n- Only ℓ = 5 cm was run, with ℓmin = 12.5 mm, not the design\'s 5 mm.\n- t_max is 3 × the default.\n- The hysteresis parameters are glass-bead defaults.\n- The bed here is a static friction field, not the localized slip events Hogg postulates.\n  `BedFriction`\'s slip events exist but are not part of this design.',
            "", '**On a GPU: 256 members per point, inviscid, σ ∈ {0.5, 1}°, ℓ = 2 cm, four grids** (NVIDIA\nH100 80GB HBM3, Warp 1.19.0, float64, cell shape; 480 s for 12 solves of 512 members, the\nfirst 90 s of it compiling; raw results `docs/refailure_study_h100.json`):\n`python scripts/refailure_study.py --device cuda --viscosities 0 --sigmas 0.5,1 --lengths-cm 2\n--members 256 --grids 20,40,80,160 --out DIR`. ℓmin = 5 mm, so the bed is resolved at 80 and 160\ncells per lock (4 and 8 cells per ℓmin).',
            "", *refailure_study.table_lines(gpu),
            "", *refailure_study.convergence_lines(gpu),
            "", '- **The runout extension is 0 for coulomb and static_dynamic in all 256 members at every\n  grid**, the bed resolved or not; the median runout (4.06–4.11 m) moves by 1% from 20 to 160\n  cells per lock. Hysteresis extends some fronts on the coarse grids and less under\n  refinement: at σ = 1° the mean extension falls 0.66 / 0.20 / 0.04 / 0.02 cm at 20 / 40 / 80\n  / 160 cells per lock (members extended 94 / 71 / 47 / 22 of 256), at σ = 0.5° it is 0.00 at\n  80 and 160. So the extensions that exist are numerical and vanish as the grid resolves the\n  bed.\n- **P(refailure) converges on the resolved grids for coulomb and static_dynamic**: 0.79 → 0.82\n  (σ = 0.5°) and 1.00 → 1.00 (σ = 1°) for coulomb, 0.90 → 0.95 and 0.96 → 1.00 for\n  static_dynamic, from 80 to 160 cells per lock, each within or near the other\'s interval.\n  Hysteresis\'s P still rises (0.37 → 0.47, 0.70 → 0.79).\n- **Refailures per member do not converge**: they grow 2.6–3.2× from 80 to 160 cells per lock\n  (coulomb at σ = 1°: 59 → 175). Each event remobilises a few cells on a weak step of the bed\n  and none moves the front; their number counts grid-scale events, not a physical quantity.\n  Members at the time limit grow with the grid too (coulomb at σ = 1°: 26 → 97 of 256 at 80 →\n  160 cells per lock), none with a bed cause. They are not a creep (docs/numerics.md, "Rough-bed members at the\n  time limit with no bed cause"): either a two-cell cycle in which a film pours into a resting\n  neighbour that fails by 1e-7 of its bound and HLL returns the mass, bit for bit, or a\n  deposit at its friction bound that keeps failing and re-arresting, feeding odd–even pairs\n  and single-cell towers the resting pressure cannot see, longer on finer grids; which\n  members of this slow tail reach the limit is decided by round-off (the CPU and the H100\n  differ in 15 of 26 at 80 cells per lock).\n- The cost model overestimated every 160-cell solve by 2.3× (129.5 s and 165.1 s against\n  303 s): `meta.solves` of the JSON holds each solve\'s seconds and steps.',
            "", "**Item 5, from the 256-member run.** On a resolved bed with σ up to 1° (δ(x) < θ on 16% of it),\nrefailure is nearly certain and never extends the flow under Coulomb or static–dynamic\nfriction: the front's position after its first arrest is its final one, in every one of 2 × 2\n× 256 members at each of four grids. Under the hysteresis law the extensions shrink to 0.02 cm\non the finest grid. The significant extension Hogg reports for 350 µm ballotini on 18° is not\nproduced by a static random bed friction in the shallow-layer model; the other candidates of\nthe paper (slip events on the bed, `BedFriction`'s slip drops, not in this design; a friction\nthat depends on the deposit's history) remain open, and the viscous members (CPU table above)\ncreep to the time limit too often for a verdict. Counted by strength (2026-12-22; docs/numerics.md, \"How strong are the refailures\",\n`Rheology.refailure_min_discharge`): about 95% of the coulomb refailures at 80 cells per lock move\nwith a discharge below 1e-3 h0 (K g cos θ h0)^(1/2), creep of a deposit at its bound; above 1e-2\ncoulomb and static_dynamic have almost none (P 0.00–0.09 at 80 cells per lock), and only the\nhysteresis law refails, with P still rising from 40 to 80 (CPU, 16–32 members).",
            "", *after_margin_lines(gpu, after)]


def after_margin_lines(before: list[dict], after: list[dict]) -> list[str]:
    """The GPU study rerun after the static friction margin (docs/numerics.md, "Kind A: the
    static friction margin"): P(refailure) and the extension, and the members at the time limit
    with no bed cause before and after, per point and grid."""
    refailure_study = sibling_script("refailure_study")
    def limits(records):
        return {(refailure_study._point_key(r), r["cells_per_lock"]):
                refailure_study.point_statistics(r)["limit"][2] for r in records}
    was, now = limits(before), limits(after)
    grids = sorted({g for _, g in now})
    lines = [f"| σ [°] | law | no-cause members at the time limit at {' / '.join(map(str, grids))} cells/lock, before → after |",
             "|---|---|---|"]
    for key in sorted({k for k, _ in now}, key=lambda k: (refailure_study.LAWS.index(k[2]), k[0])):
        cells = " / ".join(f"{was.get((key, g), '·')} → {now[(key, g)]}" for g in grids)
        lines.append(f"| {key[0]:g} | {key[2]} | {cells} |")
    return ['**After the static friction margin** (2026-12-21 evening; docs/numerics.md, "Kind A: the static\nfriction margin"): the same command on an NVIDIA H200 (Warp 1.19.0, float64, cell shape; 395 s in\ntwo parts, `--part 1/2` and `2/2`; raw results `docs/refailure_study_h200.json`). P(refailure) and\nthe mean extension:',
            "", *refailure_study.convergence_lines(after),
            "", *lines,
            "", "The margin ends the two-cell cycles (kind A): Coulomb friction at σ = 1° has 16 and 78 members\nat the limit at 80 and 160 cells per lock instead of 26 and 97. It leaves the stick-slip cascade\n(kind B), which is nearly all of static_dynamic's (30 and 75 of 256 at σ = 1°) and most of what\nremains for Coulomb: **members at the time limit with no physical cause still grow with the grid**,\nand that still blocks this study's done-when. Every other statistic moved within its interval\n(P(refailure) by at most 0.02; extensions 0 for coulomb and static_dynamic in every member;\nhysteresis's P 0.47 and 0.78 at 160 cells per lock, still rising with the grid)."]


def run(members_per_setting: int, cells: int):
    case = SlumpCase.from_material("ballotini-350", 18.0, area=0.005, aspect_ratio=0.5,
                                   chute_length=6.0)
    settings = list(itertools.product(SIGMAS, LENGTHS, GAPS))
    n = len(settings) * members_per_setting
    sigma = np.repeat([s[0] for s in settings], members_per_setting)
    length = np.repeat([s[1] for s in settings], members_per_setting) / case.lock_length
    gap = np.repeat([s[2] for s in settings], members_per_setting)
    members = MemberParameters.from_cases([case] * n)
    members = MemberParameters(members.gravity_term, members.friction_term, members.domain_length,
                               members.t_max * 3)
    S = case.lock_length / (case.K * case.lock_height)
    bed = BedFriction(std_deg=sigma, length=length, delta_mean_deg=case.delta_deg, scale=S,
                      covariance="exponential", seed=SEED, member_index=np.arange(n),
                      smallest_scale=SMALLEST_SCALE / case.lock_length)
    closure = ClosureParameters.static_dynamic(S, np.full(n, case.delta_deg), case.delta_deg + gap)
    start = time.perf_counter()
    r = solve(members, Numerics(cells_per_lock=cells), device="cpu",
              rheology=Rheology(law="static_dynamic", refailure_min_rest=MIN_REST), closure=closure,
              bed=bed)
    log.info("%d members (%d settings) in %.1f s; eps = %.3f", n, len(settings),
             time.perf_counter() - start, case.eps)
    return case, settings, r


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=12, help="members per setting")
    parser.add_argument("--cells", type=int, default=10, help="cells per lock length")
    parser.add_argument("--out", default="docs")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    case, settings, r = run(args.members, args.cells)
    k = args.members
    x0 = case.lock_length
    rows = []
    for j, (sigma, ell, gap) in enumerate(settings):
        sl = slice(j * k, (j + 1) * k)
        refailed = r.refailure_count[sl] > 0
        p = refailed.mean()
        ext = r.runout_extension[sl] * x0
        rows.append(dict(sigma=sigma, ell=ell, gap=gap, p=p, se=np.sqrt(p * (1 - p) / k),
                         events=r.refailure_count[sl].mean(),
                         ext_mean=np.nanmean(ext), ext_q=np.nanquantile(ext, [0.1, 0.5, 0.9]),
                         x_start=np.nanmedian(r.x_refailure[sl]) * x0 if refailed.any() else np.nan,
                         t_start=np.nanmedian(r.t_refailure[sl]) * float(case.scales.time)
                         if refailed.any() else np.nan,
                         up=np.nanmedian(r.refailure_distance_upslope[sl]) * x0 if refailed.any() else np.nan,
                         down=np.nanmedian(r.refailure_distance_downslope[sl]) * x0 if refailed.any() else np.nan,
                         peak=np.mean(np.isfinite(r.deposit_peak_x[sl])),
                         status=dict(zip(*np.unique(r.status_names()[sl], return_counts=True))),
                         ext=ext))

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ell, gap in itertools.product(LENGTHS, GAPS):
        sel = [q for q in rows if q["ell"] == ell and q["gap"] == gap]
        ax1.errorbar([q["sigma"] for q in sel], [q["p"] for q in sel], [q["se"] for q in sel],
                     marker="o", capsize=3, label=f"l = {ell} m, δs−δ = {gap}°")
    ax1.set_xlabel("σ of δ(x) [deg]"); ax1.set_ylabel("P(refailure)"); ax1.set_ylim(-0.05, 1.05)
    ax1.legend(fontsize=8)
    labels = [f"σ{q['sigma']} l{q['ell']} g{q['gap']}" for q in rows]
    ax2.boxplot([q["ext"][np.isfinite(q["ext"])] for q in rows], tick_labels=labels)
    ax2.tick_params(axis="x", rotation=90, labelsize=7)
    ax2.set_ylabel("runout extension after first arrest [m]")
    fig.suptitle(f"350 µm ballotini on 18° (ε = {case.eps:.3f}), {k} members per setting")
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "refailure.png", dpi=120)

    lines = [
        "# Refailure on a rough bed: 350 µm ballotini on 18° (issue 7)",
        "",
        f"Generated by `scripts/refailure.py` ({k} members per setting, {args.cells} cells per lock"
        f" length, CPU). Lock: area 0.005 m² per unit width, a = 0.5 (x0 = {x0:.3f} m), chute 6 m;"
        f" δ̄ = 19°, φ = 22.5° (Table I), ε = {case.eps:.3f}. Bed: δ(x) = δ̄ + σ ξ(x), ξ with"
        " exponential covariance exp(−r/l), one field per member (seed 7, global member index);"
        " friction law static_dynamic (material at rest needs tan(δ(x) + δs − δ)).",
        "",
        *BED_MODEL,
        "",
        *bed_grid_lines(),
        "",
        "Against the grid, on these converged beds (`scripts/refailure_grid.py 64 10,20,40,80`: the"
        " same 64 members, σ = 0.5°, l = 0.02 m, δs = δ, CPU, about 8 minutes). With every event"
        " counted (before issue 16, item 2) P(refailure) was 0.72 / 0.95 / 0.98 / 1.00 and mean"
        " events per member 8.8 / 16 / 26 / 30 at 10 / 20 / 40 / 80 cells/lock. Counting as"
        " refailures only events after the front's first arrest (events before it are surges,"
        " `surge_count`): P(refailure) 0.23 / 0.44 / 0.41 / 0.33 (± 0.06), mean refailures per"
        " member 7.2 / 7.2 / 12.6 / 12.0 (median 0: a few members flicker many times), mean surges"
        " 1.6 / 8.8 / 13.2 / 17.9, members at the time limit 16 / 24 / 33 / 39. Between 40 and 80"
        " cells/lock P(refailure) still moves by 0.08, more than its standard error: the remaining"
        " grid dependence is the scheme's approximate arrest at resting/moving interfaces (issue 15,"
        " docs/numerics.md) and the missing depth and mass thresholds (issue 16, item 2), so the"
        " table below is a 10-cells-per-lock snapshot, not a converged statistic.",
        "",
        "These grid numbers predate issue 24's resting-face flux (no mass out of a resting cell,"
        " docs/numerics.md) and its causality rule. Repeated with both (2026-12-20, the same"
        " command, 172 s on 2 cores): P(refailure) 0.08 / 0.34 / 0.55 / 0.69 (± 0.03-0.06), mean"
        " refailures per member 0.11 / 0.70 / 2.97 / 9.20, mean surges 2.6 / 5.3 / 8.3 / 12.7,"
        " members at the time limit 0 / 0 / 0 / 0 at 10 / 20 / 40 / 80 cells/lock. Every member"
        " now finishes, but P(refailure) still grows with the grid, and so does the bed the grids"
        " see: weak patches per lock length 0.11 / 0.20 / 0.32 / 0.46 (mean length 1.4 / 0.95 /"
        " 0.67 / 0.49 cm), since the exponential bed field converges only once dx <= l_min (160"
        " cells/lock here). A converged study needs the bed resolved on the finest grids and the"
        " regularised model of issue 29.",
        "",
        *rest_lines(),
        "",
        *linear_stability_lines(),
        "",
        *retrogressive_lines(),
        "",
        *retrogressive_viscous_lines(),
        "",
        *deposition_wave_lines(),
        "",
        *refailure_study_lines(),
        "",
        "## Refailure statistics",
        "",
        f"Refailure = a deposited cell (at rest ≥ {MIN_REST:g} time units after moving) moving again after"
        " the front's first arrest (before it: a surge, not counted here); runout"
        " extension = final threshold runout − runout_first_arrest, the threshold runout when the"
        " front cell (last cell deeper than 10⁻³ h0) first stayed put for the same rest time with"
        " no wet cell at or beyond it moving (a sub-threshold film still moving beyond a resting"
        " front cell drains it: counting that front as arrested gave extensions of −1 to −3 cells"
        " in members that never arrested). NaN (left out of the statistics) where the front never"
        " arrested before the time limit.",
        "",
        "![refailure](refailure.png)",
        "",
        "| σ [°] | l [m] | δs−δ [°] | P(refail) ± se | events/member | extension mean [m] |"
        " 10/50/90% [m] | start x [m] | start t [s] | upslope / downslope reach [m] |"
        " interior max | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for q in rows:
        lines.append(
            f"| {q['sigma']} | {q['ell']} | {q['gap']} | {q['p']:.2f} ± {q['se']:.2f} | {q['events']:.2f} |"
            f" {q['ext_mean']:.3f} | {' / '.join(f'{v:.3f}' for v in q['ext_q'])} | {q['x_start']:.2f} |"
            f" {q['t_start']:.2f} | {q['up']:.2f} / {q['down']:.2f} | {q['peak']:.2f} |"
            f" {', '.join(f'{a}: {b}' for a, b in q['status'].items())} |")
    lines += [
        "",
        "## Reading the table (and its limits)",
        "",
        "* σ = 0 never refails (the smooth-bed deposit of the core model); σ = 0.25° rarely or never"
        " does (δ(x) < θ needs ξ < −4), and static friction above the dynamic value (δs − δ = 0.5°)"
        " suppresses refailure further.",
        "* The diagnosis in the next bullet (its member counts) was made with the earlier per-cell"
        " bed field of issue 7, before the bed became grid-independent; the mechanism is unchanged.",
        "* From σ = 0.5° (δ̄ − θ = 1° = 2σ, so a few percent of the bed has δ(x) < θ) most"
        " members refail, repeatedly (events/member). Members that did not arrest used to be"
        " most of them (11 of 12 at σ = 0.5°, l = 0.02 m, δs − δ = 0): diagnosed from"
        " snapshots (time series of the moving cells and the mass in them), that was numerical."
        " Isolated cells on patches with δ(x) < θ, between resting neighbours, sat at a fixed"
        " point of the scheme with q ≠ 0 (|u| ~ 10⁻³–10⁻², in 1–5 cells holding 10⁻⁴–10⁻² of"
        " the mass) and every depth unchanged bit for bit for hundreds of time units: HLL's"
        " numerical viscosity against the pinned neighbours balanced the excess of gravity over"
        " friction, and its mass diffusion cancelled the advection (face mass fluxes ~10⁻¹⁹)."
        " In the continuum that material would slide a little and pile up against the resting"
        " deposit downslope. The solver now declares a member arrested (reason no_mass_moving,"
        " t_stop = start of the steady depths) once no depth has changed for"
        " Rheology.steady_depth_time = 10 time units; the deposit is static by construction and"
        " plain slumps are unchanged bit for bit. That arrests 7 of those 11 (limit_reached 11 →"
        " 4 of 12 in that setting at 10 cells per lock; 52 → 33 of 64 members with δ ~ N(19°, 0.5°)). The rest still reach the time"
        " limit: their depths keep changing, either converging to such a fixed point too slowly"
        " (changes of 10⁻¹³–10⁻⁸ h0 over the last 300 time units) or still redistributing"
        " 10⁻⁴ of the mass on longer weak patches, or (members with δ close to θ) draining off"
        " the chute end. For those the runout extension is measured at the time limit, and the"
        " probability of refailure is the probability within that time. σ = 1° (δ(x) < θ on"
        " about 16% of the bed) was not diagnosed: most members still reach the limit.",
        "* 'interior max' is the fraction of members whose deposit rises above its upslope minimum"
        " by more than 10⁻³ h0 anywhere: on any rough bed it is 1, so the tolerance is too strict"
        " to pick out the wave-like deposits of Fig. 6; a prominence threshold relative to h_inf"
        " would be the next step.",
        "* Reach: median distance the remobilised region spread upslope / downslope of the first"
        " remobilised cell; refailure starts near the back wall, where the layer first comes to rest.",
    ]
    (out / "refailure.md").write_text("\n".join(lines) + "\n")
    log.info("wrote %s", out / "refailure.md")


if __name__ == "__main__":
    main()
