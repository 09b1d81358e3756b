"""The Lark parser, built once per grammar and reused across processes (a JSON file).

Building the LALR tables from ``grammar/relplan.lark`` is most of a small file's parse time
(~0.08 s of CPU on the 2-core AMD EPYC machine; loading the tables back takes ~0.01 s). So
the built parser is kept in the user cache directory (:func:`relplan.cachedir.cache_root`)
as ``parser-<key>.json``, where ``<key>`` hashes the grammar's text, the parser options,
Lark's version and this file's format: a changed grammar (or Lark) gets a file of its own
and never loads stale tables.

The file is plain JSON, not Lark's own ``cache=`` pickle (relplan never loads pickles, and
a pickle in a shared temporary directory would run whatever another user put there). Lark's
serialised form holds tuples, integer-keyed dicts and ``Token`` strings, which JSON cannot
tell apart from lists, string keys and plain strings, so :func:`encode` tags them.

Nothing here can fail a parse: a missing, unreadable, corrupt or foreign file is rebuilt,
and a cache directory that cannot be written (read-only, full, no home) only means the
next process builds the parser again. Such problems are logged at debug level on the
``relplan`` logger, never raised.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import lark
from lark import Lark, Token
from lark.grammar import Rule
from lark.lexer import TerminalDef

from relplan.cachedir import cache_root

log = logging.getLogger("relplan")

FORMAT = 1  # bump when the encoding below changes
_TUPLE, _TOKEN, _INT_DICT = "__tuple__", "__token__", "__int_dict__"


def encode(value: Any) -> Any:
    """Lark's serialised parser as JSON-safe data, with tuples, Tokens and int-keyed
    dicts tagged so that :func:`decode` gives back equal values of the same types."""
    if isinstance(value, Token):  # before str: a Token is a str
        return {_TOKEN: [value.type, str(value)]}
    if isinstance(value, tuple):
        return {_TUPLE: [encode(v) for v in value]}
    if isinstance(value, list):
        return [encode(v) for v in value]
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value):
            if any(k in (_TUPLE, _TOKEN, _INT_DICT) for k in value):
                raise ValueError(f"a key of Lark's data collides with a tag: {sorted(value)}")
            return {k: encode(v) for k, v in value.items()}
        if all(isinstance(k, int) and not isinstance(k, bool) for k in value):
            return {_INT_DICT: [[k, encode(v)] for k, v in value.items()]}
        raise ValueError(f"cannot encode a dict with keys of mixed types: {list(value)[:5]}")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ValueError(f"cannot encode a {type(value).__name__} of Lark's serialised parser")


def _tagged(obj: dict[str, Any]) -> Any:
    if len(obj) == 1:
        ((tag, inner),) = obj.items()
        if tag == _TUPLE:
            return tuple(inner)
        if tag == _TOKEN:
            return Token(inner[0], inner[1])
        if tag == _INT_DICT:
            return {int(k): v for k, v in inner}
    return obj


def decode(text: str) -> Any:
    """The inverse of ``json.dumps(encode(value))``."""
    return json.loads(text, object_hook=_tagged)


def cache_key(grammar: str, options: dict[str, Any]) -> str:
    h = hashlib.sha256()
    h.update(f"relplan-parser {FORMAT} lark {lark.__version__}\0".encode())
    h.update(json.dumps(options, sort_keys=True).encode() + b"\0")
    h.update(grammar.encode("utf-8"))
    return h.hexdigest()[:32]


def cache_file(grammar: str, options: dict[str, Any], directory: Path | None = None) -> Path:
    """Where the parser of ``grammar`` built with ``options`` is kept."""
    base = cache_root() if directory is None else directory
    return base / f"parser-{cache_key(grammar, options)}.json"


def _load(path: Path) -> Lark | None:
    try:
        text = path.read_text("utf-8")
    except OSError:  # missing (the first run) or unreadable
        return None
    try:
        saved = decode(text)
        return Lark._load_from_dict(saved["data"], saved["memo"])
    except Exception as exc:  # corrupt, truncated or written by another format
        log.debug(
            "ignoring the parser cache %s (%s: %s); rebuilding it", path, type(exc).__name__, exc
        )
        return None


def _save(path: Path, parser: Lark) -> None:
    data, memo = parser.memo_serialize([TerminalDef, Rule])
    text = json.dumps({"data": encode(data), "memo": encode(memo)}, separators=(",", ":"))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # write beside, then rename: a process reading meanwhile sees the old file or the
        # whole new one, never half of it
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide it from a shared cache's users
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as exc:  # read-only, full, or no home directory: build again next time
        log.debug("could not write the parser cache %s (%s)", path, exc)


def cached_parser(grammar: str, options: dict[str, Any], directory: Path | None = None) -> Lark:
    """The LALR parser of ``grammar`` with ``options`` (keyword arguments of
    :class:`lark.Lark`), loaded from the cache file when there is a valid one, else built
    and saved there for the next process."""
    try:
        path = cache_file(grammar, options, directory)
    except (OSError, RuntimeError) as exc:  # no home directory to put the cache in
        log.debug("no parser cache (%s)", exc)
        return Lark(grammar, **options)
    parser = _load(path)
    if parser is None:
        parser = Lark(grammar, **options)
        _save(path, parser)
    return parser
