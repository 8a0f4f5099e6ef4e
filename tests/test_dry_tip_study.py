"""scripts/dry_tip_study.py (docs/numerics.md, "The dry tip"): its baseline is the NumPy
baseline bit for bit, its refined start keeps rest and mass, and it moves the Ritter front."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import dry_tip_study as study  # noqa: E402


def test_the_study_scheme_is_the_numpy_baseline():
    study.check_baseline_bits(n_steps=60)


def test_a_resting_wedge_gets_no_refined_start_and_a_failing_one_fails():
    inside, outside = study.rest_check(study.REFINED, n=10)
    assert inside and outside


def test_the_refined_start_shrinks_the_front_error_of_the_dam_break():
    """Ritter at 50 cells/lock, t = 0.25: the front region's largest error falls from 0.025 to
    0.003 (docs/numerics.md), mass to round-off, h >= 0."""
    base, refined = (study.ritter(tip, (50,))[0] for tip in (study.BASELINE, study.REFINED))
    assert base["max_front"] > 0.02 and refined["max_front"] < 0.004
    assert refined["mass"] < 1e-14 and refined["min_h"] >= 0.0
