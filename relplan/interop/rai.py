"""Import rule files of rai's FOL_World (`.g`, `.fol`) as `.rules` text.

The reader (:mod:`relplan.interop.rai_graph`) turns the file into graph nodes; this
module gives them their FOL_World meaning (``rai/Logic/folWorld.cpp``), collects what
`.rules` needs to be explicit about (predicates with arities, objects, types, options),
and prints a `.rules` file. docs/interop.md has the mapping table; in short:

* bare symbols are declarations; whether a symbol is a predicate or an object follows
  from how the facts and rules use it; unary facts of static predicates that nest
  (``(agent A1)``, ``(object Handle)``) become a type tree, and rule variables tested
  with them become typed variables;
* ``FOL_World{...}`` -> options and rewards (rai's defaults where a parameter is missing);
* ``START_STATE`` (or the older ``STATE``) -> ``start``; ``terminal``/``Query`` -> ``goal``;
* ``DecisionRule`` -> decision rules, ``Rule`` -> world rules; in old files without any
  ``DecisionRule`` (rai-boxes.g), a ``Rule`` that starts an activity is a decision;
  ``Term (Terminate act) { vars {effects} }`` -> a world rule triggered by
  ``(Terminate act vars...)`` that also deletes that trigger;
* the world rule that adds ``(QUIT)`` -> the goal; one that adds ``(DEAD_END)`` (a relplan
  extension; rai has no dead-end conditions) -> a ``deadend`` condition;
* ``REWARD { tree { leaf { {facts} r=R } weight=W } }`` -> reward terms ``W*R``;
  a leaf that tests ``(QUIT)`` is the goal reward; without a REWARD node rai pays 100 on
  success, with one it pays only the tree.

Anything else (geometric or KOMO nodes, belief states, ``tmp(...)`` facts) is skipped
with a warning naming its line; syntax relplan cannot represent is an error.
"""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from relplan.interop.rai_graph import GraphFile, GraphNode, load_graph_file
from relplan.lang import ast as A
from relplan.lang.diagnostics import Diagnostic, error, render, sort_diagnostics, warning
from relplan.lang.load import load_text

QUIT = "QUIT"
DEAD_END = "DEAD_END"
TERMINATE = "Terminate"
KEYWORDS = {QUIT, "WAIT", TERMINATE, "ANY", "INFEASIBLE", "SubgoalDone", "%Rule", "%DecisionRule"}
# Nodes FOL_World reads; everything else at the top level is outside the logic.
GOAL_BLOCKS = ("terminal", "Query")
START_BLOCKS = ("START_STATE", "STATE")
SKIP_QUIETLY = {"ChDir"}

# rai's defaults (FOL_World::FOL_World()).
RAI_DEFAULTS: dict[str, float] = {
    "hasWait": 0.0,
    "gamma": 1.0,
    "stepCost": 1.0,
    "timeCost": 1.0,
    "deadEndCost": 100.0,
    "maxHorizon": 100.0,
}
RAI_SUCCESS_REWARD = 100.0  # paid on QUIT when the file has no REWARD node

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")
_RESERVED = {A.ROOT_TYPE, A.WILDCARD, A.TERMINATE, "WAIT"}


class RaiImportError(Exception):
    """The file cannot be converted; ``diagnostics`` holds every error and warning."""

    def __init__(self, diagnostics: list[Diagnostic], sources: dict[str, str] | None = None):
        self.diagnostics = sort_diagnostics(diagnostics)
        self.sources = sources or {}
        errors = [d for d in self.diagnostics if d.is_error]
        super().__init__("\n".join(d.headline() for d in errors))

    def render(self) -> str:
        return "\n".join(render(d, self.sources.get(d.span.file)) for d in self.diagnostics)


@dataclass
class Conversion:
    """A successful conversion: the `.rules` text and what the conversion had to say."""

    text: str
    diagnostics: list[Diagnostic]
    sources: dict[str, str]
    domain_name: str
    renamed: dict[str, str] = field(default_factory=dict)  # rai symbol -> relplan name

    @property
    def warnings(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if not d.is_error]


# --- the intermediate form (rai names, before renaming) ---------------------------------


@dataclass
class Lit:
    pred: str
    args: list[str]
    negated: bool = False
    duration: float | None = None
    terminate: bool = False  # (Terminate act args...): pred is the activity
    span: A.Span = A.NO_SPAN


@dataclass
class RuleIR:
    kind: str  # "decision" | "world"
    name: str | None
    variables: list[str]
    pre: list[Lit]
    outcomes: list[list[Lit]]
    probabilities: list[float] | None
    span: A.Span
    types: dict[str, str] = field(default_factory=dict)  # variable -> relplan type


@dataclass
class ConditionIR:
    name: str | None
    variables: list[str]
    lits: list[Lit]
    span: A.Span
    value: float = 0.0  # reward terms only
    types: dict[str, str] = field(default_factory=dict)


# --- the converter ---------------------------------------------------------------------


