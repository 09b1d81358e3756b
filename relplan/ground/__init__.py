"""Grounding: typed substitution, static evaluation, relaxed reachability."""

from relplan.ground.grounder import DEFAULT_MAX_GROUNDINGS, GroundingError, domain_hash, ground
from relplan.ground.task import Conjunction, Effect, GroundRule, GroundTask, Options, RewardTerm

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
