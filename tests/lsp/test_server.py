"""`relplan lsp` driven as an editor drives it: a subprocess over stdio, lsprotocol messages."""

from __future__ import annotations

import asyncio
import random
import time
from pathlib import Path

from lspclient import Editor
from lsprotocol import types as T

from relplan.lang.diagnostics import RulesError
from relplan.lang.format import formatted

ROOT = Path(__file__).resolve().parents[2]
DOMAINS = ROOT / "domains"
TOOLBOX = DOMAINS / "toolbox.rules"


def run(coro, timeout: float = 300):
    """Run a test's client; the bound is generous for a loaded machine."""
    return asyncio.run(asyncio.wait_for(coro, timeout))


def _position(text: str, needle: str, offset: int = 0) -> T.Position:
    at = text.index(needle) + offset
    line = text.count("\n", 0, at)
    return T.Position(line, at - (text.rfind("\n", 0, at) + 1))


def test_an_arity_mistake_is_reported_with_range_and_code_within_a_second() -> None:
    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        text = TOOLBOX.read_text()
        uri = ed.open(TOOLBOX, text)
        assert await ed.diagnostics_for(uri, 1) == []  # the shipped domain is clean
        bad = text.replace(
            "{ (graspingscrew X)! (free X) (busy X)! }",
            "{ (graspingscrew X)! (free X X) (busy X)! }",
        )
        t0 = time.perf_counter()
        version = ed.replace(uri, bad)
        diags = await ed.diagnostics_for(uri, version)
        elapsed = time.perf_counter() - t0
        assert elapsed < 1.0, elapsed
        (d,) = [d for d in diags if d.code == "RP105"]
        start = _position(bad, "(free X X)")
        assert d.range == T.Range(
            start, T.Position(start.line, start.character + len("(free X X)"))
        )
        assert d.severity == T.DiagnosticSeverity.Error
        assert "`free` takes 1 argument(s), (free X X) has 2" in d.message
        assert "hint: declared as (free agent)" in d.message
        await ed.stop()

    run(go())


def test_hover_definition_completion_symbols_and_formatting() -> None:
    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        text = TOOLBOX.read_text()
        uri = ed.open(TOOLBOX, text)
        doc = T.TextDocumentIdentifier(uri=uri)
        # Hover a predicate in a rule: its signature and its comment.
        hover = await ed.client.text_document_hover_async(
            T.HoverParams(doc, _position(text, "(hasscrew X) (held Y)", 2))
        )
        assert hover is not None
        assert "predicate (hasscrew agent)" in hover.contents.value
        assert "arm X holds a screw" in hover.contents.value
        # Hover an object and a rule's variable.
        hover = await ed.client.text_document_hover_async(
            T.HoverParams(doc, _position(text, "(fixed Handle Long1)", 8))
        )
        assert "Handle : object" in hover.contents.value
        # Complete a predicate name after `(gra`.
        line = _position(text, "start { (free A1)")
        edited = text.replace("start { (free A1)", "start { (gra (free A1)")
        version = ed.replace(uri, edited)
        items = await ed.client.text_document_completion_async(
            T.CompletionParams(doc, T.Position(line.line, len("start { (gra")))
        )
        labels = {i.label for i in items.items}
        assert {"grasped", "grasping", "free", "Terminate"} <= labels
        assert "Handle" not in labels  # objects are not predicates
        await ed.diagnostics_for(uri, version)
        ed.replace(uri, text)
        # The outline.
        symbols = await ed.client.text_document_document_symbol_async(T.DocumentSymbolParams(doc))
        names = [s.name for s in symbols]
        assert "activate_grasping" in names and "terminate_fixing" in names
        preds = next(s for s in symbols if s.name == "predicates")
        assert [c.name for c in preds.children][:2] == ["busy", "free"]
        # References of `hasscrew`: its declaration and every use.
        refs = await ed.client.text_document_references_async(
            T.ReferenceParams(
                text_document=doc,
                position=_position(text, "(hasscrew agent)", 1),
                context=T.ReferenceContext(include_declaration=True),
            )
        )
        assert len(refs) == text.count("hasscrew")
        # Formatting: a badly laid out file comes back in the canonical form.
        messy = text.replace(
            "goal { (fixed Handle Long1) (fixed Handle Long2) }",
            "goal {   (fixed Handle Long1)     (fixed Handle Long2)}",
        )
        ed.replace(uri, messy)
        edits = await ed.client.text_document_formatting_async(
            T.DocumentFormattingParams(doc, T.FormattingOptions(tab_size=2, insert_spaces=True))
        )
        assert len(edits) == 1 and edits[0].new_text == text
        await ed.stop()

    run(go())