class _Converter:
    def __init__(self, graph: GraphFile, domain_name: str):
        self.graph = graph
        self.domain_name = domain_name
        self.diags: list[Diagnostic] = list(graph.diagnostics)
        self.declared: dict[str, A.Span] = {}  # bare symbols in file order
        self.params: dict[str, tuple[float, A.Span]] = {}
        self.start: list[Lit] = []
        self.goal: list[Lit] | None = None
        self.goal_span: A.Span | None = None
        self.rules: list[RuleIR] = []
        self.deadends: list[ConditionIR] = []
        self.rewards: list[ConditionIR] = []
        self.has_reward_node = False
        self.goal_reward_extra = 0.0
        self.reward_quit_leaves: list[tuple[float, A.Span]] = []
        self.saw_start: A.Span | None = None

    # -- diagnostics helpers ----------------------------------------------------------
    def err(self, code: str, msg: str, span: A.Span, hint: str = "") -> None:
        self.diags.append(error(code, msg, span, hint))

    def warn(self, code: str, msg: str, span: A.Span, hint: str = "") -> None:
        self.diags.append(warning(code, msg, span, hint))

    # -- 1. top-level nodes ---------------------------------------------------------
    def read_top(self) -> None:
        for node in self.graph.nodes:
            head = node.head
            if node.kind == "true" and node.parents is None:
                for k in node.keys:
                    self.declared.setdefault(k.text, k.span)
                continue
            if head == "FOL_World" and node.kind == "graph":
                self.read_params(node)
            elif head in START_BLOCKS and node.kind == "graph" and len(node.keys) == 1:
                if self.saw_start is not None:
                    self.warn(
                        "RAI010",
                        f"a second start state `{head}` (the first is at line "
                        f"{self.saw_start.line}); skipped",
                        node.span,
                    )
                    continue
                self.saw_start = node.span
                self.start = self.fact_set(node, where="the start state", effects=False)
            elif head in GOAL_BLOCKS and node.kind == "graph" and len(node.keys) == 1:
                lits = self.fact_set(node, where=f"`{head}`", effects=False)
                if self.goal is not None:
                    self.warn(
                        "RAI010",
                        f"a second goal `{head}`; its facts are added to the goal",
                        node.span,
                    )
                    self.goal.extend(lits)
                else:
                    self.goal, self.goal_span = lits, node.span
            elif head == "REWARD" and node.kind == "graph":
                self.read_reward(node)
            elif head in ("DecisionRule", "Rule") and node.kind == "graph":
                rule = self.read_rule(node, "decision" if head == "DecisionRule" else "world")
                if rule is not None:
                    self.rules.append(rule)
            elif head == "Term" and node.kind == "graph":
                rule = self.read_term(node)
                if rule is not None:
                    self.rules.append(rule)
            elif head in SKIP_QUIETLY:
                continue
            else:
                what = node.describe()
                self.warn(
                    "RAI010",
                    f"`{what}` is not part of FOL_World's logic (geometry, belief or solver "
                    "settings); skipped",
                    node.span,
                )

    def read_params(self, node: GraphNode) -> None:
        for p in node.children:
            name = p.head
            if not name or len(p.keys) != 1 or p.parents is not None:
                self.warn(
                    "RAI011", f"`{p.describe()}` in FOL_World is not a parameter; skipped", p.span
                )
                continue
            if name not in RAI_DEFAULTS:
                self.warn(
                    "RAI011",
                    f"unknown FOL_World parameter `{name}`; skipped",
                    p.span,
                    "known: " + ", ".join(RAI_DEFAULTS),
                )
                continue
            value: float | None = None
            if p.kind == "number":
                value = float(p.value)  # type: ignore[arg-type]
            elif p.kind == "true":
                value = 1.0
            elif p.kind == "false":
                value = 0.0
            elif p.kind == "word" and str(p.value).lower() in ("true", "false"):
                value = 1.0 if str(p.value).lower() == "true" else 0.0
            if value is None:
                self.err(
                    "RAI012",
                    f"FOL_World parameter `{name}` must be a number"
                    + (" or true/false" if name == "hasWait" else "")
                    + f", got `{p.value}`",
                    p.span,
                )
                continue
            self.params[name] = (value, p.span)

    # -- literals -------------------------------------------------------------------
    def literal(self, node: GraphNode, where: str, effects: bool) -> Lit | None:
        """One `(pred args)`, `(pred args)!` or `(act args)=d`; None when skipped."""
        if node.keys:
            shown = node.describe()
            if node.parents is not None:
                self.warn(
                    "RAI021",
                    f"`{shown}` in {where} is an annotated fact (rai keeps keyed facts like "
                    "`tmp(...)` and `block(...)` for the geometric solver only); skipped",
                    node.span,
                )
            else:
                self.err(
                    "RAI020",
                    f"`{shown}` in {where} is not a fact",
                    node.span,
                    "facts are written `(predicate arguments...)`",
                )
            return None
        if node.parents is None:
            self.err("RAI020", f"a nested block in {where} cannot be mapped", node.span)
            return None
        if not node.parents:
            self.err("RAI020", f"an empty fact `()` in {where} cannot be mapped", node.span)
            return None
        words = [w.text for w in node.parents]
        negated = node.kind == "false"
        duration: float | None = None
        if node.kind == "number":
            duration = float(node.value)  # type: ignore[arg-type]
        elif node.kind not in ("true", "false"):
            self.err(
                "RAI020",
                f"the fact `({' '.join(words)})` in {where} has a value of kind `{node.kind}`, "
                "which relplan cannot represent",
                node.span,
                "facts are true, `!` (false) or `=duration` (an activity)",
            )
            return None
        if duration is not None and not effects:
            if where != "the start state":
                self.err(
                    "RAI020",
                    f"`({' '.join(words)})={duration:g}` in {where}: a number on a fact is a "
                    "duration, which only effects and the start state can set",
                    node.span,
                    "test the activity without `=...`",
                )
                return None
        if duration is not None and not duration > 0:
            self.err(
                "RAI020",
                f"the duration of `({' '.join(words)})` must be positive, got {duration:g}",
                node.span,
            )
            return None
        if A.WILDCARD in words[1:] and not (effects and negated):
            self.err(
                "RAI020",
                f"`ANY` in `({' '.join(words)})` in {where}: relplan allows the wildcard "
                "only in deletes",
                node.span,
            )
            return None
        if words[0] == TERMINATE:
            if len(words) < 2:
                self.err("RAI020", f"`(Terminate)` in {where} names no activity", node.span)
                return None
            return Lit(words[1], words[2:], negated, duration, True, node.span)
        if words[0] == A.WILDCARD:
            self.err("RAI020", f"`ANY` cannot be a predicate (in {where})", node.span)
            return None
        return Lit(words[0], words[1:], negated, duration, False, node.span)

    def fact_set(self, node: GraphNode, where: str, effects: bool) -> list[Lit]:
        out: list[Lit] = []
        for child in node.children:
            lit = self.literal(child, where, effects)
            if lit is not None:
                out.append(lit)
        return out

    # -- rules ----------------------------------------------------------------------
    def split_scope(
        self, node: GraphNode, owner: str
    ) -> tuple[list[str], list[GraphNode], GraphNode | None] | None:
        """A rule-like body: variables, then sets, then an optional `p=[...]`."""
        variables: list[str] = []
        sets: list[GraphNode] = []
        probs: GraphNode | None = None
        ok = True
        for child in node.children:
            if child.kind == "graph" and not child.keys and child.parents is None:
                sets.append(child)
            elif child.kind == "true" and child.parents is None and child.keys:
                if sets:
                    self.err(
                        "RAI030",
                        f"`{child.describe()}` in {owner} comes after a fact set; rai reads "
                        "variables only before the first `{...}`",
                        child.span,
                        "list the variables first",
                    )
                    ok = False
                variables.extend(k.text for k in child.keys)
            elif child.kind == "array" and child.keys and child.parents is None:
                probs = child
            elif child.kind == "graph" and child.keys and child.parents is None and not sets:
                # `X, Y { ... }` on one line: rai reads `Y {` as one node named Y (a
                # bug in such a file); the intent is clear, so read variables, then a set.
                variables.extend(k.text for k in child.keys)
                sets.append(GraphNode([], None, "graph", None, child.children, child.span))
                self.warn(
                    "RAI030",
                    f"in {owner}, `{child.key_texts[-1]} {{` on one line is one node for rai; "
                    "read as the variable(s) followed by the precondition set",
                    child.span,
                    "put the variables on a line of their own",
                )
            else:
                self.err(
                    "RAI030",
                    f"`{child.describe()}` in {owner} cannot be mapped: expected variables, "
                    "fact sets `{...}` and `p=[...]`",
                    child.span,
                )
                ok = False
        return (variables, sets, probs) if ok else None

    def read_rule(self, node: GraphNode, kind: str) -> RuleIR | None:
        names = node.key_texts[1:]
        if len(names) > 1:
            self.warn(
                "RAI030",
                f"rule `{' '.join(node.key_texts)}` has several names; using `{names[-1]}`",
                node.span,
            )
        name = names[-1] if names else None
        owner = f"rule `{name}`" if name else f"the rule at line {node.span.line}"
        if node.parents is not None:
            self.err(
                "RAI030", f"{owner} has `( ... )` after its name, which cannot be mapped", node.span
            )
            return None
        parts = self.split_scope(node, owner)
        if parts is None:
            return None
        variables, sets, probs_node = parts
        if len(sets) < 2:
            self.err(
                "RAI030",
                f"{owner} needs a precondition set and at least one effect set, "
                f"has {len(sets)} set(s)",
                node.span,
                "write `{ vars {preconditions} {effects} }`",
            )
            return None
        pre = self.fact_set(sets[0], f"the preconditions of {owner}", effects=False)
        outcomes = [self.fact_set(s, f"the effects of {owner}", effects=True) for s in sets[1:]]
        probs = self.probabilities(probs_node, len(outcomes), owner, node.span)
        return RuleIR(kind, name, variables, pre, outcomes, probs, node.span)

    def probabilities(
        self, node: GraphNode | None, n: int, owner: str, span: A.Span
    ) -> list[float] | None:
        if node is None:
            if n > 1:
                self.err(
                    "RAI031",
                    f"{owner} has {n} effect sets but no `p=[...]`",
                    span,
                    f"add `p=[...]` with {n} probabilities",
                )
            return None
        values = node.value if isinstance(node.value, list) else []
        if any(not isinstance(v, float) for v in values):
            self.err("RAI031", f"`p=[...]` of {owner} must hold numbers", node.span)
            return None
        ps = [float(v) for v in values]
        if len(ps) != n:
            self.err(
                "RAI031", f"{owner} has {n} effect set(s) but {len(ps)} probabilities", node.span
            )
            return None
        if any(not 0.0 <= p <= 1.0 for p in ps) or abs(sum(ps) - 1.0) > 1e-6:
            self.err(
                "RAI031",
                f"the probabilities of {owner} must lie in [0, 1] and sum to 1, got {ps}",
                node.span,
            )
            return None
        return ps

    def read_term(self, node: GraphNode) -> RuleIR | None:
        """`Term (Terminate act) { vars {effects} }` of older files: when `act` ends.

        The single set is the effect (it deletes the activity fact and adds its results);
        the precondition is the trigger `(Terminate act vars...)`, with the rule's variables
        as the activity's arguments in order. With two or more sets the first is an extra
        precondition, as in a Rule. The trigger is deleted by the effect so that it fires
        once per activity end, as rai's transient Terminate facts do.
        """
        words = [w.text for w in node.parents or []]
        if len(words) != 2 or words[0] != TERMINATE:
            self.err(
                "RAI032",
                f"`{node.describe()}` cannot be mapped: a Term block is "
                "`Term (Terminate activity) {...}`",
                node.span,
            )
            return None
        act = words[1]
        owner = f"the Term block of `{act}`"
        parts = self.split_scope(node, owner)
        if parts is None:
            return None
        variables, sets, probs_node = parts
        if not sets:
            self.err("RAI032", f"{owner} has no effect set", node.span)
            return None
        trigger = Lit(act, list(variables), False, None, True, node.span)
        if len(sets) == 1:
            pre = [trigger]
            effect_sets = sets
        else:
            pre = [trigger, *self.fact_set(sets[0], f"the preconditions of {owner}", effects=False)]
            effect_sets = sets[1:]
        outcomes = []
        for s in effect_sets:
            lits = self.fact_set(s, f"the effects of {owner}", effects=True)
            lits.append(Lit(act, list(variables), True, None, True, node.span))
            outcomes.append(lits)
        probs = self.probabilities(probs_node, len(outcomes), owner, node.span)
        return RuleIR("world", f"terminate_{act}", variables, pre, outcomes, probs, node.span)

    # -- rewards ----------------------------------------------------------------------
    def read_reward(self, node: GraphNode) -> None:
        self.has_reward_node = True
        for tree in node.children:
            if tree.kind != "graph":
                continue  # rai skips annotations here too
            if not tree.children or tree.children[-1].kind != "number":
                self.err(
                    "RAI040",
                    f"the reward tree `{tree.describe()}` must end with its weight (`weight=1.`)",
                    tree.span,
                )
                continue
            weight = float(tree.children[-1].value)  # type: ignore[arg-type]
            leaves = [c for c in tree.children[:-1] if c.kind == "graph"]
            if len(leaves) > 1:
                self.warn(
                    "RAI041",
                    f"the reward tree at line {tree.span.line} has {len(leaves)} leaves: rai pays "
                    "only the first leaf that matches, relplan pays every matching term; "
                    "the same only if the leaves exclude each other",
                    tree.span,
                )
            for leaf in leaves:
                self.read_leaf(leaf, weight)

    def read_leaf(self, leaf: GraphNode, weight: float) -> None:
        if not leaf.children or leaf.children[-1].kind != "number":
            self.err("RAI040", "a reward leaf must end with its reward (`r=10.`)", leaf.span)
            return
        value = weight * float(leaf.children[-1].value)  # type: ignore[arg-type]
        body = GraphNode(leaf.keys, None, "graph", None, leaf.children[:-1], leaf.span)
        parts = self.split_scope(body, f"the reward leaf at line {leaf.span.line}")
        if parts is None:
            return
        variables, sets, _ = parts
        if len(sets) != 1:
            self.err("RAI040", f"a reward leaf needs one fact set, has {len(sets)}", leaf.span)
            return
        lits = self.fact_set(sets[0], "a reward leaf", effects=False)
        if value == 0.0:
            return
        if (
            not variables
            and len(lits) == 1
            and lits[0].pred == QUIT
            and not lits[0].args
            and not lits[0].negated
        ):
            self.reward_quit_leaves.append((value, leaf.span))
            return
        self.rewards.append(ConditionIR(None, variables, lits, leaf.span, value))

    # -- 2. interpretation ----------------------------------------------------------
    def interpret(self) -> None:
        self.old_style_decisions()
        self.quit_and_dead_end()

    def old_style_decisions(self) -> None:
        if any(r.kind == "decision" for r in self.rules):
            return
        for r in self.rules:
            if any(lit.terminate for lit in r.pre):
                continue  # a Term block restarting an activity is still the world's doing
            starts = any(lit.duration is not None for out in r.outcomes for lit in out)
            if starts:
                r.kind = "decision"
                self.warn(
                    "RAI060",
                    f"rule `{r.name or r.span.line}` starts an activity and the file has no "
                    "DecisionRule (the older rai style): it becomes a decision rule",
                    r.span,
                )

    def quit_and_dead_end(self) -> None:
        quit_rules = [
            r
            for r in self.rules
            if any(
                lit.pred == QUIT and not lit.negated and not lit.terminate
                for out in r.outcomes
                for lit in out
            )
        ]
        used_elsewhere = any(lit.pred == QUIT for r in self.rules for lit in r.pre) or any(
            lit.pred == QUIT for c in self.rewards for lit in c.lits
        )
        simple = (
            len(quit_rules) == 1
            and quit_rules[0].kind == "world"
            and not quit_rules[0].variables
            and len(quit_rules[0].outcomes) == 1
            and [(lit.pred, lit.args, lit.negated) for lit in quit_rules[0].outcomes[0]]
            == [(QUIT, [], False)]
            and not used_elsewhere
            and not any(lit.pred == QUIT for lit in self.start)
        )
        if quit_rules:
            if self.goal is not None:
                self.warn(
                    "RAI010",
                    "the file has both a QUIT rule and a terminal/Query block; FOL_World ends an "
                    "episode on QUIT, so the block is skipped",
                    self.goal_span or A.NO_SPAN,
                )
            if simple:
                rule = quit_rules[0]
                self.rules.remove(rule)
                self.goal = rule.pre
                self.goal_span = rule.span
            else:
                self.goal = [Lit(QUIT, [], span=quit_rules[0].span)]
                self.goal_span = quit_rules[0].span
                self.warn(
                    "RAI061",
                    "the rules that add (QUIT) have variables, other effects or several "
                    "copies: they stay world rules and the goal is `(QUIT)`",
                    quit_rules[0].span,
                )
        if self.reward_quit_leaves and not quit_rules:
            for _, span in self.reward_quit_leaves:
                self.warn(
                    "RAI040",
                    "a reward leaf tests (QUIT) but the file has no QUIT rule; skipped",
                    span,
                )
            self.reward_quit_leaves = []
        self.goal_reward_extra = sum(v for v, _ in self.reward_quit_leaves)

        for r in list(self.rules):
            if (
                r.kind == "world"
                and len(r.outcomes) == 1
                and [(lit.pred, lit.args, lit.negated) for lit in r.outcomes[0]]
                == [(DEAD_END, [], False)]
            ):
                self.rules.remove(r)
                self.deadends.append(ConditionIR(r.name, r.variables, r.pre, r.span))

    # -- 3. symbols: predicates, activities, objects, types -------------------------------
    def all_literals(self) -> list[tuple[Lit, set[str]]]:
        """Every literal with the variables in its scope."""
        out: list[tuple[Lit, set[str]]] = [(lit, set()) for lit in self.start]
        out += [(lit, set()) for lit in self.goal or []]
        for r in self.rules:
            scope = set(r.variables)
            out += [(lit, scope) for lit in r.pre]
            out += [(lit, scope) for o in r.outcomes for lit in o]
        for c in (*self.deadends, *self.rewards):
            scope = set(c.variables)
            out += [(lit, scope) for lit in c.lits]
        return out

    def symbols(self) -> bool:
        lits = self.all_literals()
        arity: dict[str, tuple[int, A.Span]] = {}
        ok = True
        activities: dict[str, A.Span] = {}
        for lit, _ in lits:
            if lit.terminate or lit.duration is not None:
                activities.setdefault(lit.pred, lit.span)
        self.activities = activities
        for lit, _ in lits:
            key = lit.pred
            n = len(lit.args)
            if key in arity and arity[key][0] != n:
                first_n, first_span = arity[key]
                self.err(
                    "RAI022",
                    f"`{key}` is used with {n} argument(s) here and with {first_n} at line "
                    f"{first_span.line}; relplan predicates have one arity",
                    lit.span,
                    "make the uses agree, or use two predicate names",
                )
                ok = False
            else:
                arity.setdefault(key, (n, lit.span))
        self.arity = {k: v[0] for k, v in arity.items()}
        for lit, _ in lits:
            if (
                lit.pred in activities
                and not lit.terminate
                and not lit.negated
                and lit.duration is None
            ):
                in_effect = any(lit is m for r in self.rules for o in r.outcomes for m in o)
                if in_effect:
                    self.err(
                        "RAI023",
                        f"activity `{lit.pred}` is added without a duration here",
                        lit.span,
                        f"start it with a duration, e.g. `({' '.join([lit.pred, *lit.args])})=1.0`",
                    )
                    ok = False
        # Objects: arguments that are not variables in scope.
        objects: dict[str, A.Span] = {}
        for lit, scope in lits:
            for a in lit.args:
                if a == A.WILDCARD or a in scope:
                    continue
                objects.setdefault(a, lit.span)
        order = {name: i for i, name in enumerate(self.declared)}
        self.objects = sorted(objects, key=lambda o: (order.get(o, len(order)), objects[o].line))
        self.predicates = sorted(
            (p for p in arity if p not in activities),
            key=lambda p: (order.get(p, len(order)), arity[p][1].line),
        )
        self.activity_names = sorted(
            activities, key=lambda p: (order.get(p, len(order)), activities[p].line)
        )
        dynamic = {
            lit.pred for r in self.rules for o in r.outcomes for lit in o if not lit.terminate
        }
        self.static = {p for p in self.predicates if p not in dynamic}
        used = set(arity) | set(objects)
        unused = [s for s in self.declared if s not in used and s not in KEYWORDS]
        if unused:
            first = self.declared[unused[0]]
            shown = ", ".join(unused[:12]) + (", ..." if len(unused) > 12 else "")
            self.warn(
                "RAI051",
                f"{len(unused)} declared symbol(s) are used by no fact or rule and are left "
                f"out: {shown}",
                first,
            )
        return ok

    def infer_types(self) -> None:
        """Unary static predicates with start facts whose object sets nest become types."""
        ext: dict[str, set[str]] = defaultdict(set)
        for lit in self.start:
            if lit.pred in self.static and len(lit.args) == 1 and not lit.terminate:
                ext[lit.pred].add(lit.args[0])
        chosen: list[str] = []
        pred_order = {p: i for i, p in enumerate(self.predicates)}
        for p in sorted(ext, key=lambda p: (-len(ext[p]), pred_order[p])):
            if all(ext[p] <= ext[q] or ext[p].isdisjoint(ext[q]) for q in chosen):
                chosen.append(p)
        self.type_parent: dict[str, str | None] = {}
        for i, p in enumerate(chosen):
            parents = [q for q in chosen[:i] if ext[p] <= ext[q]]
            # the smallest enclosing set (the latest chosen among equals) is the parent
            self.type_parent[p] = (
                min(parents, key=lambda q: (len(ext[q]), -chosen.index(q))) if parents else None
            )
        self.type_ext = {p: ext[p] for p in chosen}
        self.object_type: dict[str, str | None] = {}
        for o in self.objects:
            holders = [p for p in chosen if o in ext[p]]
            self.object_type[o] = (
                min(holders, key=lambda q: (len(ext[q]), -chosen.index(q))) if holders else None
            )
        self.type_preds_replaced = self.replaceable_types()

    def replaceable_types(self) -> set[str]:
        """Type predicates that every rule tests only positively on variables: those
        tests become variable types and the predicate disappears from the output."""
        candidates = set(self.type_ext)
        for lit in self.goal or []:
            candidates.discard(lit.pred)
        for r in self.rules:
            for lit in (*r.pre, *(m for o in r.outcomes for m in o)):
                if lit.pred in candidates and (lit.negated or lit.args[0] not in r.variables):
                    candidates.discard(lit.pred)
        for c in (*self.deadends, *self.rewards):
            for lit in c.lits:
                if lit.pred in candidates and (lit.negated or lit.args[0] not in c.variables):
                    candidates.discard(lit.pred)
        while True:
            bad: set[str] = set()
            for owner_vars, lits in self.scopes():
                for v in owner_vars:
                    tests = {lit.pred for lit in lits if lit.pred in candidates and lit.args == [v]}
                    if not self._chain(tests):
                        bad |= tests
            if not bad:
                return candidates
            candidates -= bad

    def scopes(self) -> list[tuple[list[str], list[Lit]]]:
        out = [(r.variables, r.pre) for r in self.rules]
        out += [(c.variables, c.lits) for c in (*self.deadends, *self.rewards)]
        return out

    def _chain(self, types: set[str]) -> bool:
        ordered = sorted(types, key=lambda t: -len(self.type_ext[t]))
        pairs = zip(ordered, ordered[1:], strict=False)
        return all(self.type_ext[b] <= self.type_ext[a] for a, b in pairs)

    def type_variables(self) -> None:
        """Drop replaced type tests and give their variables the most specific type."""
        replaced = self.type_preds_replaced

        def retype(variables: list[str], lits: list[Lit]) -> tuple[list[Lit], dict[str, str]]:
            types: dict[str, str] = {}
            for v in variables:
                tests = [lit.pred for lit in lits if lit.pred in replaced and lit.args == [v]]
                if tests:
                    types[v] = min(tests, key=lambda t: len(self.type_ext[t]))
            return [lit for lit in lits if lit.pred not in replaced], types

        for r in self.rules:
            r.pre, r.types = retype(r.variables, r.pre)
        for c in (*self.deadends, *self.rewards):
            c.lits, c.types = retype(c.variables, c.lits)
        self.start = [lit for lit in self.start if lit.pred not in replaced]
        self.predicates = [p for p in self.predicates if p not in replaced]
        # Variables that nothing binds range over every object, as untyped ones do in rai.
        for r in self.rules:
            bound = {a for lit in r.pre if not lit.negated for a in lit.args} | set(r.types)
            for v in r.variables:
                used = any(v in lit.args for o in r.outcomes for lit in o)
                if v not in bound and used:
                    r.types[v] = A.ROOT_TYPE
                    self.warn(
                        "RAI033",
                        f"variable `{v}` of rule `{r.name or r.span.line}` is bound by no positive "
                        "precondition: it ranges over every object",
                        r.span,
                    )

    # -- 4. names ---------------------------------------------------------------------
    def assign_names(self) -> None:
        taken: dict[str, set[str]] = defaultdict(set)
        self.names: dict[tuple[str, str], str] = {}
        self.renamed: dict[str, str] = {}

        def name(space: str, raw: str, prefix: str) -> str:
            key = (space, raw)
            if key in self.names:
                return self.names[key]
            cand = re.sub(r"[^A-Za-z0-9_\-]", "_", raw)
            if not cand or not _NAME.fullmatch(cand):
                cand = prefix + cand
            if cand in _RESERVED:
                cand = cand + "_"
            base, i = cand, 2
            while cand in taken[space]:
                cand, i = f"{base}_{i}", i + 1
            taken[space].add(cand)
            self.names[key] = cand
            if cand != raw:
                self.renamed[raw] = cand
            return cand

        self.name = name
        for t in self.type_ext:
            name("type", t, "t")
        for p in (*self.predicates, *self.activity_names):
            name("pred", p, "p")
        for o in self.objects:
            name("obj", o, "o")
        rule_names: set[str] = set()
        for r in self.rules:
            if r.name is not None:
                base = re.sub(r"[^A-Za-z0-9_\-]", "_", r.name)
                if not _NAME.fullmatch(base) or base == "WAIT":
                    base = "rule_" + base
                cand, i = base, 2
                while cand in rule_names:
                    cand, i = f"{base}_{i}", i + 1
                rule_names.add(cand)
                if cand != r.name:
                    self.renamed[r.name] = cand
                r.name = cand
        objects = {self.names[("obj", o)] for o in self.objects}
        for scope in (*self.rules, *self.deadends, *self.rewards):
            mapping: dict[str, str] = {}
            used: set[str] = set()
            for v in scope.variables:
                cand = re.sub(r"[^A-Za-z0-9_\-]", "_", v)
                if not _NAME.fullmatch(cand):
                    cand = "V" + cand
                base, i = cand, 2
                while cand in objects or cand in used or cand in _RESERVED:
                    cand, i = f"{base}_{i}", i + 1
                used.add(cand)
                mapping[v] = cand
            scope.var_names = mapping  # type: ignore[attr-defined]
        if self.renamed:
            shown = ", ".join(f"{a} -> {b}" for a, b in list(self.renamed.items())[:12])
            more = ", ..." if len(self.renamed) > 12 else ""
            self.warn(
                "RAI050",
                f"renamed {len(self.renamed)} symbol(s) that are not valid relplan names "
                f"or collide: {shown}{more}",
                A.Span(file=next(iter(self.graph.sources), "<string>")),
            )

    # -- 5. printing --------------------------------------------------------------------
    def lit_text(self, lit: Lit, scope: dict[str, str]) -> str:
        pred = self.names[("pred", lit.pred)]
        args = []
        for a in lit.args:
            if a == A.WILDCARD:
                args.append(a)
            elif a in scope:
                args.append(scope[a])
            else:
                args.append(self.names[("obj", a)])
        head = [TERMINATE, pred] if lit.terminate else [pred]
        text = "(" + " ".join([*head, *args]) + ")"
        if lit.negated:
            text += "!"
        if lit.duration is not None:
            text += "=" + A.format_duration(lit.duration)
        return text

    def set_text(self, lits: list[Lit], scope: dict[str, str], indent: int) -> str:
        parts = [self.lit_text(lit, scope) for lit in lits]
        if not parts:
            return "{ }"
        lines: list[str] = []
        cur = "{"
        for p in parts:
            if len(cur) + 1 + len(p) + indent > 96 and cur != "{":
                lines.append(cur)
                cur = " " * 2 + p
            else:
                cur += " " + p
        lines.append(cur + " }")
        return ("\n" + " " * indent).join(lines)

    def vars_text(self, variables: list[str], types: dict[str, str], names: dict[str, str]) -> str:
        parts = []
        for v in variables:
            t = types.get(v)
            shown = names[v]
            if t is not None:
                tname = A.ROOT_TYPE if t == A.ROOT_TYPE else self.names[("type", t)]
                parts.append(f"{shown}: {tname}")
            else:
                parts.append(shown)
        return ", ".join(parts)

    def emit(self, source: str) -> str:
        out: list[str] = []
        w = out.append
        w(f"# Converted from the rai FOL_World file {Path(source).name} by `relplan import-rai`.")
        notes = [d for d in self.diags if not d.is_error]
        if notes:
            w("# Conversion notes:")
            for d in notes:
                where = f"line {d.span.line}: " if d.span.line else ""
                w(f"#   {where}{d.message}")
        w("")
        w(f"domain {self.domain_name}")
        w("")
        if self.type_ext:
            w("types {")
            for t, parent in self.type_parent.items():
                tn = self.names[("type", t)]
                w(f"  {tn}" + (f" : {self.names[('type', parent)]}" if parent else ""))
            w("}")
            w("")
        if self.objects:
            w("objects {")
            by_type: dict[str, list[str]] = {}
            for o in self.objects:
                t = self.object_type.get(o)
                tn = self.names[("type", t)] if t else A.ROOT_TYPE
                by_type.setdefault(tn, []).append(self.names[("obj", o)])
            for tn, objs in by_type.items():
                w(f"  {', '.join(objs)} : {tn}")
            w("}")
            w("")
        if self.predicates:
            w("predicates {")
            for p in self.predicates:
                w("  (" + " ".join([self.names[("pred", p)], *[A.ROOT_TYPE] * self.arity[p]]) + ")")
            w("}")
            w("")
        if self.activity_names:
            w("activities {")
            for p in self.activity_names:
                w("  (" + " ".join([self.names[("pred", p)], *[A.ROOT_TYPE] * self.arity[p]]) + ")")
            w("}")
            w("")
        opts, rews = self.resolved_settings
        w("options {")
        for k, v in opts:
            w(f"  {k} = {v}")
        w("}")
        w("")
        w("rewards {")
        for k, v in rews:
            w(f"  {k} = {v}")
        for c in self.rewards:
            names = c.var_names  # type: ignore[attr-defined]
            vt = self.vars_text(c.variables, c.types, names)
            body = self.set_text(c.lits, names, 4)
            w(f"  reward {A.format_number(c.value)} {{ " + (f"{vt} " if vt else "") + body + " }")
        w("}")
        for r in self.rules:
            names = r.var_names  # type: ignore[attr-defined]
            w("")
            head = "DecisionRule" if r.kind == "decision" else "Rule"
            w(f"{head} {r.name} {{" if r.name else f"{head} {{")
            vt = self.vars_text(r.variables, r.types, names)
            if vt:
                w(f"  {vt}")
            w("  " + self.set_text(r.pre, names, 2))
            for o in r.outcomes:
                w("  " + self.set_text(o, names, 2))
            if r.probabilities is not None and len(r.outcomes) > 1:
                w("  p=[" + " ".join(A.format_number(p) for p in r.probabilities) + "]")
            w("}")
        if self.start:
            w("")
            w("start " + self.set_text(self.start, {}, 0))
        if self.goal:
            w("")
            w("goal " + self.set_text(self.goal, {}, 0))
        for c in self.deadends:
            names = c.var_names  # type: ignore[attr-defined]
            vt = self.vars_text(c.variables, c.types, names)
            w("")
            w(("deadend " + (f"{c.name} " if c.name else "")) + "{")
            if vt:
                w(f"  {vt}")
            w("  " + self.set_text(c.lits, names, 2))
            w("}")
        return "\n".join(out) + "\n"

    def settings(self) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
        p = {k: v for k, (v, _) in self.params.items()}
        if "hasWait" in p:
            has_wait = bool(p["hasWait"])
            if not has_wait and self.activity_names:
                self.warn(
                    "RAI062",
                    "the file starts activities but hasWait is false: without WAIT no activity "
                    "ever ends",
                    self.params["hasWait"][1],
                    "set `hasWait=true` in FOL_World",
                )
        else:
            # Files without the parameter predate FOL_World's hasWait; their activities
            # only make sense with WAIT, so it is on exactly when activities exist.
            has_wait = bool(self.activity_names)
            if has_wait:
                self.warn(
                    "RAI062",
                    "the file sets no hasWait but starts activities: WAIT is on "
                    "(FOL_World's default, off, would never end an activity)",
                    A.Span(file=next(iter(self.graph.sources), "<string>")),
                )
        val = {k: p.get(k, d) for k, d in RAI_DEFAULTS.items()}
        gamma = val["gamma"]
        # Without WAIT, rai books every decision as one time unit (lastStepDuration = 1).
        step_cost = val["stepCost"] + (0.0 if has_wait else val["timeCost"])
        goal = (0.0 if self.has_reward_node else RAI_SUCCESS_REWARD) + self.goal_reward_extra
        opts = [
            ("wait", "on" if has_wait else "off"),
            ("discount", A.format_number(gamma)),
            ("horizon", str(max(1, int(val["maxHorizon"])))),
        ]
        rews = [
            ("goal", A.format_number(goal)),
            ("step_cost", A.format_number(step_cost)),
            ("time_cost", A.format_number(val["timeCost"])),
            ("dead_end", A.format_number(val["deadEndCost"])),
        ]
        return opts, rews


