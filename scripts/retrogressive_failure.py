"""Retrogressive failure of a static layer (issue 24 item 3b, issue 29 item 3b, inviscid):
where the rest/motion boundary is against the characteristic x = 4 - sqrt(h0) t.

    python scripts/retrogressive_failure.py        (prints the markdown table of docs/refailure.md)

A uniform layer h = 1 on [0, 4] at rest, static friction `gap` above gravity G = 2 and dynamic
friction 0.2 below it (law static_dynamic), fails at its open edge x = 4; the failure
retrogresses upslope. Nothing can reach the resting material ahead of the characteristic, so
the boundary may not be upslope of it (tests/test_rest.py asserts it, with convergence)."""

from __future__ import annotations

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.rheology import ClosureParameters, Rheology
from slumpwarp.core.solver import SlumpSolver

GAPS = (0.001, 0.05, 0.3)
GRIDS = (20, 40, 80)
TIMES = (0.5, 1.0, 2.0)


def failure_boundary(cells_per_lock: int, gap: float, t_end: float, causality: bool = True) -> float:
    """x_b - (4 - t) at t_end (lock lengths; negative: ahead of the characteristic), x_b the
    upslope face of the first moving cell."""
    gravity = 2.0
    x = (np.arange(16 * cells_per_lock) + 0.5) / cells_per_lock
    members = MemberParameters(np.full(1, gravity), np.full(1, gravity - 0.2), 16.0, 30.0)
    solver = SlumpSolver(members, Numerics(cells_per_lock=cells_per_lock, causality=causality),
                         device="cpu", initial_depth=np.where(x < 4.0, 1.0, 0.0)[None, :],
                         rheology=Rheology(law="static_dynamic"), initial_deposit=True,
                         closure=ClosureParameters(static_increment=np.array([gap + 0.2])))
    while solver.member_state.t.numpy()[0] < t_end:
        solver.advance(1)
    moving = np.flatnonzero(solver.q.numpy()[0] != 0.0)
    return moving[0] / cells_per_lock - (4.0 - solver.member_state.t.numpy()[0])


def table_lines() -> list[str]:
    """The markdown table: x_b - (4 - t) per gap and grid, with and without the causality rule."""
    lines = ["| gap | cells/lock | causality rule: t = " + " / ".join(f"{t:g}" for t in TIMES)
             + " | without it |", "|---|---|---|---|"]
    for gap in GAPS:
        for n in GRIDS:
            with_rule = " / ".join(f"{failure_boundary(n, gap, t):+.3f}" for t in TIMES)
            without = " / ".join(f"{failure_boundary(n, gap, t, causality=False):+.3f}"
                                 for t in TIMES)
            lines.append(f"| {gap:g} | {n} | {with_rule} | {without} |")
    return lines


if __name__ == "__main__":
    print("\n".join(table_lines()))
