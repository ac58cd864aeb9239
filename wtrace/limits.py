"""The documented path ``wtrace.limits``: the very module ``wtrace.base.limits`` (moved there; see docs/layout.md)."""

import sys

from .base import limits as _module

sys.modules[__name__] = _module
