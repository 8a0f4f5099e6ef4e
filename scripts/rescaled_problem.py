"""Convergence study of the rescaled arrest problem; writes docs/theory.md and docs/fig2_rescaled.png.

    python scripts/rescaled_problem.py            # full study (a few minutes on one core)
    python scripts/rescaled_problem.py --quick    # coarse, seconds (used by the tests)
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from slumpwarp.theory import analytic as an  # noqa: E402
from slumpwarp.theory import rescaled as rs  # noqa: E402

log = logging.getLogger("rescaled_problem")

PAPER = {"T_s": 1.278, "H0_s": 1.476, "h_inf_coefficient": 1.155}
QUANTITIES = ("T_s", "H0_s", "h_inf_coefficient")
LABELS = {"T_s": "T_s", "H0_s": "Ĥ(0,T_s)", "h_inf_coefficient": "Ĥ(0,T_s)/T_s"}


@dataclass(frozen=True)
class Study:
    """Which runs make up the study."""

    cell_widths: tuple[float, ...]  # grid refinement at T0_reference, coarse to fine
    T0_reference: float
    start_times: tuple[float, ...]  # T0 refinement at cell_width_for_T0, large to small
    cell_width_for_T0: float
    figure_cell_width: float
    checks: bool  # CFL and domain-length sensitivity runs


FULL = Study(cell_widths=(0.02, 0.01, 0.005, 0.0025), T0_reference=0.005,
             start_times=(0.04, 0.02, 0.01, 0.005, 0.0025), cell_width_for_T0=0.005,
             figure_cell_width=0.005, checks=True)
QUICK = Study(cell_widths=(0.08, 0.04, 0.02), T0_reference=0.04, start_times=(0.08, 0.04, 0.02),
              cell_width_for_T0=0.04, figure_cell_width=0.04, checks=False)


def timed_arrest(**numerics) -> tuple[rs.RescaledArrest, float]:
    start = time.perf_counter()
    arrest = rs.find_arrest(rs.RescaledNumerics(**numerics))
    return arrest, time.perf_counter() - start


def reflected_characteristic_table(times=(1.5, 2.0, 4.0, 8.0, 27.0)) -> list[tuple[float, float, float, float]]:
    """C+ from the wall at t = 1 integrated through the Ritter fan (RK4, dt = 1e-3)."""
    rows, t, x, dt = [], 1.0, 0.0, 1e-3

    def speed(x, t):
        fan = an.ritter_fan(x, t)
        return float(fan.u + np.sqrt(fan.h))

    for target in times:
        while t < target - 1e-12:
            step = min(dt, target - t)
            k1 = speed(x, t)
            k2 = speed(x + 0.5 * step * k1, t + 0.5 * step)
            k3 = speed(x + 0.5 * step * k2, t + 0.5 * step)
            k4 = speed(x + step * k3, t + step)
            x += step * (k1 + 2 * k2 + 2 * k3 + k4) / 6
            t += step
        rows.append((target, x, 1 + 2 * target - 3 * target ** (1 / 3), 1 + 2 * target - 3 * target ** (2 / 3)))
    return rows


def plot_profiles(profiles: rs.RescaledProfiles, arrest: rs.RescaledArrest, y_max: float = 4.0):
    """Fig. 2: Hh(y, T) and V(y, T) = Q/Hh; the arrest profile thick."""
    figure, (ax_h, ax_v) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    shown = profiles.y <= y_max
    for k, T in enumerate(profiles.T):
        final = k == len(profiles.T) - 1
        style = dict(color="k" if final else plt.cm.viridis(T / 1.3), lw=2.5 if final else 1.2)
        label = f"T = T_s = {T:.4f}" if final else f"T = {T:.1f}"
        ax_h.plot(profiles.y[shown], profiles.H_hat[k, shown], label=label, **style)
        ax_v.plot(profiles.y[shown], profiles.V[k, shown], **style)
    near_wall = profiles.y <= 1.0
    ax_v.plot(profiles.y[near_wall], -profiles.y[near_wall], "k:", lw=1, label="V = -y (U = 0)")
    ax_h.set(xlabel="y = X/T", ylabel="Ĥ = T H", title="rescaled depth")
    ax_v.set(xlabel="y = X/T", ylabel="V = Q/Ĥ = U - y", title="rescaled relative velocity")
    ax_h.legend(fontsize=8)
    ax_v.legend(fontsize=8)
    figure.suptitle(f"Eqs. 2.18-2.19, dy = {arrest.cell_width}, T0 = {arrest.T0}")
    return figure


def format_table(rows, header) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(rows_i) + " |" for rows_i in rows]
    return "\n".join(lines)


def run_study(study: Study, output: Path) -> None:
    output.mkdir(parents=True, exist_ok=True)
    grid_runs = [timed_arrest(cell_width=dy, T0=study.T0_reference) for dy in study.cell_widths]
    grid = [a for a, _ in grid_runs]
    by_T0 = {}
    for T0 in study.start_times:
        reuse = [a for a in grid if a.cell_width == study.cell_width_for_T0 and a.T0 == T0]
        by_T0[T0] = (reuse[0], 0.0) if reuse else timed_arrest(cell_width=study.cell_width_for_T0, T0=T0)
    start_runs = [by_T0[T0] for T0 in study.start_times]
    starts = [a for a, _ in start_runs]
    reference_at_T0_width = by_T0.get(study.T0_reference)
    if reference_at_T0_width is None:
        reference_at_T0_width = timed_arrest(cell_width=study.cell_width_for_T0, T0=study.T0_reference)
    reference_at_T0_width = reference_at_T0_width[0]

    estimates = {}
    for q in QUANTITIES:
        in_dy = rs.richardson([getattr(a, q) for a in grid], [a.cell_width for a in grid])
        in_T0 = rs.richardson([getattr(a, q) for a in starts], list(study.start_times))
        T0_shift = in_T0.extrapolated - getattr(reference_at_T0_width, q)
        estimates[q] = (in_dy, in_T0, in_dy.extrapolated + T0_shift, in_dy.error_bar + in_T0.error_bar)

    checks = []
    if study.checks:
        base = dict(cell_width=study.cell_width_for_T0, T0=study.T0_reference)
        reference = reference_at_T0_width
        for label, change in (("CFL 0.25 instead of 0.5", dict(cfl=0.25)),
                              ("domain margin 3 instead of 1", dict(domain_margin=3.0))):
            varied, _ = timed_arrest(**base, **change)
            checks.append((label, varied.T_s - reference.T_s, varied.h_inf_coefficient - reference.h_inf_coefficient))

    arrest, profiles = rs.arrest_profiles(rs.RescaledNumerics(cell_width=study.figure_cell_width,
                                                              T0=study.T0_reference))
    figure = plot_profiles(profiles, arrest)
    figure.savefig(output / "fig2_rescaled.png", dpi=120)
    plt.close(figure)

    write_report(output / "theory.md", study, grid_runs, start_runs, estimates, checks)
    for q in QUANTITIES:
        _, _, value, error = estimates[q]
        log.info("%s = %.5f +- %.5f (paper %.3f)", q, value, error, PAPER[q])


def write_report(path: Path, study, grid_runs, start_runs, estimates, checks) -> None:
    grid = [a for a, _ in grid_runs]
    grid_rows = []
    for k, (a, seconds) in enumerate(grid_runs):
        orders = []
        for q in QUANTITIES:
            if k >= 2:
                values = [getattr(b, q) for b in grid[k - 2:k + 1]]
                orders.append(f"{rs.richardson(values, [b.cell_width for b in grid[k - 2:k + 1]]).observed_order:.2f}")
            else:
                orders.append("")
        grid_rows.append([f"{a.cell_width:g}", f"{a.n_cells}", f"{a.n_steps}", f"{a.T_s:.6f}", f"{a.H0_s:.6f}",
                          f"{a.h_inf_coefficient:.6f}", " / ".join(o for o in orders if o) or "",
                          f"{a.T_s_wall_gradient:.5f}", f"{seconds:.1f}"])
    start_rows = [[f"{a.T0:g}", f"{a.cell_width:g}", f"{a.domain_length:.2f}", f"{a.T_s:.6f}", f"{a.H0_s:.6f}",
                   f"{a.h_inf_coefficient:.6f}"] for a, _ in start_runs]
    estimate_rows = []
    for q in QUANTITIES:
        in_dy, in_T0, value, error = estimates[q]
        deviation = PAPER[q] - value
        estimate_rows.append([LABELS[q], f"{in_dy.extrapolated:.6f} ± {in_dy.error_bar:.1e} (p = {in_dy.observed_order:.2f})",
                              f"{in_T0.extrapolated - in_T0.values[-1]:+.1e} ± {in_T0.error_bar:.1e} (p = {in_T0.observed_order:.2f})",
                              f"**{value:.5f} ± {error:.1e}**", f"{PAPER[q]}", f"{deviation:+.4f} ({100 * deviation / value:+.2f} %)"])
    characteristic_rows = [[f"{t:g}", f"{x:.8f}", f"{one_third:.8f}", f"{two_thirds:.6f}"]
                           for t, x, one_third, two_thirds in reflected_characteristic_table()]
    T_s = estimates["T_s"][2]
    coefficient = estimates["h_inf_coefficient"][2]
    text = f"""# Theory: exact solutions and the rescaled arrest problem

