"""Backup functions: how a trial's return updates the nodes on its path.

* ``mc`` (Monte-Carlo, as ``uct``): a chance node's estimate is the mean of the returns
  of the trials through it (plus the heuristic initialisation, weighted by its virtual
  visits).
* ``maxuct`` (partial Bellman, Keller & Helmert's MaxUCT): a chance node's estimate is the
  expectation over the outcomes sampled so far, each weighted by how often it was sampled,
  ``Q(s, a) = Σ_o n(o) (r(o) + γ V(o)) / Σ_o n(o)``; a decision node's value is the max
  over its decisions that have an estimate, ``V(s) = max_a Q(s, a)``; a leaf's value is its
  evaluation (rollout or heuristic). DP-UCT would weight outcomes by their probabilities,
  which the engine does not give for chained world rules (one resulting state can come
  from several draws), so the sampled frequencies stand in for them. The exception is
  the part of a WAIT's outcome that :mod:`.risk` knows: with the risk valued, the chance
  ``q`` that the activities a WAIT ends end in a dead end comes from the rules'
  probabilities, and ``Q = q · V_dead + (1 - q) · (the sampled expectation over the
  children that are not dead ends)``: a few lucky samples of a risky end do not make it
  look safe, and one unlucky sample does not make it look certain.

  With ``init_prior`` (off by default) the initial value stays in the estimate as
  ``K = init_visits`` pseudo-counts, ``Q = (K·Q₀ + N·Q_sampled) / (K + N)``, ``N`` the
  outcomes sampled (PROST keeps its heuristic's virtual visits so): for every decision
  (``all``) or for random ones only (``random``; a deterministic decision's one child
  refines ``Q₀`` itself, and a no-op WAIT that kept its optimistic ``Q₀`` would sustain
  itself). Measured on the random tasks it changes little once the budget is enough
  (docs/planners.md, "The worst random task"), so the default leaves it off.

**Self-loops** (``loop`` on, both backups): an outcome that leaves the state as it was
(an idle WAIT, a try that failed and changed nothing) reaches the same state one
decision later. Its child is not searched as a separate, fresh subtree: that subtree
would start from the heuristic's optimistic values again, so the longer a decision
keeps the planner where it is, the better it would look (WAIT would beat acting, whose
risks the trials have uncovered). Instead the child is valued by its parent's current
estimate, ``V(s)`` (in the sense of a stationary value, ignoring that one decision fewer
is left before the horizon), a trial that reaches it stops there, and the expectation
of the decision is a Bellman backup through the parent itself. A decision whose only
outcome is a self-loop (a deterministic no-op) is left out of the ``V(s)`` its
self-loops take, so that it cannot sustain its own initial value when decisions cost
nothing (with a step cost or a discount it is the same fixed point).

**Solved labels** (both backups): a terminal state (goal, dead end, horizon, nothing
applicable) is solved with value 0; a chance node is solved when its decision is
deterministic from its state (no random choice decided the outcome) and its only child is
solved, with ``Q = r + γ V(child)``; a decision node is solved when all its decisions are,
with ``V = max Q``. Solved values are exact; trials stop at solved nodes and take their
value, and a search whose root is solved stops early.
"""

from __future__ import annotations

import numpy as np

