"""The viscosity closure (issue 29 item 2): d/dx (nu h^(3/2) du/dx), integrated implicitly with
the friction (kernels/viscosity.py; docs/numerics.md, "Viscosity").

The viscous step alone (kernel level) against a NumPy oracle of the same implicit problem and
against the exact decay of a sinusoidal velocity (order in time and space); the solver with it:
nu = 0 is today's solver bit for bit, dt does not shrink with nu, mass and momentum, rest, the
kernel shapes, both precisions, the linear damping of acoustic waves; the closure's forms and
their refusals."""

from typing import Any

import numpy as np
import pytest
import warp as wp

from slumpwarp import Numerics
from slumpwarp.core import kernels
from slumpwarp.core.boundaries import Boundaries
from slumpwarp.core.errors import ParameterError
from slumpwarp.core.initial_states import Disturbance, UniformLayer
from slumpwarp.core.parameters import MemberParameters
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import SlumpSolver, solve
from slumpwarp.core.status import Status
from slumpwarp.core.viscosity import (gray_edwards_viscosity, gray_edwards_viscosity_si,
                                      viscosity_scale)

PERIODIC = Boundaries(left="periodic", right="periodic")
ROW_DEPTH, ROW_DRIVEN, ROW_THRESHOLD = 0, 1, 2


# --------------------------------------------------------------------------- the step alone


@wp.kernel
def _viscous_steps(members: kernels.Members, c: kernels.StepConstants, n_solve: int, dt: Any,
                   n_steps: int, iterations: wp.array(dtype=wp.int32)):
    """n_steps viscous steps of member m at fixed depths, each step's momentum the next one's p."""
    m = wp.tid()
    n = members.n_cells[m]
    h_dry = type(dt)(c.h_dry)
    k = int(0)
    while k < n_steps:
        iterations[m] = kernels.viscous_update(members, c, m, n_solve, n, dt, wp.float64(0.0))
        i = int(0)
        while i < n_solve:
            h_new, q_new = kernels.viscous_cell_result(members, m, i, h_dry)
            members.viscous_work[m, 1, i] = wp.float64(q_new)
            i = i + 1
        k = k + 1


for _dtype in (wp.float32, wp.float64):
    wp.overload(_viscous_steps, {"members": kernels.Members, "c": kernels.StepConstants,
                                 "n_solve": int, "dt": _dtype, "n_steps": int,
                                 "iterations": wp.array(dtype=wp.int32)})


def viscous_steps(h, p, T, nu, dx, dt, n_steps=1, boundaries=PERIODIC, precision="float64"):
    """Rows h*, p, T (one member, or (member, cell)) through n_steps viscous steps (the kernels'
    viscous_update and viscous_cell_result): (momentum h* u, active-set iterations of the last)."""
    h, p, T = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (h, p, T))
    n_members, n_cells = h.shape
    members = MemberParameters(np.zeros(n_members), np.zeros(n_members), n_cells * dx, 1e9)
    solver = SlumpSolver(members, Numerics(cells_per_lock=int(round(1 / dx)), boundaries=boundaries,
                                           precision=precision), "cpu",
                         initial_depth=np.ones((n_members, n_cells)),
                         closure=ClosureParameters(viscosity=np.broadcast_to(nu, (n_members,))))
    work = solver.member_state.viscous_work.numpy()
    work[:, ROW_DEPTH], work[:, ROW_DRIVEN], work[:, ROW_THRESHOLD] = h, p, T
    solver.member_state.viscous_work.assign(work)
    iterations = wp.zeros(n_members, dtype=wp.int32, device="cpu")
    wp.launch(_viscous_steps, dim=n_members,
              inputs=[solver.member_state, solver.constants, n_cells,
                      (wp.float32 if precision == "float32" else wp.float64)(dt), n_steps, iterations],
              device="cpu")
    return solver.member_state.viscous_work.numpy()[:, ROW_DRIVEN], iterations.numpy()


GAMMA = 1 - 1 / np.sqrt(2)  # kernels.viscosity.SDIRK_GAMMA


def oracle_operator(h, nu, left, right, h_in=0.0, u_in=0.0, h_dry=1e-10):
    """The viscous operator's pieces: (wet cells, D[i] of the face between cells i - 1 and i
    (D[0] = D[n] the periodic face), the boundaries' diagonal terms, their right-hand side
    terms)."""
    n = h.size
    wet = h > h_dry
    D = np.zeros(n + 1)
    harmonic = lambda a, b: 2 * a * b / (a + b)  # noqa: E731
    with np.errstate(invalid="ignore", divide="ignore"):
        D[1:n] = np.where(wet[:-1] & wet[1:], nu * harmonic(h[:-1], h[1:]) ** 1.5, 0.0)
    if left == "periodic" and wet[0] and wet[-1]:
        D[0] = D[n] = nu * harmonic(h[-1], h[0]) ** 1.5
    diag, rhs = np.zeros(n), np.zeros(n)
    if left == "wall" and wet[0]:
        diag[0] = 2 * nu * h[0] ** 1.5
    if left == "inflow" and wet[0]:
        diag[0] = nu * harmonic(h_in, h[0]) ** 1.5
        rhs[0] = diag[0] * u_in
    if right == "wall" and wet[-1]:
        diag[-1] = 2 * nu * h[-1] ** 1.5
    return wet, D, diag, rhs


