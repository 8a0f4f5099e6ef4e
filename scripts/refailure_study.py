"""The converged refailure study (issue 29 item 4): 350 um ballotini on 18 deg over rough beds.

    .venv/bin/python scripts/refailure_study.py [--members 256] [--grids 20,40,80,160]
        [--sigmas 0.25,0.5,1] [--lengths-cm 0.5,2,5] [--laws coulomb,static_dynamic,hysteresis]
        [--viscosities 0,positive] [--device cpu|cuda] [--precision float64|float32]
        [--part I/N] [--estimate] [--out DIR]
    .venv/bin/python scripts/refailure_study.py --tables DIR/study.json [DIR2/study.json ...]

The design: every point (sigma, l, law, nu) of the lists above, each at every grid (cells per
lock length), ``--members`` members per point. The members of a point differ only by their bed
fields: member k draws its field from (seed 7, global member index k), so member k's bed has
the same unit field xi at every sigma (a common-random-numbers design: differences between sigma
are not sampling noise of the beds) and the same function delta(x) at every grid (the bed model
of docs/refailure.md). The case is that of scripts/refailure.py: lock area 0.005 m^2 per unit
width, a = h0/x0 = 0.5 (x0 = 0.1 m), chute 6 m, delta = 19 deg, phi = 22.5 deg (Table I),
3 x the default time limit, refailure_min_rest 5 time units.

* Laws: ``coulomb``; ``static_dynamic`` with delta_s - delta = 0.5 deg; ``hysteresis``
  (Edwards et al. 2017, ClosureParameters.hysteresis) with zeta_1 = delta = 19 deg,
  zeta_3 - zeta_1 = 0.5 deg (the same static excess as static_dynamic: the two differ by the
  rate dependence), zeta_2 = zeta_1 + 11.86 deg, beta = beta_* = 0.136, Gamma = 0, L = d, kappa
  = 1e-3 (the law's literature defaults; Table I measures none of them).
* nu: 0, and "positive" = |nu_GE| on this slope, the magnitude of Gray & Edwards' (2014)
  viscosity (2/9)(L g^(1/2)/beta)(sin z/cos^(1/2) z)(tan z2 - tan z)/(tan z - tan z1) at
  z = 18 deg with the hysteresis law's z1, z2, beta, L: 0.0284 in lock units
  (positive_viscosity). On 18 deg < z1 = 19 deg Gray & Edwards' nu is negative (an
  anti-diffusion the closure refuses, docs/numerics.md "Viscosity"), so any nu > 0 here is a
  regularisation; this one has the size the physical closure has one degree from z1, on
  either side of it (its value at 20 deg is 0.0269).
* The bed: delta(x) = 19 deg + sigma xi(x), xi exponential-covariance, correlation length l,
  smallest length scale l_min = min(l, 5 mm) (``--smallest-scale-mm``): the reference grid the
  field is drawn on (BedFriction.smallest_scale, the field's smallest length scale; the
  package default is 5 grain diameters = 1.75 mm). 5 mm (14 grain diameters) for l = 2 and
  5 cm, l itself for l = 0.5 cm (l_min <= l): with it the bed is resolved, >= 4 cells per l_min,
  from 80 cells per lock (dx = 1.25 mm), where 1.75 mm would need 229.

Per point and grid (``point_statistics``): P(refailure) (at least one refailure: a deposited
cell moving again after the front's first arrest) with a 95% percentile-bootstrap interval
over members; refailures per member; surges (such events before the first arrest) per member;
the runout extension (final runout - runout at the first arrest, cm) with the bootstrap
interval of its mean and its 10/50/90% quantiles; members at the time limit per cause
(scripts/rough_bed_rest.py's classification: the bed's mean friction below the slope, a weak
cell at the chute end, or none found). The bootstrap uses numpy's default_rng(2029), 2000
resamples. ``--out DIR`` writes DIR/study.json, every member's raw results, from which
``--tables`` recomputes (and merges) the tables.

One solve per (law, nu, grid) holds all of its points' members (a member's result does not
depend on its batch: tests/test_refailure_study.py). ``--estimate`` prints the expected
device time of each solve (the cost model: STEPS_PER_CELL, CPU_MEMBER_S_80, GPU_*) and exits; ``--part I/N`` runs the I-th of N parts of
the solves, balanced by that estimate, so that a design can be split over invocations.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from slumpwarp import MemberParameters, Numerics, SlumpCase
from slumpwarp.core.errors import ParameterError
from slumpwarp.core.rheology import (JOP_MU_2_DEG, JOP_MU_S_DEG, POULIQUEN_A, POULIQUEN_BETA,
                                     BedFriction, ClosureParameters, Rheology)
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.core.status import Status
from slumpwarp.core.viscosity import GRAVITY, viscosity_scale

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rough_bed_rest import LIMIT_CAUSES, limit_cause_indices  # noqa: E402

log = logging.getLogger("refailure_study")

SIGMAS_DEG = (0.25, 0.5, 1.0)
LENGTHS_CM = (0.5, 2.0, 5.0)
LAWS = ("coulomb", "static_dynamic", "hysteresis")
GRIDS = (20, 40, 80, 160)  # cells per lock length
STATIC_EXCESS_DEG = 0.5  # delta_s - delta (static_dynamic) and zeta_3 - zeta_1 (hysteresis)
SMALLEST_SCALE_MM = 5.0  # l_min = min(l, this)
RESOLVED_CELLS = 4  # cells per l_min for a resolved bed
SEED = 7  # the beds (as scripts/refailure.py)
BOOTSTRAP_SEED = 2029
BOOTSTRAP_SAMPLES = 2000
CONFIDENCE = 0.95
MIN_REST = 5.0  # time units at rest before a cell counts as deposited (scripts/refailure.py)
T_MAX_FACTOR = 3.0  # x the default time limit (scripts/refailure.py)
SLOPE_DEG, DELTA_DEG = 18.0, 19.0
#: The cost model of --estimate and --part, from the CPU run of docs/refailure.md's study section
#: (sigma 0.5 and 1 deg, l = 5 cm, 8 members, float64). Steps per member per cell per lock (the
#: mean; the time step is CFL-bound, so steps ~ cells, but inviscid Coulomb members flicker more on
#: finer grids: 340 at 40 cells/lock, 650 at 80; viscous members mostly creep to the time limit,
#: ~920 steps per cell/lock at 3 x the default limit).
STEPS_PER_CELL = {("coulomb", False): 650, ("static_dynamic", False): 650, ("hysteresis", False): 55,
                  ("coulomb", True): 900, ("static_dynamic", True): 900, ("hysteresis", True): 25}
#: CPU seconds per member at 80 cells per lock (the same run: the member kernel on one core of a
#: 2-core machine shared with other jobs), scaled by (cells / 80)^2 (steps ~ cells, window ~ cells)
CPU_MEMBER_S_80 = {("coulomb", False): 10.0, ("static_dynamic", False): 12.6, ("hysteresis", False): 0.5,
                   ("coulomb", True): 25.0, ("static_dynamic", True): 25.0, ("hysteresis", True): 0.35}
#: CUDA: the "cell" shape launches (member, cell) over every cell of the chute each step;
#: member-cell updates per second of the H100 steps benchmark (docs/performance.md, "GPU"),
#: an upper bound on the cost here (cells beyond the wet end return at once: cell_is_idle)
GPU_CELL_UPDATES_PER_S = {"float64": 2.55e9, "float32": 4.01e9}
GPU_COMPACTION_FACTOR = 1.5  # launched / running members: stopped ones leave once half have stopped
GPU_STEP_S = 15e-6  # per step of the slowest member, launch-bound (graph replay) when few members run
CHUTE_LOCKS = 60  # chute 6 m / x0 0.1 m: cells = 60 x cells per lock
LOCK_CM = 10.0  # x0 of study_case [cm]


@dataclass(frozen=True)
class Point:
    """One setting of the design: bed sigma [deg], correlation length l [cm], law, nu (lock units)."""
    sigma_deg: float
    length_cm: float
    law: str
    viscosity: float


def study_case() -> SlumpCase:
    return SlumpCase.from_material("ballotini-350", SLOPE_DEG, area=0.005, aspect_ratio=0.5,
                                   chute_length=6.0, delta_deg=DELTA_DEG)


def positive_viscosity(case: SlumpCase) -> float:
    """|nu| of Gray & Edwards (2014) on the case's slope in lock units, with the hysteresis
    law's zeta_1 = delta, zeta_2 = zeta_1 + 11.86 deg, beta = 0.136, L = A d (A = 1): there it
    is negative (slope < zeta_1), so core.viscosity.gray_edwards_viscosity refuses it; its
    magnitude is this study's regularising nu."""
    t, t1, t2 = (math.tan(math.radians(a)) for a in
                 (case.slope_deg, case.delta_deg, case.delta_deg + JOP_MU_2_DEG - JOP_MU_S_DEG))
    zeta = math.radians(case.slope_deg)
    nu_si = (2.0 / 9.0) * POULIQUEN_A * 350e-6 * math.sqrt(GRAVITY) / POULIQUEN_BETA \
        * math.sin(zeta) / math.sqrt(math.cos(zeta)) * abs((t2 - t) / (t - t1))
    return float(nu_si * viscosity_scale(case.lock_length, case.K, case.slope_deg))


