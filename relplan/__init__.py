"""relplan: relational planning with durative, stochastic actions and learned heuristics.

The stages, each a plain library call with a typed result (see docs/):

    relplan.parse_file(path)            text -> checked Domain (or RulesError)
    relplan.ground(domain)              Domain -> GroundTask
    relplan.sim.make_simulator(task)    GroundTask -> batched simulator
    relplan.plan / relplan.learn        planners, datasets, features, ridge heuristics
"""

from relplan.ground import GroundTask, ground
from relplan.lang import (
    Diagnostic,
    Domain,
    RulesError,
    load_file,
    load_text,
    parse_file,
    parse_text,
)

__version__ = "0.1.0"

__all__ = [
    "Diagnostic",
    "Domain",
    "GroundTask",
    "RulesError",
    "__version__",
    "ground",
    "load_file",
    "load_text",
    "parse_file",
    "parse_text",
]
