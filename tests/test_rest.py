"""Rest at resting/moving faces (issue 24, item 2): no mass leaves a resting cell, the force on
a cell is continuous through its neighbour's arrest, and members on rough beds end exactly at
rest without the no_mass_moving diagnostic."""

import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from slumpwarp import MemberParameters, Numerics, solve
from slumpwarp.core import kernels
from slumpwarp.core.solver import SlumpSolver
from slumpwarp.core.status import Reason, Status

H_DRY = 1e-10


@wp.kernel
def _face_kernel(state: wp.array2d(dtype=wp.float64), out: wp.array2d(dtype=wp.float64)):
    """face_flux of (h_b, q_b, h_c, q_c, limited slopes s_h_b, s_u_b, s_h_c, s_u_c, crossed,
    h_before_b, h_before_c) rows (crossed: both cells' crossed_by flag)."""
    k = wp.tid()
    h_b = state[k, 0]
    q_b = state[k, 1]
    h_c = state[k, 2]
    q_c = state[k, 3]
    u_b = q_b / h_b
    u_c = q_c / h_c
    f_mass, f_mom_b, f_mom_c = kernels.face_flux(h_b, q_b, h_c, q_c, u_b, u_c, state[k, 4],
                                                 state[k, 5], state[k, 6], state[k, 7],
                                                 wp.float64(H_DRY), wp.float64(1.0),
                                                 int(state[k, 8]), int(state[k, 8]), state[k, 9],
                                                 state[k, 10])
    out[k, 0] = f_mass
    out[k, 1] = f_mom_b
    out[k, 2] = f_mom_c


def face_fluxes(rows: np.ndarray) -> np.ndarray:
    """Rows of 8 values are faces whose motion has crossed both cells (each cell's depth
    before it moved: its own)."""
    if rows.shape[1] == 8:
        rows = np.hstack([rows, np.ones((rows.shape[0], 1)), rows[:, [0, 2]]])
    out = wp.zeros((rows.shape[0], 3), dtype=wp.float64, device="cpu")
    wp.launch(_face_kernel, dim=rows.shape[0], inputs=[wp.array(rows, dtype=wp.float64, device="cpu"), out],
              device="cpu")
    return out.numpy()


def random_faces(rng, n: int, b_rests: bool) -> np.ndarray:
    """Faces between a wet resting cell and a moving one (b resting if b_rests, else c), with
    arbitrary depths over four decades, velocities of either sign and limited slopes."""
    rows = np.empty((n, 8))
    rows[:, 0] = 10 ** rng.uniform(-4, 0, n)
    rows[:, 2] = 10 ** rng.uniform(-4, 0, n)
    u = rng.uniform(-2, 2, n)
    moving = 2 if b_rests else 0
    rows[:, 1] = 0.0
    rows[:, 3] = 0.0
    rows[:, moving + 1] = u * rows[:, moving]
    rows[:, 4:] = rng.uniform(-0.5, 0.5, (n, 4)) * rows[:, [0, 0, 2, 2]]
    return rows


def test_no_mass_leaves_a_resting_cell():
    """Whatever the states and slopes, the mass flux at a resting/moving face points into the
    resting cell or is 0, and is the moving cell's own h u when it points in (HLL, the scheme
    before issue 24, takes mass out of the resting cell in about half of these faces)."""
    rng = np.random.default_rng(24)
    for b_rests in (True, False):
        rows = random_faces(rng, 4000, b_rests)
        f = face_fluxes(rows)
        if b_rests:  # mass may only enter b: leftwards, f <= 0
            assert np.all(f[:, 0] <= 0.0)
            into = rows[:, 3] < 0
            np.testing.assert_array_equal(f[into, 0], rows[into, 3])
        else:
            assert np.all(f[:, 0] >= 0.0)
            into = rows[:, 1] > 0
            np.testing.assert_array_equal(f[into, 0], rows[into, 1])
        assert np.count_nonzero(f[:, 0] == 0.0) > 1000  # the faces where the mover leaves


def test_the_face_force_is_continuous_through_the_arrest_of_the_moving_cell():
    """As the moving cell's velocity goes to 0 the resting/moving flux tends to the flux
    between two resting cells, linearly in u (construction A of issue 15 jumped by O(dh h))."""
    h_b, h_c = 0.8, 0.6
    rest = face_fluxes(np.array([[h_b, 0.0, h_c, 0.0, -0.1, 0.0, -0.1, 0.0]]))[0]
    gaps = []
    for u in (1e-2, 1e-3, 1e-4):
        moving = face_fluxes(np.array([[h_b, u * h_b, h_c, 0.0, -0.1, 0.0, -0.1, 0.0]]))[0]
        gaps.append(np.abs(moving - rest).max())
    assert gaps[0] < 1e-2 and gaps[1] / gaps[0] < 0.11 and gaps[2] / gaps[1] < 0.11


