"""Every result of a set of solver scenarios, dumped or compared byte for byte: the check that a
kernel change left every bit as it was (docs/performance.md, issue 26).

    python scripts/kernel_dump.py dump before.npz [--shape member]
    python scripts/kernel_dump.py compare before.npz [--shape member]

24 scenarios in both precisions: every friction law (the hysteresis law with and without an
offset), a collapse source, a bed field (under Coulomb and static_dynamic), slip events, a
resting deposit with friction drops (surges), shape factor 1.25, limiter theta = 1, causality
off, refailure tracking off, snapshots, axisymmetric, periodic, an inflow that shuts off, an
open back, a wall at the end, viscous members (with inviscid ones in the same launch), and 160
steps of the bench's steps workload. Each is solved to its end (or advanced), and the
dump holds its SolveResult arrays, snapshots, final (h, q) and every Members array except the
cell shapes' stage-one copy of the causality state (crossing_time, depth_before), which the
member kernel no longer writes. ``compare`` prints the keys and scenarios that differ (floats
compared as bytes: -0 against +0 and NaN payloads count) and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.bench.workloads import steps_members
from slumpwarp.core.boundaries import Boundaries
from slumpwarp.core.initial_states import Disturbance, UniformLayer
from slumpwarp.core.kernels.structs import Members
from slumpwarp.core.rheology import BedFriction, ClosureParameters, Rheology
from slumpwarp.core.solver import SlumpSolver

#: Members arrays that only the cell shapes write
NOT_COMPARED = ("crossing_time", "depth_before")


def scenarios():
    """(name, solver arguments; "advance": a number of steps instead of a run to the end)."""
    lock = MemberParameters.from_eps([0.35, 0.6, 0.9, 1.3], domain_length=6.0)
    yield "lock", dict(members=lock, numerics=dict(cells_per_lock=20))
    yield "lock_theta1", dict(members=lock, numerics=dict(cells_per_lock=20, limiter_theta=1.0))
    yield "lock_nocausality", dict(members=lock, numerics=dict(cells_per_lock=20, causality=False))
    yield "lock_notrack", dict(members=lock, numerics=dict(cells_per_lock=20),
                               rheology=Rheology(track_refailure=False))
    yield "lock_snapshots", dict(members=lock, numerics=dict(cells_per_lock=16, steps_per_sync=7),
                                 snapshot_times=[0.0, 0.3, 0.31, 1.0, 2.5, 7.0])
    yield "axisymmetric", dict(members=MemberParameters(0.0, np.array([0.2, 0.5]), 5.0, 50.0),
                               numerics=dict(cells_per_lock=16, geometry="axisymmetric"))
    flat = MemberParameters(0.0, np.array([0.125, 0.5]), 14.0, 300.0)
    laws = {
        "beta1.25": (Rheology(shape_factor=1.25), None),
        "mu_i": (Rheology(law="mu_i"), ClosureParameters(friction_increment=0.3, inertial_scale=0.05)),
        "hysteresis": (Rheology(law="hysteresis"),
                       ClosureParameters(friction_increment=0.3, static_increment=0.05, stop_length=0.05)),
        "hysteresis_offset": (Rheology(law="hysteresis"),
                              ClosureParameters(friction_increment=0.3, static_increment=0.05,
                                                stop_length=0.05, flow_rule_beta=0.65,
                                                flow_rule_offset=0.3, transition_froude=0.2)),
        "pouliquen": (Rheology(law="pouliquen"),
                      ClosureParameters(friction_increment=0.3, stop_length=0.05)),
        "static_dynamic_collapse": (Rheology(law="static_dynamic"),
                                    ClosureParameters(static_increment=0.05, collapse_time=0.7)),
    }
    for name, (rheology, closure) in laws.items():
        yield name, dict(members=flat, numerics=dict(cells_per_lock=16), rheology=rheology,
                         closure=closure)
    yield "collapse", dict(members=lock, numerics=dict(cells_per_lock=20),
                           closure=ClosureParameters(collapse_time=np.array([0.0, 0.5, 2.0, 4.0])))
    slope = MemberParameters.from_eps([1.5, 0.9, 0.6], domain_length=8.0)
    yield "bed_field", dict(members=slope, numerics=dict(cells_per_lock=16),
                            bed=BedFriction(std_deg=[0.5, 1.0, 1.0], length=0.5, delta_mean_deg=25.0,
                                            scale=2.0, seed=3))
    yield "bed_field_static_dynamic", dict(members=slope, numerics=dict(cells_per_lock=16),
                                           rheology=Rheology(law="static_dynamic"),
                                           closure=ClosureParameters(static_increment=0.05),
                                           bed=BedFriction(std_deg=1.0, length=0.5,
                                                           delta_mean_deg=25.0, scale=2.0, seed=3))
    yield "slip_events", dict(members=slope, numerics=dict(cells_per_lock=16),
                              bed=BedFriction(std_deg=[0.0, 1.0, 0.5], length=0.3, delta_mean_deg=20.0,
                                              scale=2.0, seed=4, slip_rate=0.5, slip_window=10.0,
                                              slip_drop_deg=3.0, slip_size=0.2, slip_duration=1.0,
                                              max_slip_events=64))
    n = 20
    x = (np.arange(8 * n) + 0.5) / n
    deposit = np.maximum(0.9 * 0.2 * (4.0 - x), 0.0)  # at rest below its friction (tests/test_refailure.py)
    drops = np.array([[[1.0, 3.0, 0.5, 2.5, 0.6]], [[1.0, 2.0, 2.0, 3.5, 0.4]],
                      [[0.5, 30.0, 0.0, 8.0, 0.1]]])
    yield "resting_deposit", dict(members=MemberParameters(2.0, np.full(3, 2.2), 8.0, 60.0),
                                  numerics=dict(cells_per_lock=n), initial_depth=deposit,
                                  initial_deposit=True,
                                  bed=BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0,
                                                  scale=5.0, events=drops))
    yield "periodic", dict(members=MemberParameters([0.5, 0.6], [0.5, 0.3], 4.0, 6.0),
                           numerics=dict(cells_per_lock=20,
                                         boundaries=Boundaries(left="periodic", right="periodic")),
                           initial=UniformLayer(depth=0.5, velocity=0.7,
                                                disturbance=Disturbance(2.0, 0.3, 0.05)),
                           snapshot_times=np.linspace(0.0, 6.0, 13))
    yield "inflow", dict(members=MemberParameters(0.3, np.array([0.35, 0.5]), 6.0, 40.0),
                         numerics=dict(cells_per_lock=16,
                                       boundaries=Boundaries(left="inflow", right="open", inflow_depth=0.3,
                                                             inflow_velocity=0.5, inflow_until=3.0)))
    yield "open_back", dict(members=MemberParameters(0.0, np.array([0.1, 0.3]), 6.0, 30.0),
                            numerics=dict(cells_per_lock=16, boundaries=Boundaries(left="open", right="wall")),
                            initial=UniformLayer(depth=0.4, velocity=-0.5))
    yield "wall_end", dict(members=MemberParameters(0.4, np.array([0.35, 0.6]), 3.0, 40.0),
                           numerics=dict(cells_per_lock=16, boundaries=Boundaries(left="wall", right="wall")))
    # viscous members beside inviscid ones (nu = 0 in the same launch), with refailure tracking,
    # on a lock and on a resting deposit with friction drops
    yield "viscous_lock", dict(members=lock, numerics=dict(cells_per_lock=20),
                               closure=ClosureParameters(viscosity=np.array([0.0, 0.02, 0.1, 0.005])))
    yield "viscous_deposit", dict(members=MemberParameters(2.0, np.full(3, 2.2), 8.0, 60.0),
                                  numerics=dict(cells_per_lock=n), initial_depth=deposit,
                                  initial_deposit=True,
                                  closure=ClosureParameters(viscosity=np.array([0.05, 0.0, 0.01])),
                                  bed=BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0,
                                                  scale=5.0, events=drops))
    members, h0 = steps_members(24, 512)
    yield "steps", dict(members=members, numerics=dict(cells_per_lock=64), initial_depth=h0,
                        advance=160)


def solve_scenario(shape: str, precision: str, scenario: dict) -> dict:
    kwargs = {k: v for k, v in scenario.items() if k not in ("members", "numerics", "advance")}
    numerics = Numerics(kernel_shape=shape, precision=precision, **scenario["numerics"])
    solver = SlumpSolver(scenario["members"], numerics, "cpu", **kwargs)
    out = {}
    if "advance" in scenario:
        solver.advance(scenario["advance"])
    else:
        result = solver.run()
        out.update({f"result.{k}": v for k, v in vars(result).items() if isinstance(v, np.ndarray)})
        if result.snapshots is not None:
            out.update({f"snapshots.{k}": v for k, v in vars(result.snapshots).items()
                        if isinstance(v, np.ndarray)})
    out["h"], out["q"] = solver.h.numpy(), solver.q.numpy()
    for name in Members.vars:
        array = getattr(solver.member_state, name)
        if name not in NOT_COMPARED and hasattr(array, "numpy"):
            out[f"members.{name}"] = array.numpy()
    return out


def dump(shape: str) -> dict:
    return {f"{precision}/{name}/{key}": value
            for precision in ("float64", "float32") for name, scenario in scenarios()
            for key, value in solve_scenario(shape, precision, scenario).items()}


def same(a: np.ndarray, b: np.ndarray | None) -> bool:
    return (b is not None and a.shape == b.shape and a.dtype == b.dtype
            and (a.tobytes() == b.tobytes() if a.dtype.kind in "fc" else np.array_equal(a, b)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("dump", "compare"))
    ap.add_argument("path")
    ap.add_argument("--shape", default="member", choices=("member", "lanes", "cell", "cell_split"))
    args = ap.parse_args()
    now = dump(args.shape)
    if args.mode == "dump":
        np.savez(args.path, **now)
        print(f"{len(now)} arrays written to {args.path}")
        return 0
    reference = np.load(args.path)
    differ = [k for k in reference.files if not same(reference[k], now.get(k))]
    for key in differ:
        print("differs:", key)
    print(f"{len(reference.files)} arrays compared, {len(differ)} differ; scenarios that differ:",
          " ".join(sorted({"/".join(k.split("/")[:2]) for k in differ})) or "none")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
