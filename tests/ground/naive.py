"""A deliberately naive grounder, the oracle for `relplan.ground` (issue 11).

Written from docs/semantics.md ("Grounding") and docs/language.md, not from the grounder's
code: every typed, pairwise-distinct substitution of every rule is enumerated (a full
cross product), and each literal is checked against the reachable facts or, for a static
predicate, against the start state. Reachability is a plain fixpoint that re-fires every
instance until nothing new appears. It works on fact *names* (`(at R1 Hall)`), so it
shares neither ids nor indexes with the grounder; :func:`by_name` turns a
:class:`GroundTask` into the same shape for comparison.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from relplan.ground import GroundTask
from relplan.ground.durations import Distribution
from relplan.lang import ast as A

ROOT = "thing"
# (terminate?, predicate, args)
Key = tuple[bool, str, tuple[str, ...]]


def text(key: Key) -> str:
    term, pred, args = key
    return "(" + " ".join((*(("Terminate",) if term else ()), pred, *args)) + ")"


Start = tuple[str, float | Distribution]  # (activity fact, its length or distribution)


@dataclass(frozen=True)
class NamedRule:
    name: str
    pre_pos: frozenset[str]
    pre_neg: frozenset[str]
    # per outcome: (adds, deletes, starts as (fact, duration) pairs; a random duration is
    # its Distribution)
    outcomes: tuple[tuple[frozenset[str], frozenset[str], frozenset[Start]], ...]
    probabilities: tuple[float, ...]


@dataclass(frozen=True)
class NamedConj:
    pos: frozenset[str]
    neg: frozenset[str]


@dataclass(frozen=True)
class Named:
    """A ground task in names: what the oracle computes and what :func:`by_name` reads."""

    facts: tuple[str, ...]
    init: frozenset[str]
    init_timers: frozenset[tuple[str, float | Distribution]]
    decisions: tuple[NamedRule, ...]
    world_rules: tuple[NamedRule, ...]
    goal: NamedConj
    goal_reachable: bool
    deadends: frozenset[NamedConj]
    reward_terms: tuple[tuple[float, frozenset[NamedConj]], ...]
    terminates: frozenset[tuple[str, str]]


def by_name(task: GroundTask) -> Named:
    f = task.facts

    def names(ids) -> frozenset[str]:
        return frozenset(f[i] for i in ids)

    def conj(c) -> NamedConj:
        return NamedConj(names(c.pos), names(c.neg))

    def rule(r) -> NamedRule:
        return NamedRule(
            r.name,
            names(r.pre_pos),
            names(r.pre_neg),
            tuple(
                (
                    names(o.adds),
                    names(o.deletes),
                    frozenset((f[i], dict(o.random_starts).get(i, d)) for i, d in o.starts),
                )
                for o in r.outcomes
            ),
            tuple(r.probabilities),
        )

    return Named(
        facts=tuple(f),
        init=names(task.init),
        init_timers=frozenset(
            (f[i], dict(task.init_random).get(i, d)) for i, d in task.init_timers
        ),
        decisions=tuple(rule(r) for r in task.decisions),
        world_rules=tuple(rule(r) for r in task.world_rules),
        goal=conj(task.goal),
        goal_reachable=task.goal_reachable,
        deadends=frozenset(conj(c) for c in task.deadends),
        reward_terms=tuple(
            (t.value, frozenset(conj(c) for c in t.conjunctions)) for t in task.reward_terms
        ),
        terminates=frozenset((f[a], f[t]) for a, t in task.terminates.items()),
    )


class NaiveGrounder:
    def __init__(self, domain: A.Domain):
        self.d = domain
        parent = {t.name: (t.parent or ROOT) for t in domain.types}
        self.objects = [o.name for o in domain.objects]

        def is_a(typ: str, want: str) -> bool:
            seen = set()
            while typ not in seen:
                if typ == want:
                    return True
                seen.add(typ)
                typ = parent.get(typ, ROOT)
            return want == ROOT

        self.obj_type = {o.name: o.type for o in domain.objects}
        self.is_a = is_a
        self.arg_types = {p.name: p.arg_types for p in domain.predicates}
        self.activities = {p.name for p in domain.predicates if p.activity}
        rules = [*domain.decision_rules, *domain.world_rules]
        in_effects = {
            lit.predicate
            for r in rules
            for out in r.outcomes
            for lit in out.literals
            if not lit.terminate
        }
        self.static_preds = {
            p.name for p in domain.predicates if p.name not in in_effects and not p.activity
        }
        self.static_true = {
            (lit.predicate, lit.args) for lit in domain.start if self.is_static(lit)
        }

    def is_static(self, lit: A.Literal) -> bool:
        return not lit.terminate and lit.predicate in self.static_preds

    @staticmethod
    def key(lit: A.Literal, sub: dict[str, str]) -> Key:
        return (lit.terminate, lit.predicate, tuple(sub.get(a, a) for a in lit.args))

    def all_substitutions(self, variables, literals) -> list[dict[str, str]]:
        """The full cross product of the variables' domains, pairwise distinct."""
        domains = []
        for v in variables:
            allowed = [o for o in self.objects if self.is_a(self.obj_type[o], v.type or ROOT)]
            for lit in literals:
                if lit.negated:
                    continue
                types = self.arg_types.get(lit.predicate, ())
                for a, t in zip(lit.args, types, strict=False):
                    if a == v.name:
                        allowed = [o for o in allowed if self.is_a(self.obj_type[o], t)]
            domains.append(allowed)
        names = [v.name for v in variables]
        return [
            dict(zip(names, combo, strict=True))
            for combo in itertools.product(*domains)
            if len(set(combo)) == len(combo)
        ]

    def holds(self, lit: A.Literal, sub: dict[str, str], reach: set[Key]) -> bool:
        """Does the literal hold (positive) / is it satisfiable (negative), relaxed."""
        k = self.key(lit, sub)
        if self.is_static(lit):
            truth = (k[1], k[2]) in self.static_true
            return truth != lit.negated
        if lit.negated:
            return True  # relaxed: negative dynamic preconditions are ignored
        return k in reach

    def applicable(self, lits, sub, reach) -> bool:
        return all(self.holds(lit, sub, reach) for lit in lits)

    def ground(self) -> Named:
        d = self.d
        rules = [("decision", r, r.name or "?") for r in d.decision_rules] + [
            ("world", r, r.name or f"rule@{r.span.line}") for r in d.world_rules
        ]
        candidates = [
            (kind, r, name, self.all_substitutions(r.variables, r.preconditions))
            for kind, r, name in rules
        ]
        reach: set[Key] = set()
        init_timers: set[tuple[str, float]] = set()
        for lit in d.start:
            if self.is_static(lit):
                continue
            reach.add(self.key(lit, {}))
            if lit.duration is not None:
                reach.add((True, lit.predicate, lit.args))
                init_timers.add((text(self.key(lit, {})), _length(lit.duration)))
        init = frozenset(text(self.key(lit, {})) for lit in d.start if not self.is_static(lit))
        changed = True
        while changed:
            changed = False
            for _, r, _, subs in candidates:
                for sub in subs:
                    if not self.applicable(r.preconditions, sub, reach):
                        continue
                    for out in r.outcomes:
                        for lit in out.literals:
                            if lit.negated:
                                continue
                            new = [self.key(lit, sub)]
                            if lit.duration is not None:
                                new.append((True, lit.predicate, new[0][2]))
                            for k in new:
                                if k not in reach:
                                    reach.add(k)
                                    changed = True

        pred_rank = {p.name: i for i, p in enumerate(d.predicates)}
        obj_rank = {o: i for i, o in enumerate(self.objects)}
        facts = tuple(
            text(k)
            for k in sorted(
                reach, key=lambda k: (pred_rank[k[1]], k[0], tuple(obj_rank[a] for a in k[2]))
            )
        )

        def instance(name: str, r: A.Rule, sub: dict[str, str]) -> NamedRule:
            pos = frozenset(
                text(self.key(lit, sub))
                for lit in r.preconditions
                if not lit.negated and not self.is_static(lit)
            )
            neg = frozenset(
                text(self.key(lit, sub))
                for lit in r.preconditions
                if lit.negated and not self.is_static(lit) and self.key(lit, sub) in reach
            )
            outcomes = []
            for out in r.outcomes:
                adds, deletes, starts = set(), set(), {}
                for lit in out.literals:
                    k = self.key(lit, sub)
                    if lit.negated:
                        for f in reach:
                            if (f[0], f[1]) == (k[0], k[1]) and len(f[2]) == len(k[2]):
                                if all(
                                    p in (A.WILDCARD, x) for p, x in zip(k[2], f[2], strict=True)
                                ):
                                    deletes.add(text(f))
                    elif lit.duration is not None:
                        starts[text(k)] = _length(lit.duration)
                    else:
                        adds.add(text(k))
                outcomes.append(
                    (
                        frozenset(adds - starts.keys()),
                        frozenset(deletes),
                        frozenset(starts.items()),
                    )
                )
            probs = r.probabilities
            if probs is None:
                probs = tuple(1.0 / len(r.outcomes) for _ in r.outcomes)
            args = " ".join(sub[v.name] for v in r.variables)
            return NamedRule(
                f"{name} {args}" if args else name, pos, neg, tuple(outcomes), tuple(probs)
            )

        wait = True
        for s in d.options:
            if s.name == "wait":
                wait = s.value in ("on", "true", "yes") or s.value is True or s.value == 1
        decisions: list[NamedRule] = []
        if wait:
            decisions.append(
                NamedRule("WAIT", frozenset(), frozenset(), ((frozenset(),) * 3,), (1.0,))
            )
        world: list[NamedRule] = []
        for kind, r, name, subs in candidates:
            target = decisions if kind == "decision" else world
            target.extend(
                instance(name, r, sub)
                for sub in subs
                if self.applicable(r.preconditions, sub, reach)
            )

        def conjunctions(cond: A.Condition) -> frozenset[NamedConj]:
            out = set()
            for sub in self.all_substitutions(cond.variables, cond.literals):
                if not self.applicable(cond.literals, sub, reach):
                    continue
                pos = frozenset(
                    text(self.key(lit, sub))
                    for lit in cond.literals
                    if not lit.negated and not self.is_static(lit)
                )
                neg = frozenset(
                    text(self.key(lit, sub))
                    for lit in cond.literals
                    if lit.negated and not self.is_static(lit) and self.key(lit, sub) in reach
                )
                out.add(NamedConj(pos, neg))
            return frozenset(out)

        goal_pos, goal_neg, reachable = set(), set(), bool(d.goal)  # no goal: no success
        for lit in d.goal:
            k = self.key(lit, {})
            if self.is_static(lit):
                reachable &= self.holds(lit, {}, reach)
            elif lit.negated:
                if k in reach:
                    goal_neg.add(text(k))
            elif k in reach:
                goal_pos.add(text(k))
            else:
                reachable = False

        return Named(
            facts=facts,
            init=init,
            init_timers=frozenset(init_timers),
            decisions=tuple(decisions),
            world_rules=tuple(world),
            goal=NamedConj(frozenset(goal_pos), frozenset(goal_neg)),
            goal_reachable=reachable,
            deadends=frozenset(c for cond in d.deadends for c in conjunctions(cond)),
            reward_terms=tuple((t.value, conjunctions(t.condition)) for t in d.reward_terms),
            terminates=frozenset(
                (text(k), text((True, k[1], k[2])))
                for k in reach
                if not k[0] and k[1] in self.activities and (True, k[1], k[2]) in reach
            ),
        )


def naive_ground(domain: A.Domain) -> Named:
    return NaiveGrounder(domain).ground()


def _length(d: float | A.Duration) -> float | Distribution:
    """A fixed length, or a random one's distribution (compared as a whole)."""
    return Distribution.of(d) if isinstance(d, A.Duration) else float(d)
