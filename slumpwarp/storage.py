"""Compatibility alias, kept for code written before the layered layout: ``slumpwarp.storage`` is
the module ``slumpwarp.ensemble.storage`` itself (the same object, not a copy), so old imports
such as ``from slumpwarp.storage import open_results`` keep working. The public path, the one the
README, docs/ and the tests use, is ``slumpwarp.ensemble.storage`` (docs/architecture.md)."""

import sys

from .ensemble import storage as _storage

sys.modules[__name__] = _storage
