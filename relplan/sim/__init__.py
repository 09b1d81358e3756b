"""Simulators: the reference interpreter (the oracle) and the fast batched engine.

Both implement :class:`relplan.sim.batch.Simulator`; :func:`make_simulator` picks one.
"""

from __future__ import annotations

from relplan.ground.task import GroundTask
from relplan.sim.batch import (
    BatchDraws,
    BatchState,
    RecordingDraws,
    ReferenceBatch,
    RngBatchDraws,
    Simulator,
)
from relplan.sim.engine import FastEngine
from relplan.sim.reference import ChainingError

SIMULATORS = {"fast": FastEngine, "reference": ReferenceBatch}


def make_simulator(task: GroundTask, kind: str = "fast") -> Simulator:
    """The batch simulator for ``task``: ``"fast"`` (numpy, vectorised) or ``"reference"``
    (the readable interpreter, row by row)."""
    try:
        cls = SIMULATORS[kind]
    except KeyError:
        raise ValueError(
            f"unknown simulator `{kind}`; choose one of {', '.join(SIMULATORS)}"
        ) from None
    return cls(task)


__all__ = [
    "SIMULATORS",
    "BatchDraws",
    "BatchState",
    "ChainingError",
    "FastEngine",
    "RecordingDraws",
    "ReferenceBatch",
    "RngBatchDraws",
    "Simulator",
    "make_simulator",
]
