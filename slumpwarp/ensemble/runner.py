"""Run an ensemble into its zarr store through dask.distributed, one task per batch.

    summary = run_ensemble("ensembles/quickstart.toml", "quickstart.zarr", device="cpu")
    ds = storage.open_results("quickstart.zarr")

The main process validates the spec, samples every member's inputs and writes
them (with the metadata template) before any solving, then warms the Warp
kernel cache so workers load compiled kernels instead of compiling each. Each
task reads its members' inputs from the store, solves them, writes its own
chunks and finally its completion flag, so memory is bounded by one batch per
worker and an interrupted run resumes with only the missing batches.

By default a LocalCluster is started: one worker process per core on CPU
(``threads_per_worker=1``; Warp's CPU backend is single-threaded) or one per
GPU on CUDA. ``scheduler=ADDRESS`` uses an existing cluster instead (its
workers must have slumpwarp installed and see the store path). ``workers=0``
runs the batches in this process, without dask (for debugging).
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
from pathlib import Path
from typing import Callable, Literal

import numpy as np

from ..core import memory
from ..core.parameters import MemberParameters, ParameterError  # ParameterError: re-exported for the CLI
from ..core.solver import Reason, SolveResult, Status, resolve_device, solve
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
    """Solve one batch and write it: results, deposit, snapshots, digest, then (last) its flag.

    A batch is solved as one solve per group of members sharing a closure variant, a bed
    covariance and whether they record snapshots (:func:`solve_groups`): only members that
    record snapshots carry the snapshot buffers (snapshots are interpolated inside steps and
    change no result), and a solve shares one Rheology. Members are independent in the solver, so the split never changes a
    member's result."""
    t0 = time.perf_counter()
    root = storage.reopen(store_path)
    spec = storage.spec_of(root)
    rows = storage.batch_slice(root, batch)
    inputs = storage.read_inputs(root, rows)
    n = rows.stop - rows.start
    wants = inputs["has_snapshots"].astype(bool) if "has_snapshots" in inputs else np.zeros(n, bool)
    dev = _worker_device(device)
    parts = []
    for picked, snapshots in solve_groups(spec, inputs, wants):
        part = {k: v[picked] for k, v in inputs.items()}
        solver_in = solve_inputs(spec, part, rows.start + picked, t_max=spec.numerics.numerics.t_max)
        extra = {"snapshot_times": spec.snapshots.times} if snapshots else {}
        parts.append((picked, solve(solver_in.members, spec.numerics.numerics, device=dev,
                                    **solver_in.kwargs(), **extra)))
    result = parts[0][1] if len(parts) == 1 else _merge(parts, n)
    storage.write_batch(root, batch, result, inputs, np.flatnonzero(wants))
    status = np.asarray(result.status)
    return {"batch": batch, "members": n, "seconds": time.perf_counter() - t0,
            "worker": _worker_address(), "status": np.bincount(status, minlength=len(Status)).tolist(),
            "failed": [(int(rows.start + k), Reason(int(result.reason[k])).name.lower())
                       for k in np.flatnonzero(status == Status.FAILED)]}


