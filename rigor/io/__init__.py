"""Input and output: captures, artifact store, PLY, TUM."""