Generated by `scripts/rescaled_problem.py`{' --quick (coarse: not the converged numbers)' if not study.checks else ''};
code in `slumpwarp/theory/analytic.py` and `slumpwarp/theory/rescaled.py`, tests in
`tests/test_analytic.py` and `tests/test_rescaled.py`. Units are the paper's
dimensionless ones (Sec. II A).

## 1. Result: arrest at the back wall

| quantity | grid-Richardson at T0 = {study.T0_reference:g} | T0 -> 0 correction | estimate | paper | paper − ours |
|---|---|---|---|---|---|
{chr(10).join('| ' + ' | '.join(r) + ' |' for r in estimate_rows)}

So t_s = {T_s:.4f}/eps^2 and **h_inf = {coefficient:.4f} eps^2** (paper: 1.278/eps^2 and 1.155 eps^2).
The coefficient agrees with the paper's to its three printed figures; our T_s
and Ĥ(0,T_s) are both about 1 % below the paper's. The two discrepancies are one
and the same: near the arrest Ĥ(0,T) ≈ c T with c = Ĥ(0,T_s)/T_s stationary
(T_s is the minimum of H(0,T) = Ĥ/T), so an error ΔT in the arrest time moves
Ĥ(0,T_s) by c ΔT and leaves c unchanged to second order:
c × (1.278 − {T_s:.4f}) = {coefficient * (1.278 - T_s):.4f}, against 1.476 − {estimates['H0_s'][2]:.4f}
= {1.476 - estimates['H0_s'][2]:.4f}. The paper's pair (1.278, 1.476) lies on our curve Ĥ(0,T),
about {1.278 - T_s:.3f} late. Locating the zero of ∂V/∂y + 1 at y = 0 from grid values,
as the paper describes, converges only at first order (column "T_s from V_y"
below: it approaches our T_s from above as the grid is refined) — a plausible
origin of a late T_s in a Lax–Wendroff computation. We trust ours because the
three grid refinements show a clean observed order near 2, the T0-dependence is
measured and removed, and two different arrest criteria converge to the same T_s.

