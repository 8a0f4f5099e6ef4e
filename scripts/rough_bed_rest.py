"""Rest on a rough bed (issue 24, done-when 3): does every member whose bed allows rest end
exactly at rest, and why does each member that does not stop?

    .venv/bin/python scripts/rough_bed_rest.py [--members 32] [--cells 10] [--sigmas 0.25 0.5 1]

350 um ballotini on 18 deg (Table I), lock area 0.005 m^2 per unit width, a = h0/x0 = 0.5,
chute 6 m, delta ~ N(19 deg, 0.5 deg) per member (seed 11), Coulomb friction on the bed field
delta(x) = delta + sigma xi(x) (exponential covariance, l = 0.02 m, seed 7). For each sigma:
the statuses and reasons, how many members end with q = 0 exactly in every cell, the steps
per member against the same members on a smooth bed (sigma = 0), and for each member that
reached its time limit the physical cause the bed offers: its mean friction below the slope,
or a cell weaker than the slope at the chute end."""

from __future__ import annotations

import argparse
import time

import numpy as np

from slumpwarp import MemberParameters, Numerics, SlumpCase
from slumpwarp.core.friction_fields import friction_increment_field
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.core.rheology import BedFriction
from slumpwarp.core.status import Reason, Status

SEED_BED = 7
SEED_DELTA = 11
LENGTH_M = 0.02
SMALLEST_SCALE_M = 5 * 350e-6


def cases(n: int) -> list[SlumpCase]:
    delta = np.random.default_rng(SEED_DELTA).normal(19.0, 0.5, n)
    return [SlumpCase.from_material("ballotini-350", 18.0, area=0.005, aspect_ratio=0.5,
                                    chute_length=6.0, delta_deg=float(d)) for d in delta]


def members_of(cs: list[SlumpCase], t_max_factor: float) -> MemberParameters:
    """The cases' members, with t_max_factor times their default time limit."""
    members = MemberParameters.from_cases(cs)
    return MemberParameters(members.gravity_term, members.friction_term, members.domain_length,
                            members.t_max * t_max_factor)


def bed_for(cs: list[SlumpCase], sigma: float) -> BedFriction:
    c0 = cs[0]
    return BedFriction(std_deg=sigma, length=LENGTH_M / c0.lock_length,
                       delta_mean_deg=np.array([c.delta_deg for c in cs]),
                       scale=np.array([c.lock_length / (c.K * c.lock_height) for c in cs]),
                       covariance="exponential",
                       seed=SEED_BED, member_index=np.arange(len(cs)),
                       smallest_scale=SMALLEST_SCALE_M / c0.lock_length)


def run(members: MemberParameters, numerics: Numerics, bed: BedFriction | None):
    """(result, final q per (member, cell), seconds)."""
    t0 = time.perf_counter()
    solver = SlumpSolver(members, numerics, device="cpu", bed=bed)
    r = solver.run()
    return r, solver.q.numpy(), time.perf_counter() - t0


#: the physical causes the bed offers a member at its time limit (limit_cause_indices)
LIMIT_CAUSES = ("mean friction below the slope", "weak bed at the chute end", "NO physical cause found")


def limit_cause_indices(r, members: MemberParameters, bed: BedFriction, cells: int) -> np.ndarray:
    """Per member, the index in LIMIT_CAUSES of the physical cause the bed offers for its
    reaching the time limit (-1: it did not reach it), shape (member,): its mean friction
    below the slope, else a cell weaker than the slope at the chute end where the material
    reached that end (runout at the chute's last cell), else none."""
    n_cells = np.rint(members.domain_length * cells).astype(int)
    field = friction_increment_field(bed, n_cells, 1.0 / cells).numpy()
    causes = np.full(members.n_members, -1, dtype=np.int64)
    for m in np.flatnonzero(r.status == Status.LIMIT_REACHED):
        margin = members.gravity_term[m] - members.friction_term[m]  # field < margin: weaker than the slope
        f = field[m, : n_cells[m]]
        at_end = r.runout[m] >= members.domain_length[m] - 1.0 / cells  # material in the last cell
        causes[m] = 0 if f.mean() < margin else 1 if f[-1] < margin and at_end else 2
    return causes


