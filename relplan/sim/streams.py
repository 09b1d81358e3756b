"""Counter-based random streams: the draw contract of every command that simulates.

Every simulated row (an episode of ``relplan simulate``, the real episode of ``relplan
run``, one rollout of ``mc``/``uct``) carries a 64-bit **key**. The uniform it uses for a
purpose is a pure function of its key and a counter, SplitMix64 evaluated at that counter::

    u(key, c) = (mix64(key + (c + 1) * GOLDEN) >> 11) * 2**-53
    c         = t * 2**32 + slot

where ``t`` is the row's step counter after the decision (``steps + 1``; ``t = 0`` for the
chaining of the start state) and the slot says what the draw is for:

* slot 0: the random policy's choice (the ``k = floor(u * n)``-th of the ``n`` applicable
  decisions, in index order);
* slot 1: the decision's outcome;
* slot ``2 + round * R + r``: world rule ``r`` (of ``R``) in chaining round ``round``;
* slot ``2**31 + phase * 2**20 + f``: the length of activity fact ``f`` when it starts with
  a random duration, in phase 0 (the decision's effect, or the start state at reset) or
  ``round + 1`` (chaining round ``round``). Fixed durations draw nothing, so a task
  without random durations sees exactly the draws it saw before they existed.

So a row's draws do not depend on the batch it runs in, on which other rows are still
running, or on the order the rows are processed in: the compiled kernel runs rollouts on
all cores (``numba.prange``) and gives the same results as the numpy engine and the
reference interpreter, which follow the same streams through :class:`CounterDraws` (a
:class:`~relplan.sim.batch.BatchDraws`) and :class:`CounterDraw` (a
:class:`~relplan.sim.reference.Draws`). Keys come from a seed through :func:`stream_keys`
(SplitMix64's own sequence), so same seed, same keys, same results.

The functions here are plain numpy; :mod:`relplan.sim.step` has the compiled twins.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

GOLDEN = 0x9E3779B97F4A7C15  # SplitMix64's increment
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
SLOT_POLICY = 0
SLOT_OUTCOME = 1
SLOT_ROUND0 = 2
T_SHIFT = 32  # c = t << 32 | slot
SLOT_LENGTH0 = 1 << 31  # the lengths' slots: far above any world rule's
PHASE_SHIFT = 20  # slot = SLOT_LENGTH0 + phase << 20 + fact
MAX_LENGTH_FACTS = 1 << PHASE_SHIFT
MAX_LENGTH_PHASES = 1 << (31 - PHASE_SHIFT)
_MASK64 = (1 << 64) - 1
_U64 = np.uint64


def mix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64's output function on uint64 arrays (wrapping arithmetic)."""
    x = np.asarray(x, dtype=_U64)
    with np.errstate(over="ignore"):
        x = (x ^ (x >> _U64(30))) * _U64(MIX1)
        x = (x ^ (x >> _U64(27))) * _U64(MIX2)
    return x ^ (x >> _U64(31))


def counter(t: np.ndarray | int, slot: np.ndarray | int) -> np.ndarray:
    """The counter of draw ``slot`` at step ``t`` (uint64)."""
    return (np.asarray(t, dtype=_U64) << _U64(T_SHIFT)) | np.asarray(slot, dtype=_U64)


def uniforms(keys: np.ndarray, c: np.ndarray) -> np.ndarray:
    """u(key, c) in [0, 1), broadcast over ``keys`` and ``c`` (both uint64)."""
    keys = np.asarray(keys, dtype=_U64)
    c = np.asarray(c, dtype=_U64)
    with np.errstate(over="ignore"):
        x = mix64(keys + (c + _U64(1)) * _U64(GOLDEN))
    return (x >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def length_slot(phase: int, facts: np.ndarray | int) -> np.ndarray:
    """The slots of the lengths of activity ``facts`` started in ``phase`` (uint64)."""
    return _U64(SLOT_LENGTH0 + (phase << PHASE_SHIFT)) + np.asarray(facts, dtype=_U64)


def check_length_slots(n_facts: int, max_chaining: int) -> None:
    """The length slots of a task with random durations must not overlap: refuse a task
    too large for them (with what to do) instead of reusing a draw."""
    if n_facts > MAX_LENGTH_FACTS or max_chaining + 2 > MAX_LENGTH_PHASES:
        raise ValueError(
            f"random durations support tasks of up to {MAX_LENGTH_FACTS} facts and "
            f"max_chaining up to {MAX_LENGTH_PHASES - 2}; this one has {n_facts} facts and "
            f"max_chaining {max_chaining}: make the instance smaller or the durations fixed"
        )


def stream_keys(base: int, n: int, start: int = 0) -> np.ndarray:
    """Keys ``start .. start + n - 1`` of the family ``base``: SplitMix64's sequence."""
    i = np.arange(start, start + n, dtype=_U64)
    with np.errstate(over="ignore"):
        return mix64(_U64(base & _MASK64) + (i + _U64(1)) * _U64(GOLDEN))


def seed_base(seed: int | Sequence[int]) -> int:
    """The key family of a seed (via numpy's SeedSequence, so any int or int tuple)."""
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])