def test_definition_of_an_activity_in_an_included_file(tmp_path: Path) -> None:
    """A problem file beside domains/lib: its new rule starts `grasping`, which the
    included library declares; go-to-definition lands on the library's line."""
    lib = DOMAINS / "lib" / "toolbox-family-domain.rules"
    problem = (DOMAINS / "toolbox-family" / "toolbox-4x4.rules").read_text()
    extra = (
        "\nDecisionRule regrasp {\n  X: agent, Y: object\n"
        "  { (grasped X Y) (busy X)! }\n  { (grasping X Y)=1.0 (busy X) }\n}\n"
    )
    text = problem + extra
    path = DOMAINS / "toolbox-family" / "unsaved-editor-buffer.rules"  # never written

    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        uri = ed.open(path, text)
        diags = await ed.diagnostics_for(uri, 1)
        assert [d for d in diags if d.severity == T.DiagnosticSeverity.Error] == []
        locs = await ed.client.text_document_definition_async(
            T.DefinitionParams(
                T.TextDocumentIdentifier(uri), _position(text, "(grasping X Y)=1.0", 3)
            )
        )
        (loc,) = locs
        assert loc.uri == lib.resolve().as_uri()
        lib_text = lib.read_text()
        assert loc.range.start == _position(lib_text, "(grasping agent object)", 1)
        # References of the activity reach into the library too.
        refs = await ed.client.text_document_references_async(
            T.ReferenceParams(
                text_document=T.TextDocumentIdentifier(uri),
                position=_position(text, "(grasping X Y)=1.0", 3),
                context=T.ReferenceContext(include_declaration=True),
            )
        )
        assert {r.uri for r in refs} == {uri, lib.resolve().as_uri()}
        await ed.stop()

    run(go())


def test_a_change_in_an_included_buffer_rechecks_the_includer(tmp_path: Path) -> None:
    lib = tmp_path / "lib.rules"
    lib.write_text("domain d\ntypes { agent }\npredicates { (free agent) }\n")
    main = tmp_path / "main.rules"
    main.write_text(
        'include "lib.rules"\nobjects { A : agent }\nstart { (free A) }\ngoal { (free A) }\n'
    )

    async def go() -> None:
        ed = Editor()
        await ed.start(tmp_path)
        m = ed.open(main)
        lib_uri = ed.open(lib)
        assert await ed.diagnostics_for(m, 1) == []
        before = len(ed.diagnostics[m])
        # Rename the predicate in the (unsaved) library buffer: main now uses an unknown one.
        ed.replace(lib_uri, lib.read_text().replace("(free agent)", "(idle agent)"))

        async def wait() -> list[T.Diagnostic]:
            while len(ed.diagnostics[m]) == before:
                ed.arrived.clear()
                await ed.arrived.wait()
            return list(ed.diagnostics[m][-1].diagnostics)

        diags = await asyncio.wait_for(wait(), 10)
        by_code = {d.code: d for d in diags}
        assert set(by_code) == {"RP101", "RP206"}
        # `free` is unknown in the start state and the goal of main.rules.
        assert [d.range.start.line for d in diags if d.code == "RP101"] == [2, 3]
        # The library's own warning (`idle` unused) is shown on the include line.
        assert by_code["RP206"].range.start.line == 0
        assert by_code["RP206"].message.startswith(f"in {lib}:3:14: predicate `idle`")
        await ed.stop()

    run(go())


def test_hover_explains_a_diagnostic_code() -> None:
    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        text = TOOLBOX.read_text().replace("(free X) (held Y)!", "(free X Y) (held Y)!")
        uri = ed.open(TOOLBOX, text)
        diags = await ed.diagnostics_for(uri, 1)
        d = next(d for d in diags if d.code == "RP105")
        hover = await ed.client.text_document_hover_async(
            T.HoverParams(T.TextDocumentIdentifier(uri), d.range.start)
        )
        assert "**RP105** (error)" in hover.contents.value
        assert "Wrong number of arguments" in hover.contents.value
        await ed.stop()

    run(go())


def _mutate(rng: random.Random, text: str) -> str:
    """One random edit: delete, duplicate or insert a span, or insert a random token."""
    tokens = [
        "(",
        ")",
        "{",
        "}",
        "!",
        "=1.0",
        "p=[",
        "]",
        "Terminate ",
        "ANY",
        "\n",
        "#",
        '"',
        "include ",
        "Rule ",
        "X",
        "free",
        "\x00",
        "é",
        "  ",
    ]
    if not text:
        return rng.choice(tokens)
    i = rng.randrange(len(text))
    j = min(len(text), i + rng.randrange(1, 40))
    match rng.randrange(4):
        case 0:
            return text[:i] + text[j:]
        case 1:
            return text[:i] + text[i:j] + text[i:j] + text[j:]
        case 2:
            return text[:i] + rng.choice(tokens) + text[i:]
        case _:
            return text[:i] + text[j:i:-1] + text[j:]