def limit_causes(r, q_final: np.ndarray, members: MemberParameters, bed: BedFriction,
                 cells: int) -> list[str]:
    """The physical cause the bed offers for each member that reached its time limit: its
    mean friction below the slope, or a cell weaker than the slope at the chute end."""
    causes = limit_cause_indices(r, members, bed, cells)
    return [f"member {m}: {LIMIT_CAUSES[causes[m]]} (q != 0 in {int(np.count_nonzero(q_final[m]))} cells at the end)"
            for m in np.flatnonzero(causes >= 0)]


def stopped_and_exactly_at_rest(r, q_final: np.ndarray):
    """(members that stopped, members that stopped with q = 0 in every cell), bool arrays."""
    stopped = (r.status == Status.ARRESTED) | (r.status == Status.LEFT_CHUTE)
    return stopped, stopped & ~np.any(q_final != 0, axis=1)


def at_rest_exactly(r, q_final: np.ndarray) -> str:
    stopped, exact = stopped_and_exactly_at_rest(r, q_final)
    return f"{int(exact.sum())} of {int(stopped.sum())} stopped members with q = 0 in every cell"


def summary_rows(n_members: int = 32, cells: int = 10, sigmas=(0.25, 0.5, 1.0),
                 t_max_factor: float = 3.0) -> list[dict]:
    """Per sigma (0 first, the smooth bed): status and reason counts, how many stopped members
    end with q = 0 in every cell, and the steps over the smooth bed's (docs/refailure.md)."""
    cs = cases(n_members)
    members = members_of(cs, t_max_factor)
    numerics = Numerics(cells_per_lock=cells)
    smooth, q_smooth, _ = run(members, numerics, None)
    rows = []
    for sigma in (0.0, *sigmas):
        r, q_final = (smooth, q_smooth) if sigma == 0.0 else run(members, numerics,
                                                                  bed_for(cs, sigma))[:2]
        exact = stopped_and_exactly_at_rest(r, q_final)[1]
        rows.append(dict(sigma=sigma, arrested=int(np.sum(r.status == Status.ARRESTED)),
                         left=int(np.sum(r.status == Status.LEFT_CHUTE)),
                         limit=int(np.sum(r.status == Status.LIMIT_REACHED)),
                         failed=int(np.sum(r.status == Status.FAILED)),
                         no_mass_moving=int(np.sum(r.reason == Reason.NO_MASS_MOVING)),
                         exact=int(exact.sum()),
                         cost=float(r.steps.sum() / smooth.steps.sum())))
    return rows


def report(sigma: float, r, q_final, steps_smooth: np.ndarray, seconds: float,
           causes: list[str]) -> None:
    status = np.bincount(r.status, minlength=len(Status))
    reasons = np.bincount(r.reason, minlength=len(Reason))
    print(f"sigma = {sigma} deg: {seconds:.1f} s;", ", ".join(
        f"{Status(k).name.lower()} {v}" for k, v in enumerate(status) if v))
    print("  reasons:", ", ".join(f"{Reason(k).name.lower()} {v}" for k, v in enumerate(reasons) if v))
    print("  " + at_rest_exactly(r, q_final))
    print(f"  steps: median {np.median(r.steps):.0f}, max {r.steps.max()}; smooth bed median "
          f"{np.median(steps_smooth):.0f}, max {steps_smooth.max()}; ratio of sums "
          f"{r.steps.sum() / steps_smooth.sum():.2f}")
    for line in causes:
        print("  ", line)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=32)
    parser.add_argument("--cells", type=int, default=10, help="cells per lock length")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    parser.add_argument("--t-max-factor", type=float, default=3.0)
    args = parser.parse_args(argv)
    cs = cases(args.members)
    members = members_of(cs, args.t_max_factor)
    numerics = Numerics(cells_per_lock=args.cells)
    smooth, q_smooth, seconds = run(members, numerics, None)
    report(0.0, smooth, q_smooth, smooth.steps, seconds, [])
    for sigma in args.sigmas:
        bed = bed_for(cs, sigma)
        r, q_final, seconds = run(members, numerics, bed)
        report(sigma, r, q_final, smooth.steps, seconds,
               limit_causes(r, q_final, members, bed, args.cells))


if __name__ == "__main__":
    main()