def _domain_name(path: Path) -> str:
    stem = re.sub(r"[^A-Za-z0-9_\-]", "_", path.stem) or "domain"
    return stem if _NAME.fullmatch(stem) else "d_" + stem


def convert_file(path: str | Path, domain_name: str | None = None) -> Conversion:
    """Convert a rai FOL_World file to `.rules` text.

    Raises :class:`RaiImportError` when the file cannot be read or holds syntax relplan
    cannot map; the error carries every diagnostic (line and construct named).
    """
    p = Path(path)
    graph = load_graph_file(p)
    conv = _Converter(graph, domain_name or _domain_name(p))
    if any(d.is_error for d in conv.diags):
        raise RaiImportError(conv.diags, graph.sources)
    conv.read_top()
    if not any(d.is_error for d in conv.diags):
        conv.interpret()
    if any(d.is_error for d in conv.diags) or not conv.symbols():
        raise RaiImportError(conv.diags, graph.sources)
    conv.infer_types()
    conv.type_variables()
    conv.assign_names()
    conv.resolved_settings = conv.settings()  # before emit: its warnings become notes
    conv.diags = _dedupe(conv.diags)
    text = conv.emit(str(p))
    # The output must pass the checker; if it does not, the input used something the
    # conversion cannot express, and the user gets both sets of diagnostics.
    result = load_text(text, name="<converted>", base_dir=p.parent)
    if not result.ok:
        bad = [d for d in result.diagnostics if d.is_error]
        sources = dict(graph.sources)
        sources["<converted>"] = text
        conv.diags.append(
            error(
                "RAI090",
                f"the converted text does not pass the checker ({len(bad)} error(s), shown below)",
                A.Span(file=str(path)),
                "this is a construct the converter maps wrongly: please report it with the file",
            )
        )
        raise RaiImportError(conv.diags + bad, sources)
    return Conversion(
        text=text,
        diagnostics=sort_diagnostics(conv.diags),
        sources=graph.sources,
        domain_name=conv.domain_name,
        renamed=dict(conv.renamed),
    )


def _dedupe(diags: list[Diagnostic]) -> list[Diagnostic]:
    seen: set[tuple[str, str, int]] = set()
    out = []
    for d in diags:
        key = (d.code, d.message, d.span.line)
        if key not in seen:
            seen.add(key)
            out.append(d)
    return out


__all__ = ["Conversion", "RaiImportError", "convert_file"]
