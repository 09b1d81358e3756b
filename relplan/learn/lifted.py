"""Lifted features: colour counts of state graphs (:mod:`relplan.learn.state_graph`).

Two families, both V features (one row per state), both counts of colours, so they never
name an object and apply to every instance of a domain:

``WL``  Weisfeiler-Leman colour refinement (as WL-GOOSE, Chen, Trevizan & Thiébaux, ICAPS
        2024): every node's colour is replaced, ``iterations`` times, by a hash of its
        colour and the multiset of (edge label, neighbour colour) around it. The feature
        vector counts every colour of every iteration 0..h (iteration 0 counts the atoms
        by predicate and goal status).
``PC``  pattern counts: the iteration-0 counts plus, for every pair of atoms that share an
        object, the pattern (colour and argument position of each atom), unordered --
        conjunctions such as "an unachieved goal (fixed Handle x) whose x is held".

The hash of a multiset is the wrapping 64-bit sum of its elements' hashes (the splitmix64
finaliser of colour xor label), so it needs no sorting and no Python ``hash``: the colours
are the same in every process, whatever the object names or the order of anything.
Distinct multisets collide with probability about 2⁻⁶⁴ per pair. With ``hash="set"``
(wlplan's default) each node's distinct (label, neighbour colour) messages are summed
once each: a colour says *which* neighbour colours a node has, not how many, so a site
with five waiting parcels and one with two look alike -- counts that grow with the
instance are what a linear model extrapolates worst (docs/heuristics.md).

A :class:`LiftedSpace` is the *vocabulary*: the sorted colours seen in the training states,
one column each. A colour outside it (a state unlike every training state) is ignored,
as in WL-GOOSE. Matrices are ``scipy.sparse.csr_matrix`` of counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from relplan.learn.dataset import StateRecord
from relplan.learn.errors import LearnError
from relplan.learn.features import Design, value_rows
from relplan.learn.state_graph import U64, GraphBatch, colour_of, graphs_from_records

# Four iterations (not WL-GOOSE's two): on the transfer benchmark (mc, 50 rollouts, depth
# 10, 10 episodes each) 2 -> 4 took delivery 4x12x6 from 2/10 to 8/10 successes and the
# toolbox 5x5 / 6x6 from 36.4 / 44.1 to 27.3 / 40.2 mean steps (docs/heuristics.md).
DEFAULT_ITERATIONS = 4
LIFTED_KINDS = ("WL", "PC")
# How a WL iteration hashes a node's messages: their multiset, or their set (wlplan's).
WL_HASHES = ("multiset", "set")
DEFAULT_HASH = "multiset"

_M1 = U64(0xBF58476D1CE4E5B9)
_M2 = U64(0x94D049BB133111EB)
_GOLDEN = U64(0x9E3779B97F4A7C15)
_S30, _S27, _S31 = U64(30), U64(27), U64(31)
_PAIR = U64(colour_of("pattern pair"))


def mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser, elementwise on uint64 (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        x = x ^ (x >> _S30)
        x = x * _M1
        x = x ^ (x >> _S27)
        x = x * _M2
        return x ^ (x >> _S31)


def _segments(dst: np.ndarray, n_nodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge order sorted by destination, the nodes that receive messages and where each
    one's messages start in that order."""
    order = np.argsort(dst, kind="stable")
    receivers, starts = np.unique(dst[order], return_index=True)
    return order, receivers, starts


def wl_colours(g: GraphBatch, iterations: int, hash: str = DEFAULT_HASH) -> list[np.ndarray]:
    """The node colours of iterations 0..``iterations`` (``hash``: of each node's messages'
    multiset or set, :data:`WL_HASHES`)."""
    if hash not in WL_HASHES:
        raise LearnError(f"unknown WL hash {hash!r}", f"use one of {WL_HASHES}")
    colours = [g.colour]
    if iterations <= 0:
        return colours
    order, receivers, starts = _segments(g.dst, g.n_nodes)
    src, label, dst = g.src[order], g.label[order], g.dst[order]
    c = g.colour
    ties: _Ties | None = None
    zero = U64(0)
    for _ in range(iterations):
        agg = np.zeros(g.n_nodes, dtype=U64)
        if len(src):
            msg = mix(c[src] ^ label)
            if hash == "set":
                ties = _Ties.first(dst, msg) if ties is None else ties.refine(msg)
                msg = np.where(ties.counted, msg, zero)
            agg[receivers] = np.add.reduceat(msg, starts)
        with np.errstate(over="ignore"):
            c = mix(c * _GOLDEN + agg)
        colours.append(c)
    return colours


@dataclass
class _Ties:
    """For the set hash: which edges (in destination order) carry a message that an
    earlier edge into the same node already carries (``counted`` False: summed once).

    Refinement only splits colours (a colour hashes the previous one), so two messages
    into a node that differ at one iteration differ at every later one: after the first
    iteration only the edges that tied (``tied``, grouped by ``group``) are sorted again,
    about a fifth of a delivery graph's edges, rather than all of them."""

    counted: np.ndarray  # (E,) bool
    tied: np.ndarray  # edges in a group of two or more equal (destination, message)
    group: np.ndarray  # their group

    @classmethod
    def first(cls, dst: np.ndarray, msg: np.ndarray) -> _Ties:
        return cls._split(np.ones(len(dst), dtype=bool), np.arange(len(dst)), dst, msg)

    def refine(self, msg: np.ndarray) -> _Ties:
        return self._split(self.counted, self.tied, self.group, msg[self.tied])

    @staticmethod
    def _split(counted: np.ndarray, edges: np.ndarray, group: np.ndarray, msg: np.ndarray):
        order = np.lexsort((msg, group))
        e, gr, m = edges[order], group[order], msg[order]
        new = np.ones(len(e), dtype=bool)
        new[1:] = (gr[1:] != gr[:-1]) | (m[1:] != m[:-1])
        counted = counted.copy()
        counted[e] = new
        ids = np.cumsum(new) - 1
        many = np.bincount(ids)[ids] > 1 if len(ids) else new
        return _Ties(counted, e[many], ids[many])


