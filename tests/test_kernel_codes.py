"""The kernels' integer codes: derived from the Python enums and pinned (status and reason are
stored in the zarr store, so their values must never change)."""

import pytest

from slumpwarp.core import kernels
from slumpwarp.core.rheology import FRICTION_LAW_CODES
from slumpwarp.core.status import Reason, Status

STATUS = {"RUNNING": 0, "ARRESTED": 1, "LEFT_CHUTE": 2, "LIMIT_REACHED": 3, "FAILED": 4}
REASON = {"NONE": 0, "TIME_LIMIT": 1, "STEP_LIMIT": 2, "NOT_FINITE": 3, "NEGATIVE_DEPTH": 4,
          "VELOCITY_BLOWUP": 5, "ALL_MASS_LEFT": 6, "PART_OF_MASS_LEFT": 7, "NO_MASS_MOVING": 8}
LAWS = {"coulomb": 0, "static_dynamic": 1, "mu_i": 2, "pouliquen": 3, "hysteresis": 4}


def test_status_codes_are_pinned_and_the_kernels_use_them():
    assert {s.name: int(s) for s in Status} == STATUS
    for name, code in STATUS.items():
        assert getattr(kernels, name) == code


def test_reason_codes_are_pinned_and_the_kernels_use_them():
    assert {r.name: int(r) for r in Reason} == REASON
    for name, code in REASON.items():
        assert getattr(kernels, f"REASON_{name}") == code


def test_friction_law_codes_are_pinned_and_the_kernels_use_them():
    assert FRICTION_LAW_CODES == LAWS
    for name, code in LAWS.items():
        assert getattr(kernels, f"LAW_{name.upper()}") == code


@pytest.mark.parametrize("names", [
    ("CELL_UNTOUCHED", "CELL_FLOWING", "CELL_DEPOSITED", "CELL_REMOBILISED"),
    ("NO_EVENT", "REFAILURE_EVENT", "SURGE_EVENT"),
])
def test_kernel_only_codes_are_distinct(names):
    values = [getattr(kernels, n) for n in names]
    assert values == list(range(len(names)))
    assert kernels.NO_CELL == 2**31 - 1 and kernels.SLIP_VALUES == 5


def test_solver_reexports_the_enums():
    from slumpwarp.core import solver
    assert solver.Status is Status and solver.Reason is Reason
