"""State graphs: a relational state as a coloured graph that names no object.

One graph per state (after WL-GOOSE's instance learning graph, Chen, Trevizan & Thiébaux,
ICAPS 2024, extended to relplan's durative states):

* an **object node** for every object that occurs in some atom below, all of one colour;
* an **atom node** for every fact that holds, every goal literal that does not, every static
  fact (compiled out of the grounded task's facts, but part of the instance) and the last
  decision, coloured by what it is, never by its arguments:

  ======================  ===========================================================
  ``fact:P:S G``          a fact of predicate ``P`` (``Terminate A`` for an activity's
                          end); ``S`` is ``T`` (holds), ``R`` (a running activity: it
                          holds with time left) or ``F`` (does not hold: only goal
                          literals); ``G`` is ``+`` (a positive goal literal), ``-``
                          (a negated one) or empty
  ``static:P``            a static fact
  ``decision:NAME``       the last decision, by its rule's name (``WAIT`` without args)
  ======================  ===========================================================

* an edge between an atom node and the node of its i-th argument, labelled by i and by
  direction.

Colours are 64-bit integers: a string's colour is the first 8 bytes of its BLAKE2b digest,
so they do not depend on Python's ``hash`` seed; nothing depends on object names or on
the order of objects, facts or nodes. :class:`GraphBatch` holds many graphs as one
disjoint union (``graph[v]`` is node v's state), built either from engine states
(:class:`TaskGraphs`, vectorised, for the heuristic) or from dataset records
(:func:`graphs_from_records`, for training); both give the same graph for the same state.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from relplan.ground.task import GroundTask
from relplan.learn.dataset import DECISION_PREFIX, StateRecord
from relplan.sim.batch import BatchState

U64 = np.uint64


@lru_cache(maxsize=65536)
def colour_of(text: str) -> int:
    """The stable 64-bit colour of a string (BLAKE2b, independent of PYTHONHASHSEED)."""
    return int.from_bytes(hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest(), "little")


OBJECT = colour_of("object")


def fact_colour(predicate: str, state: str, goal: str) -> int:
    return colour_of(f"fact:{predicate}:{state}{goal}")


def static_colour(predicate: str) -> int:
    return colour_of(f"static:{predicate}")


def decision_colour(rule: str) -> int:
    return colour_of(f"decision:{rule}")


@lru_cache(maxsize=256)
def to_object_label(position: int) -> int:
    """Label of the edge from an atom to its ``position``-th argument (0-based)."""
    return colour_of(f"arg{position}>object")


@lru_cache(maxsize=256)
def to_atom_label(position: int) -> int:
    """Label of the edge from an object to an atom that has it as ``position``-th argument."""
    return colour_of(f"object>arg{position}")


def parse_atom(text: str) -> tuple[str, tuple[str, ...]]:
    """``(p a b)`` -> ``("p", ("a", "b"))``; ``(Terminate act a)`` -> ``("Terminate act",
    ("a",))``. A duration (``=0.5``) or a trailing ``!`` is ignored."""
    t = text.strip()
    close = t.rfind(")")
    words = t[1:close].split()
    if not words:
        raise ValueError(f"empty atom {text!r}")
    if words[0] == "Terminate" and len(words) > 1:
        return f"Terminate {words[1]}", tuple(words[2:])
    return words[0], tuple(words[1:])


def parse_decision(name: str) -> tuple[str, tuple[str, ...]]:
    """``activate_grasping A1 Handle`` -> ``("activate_grasping", ("A1", "Handle"))``."""
    words = name.split()
    return words[0], tuple(words[1:])


@dataclass(frozen=True)
class GraphBatch:
    """Many state graphs as one disjoint union.

    ``graph[v]`` is the state (row) of node v, ``colour[v]`` its initial colour and
    ``is_object[v]`` whether it is an object node. Edges are directed and listed both ways:
    a message flows from ``src[e]`` to ``dst[e]`` with label ``label[e]``."""

    n_graphs: int
    graph: np.ndarray  # (N,) int64
    colour: np.ndarray  # (N,) uint64
    is_object: np.ndarray  # (N,) bool
    src: np.ndarray  # (E,) int64
    dst: np.ndarray  # (E,) int64
    label: np.ndarray  # (E,) uint64

    @property
    def n_nodes(self) -> int:
        return len(self.graph)

    def counted(self) -> np.ndarray:
        """Nodes whose colours are counted: atoms, and objects with an edge (an object that
        occurs in no atom is left out, so a record, which lists only the objects its atoms
        name, and an engine state, which knows every object, give the same counts)."""
        deg = np.bincount(self.dst, minlength=self.n_nodes) if len(self.dst) else None
        if deg is None:
            return ~self.is_object
        return ~self.is_object | (deg > 0)


def _union(
    n_graphs: int,
    n_obj: np.ndarray,
    atom_graph: np.ndarray,
    atom_colour: np.ndarray,
    arg_ptr: np.ndarray,
    arg_obj: np.ndarray,
) -> GraphBatch:
    """Assemble a batch: ``n_obj[g]`` object nodes per graph, then the atoms; atom k's
    arguments are ``arg_obj[arg_ptr[k]:arg_ptr[k+1]]`` (object indices within its graph)."""
    obj_base = np.concatenate([[0], np.cumsum(n_obj)]).astype(np.int64)
    n_objects = int(obj_base[-1])
    n_atoms = len(atom_graph)
    graph = np.concatenate([np.repeat(np.arange(n_graphs, dtype=np.int64), n_obj), atom_graph])
    colour = np.concatenate([np.full(n_objects, OBJECT, dtype=U64), atom_colour.astype(U64)])
    is_object = np.zeros(n_objects + n_atoms, dtype=bool)
    is_object[:n_objects] = True
    lens = np.diff(arg_ptr)
    atom_of_edge = np.repeat(np.arange(n_atoms, dtype=np.int64), lens)
    position = np.arange(len(arg_obj), dtype=np.int64) - np.repeat(arg_ptr[:-1], lens)
    atom_node = n_objects + atom_of_edge
    obj_node = obj_base[atom_graph[atom_of_edge]] + arg_obj
    max_pos = int(position.max()) + 1 if len(position) else 0
    to_obj = np.array([to_object_label(p) for p in range(max_pos)], dtype=U64)
    to_atom = np.array([to_atom_label(p) for p in range(max_pos)], dtype=U64)
    return GraphBatch(
        n_graphs,
        graph,
        colour,
        is_object,
        np.concatenate([atom_node, obj_node]),
        np.concatenate([obj_node, atom_node]),
        np.concatenate([to_obj[position], to_atom[position]]),
    )


class TaskGraphs:
    """A grounded task's tables for building the graphs of engine states fast.

    Built once per task; :meth:`batch` then turns a :class:`BatchState` into a
    :class:`GraphBatch` with a few vectorised gathers."""

    def __init__(self, task: GroundTask):
        self.task = task
        obj = {o: i for i, o in enumerate(task.objects)}
        self.n_obj = len(task.objects)
        goal_pos, goal_neg = set(task.goal.pos), set(task.goal.neg)
        n = task.n_facts
        self.col_true = np.zeros(n, dtype=U64)
        self.col_running = np.zeros(n, dtype=U64)
        self.col_false = np.zeros(n, dtype=U64)
        args: list[tuple[int, ...]] = []
        for f, text in enumerate(task.facts):
            pred, a = parse_atom(text)
            g = "+" if f in goal_pos else "-" if f in goal_neg else ""
            self.col_true[f] = fact_colour(pred, "T", g)
            self.col_running[f] = fact_colour(pred, "R", g)
            self.col_false[f] = fact_colour(pred, "F", g)
            args.append(tuple(obj[x] for x in a))
        self.static_colour = np.zeros(len(task.static_facts), dtype=U64)
        for s, text in enumerate(task.static_facts):
            pred, a = parse_atom(text)
            self.static_colour[s] = static_colour(pred)
            args.append(tuple(obj[x] for x in a))
        self.decision_colour = np.zeros(task.n_decisions, dtype=U64)
        for d in task.decisions:
            rule, a = parse_decision(d.name)
            self.decision_colour[d.index] = decision_colour(rule)
            args.append(tuple(obj[x] for x in a))
        # one atom table: facts [0, F), static facts [F, F+S), decisions [F+S, F+S+D)
        self.static_base = n
        self.decision_base = n + len(task.static_facts)
        self.arg_len = np.array([len(a) for a in args], dtype=np.int64)
        self.arg_start = np.concatenate([[0], np.cumsum(self.arg_len)[:-1]]).astype(np.int64)
        self.arg_flat = np.array([x for a in args for x in a], dtype=np.int64)
        self.goal_pos = np.array(task.goal.pos, dtype=np.int64)
        self.goal_neg = np.array(task.goal.neg, dtype=np.int64)

    def batch(self, bs: BatchState, rows: np.ndarray | None = None) -> GraphBatch:
        """The graphs of ``bs``'s rows (all of them, or ``rows``), in that order."""
        facts = bs.facts if rows is None else bs.facts[rows]
        timers = bs.timers if rows is None else bs.timers[rows]
        last = bs.last if rows is None else bs.last[rows]
        B = facts.shape[0]
        r_t, f_t = np.nonzero(facts)
        col_t = np.where(timers[r_t, f_t] > 0, self.col_running[f_t], self.col_true[f_t])
        parts_g = [r_t]
        parts_a = [f_t]
        parts_c = [col_t]
        for goal in (self.goal_pos, self.goal_neg):
            if len(goal):
                r, i = np.nonzero(~facts[:, goal])
                parts_g.append(r)
                parts_a.append(goal[i])
                parts_c.append(self.col_false[goal[i]])
        S = len(self.static_colour)
        if S:
            parts_g.append(np.repeat(np.arange(B, dtype=np.int64), S))
            parts_a.append(np.tile(np.arange(S, dtype=np.int64) + self.static_base, B))
            parts_c.append(np.tile(self.static_colour, B))
        r_d = np.flatnonzero(last >= 0)
        parts_g.append(r_d)
        parts_a.append(self.decision_base + last[r_d])
        parts_c.append(self.decision_colour[last[r_d]])
        atom_graph = np.concatenate(parts_g).astype(np.int64)
        atom = np.concatenate(parts_a).astype(np.int64)
        atom_col = np.concatenate(parts_c).astype(U64)
        lens = self.arg_len[atom]
        ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        offs = np.arange(int(ptr[-1]), dtype=np.int64) - np.repeat(ptr[:-1], lens)
        arg_obj = self.arg_flat[np.repeat(self.arg_start[atom], lens) + offs]
        n_obj = np.full(B, self.n_obj, dtype=np.int64)
        return _union(B, n_obj, atom_graph, atom_col, ptr, arg_obj)


