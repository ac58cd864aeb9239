"""Layer 7, beside rendering: ``RayMeshIntersector``, the trimesh ray engine."""
