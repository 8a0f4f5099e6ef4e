"""Run an ensemble into its zarr store through dask.distributed: one task per batch on CPU,
on CUDA one task per group of batches that fit the device together.

    summary = run_ensemble("ensembles/quickstart.toml", "quickstart.zarr", device="cpu")
    ds = storage.open_results("quickstart.zarr")

The main process validates the spec, samples every member's inputs and writes
them (with the metadata template) before any solving, then warms the Warp
kernel cache so workers load compiled kernels instead of compiling each. Each
task reads its members' inputs from the store, solves them, and writes each
batch's chunks and finally its completion flag as soon as that batch's members
have all stopped, so memory is bounded by one task per worker and an
interrupted run resumes with only the missing batches. On CPU a task is one
batch (many small tasks balance the cores); on CUDA a task solves as many
batches as fit the device at once (``plan_tasks``): the solver drops stopped
members from its launches, so the task costs about the steps of its slowest
member instead of the sum of its batches' slowest.

By default a LocalCluster is started: one worker process per core on CPU
(``threads_per_worker=1``; Warp's CPU backend is single-threaded) or one per
GPU on CUDA. ``scheduler=ADDRESS`` uses an existing cluster instead (its
workers must have slumpwarp installed and see the store path). ``workers=0``
runs the batches in this process, without dask (for debugging).

`slumpwarp calibrate` runs each round's chunks through the same pieces (calibration/forward.py):
:func:`dask_client` (the cluster), :func:`run_tasks` (submit, count, cancel), :class:`Tracker`
(the progress and the time left), :func:`check_workers`, :func:`check_scheduler` and
:func:`worker_device`.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Callable, Literal

import numpy as np

from ..core import memory
from ..core.parameters import MemberParameters, ParameterError  # ParameterError: re-exported for the CLI
from ..core.rheology import ClosureParameters
from ..core.solver import Reason, SlumpSolver, SolveResult, Status, resolve_device, run_together, solve
from . import cost, storage, store_lock, verify
from .sampling import friction_warnings, sample_members, solve_group_keys, solve_inputs
from .spec import AUTO_BATCH, EnsembleSpec, load_spec, parse_spec

log = logging.getLogger("slumpwarp.runner")  # the name in the CLI's progress lines; kept across the move

Progress = Literal["bar", "log", "none"]


class EnsembleRunError(RuntimeError):
    """Some batches failed; the others are saved and a re-run retries only the missing ones."""


@dataclass
class RunSummary:
    """What one call of :func:`run_ensemble` did."""

    store: str
    members_total: int
    batches_total: int
    batches_run: int
    batches_skipped: int  # already done before this call
    wall_s: float
    workers: set[str] = field(default_factory=set)  # dask worker addresses that ran batches
    status_counts: dict[str, int] = field(default_factory=dict)  # over the whole store


# --------------------------------------------------------------------------- the task


def run_batch(store_path: str, batch: int, device: str) -> dict:
    """Solve one batch and write it: results, deposit, snapshots, digest, then (last) its flag
    (a CPU task: :func:`run_task`).

    A batch is solved as one solve per group of members sharing a closure variant, a bed
    covariance and whether they record snapshots (:func:`solve_groups`), one after another:
    only members that record snapshots carry the snapshot buffers (snapshots are interpolated
    inside steps and change no result), and a solve shares one Rheology. Members are
    independent in the solver, so the split never changes a member's result."""
    t0 = time.perf_counter()
    root = storage.reopen(store_path)
    spec = storage.spec_of(root)
    rows = storage.batch_slice(root, batch)
    inputs = storage.read_inputs(root, rows)
    n = rows.stop - rows.start
    wants = _snapshot_wants(inputs, n)
    dev = worker_device(device)
    parts = []
    for picked, snapshots in solve_groups(spec, inputs, wants):
        members, kwargs = _group_inputs(spec, inputs, np.arange(rows.start, rows.stop), picked,
                                        snapshots)
        parts.append((picked, solve(members, spec.numerics.numerics, device=dev, **kwargs)))
    result = parts[0][1] if len(parts) == 1 else _merge(parts, n)
    storage.write_batch(root, batch, result, inputs, np.flatnonzero(wants))
    return _batch_info(batch, rows, result, time.perf_counter() - t0)


def run_task(store_path: str, batches: list[int], device: str, report=None) -> list[dict]:
    """One task of a run (a dask task, or a step of a run without dask): the batches not yet
    flagged done among ``batches`` (a batch already done, in a task retried after its worker
    died, is reported as skipped). A CPU task of one batch is :func:`run_batch`; on CUDA, or
    with several batches, they are solved together and written as they finish
    (:func:`run_batches`). ``report(info)`` after each batch (default: an event for the
    client on a dask worker, for the progress bar)."""
    report = report_to_client if report is None else report
    root = storage.reopen(store_path)
    done = storage.done_batches(root)
    infos = [_skipped_info(root, b) for b in batches if done[b]]
    for info in infos:
        report(info)
    todo = [b for b in batches if not done[b]]
    if len(todo) == 1 and not device.startswith("cuda"):
        infos.append(run_batch(store_path, todo[0], device))
        report(infos[-1])
    elif todo:
        infos += run_batches(store_path, todo, device, report)
    return infos


