"""`relplan export-pddl FILE -o DIR`: write domain.pddl and problem.pddl."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer

from relplan.atomic import atomic_write_text
from relplan.cli.app import app, err, fail
from relplan.cli.common import load_or_exit
from relplan.interop.pddl import ExportError, export_pddl


class Flavor(StrEnum):
    full = "full"
    strips = "strips"


@app.command("export-pddl")
def export_pddl_command(
    file: Path = typer.Argument(..., help="The rules file to export.", show_default=False),
    output: Path = typer.Option(
        ..., "--output", "-o", help="Folder for domain.pddl and problem.pddl."
    ),
    flavor: Flavor = typer.Option(
        Flavor.full,
        "--flavor",
        help="full: negative preconditions, equality, ADL, durative actions; "
        "strips: plain typed STRIPS (for pyperplan and the like).",
    ),
) -> None:
    """Export a domain as PDDL; exit 1 if the flavour cannot express it."""
    domain = load_or_exit(file)
    try:
        exported = export_pddl(domain, flavor.value)
    except ExportError as exc:
        raise fail(f"{file}: {exc.message}", exc.hint) from None
    if output.exists() and not output.is_dir():
        raise fail(f"`{output}` is a file, not a folder", "give a folder for the two .pddl files")
    try:
        output.mkdir(parents=True, exist_ok=True)
        atomic_write_text(output / "domain.pddl", exported.domain)
        atomic_write_text(output / "problem.pddl", exported.problem)
    except OSError as exc:
        raise fail(f"cannot write into `{output}`: {exc.strerror}") from None
    for note in exported.notes:
        err.print(f"note: {note}", markup=False, highlight=False)
    kind = "PDDL 2.1 durative actions" if exported.durative else f"{flavor.value} PDDL"
    err.print(
        f"{file}: wrote {output / 'domain.pddl'} and {output / 'problem.pddl'} "
        f"({kind}, {len(exported.actions)} actions)",
        markup=False,
    )
