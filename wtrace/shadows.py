"""The documented path ``wtrace.shadows``: the very module ``wtrace.tracing.shadows`` (moved there; see docs/layout.md)."""

import sys

from .tracing import shadows as _module

sys.modules[__name__] = _module
