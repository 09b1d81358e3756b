"""Files -> :class:`Domain`: reading, include resolution, merging, checking.

This is the language layer's front door. :func:`load_file` / :func:`load_text` never
raise for bad input: they return a :class:`LoadResult` holding the domain (when there
were no errors) and every diagnostic. :func:`parse_file` / :func:`parse_text` are the
public API that raises :class:`RulesError` instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from relplan.lang import ast as A
from relplan.lang.check import check_domain
from relplan.lang.diagnostics import Diagnostic, RulesError, error, sort_diagnostics, warning
from relplan.lang.parse import MAX_SOURCE_BYTES, gc_paused, parse_rules_file

MAX_INCLUDE_DEPTH = 64


@dataclass
class LoadResult:
    domain: A.Domain | None
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.domain is not None and not any(d.is_error for d in self.diagnostics)

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.is_error]


def read_source(
    path: Path, display: str, span: A.Span | None = None
) -> tuple[str | None, list[Diagnostic]]:
    """Read a file as UTF-8 text, or say in a diagnostic why it cannot be read."""
    where = span or A.Span(file=display)
    try:
        if path.is_dir():
            return None, [error("RP001", f"`{display}` is a directory, not a rules file", where)]
        if path.exists() and not path.is_file():
            # A device or a pipe (`/dev/zero`, a FIFO) could block or never end.
            return None, [
                error("RP001", f"`{display}` is not a regular file", where, "pass a .rules file")
            ]
        size = path.stat().st_size
        if size > MAX_SOURCE_BYTES:
            return None, [
                error(
                    "RP003",
                    f"`{display}` is too large to be a rules file ({size / 2**20:.1f} MiB, "
                    f"limit {MAX_SOURCE_BYTES // 2**20} MiB)",
                    where,
                    "generate a smaller instance, or split it with `include`",
                )
            ]
        data = path.read_bytes()
    except FileNotFoundError:
        return None, [error("RP001", f"file `{display}` does not exist", where, "check the path")]
    except OSError as exc:
        return None, [error("RP001", f"cannot read `{display}`: {exc.strerror}", where)]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        return None, [
            error(
                "RP002",
                f"`{display}` is not UTF-8 text "
                f"(byte 0x{data[exc.start]:02x} at offset {exc.start})",
                A.Span(file=display, line=line, column=col, end_line=line, end_column=col + 1),
                "save the file as UTF-8; rules files are plain text",
            )
        ]
    if text.startswith("\ufeff"):
        text = text[1:]
    return text, []


class _Loader:
    def __init__(self, overlay: Mapping[Path, str] | None = None) -> None:
        self.diagnostics: list[Diagnostic] = []
        self.sources: dict[str, str] = {}
        self.files: list[A.RulesFile] = []
        self.seen: set[Path] = set()
        # Texts that replace files on disk (an editor's unsaved buffers), by resolved path.
        self.overlay: Mapping[Path, str] = overlay or {}

    def load(self, text: str, display: str, path: Path | None, stack: tuple[Path, ...]) -> None:
        self.sources[display] = text
        try:
            rf = parse_rules_file(text, display)
        except RulesError as exc:
            self.diagnostics.extend(exc.diagnostics)
            return
        base = path.parent if path is not None else Path.cwd()
        if path is not None:
            self.seen.add(path)
        # Included files come first, so a problem file's sections follow its domain's.
        for item in rf.items:
            if isinstance(item, A.Include):
                self.include(item, base, stack, display)
        self.files.append(rf)

    def include(self, inc: A.Include, base: Path, stack: tuple[Path, ...], display: str) -> None:
        target = (base / inc.path).resolve()
        shown = _display_path(base / inc.path)
        if target in stack:
            chain = " -> ".join(_display_path(p) for p in (*stack, target))
            self.diagnostics.append(
                error(
                    "RP021",
                    f"include cycle: {chain}",
                    inc.span,
                    "remove the include that leads back to a file already being read",
                )
            )
            return
        if len(stack) >= MAX_INCLUDE_DEPTH:
            self.diagnostics.append(
                error("RP021", f"includes nest deeper than {MAX_INCLUDE_DEPTH} files", inc.span)
            )
            return
        if target in self.seen:
            return  # a diamond include: the file is already part of the domain
        if target in self.overlay:
            self.load(self.overlay[target], shown, target, (*stack, target))
            return
        if not target.exists():
            self.diagnostics.append(
                error(
                    "RP020",
                    f"included file `{inc.path}` does not exist (looked for {shown})",
                    inc.span,
                    "include paths are relative to the including file",
                )
            )
            return
        text, diags = read_source(target, shown, inc.span)
        self.diagnostics.extend(diags)
        if text is not None:
            self.load(text, shown, target, (*stack, target))


def _display_path(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def merge(files: list[A.RulesFile], default_name: str) -> tuple[A.Domain, list[Diagnostic]]:
    """Merge files (includes first) into one :class:`Domain`."""
    diags: list[Diagnostic] = []
    parts: dict[str, list] = {
        k: []
        for k in (
            "types",
            "objects",
            "predicates",
            "decision_rules",
            "world_rules",
            "start",
            "goal",
            "deadends",
            "options",
            "rewards",
            "reward_terms",
        )
    }
    names: list[A.DomainName] = []
    problems: list[A.ProblemName] = []
    for rf in files:
        for item in rf.items:
            match item:
                case A.DomainName():
                    names.append(item)
                case A.ProblemName():
                    problems.append(item)
                case A.TypesBlock():
                    parts["types"].extend(item.types)
                case A.ObjectsBlock():
                    parts["objects"].extend(item.objects)
                case A.PredicatesBlock():
                    parts["predicates"].extend(item.predicates)
                case A.OptionsBlock():
                    parts["options"].extend(item.settings)
                case A.RewardsBlock():
                    parts["rewards"].extend(item.settings)
                    parts["reward_terms"].extend(item.terms)
                case A.RuleItem():
                    key = "decision_rules" if item.rule.kind == "decision" else "world_rules"
                    parts[key].append(item.rule)
                case A.StartBlock():
                    parts["start"].extend(item.literals)
                case A.GoalBlock():
                    parts["goal"].extend(item.literals)
                case A.DeadEndBlock():
                    parts["deadends"].append(item.condition)
    for extra in names[1:]:
        if extra.name != names[0].name:
            diags.append(
                error(
                    "RP108",
                    f"a second domain name `{extra.name}` (the domain is `{names[0].name}`)",
                    extra.span,
                    "a task has one domain; a problem file names itself with `problem NAME`",
                )
            )
    for extra in problems[1:]:
        diags.append(error("RP108", f"a second problem name `{extra.name}`", extra.span))
    name = names[0].name if names else default_name
    domain = A.Domain(
        span=files[-1].span if files else A.NO_SPAN,
        name=name,
        problem=problems[0].name if problems else None,
        files=tuple(rf.file for rf in files),
        **{k: tuple(v) for k, v in parts.items()},
    )
    return domain, diags


def _finish(loader: _Loader, default_name: str) -> LoadResult:
    diags = list(loader.diagnostics)
    if any(d.is_error for d in diags) or not loader.files:
        return LoadResult(None, sort_diagnostics(diags), loader.sources)
    with gc_paused():  # merging and checking allocate many small objects too
        domain, merge_diags = merge(loader.files, default_name)
        diags.extend(merge_diags)
        diags.extend(check_domain(domain))
    diags = sort_diagnostics(diags)
    ok = not any(d.is_error for d in diags)
    return LoadResult(domain if ok else None, diags, loader.sources)


def load_file(path: str | Path) -> LoadResult:
    """Read, include, merge and check a rules file. Never raises for bad input."""
    p = Path(path)
    display = str(path)
    text, diags = read_source(p, display)
    loader = _Loader()
    loader.diagnostics.extend(diags)
    if text is not None:
        resolved = p.resolve()
        loader.load(text, display, resolved, (resolved,))
    return _finish(loader, p.stem)


def load_text(
    text: str,
    name: str = "<string>",
    base_dir: str | Path | None = None,
    overlay: Mapping[Path, str] | None = None,
) -> LoadResult:
    """Like :func:`load_file` for text in memory; includes resolve against ``base_dir``.

    ``overlay`` maps resolved file paths to texts read instead of those files (an
    editor's unsaved buffers of included files)."""
    loader = _Loader(overlay)
    fake = (Path(base_dir) if base_dir is not None else Path.cwd()).resolve() / "__text__.rules"
    loader.load(text, name, fake, (fake,))
    loader.seen.discard(fake)
    stem = Path(name).stem if name and not name.startswith("<") else "domain"
    return _finish(loader, stem)


def parse_file(path: str | Path) -> A.Domain:
    """Parse and check a rules file (with its includes) into a :class:`Domain`.

    Raises :class:`RulesError` carrying every diagnostic when the file has an error.
    """
    result = load_file(path)
    if not result.ok:
        raise RulesError(result.diagnostics or [error("RP001", f"cannot load {path}")])
    assert result.domain is not None
    return result.domain


def parse_text(text: str, name: str = "<string>", base_dir: str | Path | None = None) -> A.Domain:
    """Parse and check rules text into a :class:`Domain`; raises :class:`RulesError`."""
    result = load_text(text, name, base_dir)
    if not result.ok:
        raise RulesError(result.diagnostics or [error("RP001", f"cannot load {name}")])
    assert result.domain is not None
    return result.domain


__all__ = [
    "LoadResult",
    "load_file",
    "load_text",
    "parse_file",
    "parse_text",
    "merge",
    "warning",
]
