"""Lints on the grounded task (relaxed reachability): RP402, RP403, RP404, RP408.

The grounder keeps only the facts and rule instances reachable from the start state
when deletes are ignored, so a rule with no ground instance can never fire and a goal
fact that is not among the facts can never be reached. These lints apply to a task
(a file with a start state or a goal); a library file of rules alone has no objects.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator

from relplan.ground import GroundingError, GroundTask
from relplan.ground.grounder import Grounder
from relplan.ground.task import fact_text
from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, warning

# Lints must stay fast: a task bigger than this is not grounded for them.
LINT_MAX_GROUNDINGS = 200_000


def _rule_key(rule: A.Rule) -> str:
    """The name the grounder gives a rule's instances."""
    if rule.kind == "decision":
        return rule.name or "?"
    return rule.name or f"rule@{rule.span.line}"


def _owner(rule: A.Rule) -> str:
    kind = "decision rule" if rule.kind == "decision" else "world rule"
    return f"{kind} `{rule.name}`" if rule.name else f"the world rule at line {rule.span.line}"


def _pattern(lit: A.Literal) -> str:
    return f"({A.TERMINATE} {lit.predicate} ...)" if lit.terminate else f"({lit.predicate} ...)"


class _Reach:
    def __init__(self, domain: A.Domain, grounder: Grounder, task: GroundTask):
        self.d = domain
        self.g = grounder
        self.task = task
        self.reached: set[tuple[bool, str]] = set()
        for f in task.facts:
            words = f.strip("()").split()
            term = words[0] == A.TERMINATE
            self.reached.add((term, words[1] if term else words[0]))
        self.added: set[str] = {
            lit.predicate
            for r in (*domain.decision_rules, *domain.world_rules)
            for out in r.outcomes
            for lit in out.literals
            if not lit.negated and not lit.terminate
        }
        self.started: set[str] = {
            lit.predicate
            for r in (*domain.decision_rules, *domain.world_rules)
            for out in r.outcomes
            for lit in out.literals
            if lit.duration is not None and not lit.negated
        } | {lit.predicate for lit in domain.start if lit.duration is not None}
        self.in_start: set[str] = {lit.predicate for lit in domain.start}

    def why_never(self, rule: A.Rule) -> str | None:
        """Why ``rule`` has no reachable instance, or None when RP211 already says it."""
        for lit in rule.preconditions:
            if lit.negated:
                continue
            if lit.terminate:
                if lit.predicate not in self.started:
                    return None  # RP211: the activity is never started
                continue
            if self.g.is_static(lit) and lit.predicate not in self.in_start:
                return (
                    f"its precondition {lit} is a static fact (no effect adds or deletes "
                    f"`{lit.predicate}`) and the start state has none"
                )
            if lit.predicate not in self.added and lit.predicate not in self.in_start:
                return (
                    f"its precondition {lit} is a fact that no effect adds and the start "
                    "state lacks"
                )
        for lit in rule.preconditions:
            if not lit.negated and (lit.terminate, lit.predicate) not in self.reached:
                return (
                    f"no `{_pattern(lit)}` fact is reachable from the start state, even "
                    "when deletes are ignored"
                )
        return (
            "no choice of objects satisfies its preconditions in any state reachable from "
            "the start, even when deletes are ignored"
        )

    def never_fire(self) -> Iterator[Diagnostic]:
        """RP403: a rule with no reachable ground instance."""
        counts = Counter(r.rule for r in (*self.task.decisions, *self.task.world_rules))
        rules = (*self.d.decision_rules, *self.d.world_rules)
        never = [r for r in rules if not counts[_rule_key(r)]]
        # An activity that only rules which never fire start: its Terminate rules cannot
        # fire either, a consequence not worth a second warning.
        live_starts = {
            lit.predicate
            for r in rules
            if counts[_rule_key(r)]
            for out in r.outcomes
            for lit in out.literals
            if lit.duration is not None and not lit.negated
        } | {lit.predicate for lit in self.d.start if lit.duration is not None}
        for rule in never:
            if any(
                p.terminate and not p.negated and p.predicate not in live_starts
                for p in rule.preconditions
            ):
                continue
            why = self.why_never(rule)
            if why is None:
                continue
            yield warning(
                "RP403",
                f"{_owner(rule)} can never fire: {why}",
                rule.span,
                "add the missing fact to the start state or to some rule's effects, "
                "or check the precondition's spelling and argument order",
            )

    def unended_activities(self) -> Iterator[Diagnostic]:
        """RP402: an activity instance that can start but that no world rule ends."""
        t = self.task
        ended = {f for r in t.world_rules for f in r.pre_pos}
        started: dict[int, None] = {}
        for r in (*t.decisions, *t.world_rules):
            for out in r.outcomes:
                for f, _ in out.starts:
                    started.setdefault(f)
        for f, _ in t.init_timers:
            started.setdefault(f)
        by_activity: dict[str, list[str]] = {}
        for f in started:
            term = t.terminates.get(f)
            if term is None or term in ended:
                continue
            name = t.facts[f].strip("()").split()[0]
            by_activity.setdefault(name, []).append(t.facts[f])
        terminated = {
            lit.predicate for r in self.d.world_rules for lit in r.preconditions if lit.terminate
        }
        for act in self.d.activities:
            facts = by_activity.get(act.name)
            if not facts or act.name not in terminated:
                continue  # RP205 covers an activity that nothing terminates at all
            shown = ", ".join(facts[:3]) + (f" and {len(facts) - 3} more" if len(facts) > 3 else "")
            yield warning(
                "RP402",
                f"activity `{act.name}` can start as {shown}, but no world rule reacts to "
                f"its end: the `Terminate` rules' preconditions never hold for "
                f"{'it' if len(facts) == 1 else 'them'}, so the activity never ends",
                act.span,
                f"make a `(Terminate {act.name} ...)` rule cover these instances (check its "
                "variable types and other preconditions)",
            )

    def unreachable_goal(self) -> Iterator[Diagnostic]:
        """RP404: a goal fact that relaxed reachability never adds."""
        for lit in self.d.goal:
            text = fact_text(lit.predicate, lit.args, lit.terminate)
            if self.g.is_static(lit):
                holds = self.g._key(lit, {}) in self.g.static_true
                if holds != lit.negated:
                    continue
                why = f"`{lit.predicate}` is static (no effect changes it) and the start state " + (
                    "has it" if lit.negated else "lacks it"
                )
            elif lit.negated or text in self.task.fact_index:
                continue
            else:
                why = "no rule can add it, even when deletes are ignored"
            yield warning(
                "RP404",
                f"goal {lit} is unreachable: {why}",
                lit.span,
                "the goal can never hold: check the goal for a typo, or add a rule that "
                "leads to it",
            )

    def ill_typed_adds(self) -> Iterator[Diagnostic]:
        """RP408: an effect that adds a fact with an object outside its predicate's
        declared argument type. The checker's RP106 asks only that a variable's type can
        meet the argument's (a `thing` variable in `(p X)` for `p: agent` can). That is
        right for a precondition, whose instances are narrowed to the agents, but lets an
        effect add `(p Box)` for an item Box: no positive precondition ever matches it
        (they are narrowed too), yet a negated one sees it, and so does a learned
        heuristic's state. Valid, so a warning: the grounded instances show which facts."""
        members = {t: set(objs) for t, objs in self.g.objects_of.items()}
        type_of = {o.name: o.type for o in self.d.objects}
        rules = {_rule_key(r): r for r in (*self.d.decision_rules, *self.d.world_rules)}
        seen: set[tuple[int, int, int]] = set()
        for inst in (*self.task.decisions, *self.task.world_rules):
            rule = rules.get(inst.rule)
            if rule is None:
                continue  # WAIT
            sub = dict(zip((v.name for v in rule.variables), inst.args, strict=True))
            for oi, out in enumerate(rule.outcomes):
                for li, lit in enumerate(out.literals):
                    decl = self.g.preds.get(lit.predicate)
                    if lit.negated or decl is None or (id(rule), oi, li) in seen:
                        continue
                    args = tuple(sub.get(a, a) for a in lit.args)
                    wrong = [
                        (a, obj, t)
                        for a, obj, t in zip(lit.args, args, decl.arg_types, strict=False)
                        if obj not in members.get(t, ())
                    ]
                    if not wrong:
                        continue
                    seen.add((id(rule), oi, li))
                    var, obj, typ = wrong[0]
                    fact = fact_text(lit.predicate, args, lit.terminate)
                    yield warning(
                        "RP408",
                        f"{_owner(rule)} adds {fact} (instance `{inst.name}`), but "
                        f"`{lit.predicate}` takes `{typ}` there and `{obj}` is "
                        f"`{type_of.get(obj, A.ROOT_TYPE)}`: a fact outside the declared "
                        "types, which no positive precondition matches (a negated one does)",
                        lit.span,
                        f"give `{var}` the type `{typ}`, or a precondition that narrows it"
                        if var != obj
                        else f"use an object of type `{typ}` here",
                    )


def reach_lints(domain: A.Domain) -> list[Diagnostic]:
    if not domain.start and not domain.goal:
        return []  # a library of rules, not a task
    grounder = Grounder(domain, LINT_MAX_GROUNDINGS)
    try:
        task = grounder.ground()
    except GroundingError:
        return []  # too large to lint quickly; `relplan ground` reports RP301 itself
    r = _Reach(domain, grounder, task)
    return [
        *r.unended_activities(),
        *r.never_fire(),
        *r.unreachable_goal(),
        *r.ill_typed_adds(),
    ]