def smallest_scale_m(length_cm: float, cap_mm: float = SMALLEST_SCALE_MM) -> float:
    """l_min [m] = min(l, cap): the bed field's smallest length scale."""
    return min(length_cm * 1e-2, cap_mm * 1e-3)


def cells_per_smallest_scale(length_cm: float, cells: int, lock_length: float,
                             cap_mm: float = SMALLEST_SCALE_MM) -> float:
    return smallest_scale_m(length_cm, cap_mm) * cells / lock_length


def design(sigmas, lengths_cm, laws, viscosities) -> list[Point]:
    for law in laws:
        if law not in LAWS:
            raise ParameterError(f"law = {law!r} is not in the study; allowed: {', '.join(LAWS)}")
    for s in sigmas:
        if not 0.0 <= s <= 30.0:
            raise ParameterError(f"sigma = {s:g} deg is outside the allowed range [0, 30] degrees")
    for ell in lengths_cm:
        if not ell > 0.0:
            raise ParameterError(f"length = {ell:g} cm must be > 0")
    for nu in viscosities:
        if not nu >= 0.0:
            raise ParameterError(f"viscosity = {nu:g} must be >= 0 (lock units)")
    return [Point(float(s), float(ell), law, float(nu))
            for law in laws for nu in viscosities for s in sigmas for ell in lengths_cm]


