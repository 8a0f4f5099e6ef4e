"""Refailure against the grid on the same beds (issue 16; a reduced study, item 1's bed only).

    .venv/bin/python scripts/refailure_grid.py MEMBERS CELLS[,CELLS...]   # e.g. 64 10,20,40,80

350 um ballotini on 18 deg (the lock and chute of scripts/refailure.py), sigma = 0.5 deg,
l = 0.02 m, exponential covariance, smallest scale 1.75 mm, static_dynamic with
delta_s = delta, seed 7: the same members and beds at each resolution. Prints, per
resolution, the bed's weak patches (delta < theta) and P(refailure), events per member and
surges (events before the front's first arrest), and the members reaching the time limit (CPU; the solve time grows about as cells^2)."""
import sys
import time

import numpy as np
from slumpwarp import MemberParameters, Numerics, SlumpCase, solve
from slumpwarp.core.rheology import BedFriction, ClosureParameters, Rheology
from slumpwarp.core.friction_fields import unit_field
n = int(sys.argv[1]); cells_list = [int(c) for c in sys.argv[2].split(",")]
case = SlumpCase.from_material("ballotini-350", 18.0, area=0.005, aspect_ratio=0.5, chute_length=6.0)
x0 = case.lock_length
members = MemberParameters.from_cases([case] * n)
members = MemberParameters(members.gravity_term, members.friction_term, members.domain_length, members.t_max * 3)
S = x0 / (case.K * case.lock_height)
bed = BedFriction(std_deg=0.5, length=0.02 / x0, delta_mean_deg=case.delta_deg, scale=S, seed=7,
                  member_index=np.arange(n), smallest_scale=5 * 350e-6 / x0)
closure = ClosureParameters.static_dynamic(S, np.full(n, case.delta_deg), np.full(n, case.delta_deg))
print("cells/lock | weak fraction | weak patches per x0 | mean patch [cm] | P(refail) ± se |"
      " median events | mean events | mean surges | limit_reached | s", flush=True)
for c in cells_list:
    xi = unit_field(bed, int(60 * c), 1.0 / c).numpy()
    weak = 19.0 + 0.5 * xi < 18.0
    starts = np.sum(weak[:, 1:] & ~weak[:, :-1], axis=1) + weak[:, 0]
    per_x0 = starts.mean() / 60
    patch = weak.sum(1).mean() / max(starts.mean(), 1e-9) / c * x0 * 100
    t = time.perf_counter()
    r = solve(members, Numerics(cells_per_lock=c), device="cpu",
              rheology=Rheology(law="static_dynamic", refailure_min_rest=5.0), closure=closure, bed=bed)
    dt = time.perf_counter() - t
    ev = np.asarray(r.refailure_count); p = np.mean(ev > 0)
    status = np.asarray(r.status)
    print(f"{c} | {weak.mean():.4f} | {per_x0:.3f} | {patch:.3f} | {p:.2f} ± {np.sqrt(p * (1 - p) / n):.2f} |"
          f" {np.median(ev):g} | {ev.mean():.2f} | {np.mean(r.surge_count):.2f} | {int(np.sum(status == 3))}"
          f" | {dt:.0f}", flush=True)
