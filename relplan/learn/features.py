"""The thesis's relational features (ch. 4) as scipy sparse matrices.

The *fact list* is every fact in the training states, durations ignored, in first-seen
order (so the start state's facts come first, as in the thesis's Figure 4.1); facts that
record the last decision (``decision(...)``) are facts like any other. The *action list*
is every action listed in the training states, in first-seen order. A fact or action
that is not in the lists maps to nothing.

Columns, for a fact list of length n and an action list of length m:

    F     n        one bit per fact
    FF2   n + n(n-1)/2   F, then one bit per unordered pair {i, j}, i < j, of distinct facts
    FA    n + m      F, then one bit for the action (rows are state-action pairs)
    FF2A  FF2 + m    FF2, then the action bit
    FxA   n + m + nm F, the action bit, then the fact bits again in the action's own block
                     (column n + m + a·n + i is "fact i holds and the action is a")

FxA is not in the thesis. FA adds one constant per action, the same in every state, so it
cannot say "fetching a screw is fatal when another arm already holds one"; on toolbox such
state-dependent action values are most of the Q targets' variance. FxA's interaction block
gives every action its own linear model over the facts, and the shared F part (ridge
shrinks each action's block towards it) lets actions with few rows borrow from the rest.

The thesis used all n² ordered pairs (81 + 81² = 6642 columns for FF2); the distinct
unordered pairs carry the same information without duplicated columns (a pair {i, i} is
fact i itself, already in F; (i, j) and (j, i) are the same bit).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import scipy.sparse as sp

from relplan.learn.dataset import StateRecord, fact_key
from relplan.learn.errors import LearnError


class FeatureKind(StrEnum):
    F = "F"
    FF2 = "FF2"
    FA = "FA"
    FF2A = "FF2A"
    FxA = "FxA"
    # lifted (relplan.learn.lifted): colour counts of the state graph, no fact list
    WL = "WL"
    PC = "PC"

    @property
    def lifted(self) -> bool:
        """Columns are colours of the state graph, not facts of one instance: a model
        applies to every instance of its domain."""
        return self in (FeatureKind.WL, FeatureKind.PC)

    @property
    def pairs(self) -> bool:
        return self in (FeatureKind.FF2, FeatureKind.FF2A)

    @property
    def actions(self) -> bool:
        """Rows are state-action pairs and the target is Q (else states and V)."""
        return self in (FeatureKind.FA, FeatureKind.FF2A, FeatureKind.FxA)

    @property
    def interactions(self) -> bool:
        """Fact bits repeated in a block per action (FxA)."""
        return self is FeatureKind.FxA

    @property
    def target(self) -> str:
        return "Q" if self.actions else "V"


def parse_kind(text: str) -> FeatureKind:
    for k in FeatureKind:
        if k.value.lower() == text.strip().lower():
            return k
    raise LearnError(f"unknown feature kind {text!r}", f"use one of {KIND_NAMES}")


KIND_NAMES = ", ".join(k.value for k in FeatureKind)


def pair_index(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    """Position of the pair {i, j} (i < j) among all n(n-1)/2 pairs, row-major over i."""
    return i * (2 * n - i - 1) // 2 + (j - i - 1)


@dataclass(frozen=True)
class Design:
    """A design matrix with its targets. ``groups[r]`` is the index of row r's state in the
    records, so that cross validation can keep a state's action rows in one fold."""

    X: sp.csr_matrix
    y: np.ndarray
    groups: np.ndarray
    actions: np.ndarray  # action-list column of each row (-1 for V rows)
    dropped: int = 0  # rows left out as unreached (``drop_unreached``)


