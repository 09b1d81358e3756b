"""The typer application object; each command lives in its own module of this package."""

from __future__ import annotations

import typer
from rich.console import Console

app = typer.Typer(
    name="relplan",
    help="Relational planning with durative, stochastic actions and learned heuristics.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Results go to stdout, diagnostics and progress to stderr.
out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)


def fail(message: str, hint: str = "", code: int = 1) -> typer.Exit:
    """Print a one-line error (and hint) to stderr and return the Exit to raise."""
    err.print(f"[bold red]error[/]: {message}", markup=True, highlight=False)
    if hint:
        err.print(f"    hint: {hint}", markup=False)
    return typer.Exit(code)


def _version(value: bool) -> None:
    if value:
        from relplan import __version__

        out.print(f"relplan {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Relational planning with durative, stochastic actions and learned heuristics."""
