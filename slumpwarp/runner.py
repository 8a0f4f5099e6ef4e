"""Compatibility alias, kept for code written before the layered layout: ``slumpwarp.runner`` is
the module ``slumpwarp.ensemble.runner`` itself (the same object, not a copy), so old imports such
as ``from slumpwarp.runner import run_ensemble`` keep working. The public path, the one the
README, docs/ and the tests use, is ``slumpwarp.ensemble.runner`` (docs/architecture.md)."""

import sys

from .ensemble import runner as _runner

sys.modules[__name__] = _runner