def oracle_stage(h, p, T, r, wet, D, diag, rhs, tol=1e-17):
    """One implicit stage by another method: coordinate descent on its convex energy
    sum(h u^2 / 2 - p u + T |u|) + r / 2 sum D (du)^2, each cell in turn
    u_i = soft(p_i + r sum D u_j, T_i) / (h_i + r sum D) (r = the stage's dt / dx^2), until
    nothing moves; returns u (0 in dry cells)."""
    n = h.size
    u = np.zeros(n)
    for _ in range(400000):
        change = 0.0
        for i in range(n):
            if not wet[i]:
                continue
            g = p[i] + r * (D[i] * u[(i - 1) % n] + D[i + 1] * u[(i + 1) % n] + rhs[i])
            new = np.sign(g) * max(abs(g) - T[i], 0.0) / (h[i] + r * (D[i] + D[i + 1] + diag[i]))
            change = max(change, abs(new - u[i]))
            u[i] = new
        if change < tol:
            break
    return u


def oracle(h, p, T, nu, dx, dt, left, right, h_in=0.0, u_in=0.0, h_dry=1e-10, tol=1e-17):
    """The same two-stage step (kernels.viscosity: SDIRK2) by another method: stage one
    (oracle_stage with gamma dt, drive p), the explicit impulse (1 - gamma) dt / dx^2 of its
    velocity U (D (U_{i+1} - U_i) - D (U_i - U_{i-1}), the boundaries' rhs - diag U), stage two
    (gamma dt, the drive with it); returns h u (0 in dry cells)."""
    wet, D, diag, rhs = oracle_operator(h, nu, left, right, h_in, u_in, h_dry)
    r = dt / dx ** 2
    u1 = oracle_stage(h, p, T, GAMMA * r, wet, D, diag, rhs, tol)
    flux = D[1:-1] * np.diff(u1)  # the inner faces
    impulse = np.concatenate([flux, [0.0]]) - np.concatenate([[0.0], flux]) + rhs - diag * u1
    if left == "periodic":
        impulse[0] += D[0] * (u1[-1] - u1[0])
        impulse[-1] += D[0] * (u1[0] - u1[-1])
    u2 = oracle_stage(h, p + (1 - GAMMA) * r * impulse, T, GAMMA * r, wet, D, diag, rhs, tol)
    return np.where(wet, h * u2, 0.0)


BOUNDARY_CASES = {
    "periodic": (PERIODIC, "periodic", "periodic"),
    "wall_open": (Boundaries(), "wall", "open"),
    "open_wall": (Boundaries(left="open", right="wall"), "open", "wall"),
    "inflow": (Boundaries(left="inflow", inflow_depth=0.3, inflow_velocity=0.7), "inflow", "open"),
}


@pytest.mark.parametrize("case", sorted(BOUNDARY_CASES))
def test_the_viscous_step_solves_the_implicit_viscous_and_friction_problem(case):
    """Random depths over three decades with dry cells, driven momenta of either sign, friction
    bounds (none in some members), steps dt nu / dx^2 from 1e-3 to 1e2: the kernels' active-set
    solve equals the oracle, and the cells it holds at rest are exactly the oracle's (q = 0
    exactly), within a few iterations."""
    boundaries, left, right = BOUNDARY_CASES[case]
    rng = np.random.default_rng(7)
    n, dx = 32, 1 / 32
    for trial in range(6):
        h = 10 ** rng.uniform(-3, 0, n)
        h[rng.integers(0, n, 2)] = 0.0
        p = rng.normal(0, 1, n) * h * rng.choice([0.01, 0.1, 1.0])
        T = rng.uniform(0, 0.1, n) * h * (trial % 3 != 0)
        nu, dt = 10 ** rng.uniform(-2, 1), 10 ** rng.uniform(-3, -1)
        q, iterations = viscous_steps(h, p, T, nu, dx, dt, boundaries=boundaries)
        ref = oracle(h, p, T, nu, dx, dt, left, right, h_in=0.3, u_in=0.7)
        np.testing.assert_allclose(q[0], ref, rtol=0, atol=1e-11 * np.abs(ref).max())
        np.testing.assert_array_equal(q[0] == 0.0, ref == 0.0)
        assert iterations[0] <= 20  # 0: nothing free, nothing dragged (13 at most in 240 such draws)