The error bar is the sum of the grid error bar (|Richardson − finest|, or the
spread of the last two Richardson estimates, whichever is larger) and the
T0 error bar (the same, for the T0 refinement).

### Grid refinement (T0 = {study.T0_reference:g}, CFL 0.5)

{format_table(grid_rows, ["dy", "cells", "steps", "T_s", "Ĥ(0,T_s)", "Ĥ(0,T_s)/T_s", "observed order (T_s / Ĥ / coef.)", "T_s from V_y(0)=−1", "seconds"])}

### Start-time refinement (dy = {study.cell_width_for_T0:g})

The run starts at T0 from the exact outer state Ĥ = 2/π, V = −T0/2, which
misses the wall layer of size O(T0^(3/2)) that builds up for T < T0; the
results converge like T0^(3/2) (observed orders p in the first table) and the
extrapolated T0 -> 0 correction is applied.

{format_table(start_rows, ["T0", "dy", "domain Y", "T_s", "Ĥ(0,T_s)", "Ĥ(0,T_s)/T_s"])}
"""
    if checks:
        text += "\n### Other numerical parameters (dy = {:g}, T0 = {:g})\n\n".format(study.cell_width_for_T0, study.T0_reference)
        text += format_table([[label, f"{dT:+.1e}", f"{dc:+.1e}"] for label, dT, dc in checks],
                             ["change", "ΔT_s", "Δ coefficient"]) + "\n"
    text += f"""