from relplan.plan.thts.select import MAXUCT, q_estimate
from relplan.plan.thts.step import DEAD_END, RUNNING
from relplan.sim.jit import njit


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def is_noop(tree, j):  # pragma: no cover - compiled
    """Chance node ``j`` is a deterministic decision whose one outcome is a self-loop."""
    ch = tree.c_child[j]
    return tree.c_det[j] == 1 and ch >= 0 and tree.loop[ch]


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def loop_value(tree, node, backup):  # pragma: no cover - compiled
    """The value a self-loop child of ``node`` takes: ``node``'s best decision with an
    estimate, no-op decisions left out (``v[node]`` if no other decision has one)."""
    best = -np.inf
    for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        if is_noop(tree, j):
            continue
        if tree.c_solved[j] or tree.c_n[j] > 0 or tree.c_init_n[j] > 0:
            q = q_estimate(tree, j, backup, 0.0)
            if q > best:
                best = q
    return best if best > -np.inf else tree.v[node]


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def chance_value(tree, node, j, gamma, backup, prior):  # pragma: no cover - compiled
    """Partial Bellman: the sampled-frequency expectation over chance node ``j``'s children
    (``node``'s decision; a self-loop child is worth :func:`loop_value`)."""
    q = tree.c_dead[j]
    known = q > 0.0  # (NaN: not computed)
    s = 0.0
    n = 0
    ch = tree.c_child[j]
    while ch >= 0:
        if known and is_dead(tree, ch):
            ch = tree.sibling[ch]
            continue
        v = loop_value(tree, node, backup) if tree.loop[ch] else tree.v[ch]
        s += tree.count[ch] * (tree.reward[ch] + gamma * v)
        n += tree.count[ch]
        ch = tree.sibling[ch]
    if not known:
        value = s / n if n > 0 else 0.0
    else:
        if n > 0:
            rest = s / n
        elif tree.c_init_n[j] > 0:
            rest = tree.c_init[j]
        else:
            rest = tree.c_dead_v[j]
        value = q * tree.c_dead_v[j] + (1.0 - q) * rest
    return with_prior(tree, j, value, prior)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def with_prior(tree, j, value, prior):  # pragma: no cover - compiled
    """The sampled estimate ``value`` of chance node ``j`` with its initial value kept as
    pseudo-counts: ``(K·Q₀ + N·value) / (K + N)``, ``K`` its virtual visits, ``N`` the
    outcomes sampled (its children's counts). ``prior``: 0 off, 1 every decision, 2 only
    random ones (a deterministic decision's one child refines ``Q₀`` itself)."""
    k = tree.c_init_n[j]
    if prior == 0 or k == 0 or (prior == 2 and tree.c_det[j] != 0):
        return value
    n = 0
    ch = tree.c_child[j]
    while ch >= 0:
        n += tree.count[ch]
        ch = tree.sibling[ch]
    if n == 0:
        return tree.c_init[j]
    return (k * tree.c_init[j] + n * value) / (k + n)


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def is_dead(tree, node):  # pragma: no cover - compiled
    """The node is a dead end: declared (its end flag), or proven by the relaxation (it was
    labelled solved while running, before it was ever expanded)."""
    if tree.flag[node] == DEAD_END:
        return True
    return tree.flag[node] == RUNNING and tree.solved[node] and tree.cn0[node] < 0


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def node_value(tree, node, backup, current):  # pragma: no cover - compiled
    """Max over the node's decisions that have an estimate (``current`` if none has)."""
    best = -np.inf
    for j in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        if tree.c_solved[j] or tree.c_n[j] > 0 or tree.c_init_n[j] > 0:
            q = q_estimate(tree, j, backup, 0.0)
            if q > best:
                best = q
    return best if best > -np.inf else current


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def label_solved(tree, node, j, child, gamma):  # pragma: no cover - compiled
    """Solved labels after a trial went node -> chance node j -> child."""
    if tree.c_det[j] == 1 and tree.solved[child] and not tree.c_solved[j]:
        tree.c_solved[j] = True
        tree.c_q[j] = tree.reward[child] + gamma * tree.v[child]
    if tree.solved[node]:
        return
    best = -np.inf
    for k in range(tree.cn0[node], tree.cn0[node] + tree.ncn[node]):
        if not tree.c_solved[k]:
            return
        if tree.c_q[k] > best:
            best = tree.c_q[k]
    tree.solved[node] = True
    tree.v[node] = best


@njit(cache=True, nogil=True, _nrt=False, internal=True)
def backup_trial(  # pragma: no cover - compiled
    tree, path_dn, path_cn, length, leaf, g, backup, solve, gamma, prior
):
    """Back trial return ``g`` (the leaf's value) up the path of ``length`` steps;
    ``prior``: :func:`with_prior`'s mode (``THTSOptions.init_prior``)."""
    for k in range(length - 1, -1, -1):
        node = path_dn[k]
        j = path_cn[k]
        child = path_dn[k + 1] if k + 1 < length else leaf
        g = tree.reward[child] + gamma * g
        tree.c_virtual[j] -= 1
        tree.c_n[j] += 1
        tree.c_w[j] += g
        if g > tree.c_best[j]:
            tree.c_best[j] = g
        tree.n[node] += 1
        if backup == MAXUCT and not tree.c_solved[j]:
            tree.c_q[j] = chance_value(tree, node, j, gamma, backup, prior)
        if solve:
            label_solved(tree, node, j, child, gamma)
        if backup == MAXUCT and not tree.solved[node]:
            tree.v[node] = node_value(tree, node, backup, tree.v[node])
    if g < tree.span[0]:
        tree.span[0] = g
    if g > tree.span[1]:
        tree.span[1] = g
