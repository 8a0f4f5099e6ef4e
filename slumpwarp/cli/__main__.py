"""``python -m slumpwarp.cli``: the ``slumpwarp`` command."""

import sys

from .main import main

sys.exit(main())
