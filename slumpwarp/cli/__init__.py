"""The ``slumpwarp`` command: ``main`` dispatches, and each command group has its own module
with a ``register(subparsers)`` function (``solve``, ``ensemble``, ``analysis``, ``bench``,
``theory``); argument parsing and output only.

May import anything in ``slumpwarp``; nothing in ``slumpwarp`` imports it.
"""

from .main import UsageError, build_parser, main

__all__ = ["UsageError", "build_parser", "main"]
