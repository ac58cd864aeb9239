"""``python -m wtrace``."""

import sys

from .cli import main

sys.exit(main())
