"""Syntax highlighting of `.rules` files: a Pygments lexer.

Registered through the ``pygments.lexers`` entry point as ``rules`` (aliases ``relplan``), so
that Markdown (MkDocs, the docs site) highlights ```` ```rules ```` blocks and
``pygmentize -l rules FILE`` works once relplan is installed. Pygments comes with rich,
a dependency of relplan.
"""

from __future__ import annotations

from pygments.lexer import RegexLexer, bygroups, include, words
from pygments.token import (
    Comment,
    Keyword,
    Name,
    Number,
    Operator,
    Punctuation,
    String,
    Text,
    Whitespace,
)

NAME = r"[A-Za-z_][A-Za-z0-9_\-]*"
NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"

SECTIONS = (
    "types",
    "objects",
    "predicates",
    "activities",
    "options",
    "rewards",
    "start",
    "goal",
)


class RulesLexer(RegexLexer):
    """relplan's `.rules` language (Böpple's rai/FOL_World rule notation, typed)."""

    name = "relplan rules"
    aliases = ["rules", "relplan"]
    filenames = ["*.rules"]
    mimetypes = ["text/x-relplan-rules"]

    tokens = {
        "common": [
            (r"\s+", Whitespace),
            (r"#.*$", Comment.Single),
        ],
        "root": [
            include("common"),
            (r'"[^"\n]*"', String),
            (
                r"(domain|problem)(\s+)(" + NAME + ")",
                bygroups(Keyword.Declaration, Whitespace, Name.Namespace),
            ),
            (r"(include)\b", Keyword.Namespace),
            (
                r"(DecisionRule|Rule|deadend)(\s+)(" + NAME + r")?",
                bygroups(Keyword.Declaration, Whitespace, Name.Label),
            ),
            (words(SECTIONS, suffix=r"\b"), Keyword.Declaration),
            (r"\b(reward)\b", Keyword),
            (r"\bp(?=\s*=\s*\[)", Keyword),
            (r"\(", Punctuation, "literal"),
            (r"(:)(\s*)(" + NAME + ")", bygroups(Punctuation, Whitespace, Name.Class)),
            (r"(=)(\s*)(" + NUMBER + ")", bygroups(Operator, Whitespace, Number)),
            # a random duration: `=discrete(1.0 2.0 p=[.5 .5])`, `=uniform(1.0 3.0)`
            (
                r"(=)(\s*)(" + NAME + r")(\()",
                bygroups(Operator, Whitespace, Name.Builtin, Punctuation),
                "distribution",
            ),
            (r"(" + NAME + r")(\s*)(=)", bygroups(Name.Attribute, Whitespace, Operator)),
            (NUMBER, Number),
            (r"\bANY\b|\bWAIT\b", Name.Builtin),
            (NAME, Name),
            (r"[{}\[\],]", Punctuation),
            (r"[=!]", Operator),
            (r".", Text),
        ],
        "distribution": [
            include("common"),
            (NUMBER, Number),
            (r"\bp(?=\s*=\s*\[)", Keyword),
            (r"[=\[\]]", Punctuation),
            (r"\)", Punctuation, "#pop"),
            (r".", Text, "#pop"),
        ],
        "literal": [
            include("common"),
            (
                r"(Terminate)(\s+)(" + NAME + ")",
                bygroups(Name.Builtin, Whitespace, Name.Function),
                "arguments",
            ),
            (NAME, Name.Function, "arguments"),
            (r"\)", Punctuation, "#pop"),
            (r".", Text, "#pop"),
        ],
        "arguments": [
            include("common"),
            (r"\bANY\b", Name.Builtin),
            (NAME, Name.Variable),
            (r"\)", Punctuation, "#pop:2"),
            (r".", Text, "#pop:2"),
        ],
    }
