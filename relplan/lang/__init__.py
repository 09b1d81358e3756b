"""The .rules language: grammar, typed AST, checker, formatter."""

from relplan.lang.ast import Domain, RulesFile, Span
from relplan.lang.diagnostics import Diagnostic, RulesError, Severity
from relplan.lang.load import LoadResult, load_file, load_text, parse_file, parse_text

__all__ = [
    "Diagnostic",
    "Domain",
    "LoadResult",
    "RulesError",
    "RulesFile",
    "Severity",
    "Span",
    "load_file",
    "load_text",
    "parse_file",
    "parse_text",
]
