"""Backends behind Protocols: predictors, descriptors, maskers (docs/architecture.md §4)."""
