"""The documented path ``wtrace.device``: the very module ``wtrace.accel.device`` (moved there; see docs/layout.md)."""

import sys

from .accel import device as _module

sys.modules[__name__] = _module
