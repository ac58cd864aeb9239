"""The one definition of a result's traversal ``steps`` (interior nodes + leaves + triangle tests)."""

from __future__ import annotations

import numpy as np

__all__ = ["TraversalSteps"]


class TraversalSteps:
    """Mixin for a result that holds ``nodes``, ``leaves`` and ``tests`` int32 counter arrays of one shape.

    Every result type (``Hits``, ``Shadows`` and the three coherence results)
    counts a ray's work the same way, so the sum lives here once.
    """

    @property
    def steps(self) -> np.ndarray:
        """int32 traversal steps per ray (the counters' shape): interior nodes + leaves + triangle tests."""
        return self.nodes + self.leaves + self.tests  # type: ignore[attr-defined]
