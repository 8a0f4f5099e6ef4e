"""Issue 19: one data contract, and no answer from a damaged store (summarize, figures),
bad inputs refused, output paths checked first, resource bounds, units everywhere."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from slumpwarp import cli
from slumpwarp.runner import run_ensemble

from ensemble_fixtures import tiny_text

CLI = [sys.executable, "-m", "slumpwarp.cli"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("contract") / "tiny.zarr"
    run_ensemble(tiny_text(4), path, device="cpu", workers=0, progress="none")
    return path


def _copy(store, tmp_path, name="d.zarr"):
    out = tmp_path / name
    shutil.copytree(store, out)
    return out


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("command", ["summarize", "figures"])
@pytest.mark.parametrize("damage", ["deleted", "garbled"])
def test_a_damaged_store_is_refused(store, tmp_path, capsys, command, damage):
    d = _copy(store, tmp_path)
    chunk = d / "h_inf" / "c" / "2"
    if damage == "deleted":
        chunk.unlink()
    else:
        chunk.write_bytes(b"\x00garbled" * 3)
    extra = ["--outdir", str(tmp_path / "figs"), "--no-full-model"] if command == "figures" else []
    assert cli.main([command, str(d), *extra]) == 2
    line = _one_line(capsys)
    assert "damaged" in line and "verify --repair" in line and "(2;" in line
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())


def test_damaged_batches_are_excluded_only_when_asked(store, tmp_path, capsys):
    assert cli.main(["summarize", str(store), "--json"]) == 0
    whole = json.loads(capsys.readouterr().out)
    d = _copy(store, tmp_path)
    (d / "h_inf" / "c" / "2").unlink()
    assert cli.main(["summarize", str(d), "--json", "--exclude-damaged"]) == 0
    out = capsys.readouterr()
    got = json.loads(out.out)
    assert "excluding 1 damaged batch(es)" in out.err and "4 members" in out.err
    assert got["all"]["status_counts"]["not_run"] == 4
    assert sum(got["all"]["status_counts"].values()) == sum(whole["all"]["status_counts"].values())
    assert got["all"]["eps"]["count"] == whole["all"]["eps"]["count"] - 4


def test_summarize_of_a_missing_store_says_it_does_not_exist(tmp_path, capsys):
    assert cli.main(["summarize", str(tmp_path / "missing.zarr")]) == 2
    assert "does not exist" in _one_line(capsys)
