"""`relplan validate FILE...`: parse and check, report every problem."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from relplan.cli.app import app, out
from relplan.cli.common import Format, print_diagnostics
from relplan.lang.load import load_file
from relplan.lint import lint_file


@app.command()
def validate(
    files: list[Path] = typer.Argument(..., help="Rules files to check.", show_default=False),
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Hide warnings."),
    lint: bool = typer.Option(
        True, "--lint/--no-lint", help="Also run the lints (RP4xx warnings)."
    ),
) -> None:
    """Parse, check and lint rules files; exit 1 if any has an error."""
    reports = []
    any_error = False
    for path in files:
        result = lint_file(path) if lint else load_file(path)
        any_error |= not result.ok
        if format is Format.json:
            reports.append(
                {
                    "file": str(path),
                    "valid": result.ok,
                    "diagnostics": [
                        d.to_json() | {"file": d.span.file} for d in result.diagnostics
                    ],
                }
            )
            continue
        print_diagnostics(result, warnings=not quiet)
        if result.ok and result.domain is not None:
            d = result.domain
            n_warn = sum(not x.is_error for x in result.diagnostics)
            out.print(
                f"{path}: ok: domain {d.name}"
                + (f", problem {d.problem}" if d.problem else "")
                + f": {len(d.types)} types, {len(d.objects)} objects, "
                f"{len(d.predicates)} predicates "
                f"({len(d.activities)} activities), {len(d.decision_rules)} decision rules, "
                f"{len(d.world_rules)} world rules" + (f", {n_warn} warning(s)" if n_warn else ""),
                markup=False,
            )
        else:
            n_err = sum(x.is_error for x in result.diagnostics)
            out.print(f"{path}: {n_err} error(s)", markup=False)
    if format is Format.json:
        out.print(json.dumps(reports, indent=2), markup=False)
    raise typer.Exit(1 if any_error else 0)
