"""Issue 27 item 14: the store lock stays hand-written because filelock cannot give what it
promises (store_lock's module docstring says why). These tests pin the reasons: if a
filelock release starts taking over an empty lock at once, or records an owner in its
flock lock, the docstring is wrong and the choice should be made again. The store_lock
side runs without filelock."""

import os
import platform
import subprocess
import time

import pytest

from slumpwarp.ensemble import store_lock


def test_store_lock_takes_over_an_empty_lock_at_once_and_names_a_live_holder(tmp_path):
    store = tmp_path / "s.zarr"
    path = store_lock.lock_path(store)
    path.write_text("")
    assert store_lock.holder(store) is None  # stale: status says no run holds it
    with store_lock.store_lock(store) as owner:
        assert owner["pid"] == os.getpid()
        info = store_lock.holder(store)
        assert info["pid"] == os.getpid() and info["host"] == platform.node()
        text = store_lock.describe(info)
        assert text.startswith(f"pid {os.getpid()} on {platform.node()}, started ") and "T" in text
    assert not path.exists()


def test_filelock_refuses_an_empty_lock_and_its_flock_lock_records_no_owner(tmp_path):
    filelock = pytest.importorskip("filelock")
    path = tmp_path / "s.zarr.lock"
    path.write_text("")
    t0 = time.monotonic()
    with pytest.raises(filelock.Timeout):
        filelock.MarkerSoftFileLock(str(path), timeout=0).acquire()
    assert time.monotonic() - t0 < 5
    assert path.read_text() == ""  # left in place: the store would stay blocked
    # its soft lock does take over a dead pid's record and names the owner ...
    dead = subprocess.Popen(["true"])
    dead.wait()
    path.write_text(f"filelock/2\npid={dead.pid}\nhost={platform.node()}\nmode=exclusive\n")
    lock = filelock.MarkerSoftFileLock(str(path), timeout=0)
    lock.acquire()
    try:
        assert lock.owner.pid == os.getpid()
    finally:
        lock.release()
    # ... but the flock lock has no owner to show
    flock = filelock.UnixFileLock(str(tmp_path / "f.lock"))
    flock.acquire()
    try:
        with pytest.raises(AttributeError):
            flock.pid  # noqa: B018
    finally:
        flock.release()


def test_the_docstring_gives_the_reasons():
    doc = store_lock.__doc__
    assert "Why not the ``filelock`` library" in doc
    for reason in ("empty lock file", "liveness test is private", "records\n  no owner"):
        assert reason in doc, reason
