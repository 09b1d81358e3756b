"""What this installation runs on: the rollout engine, BLAS, the cache directories.

``relplan info`` prints :func:`about`. Each item is cheap to find: numba and numpy are
imported, but nothing is compiled.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any


def engine() -> dict[str, Any]:
    """The rollout engine: numba's version when it imports, else the numpy fallback and why."""
    try:
        import numba
    except Exception as exc:  # ImportError, or a numba that fails to load its llvmlite
        return {"engine": "numpy fallback", "numba": None, "reason": f"{type(exc).__name__}: {exc}"}
    return {"engine": f"numba {numba.__version__}", "numba": numba.__version__, "reason": None}


def blas() -> str:
    """The BLAS numpy was built against (numpy's own build record; nothing is loaded)."""
    import numpy as np

    try:
        deps = np.show_config(mode="dicts")["Build Dependencies"]  # type: ignore[index]
        info = deps["blas"]
        return f"{info.get('name', '?')} {info.get('version', '?')}"
    except Exception:  # older numpy: no machine-readable config
        return "unknown"


def numba_cache() -> tuple[str | None, int]:
    """numba's cache directory for the rollout kernel, and how many compiled functions it
    holds (index files of relplan.sim.kernel); (None, 0) without numba."""
    from relplan.sim import kernel

    if not kernel.HAVE_NUMBA:
        return None, 0
    for value in vars(kernel).values():
        path = getattr(getattr(value, "_cache", None), "cache_path", None)
        if path:
            directory = Path(path)
            entries = list(directory.glob("kernel.*.nbi")) if directory.is_dir() else []
            return str(directory), len(entries)
    return None, 0


def about() -> dict[str, Any]:
    """Everything ``relplan info`` reports, as plain data."""
    import numpy as np

    from relplan import __version__
    from relplan.cachedir import cache_root

    found = engine()
    cache, compiled = numba_cache() if found["numba"] else (None, 0)
    return {
        "relplan": __version__,
        "location": str(Path(__file__).resolve().parent),
        "python": f"{platform.python_version()} ({sys.executable})",
        "engine": found["engine"],
        "numba_missing_reason": found["reason"],
        "numpy": np.__version__,
        "blas": blas(),
        "cores": os.cpu_count(),
        "numba_cache": cache,
        "numba_cache_entries": compiled,
        "relplan_cache": str(cache_root()),
    }
