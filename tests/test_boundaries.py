"""Boundaries besides the paper's wall and open end (issue 29, item 1B): an open back, a periodic
chute, an inflow at x = 0 that shuts off, a wall at the chute end (core/boundaries.py,
kernels/boundaries.py). The default stays today's bit for bit; periodic and wall chutes
conserve mass to round-off; an inflow's mass enters at exactly h_in u_in; a periodic layer is
translation invariant to the bit and carries linear waves round at the wave speed; every
kernel shape gives the same bits; bad input is a one-line ParameterError naming the parameter."""

import math

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics
from slumpwarp.api import run_slump
from slumpwarp.core.boundaries import Boundaries, from_table
from slumpwarp.core.initial_states import Disturbance, UniformLayer
from slumpwarp.core.parameters import ParameterError
from slumpwarp.core.solver import solve
from slumpwarp.core.status import Reason, Status

SHAPES = ("member", "cell", "cell_split")
PERIODIC = Boundaries(left="periodic", right="periodic")
RESULT_FIELDS = ("deposit", "h_inf", "runout", "runout_mass99", "t_stop", "t_wall_arrest", "steps",
                 "status", "reason", "mass_error", "mass_left")


def numerics(boundaries=Boundaries(), cells_per_lock=20, **kw) -> Numerics:
    return Numerics(cells_per_lock=cells_per_lock, boundaries=boundaries, **kw)


def mass(result, cells_per_lock) -> np.ndarray:
    """Mass in the chute, shape (member,) (planar; NaN beyond a member's end left out)."""
    return np.nansum(result.deposit, axis=1) / cells_per_lock


def assert_same_results(a, b):
    for name in RESULT_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# --------------------------------------------------------------------------- the default, bit for bit


@pytest.mark.parametrize("shape", SHAPES)
def test_default_boundaries_are_todays_bit_for_bit(shape):
    """A lock solve with Boundaries() given is the solve without (which tests/test_bench.py
    pins to the NumPy baseline of the paper's chute), h and q included."""
    from slumpwarp.core.solver import SlumpSolver
    members = MemberParameters.from_eps([0.5, 0.9], domain_length=5.0)
    plain = SlumpSolver(members, Numerics(cells_per_lock=20, kernel_shape=shape), device="cpu")
    given = SlumpSolver(members, numerics(Boundaries(left="wall", right="open"), kernel_shape=shape),
                        device="cpu")
    a, b = plain.run(), given.run()
    assert_same_results(a, b)
    np.testing.assert_array_equal(plain.h.numpy(), given.h.numpy())
    np.testing.assert_array_equal(plain.q.numpy(), given.q.numpy())
    assert Boundaries().is_default and Numerics().boundaries == Boundaries()


# --------------------------------------------------------------------------- periodic


def disturbed_flow(depth=0.5, velocity=0.7, amplitude=0.05):
    return UniformLayer(depth=depth, velocity=velocity, disturbance=Disturbance(2.0, 0.3, amplitude))


def test_periodic_mass_is_constant_to_round_off():
    """A disturbed flowing layer, held by friction in one member and accelerated by gravity in
    the other, goes round the chute for hundreds of steps: its mass changes by round-off
    only, at every snapshot and at the end; nothing is counted as having left."""
    members = MemberParameters([0.5, 0.6], [0.5, 0.3], 4.0, 6.0)
    times = np.linspace(0.0, 6.0, 13)
    result = solve(members, numerics(PERIODIC), device="cpu", initial=disturbed_flow(),
                   snapshot_times=times)
    start = np.nansum(result.snapshots.h[:, :1], axis=2) / 20  # the built layer's mass
    np.testing.assert_allclose(start, 0.5 * 4.0 + 0.05 * 0.3 * math.sqrt(2 * math.pi), rtol=1e-11)
    assert np.all(result.steps > 300)
    np.testing.assert_allclose(mass(result, 20), start[:, 0], rtol=1e-13)
    np.testing.assert_allclose(np.nansum(result.snapshots.h, axis=2) / 20, np.broadcast_to(start, (2, 13)),
                               rtol=1e-13)
    assert np.all(np.abs(result.mass_error) < 1e-13) and np.all(result.mass_left == 0)
    # a periodic flow that never stops: the time limit, said so (not an arrest, not left_chute)
    assert list(result.status) == [Status.LIMIT_REACHED] * 2
    assert list(result.reason) == [Reason.TIME_LIMIT] * 2


