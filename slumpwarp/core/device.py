"""Devices: Warp's initialisation (once, quietly), the device a solve runs on, the Warp
dtype of a precision."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile

import warp as wp

from .parameters import ParameterError

log = logging.getLogger(__name__)

_warp_ready = False


def init_warp() -> None:
    """Initialise Warp once, quietly (the library never changes the default device).

    Warp's native library writes its start-up notes (on a machine without a GPU: "Could
    not find or load the NVIDIA CUDA driver") straight to file descriptor 2, past Python's
    logging; they are caught here and logged at INFO (``slumpwarp -v`` shows them)."""
    global _warp_ready
    if not _warp_ready:
        wp.config.log_level = logging.WARNING
        with _native_stderr_logged("warp"):
            wp.init()
        _warp_ready = True


@contextlib.contextmanager
def _native_stderr_logged(source: str):
    """Send what native code writes to fd 2 inside the block to the log instead."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no usable fd 2: leave it alone
        yield
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            for line in caught.read().decode(errors="replace").splitlines():
                if line.strip():
                    log.info("%s: %s", source, line.strip())


def resolve_device(device: str | None = None) -> str:
    """'cuda' when a GPU is present, else 'cpu'; an explicit 'cuda' without a GPU is an error."""
    init_warp()
    if device in (None, "auto"):
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    if device == "cpu":
        return "cpu"
    if device.startswith("cuda"):
        if wp.get_cuda_device_count() == 0:
            raise ParameterError(f"device = {device!r}: no CUDA device is available; allowed: cpu")
        return "cuda:0" if device == "cuda" else device
    raise ParameterError(f"device = {device!r} is unknown; allowed: auto, cpu, cuda, cuda:N")


def warp_dtype(precision: str):
    return wp.float32 if precision == "float32" else wp.float64

