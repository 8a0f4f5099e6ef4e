"""The fixture of tests/test_rest.py::test_a_film_pouring_into_a_marginal_resting_cell_stops: a
window of one rough-bed member caught in a kind-A cycle (docs/numerics.md, "Rough-bed members at
the time limit with no bed cause").

    python scripts/kind_a_window.py tests/data/kind_a_window.npz

Run it on the scheme before the static friction margin (commit f36fd3e): member 3 of
scripts/limit_members.py (coulomb, sigma = 1 deg, l = 2 cm, 80 cells per lock, float64) is solved
to t = 800 and then stepped until its pool-edge cell 869 is at rest (the film on cell 868 moves,
every other cell rests). Cells 860 (dry) to 945 are kept with their bed friction numbers; the
last two of them, and a column as deep as the member's deepest cell behind two dry cells (it sets
the time step as that cell did), get a friction number 10 above the largest, so that the window's
end holds whatever the wall there does. On that scheme the window never arrests (the film pours
into cell 869, which fails by a fraction of its bound and takes it back through HLL, for ever); on
a scheme that stops the film it arrests within a few hundred steps.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import limit_members as lm  # noqa: E402

from slumpwarp.core.friction_fields import friction_increment_field  # noqa: E402

MEMBER, CELLS, T_REACH, POOL_EDGE = 3, 80, 800.0, 869
LO, HI = 860, 946
HOLD = 10.0  # friction number above the largest of the window, for the cells that must hold


def window() -> dict:
    solver, members, bed, case, S = lm.build_solver(np.array([MEMBER]), CELLS, "coulomb", 1.0, 2.0,
                                                     3.0, "float64")
    n_cells = int(np.rint(members.domain_length[0] * CELLS))
    field = friction_increment_field(bed, np.full(1, n_cells), 1.0 / CELLS).numpy()[0]
    ms = solver.member_state
    while ms.t.numpy()[0] < T_REACH:
        solver.advance(2048)
    while solver.q.numpy()[0][POOL_EDGE] != 0.0:
        solver.advance(1)
    h_all, q_all = solver.h.numpy()[0], solver.q.numpy()[0]
    friction = float(members.friction_term[0]) + field[LO:HI]
    hold = friction.max() + HOLD
    h = np.concatenate([h_all[LO:HI], [0.0, 0.0, h_all.max(), h_all.max()]])
    q = np.concatenate([q_all[LO:HI], np.zeros(4)])
    friction = np.concatenate([friction, np.full(4, hold)])
    friction[HI - LO - 2:HI - LO] = hold
    return dict(h=h, q=q, friction=friction, gravity=float(members.gravity_term[0]),
                cells_per_lock=CELLS, t=float(ms.t.numpy()[0]))


if __name__ == "__main__":
    np.savez(sys.argv[1], **window())
