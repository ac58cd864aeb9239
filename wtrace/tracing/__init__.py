"""Layer 6: closest-hit (``closest``), multi-hit, tile packets and shadow rays over a ``Bvh`` and arrays; their result types."""