def pattern_tokens(g: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
    """(graph, token) for every unordered pair of atoms sharing an object (PC's pairs)."""
    obj_in = g.is_object[g.dst]  # edges atom -> object
    atom, obj, label = g.src[obj_in], g.dst[obj_in], g.label[obj_in]
    order = np.argsort(obj, kind="stable")
    atom, obj, label = atom[order], obj[order], label[order]
    token = mix(g.colour[atom] ^ label)  # the atom's colour and the argument position
    if len(obj) == 0:
        return np.zeros(0, np.int64), np.zeros(0, U64)
    _, starts, sizes = np.unique(obj, return_index=True, return_counts=True)
    end = np.repeat(starts + sizes, sizes)
    idx = np.arange(len(obj), dtype=np.int64)
    n_partners = end - idx - 1  # partners after each edge in its object's group
    total = int(n_partners.sum())
    first = np.repeat(idx, n_partners)
    ptr = np.concatenate([[0], np.cumsum(n_partners)[:-1]])
    second = first + 1 + (np.arange(total, dtype=np.int64) - np.repeat(ptr, n_partners))
    # two arguments of one atom pointing to the same object also pair up: harmless
    a, b = token[first], token[second]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    with np.errstate(over="ignore"):
        pair = mix(mix(lo ^ _PAIR) * _GOLDEN + hi)
    return g.graph[atom[first]], pair


def colour_occurrences(
    g: GraphBatch, kind: str, iterations: int, hash: str = DEFAULT_HASH
) -> tuple[np.ndarray, np.ndarray]:
    """(graph, colour) for every counted colour occurrence of the feature family."""
    keep = g.counted()
    if kind == "WL":
        cs = wl_colours(g, iterations, hash)
        graphs = np.concatenate([g.graph[keep]] * len(cs))
        return graphs, np.concatenate([c[keep] for c in cs])
    if kind == "PC":
        pg, pt = pattern_tokens(g)
        return np.concatenate([g.graph[keep], pg]), np.concatenate([g.colour[keep], pt])
    raise LearnError(f"unknown lifted feature kind {kind!r}", f"use one of {LIFTED_KINDS}")


@dataclass(frozen=True)
class LiftedSpace:
    """The columns of a lifted model: one per colour in ``vocabulary`` (sorted uint64);
    ``hash``: how WL's iterations hash the messages (PC ignores it)."""

    kind: str  # "WL" or "PC"
    iterations: int
    vocabulary: np.ndarray
    hash: str = DEFAULT_HASH

    @property
    def n_features(self) -> int:
        return len(self.vocabulary)

    @classmethod
    def from_graphs(
        cls, kind: str, g: GraphBatch, iterations: int, hash: str = DEFAULT_HASH
    ) -> LiftedSpace:
        _, colours = colour_occurrences(g, kind, iterations, hash)
        return cls(kind, iterations, np.unique(colours), hash)

    @classmethod
    def from_records(
        cls,
        kind: str,
        records: Sequence[StateRecord],
        iterations: int = DEFAULT_ITERATIONS,
        hash: str = DEFAULT_HASH,
    ) -> LiftedSpace:
        return cls.from_graphs(kind, record_graphs(records), iterations, hash)

    def columns(self, g: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
        """(graph, column) of every occurrence of a known colour."""
        graphs, colours = colour_occurrences(g, self.kind, self.iterations, self.hash)
        if not len(self.vocabulary):
            return graphs[:0], graphs[:0]
        pos = np.searchsorted(self.vocabulary, colours)
        pos = np.minimum(pos, len(self.vocabulary) - 1)
        hit = self.vocabulary[pos] == colours
        return graphs[hit], pos[hit]

    def encode(self, g: GraphBatch) -> sp.csr_matrix:
        graphs, cols = self.columns(g)
        X = sp.csr_matrix((np.ones(len(cols)), (graphs, cols)), shape=(g.n_graphs, self.n_features))
        X.sum_duplicates()
        return X

    def predict(self, g: GraphBatch, coef: np.ndarray, intercept: float) -> np.ndarray:
        """``intercept + counts · coef`` per graph, without building the count matrix."""
        graphs, cols = self.columns(g)
        return intercept + np.bincount(graphs, weights=coef[cols], minlength=g.n_graphs)

    def encode_records(self, records: Sequence[StateRecord]) -> sp.csr_matrix:
        return self.encode(record_graphs(records))

    def design(
        self, records: Sequence[StateRecord], *, what: str = "data", drop_unreached: bool = False
    ) -> Design:
        """X and y for a fit or a test: one V row per state with rollouts (as F)."""
        if not records:
            raise LearnError(f"the {what} has no records")
        keep, dropped = value_rows(records, what=what, drop_unreached=drop_unreached)
        X = self.encode_records([records[i] for i in keep])
        y = np.array([records[i].value() for i in keep], dtype=np.float64)
        groups = np.asarray(keep, dtype=np.int64)
        return Design(X, y, groups, np.full(len(keep), -1, dtype=np.int64), dropped)


def record_graphs(records: Sequence[StateRecord]) -> GraphBatch:
    try:
        return graphs_from_records(records)
    except ValueError as exc:
        raise LearnError(
            f"lifted features need each record's goal: {exc}",
            "collect the data again with this relplan (it records the goal)",
        ) from None
