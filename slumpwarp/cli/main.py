"""The ``slumpwarp`` command. Each subcommand lives in its own module with a
``register(subparsers)`` function; this module only dispatches and turns bad
input into a one-line message with exit status 2."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import re
import sys
import threading

from .. import __version__
from ..core.parameters import ParameterError
from .options import add_verbosity

COMMAND_MODULES = (
    "slumpwarp.cli.solve",
    "slumpwarp.cli.ensemble",
    "slumpwarp.cli.analysis",
    "slumpwarp.cli.bench",
    "slumpwarp.cli.theory",
    "slumpwarp.cli.calibrate",
)


#: exit status after the reader of stdout went away: quietly, as a Unix tool killed by
#: SIGPIPE (128 + 13, what a shell reports for one)
BROKEN_PIPE_STATUS = 141


class UsageError(Exception):
    """Bad command-line input found after parsing (exit status 2)."""


class HELP_FORMATTER(argparse.ArgumentDefaultsHelpFormatter):
    """--help with each option's default, where it has a meaningful one (not None/False) that
    its help text does not already state."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.default in (None, False)
                or action.default is argparse.SUPPRESS):
            return text
        return f"{text} (default: %(default)s)"


#: help for the options and arguments registered without one (filled in by build_parser)
FALLBACK_HELP = {
    "precision": "floating-point precision of the solver",
    "store": "an ensemble store written by `slumpwarp run`",
    "outdir": "directory for the figures (created if missing)",
    "workload": "benchmark workload (see slumpwarp.bench.workloads)",
    "eps_min": "smallest eps of the geometric grid",
    "eps_max": "largest eps of the geometric grid",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="slumpwarp", formatter_class=HELP_FORMATTER,
        description="Granular slumps down slopes (Hogg's shallow-layer theory) on GPU and CPU.")
    parser.add_argument("--version", action="version", version=f"slumpwarp {__version__}",
                        help="print the version and exit")
    add_verbosity(parser, False)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for p in sub.choices.values():  # every subcommand: defaults in --help, -v/-q after it too
        p.formatter_class = HELP_FORMATTER
        for action in p._actions:
            if not action.help:
                action.help = FALLBACK_HELP.get(action.dest)
        add_verbosity(p, argparse.SUPPRESS)
    return parser


#: a per-case warning of the runner ("case 'NAME': WHAT for K of N members (P%): WHY"),
#: collapsed into one line per (WHAT, WHY) unless -v
_PER_CASE = re.compile(r"case '(?P<case>.*?)': (?P<what>.+?) for (?P<k>\d+) of (?P<n>\d+) members "
                       r"\([^)]*\): (?P<why>.*)$", re.S)


class CollapsingHandler(logging.StreamHandler):
    """A stderr handler that turns the runner's one-warning-per-case lines into one summary
    line each ("delta_deg > phi_deg for 37 of 2560 members in 8 cases: ..."), emitted on the
    next other record, ``delay`` seconds after the last such line, or at ``flush_pending``."""

    def __init__(self, stream=None, delay: float = 0.25):
        super().__init__(stream)
        self.delay = delay
        self.pending: dict[tuple, list] = {}
        self.timer: threading.Timer | None = None

    def emit(self, record: logging.LogRecord) -> None:
        m = _PER_CASE.match(record.getMessage()) if record.levelno == logging.WARNING else None
        if m is None:
            self.flush_pending()
            super().emit(record)
            return
        key = (record.name, m["what"], m["why"])
        entry = self.pending.setdefault(key, [record, 0, 0, 0])
        entry[1] += 1
        entry[2] += int(m["k"])
        entry[3] += int(m["n"])
        if self.timer is not None:
            self.timer.cancel()
        self.timer = threading.Timer(self.delay, self.flush_pending)
        self.timer.daemon = True
        self.timer.start()

    def flush_pending(self) -> None:
        self.acquire()
        try:
            pending, self.pending = self.pending, {}
            for (name, what, why), (record, cases, k, n) in pending.items():
                if cases == 1:
                    super().emit(record)
                    continue
                rec = logging.makeLogRecord({**record.__dict__, "args": None,
                                             "msg": f"{what} for {k} of {n} members in {cases} cases: "
                                                    f"{why} (-v lists the cases)"})
                super().emit(rec)
        finally:
            self.release()


def _setup_logging(args) -> CollapsingHandler:
    level = logging.INFO if args.verbose else logging.ERROR if args.quiet else logging.WARNING
    handler = CollapsingHandler(sys.stderr, delay=0.25) if not args.verbose else logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for old in [h for h in root.handlers if getattr(h, "slumpwarp", False)]:
        root.removeHandler(old)  # main() called again in one process
    root.setLevel(level)
    if root.handlers:  # as logging.basicConfig: an embedding program's (or pytest's) handlers win
        return handler
    handler.slumpwarp = True
    root.addHandler(handler)
    if isinstance(handler, CollapsingHandler):
        import atexit
        atexit.register(handler.flush_pending)  # summaries still pending when the command ends
    return handler


def report_error(args, message: str, code: int = 2) -> int:
    """One line on stderr; with --json one JSON object {"error", "command", "exit_status"}."""
    if getattr(args, "json", False):
        print(json.dumps({"error": message, "command": args.command, "exit_status": code}), file=sys.stderr)
    else:
        print(f"slumpwarp {args.command}: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe or a full disk on stdout: reported below, not at exit
        return code
    except (ParameterError, UsageError) as err:
        report_error(args, str(err))
        # zarr's I/O tasks still pending after a failed write (a full disk) are reported by
        # asyncio when the interpreter exits, with tracebacks: noise after the one-line error
        logging.getLogger("asyncio").setLevel(logging.CRITICAL)
        # ... and their coroutines, never awaited once the loop stops, as a RuntimeWarning
        import warnings
        warnings.filterwarnings("ignore", message=r"coroutine .* was never awaited", category=RuntimeWarning)
        return 2
    except KeyboardInterrupt:
        print(f"slumpwarp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `slumpwarp ... | head`: the reader has all it wants
        _drop_stdout()
        return BROKEN_PIPE_STATUS
    except OSError as err:  # the output cannot take more (stdout on a full disk: > /dev/full)
        import errno
        from ..ensemble.storage import WRITE_ERRNOS
        if err.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
            raise
        _drop_stdout()
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        print(f"slumpwarp {args.command}: error: cannot write the output: {WRITE_ERRNOS[err.errno]}{where}",
              file=sys.stderr)
        return 2


def _drop_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush of a closed pipe or a
    full disk adds no second message (issue 19)."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
