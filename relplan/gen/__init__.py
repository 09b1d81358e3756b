"""Generators of .rules task families (text in, nothing run)."""
