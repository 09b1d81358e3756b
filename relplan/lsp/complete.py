"""Completion: what can be typed at the cursor."""

from __future__ import annotations

import re

from lsprotocol import types as T

from relplan.lang import ast as A
from relplan.lang.durations import FAMILIES
from relplan.lsp.index import KEYWORDS, LITERAL_WORDS, Index

_COMPLETION_KIND = {
    "type": T.CompletionItemKind.Class,
    "object": T.CompletionItemKind.Constant,
    "predicate": T.CompletionItemKind.Function,
    "activity": T.CompletionItemKind.Event,
    "rule": T.CompletionItemKind.Method,
}


def complete(index: Index | None, before: str, line: int) -> list[T.CompletionItem]:
    """What can be typed at the end of ``before`` (the line up to the cursor)."""
    m = re.search(r"\(\s*(Terminate\s+)?([A-Za-z_][A-Za-z0-9_\-]*\s+)*([A-Za-z0-9_\-]*)$", before)
    items: list[T.CompletionItem] = []

    def add(label: str, kind: T.CompletionItemKind, detail: str = "") -> None:
        items.append(T.CompletionItem(label=label, kind=kind, detail=detail or None))

    syms = index.names() if index is not None else []
    if re.search(r"\)\s*=\s*[A-Za-z_]*$", before):  # `(act X)=|`: a duration's family
        for fam in FAMILIES.values():
            add(fam.name, T.CompletionItemKind.Function, f"random duration, e.g. ={fam.example}")
        return items
    if m is not None:
        head = before[m.start() :].lstrip("(").split()
        typed_last = not before.endswith((" ", "("))
        n_words = len(head) - (1 if typed_last else 0)
        if m.group(1) and n_words == 1:  # `(Terminate |`
            for s in syms:
                if s.kind == "activity":
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
        elif n_words == 0:  # `(|`: a predicate or activity name
            for s in syms:
                if s.kind in ("predicate", "activity"):
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
            add(A.TERMINATE, T.CompletionItemKind.Keyword)
        else:  # an argument: the rule's variables, the objects, ANY
            if index is not None:
                rule = index.rule_at(index.path, line)
                for v in rule.variables if rule is not None else ():
                    add(v.name, T.CompletionItemKind.Variable, f"{v.name}: {v.type or 'thing'}")
            for s in syms:
                if s.kind == "object":
                    add(s.name, _COMPLETION_KIND[s.kind], s.detail)
            add(A.WILDCARD, T.CompletionItemKind.Keyword)
        return items
    for k in KEYWORDS:
        add(k, T.CompletionItemKind.Keyword)
    for w in LITERAL_WORDS:
        add(w, T.CompletionItemKind.Keyword)
    for s in syms:
        add(s.name, _COMPLETION_KIND[s.kind], s.detail)
    return items
