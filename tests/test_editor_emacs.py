"""A scripted Emacs session (batch) with editors/emacs/relplan.el and eglot, the set-up
docs/editor.md gives: the server starts and the arity mistake shows at its place.
Skipped where Emacs or eglot is missing (Debian: `apt-get install emacs-nox elpa-eglot`)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from lspclient import server_command

ROOT = Path(__file__).resolve().parents[1]
EMACS = shutil.which("emacs")


def _has_eglot() -> bool:
    if EMACS is None:
        return False
    proc = subprocess.run(
        [EMACS, "--batch", "--eval", "(kill-emacs (if (require 'eglot nil t) 0 1))"],
        capture_output=True,
        timeout=120,
    )
    return proc.returncode == 0


@pytest.mark.skipif(not _has_eglot(), reason="Emacs with eglot is not installed")
def test_emacs_eglot_shows_the_diagnostic(tmp_path: Path) -> None:
    text = (ROOT / "domains" / "toolbox.rules").read_text()
    bad = text.replace(
        "{ (graspingscrew X)! (free X) (busy X)! }", "{ (graspingscrew X)! (free X X) (busy X)! }"
    )
    f = tmp_path / "toolbox.rules"
    f.write_text(bad)
    out = tmp_path / "out.txt"
    emacs_dir = ROOT / "editors" / "emacs"
    assert EMACS is not None
    proc = subprocess.run(
        [EMACS, "--batch", "-l", str(emacs_dir / "relplan.el"), "-l", str(emacs_dir / "check.el")]
        + [str(f)],
        env={
            **os.environ,
            "HOME": str(tmp_path),
            "RELPLAN_EMACS_OUT": str(out),
            "RELPLAN_EMACS_CMD": "\t".join(server_command()),
        },
        capture_output=True,
        text=True,
        timeout=240,
        cwd=tmp_path,
    )
    assert out.exists(), (proc.stdout, proc.stderr)
    lines = [ln for ln in out.read_text().splitlines() if "RP105" in ln]
    at = bad.index("(free X X)")
    where = f"{bad.count(chr(10), 0, at) + 1}:{at - (bad.rfind(chr(10), 0, at) + 1)}"
    assert len(lines) == 1, out.read_text()
    assert lines[0].startswith(where + "\t")
    assert "`free` takes 1 argument(s), (free X X) has 2" in lines[0]


@pytest.mark.skipif(not _has_eglot(), reason="Emacs with eglot is not installed")
def test_emacs_highlights_the_random_duration_families(tmp_path: Path) -> None:
    """relplan-rules-mode gives every family of relplan.lang.durations.FAMILIES, after a
    literal's `=`, the builtin face, and the `p` of `p=[...]` the keyword face."""
    from relplan.lang.durations import FAMILIES

    f = tmp_path / "d.rules"
    f.write_text(
        "".join(f"  {{ (act{i} X)={fam.example} }}\n" for i, fam in enumerate(FAMILIES.values()))
    )
    script = tmp_path / "faces.el"
    script.write_text(
        """(find-file (car (last command-line-args)))
(font-lock-ensure)
(dolist (name (split-string (getenv "RELPLAN_FAMILIES")))
  (goto-char (point-min))
  (re-search-forward (concat "=" name "("))
  (princ (format "%s %s\\n" name (get-text-property (1+ (match-beginning 0)) 'face))))
(goto-char (point-min))
(re-search-forward "p=\\\\[")
(princ (format "p %s\\n" (get-text-property (match-beginning 0) 'face)))
(kill-emacs 0)
"""
    )
    assert EMACS is not None
    proc = subprocess.run(
        [EMACS, "--batch", "-l", str(ROOT / "editors" / "emacs" / "relplan.el")]
        + ["-l", str(script), str(f)],
        env={**os.environ, "HOME": str(tmp_path), "RELPLAN_FAMILIES": " ".join(FAMILIES)},
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    faces = dict(line.split() for line in proc.stdout.splitlines() if line.strip())
    assert faces == {
        **{name: "font-lock-builtin-face" for name in FAMILIES},
        "p": "font-lock-keyword-face",
    }, (
        proc.stdout,
        proc.stderr,
    )
