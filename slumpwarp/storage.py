"""Compatibility alias: ``slumpwarp.storage`` is ``slumpwarp.ensemble.storage`` (the module moved in
the layered layout; this name keeps old imports such as ``from slumpwarp.storage import ...``
working). New code imports ``slumpwarp.ensemble.storage``."""

import sys

from .ensemble import storage as _storage

sys.modules[__name__] = _storage
