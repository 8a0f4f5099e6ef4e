"""Tiny ensembles shared by the ensemble, storage and runner tests, and the helpers those
tests share: a bitwise comparison of two stores, a standard output whose reader has gone."""

import numpy as np
import zarr

TINY = """
name = "tiny"
seed = 7
batch_size = {batch_size}

[numerics]
cells_per_lock = 20
precision = "float64"

[defaults]
chute_length = 1.0

[[case]]
name = "b100 12deg"
material = "ballotini-100"
members = 10
slope_deg = 12.0
lock_length = 0.1
lock_height = {{ dist = "uniform", low = 0.08, high = 0.12 }}

[[case]]
name = "mustard 15deg a=2"
material = "mustard-1500"
members = 9
slope_deg = {{ dist = "truncnormal", mean = 15.0, std = 1.0, low = 13.0, high = 17.0 }}
area = {{ dist = "lognormal", median = 0.006, sigma = 0.2 }}
aspect_ratio = 2.0
"""


def tiny_text(batch_size: int = 4, snapshots: str | None = None) -> str:
    """The tiny ensemble (19 members, two cases); ``snapshots``: the body of an
    ``[output.snapshots]`` table, e.g. ``"times = [0.0, 1.0]\nmembers_per_case = 2"``."""
    text = TINY.format(batch_size=batch_size)
    if snapshots is not None:
        text = text.replace("[defaults]", f"[output.snapshots]\n{snapshots}\n\n[defaults]")
    return text


def store_arrays(path) -> dict:
    """Every array of the zarr store at ``path``, read whole."""
    g = zarr.open_group(str(path), mode="r")
    return {name: arr[...] for name, arr in g.arrays()}


def assert_same_store(a, b):
    """Every array bitwise equal (attrs such as `created` may differ)."""
    xa, xb = store_arrays(a), store_arrays(b)
    assert xa.keys() == xb.keys()
    for name in xa:
        np.testing.assert_array_equal(xa[name], xb[name], err_msg=name)


class ClosedStdout:
    """A standard output whose reader has gone (``cmd | head`` after head exits)."""

    def write(self, s):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")

    def fileno(self):
        raise OSError("no fileno")
