"""Warp kernels: BVH build, ray/box and ray/triangle tests, traversal."""
