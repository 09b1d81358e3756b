"""`relplan import-rai FILE.g [-o FILE.rules]`: convert a rai FOL_World file."""

from __future__ import annotations

from pathlib import Path

import typer

from relplan.atomic import atomic_write_text
from relplan.cli.app import app, err, out
from relplan.interop.rai import RaiImportError, convert_file
from relplan.lang.diagnostics import render


@app.command("import-rai")
def import_rai(
    file: Path = typer.Argument(..., help="The rai file (.g or .fol).", show_default=False),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="Where to write the .rules file (default: print it)."
    ),
    name: str | None = typer.Option(None, "--name", help="Domain name (default: the file's stem)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Hide warnings."),
) -> None:
    """Convert a rai FOL_World rule file to a .rules file; exit 1 if it cannot be mapped."""
    try:
        conv = convert_file(file, domain_name=name)
    except RaiImportError as exc:
        for d in exc.diagnostics:
            if d.is_error or not quiet:
                err.print(render(d, exc.sources.get(d.span.file)), markup=False, highlight=False)
        n = sum(d.is_error for d in exc.diagnostics)
        err.print(f"{file}: {n} error(s); nothing written", markup=False)
        raise typer.Exit(1) from None
    if not quiet:
        for d in conv.warnings:
            err.print(render(d, conv.sources.get(d.span.file)), markup=False, highlight=False)
    if output is None:
        out.print(conv.text, end="", markup=False, highlight=False)
        return
    if output.is_dir():
        output = output / f"{file.stem}.rules"
    if not output.parent.is_dir():
        err.print(f"error: the folder of `{output}` does not exist", markup=False)
        raise typer.Exit(1)
    try:
        atomic_write_text(output, conv.text)
    except OSError as exc:
        err.print(f"error: cannot write `{output}`: {exc.strerror}", markup=False)
        raise typer.Exit(1) from None
    n_warn = len(conv.warnings)
    err.print(
        f"{file}: wrote {output} (domain {conv.domain_name}"
        + (f", {n_warn} warning(s)" if n_warn else "")
        + ")",
        markup=False,
    )
