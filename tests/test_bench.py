"""The benchmark's NumPy baseline is the same scheme as the solver: bitwise equal results."""

import pytest

from slumpwarp.bench import workloads


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_numpy_baseline_equals_the_solver(precision):
    dummy = workloads.Measurement("member", "cpu", precision, "steps", 1.0, 1.0, 1.0)
    out = workloads.numpy_comparison(precision, (6, 96, 8), dummy)
    assert out["numpy_equal_to_solver"] is True
    assert out["numpy_max_abs_depth_difference"] == 0.0
