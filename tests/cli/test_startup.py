"""Start-up: `relplan --help` and `relplan validate` import only what they need, every
command is listed without importing its module and loads when used, and the library
never imports the CLI."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
from testsupport import DOMAINS, ROOT, runner

from relplan.cli import COMMANDS, app

HEAVY = ("numba", "scipy", "matplotlib", "relplan.learn", "relplan.plan", "relplan.sim")


def _imported_after(argv: list[str]) -> dict[str, object]:
    """Run the real entry point with ``argv`` in a fresh interpreter; report its exit code
    and which of HEAVY (and the language package) it imported."""
    code = (
        "import json, sys\n"
        "from relplan.cli import main\n"
        f"sys.argv = ['relplan', *{argv!r}]\n"
        "try:\n"
        "    main()\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        "else:\n"
        "    code = 0\n"
        f"mods = [m for m in {HEAVY + ('pydantic', 'relplan.lang')!r} if m in sys.modules]\n"
        "sys.stderr.write('MODULES ' + json.dumps({'code': code, 'modules': mods}) + '\\n')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    line = [s for s in proc.stderr.splitlines() if s.startswith("MODULES ")]
    assert line, proc.stderr
    return json.loads(line[-1].removeprefix("MODULES "))


def test_help_imports_neither_numba_nor_scipy_nor_the_library() -> None:
    report = _imported_after(["--help"])
    assert report == {"code": 0, "modules": []}


def test_import_of_the_cli_is_light() -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, relplan.cli; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('numba', 'scipy', 'matplotlib', 'pydantic', 'lark')))",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_validate_imports_the_language_only() -> None:
    report = _imported_after(["validate", str(DOMAINS / "toolbox.rules")])
    assert report == {"code": 0, "modules": ["pydantic", "relplan.lang"]}


def test_simulate_imports_the_engine_only() -> None:
    """`relplan simulate` pays for the language, the grounder and the engine, not for the
    planners, the learning package or matplotlib (numba imports scipy itself: its BLAS
    check; the numpy engine's sparse products use scipy too)."""
    report = _imported_after(
        ["simulate", str(DOMAINS / "toolbox-horizon.rules"), "-n", "2", "--engine", "fast"]
    )
    assert report == {
        "code": 0,
        "modules": ["numba", "scipy", "relplan.sim", "pydantic", "relplan.lang"],
    }


def test_every_listed_command_loads_and_has_its_module() -> None:
    group = typer.main.get_command(app)
    assert list(group.commands) == list(COMMANDS)
    for name, (module, line) in COMMANDS.items():
        assert (ROOT / "relplan" / "cli" / f"{module}.py").is_file(), name
        command = group.load(name)
        assert command.callback is not None, name
        assert command.short_help == line
        # a one-liner that fits the listing beside the longest name
        assert len(line) <= 80 and "\n" not in line, name


def test_every_command_module_is_listed() -> None:
    """A module of relplan/cli that registers a command must have its line in COMMANDS
    (else `relplan --help` would not list it and `relplan NAME` would not find it)."""
    registered: dict[str, str] = {}
    for path in sorted((ROOT / "relplan" / "cli").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if not isinstance(node, ast.FunctionDef):
                continue
            for dec in node.decorator_list:
                if (
                    isinstance(dec, ast.Call)
                    and isinstance(dec.func, ast.Attribute)
                    and dec.func.attr == "command"
                ):
                    name = (
                        dec.args[0].value
                        if dec.args and isinstance(dec.args[0], ast.Constant)
                        else node.name.replace("_", "-")
                    )
                    registered[name] = path.stem
    assert registered == {name: module for name, (module, _) in COMMANDS.items()}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_prints_its_own_help(name: str) -> None:
    result = runner.invoke(app, [name, "--help"], catch_exceptions=False)
    assert result.exit_code == 0
    assert f"relplan {name}" in result.output and "Usage" in result.output


def test_root_help_lists_every_command() -> None:
    result = runner.invoke(app, ["--help"], catch_exceptions=False, env={"COLUMNS": "120"})
    assert result.exit_code == 0
    for name, (_, line) in COMMANDS.items():
        assert name in result.output and line in result.output


def test_unknown_command_is_an_error() -> None:
    result = runner.invoke(app, ["sovle", "x.rules"], catch_exceptions=False)
    assert result.exit_code == 2
    assert "No such command 'sovle'" in result.output


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_the_library_never_imports_the_cli() -> None:
    """Data flows one way: the CLI uses the library; notices reach it through logging."""
    offenders = []
    for path in sorted((ROOT / "relplan").rglob("*.py")):
        if "cli" in path.relative_to(ROOT / "relplan").parts[:-1]:
            continue
        bad = [n for n in _imports(path) if n == "relplan.cli" or n.startswith("relplan.cli.")]
        if bad:
            offenders.append(f"{path.relative_to(ROOT)}: {', '.join(sorted(bad))}")
    assert offenders == []