def test_a_thin_film_beside_a_deep_resting_cell_feels_its_own_scale_of_pressure():
    """The film sees a pressure of at most (2 h_film)^2 / 2, the deep cell that of the mean
    depth: a film with no mass is not shot off by the deposit's pressure."""
    h_deep, h_film = 1e-2, 1e-9
    f = face_fluxes(np.array([[h_deep, 0.0, h_film, 0.0, 0.0, 0.0, 0.0, 0.0]]))[0]
    assert f[0] == 0.0
    assert f[1] == 0.5 * (0.5 * (h_deep + h_film)) ** 2
    assert f[2] == 0.5 * (2 * h_film) ** 2


def test_members_on_a_rough_bed_end_exactly_at_rest():
    """350 um ballotini on 18 deg, delta ~ N(19, 0.5) deg, a bed field of sigma 0.5 deg, l =
    0.02 m, 10 cells per lock (scripts/rough_bed_rest.py, the issue's ensemble): every member
    stops with q = 0 in every cell and no member needs the no_mass_moving diagnostic or
    reaches its time limit (before issue 24: 13 of 32 no_mass_moving, 14 at the limit), at
    less than twice the steps of the same members on a smooth bed."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import rough_bed_rest
    cases = rough_bed_rest.cases(12)
    members = rough_bed_rest.members_of(cases, 3.0)
    numerics = Numerics(cells_per_lock=10)
    solver = SlumpSolver(members, numerics, device="cpu", bed=rough_bed_rest.bed_for(cases, 0.5))
    r = solver.run()
    smooth = SlumpSolver(members, numerics, device="cpu").run()
    assert np.all(solver.q.numpy() == 0.0)
    assert set(r.status.tolist()) <= {Status.ARRESTED, Status.LEFT_CHUTE}
    assert set(r.reason.tolist()) <= {Reason.NONE, Reason.PART_OF_MASS_LEFT}
    assert r.steps.sum() < 2 * smooth.steps.sum()


def kind_a_window(shape: str = "member", t_max: float = 30.0):
    """tests/data/kind_a_window.npz (scripts/kind_a_window.py) as a solve: its cells' friction
    numbers as drops from the largest, walls at both ends; returns (initial depth, result)."""
    from slumpwarp.core.boundaries import Boundaries
    from slumpwarp.core.rheology import BedFriction
    d = np.load(Path(__file__).resolve().parent / "data" / "kind_a_window.npz")
    n_per_lock, friction = int(d["cells_per_lock"]), d["friction"]
    top = friction.max()
    events = [[[0.0, np.inf, i / n_per_lock, (i + 1) / n_per_lock, top - f]
               for i, f in enumerate(friction) if f < top]]
    bed = BedFriction(std_deg=0.0, length=0.3, delta_mean_deg=20.0, scale=5.0, events=events,
                      max_slip_events=friction.size)
    members = MemberParameters(float(d["gravity"]), np.array([top]), friction.size / n_per_lock,
                               t_max)
    numerics = Numerics(cells_per_lock=n_per_lock, kernel_shape=shape,
                        boundaries=Boundaries(left="wall", right="wall"))
    return d["h"], solve(members, numerics, device="cpu", initial_depth=d["h"],
                         initial_discharge=d["q"], bed=bed)


@pytest.mark.parametrize("shape", ["member", "cell", "cell_split"])
def test_a_film_pouring_into_a_marginal_resting_cell_stops(shape):
    """Kind A of docs/numerics.md ("Rough-bed members at the time limit"): a film on a weak cell
    (friction below gravity) pours into its resting downslope neighbour, which rests at its
    Coulomb bound (86 cells of a rough-bed member, 80 cells per lock). Without the static margin
    that neighbour failed by a fraction of its bound, HLL handed the poured mass back, and the
    two cells repeated two states for ever: the window reached its time limit of 30 (2029
    steps). With it the film drains into the resting cells and everything stops, exactly:
    q = 0 in every cell, mass to round-off, and only the film's cell and the two below it
    changed."""
    h0, r = kind_a_window(shape)
    assert r.status[0] == Status.ARRESTED and r.reason[0] == Reason.NONE
    assert r.steps[0] < 1000 and r.t_stop[0] < 15.0
    assert abs(r.mass_error[0]) < 1e-12
    changed = np.flatnonzero(r.deposit[0] != h0)
    assert set(changed.tolist()) <= {8, 9, 10} and 8 in changed
    assert r.deposit[0, 8] < 0.5 * h0[8]  # the film has drained, not been handed back


def failure_boundary(cells_per_lock: int, gap: float, t_end: float, causality: bool = True) -> float:
    """scripts/retrogressive_failure.failure_boundary (the table of docs/refailure.md)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import retrogressive_failure
    return retrogressive_failure.failure_boundary(cells_per_lock, gap, t_end, causality)


