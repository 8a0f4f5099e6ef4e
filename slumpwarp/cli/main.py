"""The ``slumpwarp`` command. Each subcommand lives in its own module with a
``register(subparsers)`` function; this module only dispatches and turns bad
input into a one-line message with exit status 2."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from ..core.parameters import ParameterError

COMMAND_MODULES = (
    "slumpwarp.cli.solve",
    "slumpwarp.cli.ensemble",
    "slumpwarp.cli.analysis",
    "slumpwarp.cli.bench",
    "slumpwarp.cli.theory",
)


class UsageError(Exception):
    """Bad command-line input found after parsing (exit status 2)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="slumpwarp",
        description="Granular slumps down slopes (Hogg's shallow-layer theory) on GPU and CPU.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log diagnostics to stderr")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe or a full disk on stdout: reported below, not at exit
        return code
    except (ParameterError, UsageError) as err:
        print(f"slumpwarp {args.command}: error: {err}", file=sys.stderr)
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
    except BrokenPipeError:
        _drop_stdout()
        print(f"slumpwarp {args.command}: error: the output was closed early (broken pipe)", file=sys.stderr)
        return 2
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
