"""The CPU's lane kernel (kernels.lanes, kernel_shape "lanes"): L members per thread in SIMD
lanes, bit for bit the member shape's results (docs/performance.md, "The lane kernel")."""

import glob
import os
import re
import shutil
import subprocess

import numpy as np
import pytest
import warp as wp

from slumpwarp.core.initial_states import Disturbance, UniformLayer
from slumpwarp.core.kernels import lanes
from slumpwarp.core.kernels.structs import Members
from slumpwarp.core.parameters import MemberParameters, Numerics
from slumpwarp.core.rheology import BedFriction, ClosureParameters, Rheology
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.core.status import Status

#: Members arrays only the cell shapes write (scripts/kernel_dump.py)
NOT_COMPARED = ("crossing_time", "depth_before")


def releases(n=21):
    """Lock releases that arrest near the wall, far down the chute, at its end, and that leave
    it (eps^3 <= 0), on chutes of different lengths: groups of lanes whose members stop at
    different steps and span different cells, and a last group with empty lanes."""
    eps = np.linspace(-0.3, 1.4, n)
    eps3 = np.sign(eps) * np.abs(eps) ** 3
    gravity = np.full(n, 0.4)
    return MemberParameters(gravity, gravity + eps3, np.linspace(6.0, 14.0, n), np.full(n, 60.0))


SCENARIOS = {
    "lock": dict(members=releases()),
    "causality off": dict(members=releases(), numerics=dict(causality=False)),
    "no refailure tracking": dict(members=releases(), rheology=Rheology(track_refailure=False)),
    "refined start": dict(members=releases(), numerics=dict(start_refinement=4)),
    "snapshots": dict(members=releases(), snapshot_times=[0.3, 1.0, 2.5, 7.0, 40.0]),
    "snapshots, refined start": dict(members=releases(), numerics=dict(start_refinement=4),
                                     snapshot_times=[0.2, 0.6, 3.0]),
    "minmod, shape factor": dict(members=releases(), numerics=dict(limiter_theta=1.0),
                                 rheology=Rheology(shape_factor=1.25)),
    # a rough bed (a friction field per cell) under the static_dynamic law, and with the
    # refined start, whose fine run shares the bed
    "bed field, static_dynamic": dict(
        members=releases(), rheology=Rheology(law="static_dynamic"),
        closure=ClosureParameters(static_increment=0.05),
        bed=BedFriction(std_deg=1.0, length=0.5, delta_mean_deg=25.0, scale=2.0, seed=3)),
    "bed field, refined start": dict(
        members=releases(), numerics=dict(start_refinement=4),
        bed=BedFriction(std_deg=0.5, length=0.5, delta_mean_deg=25.0, scale=2.0, seed=5)),
    # a resting layer whose bump fails on a slope above the friction of some members: a
    # resting prefix at the wall, resting/moving faces, refailure bookkeeping
    "resting layer": dict(members=MemberParameters(np.full(12, 0.5), np.linspace(0.45, 0.7, 12),
                                                   8.0, 30.0),
                          initial=UniformLayer(0.3, extent=(0.0, 6.0), at_rest=True,
                                               disturbance=Disturbance(3.0, 0.5, 0.4))),
}


def solve_with(shape, precision, scenario):
    numerics = Numerics(cells_per_lock=20, precision=precision, kernel_shape=shape,
                        steps_per_sync=64, **scenario.get("numerics", {}))
    solver = SlumpSolver(scenario["members"], numerics, "cpu", rheology=scenario.get("rheology"),
                         closure=scenario.get("closure"), bed=scenario.get("bed"),
                         initial=scenario.get("initial"),
                         snapshot_times=scenario.get("snapshot_times"))
    return solver, solver.run()


@pytest.mark.parametrize("name", SCENARIOS)
def test_lanes_give_the_member_shapes_bits(name, precision):
    member, member_result = solve_with("member", precision, SCENARIOS[name])
    lane, lane_result = solve_with("lanes", precision, SCENARIOS[name])
    assert lane.kernel_shape == "lanes" and member.kernel_shape == "member"
    for key, value in vars(member_result).items():
        if isinstance(value, np.ndarray):
            other = getattr(lane_result, key)
            assert value.dtype == other.dtype and value.tobytes() == other.tobytes(), key
    if member_result.snapshots is not None:
        # profiles on every chute at the first time, and still some wet at the last one
        first, last = member_result.snapshots.h[:, 0], member_result.snapshots.h[:, -1]
        assert np.all(np.isfinite(first[:, :member.n_cells.min()])) and np.any(last > 0)
        for key, value in vars(member_result.snapshots).items():
            if isinstance(value, np.ndarray):
                assert value.tobytes() == getattr(lane_result.snapshots, key).tobytes(), key
    for key in ("h", "q"):
        assert getattr(member, key).numpy().tobytes() == getattr(lane, key).numpy().tobytes(), key
    for key in Members.vars:
        a, b = getattr(member.member_state, key), getattr(lane.member_state, key)
        if key not in NOT_COMPARED and hasattr(a, "numpy"):
            assert a.numpy().tobytes() == b.numpy().tobytes(), f"members.{key}"
    # the scenario is not trivial: members stop in different ways and at different steps
    assert np.unique(member_result.steps).size > 3


