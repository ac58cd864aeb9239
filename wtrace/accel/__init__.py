"""Layer 5: the ``Bvh`` (build, validate, stats), its 4-wide collapse, device uploads and their caches."""
