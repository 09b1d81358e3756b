"""Random-policy episodes on a batch simulator (what `relplan simulate` runs).

The random policy picks uniformly among the applicable decisions, WAIT included, as the
thesis's Monte-Carlo planner does in its rollouts.
"""

from __future__ import annotations

import numpy as np


def random_decisions(applicable: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random applicable decision per row ((B, D) bool -> (B,) int64).
    Rows with no applicable decision (done rows) get 0. Draws one uniform per row."""
    b, d = applicable.shape
    u = rng.random(b)
    counts = np.count_nonzero(applicable, axis=1)
    flat = np.flatnonzero(applicable)
    first = np.cumsum(counts) - counts
    pick = np.minimum((u * counts).astype(np.int64), np.maximum(counts - 1, 0))
    out = np.zeros(b, dtype=np.int64)
    ok = counts > 0
    out[ok] = flat[(first + pick)[ok]] - np.flatnonzero(ok) * d
    return out
