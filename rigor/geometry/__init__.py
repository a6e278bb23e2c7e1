"""Small pure geometry functions. Conventions: docs/conventions.md (one owner per convention)."""
