"""The top layer: the command line and the interactive viewer."""
