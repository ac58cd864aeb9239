"""``python -m wtrace.bench``: the same as ``wtrace bench``."""

import sys

from .cli import main

sys.exit(main())
