"""The checker: every semantic problem of a merged :class:`Domain`, in one pass.

Each check appends diagnostics and never stops early, so a user sees all the mistakes
of a file in one run. Codes are stable and documented in docs/diagnostics.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, error, warning
from relplan.lang.durations import FAMILIES

RESERVED = {A.TERMINATE, A.WILDCARD, "WAIT", A.ROOT_TYPE}

OPTION_KINDS: dict[str, str] = {
    "wait": "bool",
    "discount": "unit",
    "horizon": "count",
    "max_chaining": "count",
}
REWARD_KINDS: dict[str, str] = {
    "goal": "real",
    "step_cost": "real",
    "time_cost": "real",
    "dead_end": "real",
}
BOOL_WORDS = {"on": True, "off": False, "true": True, "false": False, "yes": True, "no": False}
PROB_TOLERANCE = 1e-6
GROUND_SECTIONS = ("the start state", "the goal")


def option_value(setting: A.Setting) -> float | bool:
    """The typed value of a checked setting."""
    kind = OPTION_KINDS.get(setting.name) or REWARD_KINDS.get(setting.name, "real")
    v = setting.value
    if kind == "bool":
        return BOOL_WORDS[v] if isinstance(v, str) else bool(v)
    return float(v)


class TypeTable:
    """Declared types with their parents; the root `thing` is implicit."""

    def __init__(self, types: Iterable[A.TypeDecl]):
        self.parent: dict[str, str | None] = {A.ROOT_TYPE: None}
        for t in types:
            self.parent.setdefault(t.name, t.parent or A.ROOT_TYPE)

    def known(self, name: str) -> bool:
        return name in self.parent

    def ancestors(self, name: str) -> list[str]:
        """`name` and every type above it, nearest first (stops on a cycle)."""
        out: list[str] = []
        cur: str | None = name
        while cur is not None and cur not in out and cur in self.parent:
            out.append(cur)
            cur = self.parent[cur]
        return out

    def is_subtype(self, sub: str, sup: str) -> bool:
        return sup in self.ancestors(sub)

    def compatible(self, a: str, b: str) -> bool:
        return self.is_subtype(a, b) or self.is_subtype(b, a)


class _Checker:
    def __init__(self, domain: A.Domain):
        self.d = domain
        self.out: list[Diagnostic] = []
        self.types = TypeTable(domain.types)
        self.objects: dict[str, A.ObjectDecl] = {}
        self.preds: dict[str, A.PredicateDecl] = {}
        self.used_preds: set[str] = set()
        self.started: set[str] = set()  # activities started somewhere with a duration

    # -- declarations ---------------------------------------------------------------
    def declarations(self) -> None:
        seen_types: dict[str, A.TypeDecl] = {}
        for t in self.d.types:
            self._reserved(t.name, "type", t.span)
            if t.name in seen_types:
                self._duplicate("type", t.name, t.span, seen_types[t.name].span)
            else:
                seen_types[t.name] = t
            if t.parent is not None and not self.types.known(t.parent):
                self._unknown_type(t.parent, t.span)
        for t in self.d.types:
            chain = [t.name]
            cur = self.types.parent.get(t.name)
            while cur is not None:
                if cur == t.name:
                    self.out.append(
                        error(
                            "RP111",
                            f"type `{t.name}` is its own ancestor: {' -> '.join(chain + [cur])}",
                            t.span,
                            "types form a tree under `thing`; remove one parent link",
                        )
                    )
                    break
                if cur in chain:
                    break
                chain.append(cur)
                cur = self.types.parent.get(cur)
        for o in self.d.objects:
            self._reserved(o.name, "object", o.span)
            if o.name in self.objects:
                self._duplicate("object", o.name, o.span, self.objects[o.name].span)
            else:
                self.objects[o.name] = o
            if not self.types.known(o.type):
                self._unknown_type(o.type, o.span)
        for p in self.d.predicates:
            self._reserved(p.name, "predicate", p.span)
            if p.name in self.preds:
                self._duplicate("predicate", p.name, p.span, self.preds[p.name].span)
            else:
                self.preds[p.name] = p
            for t in p.arg_types:
                if not self.types.known(t):
                    self._unknown_type(t, p.span)

    def _reserved(self, name: str, what: str, span: A.Span) -> None:
        if name in RESERVED:
            self.out.append(
                error(
                    "RP113",
                    f"`{name}` is reserved and cannot name {_article(what)} {what}",
                    span,
                    "reserved words: " + ", ".join(sorted(RESERVED)),
                )
            )

    def _duplicate(self, what: str, name: str, span: A.Span, first: A.Span) -> None:
        self.out.append(
            error(
                "RP108",
                f"{what} `{name}` is declared twice (first at line {first.line} of {first.file})",
                span,
                f"remove one of the two declarations of `{name}`",
            )
        )

    def _unknown_type(self, name: str, span: A.Span) -> None:
        known = sorted(n for n in self.types.parent)
        self.out.append(
            error(
                "RP103",
                f"unknown type `{name}`",
                span,
                _did_you_mean(name, known) or "declare it in a `types { ... }` block",
            )
        )

    # -- literals -------------------------------------------------------------------
    def literal(
        self,
        lit: A.Literal,
        scope: dict[str, A.Variable],
        *,
        where: str,
        allow_wildcard: bool = False,
        allow_duration: bool = False,
        allow_negation: bool = True,
    ) -> None:
        """Check one literal against the declarations and the variables in scope."""
        if lit.terminate:
            decl = self.preds.get(lit.predicate)
            if decl is None or not decl.activity:
                self.out.append(
                    error(
                        "RP104",
                        f"`(Terminate {lit.predicate} ...)` names `{lit.predicate}`, "
                        "which is not a declared activity",
                        lit.span,
                        _did_you_mean(lit.predicate, [p.name for p in self.d.activities])
                        or "declare it in an `activities { ... }` block",
                    )
                )
                return
        else:
            decl = self.preds.get(lit.predicate)
            if decl is None:
                self.out.append(
                    error(
                        "RP101",
                        f"unknown predicate `{lit.predicate}` in {where}",
                        lit.span,
                        _did_you_mean(lit.predicate, list(self.preds))
                        or f"declare it: `predicates {{ ({lit.predicate} ...) }}`",
                    )
                )
                return
        self.used_preds.add(decl.name)
        if len(lit.args) != len(decl.arg_types):
            self.out.append(
                error(
                    "RP105",
                    f"`{decl.name}` takes {len(decl.arg_types)} argument(s), "
                    f"{str(lit)} has {len(lit.args)}",
                    lit.span,
                    f"declared as ({' '.join((decl.name, *decl.arg_types))}) "
                    f"at line {decl.span.line}",
                )
            )
        for arg, typ in zip(lit.args, decl.arg_types, strict=False):
            self.argument(arg, typ, lit, scope, allow_wildcard, ground=where in GROUND_SECTIONS)
        if lit.duration is not None:
            if allow_duration and not lit.negated and decl.activity:
                self.started.add(decl.name)
            if not allow_duration or lit.negated:
                self.out.append(
                    error(
                        "RP207",
                        f"a duration `={_duration_text(lit.duration)}` is only allowed on an "
                        f"activity started in an effect or the start state, not in {where}",
                        lit.span,
                        "remove `=...`; a precondition only tests whether the fact holds",
                    )
                )
            elif not decl.activity:
                self.out.append(
                    error(
                        "RP104",
                        f"`{decl.name}` is started with a duration but is not a declared activity",
                        lit.span,
                        f"move `({decl.name} ...)` into the `activities {{ ... }}` block",
                    )
                )
            elif isinstance(lit.duration, A.Duration):
                self.distribution(lit.duration)
            elif not _positive(lit.duration):
                self.out.append(
                    error(
                        "RP204",
                        f"duration must be a positive finite number, "
                        f"got {A.format_number(lit.duration)}",
                        lit.span,
                        "an activity takes some time: use e.g. `=1.0`",
                    )
                )
        elif allow_duration and decl.activity and not lit.negated and not lit.terminate:
            self.out.append(
                error(
                    "RP209",
                    f"activity `{decl.name}` is added without a duration",
                    lit.span,
                    f"start it with a duration, e.g. `{str(lit)}=1.0`",
                )
            )
        if lit.negated and not allow_negation:
            self.out.append(
                error(
                    "RP115",
                    f"a `!` literal cannot appear in {where}",
                    lit.span,
                    "the start state lists the facts that hold; leave out the others",
                )
            )

    def argument(
        self,
        arg: str,
        typ: str,
        lit: A.Literal,
        scope: dict[str, A.Variable],
        allow_wildcard: bool,
        ground: bool = False,
    ) -> None:
        if arg == A.WILDCARD:
            if not (allow_wildcard and lit.negated):
                self.out.append(
                    error(
                        "RP208",
                        "the wildcard `ANY` is only allowed in deletes "
                        "(a `!` literal in an effect)",
                        lit.span,
                        "name a variable or an object here",
                    )
                )
            return
        if arg in scope:
            var = scope[arg]
            vt = var.type or A.ROOT_TYPE
            if (
                self.types.known(vt)
                and self.types.known(typ)
                and not self.types.compatible(vt, typ)
            ):
                self.out.append(
                    error(
                        "RP106",
                        f"variable `{arg}` has type `{vt}` but `{lit.predicate}` expects "
                        f"`{typ}` here, so {str(lit)} can never match",
                        lit.span,
                        f"give `{arg}` type `{typ}`, or check the argument order",
                    )
                )
            return
        obj = self.objects.get(arg)
        if obj is None:
            lit_is_ground = ground
            looks_like_var = arg[:1].isupper() and len(arg) <= 2
            hint = _did_you_mean(arg, [*self.objects, *scope])
            if not hint:
                if looks_like_var and lit_is_ground:
                    hint = "the start state and the goal are ground: name objects there"
                elif looks_like_var:
                    hint = f"declare `{arg}` in the variable list"
                else:
                    hint = f"declare it: `objects {{ {arg} : {typ} }}`"
            self.out.append(
                error("RP102", f"unknown object or variable `{arg}` in {str(lit)}", lit.span, hint)
            )
            return
        if self.types.known(obj.type) and self.types.known(typ):
            if not self.types.is_subtype(obj.type, typ):
                self.out.append(
                    error(
                        "RP106",
                        f"object `{arg}` has type `{obj.type}` but `{lit.predicate}` "
                        f"expects `{typ}`",
                        lit.span,
                        "check the argument order, or the object's type",
                    )
                )

    # -- rules ----------------------------------------------------------------------
    def scope_of(self, variables: tuple[A.Variable, ...], owner: str) -> dict[str, A.Variable]:
        scope: dict[str, A.Variable] = {}
        for v in variables:
            if v.name in scope:
                self.out.append(
                    error(
                        "RP108",
                        f"variable `{v.name}` is listed twice in {owner}",
                        v.span,
                        "each variable is listed once",
                    )
                )
            if v.name in self.objects:
                self.out.append(
                    warning(
                        "RP112",
                        f"variable `{v.name}` in {owner} has the name of an object and hides it",
                        v.span,
                        "rename the variable",
                    )
                )
            if v.name in RESERVED:
                self._reserved(v.name, "variable", v.span)
            if v.type is not None and not self.types.known(v.type):
                self._unknown_type(v.type, v.span)
            scope[v.name] = v
        return scope

    def rule(self, rule: A.Rule) -> None:
        owner = f"rule `{rule.name}`" if rule.name else f"the world rule at line {rule.span.line}"
        scope = self.scope_of(rule.variables, owner)
        for lit in rule.preconditions:
            self.literal(lit, scope, where=f"the preconditions of {owner}")
        for out in rule.outcomes:
            for lit in out.literals:
                self.literal(
                    lit,
                    scope,
                    where=f"the effects of {owner}",
                    allow_wildcard=True,
                    allow_duration=True,
                )
        self.unbound_variables(rule, owner)
        effect_lits = [lit for out in rule.outcomes for lit in out.literals]
        self.unused_variables(rule.variables, [*rule.preconditions, *effect_lits], owner)
        self.probabilities(rule, owner)
        if not rule.outcomes:
            self.out.append(
                error("RP203", f"{owner} has no effect set", rule.span, "add `{ ... }` effects")
            )

    def distribution(self, d: A.Duration) -> None:
        """A random duration: a known family, its parameters, positive lengths, and for
        the discrete family a support with probabilities that sum to 1."""
        fam = FAMILIES.get(d.family)
        known = ", ".join(f"`{f.example}`" for f in FAMILIES.values())
        if fam is None:
            self.out.append(
                error(
                    "RP212",
                    f"unknown duration distribution `{d.family}`",
                    d.span,
                    _did_you_mean(d.family, list(FAMILIES)) or f"the families are {known}",
                )
            )
            return
        if not fam.discrete:
            if d.probabilities is not None:
                self.out.append(
                    error(
                        "RP213",
                        f"`{fam.name}` takes no `p=[...]`; only `discrete` has probabilities",
                        d.span,
                        f"write `{fam.example}`",
                    )
                )
            if len(d.args) != len(fam.params):
                self.out.append(
                    error(
                        "RP213",
                        f"`{fam.name}` takes {len(fam.params)} number(s) "
                        f"({' '.join(fam.params)}), got {len(d.args)}",
                        d.span,
                        f"write e.g. `{fam.example}`",
                    )
                )
                return
        if not d.args:
            self.out.append(
                error(
                    "RP214",
                    f"`{d}` has an empty support: it lists no length",
                    d.span,
                    f"list the possible lengths with their probabilities: `{fam.example}`",
                )
            )
            return
        bad = next((a for a in d.args if not _positive(a)), None)
        if bad is not None:
            what = "length" if fam.discrete else f"parameter `{fam.params[d.args.index(bad)]}`"
            self.out.append(
                error(
                    "RP204",
                    f"{what} {A.format_number(bad)} of `{d}` must be a positive finite number",
                    d.span,
                    "an activity takes some time: lengths and parameters are positive",
                )
            )
            return
        if fam.name == "uniform" and not d.args[0] < d.args[1]:
            self.out.append(
                error(
                    "RP213",
                    f"`{d}` needs low < high",
                    d.span,
                    "for a fixed length write the number itself, e.g. `=2.0`",
                )
            )
        if fam.discrete and d.probabilities is not None:
            self.probability_list(
                d.probabilities, len(d.args), f"the duration `{d}`", d.span, "length"
            )

    def unbound_variables(self, rule: A.Rule, owner: str) -> None:
        """An untyped variable that no positive precondition mentions ranges over every
        object; in an effect that is almost always a mistake."""
        in_pre = {a for lit in rule.preconditions if not lit.negated for a in lit.args}
        reported: set[str] = set()
        for out in rule.outcomes:
            for lit in out.literals:
                for a in lit.args:
                    var = next((v for v in rule.variables if v.name == a), None)
                    if var is None or var.type is not None or a in in_pre or a in reported:
                        continue
                    reported.add(a)
                    self.out.append(
                        error(
                            "RP107",
                            f"variable `{a}` appears in an effect of {owner} but no positive "
                            "precondition and no type binds it",
                            lit.span,
                            f"give it a type (`{a}: sometype`) or test it in a precondition",
                        )
                    )

    def probabilities(self, rule: A.Rule, owner: str) -> None:
        n = len(rule.outcomes)
        if rule.probabilities is None:
            if n > 1:
                self.out.append(
                    error(
                        "RP203",
                        f"{owner} has {n} outcome sets but no probabilities",
                        rule.span,
                        f"add `p=[...]` with {n} numbers that sum to 1",
                    )
                )
            return
        self.probability_list(rule.probabilities, n, owner, rule.span, "outcome set")

    def probability_list(
        self, ps: tuple[float, ...], n: int, owner: str, span: A.Span, per: str
    ) -> None:
        """`p=[...]` of a rule (one per outcome set) or of a discrete duration (one per
        length): the count, each in [0, 1], the sum 1."""
        if len(ps) != n:
            self.out.append(
                error(
                    "RP203",
                    f"{owner} has {n} {per}(s) but {len(ps)} probabilities",
                    span,
                    f"give one probability per {per}, in the same order",
                )
            )
        bad = [p for p in ps if not (0.0 <= p <= 1.0)]
        if bad:
            self.out.append(
                error(
                    "RP201",
                    f"probability {A.format_number(bad[0])} in {owner} is outside [0, 1]",
                    span,
                    "probabilities are numbers between 0 and 1",
                )
            )
        elif ps and abs(sum(ps) - 1.0) > PROB_TOLERANCE:
            self.out.append(
                error(
                    "RP202",
                    f"the probabilities of {owner} sum to {sum(ps):.6g}, not 1",
                    span,
                    "make the numbers in `p=[...]` add up to 1",
                )
            )

    def rule_names(self) -> None:
        seen: dict[str, A.Rule] = {}
        for r in (*self.d.decision_rules, *self.d.world_rules):
            if r.name is None:
                continue
            if r.name in seen:
                self.out.append(
                    error(
                        "RP109",
                        f"rule name `{r.name}` is used twice (first at line "
                        f"{seen[r.name].span.line} of {seen[r.name].span.file})",
                        r.span,
                        "give every rule its own name",
                    )
                )
            else:
                seen[r.name] = r
            if r.name == "WAIT":
                self._reserved(r.name, "rule", r.span)

    def activities_terminated(self) -> None:
        terminated = {
            lit.predicate for r in self.d.world_rules for lit in r.preconditions if lit.terminate
        }
        for act in self.d.activities:
            started = act.name in self.started
            if started and act.name not in terminated:
                self.out.append(
                    warning(
                        "RP205",
                        f"activity `{act.name}` is started but never terminated: no world rule "
                        f"has `(Terminate {act.name} ...)` as a precondition",
                        act.span,
                        f"add `Rule {{ ... {{ (Terminate {act.name} ...) }} {{ ... }} }}`, "
                        "or its end has no effect",
                    )
                )
            elif not started and act.name in terminated:
                self.out.append(
                    warning(
                        "RP211",
                        f"activity `{act.name}` is terminated but never started, so its "
                        "Terminate rule can never fire",
                        act.span,
                        f"start it in an effect with a duration, e.g. `({act.name} ...)=1.0`",
                    )
                )

    def unused_variables(self, variables: tuple[A.Variable, ...], literals, owner: str) -> None:
        """A variable no literal mentions still has to be bound to an object distinct from
        all the others, which silently multiplies (or removes) groundings."""
        used = {a for lit in literals for a in lit.args}
        for v in variables:
            if v.name not in used:
                self.out.append(
                    warning(
                        "RP114",
                        f"variable `{v.name}` of {owner} is never used",
                        v.span,
                        "remove it from the variable list (it still has to name an object "
                        "different from the other variables')",
                    )
                )

    # -- sections -------------------------------------------------------------------
    def sections(self) -> None:
        for lit in self.d.start:
            self.literal(
                lit, {}, where="the start state", allow_duration=True, allow_negation=False
            )
        for lit in self.d.goal:
            self.literal(lit, {}, where="the goal")
        for cond in self.d.deadends:
            scope = self.scope_of(cond.variables, "a dead-end condition")
            for lit in cond.literals:
                self.literal(lit, scope, where="a dead-end condition")
            self.unused_variables(cond.variables, cond.literals, "a dead-end condition")
        for term in self.d.reward_terms:
            if not math.isfinite(term.value):
                self.out.append(
                    error(
                        "RP210",
                        "a reward term's value must be a finite number",
                        term.span,
                        "e.g. `reward -3 { ... }`",
                    )
                )
            scope = self.scope_of(term.condition.variables, "a reward term")
            for lit in term.condition.literals:
                self.literal(lit, scope, where="a reward term")
            self.unused_variables(
                term.condition.variables, term.condition.literals, "a reward term"
            )
        if not self.d.goal:
            self.out.append(
                warning(
                    "RP116",
                    "the domain has no goal: episodes end only at a dead end or the horizon",
                    self.d.span,
                    "add `goal { ... }` with the facts that end an episode in success",
                )
            )

    def settings(self) -> None:
        self._settings(self.d.options, OPTION_KINDS, "options")
        self._settings(self.d.rewards, REWARD_KINDS, "rewards")

    def _settings(self, settings: tuple[A.Setting, ...], kinds: dict[str, str], block: str) -> None:
        seen: dict[str, A.Setting] = {}
        for s in settings:
            if s.name in seen:
                self._duplicate(f"setting in `{block}`", s.name, s.span, seen[s.name].span)
            seen[s.name] = s
            kind = kinds.get(s.name)
            if kind is None:
                self.out.append(
                    error(
                        "RP210",
                        f"unknown setting `{s.name}` in `{block}`",
                        s.span,
                        _did_you_mean(s.name, list(kinds))
                        or f"`{block}` knows: " + ", ".join(sorted(kinds)),
                    )
                )
                continue
            v = s.value
            problem = None
            if kind == "bool":
                if not (isinstance(v, str) and v in BOOL_WORDS) and v not in (0.0, 1.0):
                    problem = "on or off"
            elif isinstance(v, str):
                problem = "a number"
            elif not math.isfinite(v):
                problem = "a finite number"
            elif kind == "unit" and not (0.0 < v <= 1.0):
                problem = "a number in (0, 1]"
            elif kind == "count" and not (v >= 1 and float(v).is_integer()):
                problem = "a whole number of at least 1"
            if problem:
                self.out.append(
                    error(
                        "RP210",
                        f"`{s.name}` must be {problem}, got `{_value_text(v)}`",
                        s.span,
                        f"e.g. `{s.name} = {_example(kind)}`",
                    )
                )

    def unused_predicates(self) -> None:
        for p in self.d.predicates:
            if p.name not in self.used_preds:
                self.out.append(
                    warning(
                        "RP206",
                        f"predicate `{p.name}` is declared but never used",
                        p.span,
                        "remove the declaration, or use it in a rule, the start state or the goal",
                    )
                )

    def run(self) -> list[Diagnostic]:
        self.declarations()
        self.settings()
        self.rule_names()
        for r in (*self.d.decision_rules, *self.d.world_rules):
            self.rule(r)
        self.sections()
        self.activities_terminated()
        self.unused_predicates()
        return self.out


def _value_text(v: float | str) -> str:
    return v if isinstance(v, str) else A.format_number(v)


def _article(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"


def _example(kind: str) -> str:
    return {"bool": "on", "unit": "0.95", "count": "100"}.get(kind, "1")


def _positive(x: float) -> bool:
    return x > 0 and not math.isinf(x)


def _duration_text(d: float | A.Duration) -> str:
    return str(d) if isinstance(d, A.Duration) else A.format_duration(d)


def _did_you_mean(name: str, candidates: Iterable[str]) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.75)
    return f"did you mean `{match[0]}`?" if match else ""


def check_domain(domain: A.Domain) -> list[Diagnostic]:
    """Every problem of a merged domain (errors and warnings), in no particular order."""
    return _Checker(domain).run()
