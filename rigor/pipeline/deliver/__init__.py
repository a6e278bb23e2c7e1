"""Deliverables of a finished run directory for other tools (``rigor export``): the benchmark's TUM file,
a COLMAP model, a nerfstudio dataset, LAS/LAZ and E57 clouds (docs/exports.md)."""