def run_batches(store_path: str, batches: list[int], device: str, report=None) -> list[dict]:
    """Solve several batches together, writing each as soon as all its members have stopped:
    results, deposit, snapshots, digest, then (last) its flag. Returns one info per batch,
    in the order written; ``report(info)`` is called after each write.

    The members of all the batches are split into solves by :func:`solve_groups` (closure
    variant, bed covariance, snapshots), as :func:`run_batch` splits one batch, and the
    solves run side by side (core.solver.run_together), so the task costs about the steps
    of its slowest member. Members are independent in the solver, so neither the split nor
    the batches solved together ever change a member's result."""
    t0 = time.perf_counter()
    root = storage.reopen(store_path)
    spec = storage.spec_of(root)
    task = _TaskMembers.read(root, batches)
    dev = worker_device(device)
    solves = [_GroupSolve(picked, _group_solver(spec, task, picked, snapshots, dev))
              for picked, snapshots in solve_groups(spec, task.inputs, task.wants)]
    writer = _BatchWriter(root, task, solves, t0, report)
    run_together([g.solver for g in solves], writer.on_sync)
    return writer.infos


@dataclass
class _TaskMembers:
    """The members of the batches a task solves: each batch's rows of the store and inputs
    (as read, for its digest), and all of them concatenated in batch order (the task's
    positions); ``offsets[j]``: the first position of batch j (the total at the end)."""

    batches: list[int]
    rows: list[slice]
    batch_inputs: list[dict]
    inputs: dict
    member_index: np.ndarray
    wants: np.ndarray  # records snapshots
    offsets: np.ndarray

    @classmethod
    def read(cls, root, batches) -> "_TaskMembers":
        rows = [storage.batch_slice(root, b) for b in batches]
        batch_inputs = [storage.read_inputs(root, r) for r in rows]
        inputs = {k: np.concatenate([part[k] for part in batch_inputs]) for k in batch_inputs[0]}
        offsets = np.cumsum([0] + [r.stop - r.start for r in rows])
        wants = _snapshot_wants(inputs, int(offsets[-1]))
        index = np.concatenate([np.arange(r.start, r.stop) for r in rows])
        return cls(list(batches), rows, batch_inputs, inputs, index, wants, offsets)

    def batch_positions(self, j: int, positions: np.ndarray) -> tuple[int, int]:
        """The range [lo, hi) of the sorted task ``positions`` that falls in batch j."""
        lo, hi = np.searchsorted(positions, self.offsets[j:j + 2])
        return int(lo), int(hi)


@dataclass
class _GroupSolve:
    """One solve of a task: its members' task positions (sorted) and its solver."""

    positions: np.ndarray
    solver: SlumpSolver


def _snapshot_wants(inputs: dict, n: int) -> np.ndarray:
    """Which of the n members record snapshots."""
    return inputs["has_snapshots"].astype(bool) if "has_snapshots" in inputs else np.zeros(n, bool)


def _group_inputs(spec: EnsembleSpec, inputs: dict, member_index: np.ndarray, picked: np.ndarray,
                  snapshots: bool):
    """(MemberParameters, solver keyword arguments) of one solve: the members ``picked`` of
    ``inputs`` (global indices ``member_index[picked]``), with the snapshot times if they
    record snapshots."""
    part = {k: v[picked] for k, v in inputs.items()}
    solver_in = solve_inputs(spec, part, member_index[picked], t_max=spec.numerics.numerics.t_max)
    extra = {"snapshot_times": spec.snapshots.times} if snapshots else {}
    return solver_in.members, {**solver_in.kwargs(), **extra}


def _group_solver(spec: EnsembleSpec, task: _TaskMembers, picked: np.ndarray, snapshots: bool,
                  device: str) -> SlumpSolver:
    members, kwargs = _group_inputs(spec, task.inputs, task.member_index, picked, snapshots)
    return SlumpSolver(members, spec.numerics.numerics, device, **kwargs)


class _BatchWriter:
    """run_together's ``on_sync`` for a task: a batch whose members have all stopped, in every
    solve, has its results read at that sync and is written (storage.write_batch) while the
    next steps run; ``infos``: one per batch written."""

    def __init__(self, root, task: _TaskMembers, solves: list[_GroupSolve], t0: float, report):
        self.root, self.task, self.solves, self.t0, self.report = root, task, solves, t0, report
        self.pending = list(range(len(task.batches)))
        self.infos: list[dict] = []

    def on_sync(self, statuses: list[np.ndarray]):
        ready = [j for j in self.pending if self._stopped(j, statuses)]
        if not ready:
            return None
        self.pending = [j for j in self.pending if j not in ready]
        results = [(j, self._result(j)) for j in ready]
        return lambda: self._write(results)

    def _stopped(self, j: int, statuses: list[np.ndarray]) -> bool:
        for g, status in zip(self.solves, statuses):
            lo, hi = self.task.batch_positions(j, g.positions)
            if np.any(status[lo:hi] == Status.RUNNING):
                return False
        return True

    def _result(self, j: int) -> SolveResult:
        """Batch j's result from the rows of every solve that holds some of its members."""
        parts = []
        for g in self.solves:
            lo, hi = self.task.batch_positions(j, g.positions)
            if hi > lo:
                parts.append((g.positions[lo:hi] - self.task.offsets[j], g.solver.result(slice(lo, hi))))
        n = int(self.task.offsets[j + 1] - self.task.offsets[j])
        return parts[0][1] if len(parts) == 1 else _merge(parts, n)

    def _write(self, results: list[tuple[int, SolveResult]]) -> None:
        task = self.task
        for j, result in results:
            wants = task.wants[task.offsets[j]:task.offsets[j + 1]]
            storage.write_batch(self.root, task.batches[j], result, task.batch_inputs[j], np.flatnonzero(wants))
            info = _batch_info(task.batches[j], task.rows[j], result, time.perf_counter() - self.t0)
            self.infos.append(info)
            if self.report is not None:
                self.report(info)


def _batch_info(batch: int, rows: slice, result: SolveResult, seconds: float) -> dict:
    """What a task reports of a batch it wrote (the progress line, failed members)."""
    status = np.asarray(result.status)
    return {"batch": batch, "members": rows.stop - rows.start, "seconds": seconds,
            "worker": worker_address(), "status": np.bincount(status, minlength=len(Status)).tolist(),
            "failed": [(int(rows.start + k), Reason(int(result.reason[k])).name.lower())
                       for k in np.flatnonzero(status == Status.FAILED)]}