def graphs_from_records(records: Sequence[StateRecord]) -> GraphBatch:
    """The graphs of dataset records (each needs its ``goal``; ``static`` if the instance
    has static facts), in record order. Objects are those the record's atoms name."""
    n_obj: list[int] = []
    atom_graph: list[int] = []
    atom_col: list[int] = []
    arg_len: list[int] = []
    arg_obj: list[int] = []
    for g, r in enumerate(records):
        if r.goal is None:
            raise ValueError(
                f"the record of episode {r.episode}, step {r.step} has no goal "
                "(data of a relplan that did not record it)"
            )
        objects: dict[str, int] = {}

        def add(colour: int, args: tuple[str, ...], g: int = g, objects=objects) -> None:
            atom_graph.append(g)
            atom_col.append(colour)
            arg_len.append(len(args))
            for a in args:
                arg_obj.append(objects.setdefault(a, len(objects)))

        holds: set[tuple[str, tuple[str, ...]]] = set()
        goal_pos: set[tuple[str, tuple[str, ...]]] = set()
        goal_neg: set[tuple[str, tuple[str, ...]]] = set()
        for lit in r.goal:
            (goal_neg if lit.endswith("!") else goal_pos).add(parse_atom(lit))
        for f in r.facts:
            if f.startswith(DECISION_PREFIX):
                rule, args = parse_decision(f[len(DECISION_PREFIX) : f.rfind(")")])
                add(decision_colour(rule), args)
                continue
            atom = parse_atom(f)
            holds.add(atom)
            running = not f.rstrip().endswith(")")
            gmark = "+" if atom in goal_pos else "-" if atom in goal_neg else ""
            add(fact_colour(atom[0], "R" if running else "T", gmark), atom[1])
        for atoms, gmark in ((goal_pos, "+"), (goal_neg, "-")):
            for atom in sorted(atoms - holds):
                add(fact_colour(atom[0], "F", gmark), atom[1])
        for f in r.static or ():
            pred, args = parse_atom(f)
            add(static_colour(pred), args)
        n_obj.append(len(objects))
    ptr = np.concatenate([[0], np.cumsum(arg_len, dtype=np.int64)]).astype(np.int64)
    return _union(
        len(records),
        np.asarray(n_obj, dtype=np.int64),
        np.asarray(atom_graph, dtype=np.int64),
        np.asarray(atom_col, dtype=U64),
        ptr,
        np.asarray(arg_obj, dtype=np.int64),
    )