def test_uniform_flow_in_balance_stays_uniform():
    """gravity == friction: a uniform flowing layer is a steady state. It stays uniform (depth
    to the bit, discharge to round-off) past Rheology.steady_depth_time (10), without being
    taken for a deposit at rest (the no-mass-moving rule needs a wall at one end)."""
    members = MemberParameters(0.4, 0.4, 3.0, 15.0)
    result = solve(members, numerics(PERIODIC), device="cpu",
                   initial=UniformLayer(depth=0.5, velocity=0.6), snapshot_times=[15.0])
    assert np.all(result.deposit == 0.5)
    u = result.snapshots.u[0, -1]
    assert np.max(np.abs(u - 0.6)) < 1e-12
    assert result.status[0] == Status.LIMIT_REACHED and result.reason[0] == Reason.TIME_LIMIT


def test_periodic_layer_is_translation_invariant_to_the_bit():
    """The ghosts of a periodic chute are its cells, crossing times included: a layer at rest
    that fails at its downslope edge, the failure retrogressing upslope at the wave speed
    (tests/test_rest.py), gives the same state shifted by k cells when it starts shifted by
    k cells so that the failure front crosses the wrap x = 4 = 0, bit for bit, in every
    kernel shape. (With a ghost's crossing time "long ago", as for a wall's ghost, the
    cell before the wrap fails early: 0.03 off.)"""
    from slumpwarp.core.rheology import ClosureParameters, Rheology
    n, k = 80, 48
    x = (np.arange(n) + 0.5) / 20
    h0 = np.where((x > 0.5) & (x < 2.5), 1.0, 0.0)  # shifted: on [2.9, 4] and [0, 0.9]
    members = MemberParameters(2.0, 1.8, 4.0, 1.5)
    closure = dict(rheology=Rheology(law="static_dynamic"), initial_deposit=True,
                   closure=ClosureParameters(static_increment=np.array([0.25])))
    for shape in SHAPES:
        num = numerics(PERIODIC, kernel_shape=shape)
        a = solve(members, num, device="cpu", initial_depth=h0, **closure)
        b = solve(members, num, device="cpu", initial_depth=np.roll(h0, k), **closure)
        assert a.steps[0] > 100 and a.status[0] == Status.LIMIT_REACHED
        np.testing.assert_array_equal(np.roll(a.deposit, k, axis=1), b.deposit)
        assert a.steps[0] == b.steps[0]


def wave_round_trip_error(cells_per_lock: int) -> float:
    """A small bump on a frictionless layer at rest (gravity = friction = 0, h = 1: wave speed
    1) splits into two linear waves that go round a chute of length 2 in opposite directions
    and meet again where they began after one period t = 2: the L1 error against the start,
    over the bump's own L1 size."""
    length, period, amplitude = 2.0, 2.0, 1e-3
    members = MemberParameters(0.0, 0.0, length, period)
    initial = UniformLayer(depth=1.0, disturbance=Disturbance(1.0, 0.15, amplitude))
    result = solve(members, numerics(PERIODIC, cells_per_lock=cells_per_lock), device="cpu",
                   initial=initial, snapshot_times=[0.0])
    start, end = result.snapshots.h[0, 0], result.deposit[0]
    assert result.status[0] == Status.LIMIT_REACHED
    return float(np.sum(np.abs(end - start)) / cells_per_lock / (amplitude * 0.15 * math.sqrt(2 * math.pi)))


