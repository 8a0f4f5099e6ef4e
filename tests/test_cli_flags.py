"""Global command-line behaviour (issue 20): --version, -v/-q on every subcommand, defaults and
help in --help, --json errors as one JSON object, the --workers warning, the dask dashboard,
and repeated per-case warnings collapsed into one line."""

import argparse
import io
import json
import logging
import types

import pytest

from slumpwarp import __version__
from slumpwarp.cli import ensemble as cli_ensemble
import importlib
cli_main = importlib.import_module("slumpwarp.cli.main")
from slumpwarp.ensemble import runner


def subparsers():
    parser = cli_main.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, sub.choices


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli_main.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"slumpwarp {__version__}"


@pytest.mark.parametrize("flag, dest", [("-v", "verbose"), ("--verbose", "verbose"), ("-q", "quiet"),
                                        ("--quiet", "quiet")])
def test_verbosity_before_and_after_every_subcommand(flag, dest):
    parser, choices = subparsers()
    for name, sp in choices.items():
        positional = ["X"] * sum(1 for a in sp._actions if not a.option_strings and a.required)
        required = []
        for a in sp._actions:
            if a.option_strings and a.required:
                required += [a.option_strings[0], "X"]
        for argv in ([flag, name, *positional, *required], [name, *positional, *required, flag]):
            args = parser.parse_args(argv)
            assert getattr(args, dest) is True, (name, argv)
            other = "quiet" if dest == "verbose" else "verbose"
            assert getattr(args, other) is False
        args = parser.parse_args([name, *positional, *required])
        assert args.verbose is False and args.quiet is False


def test_every_option_has_help_and_defaults_are_shown():
    _, choices = subparsers()
    for name, sp in choices.items():
        for a in sp._actions:
            assert a.help, (name, a.dest)
    text = choices["solve"].format_help()
    assert "(default: 100)" in text and "(default: 0.45)" in text
    assert "(default: None)" not in text and "(default: False)" not in text


def test_json_errors_are_one_json_object(tmp_path, capsys):
    rc = cli_main.main(["status", str(tmp_path / "missing.zarr"), "--json"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    obj = json.loads(err)
    assert obj["command"] == "status" and obj["exit_status"] == 2 and "does not exist" in obj["error"]
    rc = cli_main.main(["status", str(tmp_path / "missing.zarr")])
    assert rc == 2 and capsys.readouterr().err.startswith("slumpwarp status: error:")


def _fake_run(monkeypatch):
    calls = {}

    def fake(*a, **kw):
        calls.update(kw)
        return types.SimpleNamespace(status_counts={"arrested": 1}, members_total=1, batches_total=1,
                                     batches_run=1, batches_skipped=0, wall_s=0.0)
    monkeypatch.setattr(runner, "run_ensemble", fake)
    return calls


def test_more_workers_than_cores_is_refused(monkeypatch, tmp_path, capsys):
    # issue 27 item 12: refused with the allowed range (was: a warning, and a run 15x slower)
    calls = _fake_run(monkeypatch)
    n = runner.default_workers("cpu") + 3
    rc = cli_main.main(["run", "x.toml", "--out", str(tmp_path / "s.zarr"), "--workers", str(n),
                        "--device", "cpu", "--no-dashboard"])
    assert rc == 2 and not calls
    assert f"--workers = {n} is outside the allowed range [0, {n - 3}]" in capsys.readouterr().err


def test_dashboard_on_by_default_and_its_address_printed(monkeypatch, tmp_path, capsys):
    calls = _fake_run(monkeypatch)
    real = cli_ensemble.importlib.util.find_spec
    monkeypatch.setattr(cli_ensemble.importlib.util, "find_spec",
                        lambda name, *a: object() if name == "bokeh" else real(name, *a))
    assert cli_main.main(["run", "x.toml", "--out", str(tmp_path / "s.zarr"), "--workers", "1"]) == 0
    assert calls["dashboard"] == cli_ensemble.DASHBOARD_ADDRESS
    # what the runner calls once its cluster is up: the link is printed
    calls["on_cluster"](types.SimpleNamespace(dashboard_link="http://127.0.0.1:8787/status"))
    assert "dask dashboard: http://127.0.0.1:8787/status" in capsys.readouterr().err
    assert cli_main.main(["run", "x.toml", "--out", str(tmp_path / "s.zarr"), "--no-dashboard"]) == 0
    assert calls["dashboard"] is None
    capsys.readouterr()
    calls["on_cluster"](types.SimpleNamespace(dashboard_link="http://127.0.0.1:8787/status"))
    assert "dask dashboard" not in capsys.readouterr().err  # no dashboard: no link


def test_dashboard_without_bokeh_is_said(monkeypatch, tmp_path, caplog):
    real = cli_ensemble.importlib.util.find_spec
    monkeypatch.setattr(cli_ensemble.importlib.util, "find_spec",
                        lambda name, *a: None if name == "bokeh" else real(name, *a))
    calls = _fake_run(monkeypatch)
    with caplog.at_level(logging.WARNING):
        assert cli_main.main(["run", "x.toml", "--out", str(tmp_path / "s.zarr"), "--workers", "1"]) == 0
        assert not any("needs bokeh" in r.getMessage() for r in caplog.records)  # not before a cluster
        # what the runner calls once its cluster is up (after the file and store are checked)
        calls["on_cluster"](types.SimpleNamespace(dashboard_link=None))
    assert calls["dashboard"] is None
    assert any("needs bokeh" in r.getMessage() for r in caplog.records)


def test_runner_takes_the_dashboard_address(monkeypatch):
    seen = {}

    class FakeCluster:
        def __init__(self, **kw):
            seen.update(kw)
    import distributed
    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    runner._start_local_cluster(1, ":0")
    assert seen["dashboard_address"] == ":0"
    runner._start_local_cluster(1)  # the library's default: no dashboard
    assert seen["dashboard_address"] is None
    runner._start_local_cluster(1, "")
    assert seen["dashboard_address"] is None


def per_case(name, what, k, n):
    return (f"case {name!r}: {what} for {k} of {n} members ({100 * k / n:.3g}%): eq. 2.11 has no real K "
            "there; K uses delta = phi (K = 2 sec^2 phi - 1) and eps the sampled delta")


def test_repeated_per_case_warnings_collapse_into_one_line():
    stream = io.StringIO()
    handler = cli_main.CollapsingHandler(stream, delay=60.0)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    log = logging.getLogger("test.collapse")
    log.propagate = False
    log.addHandler(handler)
    try:
        for k, name in enumerate(["a", "b", "c"]):
            log.warning("%s", per_case(name, "delta_deg > phi_deg", k + 1, 10))
        assert stream.getvalue() == ""  # held until the group ends
        log.warning("something else")
    finally:
        log.removeHandler(handler)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert "delta_deg > phi_deg for 6 of 30 members in 3 cases: eq. 2.11" in lines[0]
    assert lines[1].endswith("something else")


def test_quiet_and_verbose_set_the_log_level(monkeypatch, tmp_path):
    _fake_run(monkeypatch)
    root = logging.getLogger()
    level = root.level
    try:
        cli_main.main(["run", "x.toml", "--out", str(tmp_path / "s.zarr"), "-q", "--no-dashboard"])
        assert root.level == logging.ERROR  # -q after the subcommand: warnings too are dropped
        cli_main.main(["-v", "run", "x.toml", "--out", str(tmp_path / "s.zarr"), "--no-dashboard"])
        assert root.level == logging.INFO
    finally:
        root.setLevel(level)