## 2. The rescaled equations (2.18–2.19), derived again

With X = eps x, T = eps^2 t, U = u/eps, H = h/eps^2, eqs. 2.8–2.9 become
H_T + (UH)_X = 0, U_T + U U_X + H_X = −1 (2.15–2.16). Put y = X/T, Ĥ = T H,
V = U − y, Q = Ĥ V; then ∂_X = T^(-1) ∂_y and ∂_T|_X = ∂_T|_y − (y/T) ∂_y.

* Mass: T H_T = Ĥ_T − Ĥ/T − (y/T) Ĥ_y and T (UH)_X = (UĤ)_y / T with
  UĤ = Q + yĤ, so (UĤ)_y = Q_y + Ĥ + y Ĥ_y; the Ĥ/T and yĤ_y/T terms cancel:
  **Ĥ_T = −Q_y/T** (2.18).
* Momentum: U_T|_X = V_T − (y/T)(1 + V_y), U U_X = (y + V)(1 + V_y)/T and
  H_X = Ĥ_y/T^2, so V_T = −(1/T)(V + V V_y + Ĥ_y/T + T). With Q_T = Ĥ_T V + Ĥ V_T
  and (Q²/Ĥ)_y = V Q_y + Ĥ V V_y: **Q_T = −(1/T)(Q + (Q²/Ĥ + Ĥ²/(2T))_y + TĤ)** (2.19).
* Boundary: U(0) = 0 gives V(0) = 0, Q(0,T) = 0; H_X(0) = −1 gives
  Ĥ_y(0,T) = −T². Matching (2.17) gives Ĥ -> 2/π, Q -> 0 as T -> 0.
* Arrest: ∂V/∂y = −1 at y = 0 ⇔ U_X(0) = 0 ⇔ Q_y(0) = −Ĥ(0) ⇔ Ĥ_T(0) = Ĥ(0)/T
  ⇔ H_T(0,T) = 0. The wall depth then freezes at h_inf = eps² H(0,T_s) =
  eps² Ĥ(0,T_s)/T_s, confirming the relation between 1.476/1.278 = 1.155.

The printed 2.18–2.19 and their boundary and initial conditions are correct;
we found no misprint there.

