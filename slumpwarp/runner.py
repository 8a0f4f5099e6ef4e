"""Compatibility alias: ``slumpwarp.runner`` is ``slumpwarp.ensemble.runner`` (the module moved in
the layered layout; this name keeps old imports such as ``from slumpwarp.runner import ...``
working). New code imports ``slumpwarp.ensemble.runner``."""

import sys

from .ensemble import runner as _runner

sys.modules[__name__] = _runner
