"""The grounder against a naive oracle (tests/ground/naive.py): every shipped domain,
random domains and hand-made cases must ground to the same facts (in the documented
order), decisions and world-rule instances (in order, with their preconditions and
outcomes), start state, goal, dead ends, reward terms and activity/Terminate pairs.

The engines' agreement tests share one grounded task, so only a test like this one sees
a grounding bug: flipping the static test of a negative precondition (`in static_true`
to `not in`) loses kitchen's `serve X Salad` decisions and fails here."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from ground.naive import Named, by_name, naive_ground
from testsupport import load_task, valid, whole_tasks

from relplan.ground import GroundingError, ground
from relplan.ground.grounder import domain_hash
from relplan.ground.signature import domain_signature
from relplan.lang import ast as A
from relplan.lang.load import load_file, load_text


def assert_agrees(domain: A.Domain) -> Named:
    got, want = by_name(ground(domain)), naive_ground(domain)
    for f in fields(Named):
        g, w = getattr(got, f.name), getattr(want, f.name)
        if f.name in ("decisions", "world_rules"):
            assert [r.name for r in g] == [r.name for r in w], f.name
            for a, b in zip(g, w, strict=True):
                assert a == b, (f.name, a.name)
        else:
            assert g == w, f.name
    return want


def checked(text: str, name: str = "case.rules") -> A.Domain:
    return valid(load_text(text, name=name))


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: p.name)
def test_every_shipped_domain_grounds_as_the_oracle_does(path: Path) -> None:
    result = load_file(path)
    assert result.ok and result.domain is not None
    named = assert_agrees(result.domain)
    assert len(named.decisions) > 1 and named.facts


def test_shipped_domains_include_the_family_and_a_problem_file() -> None:
    names = {p.name for p in whole_tasks()}
    assert {"toolbox.rules", "kitchen.rules", "warehouse.rules", "toolbox-4x4.rules"} <= names


def test_kitchen_keeps_serving_the_salad() -> None:
    """The cold dish (a negated static `(hot D)!`) is finished by chopping; the mutation
    that flips the static test of a negative literal drops exactly these decisions."""
    result = load_file(Path(__file__).resolve().parents[2] / "domains" / "kitchen.rules")
    assert result.domain is not None
    named = assert_agrees(result.domain)
    served = [r.name for r in named.decisions if r.name.startswith("serve") and "Salad" in r.name]
    assert served == ["serve Ann Salad", "serve Bob Salad", "serve Cy Salad"]
    assert (len(named.facts), len(named.decisions)) == (100, 37)


NEG_STATIC = """
domain negstatic
types { cell }
objects { C1, C2, C3 : cell }
predicates { (at cell) (wall cell) (visited cell) }
DecisionRule go {
  X: cell, Y: cell
  { (at X) (wall Y)! }
  { (at X)! (at Y) (visited Y) }
}
start { (at C1) (wall C3) }
goal { (visited C2) (wall C3) }
"""


def test_negated_static_precondition_removes_the_instances_where_it_holds() -> None:
    named = assert_agrees(checked(NEG_STATIC))
    assert [r.name for r in named.decisions] == ["WAIT", "go C1 C2", "go C2 C1"]
    assert "(wall C3)" not in named.facts and named.goal_reachable
    # the static literal leaves no trace in the ground preconditions
    assert named.decisions[1].pre_pos == {"(at C1)"} and not named.decisions[1].pre_neg


def test_a_false_static_goal_literal_makes_the_goal_unreachable() -> None:
    named = assert_agrees(
        checked(NEG_STATIC.replace("(visited C2) (wall C3) }", "(visited C2) (wall C3)! }"))
    )
    assert not named.goal_reachable


ANY_UNTYPED = """
domain anyuntyped
types {\n  agent, item\n  tool : item\n}
objects { A1, A2 : agent  Box : item  Saw, Axe : tool }
predicates { (free agent) (loose item) (holds agent item) (sharp tool) (marked thing) }
DecisionRule take {
  X, Y
  { (free X) (loose Y) (holds X Y)! }
  { (holds X Y) (loose Y)! }
}
DecisionRule drop_all {
  X
  { (holds X Box) }
  { (holds X ANY)! (marked X) }
}
DecisionRule hone {
  X: agent, T
  { (holds X T) (sharp T)! }
  { (marked T) }
}
start { (free A1) (free A2) (loose Box) (loose Saw) (loose Axe) (sharp Axe) }
goal { (marked Saw) }
deadend { X, Y { (marked X) (marked Y) (holds X Box)! } }
rewards { reward 2 { X: agent { (holds X Saw) (marked X)! } } }
"""


def test_any_deletes_every_matching_fact_and_untyped_variables_are_narrowed() -> None:
    named = assert_agrees(checked(ANY_UNTYPED))
    takes = [r.name for r in named.decisions if r.name.startswith("take")]
    # X untyped, narrowed to agents by (free X); Y by (loose Y) to items (tools included)
    assert takes == [f"take {a} {o}" for a in ("A1", "A2") for o in ("Box", "Saw", "Axe")]
    drop = next(r for r in named.decisions if r.name == "drop_all A1")
    ((adds, deletes, starts),) = drop.outcomes
    assert deletes == {"(holds A1 Box)", "(holds A1 Saw)", "(holds A1 Axe)"}
    assert adds == {"(marked A1)"} and not starts
    hones = [r.name for r in named.decisions if r.name.startswith("hone")]
    assert hones == ["hone A1 Box", "hone A1 Saw", "hone A2 Box", "hone A2 Saw"]  # Axe is sharp
    assert named.deadends and named.reward_terms[0][0] == 2.0


LIB = """
domain shuttle
types { robot, place }
predicates { (at robot place) (link place place) (seen place) (busy robot) }
activities { (moving robot place) }
DecisionRule move {
  R: robot, A: place, B: place
  { (at R A) (link A B) (busy R)! }
  { (moving R B)=2.0 (at R A)! (busy R) }
}
Rule arrive {
  R: robot, B: place
  { (Terminate moving R B) }
  { (Terminate moving R B)! (moving R B)! (at R B) (seen B) (busy R)! }
}
rewards { goal = 10 step_cost = 1 }
deadend { R: robot, S: robot, P: place { (at R P) (at S P) } }
"""

PROBLEM = """
problem two_rooms
include "lib/shuttle.rules"
objects { R1, R2 : robot  Hall, Lab, Shed : place }
options { wait = off }
start { (at R1 Hall) (moving R2 Lab)=1.0 (busy R2) (link Hall Lab) (link Lab Hall) (link Lab Shed) }
goal { (seen Shed) (at R2 Hall)! }
"""


def test_includes_and_problem_files(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "shuttle.rules").write_text(LIB)
    (tmp_path / "two.rules").write_text(PROBLEM)
    result = load_file(tmp_path / "two.rules")
    assert result.ok and result.domain is not None
    named = assert_agrees(result.domain)
    assert named.decisions[0].name == "move R1 Hall Lab"  # wait = off: no WAIT
    assert named.init_timers == {("(moving R2 Lab)", 1.0)}
    assert ("(moving R2 Lab)", "(Terminate moving R2 Lab)") in named.terminates
    assert "(at R2 Hall)" in named.goal.neg and named.goal_reachable
    # what the task says of itself besides its rules
    task = ground(result.domain)
    assert (task.name, task.problem) == ("shuttle", "two_rooms")
    assert task.objects == ("R1", "R2", "Hall", "Lab", "Shed")
    assert task.fact_index == {f: i for i, f in enumerate(task.facts)} and task.facts
    assert task.domain_hash == domain_hash(result.domain) and len(task.domain_hash) == 16
    assert task.signature == domain_signature(result.domain)


def test_static_facts_are_listed_in_the_facts_order() -> None:
    """Declaration order of the predicates, then of the objects (not alphabetical)."""
    task = ground(
        checked(
            "domain roads\ntypes { loc }\nobjects { B, A : loc }\n"
            "predicates { (road loc loc) (near loc loc) (at loc) }\n"
            "DecisionRule go { X: loc, Y: loc\n"
            "  { (at X) (road X Y) (near X Y)! } { (at X)! (at Y) } }\n"
            "start { (at B) (near A B) (road A B) (road B A) }\ngoal { (at A) }\n"
        )
    )
    assert task.static_facts == ("(road B A)", "(road A B)", "(near A B)")


# --- random domains --------------------------------------------------------------------

TYPES = {"X": "agent", "Y": "item", "W": "tool", "Z": None}
DYNAMIC = {"p": ("agent",), "q": ("item",), "r": ("thing", "thing"), "s": ("agent", "item")}
STATIC = {"link": ("item", "item"), "strong": ("agent",)}
SUPER = {"agent": {"agent", "thing"}, "item": {"item", "thing"}, "tool": {"tool", "item", "thing"}}


def random_domain(seed: int) -> str:
    rng = np.random.default_rng(seed)
    agents = [f"A{i}" for i in range(1, int(rng.integers(2, 4)) + 1)]
    items = [f"I{i}" for i in range(1, int(rng.integers(1, 3)) + 1)]
    tools = [f"T{i}" for i in range(1, int(rng.integers(1, 3)) + 1)]
    objects = {
        "agent": agents,
        "item": items + tools,
        "tool": tools,
        "thing": agents + items + tools,
    }

    def pick(seq):
        return seq[int(rng.integers(len(seq)))]

    def arg(typ: str, scope: list[str], wildcard: bool) -> str:
        if wildcard and rng.random() < 0.25:
            return "ANY"
        fits = [v for v in scope if TYPES[v] is None or typ == "thing" or typ in SUPER[TYPES[v]]]
        if fits and rng.random() < 0.8:
            return pick(fits)
        return pick(objects[typ])

    def literal(scope: list[str], where: str) -> str:
        table = {**DYNAMIC, **STATIC} if where == "pre" else DYNAMIC
        if where == "pre" and rng.random() < 0.15:
            return f"(Terminate act {arg('agent', scope, False)} {arg('item', scope, False)})"
        if rng.random() < 0.15:
            a, b = arg("agent", scope, False), arg("item", scope, False)
            if where == "effect" and rng.random() < 0.7:
                return f"(act {a} {b})={pick(['0.5', '1.0', '2.0'])}"
            return f"(act {a} {b})" + ("!" if where == "effect" or rng.random() < 0.5 else "")
        pred = pick(sorted(table))
        neg = rng.random() < 0.4
        args = [arg(t, scope, where == "effect" and neg) for t in table[pred]]
        return f"({pred} {' '.join(args)})" + ("!" if neg else "")

    def rule(kind: str, name: str) -> str:
        scope = sorted(rng.choice(list(TYPES), size=int(rng.integers(0, 4)), replace=False))
        decl = ", ".join(v if TYPES[v] is None else f"{v}: {TYPES[v]}" for v in scope)
        pre = {literal(scope, "pre") for _ in range(int(rng.integers(1, 4)))}
        if "Z" in scope:  # an untyped variable in an effect must be bound (RP107)
            pre.add(pick(["(r Z X)" if "X" in scope else "(r Z A1)", "(p Z)", "(q Z)"]))
        k = int(rng.integers(1, 3))
        outs = [
            "{ "
            + " ".join(sorted({literal(scope, "effect") for _ in range(int(rng.integers(1, 4)))}))
            + " }"
            for _ in range(k)
        ]
        probs = " p=[0.3 0.7]" if k == 2 else ""
        head = f"DecisionRule {name}" if kind == "decision" else f"Rule {name}"
        return (
            f"{head} {{\n  {decl}\n  {{ {' '.join(sorted(pre))} }}\n  {' '.join(outs)}{probs}\n}}"
        )

    start = {f"(p {pick(agents)})", f"(s {pick(agents)} {pick(items)})"}
    for _ in range(int(rng.integers(1, 5))):
        start.add(
            pick(
                [
                    f"(strong {pick(agents)})",
                    f"(link {pick(objects['item'])} {pick(objects['item'])})",
                    f"(q {pick(objects['item'])})",
                    f"(act {pick(agents)} {pick(items)})=1.5",
                ]
            )
        )
    goal = pick([f"(q {pick(items)})", f"(r {pick(agents)} {pick(tools)})"])
    if rng.random() < 0.3:
        goal += " " + pick(
            [f"(strong {agents[0]})", f"(strong {agents[0]})!", f"(p {agents[-1]})!"]
        )
    parts = [
        f"domain random{seed}",
        "types {\n  agent, item\n  tool : item\n}",
        f"objects {{ {', '.join(agents)} : agent  {', '.join(items)} : item  "
        f"{', '.join(tools)} : tool }}",
        "predicates { (p agent) (q item) (r thing thing) (s agent item) (link item item) "
        "(strong agent) }",
        "activities { (act agent item) }",
        f"options {{ wait = {'on' if rng.random() < 0.7 else 'off'} }}",
        "rewards { goal = 5 reward 1 { X: agent, Y { (s X Y) (q Y)! } } }",
        *(rule("decision", f"d{i}") for i in range(int(rng.integers(2, 5)))),
        *(rule("world", f"w{i}") for i in range(int(rng.integers(1, 3)))),
        f"start {{ {' '.join(sorted(start))} }}",
        f"goal {{ {goal} }}",
    ]
    if rng.random() < 0.5:
        parts.append("deadend { X: agent, Y: agent { (p X) (p Y) (strong X)! } }")
    return "\n".join(parts) + "\n"


def test_random_domains_ground_as_the_oracle_does() -> None:
    valid = 0
    statics_negated = 0
    for seed in range(150):
        text = random_domain(seed)
        result = load_text(text, name=f"random{seed}.rules")
        assert result.ok and result.domain is not None, (seed, result.diagnostics)
        valid += 1
        statics_negated += "(strong X)!" in text or "(link" in text and ")!" in text
        try:
            assert_agrees(result.domain)
        except AssertionError as e:
            raise AssertionError(f"seed {seed}:\n{text}") from e
    assert valid == 150, valid
    assert statics_negated >= 30, statics_negated


# An untyped variable is narrowed only by positive preconditions, so `mk` (X bound by
# `(q X)`, q of type thing) adds the ill-typed `(p Box)`; `use` narrows Z by `(p Z)` (p of
# type agent) even though a negated literal comes first. `reset` deletes Terminate facts
# with ANY, also one that `poke` adds without its activity. Found by mutation testing
# (docs/testing.md).
NARROW = """
domain narrow
types { agent, item }
objects { Ann : agent  Box : item }
predicates { (q thing) (p agent) (done thing) (ready) }
activities { (act agent thing) }
DecisionRule mk { X { (q X) } { (p X) } }
DecisionRule use { Z { (done Z)! (p Z) } { (done Z) } }
DecisionRule go { X: agent, Y { (q Y) (ready)! } { (act X Y)=1.0 (ready) } }
DecisionRule reset { X: agent { (ready) } { (Terminate act X ANY)! (ready)! } }
DecisionRule poke { X: agent { (q X) } { (Terminate act X X) } }
start { (q Ann) (q Box) }
goal { (done Ann) }
"""


def test_narrowing_after_a_negated_literal_and_any_over_terminate_facts() -> None:
    named = assert_agrees(checked(NARROW))
    names = [r.name for r in named.decisions]
    assert "mk Box" in names and "(p Box)" in named.facts  # untyped X: not narrowed by (p X)
    assert [n for n in names if n.startswith("use")] == ["use Ann"]
    reset = next(r for r in named.decisions if r.name == "reset Ann")
    ((_, deletes, _),) = reset.outcomes
    # (act Ann Ann) never runs (X, Y distinct), but poke adds its Terminate fact directly
    assert "(act Ann Ann)" not in named.facts
    assert deletes == {"(Terminate act Ann Box)", "(Terminate act Ann Ann)", "(ready)"}


# More mutation-testing finds: a declared type without objects (as a variable's type and
# as a predicate's argument type), a positive Terminate precondition met by a Terminate
# fact whose activity never runs, and the RP301 message of a named dead end.
EMPTY_TYPE = NARROW.replace("types { agent, item }", "types { agent, item, ghost }").replace(
    "(ready) }\nactivities", "(ready) (haunts ghost) (seen thing) }\nactivities"
) + (
    "DecisionRule spook { G: ghost { (ready) } { (haunts G) } }\n"
    "DecisionRule look { X { (haunts X) } { (seen X) } }\n"
    "Rule ends { X: agent { (Terminate act X Ann) } { (Terminate act X Ann)! (done X) } }\n"
)


def test_empty_types_and_terminate_preconditions() -> None:
    named = assert_agrees(checked(EMPTY_TYPE))
    names = [r.name for r in named.decisions]
    assert not [n for n in names if n.startswith(("spook", "look"))]  # no ghosts
    assert [r.name for r in named.world_rules] == ["ends Ann"]  # poke's (Terminate act Ann Ann)


def test_rp301_names_a_dead_end() -> None:
    """A named dead end by its name, an unnamed one as `deadend`, a reward term as
    `reward`."""
    objects = ", ".join(f"O{i}" for i in range(1, 31))
    text = (
        f"domain big\ntypes {{ obj }}\nobjects {{ {objects} : obj }}\n"
        "predicates { (p obj) }\nDecisionRule d { X: obj { (p X)! } { (p X) } }\n"
        "deadend crowd { A, B, C, D, E, F { (p A) (p B) (p C) (p D) (p E) (p F) } }\n"
        "start { }\ngoal { (p O1) }\n"
    )
    crowd = "{ A, B, C, D, E, F { (p A) (p B) (p C) (p D) (p E) (p F) } }"
    paid = text.replace(f"deadend crowd {crowd}", f"rewards {{ reward 1 {crowd} }}")
    cases = (
        ("crowd", text),
        ("deadend", text.replace("deadend crowd", "deadend")),
        ("reward", paid),
    )
    for name, case in cases:
        with pytest.raises(GroundingError) as info:
            ground(checked(case))
        assert info.value.diagnostic.message.startswith(
            f"rule `{name}` could have up to 729,000,000"
        )


@pytest.mark.parametrize("path", whole_tasks(), ids=lambda p: p.name)
def test_every_rule_instance_knows_its_index(path: Path) -> None:
    """A ground rule's ``index`` is its place in its list, WAIT's is 0, and
    ``decision_index`` (which reads it) finds every decision by name."""
    task = load_task(path)
    for rules in (task.decisions, task.world_rules):
        assert [r.index for r in rules] == list(range(len(rules)))
    assert [task.decision_index(d.name) for d in task.decisions] == list(range(task.n_decisions))


def test_every_row_of_a_join_is_read_whatever_the_set_order() -> None:
    """A literal repeating a variable, `(r X X)` with X an agent, over many `r` rows: the
    rows that repeat no object and the item rows (outside X's type) must each be skipped,
    never end the scan. Rows are sets (their order follows string hashing, new in every
    process), so a scan that stopped at the first such row would keep all five
    `mirror` instances only if they all came first: probability 1 / C(25, 5) < 2e-5 for
    the repeat check, 1 / C(15, 5) < 4e-4 for the type check."""
    agents = [f"A{i}" for i in range(1, 6)]
    items = [f"I{i}" for i in range(1, 11)]
    rows = [f"(r {a} {b})" for a in agents for b in agents] + [f"(r {i} {i})" for i in items]
    text = (
        "domain repeats\ntypes { agent, item }\n"
        f"objects {{ {', '.join(agents)} : agent  {', '.join(items)} : item }}\n"
        "predicates { (r thing thing) (twin agent) }\n"
        "DecisionRule mirror { X: agent { (r X X) (twin X)! } { (twin X) } }\n"
        f"start {{ {' '.join(rows)} }}\ngoal {{ (twin A1) }}\n"
    )
    named = assert_agrees(checked(text))
    assert [r.name for r in named.decisions] == ["WAIT"] + [f"mirror {a}" for a in agents]


def test_a_random_start_length_is_kept_beside_its_mean_timer() -> None:
    """A start-state activity of random length: its timer starts at the mean, and the
    distribution goes with the task (`init_random`) for the reset to draw from."""
    task = ground(
        checked(
            "domain r\npredicates { (done) }\nactivities { (act) }\n"
            "Rule { { (Terminate act) } { (Terminate act)! (act)! (done) } }\n"
            "start { (act)=uniform(1.0 2.0) }\ngoal { (done) }\n"
        )
    )
    f = task.fact_index["(act)"]
    assert task.init_timers == ((f, 1.5),)
    ((g, dist),) = task.init_random
    assert g == f and dist.mean == 1.5 and str(dist) == "uniform(1.0 2.0)"
