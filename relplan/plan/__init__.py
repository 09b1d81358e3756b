"""Planners and the exact solver (each in its own module; import what you use)."""
