"""relplan: relational planning with durative, stochastic actions and learned heuristics.

The stages, each a plain library call with a typed result (see docs/):

    relplan.parse_file(path)            text -> checked Domain (or RulesError)
    relplan.ground(domain)              Domain -> GroundTask
    relplan.sim.make_simulator(task)    GroundTask -> batched simulator
    relplan.plan / relplan.learn        planners, datasets, features, ridge heuristics

``import relplan`` is cheap: the language package (pydantic, lark) is imported when one of
its names is first used, so that ``relplan --help`` starts at once.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from relplan.ground import GroundTask, ground

if TYPE_CHECKING:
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

_FROM_LANG = {
    "Diagnostic",
    "Domain",
    "RulesError",
    "load_file",
    "load_text",
    "parse_file",
    "parse_text",
}


def __getattr__(name: str) -> Any:
    if name in _FROM_LANG:
        return getattr(importlib.import_module("relplan.lang"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
