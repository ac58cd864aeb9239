"""Layer 5: the ``Bvh`` (build, validate, stats), its wide (8-child) collapse, device uploads and their caches."""
