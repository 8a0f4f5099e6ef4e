"""One writer per ensemble store: a lock file ``STORE.zarr.lock`` beside the store.

    with store_lock("out.zarr"):
        ...   # create, resume or repair the store

The lock holds the owner's pid, host name and start time (JSON). It is created
complete or not at all (written to a private file, then hard-linked into place,
which fails if the lock exists). A second run finding a live lock refuses with
a one-line :class:`~slumpwarp.storage.StoreError`. A lock is stale, and is
taken over with a warning, when its host is this host and its pid is not
running, is a zombie, or is a process started after the lock (the pid was
reused). A lock from another host cannot be checked: the message says how to
remove it by hand.

Why not the ``filelock`` library (issue 27 item 14; checked against filelock 4.6.1, the
newest on PyPI, by tests/test_store_lock_choice.py): it serves only where its lock
records an owner, ``MarkerSoftFileLock`` (pid, host and a process start token; same-host
stale takeover; ``owner``), and there it falls short of what this lock promises:

* An empty lock file (a lock cut short by a full disk, or a ``touch``) is never stale to
  filelock: it reads it as the marker of a filelock before 3.22, which stays empty for the
  whole hold, and refuses for ever; a malformed one is taken over only after a blocking
  acquire has seen it unchanged for 2 s. Here such a file is stale at once (a lock is
  linked into place complete, so a live owner never leaves one), and ``run`` goes on.
* ``status``/``verify`` ask, read-only, whether a live run holds the store and which: the
  owner record is public in filelock but its liveness test is private
  (``filelock._identity``); the public way is to try to acquire, which takes a stale lock
  over and, racing a run that starts, makes that run fail as "in use".
* The record here also names the start time and the command, which the messages show;
  filelock's start token is an opaque number.
* ``FileLock``/``UnixFileLock`` (flock) frees the lock when its process dies, but records
  no owner (``pid`` is unavailable unless flock is missing), so "which pid holds it" would
  be lost, and flock is not reliable on network filesystems, where a shared store lives.
"""

from __future__ import annotations

import datetime
import json
import logging
import os
import platform
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from .storage import StoreError, write_error

log = logging.getLogger(__name__)


def lock_path(store) -> Path:
    p = Path(store)
    return p.with_name(p.name + ".lock")


def _owner() -> dict:
    now = time.time()
    return {"pid": os.getpid(), "host": platform.node(), "started": now,
            "started_utc": datetime.datetime.fromtimestamp(now, datetime.timezone.utc)
            .isoformat(timespec="seconds"), "command": " ".join(sys.argv)[:500]}


def _read(path: Path) -> dict | None:
    try:
        info = json.loads(path.read_text())
        return info if isinstance(info, dict) and {"pid", "host", "started"} <= info.keys() else None
    except (OSError, ValueError):
        return None


def is_stale(info: dict | None) -> bool:
    """True if the lock's owner is certainly gone (same host only)."""
    if info is None:  # unreadable content: never written by a live owner (locks are linked complete)
        return True
    if info["host"] != platform.node():
        return False
    pid = int(info["pid"])
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil comes with distributed
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False
    try:
        proc = psutil.Process(pid)
        if proc.status() == psutil.STATUS_ZOMBIE:
            return True
        return proc.create_time() > float(info["started"]) + 1.0  # pid reused by a newer process
    except psutil.NoSuchProcess:
        return True
    except psutil.AccessDenied:
        return False


def describe(info: dict | None) -> str:
    if info is None:
        return "an unreadable lock"
    return f"pid {info['pid']} on {info['host']}, started {info.get('started_utc', info['started'])}"


def holder(store) -> dict | None:
    """The owner record of the live run that holds the store's lock, or None (no lock, or a
    stale one). Read-only: a stale lock is left for the next run to take over."""
    path = lock_path(store)
    if not path.exists():
        return None
    info = _read(path)
    return None if is_stale(info) else info


def acquire(store) -> dict:
    """Take the store's lock or raise StoreError; returns the owner record written."""
    path = lock_path(store)
    me = _owner()
    private = path.with_name(f"{path.name}.{me['pid']}.tmp")
    try:
        private.write_text(json.dumps(me))
        for _ in range(3):
            try:
                os.link(private, path)
                return me
            except FileExistsError:
                pass
            info = _read(path)
            if not is_stale(info):
                raise StoreError(
                    f"store {str(store)!r} is in use by another run ({describe(info)}; lock "
                    f"{str(path)!r}); wait for it to finish, or delete the lock if that run is dead")
            _take_over(path, info)
        raise StoreError(f"store {str(store)!r}: could not take the lock {str(path)!r} (another run "
                         "keeps taking it)")
    except OSError as err:
        raise write_error(err, path) or err from None
    finally:
        private.unlink(missing_ok=True)


def _take_over(path: Path, info: dict | None) -> None:
    """Remove a stale lock, unless another run replaced it meanwhile (then leave that one)."""
    aside = path.with_name(f"{path.name}.stale.{os.getpid()}")
    try:
        os.replace(path, aside)
    except FileNotFoundError:
        return
    moved = _read(aside)
    if moved != info:  # a live run's fresh lock: put it back
        try:
            os.link(aside, path)
        except FileExistsError:
            pass
    else:
        log.warning("removed the stale lock of a run that is gone (%s)", describe(info))
    aside.unlink(missing_ok=True)


def release(store, owner: dict) -> None:
    """Remove the lock if it is still ours."""
    path = lock_path(store)
    if _read(path) == owner:
        path.unlink(missing_ok=True)


@contextmanager
def store_lock(store):
    owner = acquire(store)
    try:
        yield owner
    finally:
        release(store, owner)