def test_a_resting_cell_feels_the_face_as_before_until_the_neighbours_motion_has_crossed_it():
    """Causality at a resting/moving face: before the moving cell's motion has crossed it
    (crossed = 0) the resting cell feels the pressure of the face as it was before the moving
    cell moved (the mean of its depth and the mover's depth then, h_before); the moving cell's
    force and the mass flux are those of the crossed face."""
    for h_rest, h_moving, h_before, u in ((1.0, 0.97, 1.0, 0.05), (0.6, 0.8, 0.75, -0.2),
                                          (0.3, 0.31, 1e-9, 0.4)):
        for b_rests in (True, False):
            cells = [h_rest, 0.0, h_moving, u * h_moving] if b_rests else \
                [h_moving, u * h_moving, h_rest, 0.0]
            before = [h_rest, h_before] if b_rests else [h_before, h_rest]
            crossed, shielded = face_fluxes(np.array([cells + [0.0] * 4 + [1.0] + before,
                                                      cells + [0.0] * 4 + [0.0] + before]))
            rest_side, moving_side = (1, 2) if b_rests else (2, 1)
            advected = crossed[0] * u  # beta f_mass u of the moving cell (u to an ulp)
            face_before = min(0.5 * (h_rest + h_before), 2 * h_rest)  # physics.pressure_seen
            assert shielded[0] == crossed[0]
            assert shielded[moving_side] == crossed[moving_side]
            assert shielded[rest_side] == pytest.approx(advected + 0.5 * face_before ** 2,
                                                        rel=1e-14, abs=1e-16)
            assert crossed[rest_side] != shielded[rest_side]


@pytest.mark.parametrize("gap", [0.001, 0.05, 0.3])
def test_a_retrogressive_failure_never_outruns_the_characteristic(gap):
    """Ahead of the resting layer's characteristic x = 4 - sqrt(h0) t nothing has reached the
    resting material, so no cell there may move: the boundary stays behind it to within two
    cells (the first moving cell is counted from its upslope face) and comes closer on
    refinement. Before the causality rule the boundary ran ahead at a speed fixed by the gap
    (gap 0.05: 1.5 sqrt(h0), 0.45 lock lengths ahead at t = 1 on every grid; docs/numerics.md)."""
    lead = {n: failure_boundary(n, gap, 1.0) for n in (20, 40, 80)}
    for n, value in lead.items():
        assert value >= -2 / n, (n, value)
    assert abs(lead[80]) < 0.5 * abs(lead[20])


def test_without_the_causality_rule_the_failure_front_outruns_the_characteristic():
    """Numerics(causality=False), the scheme before issue 24 item 3b: at gap 0.05 the boundary
    runs 0.45 lock lengths ahead of the characteristic at t = 1 on both grids (a supersonic
    ramp, docs/numerics.md), which the rule removes."""
    lead = [failure_boundary(n, 0.05, 1.0, causality=False) for n in (20, 40)]
    assert lead[0] < -0.4 and lead[1] < -0.4
    assert failure_boundary(20, 0.05, 1.0) > -0.1


def odd_even_measures(h: np.ndarray, h_wet: float = 1e-3) -> tuple[int, float]:
    """(pits: interior cells shallower than both neighbours, the largest |h_(i-1) - 2 h_i +
    h_(i+1)| / h_i over cells deeper than a tenth of the deepest) of a deposit up to its last
    cell deeper than h_wet."""
    h = h[: np.flatnonzero(h > h_wet)[-1] + 1]
    middle = h[1:-1]
    pits = int(np.count_nonzero((middle < h[:-2]) & (middle < h[2:])))
    curvature = np.abs(h[:-2] - 2 * middle + h[2:]) / middle
    return pits, float(curvature[middle > 0.1 * h.max()].max())


@pytest.mark.xfail(strict=True, reason="odd-even deposits on coarse grids (issue 24; "
                                       "docs/numerics.md, not landed)")
@pytest.mark.parametrize("eps, cells_per_lock", [(1.04, 20), (1.0397505194746453, 20), (1.2, 10)])
def test_coarse_slumps_leave_no_odd_even_deposit(eps, cells_per_lock):
    """Slumps that move a few cells: a slowly moving cell between resting ones drains into its
    resting downslope neighbour (upwind mass in, none out), pushed by the mean-depth pressure
    of its neighbours whatever its own depth; the next cell fails and does the same, and the
    deposit ends as a checkerboard (today: eps = 1.04 at 20 cells per lock 14 pits, curvature
    5.8; 1.03975 a two-cell limit cycle to the time limit; 1.2 at 10 cells per lock 4 pits,
    3.7). The attempts of docs/numerics.md removed the pits but broke other tests."""
    r = solve(MemberParameters.from_eps(np.array([eps])),
              Numerics(cells_per_lock=cells_per_lock), device="cpu")
    assert r.status[0] == Status.ARRESTED and r.reason[0] == Reason.NONE
    pits, curvature = odd_even_measures(r.deposit[0][np.isfinite(r.deposit[0])])
    assert pits == 0 and curvature < 0.6