@dataclass(frozen=True)
class FeatureSpace:
    kind: FeatureKind
    facts: tuple[str, ...]
    actions: tuple[str, ...]

    @classmethod
    def from_records(cls, kind: FeatureKind | str, records: Sequence[StateRecord]) -> FeatureSpace:
        kind = parse_kind(kind) if isinstance(kind, str) else kind
        facts: dict[str, None] = {}
        actions: dict[str, None] = {}
        for r in records:
            for f in r.facts:
                facts.setdefault(fact_key(f), None)
            for a in r.actions:
                actions.setdefault(a.action, None)
        return cls(kind, tuple(facts), tuple(actions))

    # -- sizes and names -------------------------------------------------------------------

    @property
    def n_facts(self) -> int:
        return len(self.facts)

    @property
    def n_pairs(self) -> int:
        n = self.n_facts
        return n * (n - 1) // 2 if self.kind.pairs else 0

    @property
    def n_action_columns(self) -> int:
        return len(self.actions) if self.kind.actions else 0

    @property
    def n_interactions(self) -> int:
        return self.n_facts * len(self.actions) if self.kind.interactions else 0

    @property
    def n_features(self) -> int:
        return self.n_facts + self.n_pairs + self.n_action_columns + self.n_interactions

    @property
    def action_offset(self) -> int:
        return self.n_facts + self.n_pairs

    @property
    def interaction_offset(self) -> int:
        """Column of (fact 0, action 0) in FxA's interaction block."""
        return self.action_offset + self.n_action_columns

    def column_name(self, c: int) -> str:
        n = self.n_facts
        if c < 0 or c >= self.n_features:
            raise IndexError(c)
        if c < n:
            return self.facts[c]
        if c < self.action_offset:
            k = c - n
            i = 0
            while k >= n - i - 1:  # walk the rows of the upper triangle
                k -= n - i - 1
                i += 1
            return f"{self.facts[i]} & {self.facts[i + 1 + k]}"
        if c < self.interaction_offset:
            return f"action {self.actions[c - self.action_offset]}"
        a, i = divmod(c - self.interaction_offset, n)
        return f"{self.facts[i]} & action {self.actions[a]}"

    # -- encoding ---------------------------------------------------------------------------

    def fact_ids(self, record: StateRecord) -> np.ndarray:
        """Sorted fact-list positions of the record's facts (unknown facts dropped)."""
        index = self._fact_index
        ids = {index[k] for k in (fact_key(f) for f in record.facts) if k in index}
        return np.fromiter(sorted(ids), dtype=np.int64, count=len(ids))

    @property
    def _fact_index(self) -> dict[str, int]:
        cached = self.__dict__.get("_fi")
        if cached is None:
            cached = {f: i for i, f in enumerate(self.facts)}
            object.__setattr__(self, "_fi", cached)
        return cached

    @property
    def _action_index(self) -> dict[str, int]:
        cached = self.__dict__.get("_ai")
        if cached is None:
            cached = {a: i for i, a in enumerate(self.actions)}
            object.__setattr__(self, "_ai", cached)
        return cached

    def action_id(self, action: str) -> int:
        """Action-list position of ``action``, -1 if it is not in the list."""
        return self._action_index.get(action, -1)

    def _state_columns(self, ids: np.ndarray) -> np.ndarray:
        if not self.kind.pairs or len(ids) < 2:
            return ids
        i, j = np.triu_indices(len(ids), k=1)
        return np.concatenate([ids, self.n_facts + pair_index(ids[i], ids[j], self.n_facts)])

    def encode_states(self, records: Sequence[StateRecord]) -> sp.csr_matrix:
        """One row per record: its F (or FF2) bits, no action columns."""
        cols = [self._state_columns(self.fact_ids(r)) for r in records]
        return _csr(cols, self.n_features)

    def state_action_rows(
        self, records: Sequence[StateRecord], pairs: Sequence[tuple[int, str]]
    ) -> sp.csr_matrix:
        """One row per (record index, action) pair: state bits plus the action's bit (and,
        for FxA, the state's fact bits in the action's block)."""
        fact_ids = [self.fact_ids(r) for r in records]
        state_cols = [self._state_columns(ids) for ids in fact_ids]
        cols = []
        for ri, action in pairs:
            c = state_cols[ri]
            a = self.action_id(action)
            if a >= 0 and self.kind.actions:
                extra = [np.array([self.action_offset + a])]
                if self.kind.interactions:
                    extra.append(self.interaction_offset + a * self.n_facts + fact_ids[ri])
                c = np.concatenate([c, *extra])
            cols.append(c)
        return _csr(cols, self.n_features)

    def design(
        self, records: Sequence[StateRecord], *, what: str = "data", drop_unreached: bool = False
    ) -> Design:
        """X and y for a fit or a test: V rows (F, FF2) or Q rows (FA, FF2A, FxA).

        States without any rollout (final states: the episode ended there) have no target
        and give no row; their facts still count for the fact list.

        With ``drop_unreached``, rows whose target no rollout reached the goal for are left
        out too: a V row when none of the state's rollouts reached it, a Q row when none of
        the action's did. Such a target is the return of failed rollouts (the dead-end cost,
        or the horizon's step costs): it says that the rollouts failed, not how far the goal
        is, and from a state that can still reach the goal it is an accident of the sample.
        Needs the success counts that ``relplan collect`` records.
        """
        if not records:
            raise LearnError(f"the {what} has no records")
        if drop_unreached:
            _require_successes(records, what)
        dropped = 0
        if self.kind.actions:
            pairs: list[tuple[int, str]] = []
            ys: list[float] = []
            for ri, r in enumerate(records):
                for a in r.actions:
                    if a.best is not None:
                        if drop_unreached and a.successes == 0:
                            dropped += 1
                            continue
                        pairs.append((ri, a.action))
                        ys.append(a.best)
            if not pairs and dropped:
                raise _all_unreached(what, "state-action pair")
            if not pairs:
                raise LearnError(
                    f"the {what} has no state-action pair with a rollout",
                    "collect data with --rollouts > 0; only final states were recorded",
                )
            X = self.state_action_rows(records, pairs)
            groups = np.array([ri for ri, _ in pairs], dtype=np.int64)
            acts = np.array([self.action_id(a) for _, a in pairs], dtype=np.int64)
            return Design(X, np.asarray(ys, dtype=np.float64), groups, acts, dropped)
        keep, dropped = value_rows(records, what=what, drop_unreached=drop_unreached)
        X = self.encode_states([records[i] for i in keep])
        y = np.array([records[i].value() for i in keep], dtype=np.float64)
        groups = np.asarray(keep, dtype=np.int64)
        return Design(X, y, groups, np.full(len(keep), -1, dtype=np.int64), dropped)