def test_linear_waves_go_round_a_periodic_chute():
    """The bump is back where it started (0.16 of its size off at 20 cells per lock, its
    width 3 cells; 0.04 at 40), and closer on a finer grid: measured ratio 0.28, second order
    would be 0.25 (a lag or a lost wave would not converge)."""
    coarse, fine = wave_round_trip_error(20), wave_round_trip_error(40)
    assert coarse < 0.25 and fine < 0.06
    assert fine < 0.35 * coarse


# --------------------------------------------------------------------------- inflow


INFLOW = dict(inflow_depth=0.2, inflow_velocity=1.0)


def test_inflow_mass_enters_at_exactly_the_prescribed_rate():
    """Into a dry chute in balance (gravity = friction): before the stream reaches the open end
    the mass in the chute is h_in u_in t to round-off, and mass_error stays round-off."""
    members = MemberParameters(0.5, 0.5, 8.0, [1.0, 2.5])
    result = solve(members, numerics(Boundaries(left="inflow", **INFLOW)), device="cpu",
                   initial_depth=np.zeros(160))
    np.testing.assert_allclose(mass(result, 20), 0.2 * np.array([1.0, 2.5]), rtol=1e-13)
    assert np.all(np.abs(result.mass_error) < 1e-13) and np.all(result.mass_left == 0)
    assert np.all(result.runout < 8.0)  # the stream is still inside the chute


def test_inflow_shut_off_ends_the_mass_in_at_its_time():
    """A lock fed by an inflow until t = 1.3: the steps end on the shut-off, so the chute holds
    the lock's mass plus h_in u_in 1.3 (to round-off), also once the layer has arrested; then
    x = 0 is a wall."""
    members = MemberParameters(0.0, 0.6, 8.0, 60.0)
    b = Boundaries(left="inflow", inflow_until=1.3, **INFLOW)
    result = solve(members, numerics(b), device="cpu")
    assert result.status[0] == Status.ARRESTED and result.t_stop[0] > 1.3
    np.testing.assert_allclose(mass(result, 20), 1.0 + 0.2 * 1.3, rtol=1e-13)
    assert abs(result.mass_error[0]) < 1e-13


# --------------------------------------------------------------------------- walls and an open back


def test_wall_at_the_chute_end_keeps_every_grain():
    """A lock whose runout (about 11 lock lengths) is far beyond a chute of 2 with a wall at
    its end: it piles up against the wall and arrests; nothing leaves, mass to round-off."""
    members = MemberParameters.from_eps([0.6], domain_length=2.0)
    result = solve(members, numerics(Boundaries(right="wall")), device="cpu")
    assert result.status[0] == Status.ARRESTED
    assert result.mass_left[0] == 0 and abs(result.mass_error[0]) < 1e-13
    assert result.deposit[0, -1] > result.deposit[0, -20]  # deepest against the end wall


def test_open_back_lets_mass_out_and_counts_it():
    """A layer sliding up a flat bed towards an open back leaves in part through x = 0
    (counted in mass_left; the rest arrests inside: left_chute), mass to round-off. A lock at
    rest at an open back stays: the open boundary continues the layer beyond it (zero depth
    gradient), and carries out only what moves out."""
    members = MemberParameters(0.0, 0.8, 4.0, 20.0)
    result = solve(members, numerics(Boundaries(left="open")), device="cpu",
                   initial=UniformLayer(depth=0.5, velocity=-1.0, extent=(0.0, 2.0)))
    assert 0.05 < result.mass_left[0] < 0.95 and abs(result.mass_error[0]) < 1e-13
    assert result.status[0] == Status.LEFT_CHUTE and result.reason[0] == Reason.PART_OF_MASS_LEFT
    lock = solve(MemberParameters.from_eps([0.8], domain_length=4.0), numerics(Boundaries(left="open")),
                 device="cpu")
    assert lock.mass_left[0] < 1e-3 and abs(lock.mass_error[0]) < 1e-13


# --------------------------------------------------------------------------- every shape, the same bits


