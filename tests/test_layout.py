"""The layered layout (docs/architecture.md): the solver's builders alone, and the core
importing nothing of slumpwarp outside itself."""

import ast
from pathlib import Path

import numpy as np

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.rheology import Rheology
from slumpwarp.core.solver import build_initial_state, build_step_constants, layer_mass

CORE = Path(__file__).resolve().parents[1] / "slumpwarp" / "core"
UPPER = ("ensemble", "analysis", "cli", "theory", "bench", "api", "runner", "storage")


def test_builders_give_the_grid_and_the_lock():
    numerics = Numerics(cells_per_lock=40)
    members = MemberParameters.from_eps(np.array([0.3, 0.8]), domain_length=4.0)
    c = build_step_constants(numerics, Rheology(), None, np.zeros(0), 0, "cpu")
    assert c.dx == 1.0 / 40
    state = build_initial_state(members, numerics)
    assert state.h0.shape == (2, 160) and np.all(state.h0[:, :40] == 1) and np.all(state.h0[:, 40:] == 0)
    mass = layer_mass(state.h0.astype(np.float64), state.cell_volume, numerics.dx)
    np.testing.assert_array_equal(mass, state.lock_mass)
    np.testing.assert_allclose(state.lock_mass, 1.0, rtol=1e-12)  # the lock: h = 1 on 0 < x < 1


def _imported_modules(path: Path) -> list[str]:
    """Absolute names of the slumpwarp modules a file imports (relative imports resolved)."""
    package = ["slumpwarp", "core"]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            out += [mod] + [f"{mod}.{a.name}" for a in node.names] if node.level else [mod]
    return [m for m in out if m.startswith("slumpwarp")]


def test_core_imports_nothing_above_it():
    files = sorted(CORE.glob("*.py"))
    assert len(files) >= 8
    for path in files:
        for mod in _imported_modules(path):
            parts = mod.split(".")
            assert len(parts) < 2 or parts[1] not in UPPER, f"{path.name} imports {mod}"
