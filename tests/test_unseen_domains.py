"""benchmarks/unseen: the domains the planner was not tuned for load, ground, and are all
in the README's table (so that a change to the planner can be tried on each)."""

from __future__ import annotations

from pathlib import Path

import pytest

from relplan.ground import ground
from relplan.lang.load import load_file

UNSEEN = Path(__file__).resolve().parents[1] / "benchmarks" / "unseen"
FILES = sorted(UNSEEN.glob("*.rules"))


def test_there_are_unseen_domains_and_the_readme_lists_each():
    assert len(FILES) >= 10
    table = (UNSEEN / "README.md").read_text()
    for f in FILES:
        assert f"| {f.stem} |" in table, f.name


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_an_unseen_domain_loads_and_grounds(path: Path):
    result = load_file(path)
    assert result.domain is not None, [d.headline() for d in result.diagnostics]
    assert not [d.headline() for d in result.diagnostics if d.is_error]
    task = ground(result.domain)
    assert task.n_decisions > 1
