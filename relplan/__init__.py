"""relplan: relational planning with durative, stochastic actions and learned heuristics."""

from relplan.lang import Diagnostic, Domain, RulesError, load_file, load_text, parse_file, parse_text

__version__ = "0.1.0"

__all__ = [
    "Diagnostic",
    "Domain",
    "RulesError",
    "__version__",
    "load_file",
    "load_text",
    "parse_file",
    "parse_text",
]
