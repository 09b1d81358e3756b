"""Hover text: a declaration as Markdown."""

from __future__ import annotations

from relplan.lang import ast as A
from relplan.lsp.index import Index, Symbol


def symbol_markdown(sym: Symbol, index: Index) -> str:
    parts = [f"```rules\n{sym.detail}\n```"]
    if sym.doc:
        parts.append(sym.doc)
    if sym.kind == "rule":
        text = index.texts.get(sym.whole.path, "").split("\n")
        body = "\n".join(text[sym.whole.line - 1 : sym.whole.end_line])
        parts = [f"```rules\n{body}\n```"]
    if sym.kind == "object":
        typ = sym.detail.split(":")[-1].strip()
        chain = _type_chain(index, typ)
        if len(chain) > 1:
            parts.append("type " + " < ".join(chain))
    where = sym.where.path.name
    parts.append(f"declared in `{where}` line {sym.where.line}")
    return "\n\n".join(parts)


def _type_chain(index: Index, typ: str) -> list[str]:
    chain = [typ]
    while chain[-1] != A.ROOT_TYPE and len(chain) < 64:
        syms = [s for s in index.symbols.get(chain[-1], []) if s.kind == "type"]
        if not syms:
            chain.append(A.ROOT_TYPE)
            break
        parent = syms[0].detail.split(":")[-1].strip()
        if parent in chain:
            break
        chain.append(parent)
    return chain
