"""Issue 27 item 12 (bench): ``bench --workload fig4`` finds its ensemble wherever it runs
(or takes --ensemble PATH), refuses --members below 1, and writes JSON without NaN."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from slumpwarp import cli
from slumpwarp.bench import workloads
from slumpwarp.cli.bench import json_safe
from slumpwarp.core.parameters import ParameterError

ROOT = Path(__file__).resolve().parents[1]


def test_default_ensemble_is_the_repositorys_whatever_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = workloads.fig4_ensemble()
    assert path.is_absolute() and path == ROOT / "ensembles" / "fig4.toml" and path.is_file()


def test_missing_ensemble_is_one_clear_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match=r"--ensemble 'nowhere.toml' is not a file"):
        workloads.fig4_ensemble("nowhere.toml")
    monkeypatch.setattr(workloads, "FIG4_ENSEMBLE", tmp_path / "gone" / "fig4.toml")
    with pytest.raises(ParameterError, match="--ensemble PATH"):
        workloads.fig4_ensemble()
    assert cli.main(["bench", "--workload", "fig4", "--ensemble", "nowhere.toml", "--json"]) == 2
    err = capsys.readouterr()
    assert "is not a file" in err.err and err.out == ""


@pytest.mark.parametrize("members", ["0", "-3"])
def test_members_below_one_refused_before_any_work(members, capsys, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a workload ran")
    monkeypatch.setattr(workloads, "steps_workload", boom)
    monkeypatch.setattr(workloads, "resolve_device", boom)
    assert cli.main(["bench", "--workload", "all", "--members", members]) == 2
    assert f"--members {members} is outside the allowed range [1, inf)" in capsys.readouterr().err
    with pytest.raises(ParameterError):
        workloads.fig4_workload("cpu", members=0)


def test_json_safe_writes_null_for_nan():
    report = {"a": float("nan"), "b": [1.0, np.float64("nan"), np.float32(2.0)], "c": {"d": float("inf")},
              "e": 3, "f": None, "g": "x", "h": True}
    safe = json_safe(report)
    text = json.dumps(safe, allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [1.0, None, 2.0], "c": {"d": None}, "e": 3, "f": None,
                                "g": "x", "h": True}


def test_fig4_json_from_another_directory_with_a_small_ensemble(tmp_path, monkeypatch, capsys):
    """--ensemble relative to the cwd; the end-to-end workload has no update rate: null."""
    text = (ROOT / "ensembles" / "quickstart.toml").read_text()
    text = text.replace("members = 48", "members = 2").replace("members = 24", "members = 1")
    (tmp_path / "small.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["bench", "--device", "cpu", "--workload", "fig4", "--precision", "float64",
                     "--ensemble", "small.toml", "--json"]) == 0
    out = capsys.readouterr().out
    assert "NaN" not in out
    report = json.loads(out)
    (v,) = report["variants"]
    assert v["workload"] == "fig4" and v["member_cell_updates_per_s"] is None
    assert v["extra"]["members"] == 2 and math.isfinite(v["members_per_s"])
