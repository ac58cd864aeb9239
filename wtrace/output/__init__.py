"""Layer 9: output files, PNG, pyvista pictures, colour maps, the headless GL probe. Reads results, never traces."""
