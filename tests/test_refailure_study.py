"""scripts/refailure_study.py (issue 29 item 4): its bootstrap intervals cover at their nominal
rate, its statistics do not depend on how members are batched or ordered, a smooth bed never
refails, and its parts split the design's solves without loss or overlap."""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
study = importlib.import_module("refailure_study")


@pytest.mark.parametrize("p, n", [(0.3, 100), (0.1, 200)])
def test_the_bootstrap_interval_of_a_proportion_covers_it_at_its_nominal_rate(p, n):
    """Synthetic Bernoulli samples of a known p: the 95% percentile interval holds p in about
    95% of 300 repetitions (binomial sd of the rate 1.3%; the percentile bootstrap of a
    proportion under-covers slightly at these n, hence the lower bound 0.90)."""
    rng = np.random.default_rng(1)
    covered = 0
    for rep in range(300):
        sample = (rng.random(n) < p).astype(float)
        lo, hi = study.bootstrap_interval(sample, samples=1000, seed=rep)
        covered += lo <= p <= hi
    assert 0.90 <= covered / 300 <= 0.985


def test_the_bootstrap_interval_of_a_mean_covers_it_and_shrinks_with_n():
    rng = np.random.default_rng(2)
    hits = [study.bootstrap_interval(rng.exponential(2.0, 60), samples=1000, seed=k) for k in range(200)]
    coverage = np.mean([lo <= 2.0 <= hi for lo, hi in hits])
    assert 0.88 <= coverage <= 0.985  # skewed data: the percentile interval under-covers a little
    width = lambda n: np.subtract(*study.bootstrap_interval(rng.exponential(2.0, n))[::-1])  # noqa: E731
    assert width(1600) < 0.4 * width(100)  # ~ n^(-1/2): a quarter, with sampling noise


def test_bad_design_input_names_the_parameter_and_its_range():
    with pytest.raises(study.ParameterError, match="sigma = -1 deg.*\\[0, 30\\]"):
        study.design([-1.0], [2.0], ["coulomb"], [0.0])
    with pytest.raises(study.ParameterError, match="law = 'mu_i'.*coulomb, static_dynamic, hysteresis"):
        study.design([0.5], [2.0], ["mu_i"], [0.0])
    with pytest.raises(study.ParameterError, match="viscosity = -0.1 must be >= 0"):
        study.design([0.5], [2.0], ["coulomb"], [-0.1])


def test_parts_split_the_solves_without_loss_or_overlap():
    points = study.design([0.25, 0.5, 1.0], [0.5, 2.0, 5.0], list(study.LAWS), [0.0, 0.03])
    solves = study.plan(points, [20, 40, 80, 160], 256, "cuda")
    parts = [study.part_of(solves, i, 3) for i in (1, 2, 3)]
    ids = sorted(id(s) for part in parts for s in part)
    assert ids == sorted(id(s) for s in solves)
    loads = [sum(s["cost_s"] for s in part) for part in parts]
    assert max(loads) - min(loads) <= max(s["cost_s"] for s in solves)  # greedy balance bound
    with pytest.raises(study.ParameterError, match="part must be in \\[1, 3\\]"):
        study.part_of(solves, 4, 3)


def _by_member(records):
    """(point, grid, member index) -> that member's raw values."""
    out = {}
    for rec in records:
        for j, m in enumerate(rec["member_index"]):
            out[(*study._point_key(rec), rec["cells_per_lock"], m)] = {k: v[j] for k, v in rec["members"].items()}
    return out


def test_results_and_statistics_do_not_depend_on_the_batch_and_a_smooth_bed_never_refails():
    """Members 0-3 of a smooth and a rough bed (sigma = 0, 1 deg, l = 2 cm) solved in one batch,
    and as members (3, 1) and (2, 0) in two: every member's record is the same bit for bit
    (its bed comes from its global index, not its place), so the merged statistics equal the
    single batch's; on the smooth bed (sigma = 0) no member refails, P = 0 exactly."""
    case = study.study_case()
    points = study.design([0.0, 1.0], [2.0], ["coulomb"], [0.0])
    whole, _ = study.solve_points(case, points, np.arange(4), 10)
    first, _ = study.solve_points(case, points, np.array([3, 1]), 10)
    second, _ = study.solve_points(case, points, np.array([2, 0]), 10)
    split = study.merge_records(second + first)
    assert _by_member(split) == _by_member(whole)
    for rec in whole:
        twin = next(r for r in split if study._point_key(r) == study._point_key(rec))
        assert study.point_statistics(twin) == study.point_statistics(rec)
    smooth = study.point_statistics(next(r for r in whole if r["sigma_deg"] == 0.0))
    assert smooth["refailed"] == 0 and smooth["p_refailure"] == 0.0 and smooth["p_interval"] == (0.0, 0.0)
    rough = next(r for r in whole if r["sigma_deg"] == 1.0)
    assert len(set(rough["members"]["steps"])) > 1  # the rough beds differ between members
    with pytest.raises(study.ParameterError, match="appear in two records"):
        study.merge_records(whole + first)


def test_creep_below_the_remobilising_discharge_is_no_refailure_and_changes_no_solution():
    """Rheology.refailure_min_discharge: members 0-7 of a rough bed (sigma = 1 deg, l = 5 cm,
    20 cells per lock) with the threshold 1e-3 and without it. Every solution record (runout,
    the front's first arrest and its extension, h_inf, stop time, steps, status) is the same bit
    for bit, and the members count far fewer refailures (the slow stick-slip of the deposit at
    its Coulomb bound, |q| ~ 1e-6, no longer counts; 64 -> 2 today). Not member by member: creep
    no longer restarts a deposited cell's rest clock either, so a later real remobilisation
    can count where it did not (member 0: 0 -> 1)."""
    case = study.study_case()
    points = study.design([1.0], [5.0], ["coulomb"], [0.0])
    plain, _ = study.solve_points(case, points, np.arange(8), 20, cap_mm=12.5)
    creep, _ = study.solve_points(case, points, np.arange(8), 20, cap_mm=12.5, min_discharge=1e-3)
    a, b = plain[0]["members"], creep[0]["members"]
    for name in ("runout_cm", "runout_first_arrest_cm", "extension_cm", "t_first_arrest_s", "h_inf",
                 "t_stop_s", "steps", "status", "reason"):
        np.testing.assert_array_equal(np.array(a[name], dtype=float), np.array(b[name], dtype=float),
                                      err_msg=name)
    refail_a, refail_b = np.array(a["refailures"]), np.array(b["refailures"])
    assert np.sum(refail_b) < 0.25 * np.sum(refail_a)
