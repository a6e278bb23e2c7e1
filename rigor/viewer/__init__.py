"""``rigor view``: an interactive 3D view of a run directory in the browser (viser)."""
