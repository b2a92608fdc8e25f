"""Registers marths' own blocks in :mod:`marths.registry` (imported once, by the registry itself)."""
