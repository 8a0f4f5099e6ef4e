"""Active-set compaction of the cell shapes and solves of several batches together: no result
depends on which members a launch runs, nor on which batches a task solves together."""

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics, Status, solve
from slumpwarp.core.rheology import BedFriction
from slumpwarp.core.solver import SlumpSolver, run_together, should_compact
from slumpwarp.ensemble import parse_spec, runner, sample_members, storage
from slumpwarp.ensemble.runner import (group_batches, run_batch, run_batches, run_ensemble, run_task,
                                       task_key)

from ensemble_fixtures import assert_same_store, tiny_text

CELL_SHAPES = ["cell", "cell_split"]


def mixed_members() -> MemberParameters:
    """Members that stop at very different times: large eps arrest within tens of steps, small
    eps after hundreds, two slide off the chute (gravity beats friction), one meets its time
    limit mid-flow."""
    arrest = MemberParameters.from_eps([2.0, 1.2, 0.8, 0.5, 0.35], domain_length=12.0)
    gravity = np.concatenate([arrest.gravity_term, [2.0, 1.0, 0.4]])
    friction = np.concatenate([arrest.friction_term, [0.3, 0.5, 0.6]])
    length = np.concatenate([arrest.domain_length, [1.5, 3.0, 12.0]])
    t_max = np.concatenate([arrest.t_max, [100.0, 100.0, 1.7]])
    return MemberParameters(gravity, friction, length, t_max)


def assert_same_result(a, b):
    """Every array of two SolveResults (and their snapshots) bitwise equal, NaN included."""
    for name, value in vars(a).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)
    assert (a.snapshots is None) == (b.snapshots is None)
    if a.snapshots is not None:
        for name, value in vars(a.snapshots).items():
            np.testing.assert_array_equal(value, getattr(b.snapshots, name), err_msg=f"snapshots.{name}")


def run(members, shape, compact_at, steps_per_sync=8, device="cpu", **kwargs):
    """A solve of the cell shapes (on CUDA: graph replays, recorded again at each compaction)."""
    numerics = Numerics(cells_per_lock=10, kernel_shape=shape, steps_per_sync=steps_per_sync)
    solver = SlumpSolver(members, numerics, device, compact_at=compact_at, **kwargs)
    return solver, solver.run()


def test_compaction_rule():
    assert should_compact(5, 10) and should_compact(1, 10)
    assert not should_compact(6, 10)  # not worth a new graph yet
    assert not should_compact(0, 10)  # the solve is over
    assert not should_compact(10, 10, 1.0)  # nothing to drop
    assert not should_compact(1, 10, 0.0)  # off


@pytest.mark.parametrize("shape", CELL_SHAPES)
def test_compacted_launch_gives_bitwise_the_same_results(shape, device):
    members = mixed_members()
    plain_solver, plain = run(members, shape, compact_at=0.0, device=device)
    compact_solver, compacted = run(members, shape, compact_at=0.5, device=device)
    statuses = set(Status(s).name for s in plain.status)
    assert {"ARRESTED", "LEFT_CHUTE", "LIMIT_REACHED"} <= statuses, statuses
    assert plain_solver.recompactions == 0 and plain_solver.n_launched == members.n_members
    assert compact_solver.recompactions >= 1 and compact_solver.n_launched < members.n_members
    assert_same_result(plain, compacted)


def test_forced_recompaction_at_every_stop_gives_the_same_results(device):
    """compact_at near 1: a new launch each time a member stops (here at least twice)."""
    members = mixed_members()
    _, plain = run(members, "cell", compact_at=0.0, steps_per_sync=4, device=device)
    solver, forced = run(members, "cell", compact_at=0.99, steps_per_sync=4, device=device)
    assert solver.recompactions >= 2, solver.recompactions
    assert solver.n_launched == 1  # the slowest member alone at the end
    assert_same_result(plain, forced)


def test_snapshots_of_a_member_stopped_mid_launch_are_blended_once(device):
    """A member whose last step passes a snapshot time (its time limit just after it) while
    another runs on: the snapshot is interpolated once, as the member shape does, whether the
    stopped member stays in the launch or is compacted away (the cell shapes blended it again
    on every later step of the launch)."""
    slow = MemberParameters.from_eps([0.6], domain_length=8.0)
    members = MemberParameters(np.array([2.0, slow.gravity_term[0]]), np.array([0.3, slow.friction_term[0]]),
                               np.array([1.5, 8.0]), np.array([1.0, slow.t_max[0]]))
    times = [0.5, 1.0 - 1e-3, 2.0]
    # the shapes agree bitwise on the CPU; on CUDA to round-off (docs/performance.md), so
    # there the uncompacted cell shape is the reference
    shape = "member" if device == "cpu" else "cell"
    _, reference = run(members, shape, compact_at=0.0, snapshot_times=times, device=device)
    assert reference.status[0] == Status.LIMIT_REACHED and reference.steps[1] > 2 * reference.steps[0]
    for compact_at in (0.0, 0.5):
        _, cell = run(members, "cell", compact_at=compact_at, snapshot_times=times, device=device)
        assert_same_result(reference, cell)


