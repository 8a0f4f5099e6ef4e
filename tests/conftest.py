"""Shared fixtures: the devices to test on (CPU, plus CUDA when present) and precisions."""

import warp as wp
import pytest

from slumpwarp.core.solver import init_warp

init_warp()
DEVICES = ["cpu"] + (["cuda:0"] if wp.get_cuda_device_count() > 0 else [])


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


@pytest.fixture(params=["float64", "float32"])
def precision(request):
    return request.param
