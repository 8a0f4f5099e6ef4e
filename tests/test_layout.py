"""The layered layout (docs/architecture.md): the solver's builders alone, and every layer
importing only the layers its row of the table allows (checked on the source, without
importing it). LAYERS below and the table in docs/architecture.md are the same table: a
test reads the document's and compares."""

import ast
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from slumpwarp import MemberParameters, Numerics
from slumpwarp.core.rheology import Rheology
from slumpwarp.core.solver import build_initial_state, build_step_constants, layer_mass

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "slumpwarp"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
ANYTHING = "anything"

# layer -> the layers it may import (besides itself). A layer is a subpackage (its folder) or
# a top-level module; "root" is the package's __init__ (its __version__ and re-exports), which
# every layer may import: Python imports it before any of them.
LAYERS = {
    "core": set(),
    "theory": {"core"},
    "ensemble": {"core", "theory"},
    "analysis": {"core", "theory", "ensemble"},
    "calibration": {"core", "theory", "ensemble"},
    "cli": ANYTHING,
    "bench": {"core", "ensemble"},
    "api": {"core"},
    "runner": {"ensemble"},
    "storage": {"ensemble"},
    "root": {"core"},
}

# Known breaks of the table, each with the work that removes it. strict: once the break is
# gone, the test fails until its entry here is removed.
KNOWN_BREAKS = {}  # none today (api -> ensemble.storage went with core/contract.py, issue 25 item 3)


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


# --------------------------------------------------------------------------- the import checker


def layer_of_file(package: Path, path: Path) -> str:
    """The layer a source file belongs to: its subpackage, its own name at the top level,
    "root" for the package's __init__."""
    rel = path.relative_to(package)
    if len(rel.parts) > 1:
        return rel.parts[0]
    return "root" if rel.stem == "__init__" else rel.stem


def layer_of_module(package: Path, name: str) -> str:
    """The layer of an absolute module name ``slumpwarp.X...`` (a name of the package itself,
    such as ``slumpwarp.__version__``, is the root)."""
    parts = name.split(".")
    if len(parts) == 1:
        return "root"
    head = parts[1]
    if (package / head).is_dir() or (package / f"{head}.py").is_file():
        return head
    return "root"


def imported_modules(package: Path, path: Path) -> list[str]:
    """Absolute names of the slumpwarp modules (or names) a file imports, relative imports
    resolved, function-level imports included."""
    rel = path.relative_to(package.parent).with_suffix("")
    here = list(rel.parts[:-1])  # the file's package, e.g. ["slumpwarp", "core"]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level:
            base = ".".join(here[: len(here) - node.level + 1] + ([node.module] if node.module else []))
            out += [f"{base}.{a.name}" for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append(node.module)
    return [m for m in out if m == package.name or m.startswith(package.name + ".")]


def layout_breaks(package: Path, layers: dict) -> dict[str, list[str]]:
    """Per layer, the imports its row does not allow, as "file imports module"; a file of a
    layer missing from the table is a break too."""
    found: dict[str, list[str]] = {}
    for path in sorted(package.rglob("*.py")):
        layer = layer_of_file(package, path)
        allowed = layers.get(layer)
        if allowed is None:
            found.setdefault(layer, []).append(f"{path.relative_to(package)}: layer {layer!r} "
                                               "is not in the table")
            continue
        if allowed == ANYTHING:
            continue
        for mod in imported_modules(package, path):
            target = layer_of_module(package, mod)
            if target != layer and target != "root" and target not in allowed:
                found.setdefault(layer, []).append(f"{path.relative_to(package)} imports {mod}")
    return found


def test_every_layer_of_the_package_is_in_the_table():
    layers = {layer_of_file(PACKAGE, p) for p in PACKAGE.rglob("*.py")}
    assert layers <= set(LAYERS), f"add {sorted(layers - set(LAYERS))} to LAYERS and docs/architecture.md"
    assert {"core", "theory", "ensemble", "analysis", "calibration", "cli", "bench", "api"} <= layers


@pytest.mark.parametrize("layer", [
    pytest.param(layer, marks=pytest.mark.xfail(strict=True, reason=KNOWN_BREAKS[layer]))
    if layer in KNOWN_BREAKS else layer
    for layer in LAYERS])
def test_layer_imports_only_what_its_row_allows(layer):
    breaks = layout_breaks(PACKAGE, LAYERS).get(layer, [])
    assert not breaks, f"{layer} may import {LAYERS[layer]}:\n" + "\n".join(breaks)


def test_the_checker_catches_an_upward_import(tmp_path):
    """A copy of the package with core importing the analysis layer, theory importing the
    ensemble layer inside a function, and a new top-level module missing from the table: all
    are reported."""
    copy = tmp_path / "slumpwarp"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    physics = copy / "core" / "physics.py"
    physics.write_text(physics.read_text() + "\nfrom ..analysis import figures  # upward\n")
    analytic = copy / "theory" / "analytic.py"
    analytic.write_text(analytic.read_text() + "\n\ndef f():\n    import slumpwarp.ensemble.spec\n")
    (copy / "extra.py").write_text("from .core import solver\n")
    found = layout_breaks(copy, LAYERS)
    assert "core/physics.py imports slumpwarp.analysis.figures" in found["core"]
    assert "theory/analytic.py imports slumpwarp.ensemble.spec" in found["theory"]
    assert found["extra"] == ["extra.py: layer 'extra' is not in the table"]


# --------------------------------------------------------------------------- the document's table


def documented_layers(text: str) -> dict:
    """LAYERS as docs/architecture.md's table of layers states it: first column the layer's
    folder or files, last column what it may import (the layers named in backquotes, or
    "anything")."""
    out = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`slumpwarp/"):
            continue
        allowed = ANYTHING if cells[2] == ANYTHING else set(re.findall(r"`([a-z_]+)`", cells[2]))
        for name in re.findall(r"`slumpwarp/([^`]*)`", cells[0]):
            layer = name.strip("/").removesuffix(".py")
            layer = "root" if layer == "__init__" else layer
            out[layer] = allowed if allowed == ANYTHING else allowed - {layer}
    return out


def test_the_table_in_docs_architecture_is_this_table():
    assert documented_layers(ARCHITECTURE.read_text()) == LAYERS


def test_compatibility_aliases_are_the_modules():
    """slumpwarp.runner / slumpwarp.storage are the ensemble modules themselves (old imports keep
    working, one object per name); the public path is slumpwarp.ensemble.* (docs/architecture.md)."""
    import slumpwarp.ensemble.runner
    import slumpwarp.ensemble.storage
    import slumpwarp.runner
    import slumpwarp.storage
    from slumpwarp.runner import run_ensemble
    from slumpwarp.storage import open_results
    assert slumpwarp.runner is slumpwarp.ensemble.runner
    assert slumpwarp.storage is slumpwarp.ensemble.storage
    assert run_ensemble is slumpwarp.ensemble.runner.run_ensemble
    assert open_results is slumpwarp.ensemble.storage.open_results