def solve_groups(spec: EnsembleSpec, inputs: dict, wants: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """The solves of one batch: (positions in the batch, record snapshots), one per distinct
    (variant, bed covariance, snapshots) in batch order of first appearance."""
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


def _worker_device(device: str) -> str:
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


def _worker_address() -> str:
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


def check_workers(workers: int | None, device_kind: str, name: str = "workers") -> None:
    """Refuse (ParameterError, one line) more local workers than the run can use: one per
    CPU core available to this process on CPU, one per GPU on CUDA (more only share them
    and slow the run down)."""
    if workers is None:
        return
    most = default_workers(device_kind)
    what = (f"one worker per GPU ({most} here)" if device_kind == "cuda"
            else f"one worker per CPU core available to this process ({most} here)")
    if not 0 <= workers <= most:
        raise ParameterError(f"{name} = {workers} is outside the allowed range [0, {most}]: at most "
                             f"{what}; 0 runs the batches in this process")


def warm_kernel_cache(spec: EnsembleSpec, device: str) -> None:
    """Compile (or load) the solver's kernels for this precision and device once, here, so
    worker processes sharing the kernel cache only load them."""
    t0 = time.perf_counter()
    probe = MemberParameters.from_eps([1.0], domain_length=1.5, t_max=0.01)
    solve(probe, spec.numerics.numerics, device=device)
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
    stays under ~256 MB and so every worker gets at least four batches (load balance)."""
    existing = storage.existing_batch_size(store_path, spec) if not overwrite else None
    if existing:
        return existing
    samples, _ = sample()
    n_x = storage.Grid.of(spec, samples).n_x
    num = spec.numerics.numerics
    n_snap = 0 if spec.snapshots is None else len(spec.snapshots.times)
    by_memory = memory.max_batch_size(n_x, num.precision, device, n_snapshots=n_snap)
    itemsize = 4 if num.precision == "float32" else 8
    by_chunk = max(1, (256 << 20) // (n_x * itemsize))
    n_workers = 1 if workers == 0 else (workers or default_workers("cuda" if device.startswith("cuda") else "cpu"))
    by_balance = max(1, -(-spec.n_members // (4 * n_workers)))
    size = int(min(by_memory, by_chunk, by_balance))
    log.info("batch_size auto: %d (memory %d, chunk %d, balance %d)", size, by_memory, by_chunk, by_balance)
    return size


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
        tracker = _Tracker(spec, members_done, progress, _batch_costs(root, spec), done)
        try:
            if workers == 0 and scheduler is None:
                for b in todo:
                    try:
                        info = run_batch(store_path, b, device_kind)
                    except OSError as err:
                        raise storage.write_error(err, store_path) or err from None
                    tracker.update(info, summary)
            else:
                _run_distributed(spec, store_path, todo, device_kind, workers, scheduler, tracker, summary,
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
    n_inputs = len(storage.INPUTS) + len(spec.closure_inputs) + int(spec.has_variants) + int(n_t > 0)
    per_member_store = 8 * (n_inputs + len(storage.RESULTS)) + (n_x * itemsize if spec.store_deposit else 0)
    if n_t and spec.snapshots.members_per_case:
        snap_members = sum(min(c.members, spec.snapshots.members_per_case) for c in spec.cases) * spec.n_variants
    else:
        snap_members = n if n_t else 0
    store = float(n) * per_member_store + float(snap_members) * n_t * (2 * n_x * itemsize + 16)
    from .columns import N_UNIFORMS
    sampling = float(n) * 8 * (N_UNIFORMS + 2 * n_inputs + 4)
    batch = spec.batch_size if spec.batch_size != AUTO_BATCH else None
    per_batch_member = memory.bytes_per_member(n_x, num.precision, n_t) \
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
        raise ParameterError(f"--scheduler {address}: no dask scheduler reachable there ({why})") from None


def _run_distributed(spec, store_path, todo, device_kind, workers, scheduler, tracker, summary,
                     cluster_options=(None, None)) -> None:
    from distributed import Client, as_completed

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
    failures = []
    futures = []
    tracker.restart_clock()  # the rate is the batches': not the cluster's start
    try:
        # a batch on a worker that dies is retried on another (distributed.scheduler.allowed-failures)
        futures = [client.submit(run_batch, store_path, b, device_kind, pure=False, key=f"batch-{b}")
                   for b in todo]
        for future in as_completed(futures):
            if future.status == "error":
                err = future.exception()
                stop = storage.write_error(err, store_path)
                if stop is not None:  # the output cannot take more: stop now, keep what is saved
                    raise stop
                failures.append((future.key, err))
                log.error("%s failed: %s: %s", future.key, type(err).__name__, err)
                continue
            if future.status == "cancelled":
                continue
            tracker.update(future.result(), summary)
    except KeyboardInterrupt:
        _quiet_distributed()  # closing a cluster mid-task logs comm errors: noise after Ctrl-C
        raise
    finally:
        for f in futures:
            if not f.done():
                f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
    if failures:
        key, err = failures[0]
        raise EnsembleRunError(f"{len(failures)} of {len(todo)} batches failed (first: {key}: "
                               f"{type(err).__name__}: {err}); the others are saved, run again to retry")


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


class _Tracker:
    """Progress: a tqdm bar or a log line per batch. The bar fills, and the time left is
    estimated, by each batch's expected cost (``costs``, :mod:`.cost`), not by the count of
    members: a run whose batches differ in cost (eps, chute length) would otherwise show a
    time left several times too low while its cheap batches finish first."""

    # the members done and the time left go in tqdm's ``unit`` field: its postfix field
    # comes with a leading ", "
    BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {unit}"

    def __init__(self, spec: EnsembleSpec, members_done: int, mode: Progress, costs=None, done=None):
        self.spec, self.mode = spec, mode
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
            log.info("batch %d done (%d members, %.2f s on %s): %d/%d members (%.0f%% of the expected "
                     "cost), %.1f members/s, %.0f s left", info["batch"], info["members"], info["seconds"],
                     info["worker"], self.done, self.spec.n_members,
                     100 * self.cost_done / (self.total_cost or 1.0), rate, self.eta(elapsed))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
