"""The documentation site builds with `mkdocs build --strict` (a broken link, a page left
out of the nav or a docstring the API page cannot render fails), and its ```rules blocks
are highlighted by relplan's lexer. mkdocs comes with the test extra (through `docs`)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("mkdocs", reason="the docs extra is not installed")


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml")]
        + ["-d", str(site)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    tutorial = (site / "tutorial" / "index.html").read_text("utf-8")
    # The garden domain's literals: predicate names as Name.Function tokens of the lexer.
    assert re.search(r'<span class="nf">thirsty</span>', tutorial)
    assert '<span class="kd">DecisionRule</span>' in tutorial
    api = (site / "api" / "index.html").read_text("utf-8")
    assert "lint_file" in api and "load_text" in api
    assert (site / "editor" / "index.html").is_file()
