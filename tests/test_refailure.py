"""Refailure detection: none in plain slumps, none under raised friction, always after a
friction drop below what the deposit's surface slope needs, with the wave moving downslope."""

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics, Reason, Status, solve
from slumpwarp.core.rheology import BedFriction, Rheology

N = 20  # cells per lock length
EPS3, GRAVITY, SCALE = 0.2, 2.0, 5.0
X = (np.arange(8 * N) + 0.5) / N
EDGE = 4.0
DEPOSIT = np.maximum(0.9 * EPS3 * (EDGE - X), 0.0)  # drive G + 0.18 < friction G + 0.2
NEEDED = GRAVITY + 0.9 * EPS3  # friction number the deposit needs to stay at rest


def deposit_with_events(events, friction=GRAVITY + EPS3, kernel_shape="member"):
    """The linear deposit at rest, friction-number drops ``events`` (member, event, 5)."""
    events = np.asarray(events, dtype=float)
    members = MemberParameters(GRAVITY, np.full(events.shape[0], friction), 8.0, 60.0)
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=SCALE, events=events)
    return solve(members, Numerics(cells_per_lock=N, kernel_shape=kernel_shape), device="cpu",
                 initial_depth=DEPOSIT, initial_deposit=True, bed=bed)


def test_plain_slumps_never_refail():
    r = solve(MemberParameters.from_eps(np.linspace(0.3, 1.2, 8)), Numerics(cells_per_lock=20),
              device="cpu")
    assert np.all(r.status == Status.ARRESTED)
    assert np.all(r.refailure_count == 0) and np.all(np.isnan(r.t_refailure))
    np.testing.assert_array_equal(r.runout_first_arrest, r.runout)
    assert np.all(r.runout_extension == 0.0)
    assert np.all(np.isnan(r.deposit_peak_x))  # monotone deposits
    assert np.all(r.t_first_arrest <= r.t_stop)


def test_deposit_with_friction_raised_everywhere_never_refails():
    """Friction raised by dF everywhere, then slip events dropping it by at most dF."""
    rng = np.random.default_rng(2)
    raise_by = 0.05
    k = 12
    lo = rng.uniform(0.0, EDGE, k)
    events = np.stack([np.full(k, 1.0), np.full(k, 3.0), lo, lo + rng.uniform(0.1, 1.0, k),
                       rng.uniform(0.0, raise_by, k)], axis=1)[:, None, :]
    r = deposit_with_events(events, friction=GRAVITY + EPS3 + raise_by)
    assert np.all(r.refailure_count == 0)
    assert np.all(r.deposit[:, : DEPOSIT.size] == DEPOSIT)
    assert np.all(r.status == Status.ARRESTED)


@pytest.mark.parametrize("x_low, width, below", [(1.5, 0.5, 0.02), (0.5, 0.3, 0.1), (2.5, 1.0, 0.5),
                                                  (3.0, 0.25, 0.05)])
def test_friction_drop_below_the_needed_value_remobilises_and_the_wave_runs_downslope(x_low, width,
                                                                                        below):
    drop = GRAVITY + EPS3 - (NEEDED - below)
    events = [[[2.0, 4.0, x_low, x_low + width, drop]]]
    r = deposit_with_events(events)
    assert r.refailure_count[0] >= 1
    assert 2.0 <= r.t_refailure[0] <= 2.0 + 0.2
    assert x_low - 2.0 / N <= r.x_refailure[0] <= x_low + width
    # the weakened patch slides downslope: it remobilises the deposit below it (a wave
    # running downslope beyond the patch) and, by removing support, some of the deposit
    # above it (retrogression); the material's centre of mass moves downslope
    assert r.refailure_x_max[0] > x_low + width
    assert r.refailure_x_min[0] < x_low
    assert r.runout_first_arrest[0] == pytest.approx(EDGE)
    assert r.runout_extension[0] >= 0.0
    if below >= 0.5:  # a strong drop reworks the deposit to its front and extends the flow
        assert r.refailure_x_max[0] >= EDGE - 1e-12 and r.runout_extension[0] > 1.0
    assert abs(r.mass_error[0]) < 1e-12
    centre = lambda h: np.sum(h * X) / np.sum(h)  # noqa: E731
    assert centre(r.deposit[0]) > centre(DEPOSIT)
    assert r.t_refailure_end[0] > r.t_refailure[0]


def test_friction_drop_that_keeps_the_needed_value_does_nothing():
    drop = GRAVITY + EPS3 - (NEEDED + 0.01)
    r = deposit_with_events([[[2.0, 4.0, 1.5, 2.0, drop]]])
    assert r.refailure_count[0] == 0
    assert np.array_equal(r.deposit[0], DEPOSIT)


