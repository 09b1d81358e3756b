"""Domain -> :class:`GroundTask` (the translation step, kept apart from search).

1. Types: each variable ranges over the objects of its type (untyped: all objects),
   narrowed by the argument types of the positive preconditions that mention it.
2. Static predicates (in no rule's effects) are evaluated here, from the start state.
3. Relaxed reachability from the start state (negative preconditions ignored, every
   outcome taken): facts and rule instances that can never occur are dropped.
4. Substitutions are found by joining the positive preconditions against the reachable
   facts (static literals first), never by a full cross product; pairwise distinct.

Before any enumeration each rule's instance count is bounded (product of its variable
domains); above ``max_groundings`` a :class:`GroundingError` names the rule and domains.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import defaultdict
from dataclasses import dataclass

from relplan.ground.durations import Distribution
from relplan.ground.signature import domain_signature
from relplan.ground.task import (
    DEFAULT_MAX_GROUNDINGS,
    WAIT_NAME,
    Conjunction,
    Effect,
    GroundRule,
    GroundTask,
    Options,
    RewardTerm,
    fact_text,
)
from relplan.lang import ast as A
from relplan.lang.check import TypeTable, option_value
from relplan.lang.diagnostics import Diagnostic, error

# A fact key: (terminate?, predicate, args)
Key = tuple[bool, str, tuple[str, ...]]


class GroundingError(Exception):
    """Grounding cannot proceed; ``diagnostic`` says why, where and what to do."""

    def __init__(self, diagnostic: Diagnostic):
        self.diagnostic = diagnostic
        super().__init__(diagnostic.headline())


@dataclass
class _Rule:
    """A rule or condition prepared for grounding."""

    name: str
    source: A.Rule | A.Condition
    variables: list[str]
    domains: dict[str, list[str]]
    positive: list[A.Literal]
    negative: list[A.Literal]
    outcomes: tuple[A.Outcome, ...]
    probabilities: tuple[float, ...]


def domain_hash(domain: A.Domain) -> str:
    """A content hash of the domain's logic: the same rules give the same hash wherever
    and however the files are laid out (spans, file names and comments aside)."""
    data = A.structure(domain)
    data.pop("files", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def options_of(domain: A.Domain) -> Options:
    opts = {s.name: option_value(s) for s in domain.options}
    rew = {s.name: option_value(s) for s in domain.rewards}
    return Options(
        wait=bool(opts.get("wait", True)),
        discount=float(opts.get("discount", 1.0)),
        horizon=int(opts.get("horizon", 100)),
        max_chaining=int(opts.get("max_chaining", 100)),
        goal_reward=float(rew.get("goal", 1.0)),
        step_cost=float(rew.get("step_cost", 0.0)),
        time_cost=float(rew.get("time_cost", 0.0)),
        dead_end_cost=float(rew.get("dead_end", 0.0)),
    )


class Grounder:
    def __init__(self, domain: A.Domain, max_groundings: int = DEFAULT_MAX_GROUNDINGS):
        self.domain = domain
        self.max_groundings = max_groundings
        self.types = TypeTable(domain.types)
        self.object_names = [o.name for o in domain.objects]
        self.object_order = {n: i for i, n in enumerate(self.object_names)}
        self.objects_of: dict[str, list[str]] = defaultdict(list)
        for o in domain.objects:
            for t in self.types.ancestors(o.type):
                self.objects_of[t].append(o.name)
        self.objects_of[A.ROOT_TYPE] = list(self.object_names)
        self.preds = {p.name: p for p in domain.predicates}
        self.pred_order = {p.name: i for i, p in enumerate(domain.predicates)}
        rules = (*domain.decision_rules, *domain.world_rules)
        self.dynamic = {
            lit.predicate
            for r in rules
            for out in r.outcomes
            for lit in out.literals
            if not lit.terminate
        } | {p.name for p in domain.activities}
        self.static_true: set[Key] = set()
        for lit in domain.start:
            if lit.predicate not in self.dynamic:
                self.static_true.add(self._key(lit, {}))

    # -- helpers ----------------------------------------------------------------------
    def _key(self, lit: A.Literal, sub: dict[str, str]) -> Key:
        return (lit.terminate, lit.predicate, tuple(map(sub.get, lit.args, lit.args)))

    def is_static(self, lit: A.Literal) -> bool:
        return not lit.terminate and lit.predicate not in self.dynamic

    def prepare(self, name: str, source: A.Rule | A.Condition, lits, outcomes, probs) -> _Rule:
        variables = [v.name for v in source.variables]
        domains: dict[str, list[str]] = {}
        for v in source.variables:
            allowed = set(self.objects_of.get(v.type or A.ROOT_TYPE, []))
            for lit in lits:
                if lit.negated:
                    continue
                arg_types = self._arg_types(lit)
                for a, t in zip(lit.args, arg_types, strict=False):
                    if a == v.name:
                        allowed &= set(self.objects_of.get(t, []))
            domains[v.name] = [o for o in self.object_names if o in allowed]
        return _Rule(
            name=name,
            source=source,
            variables=variables,
            domains=domains,
            positive=[lit for lit in lits if not lit.negated],
            negative=[lit for lit in lits if lit.negated],
            outcomes=outcomes,
            probabilities=probs,
        )

    def _arg_types(self, lit: A.Literal) -> tuple[str, ...]:
        decl = self.preds.get(lit.predicate)
        return decl.arg_types if decl else ()

    def check_size(self, r: _Rule) -> None:
        estimate = math.prod(len(r.domains[v]) for v in r.variables) if r.variables else 1
        if estimate > self.max_groundings:
            shown = ", ".join(f"{v}: {len(r.domains[v])} objects" for v in r.variables)
            raise GroundingError(
                error(
                    "RP301",
                    f"rule `{r.name}` could have up to {estimate:,} ground instances "
                    f"(limit {self.max_groundings:,}); its variables range over {shown}",
                    r.source.span,
                    "give its variables narrower types, add preconditions that bind them, "
                    "or raise the limit with --max-groundings",
                )
            )

    def substitutions(
        self,
        r: _Rule,
        facts: dict[str, set[tuple[str, ...]]],
        delta: dict[str, set[tuple[str, ...]]] | None = None,
        old: dict[str, set[tuple[str, ...]]] | None = None,
    ) -> list[dict[str, str]]:
        """Every pairwise-distinct substitution whose positive preconditions are in ``facts``
        (static ones in the start state), sorted by the objects' order.

        With ``delta`` (the facts new since ``old``), only the substitutions that use at
        least one new fact, each once (semi-naive evaluation): dynamic literal ``j`` is
        matched against ``delta``, the ones before it against ``old``, the ones after it
        against ``facts``. Each literal is matched through a hash index on the arguments
        that earlier literals have already bound (a join, never a cross product).
        """
        var_set = set(r.variables)
        domain_sets = {v: set(d) for v, d in r.domains.items()}
        # Static literals first (cheap and selective), then by how many arguments are constants.
        ordered = sorted(
            r.positive,
            key=lambda lit: (not self.is_static(lit), -sum(a not in var_set for a in lit.args)),
        )
        # For each literal: which argument positions are already bound (constants or
        # variables bound by earlier literals) and which bind a variable first.
        plans: list[tuple[tuple[int, ...], tuple[tuple[int, str], ...], tuple[int, ...]]] = []
        bound: set[str] = set()
        for lit in ordered:
            fixed: list[int] = []
            binds: list[tuple[int, str]] = []
            repeats: list[int] = []  # positions repeating a variable bound in this literal
            seen: dict[str, int] = {}
            for i, a in enumerate(lit.args):
                if a not in var_set or a in bound:
                    fixed.append(i)
                elif a in seen:
                    repeats.append(i)
                else:
                    seen[a] = i
                    binds.append((i, a))
            plans.append((tuple(fixed), tuple(binds), tuple(repeats)))
            bound |= set(seen)

        static_rows: dict[str, set[tuple[str, ...]]] = {}

        def rows_of(
            lit: A.Literal, tables: dict[str, set[tuple[str, ...]]]
        ) -> set[tuple[str, ...]]:
            if self.is_static(lit):
                got = static_rows.get(lit.predicate)
                if got is None:
                    got = {k[2] for k in self.static_true if k[1] == lit.predicate and not k[0]}
                    static_rows[lit.predicate] = got
                return got
            return tables.get(("T:" if lit.terminate else "") + lit.predicate, set())

        def run(tables_per_lit: list[set[tuple[str, ...]]]) -> list[dict[str, str]]:
            indexes = []
            for (fixed, binds, repeats), lit, rows in zip(
                plans, ordered, tables_per_lit, strict=False
            ):
                index: dict[tuple[str, ...], list[tuple[str, ...]]] = defaultdict(list)
                for args in rows:
                    if len(args) != len(lit.args):
                        continue
                    # Repeated variables within the literal must match their first binding.
                    if repeats and any(
                        args[i] != args[lit.args.index(lit.args[i])] for i in repeats
                    ):
                        continue
                    # Objects outside the variable's domain can never be used.
                    if any(args[i] not in domain_sets[v] for i, v in binds):
                        continue
                    index[tuple(args[i] for i in fixed)].append(args)
                indexes.append(index)
            out: list[dict[str, str]] = []

            def extend(i: int, sub: dict[str, str], used: set[str]) -> None:
                if i == len(ordered):
                    fill(sub, used)
                    return
                lit = ordered[i]
                fixed, binds, _ = plans[i]
                key = tuple(sub.get(lit.args[p], lit.args[p]) for p in fixed)
                for args in indexes[i].get(key, ()):
                    new_objs = [args[p] for p, _ in binds]
                    if len(set(new_objs)) != len(new_objs) or not used.isdisjoint(new_objs):
                        continue
                    new = dict(sub)
                    for (_, v), o in zip(binds, new_objs, strict=False):
                        new[v] = o
                    extend(i + 1, new, used.union(new_objs))

            def fill(sub: dict[str, str], used: set[str]) -> None:
                free = [v for v in r.variables if v not in sub]
                if not free:
                    out.append(sub)
                    return
                v = free[0]
                for o in r.domains[v]:
                    if o not in used:
                        fill({**sub, v: o}, used | {o})

            extend(0, {}, set())
            return out

        if delta is None:
            results = run([rows_of(lit, facts) for lit in ordered])
        else:
            assert old is not None
            results = []
            dynamic_at = [i for i, lit in enumerate(ordered) if not self.is_static(lit)]
            for j in dynamic_at:
                per_lit = []
                for i, lit in enumerate(ordered):
                    if self.is_static(lit):
                        per_lit.append(rows_of(lit, facts))
                    else:
                        per_lit.append(rows_of(lit, delta if i == j else old if i < j else facts))
                if per_lit[j]:
                    results.extend(run(per_lit))
        order = self.object_order
        results.sort(key=lambda s: tuple(order[s[v]] for v in r.variables))
        return results

    def static_ok(self, r: _Rule, sub: dict[str, str]) -> bool:
        for lit in r.negative:
            if self.is_static(lit) and self._key(lit, sub) in self.static_true:
                return False
        return True

    # -- the pipeline -------------------------------------------------------------------
    def ground(self) -> GroundTask:
        d = self.domain
        rules: list[tuple[str, _Rule]] = []
        for r in d.decision_rules:
            rules.append(
                (
                    "decision",
                    self.prepare(
                        r.name or "?", r, r.preconditions, r.outcomes, r.outcome_probabilities()
                    ),
                )
            )
        for r in d.world_rules:
            name = r.name or f"rule@{r.span.line}"
            rules.append(
                (
                    "world",
                    self.prepare(name, r, r.preconditions, r.outcomes, r.outcome_probabilities()),
                )
            )
        for _, r in rules:
            self.check_size(r)

        # Relaxed reachability.
        reach: set[Key] = set()
        start_timers: list[tuple[Key, float | Distribution]] = []
        for lit in d.start:
            if self.is_static(lit):
                continue
            k = self._key(lit, {})
            reach.add(k)
            if lit.duration is not None:
                start_timers.append((k, _length(lit)))
                reach.add((True, lit.predicate, k[2]))
        # Semi-naive: each pass joins only with the facts the previous pass added, and
        # every substitution found is kept for the instantiation below.
        found: list[list[dict[str, str]]] = [[] for _ in rules]
        old_tables: dict[str, set[tuple[str, ...]]] = {}
        delta_tables = _tables(reach)
        first = True
        while True:
            full = _tables(reach)
            new: set[Key] = set()
            for i, (_, r) in enumerate(rules):
                if first:
                    subs = self.substitutions(r, full)
                elif any(not self.is_static(lit) for lit in r.positive):
                    subs = self.substitutions(r, full, delta_tables, old_tables)
                else:
                    continue  # only static (or no) preconditions: all found in pass one
                subs = [sub for sub in subs if self.static_ok(r, sub)]
                found[i].extend(subs)
                for sub in subs:
                    for out in r.outcomes:
                        for lit in out.literals:
                            if lit.negated:
                                continue
                            k = self._key(lit, sub)
                            if k not in reach:
                                new.add(k)
                            if lit.duration is not None:
                                tk = (True, lit.predicate, k[2])
                                if tk not in reach:
                                    new.add(tk)
            first = False
            if not new:
                break
            old_tables = full
            delta_tables = _tables(new)
            reach |= new
        order = self.object_order
        for (_, r), subs in zip(rules, found, strict=False):
            subs.sort(key=lambda s, r=r: tuple(order[s[v]] for v in r.variables))

        keys = sorted(reach, key=self._fact_sort_key)
        index = {k: i for i, k in enumerate(keys)}
        tables = _tables(reach)
        facts = tuple(fact_text(k[1], k[2], k[0]) for k in keys)

        decisions: list[GroundRule] = []
        if options_of(d).wait:
            decisions.append(
                GroundRule(0, WAIT_NAME, (), (), (), (Effect(),), (1.0,), is_wait=True)
            )
        world: list[GroundRule] = []
        for (kind, r), subs in zip(rules, found, strict=False):
            target = decisions if kind == "decision" else world
            # Literal templates (terminate, predicate, args), compiled once per rule.
            pos_t = [_template(lit) for lit in r.positive if not self.is_static(lit)]
            neg_t = [_template(lit) for lit in r.negative if not self.is_static(lit)]
            out_t = [self._outcome_template(out) for out in r.outcomes]
            for sub in subs:
                get = sub.get
                pre_pos = tuple([index[(t, p, tuple(map(get, a, a)))] for t, p, a in pos_t])
                neg_ids = {index.get((t, p, tuple(map(get, a, a))), -1) for t, p, a in neg_t}
                neg_ids.discard(-1)
                outcomes = tuple([self._effect(o, sub, index, tables) for o in out_t])
                args = tuple([sub[v] for v in r.variables])
                target.append(
                    GroundRule(
                        len(target),
                        r.name,
                        args,
                        pre_pos,
                        tuple(sorted(neg_ids)),
                        outcomes,
                        r.probabilities,
                    )
                )

        terminates = {
            index[k]: index[(True, k[1], k[2])]
            for k in keys
            if not k[0]
            and k[1] in self.preds
            and self.preds[k[1]].activity
            and (True, k[1], k[2]) in index
        }
        goal, goal_reachable = self.goal(index)
        deadends = self.conditions(d.deadends, index, tables, "deadend")
        reward_terms = tuple(
            RewardTerm(t.value, self.conditions((t.condition,), index, tables, "reward"))
            for t in d.reward_terms
        )
        init = tuple(
            sorted(index[self._key(lit, {})] for lit in d.start if not self.is_static(lit))
        )
        init_timers = tuple(sorted((index[k], _mean(dur)) for k, dur in start_timers))
        init_random = tuple(
            sorted((index[k], d) for k, d in start_timers if isinstance(d, Distribution))
        )
        return GroundTask(
            name=d.name,
            problem=d.problem,
            domain_hash=domain_hash(d),
            objects=tuple(self.object_names),
            facts=facts,
            init=init,
            init_timers=init_timers,
            decisions=tuple(decisions),
            world_rules=tuple(world),
            goal=goal,
            goal_reachable=goal_reachable,
            deadends=deadends,
            reward_terms=reward_terms,
            options=options_of(d),
            terminates=terminates,
            fact_index={f: i for i, f in enumerate(facts)},
            signature=domain_signature(d),
            static_facts=tuple(
                fact_text(k[1], k[2]) for k in sorted(self.static_true, key=self._fact_sort_key)
            ),
            init_random=init_random,
        )

    def _fact_sort_key(self, k: Key) -> tuple:
        return (
            self.pred_order.get(k[1], len(self.pred_order)),
            k[0],
            tuple(self.object_order.get(a, -1) for a in k[2]),
        )

    def _outcome_template(
        self, out: A.Outcome
    ) -> list[tuple[int, bool, str, tuple[str, ...], float | Distribution]]:
        """An outcome's literals as (kind, terminate, predicate, args, duration); kind:
        0 delete, 1 delete with a wildcard, 2 start, 3 add."""
        rows = []
        for lit in out.literals:
            if lit.negated:
                kind = 1 if A.WILDCARD in lit.args else 0
            elif lit.duration is not None:
                kind = 2
            else:
                kind = 3
            rows.append((kind, lit.terminate, lit.predicate, tuple(lit.args), _length(lit)))
        return rows

    def _effect(self, template, sub: dict[str, str], index, tables) -> Effect:
        """:meth:`effect` over a compiled outcome template (same result, less work)."""
        get = sub.get
        adds: set[int] = set()
        deletes: set[int] = set()
        starts: dict[int, float] = {}
        for kind, term, pred, a, dur in template:
            if kind == 1:
                pattern = tuple(map(get, a, a))
                for args in tables.get(("T:" if term else "") + pred, ()):
                    if all(q == A.WILDCARD or q == x for q, x in zip(pattern, args, strict=False)):
                        deletes.add(index[(term, pred, args)])
                continue
            k = (term, pred, tuple(map(get, a, a)))
            if kind == 0:
                i = index.get(k)
                if i is not None:
                    deletes.add(i)
            elif kind == 2:
                starts[index[k]] = dur
            else:
                adds.add(index[k])
        return Effect(
            adds=tuple(sorted(adds - starts.keys())),
            deletes=tuple(sorted(deletes)),
            starts=tuple(sorted((f, _mean(d)) for f, d in starts.items())),
            random_starts=tuple(
                sorted((f, d) for f, d in starts.items() if isinstance(d, Distribution))
            ),
        )

    def goal(self, index) -> tuple[Conjunction, bool]:
        pos: list[int] = []
        neg: list[int] = []
        # no goal at all (RP116): no episode succeeds, it ends at a dead end or the horizon;
        # an empty conjunction would hold everywhere and end every episode in success
        reachable = bool(self.domain.goal)
        for lit in self.domain.goal:
            k = self._key(lit, {})
            if self.is_static(lit):
                if (k in self.static_true) == lit.negated:
                    reachable = False
                continue
            if lit.negated:
                if k in index:
                    neg.append(index[k])
            elif k in index:
                pos.append(index[k])
            else:
                reachable = False
        return Conjunction(tuple(sorted(set(pos))), tuple(sorted(set(neg)))), reachable

    def conditions(self, conds, index, tables, what: str) -> tuple[Conjunction, ...]:
        out: set[Conjunction] = set()
        for c in conds:
            r = self.prepare(c.name or what, c, c.literals, (), ())
            self.check_size(r)
            for sub in self.substitutions(r, tables):
                if not self.static_ok(r, sub):
                    continue
                pos = tuple(
                    sorted(
                        {
                            index[self._key(lit, sub)]
                            for lit in r.positive
                            if not self.is_static(lit)
                        }
                    )
                )
                neg = tuple(
                    sorted(
                        {
                            index[k]
                            for lit in r.negative
                            if not self.is_static(lit)
                            for k in [self._key(lit, sub)]
                            if k in index
                        }
                    )
                )
                out.add(Conjunction(pos, neg))
        return tuple(sorted(out, key=lambda c: (c.pos, c.neg)))


def _length(lit: A.Literal) -> float | Distribution:
    """A literal's duration: its fixed length, or its distribution (0.0 when none)."""
    if isinstance(lit.duration, A.Duration):
        return Distribution.of(lit.duration)
    return float(lit.duration or 0.0)


def _mean(d: float | Distribution) -> float:
    return d.mean if isinstance(d, Distribution) else d


def _template(lit: A.Literal) -> tuple[bool, str, tuple[str, ...]]:
    return (lit.terminate, lit.predicate, tuple(lit.args))


def _tables(keys: set[Key]) -> dict[str, set[tuple[str, ...]]]:
    t: dict[str, set[tuple[str, ...]]] = defaultdict(set)
    for term, pred, args in keys:
        t[("T:" if term else "") + pred].add(args)
    return t


def ground(domain: A.Domain, max_groundings: int = DEFAULT_MAX_GROUNDINGS) -> GroundTask:
    """Ground a checked domain. Raises :class:`GroundingError` past ``max_groundings``."""
    return Grounder(domain, max_groundings).ground()