def value_rows(
    records: Sequence[StateRecord], *, what: str = "data", drop_unreached: bool = False
) -> tuple[list[int], int]:
    """The records that give a V row (a state with rollouts; with ``drop_unreached`` one
    some rollout reached the goal from), and how many were left out as unreached."""
    if drop_unreached:
        _require_successes(records, what)
    keep = [ri for ri, r in enumerate(records) if r.value() is not None]
    dropped = 0
    if drop_unreached:
        reached = [ri for ri in keep if records[ri].reached]
        dropped = len(keep) - len(reached)
        keep = reached
    if not keep and dropped:
        raise _all_unreached(what, "state")
    if not keep:
        raise LearnError(
            f"the {what} has no state with a rollout",
            "collect data with --rollouts > 0; only final states were recorded",
        )
    return keep, dropped


def _all_unreached(what: str, row: str) -> LearnError:
    return LearnError(
        f"no rollout of any {row} in the {what} reached the goal, so no row is left once "
        "the unreached ones are dropped",
        "collect with more rollouts, or keep the unreached rows",
    )


def _require_successes(records: Sequence[StateRecord], what: str) -> None:
    for r in records:
        if not r.counted:
            raise LearnError(
                f"the {what} has no success counts (state at episode {r.episode}, step "
                f"{r.step}), so unreached targets cannot be told apart",
                "collect the data again with this relplan (it records them), or keep every row",
            )


def _csr(cols: Sequence[np.ndarray], n_features: int) -> sp.csr_matrix:
    indptr = np.zeros(len(cols) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([len(c) for c in cols])
    indices = np.concatenate(cols).astype(np.int64) if cols else np.zeros(0, np.int64)
    data = np.ones(len(indices), dtype=np.float64)
    X = sp.csr_matrix((data, indices, indptr), shape=(len(cols), n_features))
    X.sort_indices()
    return X