def test_refailure_results_agree_between_kernel_shapes():
    events = [[[2.0, 4.0, 1.5, 2.0, 0.15]], [[1.0, 1.5, 0.5, 1.0, 0.3]]]
    out = [deposit_with_events(events, kernel_shape=s) for s in ("member", "cell", "cell_split")]
    for other in out[1:]:
        for name in ("refailure_count", "t_refailure", "x_refailure", "refailure_x_min",
                     "refailure_x_max", "t_refailure_end", "runout_first_arrest", "deposit",
                     "deposit_peak_x"):
            np.testing.assert_array_equal(getattr(out[0], name), getattr(other, name), err_msg=name)


def test_a_resting_front_keeps_its_mass_beside_a_moving_film():
    """A deposit whose front cell is at rest next to a thin film (h < runout_threshold) that
    moves on a weak patch beyond it and drains off the chute. Before issue 24 HLL drained the
    resting front cell into the moving film below the threshold (the runout fell from 4 to
    3.95 after the front's first arrest); now no mass leaves a resting cell, so the front
    cell keeps its depth bit for bit, the runout stays at the deposit's edge and the
    extension is 0 (minmod, the limiter under which the drain was largest)."""
    h0 = np.where(X > EDGE, 5e-4, DEPOSIT)
    h0[X > 6.0] = 0.0
    weak_until = 80.0
    events = [[[0.0, weak_until, EDGE, 8.0, EPS3 + 0.5]]]  # friction below gravity beyond EDGE
    members = MemberParameters(GRAVITY, np.full(1, GRAVITY + EPS3), 8.0, 150.0)
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=SCALE, events=events)
    r = solve(members, Numerics(cells_per_lock=N, limiter_theta=1.0), device="cpu",
              initial_depth=h0, initial_deposit=True, bed=bed)
    front = int(EDGE * N) - 1
    assert r.deposit[0, front] == h0[front] > 1e-3  # the resting front cell was not drained
    assert r.deposit[0, front + 1] < 1e-3  # the film beyond it moved on
    assert r.runout[0] == pytest.approx(EDGE)
    assert r.runout_first_arrest[0] == r.runout[0] and r.runout_extension[0] == 0.0
    assert r.t_first_arrest[0] <= r.t_stop[0]


@pytest.mark.slow
def test_a_cell_on_a_patch_below_gravity_stops_without_the_steady_depth_rule():
    """One cell whose friction is 0.01 below gravity in the deposit. Before issue 24 it slid a
    little and then sat at a fixed point of the scheme with q != 0 and every depth unchanged
    (stage one's HLL took back what stage two's moved), so only the steady-depth rule ended
    the member (reason no_mass_moving). Now it drains into its resting neighbours and stops:
    arrested with reason none and q = 0 in every cell, with or without the steady-depth rule,
    the same deposit in every kernel shape."""
    events = [[[0.0, np.inf, 2.0, 2.0 + 1.0 / N, EPS3 + 0.01]]]
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=SCALE, events=events)
    members = MemberParameters(GRAVITY, np.full(1, GRAVITY + EPS3), 8.0, 100.0)
    run = lambda steady, shape="member": solve(  # noqa: E731
        members, Numerics(cells_per_lock=N, kernel_shape=shape), device="cpu",
        initial_depth=DEPOSIT, initial_deposit=True, bed=bed,
        rheology=Rheology(steady_depth_time=steady))
    off = run(0.0)
    assert off.status[0] == Status.ARRESTED and off.reason[0] == Reason.NONE
    assert off.t_stop[0] < 20.0  # the patch is one cell: it empties within a few time units
    for r in [run(10.0, shape) for shape in ("member", "cell", "cell_split")]:
        assert r.status[0] == Status.ARRESTED and r.reason[0] == Reason.NONE
        np.testing.assert_array_equal(r.deposit, off.deposit)
        np.testing.assert_array_equal(r.t_stop, off.t_stop)


@pytest.mark.slow
def test_events_before_the_front_first_arrests_are_surges_not_refailures():
    """Rough beds: deposited tail cells pause and move on during the primary slump. Those
    events are surges; a refailure starts only after the front's first arrest."""
    from slumpwarp import SlumpCase
    from slumpwarp.core.rheology import ClosureParameters
    n = 12
    case = SlumpCase.from_material("ballotini-350", 18.0, area=0.005, aspect_ratio=0.5, chute_length=6.0)
    x0 = case.lock_length
    members = MemberParameters.from_cases([case] * n)
    scale = x0 / (case.K * case.lock_height)
    bed = BedFriction(std_deg=1.0, length=0.02 / x0, delta_mean_deg=case.delta_deg, scale=scale, seed=7,
                      member_index=np.arange(n), smallest_scale=5 * 350e-6 / x0)
    closure = ClosureParameters.static_dynamic(scale, np.full(n, case.delta_deg), np.full(n, case.delta_deg))
    r = solve(members, Numerics(cells_per_lock=10), device="cpu", closure=closure, bed=bed,
              rheology=Rheology(law="static_dynamic", refailure_min_rest=5.0))
    assert np.sum(r.surge_count) > 0  # these beds do make the tail pause
    refailed = r.refailure_count > 0
    assert np.all(r.t_refailure[refailed] >= r.t_first_arrest[refailed])
    assert np.all(np.isnan(r.t_refailure[~refailed]))
