"""Layer 1, the lowest: limits and constants, the switch set, memory estimates, threads, read-only state, Warp set-up. Imports nothing of wtrace."""