def test_the_viscous_step_conserves_momentum_except_at_a_wall():
    """Without friction the viscous fluxes cancel between neighbours: sum h u = sum p to
    round-off on a periodic chute and with an open end; a wall takes momentum out (its
    viscous stress on the wall cell)."""
    rng = np.random.default_rng(2)
    n, dx = 40, 1 / 20
    h = 10 ** rng.uniform(-1, 0, n)
    p = h * (0.5 + rng.normal(0, 0.2, n))
    for boundaries, conserved in ((PERIODIC, True), (Boundaries(left="open", right="open"), True),
                                  (Boundaries(), False)):
        q, _ = viscous_steps(h, p, np.zeros(n), 0.5, dx, 0.05, n_steps=5, boundaries=boundaries)
        change = abs(q.sum() - p.sum()) / p.sum()
        assert (change < 1e-14) if conserved else (change > 1e-3), (boundaries, change)


def test_a_layer_held_by_friction_stays_exactly_at_rest_and_costs_no_solve():
    """Every cell within its friction bound and none moving: no cell is free, nothing is solved
    (0 iterations) and every momentum is exactly 0, also with one cell beyond its bound by
    round-off only (kernels.viscosity.ROUND_OFF_MARGIN); with one cell well beyond it the
    viscous stress drags its neighbours only as far as their friction lets it (the oracle's
    cells at rest, exactly)."""
    n = 30
    h = np.linspace(1.0, 0.1, n)
    T = 0.01 * h
    p = 0.999 * T * np.sign(np.sin(np.arange(n)))
    q, iterations = viscous_steps(h, p, T, 5.0, 1 / 20, 0.05, boundaries=Boundaries())
    assert iterations[0] == 0 and np.all(q == 0.0)
    p_marginal = p.copy()
    p_marginal[10] = T[10] * (1 + 4 * np.finfo(float).eps)  # beyond the bound by round-off only
    q, iterations = viscous_steps(h, p_marginal, T, 5.0, 1 / 20, 0.05, boundaries=Boundaries())
    assert iterations[0] == 0 and np.all(q == 0.0)
    p[10] = 3 * T[10]
    q, _ = viscous_steps(h, p, T, 5.0, 1 / 20, 0.05, boundaries=Boundaries())
    ref = oracle(h, p, T, 5.0, 1 / 20, 0.05, "wall", "open")
    np.testing.assert_array_equal(q[0] == 0.0, ref == 0.0)
    np.testing.assert_allclose(q[0], ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    assert np.all(q[0] >= 0.0) and 0 < np.count_nonzero(q[0]) < n
    # this step is stiff (nu dt / dx^2 = 100): the second stage's explicit part (1 - gamma) dt
    # V(U) of stage one's drag takes back more than stage one gave, and the driven cell itself
    # ends at rest while the neighbours it dragged move (SDIRK2 is not monotone at z >> 1, as no
    # second-order step can be: Bolley & Crouzeix 1978); backward Euler moved cell 10
    assert q[0, 10] == 0.0 and np.count_nonzero(q[0, 7:12]) == 4


def _sine_decay(n, steps, t_end=0.5, nu=0.05, depth=0.64, precision="float64"):
    """u = sin(2 pi x) on a periodic unit chute of uniform depth through the viscous steps alone
    (no friction): (cell centres, u, dx)."""
    dx = 1 / n
    x = (np.arange(n) + 0.5) * dx
    h = np.full(n, depth)
    q, _ = viscous_steps(h, h * np.sin(2 * np.pi * x), np.zeros(n), nu, dx, t_end / steps,
                         n_steps=steps, precision=precision)
    return x, q[0] / depth, dx


def test_viscous_decay_is_second_order_in_time():
    """The two-stage SDIRK: against the semi-discrete exact decay exp(-nu h^(1/2) lambda_dx t) of
    the grid's sine mode (lambda_dx = 4 sin^2(k dx / 2) / dx^2), order 2 in dt (1.9-2.1; the
    backward Euler step before it: order 0.98)."""
    nu, depth, t_end, k = 0.05, 0.64, 0.5, 2 * np.pi
    steps = np.array([8, 16, 32, 64])
    errors = []
    for s in steps:
        x, u, dx = _sine_decay(64, int(s))
        rate = nu * np.sqrt(depth) * 4 / dx ** 2 * np.sin(k * dx / 2) ** 2
        errors.append(np.abs(u - np.sin(k * x) * np.exp(-rate * t_end)).max())
    order = np.polyfit(np.log(t_end / steps), np.log(errors), 1)[0]
    assert 1.9 <= order <= 2.1, (order, errors)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_stiff_modes_are_damped_in_one_step(precision):
    """L-stability: the grid's shortest mode (u = (-1)^i, periodic, uniform depth) through one
    step is multiplied by R(z) = (1 - (1 - 2 gamma) z) / (1 + gamma z)^2, z = 4 nu h^(1/2) dt /
    dx^2 (-0.21 < R <= 1 at every z, R -> 0 as z grows: Crank-Nicolson's (1 - z/2) / (1 + z/2)
    would keep it near -1), to round-off."""
    n, dx, nu, depth = 32, 1 / 32, 1.0, 0.64
    h = np.full(n, depth)
    u0 = (-1.0) ** np.arange(n)
    for dt in (1e-5, 1e-3, 1e-2, 1e-1, 10.0):
        z = 4 * nu * np.sqrt(depth) * dt / dx ** 2
        expected = (1 - (1 - 2 * GAMMA) * z) / (1 + GAMMA * z) ** 2
        q, _ = viscous_steps(h, h * u0, np.zeros(n), nu, dx, dt, precision=precision)
        factor = q[0] / (depth * u0)
        tolerance = 1e-12 if precision == "float64" else 1e-5
        np.testing.assert_allclose(factor, expected, rtol=0, atol=tolerance)
        assert -0.21 < expected < 1 and (z < 1e4 or abs(expected) < 1e-3)


def test_viscous_decay_is_second_order_in_space():
    """Against the continuum's exp(-nu h^(1/2) k^2 t) (nu h^(3/2) k^2 t / h) with dt = dx^2 / 2,
    so that the first-order time error is O(dx^2) too: order 2 in dx (both precisions run;
    float32 to its round-off)."""
    nu, depth, t_end, k = 0.05, 0.64, 0.5, 2 * np.pi
    cells = np.array([16, 32, 64, 128])
    errors = []
    for n in cells:
        x, u, dx = _sine_decay(int(n), int(round(2 * t_end * n ** 2)))
        errors.append(np.abs(u - np.sin(k * x) * np.exp(-nu * np.sqrt(depth) * k ** 2 * t_end)).max())
    order = np.polyfit(np.log(1 / cells), np.log(errors), 1)[0]
    assert 1.9 <= order <= 2.1, (order, errors)
    x, u, _ = _sine_decay(32, 2048, precision="float32")
    assert np.abs(u - np.sin(k * x) * np.exp(-nu * np.sqrt(depth) * k ** 2 * t_end)).max() < 1.5 * errors[1]


# --------------------------------------------------------------------------- the solver with it


def _layer_solve(nu, shape="member", precision="float64", t_end=2.0, boundaries=PERIODIC):
    members = MemberParameters([0.0], [0.0], [4.0], [t_end])
    return solve(members, Numerics(cells_per_lock=32, boundaries=boundaries, kernel_shape=shape,
                                   precision=precision), "cpu",
                 initial=UniformLayer(depth=0.5, velocity=0.3, disturbance=Disturbance(1.0, 0.2, 0.1)),
                 closure=ClosureParameters(viscosity=nu), snapshot_times=[0.0, 1.0, t_end])


@pytest.mark.parametrize("shape", ["member", "cell", "cell_split"])
def test_zero_viscosity_is_the_inviscid_solver_bit_for_bit(shape, precision):
    """nu = 0 in every member: no viscous rows, no viscous launch, the same bits as a solve
    without the closure (a lock on a slope with a static threshold, and a periodic layer)."""
    members = MemberParameters.from_eps([0.5, 0.8])
    numerics = Numerics(cells_per_lock=16, kernel_shape=shape, precision=precision)
    kw = dict(rheology=Rheology(law="static_dynamic"), snapshot_times=[0.5, 1.0])
    plain = solve(members, numerics, "cpu", closure=ClosureParameters(static_increment=0.05), **kw)
    zero = solve(members, numerics, "cpu", closure=ClosureParameters(static_increment=0.05,
                                                                     viscosity=0.0), **kw)
    for name in ("h_inf", "runout", "t_stop", "t_wall_arrest", "steps"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(plain, name))
    np.testing.assert_array_equal(zero.deposit, plain.deposit)
    np.testing.assert_array_equal(zero.snapshots.h, plain.snapshots.h)
    layer = _layer_solve(0.0, shape, precision)
    members = MemberParameters([0.0], [0.0], [4.0], [2.0])
    inviscid = solve(members, Numerics(cells_per_lock=32, boundaries=PERIODIC, kernel_shape=shape,
                                       precision=precision), "cpu",
                     initial=UniformLayer(depth=0.5, velocity=0.3, disturbance=Disturbance(1.0, 0.2, 0.1)),
                     snapshot_times=[0.0, 1.0, 2.0])
    np.testing.assert_array_equal(layer.snapshots.h, inviscid.snapshots.h)
    np.testing.assert_array_equal(layer.snapshots.u, inviscid.snapshots.u)


def test_the_time_step_does_not_shrink_with_viscosity():
    """dt stays the hyperbolic CFL step: the steps to t = 2 of a periodic layer are the same
    within 5% for nu = 0 and nu = 100 (an explicit step would need dt <= dx^2 / (2 nu h^(1/2)),
    1000 times fewer), and mass is conserved to round-off."""
    steps = {nu: _layer_solve(nu) for nu in (0.0, 0.01, 1.0, 100.0)}
    base = steps[0.0].steps[0]
    for nu, r in steps.items():
        assert abs(r.steps[0] - base) <= 0.05 * base, (nu, r.steps, base)
        assert abs(r.mass_error[0]) < 1e-14
    # and the velocity is the more uniform the larger nu
    spread = [np.ptp(r.snapshots.u[0, -1]) for r in steps.values()]
    assert spread == sorted(spread, reverse=True)


@pytest.mark.parametrize("nu", [0.0, 0.3])
def test_momentum_of_a_frictionless_periodic_layer_is_conserved(nu):
    r = _layer_solve(nu)
    h, u = r.snapshots.h[0], r.snapshots.u[0]
    momentum = (h * u).sum(axis=1)
    np.testing.assert_allclose(momentum, momentum[0], rtol=1e-13)


@pytest.mark.parametrize("boundaries", [PERIODIC, Boundaries(),
                                        Boundaries(left="inflow", inflow_depth=0.3, inflow_velocity=0.8,
                                                   inflow_until=1.0)],
                         ids=["periodic", "wall_open", "inflow"])
def test_kernel_shapes_agree_exactly_with_viscosity(boundaries, precision):
    """The member shape's viscous step (in its thread) and the cell shapes' viscous_step_kernel
    give the same bits; a lock slump with a viscosity per member (0 in one) too."""
    out = [_layer_solve(np.float64(0.2), s, precision, t_end=1.5, boundaries=boundaries)
           for s in ("member", "cell", "cell_split")]
    for r in out[1:]:
        np.testing.assert_array_equal(r.snapshots.h, out[0].snapshots.h)
        np.testing.assert_array_equal(r.snapshots.u, out[0].snapshots.u)
        np.testing.assert_array_equal(r.steps, out[0].steps)
    members = MemberParameters.from_eps([0.5, 0.8, 0.8])
    closure = ClosureParameters(viscosity=[0.05, 0.0, 0.05])
    slumps = [solve(members, Numerics(cells_per_lock=16, kernel_shape=s, precision=precision), "cpu",
                    closure=closure) for s in ("member", "cell", "cell_split")]
    for r in slumps[1:]:
        np.testing.assert_array_equal(r.deposit, slumps[0].deposit)
        np.testing.assert_array_equal(r.t_stop, slumps[0].t_stop)
    assert np.all(slumps[0].status == Status.ARRESTED)
    inviscid = solve(members, Numerics(cells_per_lock=16, precision=precision), "cpu")
    np.testing.assert_array_equal(slumps[0].deposit[1], inviscid.deposit[1])  # its nu = 0
    assert not np.array_equal(slumps[0].deposit[2], inviscid.deposit[2])


def test_a_deposit_at_rest_stays_bitwise_at_rest_with_viscosity(precision):
    """A linear deposit 10% inside the friction bound holds in its first step (t_stop = 0), and
    the deposit a viscous slump arrests in -- marginal, its slope at the friction slope --
    restarted as a resting deposit with the same nu stays exactly as it is: friction acts
    with the viscous impulse, so cells at rest stay at rest to the bit."""
    n = 40
    x = (np.arange(5 * n) + 0.5) / n
    h0 = np.maximum(0.9 * 0.2 * (2.5 - x), 0.0)
    wedge = solve(MemberParameters(0.3, 0.5, 5.0, 50.0), Numerics(cells_per_lock=n, precision=precision),
                  "cpu", initial_depth=h0, closure=ClosureParameters(viscosity=0.5))
    dtype = np.float32 if precision == "float32" else np.float64
    assert np.array_equal(wedge.deposit[0], h0.astype(dtype).astype(np.float64))
    assert wedge.status[0] == Status.ARRESTED and wedge.t_stop[0] == 0.0
    members = MemberParameters.from_eps([0.5, 0.8])
    numerics = Numerics(cells_per_lock=20, precision=precision)
    closure = ClosureParameters(viscosity=0.05)
    slump = SlumpSolver(members, numerics, "cpu", closure=closure)
    first = slump.run()
    assert np.all(first.status == Status.ARRESTED) and np.all(slump.q.numpy() == 0.0)
    deposit = slump.h.numpy()
    again = SlumpSolver(members, numerics, "cpu", closure=closure, initial_depth=deposit,
                        initial_deposit=True)
    r = again.run()
    assert np.all(r.status == Status.ARRESTED) and np.all(r.t_stop == 0.0) and np.all(r.steps == 1)
    np.testing.assert_array_equal(again.h.numpy(), deposit)
    assert np.all(again.q.numpy() == 0.0)


def test_members_on_a_rough_bed_end_exactly_at_rest_with_viscosity():
    """tests/test_rest.py's rough bed (350 um ballotini on 18 deg, delta ~ N(19, 0.5) deg, a bed
    field of sigma 0.5 deg, 10 cells per lock) with nu = 0.05: every member stops with q = 0 in
    every cell, none by the no_mass_moving diagnostic or the time limit, in fewer steps than
    inviscid. (Before the harmonic face depth, thin films on patches weaker than the slope,
    held by their deep neighbours' viscous stress, crept for ever at u ~ 1e-4 (6 of 12 members
    at the limit with nu = 0.01); before the round-off margin, cells beyond their bound by an
    ulp crept at q ~ 1e-19 (1 at the limit, 2 no_mass_moving with nu = 0.05).) The cost is
    about the inviscid one: a creep takes the members to their time limit, tens of times the
    steps. (Before the inviscid static friction margin the viscous members took fewer steps than
    the inviscid ones; with it the inviscid rough bed ends sooner: 18,000 against 18,070.) With
    the second-order viscous step 22,882: members 0 and 5 end at t 352 and 475 instead of 52 and
    165, each held by one thin-film cell driven at its friction to round-off whose velocity the
    drag of its resting neighbours takes down by 1.2% a step, from 1e-6 to the round-off margin
    (about 2,500 steps); the other ten take the steps they took with backward Euler, to 7%."""
    import sys
    from pathlib import Path

    from slumpwarp.core.status import Reason
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import rough_bed_rest
    cases = rough_bed_rest.cases(12)
    members = rough_bed_rest.members_of(cases, 3.0)
    numerics = Numerics(cells_per_lock=10)
    bed = rough_bed_rest.bed_for(cases, 0.5)
    solver = SlumpSolver(members, numerics, "cpu", bed=bed, closure=ClosureParameters(viscosity=0.05))
    r = solver.run()
    inviscid = SlumpSolver(members, numerics, "cpu", bed=bed).run()
    assert np.all(solver.q.numpy() == 0.0)
    assert set(r.status.tolist()) <= {Status.ARRESTED, Status.LEFT_CHUTE}
    assert set(r.reason.tolist()) <= {Reason.NONE, Reason.PART_OF_MASS_LEFT}
    assert r.steps.sum() < 1.3 * inviscid.steps.sum()


def test_viscosity_damps_acoustic_waves_at_the_linear_rate():
    """A periodic layer h = 1, u = a sin(k x), frictionless: each acoustic mode decays at
    nu k^2 / 2, u's amplitude as exp(-alpha t) (cos(omega t) - alpha / omega sin(omega t)),
    alpha = nu h^(1/2) k^2 / 2, omega = (h k^2 - alpha^2)^(1/2). The whole scheme (hyperbolic
    step, then the viscous one) converges to it; at t = 1 (nu = 0.1, exact 0.14632) 6.3e-4,
    4.5e-5, 3.2e-5 at 32, 64, 128 cells per wavelength, and the time step no longer matters:
    halving the CFL number moves the 128-cell amplitude by 1.6e-6 (the backward-Euler step
    before SDIRK2: 6.8e-3, 3.8e-3, 1.9e-3, first order, and halving the CFL halved them)."""
    nu, a, k, t = 0.1, 1e-4, 2 * np.pi, 1.0
    alpha = nu * k ** 2 / 2
    omega = np.sqrt(k ** 2 - alpha ** 2)
    exact = np.exp(-alpha * t) * (np.cos(omega * t) - alpha / omega * np.sin(omega * t))

    def amplitude(n, cfl=Numerics().cfl):
        dx = 1 / n
        x = (np.arange(n) + 0.5) * dx
        u0 = a * (np.cos(k * (x - dx / 2)) - np.cos(k * (x + dx / 2))) / (k * dx)  # cell averages
        r = solve(MemberParameters([0.0], [0.0], [1.0], [t]),
                  Numerics(cells_per_lock=n, boundaries=PERIODIC, cfl=cfl), "cpu",
                  initial_depth=np.ones(n), initial_discharge=u0, snapshot_times=[t],
                  closure=ClosureParameters(viscosity=nu))
        return 2 * np.sum(r.snapshots.u[0, -1] * np.sin(k * x)) / n / (a * np.sinc(dx))

    errors = [abs(amplitude(n) - exact) for n in (32, 64, 128)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] < 5e-3 * exact and max(errors[1:]) < 1e-3 * exact, errors
    assert abs(amplitude(128, cfl=Numerics().cfl / 2) - exact - errors[2]) < 5e-5 * exact


# --------------------------------------------------------------------------- the closure's forms


def test_gray_edwards_viscosity_is_their_formula_in_lock_units():
    """nu = (2/9) (L g^(1/2) / beta) (sin z / cos^(1/2) z) (tan z2 - tan z) / (tan z - tan z1);
    in lock units nu / (x0 (K g cos z)^(1/2)) = (2/9) (L / x0) tan z / (beta K^(1/2)) x the same
    ratio."""
    g, z, z1, z2, beta, L = 9.81, 21.0, 20.0, 32.0, 0.136, 3.5e-4
    t, t1, t2 = np.tan(np.radians([z, z1, z2]))
    si = 2 / 9 * L * np.sqrt(g) / beta * np.sin(np.radians(z)) / np.sqrt(np.cos(np.radians(z))) * (t2 - t) / (t - t1)
    np.testing.assert_allclose(gray_edwards_viscosity_si(z, z1, z2, beta, L), si, rtol=1e-14)
    x0, K = 0.1, 0.8
    lock = gray_edwards_viscosity(x0, K, z, z1, z2, beta, L)
    np.testing.assert_allclose(lock, si * viscosity_scale(x0, K, z), rtol=1e-14)
    np.testing.assert_allclose(lock, 2 / 9 * (L / x0) * t / (beta * np.sqrt(K)) * (t2 - t) / (t - t1), rtol=1e-13)
    assert gray_edwards_viscosity(x0, K, z2, z1, z2, beta, L) == 0.0  # zero at zeta_2


def test_bad_viscosity_is_refused_naming_the_parameter_and_range():
    with pytest.raises(ParameterError, match=r"viscosity = -0.1 is outside the allowed range \[0, inf\)"):
        ClosureParameters(viscosity=-0.1)
    with pytest.raises(ParameterError, match=r"viscosity = nan is outside"):
        ClosureParameters(viscosity=[0.1, np.nan])
    # Hogg's 18 deg below delta_1 = 19 deg: nu < 0, refused (not clipped)
    with pytest.raises(ParameterError, match=r"delta_1 < slope_deg <= delta_2.*slope_deg = 18, delta_1 = 19"):
        gray_edwards_viscosity(0.1, 1.0, 18.0, 19.0, 31.0, 0.136, 3.5e-4)
    with pytest.raises(ParameterError, match=r"allowed slope range \(19, 31\]"):
        gray_edwards_viscosity_si(32.0, 19.0, 31.0, 0.136, 3.5e-4)
    with pytest.raises(ParameterError, match=r"geometry = 'axisymmetric'"):
        SlumpSolver(MemberParameters.from_aspect_parameter([2.0]),
                    Numerics(cells_per_lock=8, geometry="axisymmetric"), "cpu",
                    closure=ClosureParameters(viscosity=0.1))


# --------------------------------------------------------------------------- file, command line, API

VISCOUS_ENSEMBLE = """
name = "viscous"
seed = 5
batch_size = 4

[numerics]
cells_per_lock = 10
precision = "float64"

[[variant]]
name = "inviscid"

[[variant]]
name = "constant"
viscosity = "constant"
viscosity_nu = 0.005

[[variant]]
name = "gray_edwards"
law = "pouliquen"
viscosity = "gray_edwards"
delta_1_deg = -2.0

[defaults]
material = "ballotini-100"
members = 2
chute_length = 1.0
lock_length = 0.1
lock_height = 0.05

[[case]]
name = "20deg"
slope_deg = 20.0
"""


def _stored_inputs(root):
    from slumpwarp.ensemble import storage
    return {n: root[n][:] for n in storage.input_names(root)}


def test_an_ensemble_variant_takes_a_viscosity_and_its_members_equal_solve(tmp_path):
    """[[variant]] viscosity = "constant" (viscosity_nu in m^(3/2)/s, scaled per member) and
    "gray_edwards" (from the member's slope and its pouliquen law's delta_1, delta_2, beta, L):
    each stored member equals solve of its inputs, the inviscid variant has nu = 0 (no
    closure), and nu is the formula's."""
    import zarr

    from slumpwarp.ensemble import parse_spec, sample_members, solve_inputs
    from slumpwarp.ensemble.runner import run_ensemble
    spec = parse_spec(VISCOUS_ENSEMBLE)
    assert [v.viscosity.form for v in spec.variants] == ["none", "constant", "gray_edwards"]
    path = tmp_path / "v.zarr"
    run_ensemble(VISCOUS_ENSEMBLE, path, device="cpu", workers=0, progress="none")
    root = zarr.open_group(str(path), mode="r")
    inputs = _stored_inputs(root)
    s = sample_members(spec)
    for k in range(spec.n_members):
        one = solve_inputs(spec, {n: v[[k]] for n, v in inputs.items()}, [k])
        variant = int(inputs["variant"][k])
        nu = 0.0 if one.closure is None else float(one.closure.viscosity[0])
        x0, K, theta = s.lock_length[k], s.K[k], s.slope_deg[k]
        if variant == 0:
            assert one.closure is None
        elif variant == 1:
            assert nu == pytest.approx(0.005 * viscosity_scale(x0, K, theta), rel=1e-14)
        else:
            d1 = s.delta_deg[k] - 2.0
            expected = gray_edwards_viscosity(x0, K, theta, d1, d1 + 11.86, 0.136, 100e-6)
            assert nu == pytest.approx(float(expected[0]), rel=1e-12) and nu > 0
        r = solve(one.members, spec.numerics.numerics, device="cpu", **one.kwargs())
        for name in ("h_inf", "runout", "t_stop", "steps"):
            np.testing.assert_array_equal(root[name][k], getattr(r, name)[0], err_msg=f"{k} {name}")
    assert not np.array_equal(root["h_inf"][0:2], root["h_inf"][2:4])  # nu changed the result


@pytest.mark.parametrize("variant, match", [
    ('viscosity = "foo"', r"variant\[0\]\.viscosity = 'foo' is unknown; allowed: none, constant, gray_edwards"),
    ('viscosity = "constant"', r"viscosity = 'constant' needs viscosity_nu"),
    ('viscosity = "constant"\nviscosity_nu = -1.0', r"viscosity_nu = -1 is outside the allowed range \[0, inf\)"),
    ('viscosity = "constant"\nviscosity_nu = { dist = "uniform", low = 0, high = 1 }', r"must be a number"),
    ('viscosity_nu = 0.1', r"viscosity_nu applies only with viscosity = 'constant'"),
    ('viscosity = "gray_edwards"', r"needs law = 'pouliquen' or 'hysteresis'"),
])
def test_bad_viscosity_keys_are_refused(variant, match):
    from slumpwarp.ensemble import parse_spec
    text = VISCOUS_ENSEMBLE.split("[[variant]]")[0] + "[[variant]]\n" + variant + "\n" + \
        VISCOUS_ENSEMBLE.split("[defaults]")[1].join(["[defaults]", ""])
    with pytest.raises(ParameterError, match=match):
        parse_spec(text)


def test_gray_edwards_below_delta_1_is_refused_before_anything_runs():
    """Hogg's setting: ballotini 350 um on 18 deg, delta ~ 19 deg: nu < 0, refused when the
    members are drawn, naming the case, the variant, the angles and the allowed range."""
    from slumpwarp.ensemble import parse_spec, sample_members
    text = VISCOUS_ENSEMBLE.replace('delta_1_deg = -2.0', 'delta_1_deg = 0.0').replace(
        'material = "ballotini-100"', 'material = "ballotini-350"').replace("slope_deg = 20.0", "slope_deg = 18.0")
    with pytest.raises(ParameterError, match=r"case '20deg', variant 'gray_edwards': .*slope_deg = 18, "
                                             r"delta_1 = 1\d\.\d+.*allowed slope range"):
        sample_members(parse_spec(text))


def test_solve_command_takes_a_constant_viscosity(capsys):
    import json

    from slumpwarp.cli.main import main
    argv = ["solve", "--eps", "0.5", "0.8", "--cells-per-lock", "12", "--device", "cpu", "--json", "--no-deposit"]
    assert main(argv + ["--viscosity", "0.02"]) == 0
    viscous = json.loads(capsys.readouterr().out)["members"]
    assert [rec["viscosity"] for rec in viscous] == [0.02, 0.02]
    assert main(argv) == 0
    inviscid = json.loads(capsys.readouterr().out)["members"]
    assert "viscosity" not in inviscid[0] and viscous[0]["h_inf"] != inviscid[0]["h_inf"]
    r = solve(MemberParameters.from_eps([0.5, 0.8]), Numerics(cells_per_lock=12), "cpu",
              closure=ClosureParameters(viscosity=0.02))
    assert [rec["h_inf"] for rec in viscous] == r.h_inf.tolist()
    for bad, match in (("-1", "--viscosity = -1 is outside the allowed range"), ("abc", "not a number"),
                       ("gray_edwards", "not offered by solve"), ("nan", "outside the allowed range")):
        assert main(["solve", "--eps", "0.5", "--cells-per-lock", "12", "--device", "cpu", "--viscosity", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err


def test_run_slump_takes_a_viscosity():
    from slumpwarp.api import run_slump
    run = run_slump(eps=[0.5, 0.8], cells_per_lock=12, device="cpu", viscosity=[0.0, 0.05])
    r = solve(MemberParameters.from_eps([0.5, 0.8]), Numerics(cells_per_lock=12), "cpu",
              closure=ClosureParameters(viscosity=[0.0, 0.05]))
    np.testing.assert_array_equal(run.h_inf, r.h_inf)
    with pytest.raises(ParameterError, match="viscosity = 'gray_edwards' needs a dimensional case"):
        run_slump(eps=[0.5], cells_per_lock=12, device="cpu", viscosity="gray_edwards")


def test_the_cost_script_runs_on_a_tiny_case():
    """scripts/viscosity_cost.py (docs/performance.md, "Viscosity") on two members and a few
    steps: its timings are positive and the viscous solves arrest."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import viscosity_cost
    ms = viscosity_cost.members(2)
    numerics = Numerics(cells_per_lock=10)
    assert all(c > 0 for c in viscosity_cost.per_step(ms, numerics, [0.0, 0.02], 5, repeats=1))
    run = viscosity_cost.to_arrest(ms, numerics, 0.02, repeats=1)
    assert run["status"] == "arrested 2" and run["steps"] > 0
    rows = viscosity_cost.rough_bed([0.0, 0.02], n_members=2)
    assert [row["at_rest"] for row in rows] == [2, 2]

