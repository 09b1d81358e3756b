"""The user cache directory: learned models and their data, the built parser.

A module of its own (standard library only) so that the parser can find the directory
without importing the learning package.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$RELPLAN_CACHE``, else ``$XDG_CACHE_HOME/relplan``, else ``~/.cache/relplan``."""
    env = os.environ.get("RELPLAN_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return Path(xdg).expanduser() / "relplan"
    return Path.home() / ".cache" / "relplan"
