"""The typer application object; each command lives in its own module of this package.

The command modules are imported when their command runs (or prints its own help), not
when the application starts: ``relplan --help`` lists them from :data:`COMMANDS` without
importing numba, scipy, matplotlib, pydantic or the planners.
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

import typer
import typer.main
from rich.console import Console
from typer.core import TyperCommand, TyperGroup

# command name -> (module in relplan.cli, the one line `relplan --help` lists it with).
# A new command: a module that registers it with @app.command, and a line here.
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("validate", "Parse, check and lint rules files; exit 1 if any has an error."),
    "ground": ("ground", "Ground a task and print its fact and rule-instance counts."),
    "simulate": ("simulate", "Run random-policy episodes in the fast engine and summarise them."),
    "fmt": ("fmt", "Rewrite rules files in the canonical style, keeping their comments."),
    "run": ("run", "Run episodes of a planner; print success rate, steps, dead ends, return."),
    "collect": ("collect", "Run the mc planner and write one record per visited state."),
    "fit": ("fit", "Fit a ridge model with the thesis's features; write the model files."),
    "evaluate": ("evaluate", "Compare heuristics with the exact optimal values V*."),
    "experiment": ("experiment", "Run an experiment (datasets, fits, planning runs); resumable."),
    "import-rai": ("import_rai", "Convert a rai FOL_World rule file to a .rules file."),
    "solve": ("solve", "Compute the exact optimum of a small domain and an optimal decision."),
    "export-pddl": ("export_pddl", "Export a domain as PDDL."),
    "info": ("info", "Print the version, the rollout engine, BLAS and the cache directories."),
    "warmup": ("warmup", "Compile the rollout kernel into numba's cache, once per install."),
    "lsp": ("lsp", "Run the language server for .rules files over stdio (extra lsp)."),
}


class _Unloaded(TyperCommand):
    """Stands in for a command whose module is not imported yet: it has a name and the
    one-line help of :data:`COMMANDS`, enough for the group's help listing."""

    def invoke(self, ctx: Any) -> Any:  # pragma: no cover - resolve_command loads first
        raise RuntimeError(f"command {self.name!r} was invoked before its module was loaded")


class LazyGroup(TyperGroup):
    """The root group: lists every command of :data:`COMMANDS`, imports a command's module
    when the command line names it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        loaded = dict(self.commands)
        self.commands = {}
        for name, (_, line) in COMMANDS.items():
            command = loaded.pop(name, None) or _Unloaded(name=name, help=line)
            command.short_help = line
            self.commands[name] = command
        self.commands.update(loaded)

    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        if args:
            self.load(args[0])
        return super().resolve_command(ctx, args)

    def load(self, name: str) -> Any:
        """The real click command ``name``, importing its module if needed (None: unknown)."""
        command = self.commands.get(name)
        if isinstance(command, _Unloaded):
            importlib.import_module(f"relplan.cli.{COMMANDS[name][0]}")
            command = typer.main.get_command(app).commands[name]  # type: ignore[attr-defined]
            self.commands[name] = command
        return command


app = typer.Typer(
    name="relplan",
    cls=LazyGroup,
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


class _ConsoleHandler(logging.Handler):
    """Prints the library's notices (logger ``relplan``: a model fitted, the rollout kernel
    being compiled) to stderr as plain lines, like the commands' own progress."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            err.print(self.format(record), markup=False, highlight=False)
        except Exception:  # pragma: no cover - logging must not raise
            self.handleError(record)


def wire_notices() -> None:
    """Route the library's INFO notices to :data:`err` (once per process)."""
    logger = logging.getLogger("relplan")
    if not any(isinstance(h, _ConsoleHandler) for h in logger.handlers):
        logger.addHandler(_ConsoleHandler())
    if logger.level == logging.NOTSET or logger.level > logging.INFO:
        logger.setLevel(logging.INFO)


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
    wire_notices()
