"""Action selection in a decision node: untried decisions first, then UCB1 on a normalised scale.

A decision with no completed trial, no trial under way and no heuristic initialisation is
*untried*; while any is left, one of them is taken uniformly at random (as ``uct`` does).
Otherwise the decision maximising

    Q(a) + c · span · sqrt(ln N / n(a))

where ``Q(a)`` is the backup's estimate (:func:`q_estimate`), ``n(a)`` counts completed
trials, trials under way and initialisation visits, ``N`` their sum over the candidates,
and ``span`` the range of trial returns seen in the search (1 before two differ), so
that ``c`` does not depend on the domain's reward scale (``uct``'s normalisation). Ties
go to a uniformly random one. With the partial-Bellman backup, solved decisions are not
candidates (their value is exact; a node whose decisions are all solved is solved).
"""

from __future__ import annotations

import math

import numpy as np

from relplan.sim.jit import njit
from relplan.sim.step import draw
from relplan.sim.streams import SLOT_POLICY

MC = 0  # backup codes (see backup.py)
MAXUCT = 1
TIE = 1e-9  # relative tolerance of a tie (protocol.TIE_TOLERANCE)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def q_estimate(tree, j, backup, prior):  # pragma: no cover - compiled
    """Chance node ``j``'s value estimate (``prior`` when it has none yet)."""
    if tree.c_solved[j]:
        return tree.c_q[j]
    n = tree.c_n[j]
    ni = tree.c_init_n[j]
    if backup == MC:
        if n + ni > 0:
            return (tree.c_w[j] + tree.c_init[j] * ni) / (n + ni)
        return prior
    if n > 0 and tree.c_child[j] >= 0:
        return tree.c_q[j]
    if ni > 0:
        return tree.c_init[j]
    return prior


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def ucb1(tree, node, exploration, backup, skip_solved, key, t):  # pragma: no cover
    """The chance node a trial takes from decision node ``node``; a random pick (untried
    decision, tie) draws the choice slot of stream ``key`` at step counter ``t``."""
    c0 = tree.cn0[node]
    k = tree.ncn[node]
    untried = 0
    cand = 0
    for j in range(c0, c0 + k):
        if skip_solved and tree.c_solved[j]:
            continue
        cand += 1
        if tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j] == 0:
            untried += 1
    if cand == 0:  # every decision solved (the caller stops at solved nodes): take them all
        skip_solved = False
    if untried > 0:
        pick = int(draw(key, t, SLOT_POLICY) * untried)
        seen = 0
        for j in range(c0, c0 + k):
            if skip_solved and tree.c_solved[j]:
                continue
            if tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j] == 0:
                if seen == pick:
                    return j
                seen += 1
    # a decision whose only trials are under way has no estimate yet: it gets the node's
    # mean, so only its exploration bonus (which shrinks) decides
    sw = 0.0
    sn = 0
    total = 0
    for j in range(c0, c0 + k):
        if skip_solved and tree.c_solved[j]:
            continue
        sw += tree.c_w[j]
        sn += tree.c_n[j]
        total += tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j]
    prior = sw / sn if sn > 0 else 0.0
    lo, hi = tree.span[0], tree.span[1]
    span = hi - lo if hi > lo else 1.0
    log_total = math.log(max(total, 1))
    top = -np.inf
    for j in range(c0, c0 + k):
        if skip_solved and tree.c_solved[j]:
            continue
        n_eff = max(tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j], 1)
        u = q_estimate(tree, j, backup, prior) + exploration * span * math.sqrt(log_total / n_eff)
        if u > top:
            top = u
    tol = TIE * max(1.0, abs(top))
    tied = 0
    for j in range(c0, c0 + k):
        if skip_solved and tree.c_solved[j]:
            continue
        n_eff = max(tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j], 1)
        u = q_estimate(tree, j, backup, prior) + exploration * span * math.sqrt(log_total / n_eff)
        if u >= top - tol:
            tied += 1
    pick = 0 if tied == 1 else int(draw(key, t, SLOT_POLICY) * tied)
    seen = 0
    for j in range(c0, c0 + k):
        if skip_solved and tree.c_solved[j]:
            continue
        n_eff = max(tree.c_n[j] + tree.c_virtual[j] + tree.c_init_n[j], 1)
        u = q_estimate(tree, j, backup, prior) + exploration * span * math.sqrt(log_total / n_eff)
        if u >= top - tol:
            if seen == pick:
                return j
            seen += 1
    return c0  # not reached (NaN values only)
