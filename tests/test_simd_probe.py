"""scripts/simd_probe.py (docs/performance.md, "Members in SIMD lanes: a probe"), tiny: every
lane variant of the probe's step gives the scalar reference's bits, on a state with dry cells,
resting cells and both signs of velocity, in both precisions (the timings are not tested)."""

import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import simd_probe as probe  # noqa: E402  (scripts/simd_probe.py)


@pytest.mark.slow
@pytest.mark.parametrize("precision", [np.float64, np.float32], ids=["float64", "float32"])
def test_lane_variants_are_bitwise_equal_to_the_scalar_step(precision):
    lanes = 8
    data = probe.states(2 * lanes, 48, precision, "mixed", seed=3)
    reference = probe.Runner(wp, probe.build(wp, "scalar", precision, lanes, "default"),
                             "scalar", lanes, precision, data).result(3)
    for variant in ("lane_loop", "lane_branch_loop", "lane_physics", "vec"):
        kernel = probe.build(wp, variant, precision, lanes, "default")
        out = probe.Runner(wp, kernel, variant, lanes, precision, data).result(3)
        for a, b in zip(out, reference):
            assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), variant