def group_key(p: Point) -> tuple[str, float]:
    """The points one solve can hold: one law (Rheology is shared by a solve) and one nu."""
    return (p.law, p.viscosity)


def closure_for(case: SlumpCase, law: str, n: int, viscosity: float) -> ClosureParameters:
    S = ClosureParameters.friction_scale(case.lock_length, case.lock_height, case.K)
    delta = np.full(n, case.delta_deg)
    if law == "coulomb":
        closure = ClosureParameters(n_members=n)
    elif law == "static_dynamic":
        closure = ClosureParameters.static_dynamic(S, delta, delta + STATIC_EXCESS_DEG)
    else:
        closure = ClosureParameters.hysteresis(S, 350e-6 / case.lock_height, case.K, delta_1_deg=delta,
                                               delta_3_deg=delta + STATIC_EXCESS_DEG)
    return closure.with_viscosity(np.full(n, viscosity))


def solve_points(case: SlumpCase, points: list[Point], member_index: np.ndarray, cells: int,
                 device: str = "cpu", precision: str = "float64", t_max_factor: float = T_MAX_FACTOR,
                 cap_mm: float = SMALLEST_SCALE_MM,
                 min_discharge: float = 0.0) -> tuple[list[dict], dict]:
    """Solve members ``member_index`` (global indices: their beds) of each of ``points`` (one
    law and nu) at ``cells`` per lock in one solve: (per point, the members' raw records;
    the solve's timing). ``min_discharge``: Rheology.refailure_min_discharge."""
    laws = {p.law for p in points}
    if len(laws) != 1 or len({p.viscosity for p in points}) != 1:
        raise ParameterError("solve_points: the points of one solve share their law and viscosity")
    law, nu = points[0].law, points[0].viscosity
    k = member_index.size
    n = len(points) * k
    x0 = case.lock_length
    base = MemberParameters.from_cases([case] * n)
    members = MemberParameters(base.gravity_term, base.friction_term, base.domain_length,
                               base.t_max * t_max_factor)
    S = x0 / (case.K * case.lock_height)
    bed = BedFriction(std_deg=np.repeat([p.sigma_deg for p in points], k),
                      length=np.repeat([p.length_cm * 1e-2 / x0 for p in points], k),
                      delta_mean_deg=case.delta_deg, scale=S, covariance="exponential", seed=SEED,
                      member_index=np.tile(member_index, len(points)),
                      smallest_scale=np.repeat([smallest_scale_m(p.length_cm, cap_mm) / x0 for p in points], k))
    start = time.perf_counter()
    solver = SlumpSolver(members, Numerics(cells_per_lock=cells, precision=precision), device=device,
                         rheology=Rheology(law=law, refailure_min_rest=MIN_REST,
                                           refailure_min_discharge=min_discharge),
                         closure=closure_for(case, law, n, nu), bed=bed)
    r = solver.run()
    seconds = time.perf_counter() - start
    causes = limit_cause_indices(r, members, bed, cells)
    T = float(case.scales.time)
    cm = x0 * 100.0
    fields = {"refailures": r.refailure_count, "surges": r.surge_count,
              "runout_cm": r.runout * cm, "runout_first_arrest_cm": r.runout_first_arrest * cm,
              "extension_cm": r.runout_extension * cm, "t_first_arrest_s": r.t_first_arrest * T,
              "t_refailure_s": r.t_refailure * T, "x_refailure_cm": r.x_refailure * cm,
              "t_stop_s": r.t_stop * T, "t_last_discharge_s": solver.member_state.t_bulk_stop.numpy() * T,
              "t_max_s": members.t_max * T,
              "h_inf": r.h_inf, "mass_left": r.mass_left,
              "status": r.status, "reason": r.reason, "limit_cause": causes, "steps": r.steps}
    records = []
    for j, p in enumerate(points):
        rows = slice(j * k, (j + 1) * k)
        records.append({**asdict(p), "cells_per_lock": cells, "refailure_min_discharge": min_discharge,
                        "smallest_scale_mm": smallest_scale_m(p.length_cm, cap_mm) * 1e3,
                        "cells_per_smallest_scale": cells_per_smallest_scale(p.length_cm, cells, x0, cap_mm),
                        "member_index": [int(i) for i in member_index],
                        "members": {name: _listed(np.asarray(a)[rows]) for name, a in fields.items()}})
    timing = {"law": law, "viscosity": nu, "cells_per_lock": cells, "members": n, "seconds": seconds,
              "steps_max": int(r.steps.max()), "steps_sum": int(r.steps.sum())}
    log.info("%s nu=%g %d cells/lock: %d members in %.1f s (steps max %d)", law, nu, cells, n, seconds,
             timing["steps_max"])
    return records, timing


