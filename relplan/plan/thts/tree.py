"""The search tree as flat node pools (numba-friendly): decision nodes and chance nodes.

A **decision node** holds a state (the engine's bit words and timer slots,
:mod:`relplan.sim.step`; time, steps, last decision, end flag)
and its statistics (trials through it ``n``, value estimate ``v``, solved label). Its
chance nodes, one per applicable decision, sit in one contiguous block
``cn0 .. cn0 + ncn`` made when the node is expanded. A **chance node** (a state and a
decision) holds the trials through it (``c_n``), their summed and best return, its
value estimate ``c_q``, the heuristic's initial value with its weight in virtual visits
(``c_init``, ``c_init_n``), the trials of the current wave still under way
(``c_virtual``), whether the decision is deterministic from that state (``c_det``: -1
not yet known, 0 stochastic, 1 deterministic) and its solved label. Its children are the
decision nodes of the **resulting states** seen so far, a linked list through
``sibling``, keyed by a hash of words and timers (compared in full on a hash match);
each child records the transition's reward (the mean over its samples) and how often it
was sampled (``count``). With a **timer grid** (``grid > 0``, tasks with continuous
durations, as :func:`relplan.plan.uct.state_key`) the key takes each timer rounded up to
the grid, so the states of one cell share a child (its state is the first one sampled)
and a chance node has a bounded number of children however many lengths are drawn.
A child whose state is its parent's own (an idle WAIT, an outcome that changes nothing)
is a **self-loop** (``loop``): with self-loops on, the search never expands it and values
it by its parent (see :mod:`.backup`).

Pools grow by doubling (:func:`grow`); between real steps the subtree that is kept is
copied to the front of the pools (:func:`compact`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from relplan.plan.thts.step import RUNNING, copy_into
from relplan.sim.jit import njit
from relplan.sim.ref import ref_class


class Tree(NamedTuple):
    # decision nodes
    words: np.ndarray  # (C, W) uint64 facts as bits
    timers: np.ndarray  # (C, T) float64 timer slots
    time: np.ndarray  # (C,) float64
    steps: np.ndarray  # (C,) int64
    last: np.ndarray  # (C,) int64
    flag: np.ndarray  # (C,) int64, step.RUNNING / SUCCESS / DEAD_END / TRUNCATED / STUCK
    hash: np.ndarray  # (C,) uint64
    n: np.ndarray  # (C,) int64 trials that reached the node
    v: np.ndarray  # (C,) float64 value estimate (exact once solved)
    solved: np.ndarray  # (C,) bool
    pending: np.ndarray  # (C,) bool, its value waits for the heuristic (current wave)
    cn0: np.ndarray  # (C,) int64 first chance node, -1 until expanded
    ncn: np.ndarray  # (C,) int64
    reward: np.ndarray  # (C,) float64 reward of the transition into the node
    count: np.ndarray  # (C,) int64 times its parent chance node sampled it
    sibling: np.ndarray  # (C,) int64 next child of the same chance node, -1 at the end
    loop: np.ndarray  # (C,) bool: a self-loop, the state of the node it was reached from
    # chance nodes
    c_action: np.ndarray  # (K,) int64
    c_n: np.ndarray  # (K,) int64 completed trials
    c_virtual: np.ndarray  # (K,) int64 trials of the current wave under way
    c_w: np.ndarray  # (K,) float64 sum of the trials' returns
    c_best: np.ndarray  # (K,) float64 best return
    c_q: np.ndarray  # (K,) float64 value estimate (partial Bellman; exact once solved)
    c_init: np.ndarray  # (K,) float64 heuristic initial value
    c_init_n: np.ndarray  # (K,) int64 its weight in virtual visits (0: none)
    c_child: np.ndarray  # (K,) int64 first child decision node, -1: none yet
    c_det: np.ndarray  # (K,) int64 -1 unknown, 0 stochastic, 1 deterministic
    c_solved: np.ndarray  # (K,) bool
    # a WAIT's known dead-end mass (the activities it ends; :mod:`.risk`), NaN: not computed
    c_dead: np.ndarray  # (K,) float64
    c_dead_v: np.ndarray  # (K,) float64 the value of those dead ends (their reward)
    # [decision nodes used, chance nodes used]
    size: np.ndarray  # (2,) int64
    # [lowest, highest] trial return seen (UCB1's scale)
    span: np.ndarray  # (2,) float64


ref_class(Tree)  # the search gets the tree as one pointer (relplan.sim.ref)

_DN = (
    "words timers time steps last flag hash n v solved pending cn0 ncn reward count sibling loop"
).split()
_CN = (
    "c_action c_n c_virtual c_w c_best c_q c_init c_init_n c_child c_det c_solved c_dead c_dead_v"
).split()
_FILL = {"cn0": -1, "sibling": -1, "c_child": -1, "c_det": -1, "last": -1, "c_dead": np.nan}


def make_tree(n_words: int, n_timers: int, dn_cap: int = 64, cn_cap: int = 256) -> Tree:
    """Empty pools for ``dn_cap`` decision and ``cn_cap`` chance nodes of states with
    ``n_words`` words and ``n_timers`` timer slots."""
    width = {"words": n_words, "timers": n_timers}
    dtypes = {
        "words": np.uint64,
        "timers": np.float64,
        "time": np.float64,
        "hash": np.uint64,
        "v": np.float64,
        "solved": np.bool_,
        "pending": np.bool_,
        "loop": np.bool_,
        "reward": np.float64,
        "c_w": np.float64,
        "c_best": np.float64,
        "c_q": np.float64,
        "c_init": np.float64,
        "c_solved": np.bool_,
        "c_dead": np.float64,
        "c_dead_v": np.float64,
    }
    arrays = {}
    for name in _DN:
        shape = (dn_cap, width[name]) if name in width else (dn_cap,)
        arrays[name] = np.full(shape, _FILL.get(name, 0), dtype=dtypes.get(name, np.int64))
    for name in _CN:
        arrays[name] = np.full(cn_cap, _FILL.get(name, 0), dtype=dtypes.get(name, np.int64))
    arrays["size"] = np.zeros(2, dtype=np.int64)
    arrays["span"] = np.array([np.inf, -np.inf])
    return Tree(**arrays)


def grow(tree: Tree, dn_need: int, cn_need: int) -> Tree:
    """A tree with room for at least ``dn_need`` decision and ``cn_need`` chance nodes."""
    dn_cap, cn_cap = tree.n.size, tree.c_n.size
    if dn_need <= dn_cap and cn_need <= cn_cap:
        return tree
    new = make_tree(
        tree.words.shape[1],
        tree.timers.shape[1],
        max(dn_cap, _pow2(dn_need)),
        max(cn_cap, _pow2(cn_need)),
    )
    d, c = int(tree.size[0]), int(tree.size[1])
    for name in _DN:
        getattr(new, name)[:d] = getattr(tree, name)[:d]
    for name in _CN:
        getattr(new, name)[:c] = getattr(tree, name)[:c]
    new.size[:] = tree.size
    new.span[:] = tree.span
    return new


def _pow2(n: int) -> int:
    return 1 << max(0, int(n) - 1).bit_length()


def compact(tree: Tree, root: int) -> tuple[Tree, int]:
    """The subtree under ``root`` moved to the front of the pools (root = node 0)."""
    dn_order, cn_order = _subtree_order(tree.cn0, tree.ncn, tree.c_child, tree.sibling, root)
    d, c = dn_order.size, cn_order.size
    dn_map = np.full(tree.n.size, -1, dtype=np.int64)
    dn_map[dn_order] = np.arange(d)
    cn_map = np.full(tree.c_n.size, -1, dtype=np.int64)
    cn_map[cn_order] = np.arange(c)
    new = make_tree(
        tree.words.shape[1], tree.timers.shape[1], max(64, _pow2(2 * d)), max(256, _pow2(2 * c))
    )
    for name in _DN:
        getattr(new, name)[:d] = getattr(tree, name)[dn_order]
    for name in _CN:
        getattr(new, name)[:c] = getattr(tree, name)[cn_order]
    expanded = new.cn0[:d] >= 0
    new.cn0[:d][expanded] = cn_map[new.cn0[:d][expanded]]
    has_sib = new.sibling[:d] >= 0
    new.sibling[:d][has_sib] = dn_map[new.sibling[:d][has_sib]]
    new.sibling[0] = -1  # the new root's siblings stay behind
    new.loop[0] = False  # the root has no parent to stand for it
    has_child = new.c_child[:c] >= 0
    new.c_child[:c][has_child] = dn_map[new.c_child[:c][has_child]]
    new.size[:] = (d, c)
    new.span[:] = tree.span
    return new, 0


@njit(cache=True, nogil=True)
def _subtree_order(cn0, ncn, c_child, sibling, root):  # pragma: no cover - compiled
    """Decision nodes of the subtree in breadth-first order, and their chance nodes in
    block order (so each node's block stays contiguous). Takes the four arrays it reads,
    not the tree: a compiled function's cost to compile grows with its arguments."""
    dn = np.empty(cn0.size, dtype=np.int64)
    cn = np.empty(c_child.size, dtype=np.int64)
    dn[0] = root
    nd, nc, head = 1, 0, 0
    while head < nd:
        x = dn[head]
        head += 1
        c0 = cn0[x]
        if c0 < 0:
            continue
        for j in range(c0, c0 + ncn[x]):
            cn[nc] = j
            nc += 1
            ch = c_child[j]
            while ch >= 0:
                dn[nd] = ch
                nd += 1
                ch = sibling[ch]
    return dn[:nd].copy(), cn[:nc].copy()


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def state_hash(words, timers):  # pragma: no cover - compiled
    """FNV-1a over the state's words and the bits of its running timers."""
    h = np.uint64(14695981039346656037)
    prime = np.uint64(1099511628211)
    for w in range(words.size):
        h = (h ^ words[w]) * prime
    bits = timers.view(np.uint64)
    for s in range(bits.size):
        if bits[s] != 0:
            h = (h ^ np.uint64(s + 1)) * prime
            h = (h ^ bits[s]) * prime
    return h


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def key_hash(words, timers, grid):  # pragma: no cover - compiled
    """The hash a state is keyed by: :func:`state_hash`, or with ``grid > 0`` FNV-1a over
    the words and the grid cells (timer / grid, rounded up) of the running timers."""
    if grid <= 0.0:
        return state_hash(words, timers)
    h = np.uint64(14695981039346656037)
    prime = np.uint64(1099511628211)
    for w in range(words.size):
        h = (h ^ words[w]) * prime
    for s in range(timers.size):
        if timers[s] != 0.0:
            h = (h ^ np.uint64(s + 1)) * prime
            h = (h ^ np.uint64(np.int64(np.ceil(timers[s] / grid)))) * prime
    return h


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def same_state(tree, node, words, timers):  # pragma: no cover - compiled
    for w in range(words.size):
        if tree.words[node, w] != words[w]:
            return False
    for s in range(timers.size):
        if tree.timers[node, s] != timers[s]:
            return False
    return True


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def same_key(tree, node, words, timers, grid):  # pragma: no cover - compiled
    """Node ``node``'s state and ``words``/``timers`` have the same key (:func:`key_hash`):
    the same state, or with ``grid > 0`` the same facts and timer cells."""
    if grid <= 0.0:
        return same_state(tree, node, words, timers)
    for w in range(words.size):
        if tree.words[node, w] != words[w]:
            return False
    for s in range(timers.size):
        if np.ceil(tree.timers[node, s] / grid) != np.ceil(timers[s] / grid):
            return False
    return True


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def find_child(tree, cn, h, words, timers, grid):  # pragma: no cover - compiled
    """The child of chance node ``cn`` keyed as the state ``words``/``timers`` (hash ``h``
    from :func:`key_hash`), or -1."""
    ch = tree.c_child[cn]
    while ch >= 0:
        if tree.hash[ch] == h and same_key(tree, ch, words, timers, grid):
            return ch
        ch = tree.sibling[ch]
    return -1


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def add_node(tree, words, timers, time, steps, last, flag, h):  # pragma: no cover
    """A new decision node for the state (unexpanded, unlinked); its index."""
    i = tree.size[0]
    tree.size[0] = i + 1
    copy_into(tree.words[i], words)
    copy_into(tree.timers[i], timers)
    tree.time[i] = time
    tree.steps[i] = steps
    tree.last[i] = last
    tree.flag[i] = flag
    tree.hash[i] = h
    tree.n[i] = 0
    tree.v[i] = 0.0
    tree.solved[i] = flag != RUNNING
    tree.pending[i] = False
    tree.cn0[i] = -1
    tree.ncn[i] = 0
    tree.reward[i] = 0.0
    tree.count[i] = 0
    tree.sibling[i] = -1
    tree.loop[i] = False
    return i


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def add_chance_nodes(tree, node, idx, k):  # pragma: no cover - compiled
    """Expand ``node``: one chance node per applicable decision (``idx[:k]``)."""
    c0 = tree.size[1]
    for i in range(k):
        j = c0 + i
        tree.c_action[j] = idx[i]
        tree.c_n[j] = 0
        tree.c_virtual[j] = 0
        tree.c_w[j] = 0.0
        tree.c_best[j] = -np.inf
        tree.c_q[j] = 0.0
        tree.c_init[j] = 0.0
        tree.c_init_n[j] = 0
        tree.c_child[j] = -1
        tree.c_det[j] = -1
        tree.c_solved[j] = False
        tree.c_dead[j] = np.nan
        tree.c_dead_v[j] = 0.0
    tree.size[1] = c0 + k
    tree.cn0[node] = c0
    tree.ncn[node] = k
    return k


@njit(cache=True, nogil=True, _nrt=False)
def hash_of(words, timers, grid):  # pragma: no cover - compiled
    """:func:`key_hash`, callable from Python on small arguments (cheap to compile)."""
    return key_hash(words, timers, grid)


def add_root(
    tree: Tree,
    words: np.ndarray,
    timers: np.ndarray,
    time: float,
    steps: int,
    last: int,
    grid: float = 0.0,
) -> int:
    """A new root for the state ``words``/``timers`` (not done): a node as
    :func:`add_node` leaves it, set from Python (a compiled function taking the whole
    tree costs seconds to compile for one call per real step)."""
    i = int(tree.size[0])
    tree.size[0] = i + 1
    for name in _DN:
        getattr(tree, name)[i] = _FILL.get(name, 0)
    tree.words[i], tree.timers[i] = words, timers
    tree.time[i], tree.steps[i], tree.last[i] = time, steps, last
    tree.flag[i] = RUNNING
    tree.hash[i] = hash_of(words, timers, grid)
    return i


def find_reached(
    tree: Tree, root: int, words: np.ndarray, timers: np.ndarray, steps: int, grid: float = 0.0
) -> int:
    """The root's grandchild keyed as the state the episode reached (the same state, or
    with ``grid > 0`` the same cell), or -1."""
    c0 = int(tree.cn0[root])
    if c0 < 0:
        return -1
    h = hash_of(words, timers, grid)
    for j in range(c0, c0 + int(tree.ncn[root])):
        ch = int(tree.c_child[j])
        while ch >= 0:
            if (
                tree.hash[ch] == h
                and tree.steps[ch] == steps
                and np.array_equal(tree.words[ch], words)
                and _same_cells(tree.timers[ch], timers, grid)
            ):
                return ch
            ch = int(tree.sibling[ch])
    return -1


def _same_cells(a: np.ndarray, b: np.ndarray, grid: float) -> bool:
    if grid <= 0:
        return bool(np.array_equal(a, b))
    return bool(np.array_equal(np.ceil(a / grid), np.ceil(b / grid)))
