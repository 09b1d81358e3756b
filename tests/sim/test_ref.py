"""relplan.sim.ref: a NamedTuple of arrays crosses into compiled code as one pointer (a ref)
that compiled code reads as it reads the NamedTuple, sharing its arrays."""

from __future__ import annotations

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from relplan.ground import ground  # noqa: E402
from relplan.lang.load import load_text  # noqa: E402
from relplan.plan.relaxed_heuristic import RelaxedHeuristic  # noqa: E402
from relplan.plan.thts.compiled_h import relaxed_for  # noqa: E402
from relplan.plan.thts.tree import Tree, make_tree  # noqa: E402
from relplan.sim.engine import FastEngine  # noqa: E402
from relplan.sim.jit import njit  # noqa: E402
from relplan.sim.kernel import _WARMUP_RULES, task_for  # noqa: E402
from relplan.sim.ref import as_ref  # noqa: E402


@njit(_nrt=False)  # the search's setting: fields are read without the runtime
def _read(tree, node):  # pragma: no cover - compiled
    tree.n[node] += 1  # a write through the ref lands in the NamedTuple's array
    return tree.words.shape[1], tree.time[node], tree.size[0]


@njit(_nrt=False)
def _shared(rx):  # pragma: no cover - compiled
    # Relaxed without time tables holds its decision tables twice: one ref, twice
    return rx.tables is rx.time_tables, rx.tables.n_facts, rx.risk.on[0], rx.code[0]


def _task():
    return ground(load_text(_WARMUP_RULES, name="<ref test>").domain)


def test_a_ref_reads_and_writes_the_namedtuples_arrays() -> None:
    tree = make_tree(3, 2)
    tree.time[1] = 2.5
    tree.size[0] = 7
    ref = as_ref(tree)
    assert not isinstance(ref, Tree)  # a ref, not the tuple passed through
    assert _read(ref, 1) == (3, 2.5, 7)
    assert _read(tree, 1) == (3, 2.5, 7)  # the NamedTuple, compiled apart, reads the same
    assert _read(ref, 1) == (3, 2.5, 7)
    assert tree.n[1] == 3  # two writes through the ref, one through the tuple


def test_nested_namedtuples_become_refs_made_once_per_object() -> None:
    task = _task()
    rx = relaxed_for(RelaxedHeuristic(task, "hadd"), task_for(FastEngine(task)), risk=True)
    assert rx is not None and rx.time_tables is rx.tables
    ref = as_ref(rx)
    field_types = dict(numba.typeof(ref).field_dict)
    assert isinstance(field_types["tables"], numba.types.StructRef)
    assert isinstance(field_types["risk"], numba.types.StructRef)
    same, n_facts, risk_on, code = _shared(ref)
    assert same and n_facts == rx.tables.n_facts
    assert risk_on == rx.risk.on[0] and code == rx.code[0]


def test_other_values_pass_through() -> None:
    a = np.zeros(3)
    assert as_ref(a) is a
    assert as_ref(5) == 5