def base_from(rng: np.random.Generator) -> int:
    """A key family drawn from a generator (one 64-bit draw)."""
    return int(rng.integers(0, 1 << 64, dtype=np.uint64))


class CounterDraws:
    """:class:`~relplan.sim.batch.BatchDraws` for one ``step`` (or ``reset``) of a batch
    whose rows carry ``keys`` and stand at step counter ``t`` (per row: ``steps + 1``,
    or 0 for reset): ``decision`` is slot 1, the k-th ``round`` call chaining round k."""

    def __init__(self, keys: np.ndarray, t: np.ndarray | int):
        self.keys = np.asarray(keys, dtype=_U64)
        self.t = np.broadcast_to(np.asarray(t, dtype=_U64), self.keys.shape)
        self.base = self.t << _U64(T_SHIFT)
        self.rounds = 0

    def policy(self, n: int) -> np.ndarray:
        """The random policy's uniforms (slot 0)."""
        self._check(n)
        return uniforms(self.keys, self.base | _U64(SLOT_POLICY))

    def decision(self, n: int) -> np.ndarray:
        self._check(n)
        return uniforms(self.keys, self.base | _U64(SLOT_OUTCOME))

    def round(self, n: int, rules: int) -> np.ndarray:
        self._check(n)
        slots = np.arange(rules, dtype=_U64) + _U64(SLOT_ROUND0 + self.rounds * rules)
        self.rounds += 1
        return uniforms(self.keys[:, None], self.base[:, None] | slots[None, :])

    def lengths(self, rows: np.ndarray, facts: np.ndarray) -> np.ndarray:
        """The uniforms of the lengths of ``facts`` started in rows ``rows`` (pairwise) in
        the current phase: 0 before the first ``round`` call, k + 1 after the k-th."""
        rows = np.asarray(rows, dtype=np.int64)
        return uniforms(self.keys[rows], self.base[rows] | length_slot(self.rounds, facts))

    def _check(self, n: int) -> None:
        if n != self.keys.size:
            raise ValueError(f"draws for {self.keys.size} rows asked for {n}")


class CounterDraw:
    """:class:`~relplan.sim.reference.Draws` for the reference interpreter's ``step`` of
    one row with ``key`` at step counter ``t`` (the same numbers as :class:`CounterDraws`)."""

    def __init__(self, key: int, t: int):
        self.key = np.array([key & _MASK64], dtype=_U64)
        self.base = int(t) << T_SHIFT
        self.rounds = 0

    def policy(self) -> float:
        return float(uniforms(self.key, np.array([self.base | SLOT_POLICY], dtype=_U64))[0])

    def decision(self) -> float:
        return float(uniforms(self.key, np.array([self.base | SLOT_OUTCOME], dtype=_U64))[0])

    def round(self, n: int) -> list[float]:
        slots = np.arange(n, dtype=_U64) + _U64(SLOT_ROUND0 + self.rounds * n)
        self.rounds += 1
        return uniforms(self.key, _U64(self.base) | slots).tolist()

    def length(self, fact: int) -> float:
        slot = length_slot(self.rounds, np.array([fact]))
        return float(uniforms(self.key, _U64(self.base) | slot)[0])


def choose_kth(applicable: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The random policy on (B, D) bool with one uniform per row: the ``floor(u * n)``-th
    applicable decision (index order), 0 where none is applicable."""
    counts = applicable.sum(axis=1, dtype=np.int64)
    k = (u * counts).astype(np.int64)
    csum = applicable.cumsum(axis=1, dtype=np.int64)
    choice = (csum <= k[:, None]).sum(axis=1, dtype=np.int64)
    return np.where(counts > 0, choice, 0)