def test_bed_field_members_compacted_give_the_same_results():
    members = MemberParameters.from_eps([1.5, 0.9, 0.6], domain_length=8.0)
    bed = BedFriction(std_deg=[0.5, 1.0, 1.0], length=0.5, delta_mean_deg=25.0, scale=2.0, seed=3,
                      member_index=np.array([4, 9, 11]))
    plain_solver, plain = run(members, "cell", compact_at=0.0, bed=bed)
    solver, compacted = run(members, "cell", compact_at=0.99, bed=bed)
    assert solver.recompactions >= 1
    assert_same_result(plain, compacted)


def test_result_of_a_slice_is_that_slice_of_the_whole_result():
    members = mixed_members()
    solver, whole = run(members, "cell", compact_at=0.5, snapshot_times=[0.5, 3.0])
    part = solver.result(slice(2, 6))
    for name, value in vars(whole).items():
        if isinstance(value, np.ndarray) and name != "x":
            np.testing.assert_array_equal(value[2:6], getattr(part, name), err_msg=name)
    np.testing.assert_array_equal(whole.snapshots.h[2:6], part.snapshots.h)
    np.testing.assert_array_equal(whole.snapshots.front[2:6], part.snapshots.front)


def test_solvers_run_together_equal_their_solves_alone():
    """Two solves advanced side by side (an ensemble task's groups) give their lone results;
    on_sync sees each solver's statuses and its returned callable runs after the next steps
    are queued."""
    a = MemberParameters.from_eps([1.5, 0.5], domain_length=10.0)
    b = MemberParameters.from_eps([0.9], domain_length=4.0)
    numerics = Numerics(cells_per_lock=10, kernel_shape="cell", steps_per_sync=8)
    solvers = [SlumpSolver(a, numerics, "cpu"), SlumpSolver(b, numerics, "cpu")]
    seen = []
    run_together(solvers, lambda statuses: (lambda: seen.append([s.copy() for s in statuses])))
    assert all(np.all(s != Status.RUNNING) for s in seen[-1]) and len(seen) > 2
    for solver, members in zip(solvers, (a, b)):
        assert_same_result(solve(members, numerics, device="cpu"), solver.result())


# --------------------------------------------------------------------------- several batches a task

def store_of(path, text):
    """A new store of the ensemble ``text`` (inputs written, no batch run)."""
    spec = parse_spec(text)
    storage.open_store(path, spec, lambda: (sample_members(spec), []), "cpu")
    return str(path)


def tiny_with_snapshots(extra_numerics: str = "", batch_size: int = 4) -> str:
    """The tiny ensemble with two solves a batch (members with and without snapshots), coarse."""
    text = tiny_text(batch_size, snapshots="times = [0.0, 1.0]\nmembers_per_case = 2")
    return text.replace("cells_per_lock = 20", "cells_per_lock = 8\nsteps_per_sync = 16" + extra_numerics)


