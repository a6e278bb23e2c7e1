"""The ``fuse`` stage: owner-point fusion (fusion.py) and occupancy cleanup (cleanup.py), paper §3.7."""
