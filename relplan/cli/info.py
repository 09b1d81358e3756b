"""`relplan info`: the version, the rollout engine, BLAS and the cache directories."""

from __future__ import annotations

import json

import typer

from relplan.cli.app import app, out
from relplan.cli.common import Format


@app.command("info")
def info_command(
    format: Format = typer.Option(Format.text, "--format", help="text or json."),
) -> None:
    """Print the version, the rollout engine (numba, or the numpy fallback when numba cannot
    be imported), the BLAS numpy uses, the numba cache directory of the compiled rollout
    kernel and the relplan cache directory (default models and their training data)."""
    from relplan.about import about

    facts = about()
    if format is Format.json:
        out.print(json.dumps(facts, indent=2), markup=False)
        return
    engine = facts["engine"]
    if facts["numba_missing_reason"]:
        engine += f" (numba cannot be imported: {facts['numba_missing_reason']})"
    if facts["numba_cache"]:
        n = facts["numba_cache_entries"]
        state = f"{n} compiled functions" if n else "empty: `relplan warmup` compiles the kernel"
        cache = f"{facts['numba_cache']} ({state})"
    else:
        cache = "none (no numba)"
    lines = [
        f"relplan {facts['relplan']} ({facts['location']})",
        f"python: {facts['python']}",
        f"engine: {engine}",
        f"numpy: {facts['numpy']}, BLAS: {facts['blas']}",
        f"cores: {facts['cores']}",
        f"numba cache: {cache}",
        f"relplan cache: {facts['relplan_cache']}",
    ]
    out.print("\n".join(lines), markup=False)
