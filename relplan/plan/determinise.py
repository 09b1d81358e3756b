"""The all-outcomes determinisation of a grounded task, delete-relaxed, as plain operators.

Every outcome of a decision or of a world rule becomes a deterministic operator (Yoon, Fern &
Givan's all-outcomes determinisation, as FF-Replan uses it); the heuristics of
:mod:`relplan.plan.relaxation` then ignore the operators' deletes (Bonet & Geffner 2001;
Hoffmann & Nebel 2001). The semantics of docs/semantics.md map onto operators over an
*extended* fact set:

- **facts** ``0..F-1`` are the task's facts;
- **not-facts** ``F..F+N-1``: for every fact ``p`` that some precondition or the goal
  requires to be *absent*, a fact "not p", true in a state exactly when ``p`` is not. An
  outcome that deletes ``p`` (and does not add it back) adds "not p". This is the standard
  compilation of negative preconditions into positive ones (Gazen & Knoblock 1997; Fast
  Downward's translator does the same for the relaxation); it keeps what the task says:
  ``(busy X)!`` is not free, it costs whatever frees ``X``, and an action whose negative
  precondition can never become true again is recognised as a dead end (ignoring negative
  preconditions would make every such state look alive);
- **running facts** ``F+N..F+N+M-1``: "activity ``a`` is running" for every activity that
  can carry a timer, true in a state when ``a`` holds with a remaining timer > 0.

Operators (each with a cost in *decisions* and a *duration*):

- a **decision outcome**: the decision's positive preconditions and not-facts for its
  negative ones; it adds the outcome's adds and started activities (and not-facts for its
  deletes); 1 decision, no time. Outcomes of probability 0 (as :func:`choose_outcome` measures
  them) are left out. WAIT is not an operator of its own: it only matters when an activity
  ends, and that is what the next two kinds are;
- a **world-rule outcome**: the same from a world rule; 0 decisions, no time (world rules
  fire by themselves, within the decision that triggers them);
- an **activity end chained to its start**: for every outcome (of a decision or a world
  rule) that starts activity ``a`` with duration ``d``, an operator with that outcome's
  preconditions that adds ``(Terminate a)``: the start's decisions plus the one WAIT that
  ends it, and duration ``d``. The world rules that react to ``(Terminate a)`` then apply as
  world-rule operators at no cost, so a start, its end and its consequences chain;
- an **end of a running activity**: "``a`` is running" -> ``(Terminate a)``, 1 decision (a
  WAIT) and the activity's remaining time in the state (``timer_fact`` says whose).

Why this is a relaxation (so that h_max is admissible and h_max = inf proves a dead end):
every fact a real execution adds at decision ``t`` is added by an operator whose
preconditions held earlier in it, at a cost of at most the decisions (or time) between them:
a decision's outcome at its own decision, a world rule within the same decision, an
activity's ``Terminate`` at the WAIT that ends it, at least one decision and exactly ``d``
time units after its start (or its remaining timer, for an activity running in the state).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from relplan.ground.task import Effect, GroundRule, GroundTask
from relplan.sim.outcomes import outcome_probabilities

OperatorKind = Literal["decision", "world", "end", "running"]


@dataclass(frozen=True)
class RelaxedOperator:
    """One deterministic, delete-free operator over extended fact ids."""

    name: str
    kind: OperatorKind
    pre: tuple[int, ...]
    add: tuple[int, ...]
    decisions: float  # decisions it takes (WAITs included)
    duration: float  # time it takes; kind "running": the remaining timer (see timer_fact)
    source: int = -1  # the decision or world-rule index (-1 for "running")
    outcome: int = -1  # the outcome index within that rule
    origin: str = ""  # whose index ``source`` is: "decision" or "world" ("" for "running")
    timer_fact: int = -1  # kind "running": the activity whose remaining timer is the time


@dataclass(frozen=True)
class Determinisation:
    """The delete-relaxed all-outcomes determinisation of ``task``."""

    task: GroundTask
    fact_names: tuple[str, ...]  # extended facts: task facts, "(not p)", "(running a)"
    negated: tuple[int, ...]  # not-fact F + i stands for "task fact negated[i] is absent"
    running: tuple[int, ...]  # running fact F + N + j: activity running[j] has a timer
    operators: tuple[RelaxedOperator, ...]
    goal: tuple[int, ...]  # extended fact ids that must all hold
    goal_reachable: bool  # False: a goal literal can never hold (the grounder's verdict)

    @property
    def n_facts(self) -> int:
        return len(self.fact_names)

    @property
    def has_durations(self) -> bool:
        """Whether any operator takes time (some activity is started or running at start)."""
        return bool(self.running) or any(op.duration > 0 for op in self.operators)

    def state_facts(self, facts: np.ndarray, timers: np.ndarray) -> np.ndarray:
        """(F_ext,) bool: the extended facts that hold in a state given as a task-fact row and
        a timer row (as in a :class:`~relplan.sim.batch.BatchState`)."""
        f = np.asarray(facts, dtype=bool)
        t = np.asarray(timers, dtype=np.float64)
        neg = np.asarray(self.negated, dtype=np.int64)
        run = np.asarray(self.running, dtype=np.int64)
        return np.concatenate([f, ~f[neg], f[run] & (t[run] > 0)])


def _not_facts(task: GroundTask) -> list[int]:
    """Every task fact some precondition or the goal needs absent, in id order."""
    needed: set[int] = set(task.goal.neg)
    for rule in (*task.decisions, *task.world_rules):
        needed.update(rule.pre_neg)
    return sorted(needed)


def determinise(task: GroundTask) -> Determinisation:
    """Build the relaxed operators of ``task`` (see the module docstring)."""
    n = task.n_facts
    negated = _not_facts(task)
    not_of = {p: n + i for i, p in enumerate(negated)}
    running = sorted(task.terminates)
    run_of = {a: n + len(negated) + j for j, a in enumerate(running)}
    names = [*task.facts]
    names += ["(not " + task.facts[p] + ")" for p in negated]
    names += ["(running " + task.facts[a].strip("()") + ")" for a in running]

    ops: list[RelaxedOperator] = []

    def outcome_ops(rule: GroundRule, kind: OperatorKind, cost: float) -> None:
        pre = tuple(sorted({*rule.pre_pos, *(not_of[p] for p in rule.pre_neg)}))
        probs = outcome_probabilities(rule.probabilities)
        many = len(rule.outcomes) > 1
        for k, (effect, p) in enumerate(zip(rule.outcomes, probs, strict=True)):
            if p <= 0.0:
                continue
            label = rule.name + (f" #{k + 1}" if many else "")
            ops.append(
                RelaxedOperator(
                    label, kind, pre, _adds(effect, not_of), cost, 0.0, rule.index, k, kind
                )
            )
            for act, dur in effect.starts:
                term = task.terminates.get(act)
                if term is None:  # not an activity: a start without an end (cannot happen)
                    continue
                ops.append(
                    RelaxedOperator(
                        f"{label} ... WAIT: {task.facts[term]}",
                        "end",
                        pre,
                        (term,),
                        cost + 1.0,
                        float(dur),
                        rule.index,
                        k,
                        kind,
                    )
                )

    for d in task.decisions:
        if not d.is_wait:
            outcome_ops(d, "decision", 1.0)
    for w in task.world_rules:
        outcome_ops(w, "world", 0.0)
    for a in running:
        ops.append(
            RelaxedOperator(
                f"WAIT: {task.facts[task.terminates[a]]}",
                "running",
                (run_of[a],),
                (task.terminates[a],),
                1.0,
                0.0,
                timer_fact=a,
            )
        )
    goal = tuple(sorted({*task.goal.pos, *(not_of[p] for p in task.goal.neg)}))
    return Determinisation(
        task=task,
        fact_names=tuple(names),
        negated=tuple(negated),
        running=tuple(running),
        operators=tuple(ops),
        goal=goal,
        goal_reachable=task.goal_reachable,
    )


def without_risky_outcomes(
    det: Determinisation, fatal: frozenset[tuple[str, int, int]] = frozenset()
) -> Determinisation:
    """The determinisation without the outcomes of rules that could have gone into a dead
    end: where a random world rule (an activity's end, say) has an outcome that adds a fact
    some ``deadend`` conjunction needs, or a random rule has an outcome in ``fatal``
    (``(kind, rule index, outcome)``, kind "decision" or "world": undeclared dead ends, as
    :func:`relplan.plan.fatal.fatal_outcomes` finds them), its other outcomes are dropped,
    so that a relaxed plan cannot count on the rule's luck. (The dangerous outcome itself
    stays: it only adds what the dead end has.) The estimate of the safe ways to the goal;
    inf where only risky ones lead there (see relplan.plan.thts.risk).

    A lucky outcome of a world rule that an activity's end triggers stays for an activity
    *running in the state* (the operator then also needs its running fact): that gamble is
    taken already, and the search weighs its odds exactly (:mod:`relplan.plan.thts.risk`);
    dropping it would value the state as if the activity could only end badly, or, where
    that leaves no safe way, fall back on the estimate that counts on every future gamble."""
    task = det.task
    deadly = {f for c in task.deadends for f in c.pos}
    bad: dict[tuple[str, int], set[int]] = {}
    for kind, index, k in fatal:
        bad.setdefault((kind, index), set()).add(k)
    for w in task.world_rules:
        if len(w.outcomes) > 1:
            declared = {k for k, e in enumerate(w.outcomes) if deadly & {*e.adds}}
            if declared:
                bad.setdefault(("world", w.index), set()).update(declared)
    rules = {"decision": task.decisions, "world": task.world_rules}
    risky = {
        (kind, index, k)
        for (kind, index), ks in bad.items()
        for k in range(len(rules[kind][index].outcomes))
        if k not in ks
    }
    n_task = len(task.facts)
    run_fact = {
        task.terminates[a]: n_task + len(det.negated) + j for j, a in enumerate(det.running)
    }
    ops: list[RelaxedOperator] = []
    for op in det.operators:
        if (op.origin, op.source, op.outcome) not in risky:
            ops.append(op)
        elif op.kind == "world":
            running = [run_fact[f] for f in op.pre if f in run_fact]
            if running:
                ops.append(replace(op, pre=tuple(sorted({*op.pre, *running}))))
    return replace(det, operators=tuple(ops))


def _adds(effect: Effect, not_of: dict[int, int]) -> tuple[int, ...]:
    """What an outcome makes true, deletes ignored: its adds, its started activities, and
    the not-facts of what it deletes without adding back."""
    made = {*effect.adds, *(f for f, _ in effect.starts)}
    gone = {not_of[f] for f in effect.deletes if f in not_of and f not in made}
    return tuple(sorted(made | gone))
