"""What rough-bed members at the time limit are doing (issue 29 item 4, the "none" limit cause).

    .venv/bin/python scripts/limit_members.py --members 3,113 [--cells 80] [--law coulomb]
        [--sigma 1] [--length-cm 2] [--t-max-factor 3] [--precision float64] [--tail 0.1]
        [--snapshots 20] [--chunk 16] [--watch LO:HI] [--status-only] [--json FILE]

Solves members of one point of scripts/refailure_study.py (its case, bed, law, t_max and
refailure settings, built the same way as ``solve_points``; global member indices = the beds) on
the CPU, member shape, stepping the solver in chunks of ``--chunk`` steps. Nothing of the solver
is changed: stepping in chunks gives the same steps as ``run``. Over the last ``--tail`` of the
time limit it records after every chunk which cells move (q != 0, h > h_dry), the mass in them and
the member's refailure count, and ``--snapshots`` full states at evenly spaced times. Per member it
prints:

* how it ended (status, t_stop, refailures, steps);
* over the tail: the cells that moved at any sample, rest->motion switches per cell, the fraction
  of samples in which each moved, the mass in moving cells (min / median / max over samples), the
  refailure events within the tail, the largest depth change rate between snapshots;
* the moving cells of the last samples: x [lock lengths], h, u, the cell's bed friction angle and
  whether it is weak (F_i < G: delta(x) < theta), the distance to the nearest weak cell, to the
  deposit's front and to the back wall;
* the Coulomb bound there: rho_i = |G h_i dx - (P_i+1/2 - P_i-1/2)| / (F_i h_i dx) with P the
  pressure two resting cells exchange (physics.resting_pressures: the mean cell depth's, capped at
  2 h_cell; the wall's extrapolated ghost at x = 0): rho <= 1 means the cell could rest in the
  current profile, i.e. the profile could hold it at rest; and the continuum form
  (G - F_i - h_x) / F_i with the centred h_x.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import refailure_study as rs  # noqa: E402

from slumpwarp import MemberParameters, Numerics  # noqa: E402
from slumpwarp.core.friction_fields import friction_increment_field  # noqa: E402
from slumpwarp.core.rheology import BedFriction, Rheology  # noqa: E402
from slumpwarp.core.solver import SlumpSolver  # noqa: E402
from slumpwarp.core.status import Reason, Status  # noqa: E402


def build_solver(member_index: np.ndarray, cells: int, law: str, sigma: float, length_cm: float,
                 t_max_factor: float, precision: str, cap_mm: float = rs.SMALLEST_SCALE_MM):
    """The solver of refailure_study.solve_points for one point (law, sigma, l, nu = 0) and these
    members (a member's result does not depend on its batch), and its members and bed."""
    case = rs.study_case()
    n = member_index.size
    base = MemberParameters.from_cases([case] * n)
    members = MemberParameters(base.gravity_term, base.friction_term, base.domain_length,
                               base.t_max * t_max_factor)
    x0 = case.lock_length
    S = x0 / (case.K * case.lock_height)
    bed = BedFriction(std_deg=np.full(n, sigma), length=np.full(n, length_cm * 1e-2 / x0),
                      delta_mean_deg=case.delta_deg, scale=S, covariance="exponential", seed=rs.SEED,
                      member_index=member_index,
                      smallest_scale=np.full(n, rs.smallest_scale_m(length_cm, cap_mm) / x0))
    solver = SlumpSolver(members, Numerics(cells_per_lock=cells, precision=precision), device="cpu",
                         rheology=Rheology(law=law, refailure_min_rest=rs.MIN_REST),
                         closure=rs.closure_for(case, law, n, 0.0), bed=bed)
    return solver, members, bed, case, S


def rest_balance(h: np.ndarray, G: float, F: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell of one member: (rho, continuum excess). rho = |G h dx - (P_R - P_L)| / (F h dx)
    with the pressures two resting cells exchange (mean depth, capped at 2 h_cell; wall ghost
    2 h0 - h1 at x = 0; a dry neighbour as depth 0); the continuum (G - F - h_x) / F with the
    centred h_x. NaN in dry cells."""
    n = h.size
    ghost = max(2.0 * h[0] - h[1], 0.0)
    left = np.concatenate([[ghost], h[:-1]])
    right = np.concatenate([h[1:], [0.0]])

    def seen(nb, cell):
        face = np.minimum(0.5 * (nb + cell), 2.0 * cell)
        return 0.5 * face * face

    drive = G * h * dx - (seen(right, h) - seen(left, h))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.abs(drive) / (F * h * dx)
        hx = (right - left) / (2.0 * dx)
        cont = (G - F - hx) / F
    wet = h > 1e-10
    rho[~wet] = np.nan
    cont[~wet] = np.nan
    return rho, cont


def weak_runs(weak: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) cell of each run of weak cells."""
    runs, i, n = [], 0, weak.size
    while i < n:
        if weak[i]:
            j = i
            while j + 1 < n and weak[j + 1]:
                j += 1
            runs.append((i, j))
            i = j + 1
        else:
            i += 1
    return runs


def diagnose(member_index, cells, *args, **kwargs) -> list[dict]:
    """diagnose_batch for each member alone (its result does not depend on the batch; alone, the
    tail of each member is sampled whatever the others' step counts)."""
    return [rec for k in member_index for rec in diagnose_batch([k], cells, *args, **kwargs)]


def diagnose_batch(member_index, cells, law="coulomb", sigma=1.0, length_cm=2.0, t_max_factor=rs.T_MAX_FACTOR,
             precision="float64", tail=0.1, n_snap=20, chunk=16, big_chunk=4096, show=12, watch=None) -> list[dict]:
    member_index = np.asarray(member_index, dtype=np.int64)
    start = time.perf_counter()
    solver, members, bed, case, S = build_solver(member_index, cells, law, sigma, length_cm, t_max_factor,
                                                  precision)
    n, dx = member_index.size, 1.0 / cells
    n_cells = int(np.rint(members.domain_length[0] * cells))
    field = friction_increment_field(bed, np.full(n, n_cells), dx).numpy()
    G = float(members.gravity_term[0])
    F = float(members.friction_term[0]) + field  # (member, cell)
    delta_cell = np.degrees(np.arctan(math.tan(math.radians(case.delta_deg)) + field / S))
    h_dry = solver.numerics.dry_depth
    t_max = members.t_max
    t_tail = (1.0 - tail) * t_max
    snap_times = [t_tail + (t_max - t_tail) * (j + 1) / n_snap for j in range(n_snap)]
    ms = solver.member_state
    series = [[] for _ in range(n)]  # per chunk in the tail: (t, moving mask, refailures)
    snaps = [[] for _ in range(n)]  # (t, h, q)
    # up to the tail in big chunks (stepping in chunks is the same steps as run())
    while True:
        t = ms.t.numpy()
        status = ms.status.numpy()
        running = status == Status.RUNNING
        if np.all((t >= t_tail) | ~running):
            break
        dt = ms.dt.numpy()
        ahead = [(t_tail[m] - t[m]) / max(dt[m], 1e-12) for m in range(n) if running[m] and t[m] < t_tail[m]]
        solver.advance(int(min(big_chunk, max(chunk, 0.8 * min(ahead)))))
    while True:
        status = ms.status.numpy()
        t = ms.t.numpy()
        h = solver.h.numpy()
        q = solver.q.numpy()
        refail = ms.refailure_count.numpy()
        for m in range(n):
            if t[m] < t_tail[m]:
                continue
            # a member that stopped: record its final state once
            if status[m] != Status.RUNNING and series[m] and series[m][-1][0] == t[m]:
                continue
            moving = (q[m] != 0) & (h[m] > h_dry)
            series[m].append((float(t[m]), moving.copy(), int(refail[m]),
                              float(np.sum(h[m][moving]) * dx)))
            while len(snaps[m]) < n_snap and t[m] >= snap_times[len(snaps[m])][m]:
                snaps[m].append((float(t[m]), h[m].copy(), q[m].copy()))
            if status[m] != Status.RUNNING and len(snaps[m]) == 0:
                snaps[m].append((float(t[m]), h[m].copy(), q[m].copy()))
        if np.all(status != Status.RUNNING):
            break
        solver.advance(chunk if np.any(t >= t_tail) else big_chunk)
    seconds = time.perf_counter() - start
    r = solver.result()
    h_final = solver.h.numpy()
    q_final = solver.q.numpy()
    out = []
    for m in range(n):
        k = int(member_index[m])
        rec = {"member": k, "cells_per_lock": cells, "law": law, "sigma_deg": sigma, "length_cm": length_cm,
               "precision": precision, "t_max": float(t_max[m]), "t_max_factor": t_max_factor,
               "status": Status(int(r.status[m])).name.lower(), "reason": Reason(int(r.reason[m])).name.lower(),
               "t_stop": None if not np.isfinite(r.t_stop[m]) else float(r.t_stop[m]),
               "refailures": int(r.refailure_count[m]), "surges": int(r.surge_count[m]),
               "steps": int(r.steps[m]), "runout_lock": float(r.runout[m]), "seconds_all": seconds}
        print(f"\n=== member {k}, {cells} cells/lock, {law}, sigma {sigma:g} deg, l {length_cm:g} cm, "
              f"{precision}: {rec['status']} ({rec['reason']}), t_stop {rec['t_stop']}, t_max {t_max[m]:.1f}, "
              f"refailures {rec['refailures']}, surges {rec['surges']}, steps {rec['steps']}, "
              f"runout {r.runout[m]:.4f} x0")
        s = series[m]
        hm = h_final[m, :n_cells]
        wet = np.flatnonzero(hm > h_dry)
        deep = np.flatnonzero(hm > solver.numerics.runout_threshold)
        front = int(deep.max()) if deep.size else -1  # the threshold front (runout's cell)
        weak = F[m, :n_cells] < G
        weak_idx = np.flatnonzero(weak)
        rec["weak_fraction"] = float(weak.mean())
        # single-cell towers: a cell deeper than 1e-2 h0 and 3x both neighbours (which the
        # resting pressure, capped at 2 h_cell for the shallow side, does not see)
        left_n = np.concatenate([[hm[0]], hm[:-1]])
        right_n = np.concatenate([hm[1:], [0.0]])
        towers = np.flatnonzero((hm > 1e-2) & (hm > 3.0 * np.maximum(left_n, right_n)))
        rec["towers"] = [[int(i), float(hm[i]), float(max(left_n[i], right_n[i]))] for i in towers]
        print("  towers (h > 1e-2 and > 3x both neighbours) at the end: " + (", ".join(
            f"cell {i} (x {(i + 0.5) * dx:.2f} x0) h {hm[i]:.3f} vs {max(left_n[i], right_n[i]):.2e}" for i in towers[:6])
            if towers.size else "none"))
        if len(s) < 2:
            print("  stopped before the tail")
            rec["tail"] = None
            out.append(rec)
            continue
        ts = np.array([e[0] for e in s])
        mask = np.array([e[1][:n_cells] for e in s])
        ref = np.array([e[2] for e in s])
        mass_moving = np.array([e[3] for e in s])
        ever = np.flatnonzero(mask.any(axis=0))
        switches = np.sum(mask[1:] & ~mask[:-1], axis=0)
        frac = mask.mean(axis=0)
        n_moving = mask.sum(axis=1)
        total_mass = float(np.sum(hm) * dx)
        # depth change rates between snapshots
        sn = snaps[m]
        rates = []
        for (t1, h1, _), (t2, h2, _) in zip(sn[:-1], sn[1:]):
            if t2 > t1:
                rates.append(float(np.max(np.abs(h2[:n_cells] - h1[:n_cells])) / (t2 - t1)))
        moved_between = None
        if len(sn) >= 2:
            moved_between = np.flatnonzero(sn[-1][1][:n_cells] != sn[0][1][:n_cells])
        tail_rec = {"t_first": float(ts[0]), "t_last": float(ts[-1]), "samples": int(ts.size),
                    "cells_ever_moving": int(ever.size), "moving_cells_median": float(np.median(n_moving)),
                    "moving_cells_max": int(n_moving.max()), "moving_cells_last": int(n_moving[-1]),
                    "samples_with_motion": float(np.mean(n_moving > 0)),
                    "mass_moving_min": float(mass_moving.min()), "mass_moving_median": float(np.median(mass_moving)),
                    "mass_moving_max": float(mass_moving.max()), "total_mass": total_mass,
                    "refailures_in_tail": int(ref[-1] - ref[0]),
                    "switches_total": int(switches.sum()), "switches_max_cell": int(switches.max()),
                    "depth_rate_per_snapshot": rates,
                    "cells_depth_changed_over_tail": None if moved_between is None else int(moved_between.size)}
        rec["tail"] = tail_rec
        print(f"  tail t = {ts[0]:.1f}..{ts[-1]:.1f} ({ts.size} samples every {chunk} steps): "
              f"cells ever moving {ever.size}, moving per sample median {np.median(n_moving):g} max {n_moving.max()}, "
              f"samples with motion {np.mean(n_moving > 0):.2f}; refailures in tail {ref[-1] - ref[0]}; "
              f"rest->motion switches {switches.sum()} (max {switches.max()} in one cell)")
        print(f"  mass in moving cells: min {mass_moving.min():.3e} median {np.median(mass_moving):.3e} "
              f"max {mass_moving.max():.3e} (total {total_mass:.4f})")
        if rates:
            print("  max |dh/dt| between snapshots: " + " ".join(f"{v:.1e}" for v in rates))
        if moved_between is not None:
            print(f"  cells whose depth changed over the snapshots' span: {moved_between.size}")
        # where: groups of cells that moved in the tail
        groups = weak_runs(mask.any(axis=0))
        group_rows = []
        runs = weak_runs(weak)
        for g0, g1 in groups:
            cells_g = np.arange(g0, g1 + 1)
            dist_weak = int(np.min(np.abs(weak_idx[:, None] - cells_g[None, :]))) if weak_idx.size else -1
            in_run = [(a, b) for a, b in runs if b >= g0 - 3 and a <= g1 + 3]
            rho, cont = rest_balance(hm, G, F[m, :n_cells], dx)
            row = {"cells": [int(g0), int(g1)], "x_lock": [g0 * dx, (g1 + 1) * dx],
                   "from_front_cells": front - g1, "from_wall_cells": int(g0),
                   "weak_cells_in": int(weak[g0:g1 + 1].sum()), "dist_weak_cells": dist_weak,
                   "weak_runs_near": [[int(a), int(b)] for a, b in in_run],
                   "switches": int(switches[g0:g1 + 1].sum()), "frac_moving_max": float(frac[g0:g1 + 1].max()),
                   "h": [float(v) for v in hm[max(g0 - 1, 0):g1 + 2]],
                   "delta_deg": [float(v) for v in delta_cell[m, max(g0 - 1, 0):g1 + 2]],
                   "rho_final": [None if not np.isfinite(v) else float(v) for v in rho[max(g0 - 1, 0):g1 + 2]],
                   "continuum_final": [None if not np.isfinite(v) else float(v) for v in cont[max(g0 - 1, 0):g1 + 2]]}
            group_rows.append(row)
        tail_rec["groups"] = group_rows
        rho_all = rest_balance(hm, G, F[m, :n_cells], dx)[0]
        print(f"  {len(groups)} groups of cells moved in the tail (threshold front cell {front}, wet cells {wet.size}):")
        for row in sorted(group_rows, key=lambda r: -r["switches"])[:show]:
            g0, g1 = row["cells"]
            hg, rg = hm[g0:g1 + 1], rho_all[g0:g1 + 1]
            print(f"   cells {g0}-{g1} (x {row['x_lock'][0]:.3f}-{row['x_lock'][1]:.3f} x0, {row['from_front_cells']} cells "
                  f"behind the front): switches {row['switches']}, a cell moving in at most {row['frac_moving_max']:.2f} of samples; "
                  f"weak cells {row['weak_cells_in']} of {g1 - g0 + 1}; h {hg.min():.2e}..{hg.max():.2e}; "
                  f"rho {np.nanmin(rg):.4f}..{np.nanmax(rg):.4f}; cell below it: h {hm[g1 + 1]:.3e}, rho {rho_all[g1 + 1]:.4f}")
        # the depth redistributed over the snapshots, and where the mass went
        if len(sn) >= 2:
            dh = sn[-1][1][:n_cells] - sn[0][1][:n_cells]
            span = sn[-1][0] - sn[0][0]
            moved = 0.5 * float(np.sum(np.abs(dh))) * dx
            gain = np.argsort(-dh)[:3]
            tail_rec["mass_redistributed"] = moved
            tail_rec["mass_redistributed_rate"] = moved / span if span > 0 else None
            tail_rec["largest_gains"] = [[int(i), float(dh[i]), float(sn[-1][1][i])] for i in gain]
            print(f"  mass redistributed over t = {sn[0][0]:.1f}..{sn[-1][0]:.1f}: {moved:.3e} ({moved / max(span, 1e-30):.2e} per unit time);"
                  " largest gains: " + ", ".join(f"cell {i} +{dh[i]:.2e} (to h {sn[-1][1][i]:.3e})" for i in gain))
        if watch is not None:  # the watched cells' h and u at each snapshot
            w0, w1 = watch
            print(f"  cells {w0}..{w1 - 1}: delta " + " ".join(f"{delta_cell[m, i]:.2f}" for i in range(w0, w1)))
            for tt, h1, q1 in sn:
                u1 = np.where(h1 > h_dry, q1 / np.maximum(h1, 1e-300), 0.0)
                print(f"   t {tt:8.2f} h " + " ".join(f"{h1[i]:.4e}" for i in range(w0, w1))
                      + " | u " + " ".join(f"{u1[i]:+.1e}" for i in range(w0, w1)))
        # the last sample's moving cells, in detail
        last = np.flatnonzero(mask[-1])
        u_last = np.where(hm > h_dry, q_final[m, :n_cells] / np.maximum(hm, 1e-300), 0.0)
        rho, cont = rest_balance(hm, G, F[m, :n_cells], dx)
        if last.size:
            qq = lambda a: "/".join(f"{v:.2e}" for v in np.quantile(a, [0.1, 0.5, 0.9]))  # noqa: E731
            end = {"cells": int(last.size), "weak_fraction": float(weak[last].mean()),
                   "rho_quantiles": [float(v) for v in np.quantile(rho[last], [0.1, 0.5, 0.9])],
                   "h_quantiles": [float(v) for v in np.quantile(hm[last], [0.1, 0.5, 0.9])],
                   "u_quantiles": [float(v) for v in np.quantile(np.abs(u_last[last]), [0.1, 0.5, 0.9])],
                   "mass": float(np.sum(hm[last]) * dx),
                   "rho_within_2pct": float(np.mean(np.abs(rho[last] - 1) < 0.02))}
            tail_rec["moving_at_end_summary"] = end
            print(f"  moving at the end: {last.size} cells, weak {end['weak_fraction']:.2f}, mass {end['mass']:.2e}; "
                  f"10/50/90%: h {qq(hm[last])}, |u| {qq(np.abs(u_last[last]))}, rho "
                  + "/".join(f"{v:.4f}" for v in end["rho_quantiles"]) + f"; |rho - 1| < 0.02: {end['rho_within_2pct']:.2f}")
        print(f"  moving at the end ({last.size} cells; the first {show}):")
        rec["moving_at_end"] = []
        for i in last[:show]:
            e = {"cell": int(i), "x_lock": (i + 0.5) * dx, "h": float(hm[i]), "u": float(u_last[i]),
                 "delta_deg": float(delta_cell[m, i]), "weak": bool(weak[i]), "rho": float(rho[i]),
                 "continuum": float(cont[i]), "from_front": int(front - i), "switches": int(switches[i]),
                 "frac_moving": float(frac[i])}
            rec["moving_at_end"].append(e)
            print(f"   cell {i} x {e['x_lock']:.4f}: h {e['h']:.4e} u {e['u']:+.3e} delta {e['delta_deg']:.3f} "
                  f"{'WEAK' if e['weak'] else 'strong'} rho {e['rho']:.4f} cont {e['continuum']:+.4f} "
                  f"front-{e['from_front']} switches {e['switches']} moving {e['frac_moving']:.2f}")
        out.append(rec)
    print(f"\n{seconds:.0f} s")
    return out


def status_only(member_index, cells, law="coulomb", sigma=1.0, length_cm=2.0, t_max_factor=rs.T_MAX_FACTOR,
                precision="float64") -> list[dict]:
    """The members solved together with run() (no sampling): how each ended."""
    start = time.perf_counter()
    solver, *_ = build_solver(np.asarray(member_index, dtype=np.int64), cells, law, sigma, length_cm,
                              t_max_factor, precision)
    r = solver.run()
    print(f"{law}, {cells} cells/lock, {precision}, t_max factor {t_max_factor:g}: {time.perf_counter() - start:.0f} s")
    out = []
    for j, k in enumerate(member_index):
        rec = {"member": int(k), "status": Status(int(r.status[j])).name.lower(),
               "reason": Reason(int(r.reason[j])).name.lower(),
               "t_stop": None if not np.isfinite(r.t_stop[j]) else float(r.t_stop[j]),
               "refailures": int(r.refailure_count[j]), "steps": int(r.steps[j]), "runout_lock": float(r.runout[j])}
        out.append(rec)
        print(f"  member {k}: {rec['status']} ({rec['reason']}), t_stop {rec['t_stop']}, refailures {rec['refailures']}, "
              f"steps {rec['steps']}, runout {rec['runout_lock']:.4f} x0")
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--members", required=True, help="global member indices, comma separated")
    p.add_argument("--cells", type=int, default=80)
    p.add_argument("--law", default="coulomb", choices=("coulomb", "static_dynamic"))
    p.add_argument("--sigma", type=float, default=1.0)
    p.add_argument("--length-cm", type=float, default=2.0)
    p.add_argument("--t-max-factor", type=float, default=rs.T_MAX_FACTOR)
    p.add_argument("--precision", default="float64", choices=("float64", "float32"))
    p.add_argument("--tail", type=float, default=0.1)
    p.add_argument("--snapshots", type=int, default=20)
    p.add_argument("--chunk", type=int, default=16)
    p.add_argument("--json", default=None)
    p.add_argument("--status-only", action="store_true", help="solve the members together, print how each ended")
    p.add_argument("--watch", default=None, help="LO:HI: print cells LO..HI-1 at each snapshot")
    a = p.parse_args(argv)
    if a.status_only:
        recs = status_only([int(v) for v in a.members.split(",")], a.cells, a.law, a.sigma, a.length_cm,
                           a.t_max_factor, a.precision)
        if a.json:
            Path(a.json).write_text(json.dumps(recs, indent=1))
        return
    recs = diagnose([int(v) for v in a.members.split(",")], a.cells, a.law, a.sigma, a.length_cm, a.t_max_factor,
                    a.precision, a.tail, a.snapshots, a.chunk,
                    watch=None if a.watch is None else tuple(int(v) for v in a.watch.split(":")))
    if a.json:
        Path(a.json).write_text(json.dumps(recs, indent=1))


if __name__ == "__main__":
    main()
