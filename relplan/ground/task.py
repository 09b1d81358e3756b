"""The grounded task: everything the simulators and planners need, over integer fact ids.

A :class:`GroundTask` is produced by :func:`relplan.ground.ground` and never changes.
Facts are numbered ``0..n_facts-1``; ``facts[i]`` is the canonical text of fact ``i``
(``"(grasped A1 Handle)"``, ``"(Terminate grasping A1 Handle)"``). Decisions are numbered
``0..n_decisions-1``; when WAIT is enabled it is decision 0, as in the thesis's data files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from relplan.ground.durations import Distribution

if TYPE_CHECKING:
    from relplan.ground.signature import DomainSignature

WAIT_NAME = "WAIT"

# The grounder refuses a task with more rule instances than this (``--max-groundings``).
DEFAULT_MAX_GROUNDINGS = 10**7


@dataclass(frozen=True)
class Effect:
    """One outcome: delete, then add, then start activities (add with a timer).

    ``starts`` lists every started activity with its length; for one whose length is
    random that is the distribution's mean (what the heuristics and the determinisation
    use), and ``random_starts`` gives its distribution: the simulators draw the length
    when the activity starts (docs/semantics.md, "Random durations")."""

    adds: tuple[int, ...] = ()
    deletes: tuple[int, ...] = ()
    starts: tuple[tuple[int, float], ...] = ()
    random_starts: tuple[tuple[int, Distribution], ...] = ()


@dataclass(frozen=True)
class GroundRule:
    """A ground decision or world-rule instance."""

    index: int
    rule: str  # the rule's name (world rules without a name: "rule@LINE")
    args: tuple[str, ...]
    pre_pos: tuple[int, ...]
    pre_neg: tuple[int, ...]
    outcomes: tuple[Effect, ...]
    probabilities: tuple[float, ...]
    is_wait: bool = False

    @property
    def name(self) -> str:
        """`activate_grasping A1 Handle` (the thesis's spelling), or `WAIT`."""
        return " ".join((self.rule, *self.args))

    @property
    def deterministic(self) -> bool:
        return len(self.outcomes) == 1


@dataclass(frozen=True)
class Conjunction:
    """A ground conjunction of literals: every ``pos`` fact holds, no ``neg`` fact does."""

    pos: tuple[int, ...]
    neg: tuple[int, ...] = ()


@dataclass(frozen=True)
class RewardTerm:
    """``value`` is earned after a decision whose resulting state matches any conjunction."""

    value: float
    conjunctions: tuple[Conjunction, ...]


@dataclass(frozen=True)
class Options:
    wait: bool = True
    discount: float = 1.0
    horizon: int = 100
    max_chaining: int = 100
    goal_reward: float = 0.0
    step_cost: float = 0.0
    time_cost: float = 0.0
    dead_end_cost: float = 0.0


@dataclass(frozen=True)
class GroundTask:
    name: str
    problem: str | None
    domain_hash: str  # sha256 of the domain's structure (spans aside)
    objects: tuple[str, ...]
    facts: tuple[str, ...]
    init: tuple[int, ...]
    init_timers: tuple[tuple[int, float], ...]
    decisions: tuple[GroundRule, ...]
    world_rules: tuple[GroundRule, ...]
    goal: Conjunction
    goal_reachable: bool  # False: the goal can never hold (a literal unreachable, or no goal)
    deadends: tuple[Conjunction, ...]
    reward_terms: tuple[RewardTerm, ...]
    options: Options
    # activity fact id -> its (Terminate ...) fact id
    terminates: dict[int, int] = field(default_factory=dict)
    fact_index: dict[str, int] = field(default_factory=dict)
    # the domain's shared parts (types, predicates, rules, rewards): equal across instances
    signature: DomainSignature | None = None
    # facts that hold in every state (no rule changes them), compiled out of ``facts``
    static_facts: tuple[str, ...] = ()
    # start-state activities with a random length (``init_timers`` holds their means)
    init_random: tuple[tuple[int, Distribution], ...] = ()

    def distributions(self) -> set[Distribution]:
        """Every distribution a start of the task draws its length from."""
        found = {
            d
            for r in (*self.decisions, *self.world_rules)
            for e in r.outcomes
            for _, d in e.random_starts
        }
        return found | {d for _, d in self.init_random}

    @property
    def random_durations(self) -> bool:
        """Whether some activity has a random length."""
        return bool(self.init_random) or any(
            e.random_starts for r in (*self.decisions, *self.world_rules) for e in r.outcomes
        )

    @property
    def continuous_durations(self) -> list[str]:
        """The continuous distributions of the task, as written (for error messages)."""
        return sorted(str(d) for d in self.distributions() if not d.discrete)

    @property
    def n_facts(self) -> int:
        return len(self.facts)

    @property
    def n_decisions(self) -> int:
        return len(self.decisions)

    @property
    def wait_index(self) -> int | None:
        return 0 if self.decisions and self.decisions[0].is_wait else None

    def decision_index(self, name: str) -> int:
        """The index of a decision given by name (`WAIT`, `activate_grasping A1 Handle`)."""
        norm = " ".join(name.strip().strip("()").split())
        for d in self.decisions:
            if d.name == norm:
                return d.index
        raise KeyError(name)

    def fact_names(self, ids) -> list[str]:
        return [self.facts[i] for i in ids]


def fact_text(predicate: str, args: tuple[str, ...], terminate: bool = False) -> str:
    head = ("Terminate", predicate) if terminate else (predicate,)
    return "(" + " ".join((*head, *args)) + ")"
