"""Grounding: typed substitution, static evaluation, relaxed reachability.

Importing the package is cheap (the task's data types); the grounder, which needs the
language package, is imported on the first call of :func:`ground` or use of its names.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from relplan.ground.task import (
    DEFAULT_MAX_GROUNDINGS,
    Conjunction,
    Effect,
    GroundRule,
    GroundTask,
    Options,
    RewardTerm,
)

if TYPE_CHECKING:
    from relplan.ground.grounder import GroundingError, domain_hash
    from relplan.lang.ast import Domain


def ground(domain: Domain, max_groundings: int = DEFAULT_MAX_GROUNDINGS) -> GroundTask:
    """Ground a checked domain. Raises :class:`GroundingError` past ``max_groundings``."""
    from relplan.ground.grounder import ground as ground_domain

    return ground_domain(domain, max_groundings)


_LAZY = {"GroundingError", "domain_hash"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("relplan.ground.grounder"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_MAX_GROUNDINGS",
    "Conjunction",
    "Effect",
    "GroundRule",
    "GroundTask",
    "GroundingError",
    "Options",
    "RewardTerm",
    "domain_hash",
    "ground",
]