def test_batches_solved_together_write_the_store_of_batches_solved_alone(tmp_path):
    """Four batches in one task (each batch in two solves, with and without snapshots: the
    solves span the batches) give bitwise the store that four one-batch tasks write, and each
    batch is written at the first sync after its slowest member stopped."""
    text = tiny_with_snapshots(batch_size=6)
    alone = store_of(tmp_path / "alone.zarr", text)
    for b in range(4):
        run_batch(alone, b, "cpu")
    together = store_of(tmp_path / "together.zarr", text)
    infos = run_batches(together, [0, 1, 2, 3], "cpu")
    assert_same_store(alone, together)
    steps = storage.reopen(together)["steps"][:]
    syncs = [-(-int(steps[6 * info["batch"]:6 * info["batch"] + 6].max()) // 16) for info in infos]
    assert sorted(info["batch"] for info in infos) == [0, 1, 2, 3]
    assert syncs == sorted(syncs) and [info["batch"] for info in infos] != [0, 1, 2, 3]


def test_a_task_skips_batches_already_done(tmp_path):
    path = store_of(tmp_path / "s.zarr", tiny_with_snapshots())
    run_batch(path, 1, "cpu")
    infos = run_task(path, [1, 3], "cpu", report=lambda info: None)
    assert [(i["batch"], i.get("skipped", False)) for i in infos] == [(1, True), (3, False)]
    assert storage.done_batches(storage.reopen(path)).tolist() == [0, 1, 0, 1, 0]


def test_batches_into_tasks():
    tails = [5.0, 1.0, 9.0, 3.0, 7.0]
    # one round (two workers, three batches a task fit): dealt out, dearest first
    assert group_batches([0, 1, 2, 3, 4], tails, 3, 2) == [[0, 1, 2], [3, 4]]  # 2 0 1 | 4 3
    # more than a round: runs of alike cost, the dearest run first
    assert group_batches([0, 1, 2, 3, 4], tails, 2, 1) == [[2, 4], [0, 3], [1]]
    assert group_batches([0, 1, 2, 3, 4], tails, 5, 1) == [[0, 1, 2, 3, 4]]
    assert group_batches([3, 4], [0.0, 0.0], 1, 4) == [[3], [4]]
    assert task_key([7]) == "batch-7" and task_key([2, 5, 9]) == "batches-2-and-2-more"


@pytest.mark.slow
def test_run_with_tasks_of_several_batches_equals_a_run_of_one_batch_tasks(tmp_path, monkeypatch):
    """run_ensemble in this process and on a 2-worker dask cluster with tasks of several batches
    (the CUDA plan, forced on CPU; the "cell" shape, compacted): the store of one-batch tasks,
    every batch counted once (from the workers' events or the tasks' results)."""
    from distributed import LocalCluster
    text = tiny_with_snapshots('\nkernel_shape = "cell"')
    reference = tmp_path / "ref.zarr"
    run_ensemble(text, reference, device="cpu", workers=0, progress="none")
    monkeypatch.setattr(runner, "plan_tasks", lambda spec, root, todo, device, n: [[0, 2, 4], [1, 3]])
    here = run_ensemble(text, tmp_path / "here.zarr", device="cpu", workers=0, progress="log")
    assert here.batches_run == 5
    assert_same_store(reference, tmp_path / "here.zarr")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        spread = run_ensemble(text, tmp_path / "dask.zarr", device="cpu", scheduler=c.scheduler_address,
                              progress="log")
    assert spread.batches_run == 5 and spread.batches_skipped == 0
    assert_same_store(reference, tmp_path / "dask.zarr")


def test_auto_batch_size_on_cuda_is_not_split_for_load_balance(monkeypatch):
    """On CUDA "auto" gives every GPU a batch, no more (a task solves its batches together);
    on CPU every core still gets four."""
    monkeypatch.setattr(runner.memory, "max_batch_size", lambda *a, **k: 10 ** 6)
    spec = parse_spec(tiny_text(4).replace("batch_size = 4", 'batch_size = "auto"'))
    sample = lambda: (sample_members(spec), [])  # noqa: E731
    assert runner.auto_batch_size(spec, "unused.zarr", sample, "cuda:0", 1, True) == 19
    assert runner.auto_batch_size(spec, "unused.zarr", sample, "cuda:0", 2, True) == 10
    assert runner.auto_batch_size(spec, "unused.zarr", sample, "cpu", 1, True) == 5


def test_cuda_plan_puts_as_many_batches_in_a_task_as_fit(tmp_path, monkeypatch):
    path = store_of(tmp_path / "p.zarr", tiny_with_snapshots())
    root, spec = storage.reopen(path), storage.spec_of(storage.reopen(path))
    monkeypatch.setattr(runner.memory, "max_task_members", lambda *a, **k: 9)  # two batches of 4
    tasks = runner.plan_tasks(spec, root, [0, 1, 2, 3, 4], "cuda:0", 1)
    assert sorted(b for t in tasks for b in t) == [0, 1, 2, 3, 4]
    assert len(tasks) == 3 and all(len(t) <= 2 for t in tasks)
    assert runner.plan_tasks(spec, root, [0, 1, 2, 3, 4], "cpu", 1) == [[0], [1], [2], [3], [4]]
    monkeypatch.setattr(runner.memory, "max_task_members", lambda *a, **k: 10 ** 6)
    assert runner.plan_tasks(spec, root, [1, 3, 4], "cuda:0", 1) == [[1, 3, 4]]
