"""The one exception type of the learning layer.

Every problem with a dataset, a model file or a fit is a :class:`LearnError` carrying a
plain-words message (what and where) and a hint (how to fix it); the CLI prints both and
exits 1, library callers can catch it.
"""

from __future__ import annotations

from relplan.errors import RelplanError


class LearnError(RelplanError):
    show_hint = True
