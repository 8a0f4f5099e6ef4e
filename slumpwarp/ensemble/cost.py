"""Expected cost of members and batches: what the run's progress bar and ETA weigh batches by.

A member's work is about its time steps times the cells each step updates. In the paper's
units the planar model arrests at max(2/eps^3, T_s/eps^2) (the front's exact arrest and
the back wall's, eq. 2.20), capped at the member's time limit; a step is dt ~ cfl dx / speed
with the dam-break front speed 2 (in units of sqrt(K g cos(theta) h0)); the solver updates
the wet cells only, so a step costs the cells the slump spans, from the back wall to its
runout 1 + 2/eps^3 (the chute's end where that is beyond it). A member with eps^3 <= 0
never arrests: it runs until its mass has left the chute, estimated as the time a point at
rest at the back wall takes to slide off it (sqrt(2 L / |eps^3|), L the chute in lock
lengths), or its time limit.

The estimate ignores closures, bed fields and the slowing of the flow (dt grows as it
slows): it is a relative weight for the ETA, not a prediction of wall time. A batch's cost
is the sum over its members (:func:`batch_costs`); :func:`cost_fraction` is the share of
the work in a set of batches, which differs from their share of the batch count when
batch costs differ.
"""

from __future__ import annotations

import numpy as np

from ..core.parameters import default_t_max
from ..theory.analytic import expected_arrest_time

#: the dam-break front speed in the paper's units: the fastest wave of a step's CFL condition
FRONT_SPEED = 2.0


def expected_stop_time(eps3, t_max=None) -> np.ndarray:
    """The model's arrest time (`theory.analytic.expected_arrest_time`: max(2/eps^3, T_s/eps^2))
    where eps^3 > 0, capped at ``t_max`` (default: the solver's default limit,
    ``core.parameters.default_t_max``); the time limit where eps^3 <= 0."""
    eps3 = np.asarray(eps3, dtype=float)
    limit = default_t_max(eps3) if t_max is None else np.broadcast_to(np.asarray(t_max, float), eps3.shape)
    arrest = expected_arrest_time(eps3)
    return np.where(eps3 > 0, np.minimum(arrest, limit), limit)


def member_costs(eps3, domain_length, cells_per_lock: int, cfl: float, t_max=None) -> np.ndarray:
    """Expected cell updates (steps x cells) of each member: ``eps3`` and ``domain_length``
    (the chute in lock lengths) of shape (member,); ``t_max``: the time limit (None: the
    solver's default for each eps^3). See the module docstring for the model."""
    eps3 = np.asarray(eps3, dtype=float)
    length = np.broadcast_to(np.asarray(domain_length, dtype=float), eps3.shape)
    limit = default_t_max(eps3) if t_max is None else np.broadcast_to(np.asarray(t_max, float), eps3.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        runout = np.where(eps3 > 0, 1.0 + 2.0 / eps3, np.inf)
        slide_off = np.sqrt(2.0 * length / np.abs(eps3))
    time = np.where(eps3 > 0, expected_stop_time(eps3, limit), np.minimum(slide_off, limit))
    time = np.where(np.isfinite(eps3), time, limit)  # an unknown eps: the limit
    dt = cfl / cells_per_lock / FRONT_SPEED
    steps = np.ceil(time / dt)
    cells = np.ceil(np.minimum(runout, length) * cells_per_lock)
    return steps * cells


def batch_costs(member_cost, batch_size: int) -> np.ndarray:
    """The sum of ``member_cost`` (member,) over consecutive batches of ``batch_size`` members
    (the last one may be shorter): shape (batch,)."""
    member_cost = np.asarray(member_cost, dtype=float)
    starts = np.arange(0, member_cost.size, batch_size)
    return np.add.reduceat(member_cost, starts) if member_cost.size else np.zeros(0)


def cost_fraction(costs, done) -> float:
    """The share of the total cost in the batches ``done`` (a boolean mask or indices). Equal
    to the share of batches done only when every batch costs the same."""
    costs = np.asarray(costs, dtype=float)
    total = costs.sum()
    if total <= 0:
        return 0.0
    return float(costs[np.asarray(done)].sum() / total)


def eta_seconds(elapsed: float, fraction_this_run: float, fraction_left: float) -> float:
    """Seconds left at the rate of this run: ``elapsed`` seconds did ``fraction_this_run`` of
    the work, ``fraction_left`` is still to do. NaN before any work is done."""
    if fraction_this_run <= 0 or elapsed <= 0:
        return float("nan")
    return elapsed * fraction_left / fraction_this_run


def store_batch_costs(root, spec) -> np.ndarray:
    """Each batch's expected cost from a store's inputs (eps, chute and lock lengths), read
    batch-chunk by batch-chunk."""
    num = spec.numerics.numerics
    n = spec.n_members
    step = max(spec.batch_size, (1 << 20) // max(spec.batch_size, 1) * spec.batch_size)
    out = []
    for start in range(0, n, step):
        rows = slice(start, min(n, start + step))
        eps = np.asarray(root["eps"][rows], dtype=float)
        length = np.asarray(root["chute_length"][rows], float) / np.asarray(root["lock_length"][rows], float)
        t_max = None if num.t_max is None else np.full(eps.shape, num.t_max)
        out.append(member_costs(eps ** 3, length, num.cells_per_lock, num.cfl, t_max))
    return batch_costs(np.concatenate(out) if out else np.zeros(0), spec.batch_size)