def _type_somewhere(rng: random.Random, ed: Editor, uri: str, texts: dict, f: Path) -> int:
    """An incremental didChange: insert a token or delete a few characters at a random
    (line, character); the same change is applied to our copy of the text."""
    text = texts[f]
    lines = text.split("\n")
    line = rng.randrange(len(lines))
    col = rng.randrange(len(lines[line]) + 1)
    start = sum(len(x) + 1 for x in lines[:line]) + col
    if rng.random() < 0.5:
        end, new = start, rng.choice(["(", ")", " ", "X", "free", "}", "{", "\n", "!", "# "])
    else:
        end, new = min(len(text), start + rng.randrange(1, 6)), ""
    end_line = text.count("\n", 0, end)
    end_col = end - (text.rfind("\n", 0, end) + 1)
    texts[f] = text[:start] + new + text[end:]
    return ed.edit(uri, (line, col), (end_line, end_col), new)


def test_a_thousand_random_edits_never_crash_the_server() -> None:
    rng = random.Random(17)
    files = sorted(DOMAINS.rglob("*.rules"))

    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        uris = {}
        texts = {}
        for f in files:
            uris[f] = ed.open(f)
            texts[f] = f.read_text()
        for n in range(1000):
            f = rng.choice(files)
            if rng.random() < 0.5:  # typing: a small incremental change at a random place
                version = _type_somewhere(rng, ed, uris[f], texts, f)
            else:
                texts[f] = _mutate(rng, texts[f]) if rng.random() < 0.9 else f.read_text()
                version = ed.replace(uris[f], texts[f])
            if n % 25 == 0:  # a pause in typing: the broken text is checked
                await ed.diagnostics_for(uris[f], version, timeout=60)
            if n % 50 == 0:  # ask as an editor would, on whatever state the text is in
                lines = texts[f].split("\n")
                line = rng.randrange(len(lines))
                pos = T.Position(line, rng.randrange(len(lines[line]) + 1))
                doc = T.TextDocumentIdentifier(uris[f])
                await ed.client.text_document_hover_async(T.HoverParams(doc, pos))
                await ed.client.text_document_completion_async(T.CompletionParams(doc, pos))
                await ed.client.text_document_definition_async(T.DefinitionParams(doc, pos))
                await ed.client.text_document_document_symbol_async(T.DocumentSymbolParams(doc))
        # The server's text is ours after all the incremental changes: its formatting
        # of each document is the formatter's of our copy.
        for f in files[:4]:
            edits = await ed.client.text_document_formatting_async(
                T.DocumentFormattingParams(
                    T.TextDocumentIdentifier(uris[f]), T.FormattingOptions(2, True)
                )
            )
            try:
                expected = formatted(texts[f], "<string>")
            except RulesError:
                assert edits is None
            else:
                got = edits[0].new_text if edits else texts[f]
                assert got == expected
        # Still alive and still right: restore one file and get its clean diagnostics.
        version = ed.replace(uris[TOOLBOX], TOOLBOX.read_text())
        assert await ed.diagnostics_for(uris[TOOLBOX], version, timeout=60) == []
        assert ed.returncode is None
        await ed.stop()
        assert "Traceback" not in ed.stderr and "failed" not in ed.stderr, ed.stderr[-2000:]

    run(go(), timeout=900)


def test_a_long_check_does_not_block_hover(tmp_path: Path) -> None:
    """A toolbox with 83 arms and 43 parts takes seconds to ground for the lints; while it
    is being checked, hover in another document answers at once."""
    text = TOOLBOX.read_text()
    agents = ", ".join(f"B{i}" for i in range(80))
    parts = ", ".join(f"P{i}" for i in range(40))
    big = text.replace(
        "  A1, A2, A3 : agent\n", f"  A1, A2, A3 : agent\n  {agents} : agent\n  {parts} : object\n"
    )
    big_path = tmp_path / "big.rules"

    async def go() -> None:
        ed = Editor()
        await ed.start(ROOT)
        small = ed.open(TOOLBOX, text)
        await ed.diagnostics_for(small, 1)
        heavy = ed.open(big_path, big)
        await asyncio.sleep(0.3)  # past the debounce: the big check is running
        t0 = time.perf_counter()
        hover = await ed.client.text_document_hover_async(
            T.HoverParams(T.TextDocumentIdentifier(small), _position(text, "(hasscrew X) (held", 2))
        )
        waited = time.perf_counter() - t0
        assert "predicate (hasscrew agent)" in hover.contents.value
        assert heavy not in ed.diagnostics, (
            "hover waited for the big check (or the check is too quick to tell)"
        )
        diags = await ed.diagnostics_for(heavy, 1, timeout=300)
        assert diags == []
        assert waited < 1.0, waited
        await ed.stop()

    run(go())
