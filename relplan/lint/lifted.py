"""Lints on the rules as written (no grounding): RP401, RP405, RP406, RP407."""

from __future__ import annotations

from collections.abc import Iterator

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, warning


def _deletes(out: A.Outcome, lit: A.Literal) -> bool:
    """Whether ``out`` deletes every instance of ``lit`` (its arguments or `ANY`)."""
    return any(
        d.negated
        and d.terminate == lit.terminate
        and d.predicate == lit.predicate
        and len(d.args) == len(lit.args)
        and all(a == b or a == A.WILDCARD for a, b in zip(d.args, lit.args, strict=True))
        for d in out.literals
    )


def _owner(rule: A.Rule) -> str:
    return f"rule `{rule.name}`" if rule.name else f"the world rule at line {rule.span.line}"


def _ordinal(i: int, n: int) -> str:
    return "its outcome" if n == 1 else f"outcome {i + 1}"


def kept_triggers(domain: A.Domain) -> Iterator[Diagnostic]:
    """RP401: a world rule triggered by `(Terminate act ...)` whose outcome keeps the
    trigger fires again after every later decision (the Terminate fact stays)."""
    for rule in domain.world_rules:
        for trig in (p for p in rule.preconditions if p.terminate and not p.negated):
            n = len(rule.outcomes)
            for i, out in enumerate(rule.outcomes):
                if _deletes(out, trig):
                    continue
                yield warning(
                    "RP401",
                    f"{_owner(rule)} keeps its trigger {trig} in {_ordinal(i, n)}: the fact "
                    "stays, so the rule fires again after every later decision and repeats "
                    "its effects",
                    out.span if out.span.line else rule.span,
                    f"delete the trigger in this outcome: add `{_deleted(trig)}`",
                )


def kept_activities(domain: A.Domain) -> Iterator[Diagnostic]:
    """RP407: a world rule reacting to `(Terminate act ...)` whose outcome keeps the
    activity fact `(act ...)`: the activity never ends, it only stops its timer."""
    for rule in domain.world_rules:
        for trig in (p for p in rule.preconditions if p.terminate and not p.negated):
            act = A.Literal(predicate=trig.predicate, args=trig.args)
            n = len(rule.outcomes)
            for i, out in enumerate(rule.outcomes):
                if _deletes(out, act):
                    continue
                yield warning(
                    "RP407",
                    f"{_owner(rule)} reacts to the end of `{trig.predicate}` but keeps the "
                    f"activity fact {act} in {_ordinal(i, n)}: the activity stays on after "
                    "its time is up (a precondition `!` on it never holds again)",
                    out.span if out.span.line else rule.span,
                    f"end the activity in this outcome: add `{act}!`",
                )


def _deleted(lit: A.Literal) -> A.Literal:
    return A.Literal(predicate=lit.predicate, args=lit.args, negated=True, terminate=True)


def _changes(rule: A.Rule, out: A.Outcome) -> bool:
    """Whether ``out`` can change a state in which ``rule``'s preconditions hold."""
    pos = {(p.predicate, p.args) for p in rule.preconditions if not p.negated and not p.terminate}
    neg = {(p.predicate, p.args) for p in rule.preconditions if p.negated and not p.terminate}
    for lit in out.literals:
        key = (lit.predicate, lit.args)
        if lit.duration is not None or lit.terminate:
            return True
        if lit.negated and key not in neg:
            return True
        if not lit.negated and key not in pos:
            return True
    return False


def idle_decisions(domain: A.Domain) -> Iterator[Diagnostic]:
    """RP405: a decision whose only outcome changes nothing is a WAIT that takes no time."""
    for rule in domain.decision_rules:
        if len(rule.outcomes) != 1 or _changes(rule, rule.outcomes[0]):
            continue
        out = rule.outcomes[0]
        what = (
            "has an empty effect set"
            if not out.literals
            else "only re-adds facts its preconditions require and deletes facts they exclude"
        )
        yield warning(
            "RP405",
            f"decision {_owner(rule)} {what}: choosing it changes nothing and takes no time",
            out.span if out.span.line else rule.span,
            "give it an effect (start an activity, add or delete a fact), or remove the rule",
        )


def duplicate_outcomes(domain: A.Domain) -> Iterator[Diagnostic]:
    """RP406: two outcome sets of one rule with the same literals (in any order)."""
    for rule in (*domain.decision_rules, *domain.world_rules):
        seen: dict[frozenset[str], int] = {}
        for i, out in enumerate(rule.outcomes):
            key = frozenset(str(lit) for lit in out.literals)
            if key in seen:
                j = seen[key]
                yield warning(
                    "RP406",
                    f"outcome {i + 1} of {_owner(rule)} has the same effects as outcome {j + 1}",
                    out.span if out.span.line else rule.span,
                    "merge the two outcome sets into one and add their probabilities",
                )
            else:
                seen[key] = i


def lifted_lints(domain: A.Domain) -> list[Diagnostic]:
    return [
        *kept_triggers(domain),
        *kept_activities(domain),
        *idle_decisions(domain),
        *duplicate_outcomes(domain),
    ]
