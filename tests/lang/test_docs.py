"""The language docs stay true: every diagnostic code is documented, examples parse."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from relplan.lang import load_text
from relplan.lang.format import format_text

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
CODE = re.compile(r'"(RP\d{3})"')


def _codes_in_source() -> set[str]:
    return {c for p in (ROOT / "relplan").rglob("*.py") for c in CODE.findall(p.read_text())}


def test_every_emitted_code_is_documented() -> None:
    doc = (DOCS / "diagnostics.md").read_text("utf-8")
    documented = set(re.findall(r"^### (RP\d{3})", doc, re.MULTILINE))
    in_table = set(re.findall(r"^\| \[(RP\d{3})\]", doc, re.MULTILINE))
    codes = _codes_in_source()
    assert len(codes) > 30
    assert codes <= documented, f"undocumented: {sorted(codes - documented)}"
    assert codes <= in_table, f"missing from the table: {sorted(codes - in_table)}"
    assert documented <= codes, f"documented but never emitted: {sorted(documented - codes)}"


def _rules_blocks(name: str) -> list[str]:
    text = (DOCS / name).read_text("utf-8")
    return re.findall(r"```rules\n(.*?)```", text, re.DOTALL)


@pytest.mark.parametrize("name", ["language.md", "tutorial.md"])
def test_complete_examples_in_the_docs_validate(name: str) -> None:
    """Blocks fenced as ```rules with a `domain` and a `goal` line are whole domains."""
    whole = [
        b
        for b in _rules_blocks(name)
        if re.search(r"^domain ", b, re.MULTILINE) and re.search(r"^goal ", b, re.MULTILINE)
    ]
    assert whole, f"{name} has no complete example"
    for block in whole:
        result = load_text(block, name, base_dir=ROOT / "domains")
        assert result.ok, [d.headline() for d in result.errors]
        assert format_text(block) == block, "doc examples are in the canonical format"
