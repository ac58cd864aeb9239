"""The documented path ``wtrace.cli``: the very module ``wtrace.app.cli`` (moved there; see docs/layout.md)."""

import sys

from .app import cli as _module

sys.modules[__name__] = _module
