"""The ``localize`` stage: the walk in the floor-plan frame (levelling, initial alignment, a robust 2D rigid
registration of the cloud's wall slice to the plan's distance transform) and the per-block plan constraints of
``graph.floorplan_factors`` (beyond the paper; docs/localization.md)."""