@pytest.mark.parametrize("boundaries, initial", [
    (PERIODIC, disturbed_flow()),
    (Boundaries(left="inflow", inflow_until=0.8, **INFLOW), None),
    (Boundaries(left="open", right="wall"), None),
], ids=["periodic", "inflow", "open-wall"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_every_kernel_shape_gives_the_same_bits(boundaries, initial, precision):
    members = MemberParameters([0.3, 0.5], [0.5, 0.5], 3.0, 3.0)
    results = [solve(members, numerics(boundaries, kernel_shape=shape, precision=precision),
                     device="cpu", initial=initial, snapshot_times=[0.5, 1.5])
               for shape in SHAPES]
    assert np.all(results[0].steps > 20)
    for other in results[1:]:
        assert_same_results(results[0], other)
        np.testing.assert_array_equal(results[0].snapshots.h, other.snapshots.h)


# --------------------------------------------------------------------------- the API, the TOML table, bad input


def test_run_slump_takes_boundaries():
    run = run_slump(eps=[0.8], cells_per_lock=10, initial=UniformLayer(depth=0.5, velocity=0.3),
                    boundaries=PERIODIC)
    assert run.result.mass_left[0] == 0 and abs(run.result.mass_error[0]) < 1e-13


def test_ensemble_numerics_take_a_boundaries_table():
    from slumpwarp.ensemble.spec import parse_spec
    text = """name = "b"\nseed = 1\nbatch_size = 2\n
[numerics]
cells_per_lock = 10
boundaries = { left = "inflow", inflow_depth = 0.2, inflow_velocity = 1.0, inflow_until = 2.0 }
[[case]]
material = "ballotini-100"
members = 2
slope_deg = 20
lock_length = 0.1
lock_height = 0.05
"""
    spec = parse_spec(text)
    assert spec.boundaries == Boundaries(left="inflow", inflow_until=2.0, **INFLOW)
    with pytest.raises(ParameterError, match=r"numerics\.boundaries\.right = 'exit' is unknown"):
        parse_spec(text.replace('left = "inflow"', 'right = "exit"'))
    with pytest.raises(ParameterError, match=r"unknown key numerics\.boundaries\.'top'"):
        parse_spec(text.replace('left = "inflow"', 'top = "wall"'))


@pytest.mark.parametrize("kwargs, match", [
    (dict(left="periodic"), r"boundaries\.left = 'periodic' needs boundaries\.right = 'periodic'"),
    (dict(right="periodic"), r"boundaries\.right = 'periodic' needs boundaries\.left = 'periodic'"),
    (dict(left="inflow", inflow_depth=-0.1), r"boundaries\.inflow_depth = -0\.1 is outside .*\[0, inf\)"),
    (dict(left="inflow", inflow_velocity=-1.0), r"boundaries\.inflow_velocity = -1 is outside"),
    (dict(left="inflow", inflow_until=-1.0), r"boundaries\.inflow_until = -1 is outside"),
    (dict(left="inflow", inflow_until=math.inf), r"boundaries\.inflow_until = inf is outside.*leave it out"),
    (dict(inflow_until=2.0), r"inflow_until apply only with boundaries\.left = 'inflow'"),
    (dict(left="door"), r"boundaries\.left = 'door' is unknown; allowed: wall, open, periodic, inflow"),
    (dict(right="inflow"), r"boundaries\.right = 'inflow' is unknown; allowed: open, wall, periodic"),
    (dict(inflow_depth=0.3), r"apply only with boundaries\.left = 'inflow'"),
])
def test_bad_boundaries_name_the_parameter(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Boundaries(**kwargs)


@pytest.mark.parametrize("left", ["open", "periodic", "inflow"])
def test_axisymmetric_axis_is_a_wall(left):
    b = Boundaries(left=left, right="periodic" if left == "periodic" else "open")
    with pytest.raises(ParameterError, match=rf"boundaries\.left = '{left}' is not allowed with "
                                             r"geometry = 'axisymmetric'.*allowed: wall"):
        Numerics(geometry="axisymmetric", boundaries=b)
    Numerics(geometry="axisymmetric", boundaries=Boundaries(right="wall"))  # a ring wall at r = R


def test_boundaries_table_and_description():
    b = from_table({"left": "inflow", "inflow_depth": 0.2, "inflow_velocity": 1, "inflow_until": 3})
    assert b.inflow_discharge == pytest.approx(0.2) and b.inflow_on(2.9) and not b.inflow_on(3.0)
    assert b.describe() == "left=inflow right=open inflow_depth=0.2 inflow_velocity=1 inflow_until=3"
    assert Boundaries().describe() == "left=wall right=open"
    never = Boundaries(left="inflow", **INFLOW)
    assert never.inflow_until is None and never.inflow_end == math.inf and never.inflow_on(1e9)
    assert never.describe() == "left=inflow right=open inflow_depth=0.2 inflow_velocity=1"
    with pytest.raises(ParameterError, match=r"boundaries must be a table"):
        from_table("periodic")


def test_cli_boundary_options(capsys):
    import json

    from slumpwarp.cli.main import main

    def solve_json(*argv):
        code = main(["solve", "--eps", "0.9", *argv, "--device", "cpu", "--cells-per-lock", "10",
                     "--json", "--no-deposit"])
        out = capsys.readouterr()
        return code, (json.loads(out.out)["members"][0] if code == 0 else out.err)

    code, rec = solve_json("--left", "inflow", "--inflow-depth", "0.2", "--inflow-velocity", "1",
                           "--inflow-until", "1.5")
    assert code == 0 and abs(rec["mass_error"]) < 1e-13
    assert rec["boundaries"] == "left=inflow right=open inflow_depth=0.2 inflow_velocity=1 inflow_until=1.5"
    code, rec = solve_json("--initial", "uniform_layer", "--initial-depth", "0.4", "--initial-velocity",
                           "0.5", "--left", "periodic", "--right", "periodic")
    assert code == 0 and rec["mass_left"] == 0 and rec["status"] == "arrested"
    code, err = solve_json("--left", "periodic")
    assert code == 2 and "--left = 'periodic' needs --right = 'periodic'" in err
    code, err = solve_json("--inflow-depth", "0.2")
    assert code == 2 and "--inflow-depth applies only with --left inflow" in err
    code, err = solve_json("--left", "inflow", "--inflow-depth", "0.2")
    assert code == 2 and "--left inflow needs --inflow-depth H and --inflow-velocity U" in err


PERIODIC_ENSEMBLE = """name = "periodic"
seed = 3
batch_size = 4

[numerics]
cells_per_lock = 10
boundaries = { left = "periodic", right = "periodic" }

[[case]]
name = "flowing layer"
material = "ballotini-100"
members = 3
slope_deg = 12.0
lock_length = 0.1
lock_height = 0.05
chute_length = 0.5
initial = { kind = "uniform_layer", depth = 0.5, velocity = 0.5, disturbance = { position = 2.0, width = 0.5, amplitude = 0.1 } }
"""


def test_ensemble_run_on_a_periodic_chute(tmp_path):
    from slumpwarp.analysis import statistics
    from slumpwarp.ensemble.runner import run_ensemble
    from slumpwarp.ensemble.storage import open_results

    path = tmp_path / "p.zarr"
    run_ensemble(PERIODIC_ENSEMBLE, path, device="cpu", workers=0, progress="none")
    ds = open_results(path)
    assert ds.attrs["boundaries"] == "left=periodic right=periodic"
    assert np.all(np.abs(ds["mass_error"].values) < 1e-12) and np.all(ds["mass_left"].values == 0)
    assert np.all(ds["status"].values == Status.ARRESTED)  # 12 deg, below ballotini's delta
    summary = statistics.summarize(ds)
    assert "not the paper's chute" in summary.theory_note and "left=periodic" in summary.theory_note