Structure used by the solver: away from the wall the exact solution is the
uniform state Ĥ = 2/π, V = −T/2 (the drag-free expanding flow u = x/t
decelerated uniformly, u = x/t − eps³t/2). The wall disturbs it through a wave
travelling at dy/dT = (V + (Ĥ/T)^(1/2))/T, which reaches
y = 2(2/π)^(1/2)(T0^(-1/2) − T^(-1/2)) − (T − T0)/2; the domain extends past it,
so the far boundary carries the exact uniform state. At small T the wall layer
is linear and self-similar in ξ = y T^(1/2), with Ĥ(0,T) − 2/π ≈ 0.47 T^(3/2)
(checked in the tests).

Scheme: finite volumes, MUSCL (van Leer limiter) on (Ĥ, Q), HLL fluxes, SSP-RK3,
CFL 0.5; wall: zero mass flux, momentum flux = wall pressure Ĥ²/(2T²), ghost
cells from the boundary conditions (Ĥ continued with slope −T², Q quadratic
through Q(0) = 0). T_s is the minimum of H(0,T) = Ĥ(0,T)/T (the criterion
H_T(0) = 0), located on a degree-{rs.ARREST_FIT_DEGREE} fit of the step history over ±{rs.ARREST_FIT_HALF_WIDTH}
in T; Ĥ(0) is the third-order extrapolation of the first three cell averages.

## 3. Region of validity of eq. 2.13: the exponent is 1/3, not 2/3

The paper prints 0 < x < 1 + 2t − 3t^(2/3). The boundary of the interaction
region is the C+ characteristic that leaves the wall at t = 1 (where the head
of the Ritter rarefaction arrives). In the Ritter fan u + √h = (4 + (x−1)/t)/3,
and dx/dt = (4 + (x − 1)/t)/3 with x(1) = 0 integrates to

  **x = 1 + 2t − 3 t^(1/3)**.

Numerical integration (RK4 through `ritter_fan`, dt = 10⁻³) against the two
candidates:

{format_table(characteristic_rows, ["t", "integrated C+", "1 + 2t − 3t^(1/3)", "1 + 2t − 3t^(2/3) (printed)"])}

Eq. 2.13 itself is consistent with this: on alpha = 2 it reduces to
t = 8/(2 − β)^(3/2), which is the Ritter fan's β on x = 1 + 2t − 3t^(1/3). We
further checked that 2.13 satisfies the Euler–Poisson–Darboux equation
t_αβ = 3(t_α − t_β)/(2(α − β)) of the hodograph problem, that it matches an
independent second-order method-of-characteristics computation of the wall
reflection (errors fall 4× per halving of the characteristic spacing), that
(h, u) obtained by inverting it satisfy the PDEs, the wall condition and mass
conservation together with the fan, and that it approaches 2.14 as t grows.
Position in the interaction region: x = (u + c)t − (α/2) t(α, −α) − ¼∫_{{−α}}^{{β}} t(α, b) db.

## 4. Dam break on a friction slope

`friction_slope_fan` is the sliding-reservoir fan (Mangeney et al. 2000) in
the frame accelerated by −eps³. For Hogg's problem only its front
x_f = 1 + 2t − eps³t²/2 is exact: every other C+ characteristic of the fan
entered the moving region from the static reservoir at some t_e > 0 with
α = 2 and carries α = 2 − eps³(t − t_e) instead of the fan's 2 − eps³t, so no
interior region of the fan is exact (the error is O(eps³ t)). The edge of the
moving region obeys h_x = −eps³/(1 − σ²), u_x = σ h_x
(`moving_region_edge_gradients`); with the Ritter gradient −2/(3t) at small
times σ ≈ −1 + (3/4) eps³ t, x_e ≈ 1 − t + (3/8) eps³ t², so the rarefaction
reaches the wall at t ≈ 1 + (3/8) eps³ (asymptotic for eps³ ≪ 1, not
checked against a full solver).
"""
    path.write_text(text)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="coarse resolutions, for tests")
    parser.add_argument("--output", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    parser.add_argument("--log-level", default="INFO")
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(name)s: %(message)s")
    run_study(QUICK if args.quick else FULL, args.output)


if __name__ == "__main__":
    main()