def _skipped_info(root, batch: int) -> dict:
    """The info of a batch a task found done already (counted, not solved again)."""
    rows = storage.batch_slice(root, batch)
    return {"batch": batch, "members": rows.stop - rows.start, "seconds": 0.0, "worker": worker_address(),
            "status": [], "failed": [], "skipped": True}


#: the dask event topic of a batch written (a worker's message to the client's progress bar)
BATCH_TOPIC = "slumpwarp-batch"


def report_to_client(info: dict) -> None:
    """On a dask worker: the batch's info as an event for the client; elsewhere nothing."""
    try:
        from distributed import get_worker
        get_worker().log_event(BATCH_TOPIC, info)
    except (ImportError, ValueError):
        pass


def solve_groups(spec: EnsembleSpec, inputs: dict, wants: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """The solves of a task's members (one batch's or several's, ``inputs`` concatenated):
    (positions, ascending, record snapshots), one per distinct (variant, bed covariance,
    snapshots) in order of first appearance."""
    keys = solve_group_keys(spec, inputs) * 2 + wants.astype(np.int64)
    _, first = np.unique(keys, return_index=True)
    return [(np.flatnonzero(keys == keys[i]), bool(wants[i])) for i in sorted(first)]


def _merge(parts: list[tuple[np.ndarray, SolveResult]], n: int) -> SolveResult:
    """One batch's result from the results of its solves (``parts``: (positions in the batch,
    result)), field by field: every (member,) result, the deposit (padded with NaN to the
    widest grid) and the snapshots of the one part that has them."""
    merged = {}
    for name in storage.RESULTS:
        values = [np.asarray(getattr(r, name)) for _, r in parts]
        out = np.empty(n, dtype=np.result_type(*values))
        for (picked, _), v in zip(parts, values):
            out[picked] = v
        merged[name] = out
    width = max(r.deposit.shape[1] for _, r in parts)
    deposit = np.full((n, width), np.nan)
    for picked, r in parts:
        deposit[picked, : r.deposit.shape[1]] = r.deposit
    x = max((r.x for _, r in parts), key=lambda a: a.size)
    with_snapshots = [r for _, r in parts if r.snapshots is not None]
    if len(with_snapshots) > 1:
        snapshots = _merge_snapshots([(p, r) for p, r in parts if r.snapshots is not None])
    else:
        snapshots = with_snapshots[0].snapshots if with_snapshots else None
    first = parts[0][1]
    return SolveResult(**merged, x=x, deposit=deposit, precision=first.precision, device=first.device,
                       runout_threshold=first.runout_threshold, geometry=first.geometry,
                       snapshots=snapshots, friction_law=first.friction_law,
                       shape_factor=first.shape_factor)


def _merge_snapshots(parts):
    """Snapshots of several solves, in the order of their members' positions in the batch
    (storage.batch_values places them at the sorted positions of the snapshot members)."""
    from ..core.solver import Snapshots
    order = np.argsort(np.concatenate([p for p, _ in parts]), kind="stable")
    width = max(r.snapshots.h.shape[2] for _, r in parts)

    def cat(field, pad):
        arrays = []
        for _, r in parts:
            a = getattr(r.snapshots, field)
            if pad and a.shape[2] < width:
                a = np.concatenate([a, np.full(a.shape[:2] + (width - a.shape[2],), np.nan)], axis=2)
            arrays.append(a)
        return np.concatenate(arrays)[order]

    s0 = parts[0][1].snapshots
    x = max((r.snapshots.x for _, r in parts), key=lambda a: a.size)
    return Snapshots(times=s0.times, x=x, h=cat("h", True), u=cat("u", True), front=cat("front", False),
                     tip=cat("tip", False))


def worker_device(device: str) -> str:
    """On CUDA, LocalCluster worker i (named i) takes GPU i modulo the GPU count."""
    if device != "cuda":
        return device
    import warp as wp
    try:
        from distributed import get_worker
        name = get_worker().name
    except (ImportError, ValueError):
        return "cuda:0"
    count = max(wp.get_cuda_device_count(), 1)
    return f"cuda:{int(name) % count}" if isinstance(name, int) or str(name).isdigit() else "cuda:0"


def worker_address() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return "main"


# --------------------------------------------------------------------------- orchestration


def default_workers(device: str) -> int:
    if device.startswith("cuda"):
        import warp as wp
        return max(wp.get_cuda_device_count(), 1)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def check_workers(workers: int | None, device_kind: str, name: str = "workers", what: str = "batches") -> None:
    """Refuse (ParameterError, one line) more local workers than the run can use: one per
    CPU core available to this process on CPU, one per GPU on CUDA (more only share them
    and slow the run down); ``what`` the tasks run in this process with 0 (calibrate: chunks)."""
    if workers is None:
        return
    most = default_workers(device_kind)
    kinds = (f"one worker per GPU ({most} here)" if device_kind == "cuda"
             else f"one worker per CPU core available to this process ({most} here)")
    if not 0 <= workers <= most:
        raise ParameterError(f"{name} = {workers} is outside the allowed range [0, {most}]: at most "
                             f"{kinds}; 0 runs the {what} in this process")


def warm_kernel_cache(spec: EnsembleSpec, device: str) -> None:
    """Compile (or load) the solver's kernels for this precision and device once, here, so
    worker processes sharing the kernel cache only load them."""
    t0 = time.perf_counter()
    probe = MemberParameters.from_eps([1.0], domain_length=1.5, t_max=0.01)
    viscous = {"closure": ClosureParameters(viscosity=0.01)} if spec.is_viscous else {}
    numerics = spec.numerics.numerics
    solve(probe, numerics, device=device, **viscous)  # the viscous kernel too
    if device == "cpu" and numerics.kernel_shape in ("auto", "lanes"):
        # the probe took the lane kernel: the member shape too, which takes the solves the
        # lanes do not cover (slip events, the rate laws, rough beds under auto: core.solver)
        solve(probe, replace(numerics, kernel_shape="member"), device=device, **viscous)
    log.debug("kernel cache warm in %.2f s", time.perf_counter() - t0)


def _as_spec(spec_or_path) -> EnsembleSpec:
    if isinstance(spec_or_path, EnsembleSpec):
        return spec_or_path
    if isinstance(spec_or_path, (str, Path)) and Path(spec_or_path).suffix == ".toml":
        return load_spec(spec_or_path)
    if isinstance(spec_or_path, str) and "\n" in spec_or_path:
        return parse_spec(spec_or_path)
    return load_spec(spec_or_path)


def auto_batch_size(spec, store_path, sample, device: str, workers: int | None, overwrite: bool) -> int:
    """``batch_size = "auto"``: the batch size of the store being resumed; for a new store the
    largest batch that uses at most half the device's free memory, capped so one deposit chunk
    stays under ~256 MB and so that every worker gets batches: at least four each on CPU
    (load balance over the cores), one each on CUDA (a GPU worker solves all the batches that
    fit together, so there the batch is the unit of storage and resume, not of work)."""
    existing = storage.existing_batch_size(store_path, spec) if not overwrite else None
    if existing:
        return existing
    samples, _ = sample()
    n_x = storage.Grid.of(spec, samples).n_x
    num = spec.numerics.numerics
    n_snap = 0 if spec.snapshots is None else len(spec.snapshots.times)
    by_memory = memory.max_batch_size(n_x, num.precision, device, n_snapshots=n_snap,
                                      viscous=spec.is_viscous)
    itemsize = 4 if num.precision == "float32" else 8
    by_chunk = max(1, (256 << 20) // (n_x * itemsize))
    on_cuda = device.startswith("cuda")
    n_workers = 1 if workers == 0 else (workers or default_workers("cuda" if on_cuda else "cpu"))
    per_worker = 1 if on_cuda else 4
    by_balance = max(1, -(-spec.n_members // (per_worker * n_workers)))
    size = int(min(by_memory, by_chunk, by_balance))
    log.info("batch_size auto: %d (memory %d, chunk %d, balance %d)", size, by_memory, by_chunk, by_balance)
    return size


# --------------------------------------------------------------------------- tasks


def plan_tasks(spec: EnsembleSpec, root, todo: list[int], device: str, n_workers: int) -> list[list[int]]:
    """The batches of each task: one batch a task on CPU (the tasks balance the cores); on
    CUDA as many batches a task as fit the device together (memory.max_task_members), the
    batches ordered by the expected cost of their most expensive member (:func:`group_batches`)."""
    if not device.startswith("cuda") or len(todo) <= 1:
        return [[b] for b in todo]
    num = spec.numerics.numerics
    n_snap = 0 if spec.snapshots is None else len(spec.snapshots.times)
    n_x = storage.store_grid(root, spec).n_x
    fit = memory.max_task_members(n_x, num.precision, device, n_snapshots=n_snap, n_workers=n_workers,
                                  kernel_shape="cell_split" if num.kernel_shape == "cell_split" else "cell",
                                  viscous=spec.is_viscous)
    tasks = group_batches(todo, batch_tails(root, spec)[todo], max(1, fit // spec.batch_size), n_workers)
    log.info("%d batches in %d task%s (up to %d members solved together)", len(todo), len(tasks),
             "s" if len(tasks) != 1 else "", fit)
    return tasks


def group_batches(todo: list[int], tails, per_task: int, n_workers: int) -> list[list[int]]:
    """Batches into tasks of at most ``per_task`` batches, in order of ``tails`` (the cost of
    each batch's most expensive member: a task costs about that of its slowest member),
    highest first. When one round of tasks (at most one per worker) holds them all, the
    batches are dealt out so that every worker's task costs about the same; otherwise they
    go in runs, so that each task's members cost alike and the costly tasks start first."""
    order = [todo[i] for i in np.argsort(-np.asarray(tails, dtype=float), kind="stable")]
    n_tasks = max(min(n_workers, len(order)), -(-len(order) // per_task))
    if n_tasks <= n_workers:
        tasks = [order[t::n_tasks] for t in range(n_tasks)]
    else:
        tasks = [order[i:i + per_task] for i in range(0, len(order), per_task)]
    return [sorted(t) for t in tasks]


def batch_tails(root, spec: EnsembleSpec) -> np.ndarray:
    """Each batch's largest expected member cost (:mod:`.cost`); zeros where the store's
    inputs cannot give it (the tasks then keep the batches' order)."""
    num = spec.numerics.numerics
    try:
        eps3 = np.asarray(root["eps"][:], dtype=float) ** 3
        length = np.asarray(root["chute_length"][:], float) / np.asarray(root["lock_length"][:], float)
        t_max = None if num.t_max is None else np.full(eps3.shape, num.t_max)
        member = cost.member_costs(eps3, length, num.cells_per_lock, num.cfl, t_max)
        tails = np.maximum.reduceat(member, np.arange(0, member.size, spec.batch_size))
        if tails.size == spec.n_batches:
            return np.where(np.isfinite(tails), tails, 0.0)
    except (KeyError, ValueError, OSError) as err:
        log.debug("expected batch costs unavailable (%s): tasks keep the batch order", err)
    return np.zeros(spec.n_batches)


def task_key(batches: list[int]) -> str:
    """The dask key of a task (unique: tasks share no batch)."""
    if len(batches) == 1:
        return f"batch-{batches[0]}"
    return f"batches-{batches[0]}-and-{len(batches) - 1}-more"


def run_ensemble(spec_or_path, store_path, *, device: str | None = "auto", workers: int | None = None,
                 scheduler: str | None = None, progress: Progress | None = None,
                 overwrite: bool = False, dashboard: str | None = None,
                 on_cluster: Callable | None = None) -> RunSummary:
    """Run every batch of the ensemble that the store at ``store_path`` does not yet hold.

    ``spec_or_path``: an EnsembleSpec, a path to a TOML file, or TOML text. ``device``:
    auto, cpu or cuda. ``workers``: LocalCluster size (default one per core / GPU; 0: no
    dask, batches run here). ``scheduler``: address of an existing dask scheduler.
    ``progress``: "bar" (tqdm), "log" (a line per batch), "none"; default a bar on a
    terminal, else log lines. ``dashboard``: address of the dask dashboard on the LocalCluster
    this starts (":8787"; None: none). ``on_cluster(cluster)``: called once that cluster is up
    (after the file and the store are checked; not with ``workers = 0`` or a ``scheduler``).
    Ctrl-C keeps every finished batch and raises KeyboardInterrupt.
    """
    t_start = time.perf_counter()
    spec = _as_spec(spec_or_path)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ParameterError(f"workers = {workers!r} must be an integer >= 0 (0: no dask)")
    if progress is not None and progress not in ("bar", "log", "none"):
        raise ParameterError(f"progress = {progress!r} is unknown; allowed: bar, log, none")
    device = resolve_device(device)
    device_kind = "cuda" if device.startswith("cuda") else "cpu"
    if scheduler is None:
        check_workers(workers, device_kind)
    store_path = str(store_path)
    storage.check_output_path(store_path)
    if scheduler is not None:
        check_scheduler(scheduler)  # before the store exists: an unreachable one leaves nothing
    check_run_fits(spec, store_path, device, overwrite)
    with store_lock.store_lock(store_path):
        try:
            summary = _run_locked(spec, store_path, device, device_kind, workers, scheduler, progress,
                                  overwrite, (dashboard, on_cluster))
        except OSError as err:
            raise storage.write_error(err, store_path) or err from None
    summary.wall_s = time.perf_counter() - t_start
    return summary


def _run_locked(spec, store_path, device, device_kind, workers, scheduler, progress, overwrite,
                cluster=(None, None)) -> RunSummary:
    cached = []

    def sample():
        if not cached:
            samples = sample_members(spec)
            cached.append((samples, friction_warnings(spec, samples)))
        return cached[0]

    if spec.batch_size == AUTO_BATCH:
        spec = replace(spec, batch_size=auto_batch_size(spec, store_path, sample, device, workers,
                                                        overwrite))

    root = storage.open_store(store_path, spec, sample, device, overwrite=overwrite)
    for line in root.attrs.get("sampling_warnings", []):
        log.warning("%s", line)
    # an array whose metadata was lost: written back before anything reads the store
    required = storage.schema_arrays(root)
    recreated = verify.repair_arrays(root, verify.array_problems(root, required), required)
    if recreated:
        root = storage.reopen(store_path)
    if recreated or storage.done_batches(root).any():  # resume: redo whatever was damaged since
        report = verify.verify_store(root, arrays=(required, {}))
        if report.damaged or report.damaged_inputs:
            verify.repair(root, report)
    done = storage.done_batches(root)
    todo = [int(b) for b in np.flatnonzero(~done)]
    summary = RunSummary(store=store_path, members_total=spec.n_members, batches_total=spec.n_batches,
                         batches_run=0, batches_skipped=int(done.sum()), wall_s=0.0)
    if progress is None:
        progress = "bar" if sys.stderr.isatty() else "log"
    if todo:
        if summary.batches_skipped:
            log.info("resuming %s: %d of %d batches already done", store_path, summary.batches_skipped,
                     spec.n_batches)
        warm_kernel_cache(spec, device)
        members_done = int(sum(len(spec.batch_range(b)) for b in np.flatnonzero(done)))
        tracker = Tracker(spec, members_done, progress, _batch_costs(root, spec), done)
        plan = partial(plan_tasks, spec, root, todo, device)  # plan(n_workers): the tasks' batches
        try:
            if workers == 0 and scheduler is None:
                for batches in plan(1):
                    try:
                        run_task(store_path, batches, device_kind, lambda info: tracker.update(info, summary))
                    except OSError as err:
                        raise storage.write_error(err, store_path) or err from None
            else:
                _run_distributed(spec, store_path, plan, device_kind, workers, scheduler, tracker, summary,
                                 cluster)
        except (KeyboardInterrupt, storage.StoreError):
            tracker.close()
            left = spec.n_batches - int(storage.done_batches(storage.reopen(store_path)).sum())
            log.warning("stopped: %d of %d batches saved in %s; run the same command again to "
                        "resume (%d batches left)", spec.n_batches - left, spec.n_batches, store_path, left)
            raise
        tracker.close()
    summary.status_counts = storage.store_summary(store_path)["status_counts"]
    return summary


def _start_local_cluster(n: int, dashboard: str | None = None):
    """A LocalCluster whose worker processes never see SIGINT, started so that a Ctrl-C (or
    SIGTERM) meanwhile is not lost: it is deferred, and acted on once the workers are up (the
    cluster is closed again and KeyboardInterrupt raised, as for a Ctrl-C during the batches).

    Ctrl-C in a terminal reaches the whole process group, and only this process should
    handle it (it cancels the batches in flight and closes the cluster); otherwise every
    worker prints a KeyboardInterrupt traceback. SIGINT is blocked in this thread while the
    cluster starts: the threads that spawn the worker processes inherit the mask, and the
    workers with it (a signal mask survives exec), so they never receive SIGINT; a SIGINT
    meant for this process waits for the unblock or reaches the deferring handler through
    another thread."""
    from distributed import LocalCluster

    dashboard = dashboard or None
    with _deferred_interrupts() as deferred:
        log.info("starting a local dask cluster of %d worker%s", n, "s" if n != 1 else "")
        # workers log only critical problems: a task's error comes back with its future, and
        # their comm errors while a cluster closes are noise. The scheduler's HTTP server
        # (health, metrics) runs even without a dashboard, on dask's dashboard port unless
        # told otherwise: any free port then, so no "Port 8787 is already in use" warning;
        # with a dashboard, the link printed names the port it got.
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=dashboard, silence_logs=logging.CRITICAL,
                                   scheduler_kwargs=None if dashboard else {"dashboard_address": ":0"})
    try:
        for signum, handler in deferred:  # now that the cluster is up: as the signal would have
            handler(signum, None)          # (default_int_handler, the CLI's SIGTERM: KeyboardInterrupt)
    except BaseException:
        log.warning("%s arrived while the cluster started: stopping now that its workers are up",
                    "Ctrl-C" if deferred[0][0] == signal.SIGINT else signal.Signals(deferred[0][0]).name)
        _quiet_distributed()
        cluster.close()
        raise
    return cluster


@contextmanager
def _deferred_interrupts():
    """Within: SIGINT and SIGTERM, where Python handlers are set, are recorded instead of
    handled (the yielded list of (signal, its handler), for the caller to call once it can
    stop cleanly), and SIGINT is blocked in this thread (and so in the threads and
    processes it starts). On the main thread only; elsewhere nothing changes."""
    deferred: list[tuple] = []
    if not _is_main_thread():
        yield deferred
        return
    handled = [s for s in (signal.SIGINT, signal.SIGTERM) if callable(signal.getsignal(s))]
    previous = {}

    def record(signum, frame):
        deferred.append((signum, previous[signum]))
    previous.update({s: signal.signal(s, record) for s in handled})
    can_block = hasattr(signal, "pthread_sigmask")
    if can_block:
        # multiprocessing's resource tracker, started by the first process a thread spawns,
        # unblocks SIGINT in that thread afterwards (dask's IO loop thread, whose mask its
        # worker-spawning threads inherit): start it here first, so that it leaves them be
        from multiprocessing import resource_tracker
        resource_tracker.ensure_running()
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    elif signal.SIGINT in handled:  # no signal masks (Windows): workers inherit the ignore instead
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield deferred
    finally:
        if can_block:  # a SIGINT pending meanwhile is delivered here, to ``record``
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for s, handler in previous.items():
            signal.signal(s, handler)


def _quiet_distributed() -> None:
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "tornado", "asyncio"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def run_estimate(spec: EnsembleSpec, probe_members: int = 2048) -> dict:
    """Bytes a run needs, estimated without sampling every member: the grid width n_x from
    the inputs of ``probe_members`` members spread over the ensemble; ``sampling_bytes``: the
    main process's draw of every member's inputs (uniforms, columns and temporaries);
    ``batch_bytes``: one batch on its worker (device arrays and host copies); ``store_bytes``:
    the store uncompressed (inputs, results, deposits, snapshots)."""
    n = spec.n_members
    probe = np.unique(np.linspace(0, n - 1, min(n, probe_members)).astype(np.int64))
    n_x = storage.Grid.of(spec, sample_members(spec, probe)).n_x
    num = spec.numerics.numerics
    itemsize = 4 if num.precision == "float32" else 8
    n_t = 0 if spec.snapshots is None else len(spec.snapshots.times)
    n_inputs = len(storage.INPUTS) + len(spec.closure_inputs) + int(spec.has_variants) + int(n_t > 0) \
        + int(spec.is_viscous)  # the stored viscosity input
    per_member_store = 8 * (n_inputs + len(storage.RESULTS)) + (n_x * itemsize if spec.store_deposit else 0)
    if n_t and spec.snapshots.members_per_case:
        snap_members = sum(min(c.members, spec.snapshots.members_per_case) for c in spec.cases) * spec.n_variants
    else:
        snap_members = n if n_t else 0
    store = float(n) * per_member_store + float(snap_members) * n_t * (2 * n_x * itemsize + 16)
    from .columns import N_UNIFORMS
    sampling = float(n) * 8 * (N_UNIFORMS + 2 * n_inputs + 4)
    batch = spec.batch_size if spec.batch_size != AUTO_BATCH else None
    per_batch_member = memory.bytes_per_member(n_x, num.precision, n_t, viscous=spec.is_viscous) \
        + n_x * (8 * memory.HOST_ARRAYS_PER_CELL + 2 * itemsize * n_t)
    return {"members": n, "n_x": n_x, "sampling_bytes": sampling, "store_bytes": store,
            "batch_bytes": None if batch is None else float(batch) * per_batch_member,
            "per_member_batch_bytes": per_batch_member}


def check_run_fits(spec: EnsembleSpec, store_path, device: str, overwrite: bool = False) -> dict:
    """Refuse (memory.ResourceError, one line with the estimate and the limit) a run whose
    inputs cannot be drawn in the memory available, whose batch cannot fit the device, or whose
    store cannot fit the disk (a new store only; checked uncompressed, an upper bound)."""
    import shutil
    est = run_estimate(spec)
    host = memory.MEMORY_FRACTION * memory.available_host_bytes()
    if est["sampling_bytes"] > host:
        raise memory.ResourceError(
            f"{spec.n_members} members need about {memory.gib(est['sampling_bytes'])} of memory to draw "
            f"their inputs; the limit is {memory.gib(host)} ({memory.MEMORY_FRACTION:g} of the memory "
            f"available now): split the ensemble")
    if est["batch_bytes"] is not None:
        on_cuda = device.startswith("cuda")
        limit = memory.MEMORY_FRACTION * (memory.free_device_bytes(device) if on_cuda else host)
        if est["batch_bytes"] > limit:
            raise memory.ResourceError(
                f"batch_size = {spec.batch_size} needs about {memory.gib(est['batch_bytes'])} of "
                f"{'device ' if on_cuda else ''}memory ({est['n_x']} cells a member); the limit is "
                f"{memory.gib(limit)}: use a smaller batch_size or \"auto\"")
    path = Path(store_path)
    if overwrite or not path.exists():
        free = shutil.disk_usage(path.absolute().parent).free
        if est["store_bytes"] > free:
            raise memory.ResourceError(
                f"the store of {spec.n_members} members needs up to {memory.gib(est['store_bytes'])} "
                f"(uncompressed, {est['n_x']} cells a member); the disk at {str(path.absolute().parent)!r} "
                f"has {memory.gib(free)} free")
    return est


SCHEDULER_CONNECT_TIMEOUT_S = 5.0


def check_scheduler(address: str, timeout: float = SCHEDULER_CONNECT_TIMEOUT_S) -> None:
    """Refuse (ParameterError, one line) a dask scheduler address that does not parse or does
    not accept a TCP connection within ``timeout`` seconds (other protocols are left to dask)."""
    import socket
    from urllib.parse import urlsplit
    text = address if "://" in address else f"tcp://{address}"
    parts = urlsplit(text)
    if parts.scheme not in ("tcp", "tls"):
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise ParameterError(f"--scheduler {address}: not an address of the form tcp://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as err:
        why = (f"no answer within {timeout:g} s" if isinstance(err, TimeoutError)
               else (err.strerror or type(err).__name__))
        raise ParameterError(f"--scheduler {address}: no dask scheduler reachable there ({why}); allowed: the "
                             "address of a running dask scheduler, tcp://HOST:PORT") from None


def _run_distributed(spec, store_path, plan, device_kind, workers, scheduler, tracker, summary,
                     cluster_options=(None, None)) -> None:
    """The tasks of ``plan(n_workers)`` on a LocalCluster of ``workers`` (or the cluster at
    ``scheduler``); the tracker counts each batch once, from its worker's event or its
    task's result, whichever comes first."""
    with dask_client(device_kind, workers, scheduler, cluster_options) as (client, n):
        tracker.restart_clock()  # the rate is the batches': not the cluster's start
        tasks = [(task_key(batches), (store_path, batches, device_kind), batches) for batches in plan(max(n, 1))]
        failures, n_batches = run_tasks(client, run_task, tasks, TaskProgress(tracker, summary), store_path)
    if failures:
        raise EnsembleRunError(failure_message(failures, n_batches, "batches"))


def failure_message(failures: list[tuple], total: int, what: str) -> str:
    """The one line of tasks that failed (:func:`run_tasks`'s failures), out of ``total`` units."""
    key, err, _ = failures[0]
    n_failed = sum(lost for _, _, lost in failures)
    return (f"{n_failed} of {total} {what} failed (first: {key}: {type(err).__name__}: {err}); "
            f"the others are saved, run again to retry")


@contextmanager
def dask_client(device_kind: str, workers: int | None = None, scheduler: str | None = None,
                cluster_options=(None, None)):
    """A dask Client and its worker count: of a LocalCluster of ``workers`` processes (default
    :func:`default_workers`; started by :func:`_start_local_cluster`, closed on exit), or of
    the cluster at ``scheduler``. ``cluster_options``: (dashboard address, on_cluster(cluster)
    callback) of the LocalCluster. `slumpwarp run` and `slumpwarp calibrate` both run their
    tasks through it."""
    from distributed import Client

    cluster = None
    if scheduler is None:
        n = workers if workers is not None else default_workers(device_kind)
        if n < 1:
            raise ParameterError(f"workers = {n} is outside the allowed range [1, inf) (0: no dask)")
        dashboard, on_cluster = cluster_options
        cluster = _start_local_cluster(n, dashboard)
        if on_cluster is not None:
            on_cluster(cluster)
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout=f"{4 * SCHEDULER_CONNECT_TIMEOUT_S:g}s")
        n = len(client.scheduler_info()["workers"])
    try:
        yield client, n
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_tasks(client, function: Callable, tasks: list[tuple], progress: "TaskProgress", store_path) -> tuple:
    """Submit ``function(*args)`` for each task (key, args, the batch ids it writes) to
    ``client`` and wait for them all, counting batches as their workers' events (BATCH_TOPIC)
    and the tasks' results (lists of batch infos) arrive. Returns (failures, batches in the
    tasks): failures as :func:`_collect_tasks` gives them. Tasks still running when this
    stops (Ctrl-C, a full disk) are cancelled."""
    futures = {}
    try:
        client.subscribe_topic(BATCH_TOPIC, progress.on_event)  # again: the same handler replaced
        # a task on a worker that dies is retried on another (distributed.scheduler.allowed-failures)
        futures = {client.submit(function, *args, pure=False, key=key): batches for key, args, batches in tasks}
        failures = _collect_tasks(futures, progress, store_path)
    except KeyboardInterrupt:
        _quiet_distributed()  # closing a cluster mid-task logs comm errors: noise after Ctrl-C
        raise
    finally:
        for f in futures:
            if not f.done():
                f.cancel()
    return failures, sum(len(b) for b in futures.values())


#: seconds between looks at the workers' batch events while their tasks run
PROGRESS_POLL_S = 0.5


def _collect_tasks(futures: dict, progress: "TaskProgress", store_path) -> list[tuple]:
    """Wait for every task, counting batches as their events and results arrive. Returns the
    failures, (task key, error, batches it left unwritten); raises the storage error of an
    output that cannot take more (what is saved stays)."""
    from distributed import wait

    failures = []
    pending = set(futures)
    while pending:
        try:
            finished, pending = wait(pending, timeout=PROGRESS_POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            finished = set()
        progress.drain()
        for future in finished:
            if future.status == "error":
                err = future.exception()
                stop = storage.write_error(err, store_path)
                if stop is not None:  # the output cannot take more: stop now, keep what is saved
                    raise stop
                lost = sum(b not in progress.reported for b in futures[future])
                failures.append((future.key, err, lost))
                log.error("%s failed: %s: %s", future.key, type(err).__name__, err)
            elif future.status != "cancelled":
                for info in future.result():
                    progress.add(info)
    return failures


class TaskProgress:
    """Batches done, counted once each: from the workers' events (``on_event``, called on the
    client's thread: queued, and counted by ``drain`` on this one) and from the tasks'
    results (``add``)."""

    def __init__(self, tracker: "Tracker", summary: RunSummary):
        import queue
        self.tracker, self.summary = tracker, summary
        self.events = queue.SimpleQueue()
        self.reported: set[int] = set()

    def on_event(self, event) -> None:
        self.events.put(event[1])

    def drain(self) -> None:
        while not self.events.empty():
            self.add(self.events.get())

    def add(self, info: dict) -> None:
        if info["batch"] not in self.reported:
            self.reported.add(info["batch"])
            self.tracker.update(info, self.summary)


def _batch_costs(root, spec: EnsembleSpec) -> np.ndarray:
    """Each batch's expected cost (:mod:`.cost`), for the ETA; its member count where the
    store's inputs cannot give it."""
    try:
        costs = cost.store_batch_costs(root, spec)
        if costs.size == spec.n_batches and np.all(np.isfinite(costs)) and costs.sum() > 0:
            return costs
    except (KeyError, ValueError, OSError) as err:
        log.debug("expected batch costs unavailable (%s): the ETA counts members", err)
    return np.array([len(spec.batch_range(b)) for b in range(spec.n_batches)], dtype=float)


class Tracker:
    """Progress: a tqdm bar or a log line per batch. The bar fills, and the time left is
    estimated, by each batch's expected cost (``costs``, :mod:`.cost`), not by the count of
    members: a run whose batches differ in cost (eps, chute length) would otherwise show a
    time left several times too low while its cheap batches finish first."""

    # the members done and the time left go in tqdm's ``unit`` field: its postfix field
    # comes with a leading ", "
    BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {unit}"

    def __init__(self, spec: EnsembleSpec, members_done: int, mode: Progress, costs=None, done=None,
                 unit: str = "batch"):
        """``spec``: the work, an EnsembleSpec or anything with its ``name``, ``n_members``,
        ``n_batches`` and ``batch_range(b)`` (calibrate's rounds: calibration/forward.py);
        ``unit``: what the log lines call a batch."""
        self.spec, self.mode, self.unit = spec, mode, unit
        self.done = members_done
        self.start_done = members_done
        self.costs = (np.array([len(spec.batch_range(b)) for b in range(spec.n_batches)], dtype=float)
                      if costs is None else np.asarray(costs, dtype=float))
        self.total_cost = float(self.costs.sum())
        if done is not None and np.size(done) == self.costs.size:
            self.cost_done = float(self.costs[np.asarray(done, bool)].sum())
        else:  # no flags that match the batches: the members' share
            self.cost_done = self.total_cost * members_done / max(spec.n_members, 1)
        self.start_cost = self.cost_done
        self.t0 = time.perf_counter()
        self.bar = None
        if mode == "bar":
            from tqdm import tqdm
            self.bar = tqdm(total=self.total_cost, initial=self.cost_done, desc=spec.name, dynamic_ncols=True,
                            bar_format=self.BAR_FORMAT)
            self.bar.unit = self.postfix(0.0)
            self.bar.refresh()

    def restart_clock(self) -> None:
        """Measure the rate from now (once the workers are up)."""
        self.t0 = time.perf_counter()

    def eta(self, elapsed: float) -> float:
        """Seconds left, from the expected cost done in this run so far and the cost left."""
        total = self.total_cost or 1.0
        return cost.eta_seconds(elapsed, (self.cost_done - self.start_cost) / total,
                                (self.total_cost - self.cost_done) / total)

    def postfix(self, elapsed: float) -> str:
        from tqdm import tqdm
        eta = self.eta(elapsed)
        left = tqdm.format_interval(eta) if np.isfinite(eta) else "?"
        return (f"{self.done}/{self.spec.n_members} members [{tqdm.format_interval(elapsed)}<{left}, "
                f"time left weighted by expected cost]")

    def update(self, info: dict, summary: RunSummary) -> None:
        summary.batches_run += 1
        summary.workers.add(info["worker"])
        self.done += info["members"]
        self.cost_done += float(self.costs[info["batch"]])
        for member, reason in info.get("failed", []):
            log.warning("member %d failed (%s); stored with status failed", member, reason)
        elapsed = time.perf_counter() - self.t0
        if self.bar is not None:
            self.bar.unit = self.postfix(elapsed)
            self.bar.update(float(self.costs[info["batch"]]))
        elif self.mode == "log":
            rate = (self.done - self.start_done) / elapsed if elapsed > 0 else float("nan")
            log.info("%s %d done (%d members, %.2f s on %s): %d/%d members (%.0f%% of the expected "
                     "cost), %.1f members/s, %.0f s left", self.unit, info["batch"], info["members"], info["seconds"],
                     info["worker"], self.done, self.spec.n_members,
                     100 * self.cost_done / (self.total_cost or 1.0), rate, self.eta(elapsed))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
