"""Layer 2: the pinhole camera and the pixel traversal orders (numpy only, no Warp)."""
