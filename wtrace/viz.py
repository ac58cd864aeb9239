"""The documented path ``wtrace.viz``: the very module ``wtrace.output.viz`` (moved there; see docs/layout.md)."""

import sys

from .output import viz as _module

sys.modules[__name__] = _module
