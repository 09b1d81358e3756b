"""Interoperability: import rai FOL_World files, export PDDL."""
