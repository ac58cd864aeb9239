"""Layer 7: the Whitted renderer, ``render()``."""
