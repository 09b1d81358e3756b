"""``njit`` for relplan's compiled code: numba's, with an on-disk cache that follows the sources.

numba caches a compiled function next to its module (``__pycache__``, or a user-wide
directory when that is not writable) and trusts the cache while *that one file* keeps its
modification time and size. Two things slip through:

* a cache written by an older version of relplan whose index names a class that no longer
  exists (a NamedTuple the kernel took, renamed or removed): numba unpickles the index
  before it checks the stamp, and the first call fails with ``AttributeError: KernelTask``
  instead of recompiling;
* compiled code inlines compiled code and constants from *other* modules (the kernel and
  the tree search inline :mod:`relplan.sim.step`, which takes its constants from
  :mod:`relplan.sim.streams`): an edit there leaves the callers' caches stamped fresh and
  running the old code.

So every cached function compiled here is keyed, per module, on a fingerprint of its
sources: the module's own file and every relplan module it imports, transitively (all the
code and constants its compiled functions can inline). A small marker file beside numba's
cache holds it, and when it differs the module's cache files are deleted (with a one-line
notice on the ``relplan`` logger) before numba looks at them, so numba recompiles. An edit
of ``step.py`` thus recompiles the kernel and the tree search; an edit of the tree search
leaves the kernel's cache alone. The check runs once per module and process, when the
module's first function is decorated (a few milliseconds); commands that do not simulate
never import numba.

**Internal functions** (``njit(..., internal=True)``): numba gives every compiled function
an entry point for Python callers, a wrapper that unboxes each argument; for the tree
search's callees, whose arguments (the tree, the task, the wave, the relaxation) hold ~300
arrays, generating and optimising that wrapper costs seconds of compile time per function,
for a function Python never calls. ``internal=True`` compiles without it (numba's
``no_cpython_wrapper``). Compiled callers call it as usual; a Python caller (a test, say)
gets the same function compiled a second time with a wrapper, on first use and not cached
(numba's cache does not key on the wrapper: one file per function), rather than the crash
numba would give calling a function without one.

Without numba, :func:`njit` returns the function undecorated (plain Python, same results).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

# The rollout kernel's parallel region runs on numba's OpenMP threading layer. GNU OpenMP's
# threads spin-wait by default, between regions and at the barrier: with the other core
# taken (the machine shared, another job) the spinning thread and the one it waits for
# share a core, and mc at N = 100 took 5.4x the serial wall time and 8.7x its CPU (load
# ~10); passive waiting made it 1.01x and 1.13x in the same conditions
# (benchmarks/bench_threads.py --load-only). Set before numba starts its threads (when the
# first parallel region runs); a value the user set is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # the pure-numpy fallback
    numba = None
    HAVE_NUMBA = False

log = logging.getLogger("relplan")

PACKAGE = Path(__file__).resolve().parents[1]  # relplan/
MARKER = ".relplan-jit"  # <cache dir>/<module stem>.relplan-jit holds the fingerprint
# top-level imports only: compiled code cannot reach what a function imports when it runs
_FROM = re.compile(rb"^from[ \t]+relplan\.([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(rb"^import[ \t]+relplan\.([\w.]+)", re.M)
_checked: set[tuple[str, str]] = set()
_closures: dict[Path, frozenset[Path]] = {}
_told_stale = False  # the stale-cache notice was given in this process


def _module_file(dotted: str, package: Path) -> Path | None:
    base = package.joinpath(*dotted.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(path: Path, package: Path) -> set[Path]:
    """The relplan modules a source file imports at its top level (``from relplan.x
    import y`` counts ``relplan/x`` and, when it is a module, ``relplan/x/y.py``)."""
    text = path.read_bytes()
    found: set[Path] = set()
    for dotted, names in _FROM.findall(text):
        mod = dotted.decode()
        for name in [
            mod,
            *(f"{mod}.{n.split()[0]}" for n in names.decode().split(",") if n.strip()),
        ]:
            f = _module_file(name, package)
            if f is not None:
                found.add(f)
    for dotted in _IMPORT.findall(text):
        f = _module_file(dotted.decode(), package)
        if f is not None:
            found.add(f)
    return found


def compiled_sources(source: Path, package: Path = PACKAGE) -> list[Path]:
    """``source`` and every relplan module it imports, transitively: all the code and
    constants its compiled functions can inline."""
    source = Path(source).resolve()
    done = _closures.get(source)
    if done is None:
        seen = {source}
        todo = [source]
        while todo:
            for f in _imports(todo.pop(), package):
                if f not in seen:
                    seen.add(f)
                    todo.append(f)
        done = _closures[source] = frozenset(seen)
    return sorted(done)


def fingerprint(files: list[Path]) -> str:
    """A hash of the files' names (relative to the package when inside it) and contents."""
    h = hashlib.blake2b(digest_size=16)
    for p in files:
        try:
            name = str(p.relative_to(PACKAGE.parent))
        except ValueError:
            name = str(p)
        h.update(name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def refresh_cache(cache_dir: str, source: str) -> bool:
    """Make sure the numba cache files of module ``source`` in ``cache_dir`` were written
    from the current sources; delete them when not (or when the marker is missing beside
    cache files). Returns whether anything was deleted."""
    stem = Path(source).stem
    marker = Path(cache_dir) / f"{stem}{MARKER}"
    want = fingerprint(compiled_sources(Path(source)))
    try:
        have = marker.read_text().strip()
    except OSError:
        have = None
    if have == want:
        return False
    stale = []
    if os.path.isdir(cache_dir):
        stale = [
            Path(cache_dir) / f
            for f in os.listdir(cache_dir)
            if f.startswith(stem + ".") and f.endswith((".nbi", ".nbc"))
        ]
    for f in stale:
        try:
            f.unlink()
        except OSError:  # another process got there first, or read-only: numba copes
            pass
    try:
        os.makedirs(cache_dir, exist_ok=True)
        marker.write_text(want + "\n")
    except OSError:  # a read-only cache: numba will not write there either
        pass
    if stale:
        global _told_stale
        # after an upgrade every compiled module's cache is stale: say so once, not per module
        (log.debug if _told_stale else log.warning)(
            "numba's cache of %s was written by other relplan sources: cleared, "
            "recompiling it and any other stale cache (run `relplan warmup` to do it ahead)",
            Path(source).name,
        )
        _told_stale = True
    return bool(stale)


def _register(dispatcher: Any) -> Any:
    cache = getattr(dispatcher, "_cache", None)
    cache_dir = getattr(cache, "cache_path", None)
    source = getattr(getattr(dispatcher, "py_func", None), "__code__", None)
    if cache_dir and source is not None:
        key = (cache_dir, source.co_filename)
        if key not in _checked:
            _checked.add(key)
            refresh_cache(cache_dir, source.co_filename)
    return dispatcher


class Internal:
    """A compiled function without a Python entry point (``njit(..., internal=True)``, see
    the module docstring): compiled code calls ``dispatcher``; Python calls get a twin."""

    def __init__(self, dispatcher: Any, options: dict[str, Any]):
        self.dispatcher = dispatcher
        self.py_func = dispatcher.py_func
        self._options = options
        self._twin: Any = None
        functools.update_wrapper(self, self.py_func)

    @property
    def _numba_type_(self) -> Any:
        # how numba types a global it meets in compiled code: as the dispatcher itself
        return self.dispatcher._numba_type_

    def __call__(self, *args: Any) -> Any:
        if self._twin is None:
            self._twin = numba.njit(**{**self._options, "cache": False})(self.py_func)
        return self._twin(*args)


def njit(*args: Any, internal: bool = False, **kwargs: Any) -> Any:
    """numba's ``njit`` (same arguments); with ``cache=True`` the cache is checked against
    the sources first (see the module docstring); ``internal=True``: no Python entry point
    (an :class:`Internal`). Without numba: the function itself."""
    if not HAVE_NUMBA:
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

    def decorate(f: Callable[..., Any]) -> Any:
        if not internal:
            return _register(numba.njit(**kwargs)(f))
        dispatcher = _register(numba.njit(**kwargs, no_cpython_wrapper=True)(f))
        return Internal(dispatcher, kwargs)

    if args and callable(args[0]):
        return decorate(args[0])
    return decorate
