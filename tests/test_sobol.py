"""Issue 27 item 14: Sobol indices with a proper design through SALib (optional extra
``sensitivity``), with bootstrap confidence intervals; slumpwarp works without SALib."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from slumpwarp.core.parameters import ParameterError

TINY_CASE = """
name = "sobol-tiny"
seed = 3
batch_size = 8

[numerics]
cells_per_lock = 10
precision = "float64"

[defaults]
chute_length = 3.0

[[case]]
name = "b100 12deg a=1"
material = "ballotini-100"
members = 8
slope_deg = 12.0
lock_length = 0.1
lock_height = 0.1
"""


def test_additive_model_indices_and_intervals_hold_the_truth():
    pytest.importorskip("SALib")
    from slumpwarp.analysis import sobol
    # Y = 3 X1 + X2 + 0 X3, X uniform(0, 1): S1 = ST = (9, 1, 0) / 10
    r = sobol.sobol_indices(lambda x: {"y": 3 * x["a"] + x["b"] + 0 * x["c"]},
                            {"a": lambda u: u, "b": lambda u: u, "c": lambda u: u}, n_base=1024, seed=1,
                            num_resamples=200)
    assert r.evaluations == 1024 * (3 + 2) and r.factors == ("a", "b", "c")
    for name, truth in (("a", 0.9), ("b", 0.1), ("c", 0.0)):
        ix = r.indices["y"][name]
        assert ix.S1 == pytest.approx(truth, abs=0.03) and ix.ST == pytest.approx(truth, abs=0.03)
        lo, hi = ix.interval("ST")
        assert lo - 0.01 <= truth <= hi + 0.01 and 0 <= ix.ST_conf < 0.1  # exact 0 for an inert factor
    assert r.indices["y"]["a"].ST_conf > 0
    d = r.to_dict()
    assert d["indices"]["y"]["a"]["S1_conf"] > 0 and d["conf_level"] == 0.95


def test_design_arguments_checked():
    pytest.importorskip("SALib")
    from slumpwarp.analysis import sobol
    with pytest.raises(ParameterError, match="power of 2"):
        sobol.sobol_indices(lambda x: {"y": x["a"]}, {"a": lambda u: u}, n_base=100)
    with pytest.raises(ParameterError, match="no finite value"):
        sobol.sobol_indices(lambda x: {"y": np.where(x["a"] > 0.5, np.nan, x["a"])}, {"a": lambda u: u},
                            n_base=16)


def test_case_sobol_on_the_solver():
    """A case with delta and phi uncertain (Table I's +-): two factors, indices of h_inf and
    runout with finite intervals from n_base (2 + 2) solves."""
    pytest.importorskip("SALib")
    from slumpwarp.analysis import sobol
    r = sobol.case_sobol(TINY_CASE, "b100 12deg a=1", n_base=16, num_resamples=100)
    assert set(r.factors) == {"delta_deg", "phi_deg"} and r.evaluations == 16 * 4
    assert set(r.indices) == {"h_inf", "runout"}
    for per in r.indices.values():
        for ix in per.values():
            assert all(np.isfinite([ix.S1, ix.S1_conf, ix.ST, ix.ST_conf])) and ix.ST_conf > 0
    assert r.meta["case"] == "b100 12deg a=1" and r.meta["cells_per_lock"] == 10
    with pytest.raises(ParameterError, match="not in the ensemble"):
        sobol.case_sobol(TINY_CASE, "nope", n_base=4)
    # delta below the slope for some points: no deposit there, refused with the count
    sliding = TINY_CASE.replace("slope_deg = 12.0", "slope_deg = 21.0")
    with pytest.raises(ParameterError, match="design points did not arrest"):
        sobol.case_sobol(sliding, 0, n_base=4, num_resamples=10)


def test_without_salib_a_clear_error_and_slumpwarp_still_works():
    code = textwrap.dedent("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "SALib" or name.startswith("SALib."):
                    raise ImportError("blocked")
        sys.meta_path.insert(0, Block())
        import slumpwarp, slumpwarp.analysis, slumpwarp.analysis.statistics
        from slumpwarp.analysis import sobol
        assert "SALib" not in sys.modules
        try:
            sobol.sobol_indices(lambda x: {"y": x["a"]}, {"a": lambda u: u}, n_base=8)
        except sobol.SensitivityUnavailable as err:
            print("REFUSED:", err)
        from slumpwarp.cli.main import build_parser
        build_parser()
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert 'REFUSED: Sobol indices need SALib: pip install "slumpwarp[sensitivity]"' in out.stdout


def test_the_extra_is_declared():
    import tomllib
    from pathlib import Path
    doc = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert doc["project"]["optional-dependencies"]["sensitivity"] == ["SALib>=1.5"]
    assert not any("salib" in d.lower() for d in doc["project"]["dependencies"])
