"""A diagnostic code's explanation, from docs/diagnostics.md (its `### RPxxx` section)."""

from __future__ import annotations

import re
from functools import cache
from importlib import resources
from pathlib import Path

CODE = re.compile(r"RP\d{3}")


@cache
def _doc_text() -> str:
    """docs/diagnostics.md, from the installed package or, in a checkout, from docs/."""
    try:
        return (resources.files("relplan") / "docs" / "diagnostics.md").read_text("utf-8")
    except (FileNotFoundError, OSError):
        repo = Path(__file__).resolve().parents[2] / "docs" / "diagnostics.md"
        try:
            return repo.read_text("utf-8")
        except OSError:
            return ""


@cache
def sections() -> dict[str, str]:
    """Each code's section as Markdown, without its heading."""
    out: dict[str, str] = {}
    text = _doc_text()
    heads = list(re.finditer(r"^(#{2,3}) (RP\d{3})?.*$", text, re.MULTILINE))
    for i, m in enumerate(heads):
        code = m.group(2)
        if not code:
            continue
        end = heads[i + 1].start() if i + 1 < len(heads) else len(text)
        out[code] = text[m.end() : end].strip()
    return out


def explain(code: str) -> str | None:
    """The documentation of ``code`` (Markdown), or None when it is not documented."""
    body = sections().get(code)
    if body is None:
        return None
    return f"**{code}** ({'warning' if _is_warning(code) else 'error'})\n\n{body}"


def _is_warning(code: str) -> bool:
    return f"### {code} (warning)" in _doc_text()