SLIP_EVENTS = BedFriction(std_deg=0.5, length=0.3, delta_mean_deg=20.0, scale=2.0, seed=4,
                          slip_rate=0.5, slip_window=10.0, slip_drop_deg=3.0, slip_size=0.2,
                          slip_duration=1.0, max_slip_events=8)


@pytest.mark.parametrize("numerics, rheology, bed", [
    (dict(geometry="axisymmetric"), None, None),
    (dict(), Rheology(law="mu_i"), None),
    (dict(boundaries=dict(right="wall")), None, None),
    (dict(), None, SLIP_EVENTS),
    (dict(start_refinement=4), None, SLIP_EVENTS),  # the fine run's shared bed too
])
def test_solves_the_lanes_do_not_cover_take_the_member_shape(numerics, rheology, bed):
    from slumpwarp.core.boundaries import Boundaries
    if "boundaries" in numerics:
        numerics = dict(numerics, boundaries=Boundaries(**numerics["boundaries"]))
    solver = SlumpSolver(MemberParameters.from_eps([0.5, 0.8], domain_length=6.0),
                         Numerics(cells_per_lock=10, kernel_shape="lanes", **numerics), "cpu",
                         rheology=rheology, bed=bed)
    assert solver.kernel_shape == "member"
    reference = SlumpSolver(MemberParameters.from_eps([0.5, 0.8], domain_length=6.0),
                            Numerics(cells_per_lock=10, kernel_shape="member", **numerics), "cpu",
                            rheology=rheology, bed=bed)
    a, b = solver.run(), reference.run()
    assert a.h_inf.tobytes() == b.h_inf.tobytes() and a.steps.tobytes() == b.steps.tobytes()


def test_auto_is_the_lane_kernel_on_the_cpu():
    solver = SlumpSolver(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=10), "cpu")
    assert solver.kernel_shape == "lanes"
    rough = SlumpSolver(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=10), "cpu",
                        bed=BedFriction(std_deg=0.5, length=0.5, delta_mean_deg=25.0, scale=2.0))
    assert rough.kernel_shape == "member"  # not faster there: lanes only when asked for
    with_snapshots = SlumpSolver(MemberParameters.from_eps([0.5]), Numerics(cells_per_lock=10),
                                 "cpu", snapshot_times=[0.5])
    assert with_snapshots.kernel_shape == "lanes"


def test_lane_groups_hold_every_member_once():
    friction = np.linspace(0.1, 0.9, 13)  # eps^3 = F - G from -0.1 to 0.7
    order = lanes.lane_order(np.full(13, 0.2), friction, np.full(13, 8.0))
    groups = lanes.lane_groups(order, 8)
    assert groups.shape == (16,) and np.all(groups[13:] == -1)
    assert sorted(groups[:13]) == list(range(13))
    # by expected work: arresting members from the fastest (largest eps^3) on, the slowest
    # (eps^3 = 1/30, which runs to the time limit's order, 2/eps^3 = 60) last; those that
    # slide off the chute (eps^3 < 0) in between
    eps3 = friction - 0.2
    arresting = order[eps3[order] > 0]
    assert np.all(np.diff(eps3[arresting]) < 0) and order[-1] == 2


def _packed_arithmetic(module_name):
    """Packed (ymm or zmm) double/single multiplies and adds in the lane module's object file."""
    cache = wp.config.kernel_cache_dir
    objects = glob.glob(os.path.join(cache, f"wp_{module_name}_*", "*.o"))
    if not objects:
        pytest.skip("the lane module's object file is not in the kernel cache")
    text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", max(objects, key=os.path.getmtime)],
                          check=True, capture_output=True, text=True).stdout
    return len(re.findall(r"\bv(mul|add|sub)p[sd]\s+%[yz]mm", text))


@pytest.mark.skipif(shutil.which("objdump") is None, reason="needs objdump")
def test_the_lane_loops_are_vectorised():
    """A change that keeps the compiler from vectorising the lane loops leaves the results as
    they are and costs their speed (docs/performance.md): the object holds packed arithmetic."""
    kernel, width, _, _ = lanes.lane_kernel("float64")
    wp.load_module(kernel.module, device="cpu")
    assert _packed_arithmetic(kernel.module.name) > 200
