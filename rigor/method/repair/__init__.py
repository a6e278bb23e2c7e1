"""The ``repair`` stage: rig fit of each panorama's four views and overlap validation (paper §3.3)."""
