"""Issue 27 items 12 (summarize --histograms as text) and 14 (docs that say what the code
does: runout vs runout_mass99 in docs/data.md, the full-model curve's numerics and the
refailure bars in docs/analysis.md)."""

import re
from pathlib import Path

import numpy as np
import pytest
import zarr

from slumpwarp import cli
from slumpwarp.core.solver import Status
from slumpwarp.ensemble.runner import run_ensemble

ROOT = Path(__file__).resolve().parents[1]

SMALL = """
name = "summary-docs"
seed = 5
batch_size = 8

[numerics]
cells_per_lock = 20
precision = "float64"

[defaults]
chute_length = 1.5

[[case]]
name = "b100 12deg a=1"
material = "ballotini-100"
members = 8
slope_deg = 12.0
lock_length = 0.1
lock_height = 0.1

[[case]]
name = "mustard 15deg a=2"
material = "mustard-1500"
members = 8
slope_deg = 15.0
area = { dist = "uniform", low = 0.004, high = 0.008 }
aspect_ratio = 2.0
"""


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("summary_docs") / "small.zarr"
    run_ensemble(SMALL, path, device="cpu", workers=0, progress="none")
    return str(path)


@pytest.mark.slow
def test_summarize_histograms_as_text(store, capsys):
    assert cli.main(["summarize", store]) == 0
    plain = capsys.readouterr().out
    assert "histogram of" not in plain
    assert cli.main(["summarize", store, "--histograms"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(plain)  # the same table, then the histograms
    blocks = re.findall(r"histogram of (\w+)(?: \[(\w+)\])?, (.+?): (\d+) members in (\d+) bins", out)
    names = {b[0] for b in blocks}
    assert {"h_inf_m", "runout_m", "t_stop_s"} <= names
    assert {b[2] for b in blocks} >= {"b100 12deg a=1", "mustard 15deg a=2", "all"}
    # each block's bin counts add up to its member count
    text = out[len(plain):]
    for block in text.split("\nhistogram of ")[1:]:
        head, *rows = block.strip().splitlines()
        n = int(re.search(r": (\d+) members in (\d+) bins", head).group(1))
        bins = int(re.search(r"in (\d+) bins", head).group(1))
        assert len(rows) == bins
        assert sum(int(r.split()[3]) for r in rows) == n


def test_runout_mass99_sits_short_of_runout_as_data_md_says(store):
    root = zarr.open_group(store, mode="r")
    arrested = root["status"][:] == int(Status.ARRESTED)
    assert arrested.sum() >= 8
    short = 1 - root["runout_mass99"][:][arrested] / root["runout"][:][arrested]
    # "about 10% or more short": the last 1% of a wedge's mass fills its last 10%
    assert np.all(short > 0.08) and np.all(short < 0.3)
    doc = (ROOT / "docs" / "data.md").read_text()
    assert "agree closely" not in doc
    assert "16.6–17.3%" in doc and "10.9–11.6%" in doc


def test_analysis_md_names_the_store_numerics_and_the_clopper_pearson_bars():
    doc = (ROOT / "docs" / "analysis.md").read_text()
    assert "40 cells per lock, float64 (`reference.full_model_curve`" not in doc
    assert "at the store's numerics" in doc and "reference.store_numerics" in doc
    bullet = doc[doc.index("* `refailure_probability`"):]
    bullet = bullet[: bullet.index("\n* ")]
    assert "one standard error" not in bullet and "95% Clopper-Pearson interval" in bullet
    from slumpwarp.analysis import figures, reference
    assert hasattr(reference, "store_numerics")
    assert "Clopper-Pearson" in (figures.refailure_probability.__doc__ or "")
