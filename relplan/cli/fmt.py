"""`relplan fmt FILE... [--check | --stdout]`: rewrite rules files in the canonical style."""

from __future__ import annotations

from pathlib import Path

import typer

from relplan.atomic import atomic_write_text
from relplan.cli.app import app, err, out
from relplan.lang.diagnostics import Diagnostic, RulesError, render
from relplan.lang.format import formatted
from relplan.lang.load import read_source


def _report(diags: list[Diagnostic], display: str, source: str | None) -> None:
    for d in diags:
        if d.span.file == "<string>":
            d = d.model_copy(update={"span": d.span.model_copy(update={"file": display})})
        err.print(render(d, source), markup=False, highlight=False)


@app.command("fmt")
def fmt(
    files: list[Path] = typer.Argument(..., help="Rules files to format.", show_default=False),
    check: bool = typer.Option(
        False, "--check", help="Change nothing; exit 1 and list the files that would change."
    ),
    stdout: bool = typer.Option(
        False, "--stdout", help="Print the formatted text instead of writing the files."
    ),
) -> None:
    """Rewrite rules files in the canonical style, keeping their comments."""
    if check and stdout:
        err.print("error: --check and --stdout cannot be combined", markup=False)
        raise typer.Exit(2)
    failed: list[str] = []
    changed: list[str] = []
    for path in files:
        display = str(path)
        text, diags = read_source(path, display)
        if text is None:
            _report(diags, display, None)
            failed.append(display)
            continue
        try:
            new = formatted(text, display)
        except RulesError as exc:
            _report(exc.diagnostics, display, text)
            failed.append(display)
            continue
        if stdout:
            out.print(new, end="", markup=False, highlight=False)
            continue
        if new == text:
            continue
        changed.append(display)
        if check:
            out.print(f"would reformat {display}", markup=False)
        else:
            atomic_write_text(path, new)
            out.print(f"reformatted {display}", markup=False)
    if not stdout:
        unchanged = len(files) - len(changed) - len(failed)
        verb = "would be reformatted" if check else "reformatted"
        summary = f"{len(changed)} file(s) {verb}, {unchanged} unchanged"
        if failed:
            summary += f", {len(failed)} with errors"
        err.print(summary, markup=False)
    raise typer.Exit(1 if failed or (check and changed) else 0)
