"""Each PMC round's forward ensemble through the ensemble runner, the path of `slumpwarp run`
(issue 28 item 1):

    result = run_calibration(obs, "posterior.zarr", parse_models("coulomb,mu_i", obs), workers=2)
    result.posteriors, result.evidence

The sampler (sampler.calibrate_many) draws each round's members in this process; the round's
``forward`` here writes them to the store (rounds.open_round) and solves them in chunks, one
task per chunk (:func:`run_chunk`), on the cluster that `slumpwarp run` uses
(runner.dask_client: a LocalCluster of ``workers`` processes, or the cluster at ``scheduler``;
runner.run_tasks submits the tasks and counts them as they finish), or one after another in
this process with ``workers = 0``. A task reads its members from the store, solves them
(sampler.simulate, on its worker's device: runner.worker_device) and writes its rows, then
its flag (rounds.write_chunk). Once every chunk is done the round is read back from the
store, so a resumed and an uninterrupted calibration compute the weights from the same
stored values. Progress: the runner's tracker (a tqdm bar or log lines, with the time left)
over every chunk of every round of every model.

Resume: the store is built in ``PATH.partial`` (store.open_run_store). Run again with the same
settings, the sampler replays its rounds from the seed: a round whose chunks are all done is
only read, one with chunks missing runs those alone; its draws must equal the stored ones
(rounds.open_round), so the posterior is bitwise that of an uninterrupted run.

Chunks (:func:`plan_chunk_members`): ceil(members / (4 x workers)) members on CPU, so that the
cores stay balanced (as runner.auto_batch_size sizes batches), members / workers on CUDA (a
GPU solves many members at once), and at most what fits the memory; a resumed store keeps its
own. Members are independent in the solver, so neither the chunks nor the worker count change
a result. CPU and CUDA take the same path: only the device string differs.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr

from ..core import memory
from ..core.solver import resolve_device
from ..ensemble import runner, store_lock
from ..ensemble.runner import EnsembleRunError, Progress, RunSummary
from . import rounds as round_store
from . import sampler
from .evidence import compare_models
from .models import MODELS, Model
from .observations import Observations
from .store import check_posterior_output, finish_posterior, open_run_store, partial_path, run_settings

log = logging.getLogger(__name__)

#: chunks per worker of a round on CPU: the cores stay busy while the last chunks finish
CHUNKS_PER_WORKER = 4
#: the share of the memory available that the chunks solved at once may take (as the
#: runner's tasks: memory.max_task_members), below check_round_fits' MEMORY_FRACTION
MEMORY_SHARE = 0.5


@dataclass
class CalibrationResult:
    """What :func:`run_calibration` did: each model's posterior, their comparison
    (evidence.compare_models) and the runner's summary of the chunks (workers used, chunks
    run now and found done, wall time)."""

    posteriors: list[sampler.Posterior]
    evidence: dict
    summary: RunSummary
    chunk_members: int
    #: seconds from the workers being up (kernels warm) to the last round read back: the
    #: rounds' own time, without the cluster's start or the posterior's write
    rounds_s: float = 0.0


@dataclass(frozen=True)
class ChunkPlan:
    """The chunks of a calibration, as the runner's tracker sees its batches: every chunk of
    every round of every model, numbered in that order (:meth:`batch_id`)."""

    name: str
    members: int  # per round
    chunk_members: int
    rounds: int
    models: int

    @property
    def per_round(self) -> int:
        return round_store.n_chunks(self.members, self.chunk_members)

    @property
    def n_batches(self) -> int:
        return self.per_round * self.rounds * self.models

    @property
    def n_members(self) -> int:
        return self.members * self.rounds * self.models

    def batch_id(self, model_index: int, round_index: int, chunk: int) -> int:
        return (model_index * self.rounds + round_index) * self.per_round + chunk

    def batch_range(self, batch: int) -> range:
        rows = round_store.chunk_rows(self.members, self.chunk_members, batch % self.per_round)
        offset = (batch // self.per_round) * self.members
        return range(offset + rows.start, offset + rows.stop)


def plan_chunk_members(obs: Observations, members: int, n_workers: int, device: str,
                       at_once: int | None = None) -> int:
    """Members per chunk of a new store (module docstring): the balance over ``n_workers``
    and at most what fits ``at_once`` chunks solved at once on this host (default
    ``n_workers``; 1 for a cluster elsewhere), every experiment of each member."""
    at_once = n_workers if at_once is None else at_once
    on_cuda = device.startswith("cuda")
    per_worker = 1 if on_cuda else CHUNKS_PER_WORKER
    by_balance = -(-int(members) // (per_worker * max(int(n_workers), 1)))
    n_cells = max(math.ceil(e.chute_length / e.lock_length * obs.cells_per_lock) for e in obs.experiments)
    if on_cuda:  # one worker per GPU; each's host copies beside the others'
        fit = memory.max_task_members(n_cells, obs.precision, device, MEMORY_SHARE, n_workers=at_once)
    else:  # the solver's arrays and their host copies, of every worker's chunk, in this host's memory
        per = memory.bytes_per_member(n_cells, obs.precision) + memory.host_bytes_per_member(n_cells, obs.precision)
        fit = int(MEMORY_SHARE * memory.available_host_bytes() / max(int(at_once), 1) // per)
    by_memory = max(1, fit // len(obs.experiments))
    return max(1, min(by_balance, by_memory))


def run_chunk(store_path: str, obs: Observations, model: str, round_index: int, chunk: int, device: str,
              batch: int, report=None) -> list[dict]:
    """One task: solve the members of ``chunk`` of round ``round_index`` of ``model`` (every
    experiment) and write their rows, then the chunk's flag. A chunk done already (a task
    retried after its worker died) is reported as skipped. ``batch``: the chunk's number in
    the whole calibration (ChunkPlan.batch_id), for the progress; ``report(info)`` once
    written (default: an event for the client on a dask worker, runner.report_to_client).
    Returns [info], as runner.run_task does."""
    t0 = time.perf_counter()
    report = runner.report_to_client if report is None else report
    group = zarr.open_group(store_path, mode="r+", zarr_format=3)[round_store.round_path(model, round_index)]
    rows = round_store.chunk_rows(group["ok"].shape[0], int(group.attrs["chunk_members"]), chunk)
    info = {"batch": batch, "members": rows.stop - rows.start, "seconds": 0.0, "worker": runner.worker_address(),
            "status": [], "failed": []}
    if group["chunk_done"][chunk]:
        info["skipped"] = True
    else:
        theta = group["theta"][rows]
        m = MODELS[model]
        simulated, ok = sampler.simulate(obs, theta[:, 0], theta[:, 1], runner.worker_device(device), m,
                                         {p.name: theta[:, 2 + i] for i, p in enumerate(m.extra)})
        round_store.write_chunk(group, chunk, simulated, ok)
        info["seconds"] = time.perf_counter() - t0
    report(info)
    return [info]


def run_calibration(obs: Observations, out, models: list[Model], *, members: int | None = None,
                    rounds: int | None = None, seed: int | None = None, device: str | None = "cpu",
                    workers: int | None = None, scheduler: str | None = None, progress: Progress | None = None,
                    overwrite: bool = False, cluster_options=(None, None),
                    name_models: bool | None = None) -> CalibrationResult:
    """Calibrate every model of ``models`` on ``obs`` into the posterior store ``out``, each
    round's members solved in chunks through the ensemble runner (module docstring).

    ``members``, ``rounds``, ``seed``: override the file's ``[sampler]``. ``device``: cpu,
    cuda or cuda:N (auto: CUDA if present). ``workers``: LocalCluster size (default one per
    core, or per GPU; 0: the chunks run in this process), ``scheduler``: the address of an
    existing dask scheduler instead. ``progress``: "bar", "log" or "none" (default a bar on a
    terminal, else log lines). ``overwrite``: replace an existing posterior at ``out`` and
    discard an unfinished calibration of other settings in ``out.partial`` (one of the same
    settings is always resumed). ``cluster_options``: (dashboard address, on_cluster) of the
    LocalCluster (runner.dask_client). ``name_models``: the posteriors' warnings name their
    model (default: when there are several, or another than coulomb). Ctrl-C keeps every
    finished chunk and raises KeyboardInterrupt."""
    t_start = time.perf_counter()
    n_members = sampler.check_members(obs.members if members is None else members)
    n_rounds = obs.rounds if rounds is None else int(rounds)
    seed = obs.seed if seed is None else int(seed)
    requested = str(device or "auto")
    device = resolve_device(None if requested == "auto" else requested)
    kind = "cuda" if device.startswith("cuda") else "cpu"
    # runner.worker_device gives each LocalCluster worker its own GPU of "cuda"; "cuda:N" is kept
    task_device = requested if requested.startswith("cuda:") else kind
    if scheduler is None:
        runner.check_workers(workers, kind, what="chunks")
    out = Path(out)
    check_posterior_output(out, overwrite)
    if scheduler is not None:
        runner.check_scheduler(scheduler)  # before the store exists: an unreachable one leaves nothing
    if progress is None:
        progress = "bar" if sys.stderr.isatty() else "log"
    with ExitStack() as stack:
        run = _open_run(stack, obs, out, models, n_members, n_rounds, seed, device, task_device, workers, scheduler,
                        overwrite, cluster_options, progress)
        t_rounds = time.perf_counter()
        named = (len(models) > 1 or models[0].name != "coulomb") if name_models is None else name_models
        try:
            posts = [sampler.calibrate(obs, device, members=n_members, rounds=n_rounds, seed=seed,
                                       model=m if named else None, forward=run.forward(i, m))
                     for i, m in enumerate(models)]
        except KeyboardInterrupt:
            run.tracker.close()
            s, total = run.summary, run.plan.n_batches
            log.warning("stopped: %d of %d chunks saved in %s; run the same command again to resume (%d left)",
                        s.batches_skipped + s.batches_run, total, partial_path(out),
                        total - s.batches_skipped - s.batches_run)
            raise
        rounds_s = time.perf_counter() - t_rounds
        evidence = compare_models(posts)
        finish_posterior(out, posts, evidence, overwrite)
    run.summary.wall_s = time.perf_counter() - t_start
    return CalibrationResult(posts, evidence, run.summary, run.plan.chunk_members, rounds_s)


def _open_run(stack: ExitStack, obs: Observations, out: Path, models, n_members: int, n_rounds: int, seed: int,
              device: str, task_device: str, workers, scheduler, overwrite: bool, cluster_options,
              progress) -> "_Rounds":
    """run_calibration's setup, each part closed by ``stack``: the cluster at ``scheduler``
    (its worker count sizes the chunks), the chunks sized and checked against the memory, the
    store's lock, the store (new or resumed), a LocalCluster (where chunks remain to run and
    ``workers`` is not 0), the kernels warm, the tracker."""
    client, n_workers = None, 1
    in_process = workers == 0 and scheduler is None
    kind = "cuda" if device.startswith("cuda") else "cpu"
    if scheduler is not None:
        client, n_workers = stack.enter_context(runner.dask_client(kind, None, scheduler))
    elif not in_process:
        n_workers = workers if workers is not None else runner.default_workers(kind)
    local = 1 if scheduler is not None else n_workers  # chunks solved at once on this host
    planned = plan_chunk_members(obs, n_members, n_workers, device, at_once=local)
    sampler.check_round_fits(obs, n_members, device, chunk_members=planned, at_once=local)
    stack.enter_context(store_lock.store_lock(out))
    root = open_run_store(out, run_settings(obs, models, n_members, n_rounds, seed), lambda: planned, device,
                          overwrite)
    chunk_members = int(root.attrs["chunk_members"])
    if chunk_members != planned:  # a resumed store keeps its chunks
        sampler.check_round_fits(obs, n_members, device, chunk_members=chunk_members, at_once=local)
    plan = ChunkPlan(obs.name, n_members, chunk_members, n_rounds, len(models))
    done = np.concatenate([round_store.done_in(root, m.name, r, plan.per_round)
                           for m in models for r in range(n_rounds)])
    summary = RunSummary(store=str(out), members_total=plan.n_members, batches_total=plan.n_batches,
                         batches_run=0, batches_skipped=int(done.sum()), wall_s=0.0)
    if done.any():
        log.info("resuming %s: %d of %d chunks already done", partial_path(out), int(done.sum()), done.size)
    if client is None and not in_process and not done.all():
        client, _ = stack.enter_context(runner.dask_client(kind, n_workers, None, cluster_options))
    if client is not None and not done.all():
        _warm_kernels(obs, models, device)
    tracker = runner.Tracker(plan, int(sum(len(plan.batch_range(b)) for b in np.flatnonzero(done))), progress,
                              done=done, unit="chunk")
    stack.callback(tracker.close)
    return _Rounds(partial_path(out), root, obs, plan, task_device, client, tracker, summary)


def _warm_kernels(obs: Observations, models: list[Model], device: str) -> None:
    """Compile (or load) each model's kernels here once, by one member at the prior mean, so
    that the workers, sharing the kernel cache, only load them (runner.warm_kernel_cache)."""
    t0 = time.perf_counter()
    d, p = obs.prior_mean
    for m in models:
        sampler.simulate(obs, [d], [p], device, m, {x.name: [x.mean] for x in m.extra})
    log.debug("kernel cache warm in %.2f s", time.perf_counter() - t0)


class _Rounds:
    """The ``forward`` of each model's rounds (sampler.Forward): store the draws, run the
    chunks not yet done, read the round back."""

    def __init__(self, path: Path, root, obs: Observations, plan: ChunkPlan, device: str, client, tracker, summary):
        self.root, self.obs, self.plan, self.device, self.client = root, obs, plan, device, client
        self.tracker, self.summary = tracker, summary
        self.path = str(Path(path).absolute())  # the workers' view of the store (a shared path)
        self.progress = None if client is None else runner.TaskProgress(tracker, summary)

    def forward(self, model_index: int, model: Model) -> sampler.Forward:
        def solve_round(theta: np.ndarray, round_index: int):
            group = round_store.open_round(self.root, model.name, round_index, theta, model.parameters,
                                           ["degree", "degree"] + [p.units for p in model.extra],
                                           len(self.obs.experiments), self.plan.chunk_members,
                                           self.obs.profile_points)
            todo = np.flatnonzero(~round_store.done_chunks(group)).tolist()
            if todo:
                self._run(model.name, model_index, round_index, todo)
            return round_store.read_round(group)
        return solve_round

    def _run(self, model: str, model_index: int, round_index: int, todo: list[int]) -> None:
        tasks = [(f"calibrate-{model}-round-{round_index}-chunk-{c}",
                  (self.path, self.obs, model, round_index, c, self.device,
                   self.plan.batch_id(model_index, round_index, c)),
                  [self.plan.batch_id(model_index, round_index, c)]) for c in todo]
        if self.client is None:
            for _, args, _ in tasks:
                run_chunk(*args, report=lambda info: self.tracker.update(info, self.summary))
            return
        failures, total = runner.run_tasks(self.client, run_chunk, tasks, self.progress, self.path)
        if failures:
            raise EnsembleRunError(runner.failure_message(failures, total, "chunks"))
