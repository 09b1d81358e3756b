"""A scripted Neovim session with editors/nvim/relplan.lua (the set-up docs/editor.md
gives): the server starts, an arity mistake shows as a diagnostic, hover and go to
definition answer. Skipped where Neovim is not installed (`apt-get install neovim`)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from lspclient import server_command

ROOT = Path(__file__).resolve().parents[1]
NVIM = shutil.which("nvim")


def _nvim(
    file: Path, server: str, script: Path, out: Path, env: dict[str, str], timeout: int
) -> dict:
    """Open ``file`` in headless Neovim with editors/nvim/relplan.lua, the language server
    command ``server`` (a Lua table), run ``script``; the JSON it wrote to ``out``."""
    assert NVIM is not None
    proc = subprocess.run(
        [NVIM, "--headless", "-u", str(ROOT / "editors" / "nvim" / "relplan.lua")]
        + ["--cmd", f"lua vim.g.relplan_cmd = {server}", str(file), "-c", f"luafile {script}"],
        env={**os.environ, "RELPLAN_NVIM_OUT": str(out), **env},
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=file.parent,
    )
    assert out.exists(), (proc.stdout, proc.stderr)
    return json.loads(out.read_text())


@pytest.mark.skipif(NVIM is None, reason="Neovim is not installed")
def test_neovim_shows_the_diagnostic_and_answers_hover(tmp_path: Path) -> None:
    text = (ROOT / "domains" / "toolbox.rules").read_text()
    bad = text.replace(
        "{ (graspingscrew X)! (free X) (busy X)! }", "{ (graspingscrew X)! (free X X) (busy X)! }"
    )
    f = tmp_path / "toolbox.rules"
    f.write_text(bad)
    at = bad.index("(hasscrew X) (held Y)") + 2
    line = bad.count("\n", 0, at)
    col = at - (bad.rfind("\n", 0, at) + 1)
    out = tmp_path / "out.json"
    cmd = "{" + ", ".join(json.dumps(c) for c in server_command()) + "}"
    seen = _nvim(
        f,
        cmd,
        ROOT / "editors" / "nvim" / "check.lua",
        out,
        {"RELPLAN_NVIM_HOVER": f"{line}:{col}"},
        timeout=180,
    )
    assert seen["waited"], seen
    (d,) = [d for d in seen["diagnostics"] if d["code"] == "RP105"]
    at = bad.index("(free X X)")
    assert d["line"] == bad.count("\n", 0, at)
    assert d["col"] == at - (bad.rfind("\n", 0, at) + 1)
    assert "predicate (hasscrew agent)" in seen["hover"]
    assert seen["definition"]["uri"] == f.resolve().as_uri()
    decl = bad.index("(hasscrew agent)") + 1
    assert seen["definition"]["range"]["start"]["line"] == bad.count("\n", 0, decl)


@pytest.mark.skipif(NVIM is None, reason="Neovim is not installed")
def test_neovim_highlights_the_random_duration_families(tmp_path: Path) -> None:
    """relplan.lua's syntax gives every family of relplan.lang.durations.FAMILIES, after a
    literal's `=`, the group rulesFamily, and the `p` of `p=[...]` rulesProbabilities."""
    from relplan.lang.durations import FAMILIES

    f = tmp_path / "d.rules"
    lines = [f"  {{ (act{i} X)={fam.example} }}\n" for i, fam in enumerate(FAMILIES.values())]
    f.write_text("".join(lines))
    out = tmp_path / "groups.json"
    script = tmp_path / "groups.lua"
    script.write_text(
        """vim.wait(1000, function() return vim.fn.synID(1, 1, 1) ~= -1 and
  vim.fn.execute("syntax list"):find("rulesFamily") ~= nil end, 50)
local out = {}
local function at(pat, offset)
  vim.fn.cursor(1, 1)
  local l = vim.fn.search(pat, "c")
  return vim.fn.synIDattr(vim.fn.synID(l, vim.fn.col(".") + offset, 1), "name")
end
for _, name in ipairs(vim.fn.json_decode(vim.env.RELPLAN_FAMILIES)) do
  out[name] = at("=" .. name .. "(", 1)
end
out.p = at("p=\\\\[", 0)
local f = io.open(vim.env.RELPLAN_NVIM_OUT, "w")
f:write(vim.fn.json_encode(out))
f:close()
vim.cmd("qa!")
"""
    )
    groups = _nvim(
        f, "{'true'}", script, out, {"RELPLAN_FAMILIES": json.dumps(list(FAMILIES))}, timeout=120
    )
    assert groups == {**{name: "rulesFamily" for name in FAMILIES}, "p": "rulesProbabilities"}
