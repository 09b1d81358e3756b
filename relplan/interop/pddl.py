"""Export a checked domain as PDDL: ``domain.pddl`` and ``problem.pddl``.

What each relplan construct becomes (docs/interop.md has the full table):

* decision rules -> actions, one per outcome with probability > 0 (the all-outcomes
  determinisation of a stochastic rule); relplan's pairwise-distinct variables become
  ``(not (= ?x ?y))`` for variables whose types can overlap; ``ANY`` deletes become
  ``forall`` effects;
* activities -> PDDL 2.1 durative actions: the decision that starts an activity and the
  world rule triggered by its ``(Terminate ...)`` fact form one durative action per
  pair of outcomes (start effects ``at start``, the terminate rule's effects ``at end``);
* other world rules (deterministic) -> a forced "settle" phase: every decision sets
  ``(settling)``; while it holds only ``settle`` (one forward-chaining round as
  conditional effects) and ``settled`` (allowed at the fixpoint) apply; decisions cost 1,
  the phase 0, so the optimal plan cost is relplan's fewest decisions;
* dead-end conditions -> extra preconditions of every decision (no decision is taken
  in a dead end), in the ``full`` flavour;
* WAIT, rewards, discount and the horizon have no PDDL counterpart and are left out.

The ``strips`` flavour (for planners such as pyperplan that read only STRIPS with
types) compiles negative preconditions into complement predicates ``not-p`` kept up to
date by every effect, and distinctness into a static ``distinct`` predicate; it refuses
world rules, ``ANY`` and activities and ignores dead ends (with a note).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import product
from typing import Literal as Lit

from relplan.ground.durations import Distribution
from relplan.lang import ast as A
from relplan.lang.check import TypeTable, option_value

Flavor = Lit["full", "strips"]
FLAVORS: tuple[str, ...] = ("full", "strips")

# Words a PDDL reader may take for syntax; relplan names equal to them get a suffix.
_PDDL_RESERVED = {
    "object", "either", "and", "or", "not", "imply", "forall", "exists", "when", "at",
    "over", "start", "end", "all", "increase", "decrease", "assign", "define", "domain",
    "problem", "number", "total-cost", "total-time", "minimize", "maximize", "oneof",
}  # fmt: skip


class ExportError(Exception):
    """The domain uses something the chosen PDDL flavour cannot express."""

    def __init__(self, message: str, hint: str = ""):
        self.message = message
        self.hint = hint
        super().__init__(message + (f" ({hint})" if hint else ""))


@dataclass(frozen=True)
class ActionOrigin:
    """Where a PDDL action comes from, to read an external plan back as decisions."""

    kind: Lit["decision", "settle", "settled"]
    rule: str = ""  # the relplan decision rule
    n_args: int = 0  # its variables are the first n_args PDDL parameters, in order
    outcome: int | None = None  # the decision's outcome (stochastic rules), else None


@dataclass
class PddlExport:
    domain: str
    problem: str
    flavor: str
    durative: bool
    actions: dict[str, ActionOrigin]
    objects: dict[str, str]  # PDDL object name -> relplan object
    notes: list[str] = field(default_factory=list)

    def decisions(self, plan: Iterable[tuple[str, Sequence[str]]]) -> list[str]:
        """An external plan ``[(action, [args...]), ...]`` in PDDL names, as relplan
        decision names (``"move RoomA RoomB"``); settle-phase actions are dropped."""
        out: list[str] = []
        for name, args in plan:
            origin = self.actions.get(name.lower())
            if origin is None:
                raise KeyError(f"the plan uses `{name}`, which is no action of this export")
            if origin.kind != "decision":
                continue
            objs = [self.objects[a.lower()] for a in list(args)[: origin.n_args]]
            out.append(" ".join([origin.rule, *objs]))
        return out


class _Names:
    """relplan names -> PDDL names: lower case (PDDL ignores case), legal, unique."""

    def __init__(self) -> None:
        self.taken: dict[str, set[str]] = {}
        self.map: dict[tuple[str, str], str] = {}

    def get(self, space: str, raw: str) -> str:
        key = (space, raw)
        if key in self.map:
            return self.map[key]
        cand = re.sub(r"[^a-z0-9_-]", "_", raw.lower())
        if not cand or not cand[0].isalpha():
            cand = "x" + cand
        if cand in _PDDL_RESERVED:
            cand += "_"
        base, i = cand, 2
        taken = self.taken.setdefault(space, set())
        while cand in taken:
            cand, i = f"{base}_{i}", i + 1
        taken.add(cand)
        self.map[key] = cand
        return cand


@dataclass
class _Action:
    name: str
    params: list[tuple[str, str]]  # (?var, type)
    pre: list[str]
    eff: list[str]
    origin: ActionOrigin
    cost: int = 0
    duration: float | None = None
    end_pre: list[str] = field(default_factory=list)
    end_eff: list[str] = field(default_factory=list)


class _Exporter:
    def __init__(self, domain: A.Domain, flavor: str):
        if flavor not in FLAVORS:
            raise ExportError(f"unknown flavour `{flavor}`", "use one of: " + ", ".join(FLAVORS))
        self.d = domain
        self.flavor = flavor
        self.types = TypeTable(domain.types)
        self.names = _Names()
        self.names.get("sym", A.ROOT_TYPE)  # `thing` is taken first, for the root type
        self.preds = {p.name: p for p in domain.predicates}
        self.objects = {o.name: o for o in domain.objects}
        self.notes: list[str] = []
        self.requirements: set[str] = {":strips", ":typing"}
        self.complements: set[str] = set()  # strips: predicates with a `not-p` twin
        self.need_distinct = False
        self.actions: list[_Action] = []
        self.activities = {p.name for p in domain.activities}
        self.terminators = [
            r for r in domain.world_rules if any(lit.terminate for lit in r.preconditions)
        ]
        self.chaining = [r for r in domain.world_rules if r not in self.terminators]
        self.durative = bool(self.activities)
        self.settle = bool(self.chaining)
        self.constants: set[str] = set()

    # -- names --------------------------------------------------------------------------
    def type_name(self, t: str | None) -> str:
        # relplan's root type becomes a declared type `thing` above all others: the `pddl`
        # package rejects `- object` in typed lists, and an untyped name among typed
        # ones would take the type that follows it.
        if t is None or t == A.ROOT_TYPE:
            return self.names.get("sym", A.ROOT_TYPE)
        return self.names.get("sym", t)

    def pred_name(self, p: str) -> str:
        return self.names.get("sym", p)

    def obj(self, o: str) -> str:
        return self.names.get("obj", o)

    def term(self, arg: str, scope: dict[str, str]) -> str:
        if arg in scope:
            return scope[arg]
        self.constants.add(arg)
        return self.obj(arg)

    def atom(self, lit: A.Literal, scope: dict[str, str]) -> str:
        if lit.terminate:
            raise ExportError(
                f"`{lit}` tests the end of an activity outside a terminate rule",
                "only world rules triggered by (Terminate ...) can be exported",
            )
        args = [self.term(a, scope) for a in lit.args]
        return "(" + " ".join([self.pred_name(lit.predicate), *args]) + ")"

    def complement(self, lit: A.Literal, scope: dict[str, str]) -> str:
        args = [self.term(a, scope) for a in lit.args]
        return "(" + " ".join([self.names.get("sym", "not-" + lit.predicate), *args]) + ")"

    def scope_of(
        self, variables: Sequence[A.Variable], taken: Iterable[str] = ()
    ) -> dict[str, str]:
        names = _Names()
        for t in taken:
            names.get("v", t.lstrip("?"))
        return {v.name: "?" + names.get("v", v.name) for v in variables}

    # -- conditions -----------------------------------------------------------------
    def condition(self, lit: A.Literal, scope: dict[str, str]) -> str:
        if not lit.negated:
            return self.atom(lit, scope)
        if self.flavor == "strips":
            self.complements.add(lit.predicate)
            return self.complement(lit, scope)
        self.requirements.add(":negative-preconditions")
        return f"(not {self.atom(lit, scope)})"

    def distinct(self, variables: Sequence[A.Variable], scope: dict[str, str]) -> list[str]:
        """relplan binds a rule's variables to pairwise-distinct objects."""
        out = []
        for i, a in enumerate(variables):
            for b in variables[i + 1 :]:
                ta, tb = a.type or A.ROOT_TYPE, b.type or A.ROOT_TYPE
                if not self.types.compatible(ta, tb):
                    continue  # disjoint types: they differ anyway
                if self.flavor == "strips":
                    self.need_distinct = True
                    out.append(
                        f"({self.names.get('sym', 'distinct')} {scope[a.name]} {scope[b.name]})"
                    )
                else:
                    self.requirements.add(":equality")
                    out.append(f"(not (= {scope[a.name]} {scope[b.name]}))")
        return out

    def dead_end_guards(self) -> list[str]:
        if not self.d.deadends:
            return []
        if self.flavor == "strips":
            self.notes.append(
                "dead-end conditions are left out (STRIPS cannot forbid a state): an external "
                "plan may pass through a state where relplan's episode would end"
            )
            return []
        out = []
        for n, c in enumerate(self.d.deadends):
            # own variable names, so that no quantifier shadows an action parameter
            scope = {v.name: f"?de{n}_{k}" for k, v in enumerate(c.variables)}
            body = self.distinct(c.variables, scope) + [
                self.condition(lit, scope) for lit in c.literals
            ]
            conj = "(and " + " ".join(body) + ")" if len(body) != 1 else body[0]
            if c.variables:
                self.requirements.add(":existential-preconditions")
                params = " ".join(
                    _typed(scope[v.name], self.type_name(v.type)) for v in c.variables
                )
                out.append(f"(not (exists ({params}) {conj}))")
            else:
                out.append(f"(not {conj})")
        return out

    # -- effects ----------------------------------------------------------------------
    def effects(
        self, literals: Sequence[A.Literal], scope: dict[str, str], where: str
    ) -> list[str]:
        """Deletes and adds of one outcome (starts are handled by the caller)."""
        adds = [lit for lit in literals if not lit.negated and lit.duration is None]
        added = {(lit.predicate, lit.args) for lit in adds}
        out: list[str] = []
        for lit in literals:
            if not lit.negated:
                continue
            if A.WILDCARD in lit.args:
                if self.flavor == "strips":
                    raise ExportError(
                        f"`{lit}` in {where} deletes with the wildcard ANY",
                        "use --flavor full (ANY becomes a forall effect)",
                    )
                self.requirements.add(":conditional-effects")
                extra = {}
                inner = dict(scope)
                for i, a in enumerate(lit.args):
                    if a == A.WILDCARD:
                        var = f"?any{i}"
                        extra[var] = self.arg_type(lit.predicate, i)
                        inner[f"{A.WILDCARD}#{i}"] = var
                args = [
                    inner[f"{A.WILDCARD}#{i}"] if a == A.WILDCARD else self.term(a, scope)
                    for i, a in enumerate(lit.args)
                ]
                atom = "(" + " ".join([self.pred_name(lit.predicate), *args]) + ")"
                params = " ".join(_typed(v, t) for v, t in extra.items())
                out.append(f"(forall ({params}) (not {atom}))")
                continue
            if (lit.predicate, lit.args) in added:
                continue  # deleted and added again: relplan adds after deleting
            out.append(f"(not {self.atom(lit, scope)})")
            if self.flavor == "strips" and lit.predicate in self.complements:
                out.append(self.complement(lit, scope))
        for lit in adds:
            out.append(self.atom(lit, scope))
            if self.flavor == "strips" and lit.predicate in self.complements:
                out.append(f"(not {self.complement(lit, scope)})")
        return out

    def arg_type(self, pred: str, i: int) -> str:
        decl = self.preds.get(pred)
        return self.type_name(decl.arg_types[i] if decl and i < len(decl.arg_types) else None)

    def check_strips_conflicts(
        self, literals: Sequence[A.Literal], variables: set[str], where: str
    ) -> None:
        """With complement predicates, an add and a delete of facts that may coincide for
        some binding (a variable against a constant) would leave `p` and `not-p` both true."""
        adds = [lit for lit in literals if not lit.negated and lit.duration is None]
        dels = [lit for lit in literals if lit.negated]
        for a in adds:
            for d in dels:
                if a.predicate != d.predicate or a.args == d.args:
                    continue
                if all(
                    x == y or (x in variables) != (y in variables)
                    for x, y in zip(a.args, d.args, strict=True)
                ):
                    if any(
                        (x in variables) != (y in variables)
                        for x, y in zip(a.args, d.args, strict=True)
                    ):
                        raise ExportError(
                            f"{where} adds {a} and deletes {d}, which coincide when a variable "
                            "takes a constant's value; the STRIPS compilation cannot keep both "
                            "facts consistent",
                            "use --flavor full",
                        )

    # -- building actions ---------------------------------------------------------------
    def build(self) -> None:
        if not self.d.goal:
            raise ExportError(
                "the domain has no goal", "PDDL problems need a goal: add `goal { ... }`"
            )
        if self.flavor == "strips":
            if self.durative:
                raise ExportError(
                    "the domain has activities; STRIPS has no durations",
                    "use --flavor full for PDDL 2.1 durative actions",
                )
            if self.chaining:
                names = ", ".join(r.name or f"rule@{r.span.line}" for r in self.chaining)
                raise ExportError(
                    f"the domain has world rules ({names}), which STRIPS cannot fire automatically",
                    "use --flavor full (a forced settle phase with conditional effects)",
                )
            # negative literals anywhere in preconditions/goal decide the complements first
            for r in self.d.decision_rules:
                for lit in r.preconditions:
                    if lit.negated:
                        self.complements.add(lit.predicate)
            for lit in self.d.goal:
                if lit.negated:
                    self.complements.add(lit.predicate)
        if self.durative and self.chaining:
            names = ", ".join(r.name or f"rule@{r.span.line}" for r in self.chaining)
            raise ExportError(
                f"world rules that are not triggered by an activity's end ({names}) cannot be "
                "combined with durative actions",
            )
        if self.d.reward_terms:
            self.notes.append("reward terms are left out (PDDL plans have no rewards)")
        o = {s.name: option_value(s) for s in self.d.options}
        if o.get("wait", True):
            self.notes.append(
                "WAIT is left out: without activities it changes nothing, with activities "
                "PDDL 2.1 time passes between actions by itself"
            )
        self.notes.append("the horizon and the discount are left out")
        guards = self.dead_end_guards()
        for r in self.d.decision_rules:
            self.decision(r, guards)
        if self.settle:
            self.settle_actions()

    def decision(self, r: A.Rule, guards: list[str]) -> None:
        assert r.name is not None
        scope = self.scope_of(r.variables)
        params = [(scope[v.name], self.type_name(v.type)) for v in r.variables]
        pre = self.distinct(r.variables, scope) + [
            self.condition(lit, scope) for lit in r.preconditions
        ]
        pre += guards
        if self.settle:
            pre.append(f"(not ({self.pred_name('settling')}))")
            self.requirements.add(":negative-preconditions")
        probs = r.outcome_probabilities()
        live = [i for i, p in enumerate(probs) if p > 0]
        for i in live:
            out = r.outcomes[i]
            suffix = f"__o{i + 1}" if len(r.outcomes) > 1 else ""
            where = f"rule `{r.name}`"
            if self.flavor == "strips":
                self.check_strips_conflicts(out.literals, {v.name for v in r.variables}, where)
            starts = [lit for lit in out.literals if lit.duration is not None]
            eff = self.effects(out.literals, scope, where)
            if self.settle:
                eff.append(f"({self.pred_name('settling')})")
            origin = ActionOrigin("decision", r.name, len(r.variables), i if suffix else None)
            if not starts:
                self.actions.append(_Action(r.name + suffix, params, pre, eff, origin, cost=1))
                continue
            if len(starts) > 1:
                raise ExportError(
                    f"an outcome of rule `{r.name}` starts {len(starts)} activities",
                    "the PDDL 2.1 export pairs one activity per decision with its terminate rule",
                )
            self.durative_actions(r, suffix, params, pre, eff, starts[0], scope, origin)

    def durative_actions(self, r, suffix, params, pre, eff, start, scope, origin) -> None:
        self.requirements.add(":durative-actions")
        act_atom = self.atom(A.Literal(predicate=start.predicate, args=start.args), scope)
        start_eff = [*eff, act_atom]
        matches = []
        for t in self.terminators:
            trig = [lit for lit in t.preconditions if lit.terminate]
            if len(trig) != 1 or trig[0].negated:
                raise ExportError(
                    f"world rule `{t.name or t.span.line}` must have exactly one positive "
                    "(Terminate ...) precondition to become the end of a durative action"
                )
            if trig[0].predicate != start.predicate:
                continue
            # unify the terminate rule's trigger arguments with the started activity's
            sub: dict[str, str] = {}
            eqs: list[str] = []
            ok = True
            t_vars = {v.name for v in t.variables}
            for targ, darg in zip(trig[0].args, start.args, strict=True):
                dterm = self.term(darg, scope)
                if targ in t_vars:
                    if targ in sub and sub[targ] != dterm:
                        ok = False
                    sub[targ] = dterm
                elif darg in scope:
                    self.requirements.add(":equality")
                    eqs.append(f"(= {dterm} {self.obj(targ)})")
                elif darg != targ:
                    ok = False
            if ok:
                matches.append((t, trig[0], sub, eqs))
        if not matches:
            self.notes.append(f"activity `{start.predicate}` has no terminate rule: it never ends")
        for t, trig, sub, eqs in matches or [(None, None, {}, [])]:
            name = r.name + suffix
            t_scope = dict(sub)
            extra_params: list[tuple[str, str]] = []
            end_pre: list[str] = []
            if t is not None:
                if len(matches) > 1:
                    name += "__" + (t.name or f"rule{t.span.line}")
                taken = [p for p, _ in params]
                free = [v for v in t.variables if v.name not in sub]
                fresh = self.scope_of(free, taken)
                t_scope.update(fresh)
                extra_params = [(fresh[v.name], self.type_name(v.type)) for v in free]
                mapped = [A.Variable(name=v.name, type=v.type) for v in t.variables]
                end_pre = [
                    self.condition(lit, t_scope) for lit in t.preconditions if lit is not trig
                ]
                if free:
                    end_pre = self.distinct(mapped, t_scope) + end_pre
            outcomes = [] if t is None else list(enumerate(t.outcome_probabilities()))
            for k, p in outcomes or [(0, 1.0)]:
                if p <= 0:
                    continue
                end_eff: list[str] = []
                if t is not None:
                    lits = [
                        lit for lit in t.outcomes[k].literals if not (lit.terminate and lit.negated)
                    ]
                    if any(A.WILDCARD in lit.args for lit in lits):
                        raise ExportError(
                            f"terminate rule `{t.name}` deletes with ANY; durative effects "
                            "with forall are not exported"
                        )
                    end_eff = self.effects(lits, t_scope, f"rule `{t.name}`")
                full = name + (f"__e{k + 1}" if t is not None and len(t.outcomes) > 1 else "")
                self.actions.append(
                    _Action(
                        full,
                        params + extra_params,
                        pre + eqs,
                        start_eff,
                        origin,
                        cost=1,
                        duration=self.length(start),
                        end_pre=end_pre,
                        end_eff=end_eff,
                    )
                )

    def length(self, start: A.Literal) -> float:
        """The PDDL duration of a start: its fixed length, or a random one's expected
        length (PDDL 2.1 durations are numbers; the export says so in its notes)."""
        if not isinstance(start.duration, A.Duration):
            return float(start.duration or 0.0)
        mean = Distribution.of(start.duration).mean
        note = (
            f"random durations are exported at their expected length: {start} as "
            f"(= ?duration {A.format_number(mean)})"
        )
        if note not in self.notes:
            self.notes.append(note)
        return mean

    def settle_actions(self) -> None:
        """World rules as a forced phase after each decision (and at the start)."""
        self.requirements |= {":conditional-effects", ":negative-preconditions", ":action-costs"}
        self.requirements.add(":universal-preconditions")
        self.requirements.add(":existential-preconditions")
        settling = f"({self.pred_name('settling')})"
        effects: list[str] = []
        done: list[str] = [settling]
        for r in self.chaining:
            where = f"world rule `{r.name or r.span.line}`"
            if len(r.outcomes) != 1:
                raise ExportError(
                    f"{where} is stochastic; forward chaining with sampled outcomes has no "
                    "PDDL counterpart",
                    "only deterministic world rules (and activity terminate rules) are exported",
                )
            lits = r.outcomes[0].literals
            if any(A.WILDCARD in lit.args for lit in lits) or any(lit.duration for lit in lits):
                raise ExportError(f"{where} deletes with ANY or starts an activity; not exported")
            scope = self.scope_of(r.variables)
            cond = self.distinct(r.variables, scope) + [
                self.condition(lit, scope) for lit in r.preconditions
            ]
            eff = self.effects(lits, scope, where)
            if not eff:
                continue
            cond_text = "(and " + " ".join(cond) + ")"
            eff_text = "(and " + " ".join(eff) + ")"
            holds = [e for e in eff]  # the effect already holds: adds true, deletes false
            changed = "(not (and " + " ".join(holds) + "))"
            params = " ".join(_typed(scope[v.name], self.type_name(v.type)) for v in r.variables)
            if r.variables:
                effects.append(f"(forall ({params}) (when {cond_text} {eff_text}))")
                done.append(f"(not (exists ({params}) (and {' '.join(cond)} {changed})))")
            else:
                effects.append(f"(when {cond_text} {eff_text})")
                done.append(f"(not (and {' '.join(cond)} {changed}))")
        origin_s = ActionOrigin("settle")
        self.actions.append(_Action("settle", [], [settling], effects or ["(and)"], origin_s))
        self.actions.append(
            _Action("settled", [], done, [f"(not {settling})"], ActionOrigin("settled"))
        )

    # -- printing ---------------------------------------------------------------------
    def render(self) -> PddlExport:
        self.build()
        costs = self.settle
        if costs:
            self.requirements.add(":action-costs")
        dname = self.names.get("domain", self.d.name)
        lines = [f"(define (domain {dname})"]
        lines.append("  (:requirements " + " ".join(sorted(self.requirements)) + ")")
        tlines = [_typed(self.type_name(t.name), self.type_name(t.parent)) for t in self.d.types]
        lines.append("  (:types " + " ".join([*tlines, self.type_name(None)]) + ")")
        # objects used inside the domain's actions are constants there
        consts = [o for o in self.d.objects if o.name in self.constants]
        if consts:
            lines.append(
                "  (:constants "
                + " ".join(_typed(self.obj(o.name), self.type_name(o.type)) for o in consts)
                + ")"
            )
        preds = []
        for p in self.d.predicates:
            args = " ".join(_typed(f"?a{i}", self.type_name(t)) for i, t in enumerate(p.arg_types))
            preds.append(f"({self.pred_name(p.name)}{' ' + args if args else ''})")
            if p.name in self.complements:
                preds.append(
                    f"({self.names.get('sym', 'not-' + p.name)}{' ' + args if args else ''})"
                )
        if self.need_distinct:
            preds.append(f"({self.names.get('sym', 'distinct')} ?a ?b)")
        if self.settle:
            preds.append(f"({self.pred_name('settling')})")
        lines.append("  (:predicates\n    " + "\n    ".join(preds) + ")")
        if costs:
            lines.append("  (:functions (total-cost) - number)")
        action_names = _Names()
        origins: dict[str, ActionOrigin] = {}
        for a in self.actions:
            aname = action_names.get("a", a.name)
            origins[aname] = a.origin
            lines.append(self.action_text(aname, a, costs))
        lines.append(")")
        domain_text = "\n".join(lines) + "\n"
        return PddlExport(
            domain=domain_text,
            problem=self.problem_text(dname, consts, costs),
            flavor=self.flavor,
            durative=self.durative,
            actions=origins,
            objects={self.obj(o.name): o.name for o in self.d.objects},
            notes=self.notes,
        )

    def action_text(self, name: str, a: _Action, costs: bool) -> str:
        params = " ".join(_typed(v, t) for v, t in a.params)
        if a.duration is None:
            eff = list(a.eff)
            if costs and a.cost:
                eff.append(f"(increase (total-cost) {a.cost})")
            return (
                f"  (:action {name}\n    :parameters ({params})\n"
                f"    :precondition {_conj(a.pre)}\n    :effect {_conj(eff)})"
            )
        cond = [f"(at start {c})" for c in a.pre] + [f"(at end {c})" for c in a.end_pre]
        eff = [f"(at start {e})" for e in a.eff] + [f"(at end {e})" for e in a.end_eff]
        return (
            f"  (:durative-action {name}\n    :parameters ({params})\n"
            f"    :duration (= ?duration {A.format_number(a.duration)})\n"
            f"    :condition {_conj(cond)}\n    :effect {_conj(eff)})"
        )

    def problem_text(self, dname: str, consts: list[A.ObjectDecl], costs: bool) -> str:
        pname = self.names.get("domain", self.d.problem or f"{self.d.name}-problem")
        lines = [f"(define (problem {pname})", f"  (:domain {dname})"]
        objs = [o for o in self.d.objects if o not in consts]
        if objs:
            lines.append(
                "  (:objects "
                + " ".join(_typed(self.obj(o.name), self.type_name(o.type)) for o in objs)
                + ")"
            )
        init: list[str] = []
        for lit in self.d.start:
            if lit.duration is not None:
                # PDDL 2.1 has no action under way at time 0 (PDDL 2.2's timed initial
                # literals could say when it ends, but the export is 2.1)
                raise ExportError(
                    f"the start state runs the activity {lit}: in PDDL 2.1 an activity is a "
                    "durative action, and none can be under way at time 0",
                    "start the activity with a decision rule instead of in `start`, or export "
                    "a variant of the domain without it",
                )
            init.append(self.atom(lit, {}))
        start = {(lit.predicate, lit.args) for lit in self.d.start}
        for p in sorted(self.complements):
            decl = self.preds[p]
            domains = [self.objects_of(t) for t in decl.arg_types]
            for args in product(*domains):
                if (p, tuple(args)) not in start:
                    init.append(self.complement(A.Literal(predicate=p, args=tuple(args)), {}))
        if self.need_distinct:
            dn = self.names.get("sym", "distinct")
            for a in self.d.objects:
                for b in self.d.objects:
                    if a.name != b.name:
                        init.append(f"({dn} {self.obj(a.name)} {self.obj(b.name)})")
        if self.settle:
            init.append(f"({self.pred_name('settling')})")
        if costs:
            init.append("(= (total-cost) 0)")
        lines.append("  (:init\n    " + "\n    ".join(init) + ")")
        goal = [self.condition(lit, {}) for lit in self.d.goal]
        if self.settle:
            goal.append(f"(not ({self.pred_name('settling')}))")
        lines.append(f"  (:goal {_conj(goal)})")
        if costs:
            lines.append("  (:metric minimize (total-cost))")
        elif self.durative:
            lines.append("  (:metric minimize (total-time))")
        lines.append(")")
        return "\n".join(lines) + "\n"

    def objects_of(self, t: str) -> list[str]:
        return [o.name for o in self.d.objects if self.types.is_subtype(o.type, t)]


def _typed(name: str, pddl_type: str) -> str:
    return f"{name} - {pddl_type}"


def _conj(items: Sequence[str]) -> str:
    if not items:
        return "(and)"
    if len(items) == 1:
        return items[0]
    return "(and\n      " + "\n      ".join(items) + ")"


def export_pddl(domain: A.Domain, flavor: str = "full") -> PddlExport:
    """The PDDL text of a checked domain; raises :class:`ExportError` for constructs the
    flavour cannot express."""
    return _Exporter(domain, flavor).render()


__all__ = ["ActionOrigin", "ExportError", "FLAVORS", "PddlExport", "export_pddl"]
