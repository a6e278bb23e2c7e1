"""Backends behind Protocols: predictors, descriptors, maskers (architecture.md §4)."""
