"""Lints: warnings for rules that are valid but almost certainly not what the author meant.

The checker (:mod:`relplan.lang.check`) finds what makes a domain wrong; the lints find
what makes it behave surprisingly: a `Terminate` rule that keeps its trigger and fires
again after every decision, a rule that can never fire, a goal nothing can reach. They
are warnings with codes ``RP4xx`` (docs/diagnostics.md). Some need the grounded task
(relaxed reachability), so they live after the grounder in the data flow.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, sort_diagnostics
from relplan.lang.load import LoadResult, load_file, load_text
from relplan.lint.lifted import lifted_lints
from relplan.lint.reach import reach_lints


def lint_domain(domain: A.Domain) -> list[Diagnostic]:
    """Every lint warning of a checked domain, in source order."""
    return sort_diagnostics([*lifted_lints(domain), *reach_lints(domain)])


def with_lints(result: LoadResult) -> LoadResult:
    """``result`` with the lint warnings of its domain added (none when it has errors)."""
    if not result.ok or result.domain is None:
        return result
    diags = sort_diagnostics([*result.diagnostics, *lint_domain(result.domain)])
    return LoadResult(result.domain, diags, result.sources)


def lint_file(path: str | Path) -> LoadResult:
    """:func:`relplan.lang.load_file` plus the lints."""
    return with_lints(load_file(path))


def lint_text(
    text: str,
    name: str = "<string>",
    base_dir: str | Path | None = None,
    overlay: Mapping[Path, str] | None = None,
) -> LoadResult:
    """:func:`relplan.lang.load_text` plus the lints."""
    return with_lints(load_text(text, name, base_dir, overlay))


__all__ = ["lint_domain", "lint_file", "lint_text", "with_lints"]
