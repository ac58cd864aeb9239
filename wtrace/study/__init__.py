"""Layer 8: frames (the ordered primary rays of one image), coherence maps, shadow-ray coherence, Table 1."""
