"""`relplan lsp`: the language server for `.rules` files, over stdio."""

from __future__ import annotations

import typer

from relplan.cli.app import app, fail


@app.command("lsp")
def lsp(
    stdio: bool = typer.Option(
        True, "--stdio", help="Talk LSP over stdin/stdout (the only transport; editors pass it)."
    ),
) -> None:
    """Run the language server for .rules files over stdio (extra lsp)."""
    try:
        from relplan.lsp.server import serve
    except ImportError as exc:
        missing = (exc.name or "pygls").split(".")[0]
        raise fail(
            f"relplan lsp needs pygls and lsprotocol ({missing} is not installed)",
            "install the extra: pip install 'relplan[lsp]'",
        ) from None
    serve()
