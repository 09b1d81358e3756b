"""Simulators: the reference interpreter (the oracle) and the fast batched engine."""