def _listed(a: np.ndarray) -> list:
    """JSON values: ints as ints, NaN as null."""
    if np.issubdtype(a.dtype, np.integer):
        return [int(v) for v in a]
    return [None if not np.isfinite(v) else float(v) for v in a.astype(float)]


def _array(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


# ------------------------------------------------------------------ statistics


def bootstrap_interval(values, statistic=np.mean, samples: int = BOOTSTRAP_SAMPLES,
                       seed: int = BOOTSTRAP_SEED, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` (a reduction along axis 1) of ``values``
    (shape (n,)) resampled with replacement ``samples`` times from default_rng(seed); (NaN, NaN)
    for no values."""
    values = np.asarray(values, dtype=float)
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence = {confidence:g} must be in (0, 1)")
    if values.size == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    resampled = statistic(values[rng.integers(0, values.size, size=(samples, values.size))], axis=1)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(resampled, [alpha, 1.0 - alpha])
    return (float(lo), float(hi))


def point_statistics(record: dict) -> dict:
    """The statistics of one point at one grid from its members' raw records (a record of
    ``solve_points``); member order does not matter to any of them."""
    m = record["members"]
    order = np.argsort(record["member_index"], kind="stable")  # the bootstrap sees members sorted
    refailures = np.asarray(m["refailures"])[order]
    extension = _array(m["extension_cm"])[order]
    status = np.asarray(m["status"])[order]
    causes = np.asarray(m["limit_cause"])[order]
    runout = _array(m["runout_cm"])[order]
    # a weak last cell that the material never reached is no cause (rough_bed_rest's rule since
    # this study; records written before it are classified the same way here)
    chute_end_cm = CHUTE_LOCKS * LOCK_CM - LOCK_CM / record["cells_per_lock"]
    causes = np.where((causes == 1) & ~(runout >= chute_end_cm), 2, causes)
    n = refailures.size
    refailed = (refailures > 0).astype(float)
    finite = extension[np.isfinite(extension)]
    quantiles = np.quantile(finite, [0.1, 0.5, 0.9]) if finite.size else np.full(3, np.nan)
    return {"members": n, "refailed": int(refailed.sum()), "p_refailure": float(refailed.mean()),
            "p_interval": bootstrap_interval(refailed),
            "refailures_mean": float(refailures.mean()), "refailures_max": int(refailures.max()),
            "surges_mean": float(np.mean(m["surges"])),
            "extension_mean_cm": float(finite.mean()) if finite.size else math.nan,
            "extension_interval_cm": bootstrap_interval(finite),
            "extension_quantiles_cm": [float(v) for v in quantiles],
            "extended": int(np.sum(finite > 0)), "runout_median_cm": float(np.median(runout)), "no_first_arrest": int(n - finite.size),
            "left_chute": int(np.sum(status == Status.LEFT_CHUTE)),
            "failed": int(np.sum(status == Status.FAILED)),
            "limit": [int(np.sum(causes == c)) for c in range(len(LIMIT_CAUSES))],
            "creeping": _creeping(m, causes, order)}


def _creeping(m: dict, causes: np.ndarray, order: np.ndarray) -> int | None:
    """Of the members at the time limit with no bed cause, how many had no discharge above
    stop_discharge over the second half of their time limit (the solver's t_bulk_stop record,
    which the results give only for members that stopped): only creep was left (None for
    records written before it was recorded)."""
    if "t_last_discharge_s" not in m:
        return None
    bulk = _array(m["t_last_discharge_s"])[order]
    t_max = _array(m["t_max_s"])[order]
    return int(np.sum((causes == 2) & (bulk <= 0.5 * t_max)))


LIMIT_SHORT = ("mean", "end", "none")  # LIMIT_CAUSES, abbreviated for the tables


def _interval(lo: float, hi: float, digits: int) -> str:
    return "–" if not np.isfinite(lo) else f"[{lo:.{digits}f}, {hi:.{digits}f}]"


def table_lines(records: list[dict]) -> list[str]:
    """The markdown table, one row per point and grid."""
    lines = ["| σ [°] | ℓ [cm] | law | ν' | cells/lock | cells/ℓmin | members | P(refail) [95% CI] |"
             " refailures/member (max) | surges/member | extension mean [cm] [95% CI] |"
             " extension 10/50/90% [cm] | extended | runout median [m] | time limit (mean/end/none; of none,"
             " creeping: no discharge above stop_discharge over the second half) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for rec in sorted(records, key=_record_order):
        s = point_statistics(rec)
        q = s["extension_quantiles_cm"]
        creep = "" if s["creeping"] is None else f" ({s['creeping']} creeping)"
        lines.append(
            f"| {rec['sigma_deg']:g} | {rec['length_cm']:g} | {rec['law']} | {rec['viscosity']:.3g} |"
            f" {rec['cells_per_lock']} | {rec['cells_per_smallest_scale']:.2g} | {s['members']} |"
            f" {s['p_refailure']:.2f} {_interval(*s['p_interval'], 2)} |"
            f" {s['refailures_mean']:.2f} ({s['refailures_max']}) | {s['surges_mean']:.2f} |"
            f" {s['extension_mean_cm']:.2f} {_interval(*s['extension_interval_cm'], 2)} |"
            f" {' / '.join(f'{v:.2f}' for v in q)} | {s['extended']} | {s['runout_median_cm'] / 100:.2f} |"
            f" {'/'.join(str(c) for c in s['limit'])}{creep} |")
    return lines


def convergence_lines(records: list[dict]) -> list[str]:
    """P(refailure), refailures per member and the mean extension of each point at each grid,
    side by side (q_min: the records' refailure_min_discharge)."""
    grids = sorted({r["cells_per_lock"] for r in records})
    by_point: dict[tuple, dict[int, dict]] = {}
    for rec in records:
        by_point.setdefault(_point_key(rec), {})[rec["cells_per_lock"]] = point_statistics(rec)
    head = " / ".join(f"{g}" for g in grids)
    lines = [f"| σ [°] | ℓ [cm] | law | ν' | q_min | P(refail) at {head} cells/lock | refailures/member at "
             "the same | mean extension [cm] at the same |", "|---|---|---|---|---|---|---|---|"]
    for key in sorted(by_point, key=lambda k: (LAWS.index(k[2]), k[3], k[4], k[0], k[1])):
        stats = by_point[key]
        columns = [" / ".join(f"{stats[g][name]:.2f}" if g in stats else "·" for g in grids)
                   for name in ("p_refailure", "refailures_mean", "extension_mean_cm")]
        lines.append(f"| {key[0]:g} | {key[1]:g} | {key[2]} | {key[3]:.3g} | {key[4]:g} | "
                     + " | ".join(columns) + " |")
    return lines


def _point_key(rec: dict) -> tuple:
    return (rec["sigma_deg"], rec["length_cm"], rec["law"], rec["viscosity"],
            rec.get("refailure_min_discharge", 0.0))


def _record_order(rec: dict) -> tuple:
    return (LAWS.index(rec["law"]), rec["viscosity"], rec["sigma_deg"], rec["length_cm"], rec["cells_per_lock"])


# ------------------------------------------------------------------ cost and parts


def solve_cost_s(device: str, law: str, viscosity: float, cells: int, members: int,
                 precision: str = "float64") -> float:
    """Expected seconds of one solve of ``members`` members at ``cells`` per lock (the cost
    model above: CPU from its measured seconds per member, CUDA from the steps and the H100's
    member-cell updates per second)."""
    key = (law, viscosity > 0)
    if not device.startswith("cuda"):
        return members * CPU_MEMBER_S_80[key] * (cells / 80.0) ** 2
    steps = STEPS_PER_CELL[key] * cells
    work = members * steps * CHUTE_LOCKS * cells * GPU_COMPACTION_FACTOR
    slowest = 923.0 * cells  # the time limit's steps (3 x the default limit, measured)
    return work / GPU_CELL_UPDATES_PER_S[precision] + slowest * GPU_STEP_S


def plan(points: list[Point], grids, members: int, device: str, precision: str = "float64") -> list[dict]:
    """The solves of the design, each with its points and expected seconds, costliest first."""
    groups: dict[tuple, list[Point]] = {}
    for p in points:
        groups.setdefault(group_key(p), []).append(p)
    solves = [{"law": law, "viscosity": nu, "cells": c, "points": pts,
               "cost_s": solve_cost_s(device, law, nu, c, members * len(pts), precision)}
              for (law, nu), pts in groups.items() for c in grids]
    return sorted(solves, key=lambda s: -s["cost_s"])


def part_of(solves: list[dict], part: int, parts: int) -> list[dict]:
    """The solves of part ``part`` (1-based) of ``parts``: each solve (costliest first) goes to
    the part with the least expected time so far (ties: the lowest part)."""
    if not 1 <= part <= parts:
        raise ParameterError(f"part = {part}/{parts}: part must be in [1, {parts}]")
    load = [0.0] * parts
    owner = []
    for s in solves:
        j = int(np.argmin(load))
        load[j] += s["cost_s"]
        owner.append(j)
    return [s for s, j in zip(solves, owner) if j == part - 1]


# ------------------------------------------------------------------ command line


def _floats(text: str, positive_nu: float | None = None) -> list[float]:
    out = []
    for item in text.split(","):
        item = item.strip()
        out.append(positive_nu if item == "positive" and positive_nu is not None else float(item))
    return out


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=256, help="members per point")
    parser.add_argument("--first-member", type=int, default=0,
                        help="global index of the first member (members first..first+members-1)")
    parser.add_argument("--grids", default=",".join(map(str, GRIDS)), help="cells per lock, comma separated")
    parser.add_argument("--sigmas", default=",".join(map(str, SIGMAS_DEG)), help="bed sigma [deg]")
    parser.add_argument("--lengths-cm", default=",".join(map(str, LENGTHS_CM)), help="bed correlation lengths [cm]")
    parser.add_argument("--laws", default=",".join(LAWS))
    parser.add_argument("--viscosities", default="0,positive",
                        help="nu in lock units; 'positive': |Gray-Edwards nu| on 18 deg")
    parser.add_argument("--smallest-scale-mm", type=float, default=SMALLEST_SCALE_MM,
                        help="l_min = min(l, this) [mm]")
    parser.add_argument("--t-max-factor", type=float, default=T_MAX_FACTOR)
    parser.add_argument("--refailure-min-discharge", type=float, default=0.0,
                        help="Rheology.refailure_min_discharge: |q| above which a cell moves for "
                             "the refailure records (0: any q != 0)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    parser.add_argument("--precision", default="float64", choices=("float64", "float32"))
    parser.add_argument("--part", default="1/1", help="I/N: the I-th of N parts of the solves")
    parser.add_argument("--estimate", action="store_true", help="print the expected time and exit")
    parser.add_argument("--out", default=None, help="write DIR/study.json (raw per-member results)")
    parser.add_argument("--tables", nargs="+", default=None, metavar="JSON",
                        help="print the tables of these study.json files (merged) and exit")
    args = parser.parse_args(argv)
    if args.members < 1:
        parser.error(f"--members = {args.members} must be >= 1")
    if not 0 <= args.first_member < 2**31 - args.members:
        parser.error(f"--first-member = {args.first_member} must be in [0, 2^31 - members)")
    if not args.smallest_scale_mm > 0:
        parser.error(f"--smallest-scale-mm = {args.smallest_scale_mm:g} must be > 0")
    if not args.refailure_min_discharge >= 0:
        parser.error(f"--refailure-min-discharge = {args.refailure_min_discharge:g} must be >= 0")
    if not args.t_max_factor > 0:
        parser.error(f"--t-max-factor = {args.t_max_factor:g} must be > 0")
    if not (args.device == "cpu" or args.device.startswith("cuda")):
        parser.error(f"--device = {args.device!r}: allowed cpu, cuda, cuda:N")
    return args


def load_records(paths) -> list[dict]:
    records = []
    for path in paths:
        records += json.loads(Path(path).read_text())["records"]
    return merge_records(records)


def merge_records(records: list[dict]) -> list[dict]:
    """One record per point and grid: the members of records of the same point and grid (runs
    of other members, ``--first-member``) put together; a member present twice is an error."""
    merged: dict[tuple, dict] = {}
    for rec in records:
        key = (*_point_key(rec), rec["cells_per_lock"], rec["smallest_scale_mm"])
        if key not in merged:
            merged[key] = {**rec, "member_index": list(rec["member_index"]),
                           "members": {k: list(v) for k, v in rec["members"].items()}}
            continue
        into = merged[key]
        twice = set(into["member_index"]) & set(rec["member_index"])
        if twice:
            raise ParameterError(f"members {sorted(twice)[:5]} of point {key} appear in two records")
        into["member_index"] += rec["member_index"]
        for k, v in rec["members"].items():
            into["members"][k] += v
    return list(merged.values())


def resolution_lines(records: list[dict], grids) -> list[str]:
    """Which points have the bed resolved (>= RESOLVED_CELLS cells per l_min) on the two finest grids."""
    finest = sorted(grids)[-2:]
    short = sorted({(r["length_cm"], r["cells_per_lock"], round(r["cells_per_smallest_scale"], 2))
                    for r in records if r["cells_per_lock"] in finest
                    and r["cells_per_smallest_scale"] < RESOLVED_CELLS - 1e-9})
    if not short:
        return [f"bed resolved (>= {RESOLVED_CELLS} cells per l_min) on the two finest grids {finest}"]
    return [f"bed NOT resolved at l = {ell:g} cm, {c} cells/lock: {k:g} cells per l_min" for ell, c, k in short]


def main(argv=None) -> None:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.tables:
        records = load_records(args.tables)
        print("\n".join(table_lines(records) + [""] + convergence_lines(records)))
        return
    case = study_case()
    nu_positive = positive_viscosity(case)
    grids = [int(g) for g in args.grids.split(",")]
    points = design(_floats(args.sigmas), _floats(args.lengths_cm), args.laws.split(","),
                    _floats(args.viscosities, nu_positive))
    part, parts = (int(v) for v in args.part.split("/"))
    solves = part_of(plan(points, grids, args.members, args.device, args.precision), part, parts)
    total = sum(s["cost_s"] for s in solves)
    print(f"design: {len(points)} points x {len(grids)} grids x {args.members} members; part {part}/{parts}:"
          f" {len(solves)} solves, expected {total:.0f} s on {args.device}, {args.precision} (cost model); positive nu ="
          f" {nu_positive:.4f} lock units; eps = {case.eps:.3f}", flush=True)
    if args.estimate:
        for s in solves:
            print(f"  {s['law']:>14} nu={s['viscosity']:.4g} {s['cells']:>4} cells/lock:"
                  f" {len(s['points']) * args.members:>6} members, {s['cost_s']:8.1f} s")
        for c in grids:
            print(f"  {c:>4} cells/lock: {sum(s['cost_s'] for s in solves if s['cells'] == c):8.0f} s")
        return
    from slumpwarp.core.device import resolve_device
    device = resolve_device(args.device)
    member_index = np.arange(args.first_member, args.first_member + args.members)
    out = Path(args.out) if args.out else None
    meta = {"command": sys.argv, "device": str(device), "precision": args.precision,
            "positive_viscosity": nu_positive, "eps": case.eps, "seed": SEED,
            "smallest_scale_mm": args.smallest_scale_mm, "t_max_factor": args.t_max_factor,
            "limit_causes": list(LIMIT_CAUSES), "grids": grids, "part": args.part,
            "first_member": args.first_member,
            "refailure_min_discharge": args.refailure_min_discharge, "solves": []}
    records = []
    start = time.perf_counter()
    for s in sorted(solves, key=lambda s: (s["cells"], LAWS.index(s["law"]), s["viscosity"])):
        recs, timing = solve_points(case, s["points"], member_index, s["cells"], device=device,
                                    precision=args.precision, t_max_factor=args.t_max_factor,
                                    cap_mm=args.smallest_scale_mm,
                                    min_discharge=args.refailure_min_discharge)
        timing["expected_s"] = s["cost_s"]
        records += recs
        meta["solves"].append(timing)
        meta["wall_s"] = time.perf_counter() - start
        if out is not None:  # after every solve: a run stopped early keeps what it finished
            out.mkdir(parents=True, exist_ok=True)
            (out / "study.json").write_text(json.dumps({"meta": meta, "records": records}))
    lines = [f"# {' '.join(sys.argv)}", f"# device {device}, {args.precision}, {meta['wall_s']:.0f} s",
             *(f"# {line}" for line in resolution_lines(records, grids)), "",
             *table_lines(records), "", *convergence_lines(records)]
    print("\n".join(lines), flush=True)
    if out is not None:
        log.info("wrote %s", out / "study.json")


if __name__ == "__main__":
    main()
