"""`relplan.interop.rai`: rai FOL_World files -> .rules, checked by validating, grounding
and simulating the result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from relplan.ground import ground
from relplan.interop.rai import RaiImportError, convert_file
from relplan.lang.load import load_text, parse_file, parse_text
from relplan.sim import reference as R

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"
REFERENCE = ROOT.parent / "shared" / "reference"
REFERENCE_FILES = sorted(REFERENCE.glob("*")) if REFERENCE.is_dir() else []


def convert_text(tmp_path: Path, text: str, name: str = "t.g"):
    path = tmp_path / name
    path.write_text(text)
    return convert_file(path)


def messages(conv) -> str:
    return "\n".join(d.message for d in conv.diagnostics)


# --- the reference corpus ----------------------------------------------------------------


@pytest.mark.skipif(not REFERENCE_FILES, reason=f"no rai reference files in {REFERENCE}")
@pytest.mark.parametrize("path", REFERENCE_FILES, ids=lambda p: p.name)
def test_every_reference_file_converts_validates_and_grounds(path: Path) -> None:
    conv = convert_file(path)
    result = load_text(conv.text, name="converted.rules")
    assert result.ok, [d.headline() for d in result.errors]
    task = ground(result.domain)
    assert task.name == conv.domain_name
    # every converted file has at least one rule, and none lost its rules silently
    assert result.domain.decision_rules or result.domain.world_rules


@pytest.mark.skipif(not (REFERENCE / "rai-boxes.g").is_file(), reason="rai-boxes.g not available")
def test_rai_boxes_term_blocks_and_old_style_decisions() -> None:
    conv = convert_file(REFERENCE / "rai-boxes.g")
    d = parse_text(conv.text)
    assert [r.name for r in d.decision_rules] == [
        "activate_pickingup",
        "activate_positioning",
        "activate_releasing",
        "activate_screwing",
    ]
    term = next(r for r in d.world_rules if r.name == "terminate_pickingup")
    assert [str(lit) for lit in term.preconditions] == ["(Terminate pickingup X Y)"]
    effects = [str(lit) for lit in term.outcomes[0].literals]
    assert "(inhand X Y)" in effects and "(Terminate pickingup X Y)!" in effects
    # numbers become object names with a prefix; unary static facts become types
    assert {o.name: o.type for o in d.objects}["o67"] == "screw"
    assert {t.name: t.parent for t in d.types}["ground"] == "material"
    assert [str(g) for g in d.goal] == ["(used o67)", "(inPosition o71)", "(inPosition o72)"]
    assert dict((s.name, s.value) for s in d.options)["wait"] == "on"
    # the domain can be played: pick up the screw with the robot hand, WAIT, it is held
    task = ground(d)
    rng = np.random.default_rng(0)
    draws = R.RngDraws(rng)
    s = R.reset(task, draws)
    s = R.step(task, s, task.decision_index("activate_pickingup o78 o67"), draws).state
    assert "(inhand o78 o67)" not in R.describe(task, s)
    step = R.step(task, s, task.decision_index("WAIT"), draws)
    assert step.duration == pytest.approx(2.1)
    facts = R.describe(task, step.state)
    assert "(inhand o78 o67)" in facts and "(busy o78)" not in facts
    assert not any(f.startswith("(Terminate") for f in facts)


@pytest.mark.skipif(not (REFERENCE / "rai-fol.g").is_file(), reason="rai-fol.g not available")
def test_rai_fol_forward_chaining_derives_the_query() -> None:
    task = ground(parse_text(convert_file(REFERENCE / "rai-fol.g").text))
    s = R.reset(task, R.RngDraws(np.random.default_rng(0)))
    assert "(Criminal West)" in R.describe(task, s)
    assert R.is_goal(task, s.facts)


# --- the toolbox, written in rai syntax ----------------------------------------------------


def test_toolbox_g_converts_to_the_same_task() -> None:
    conv = convert_file(DATA / "toolbox.g")
    a = ground(parse_file(ROOT / "domains" / "toolbox.rules"))
    b = ground(parse_text(conv.text))
    assert b.facts == a.facts
    assert [d.name for d in b.decisions] == [d.name for d in a.decisions]
    assert [w.name for w in b.world_rules] == [w.name for w in a.world_rules]
    assert b.options == a.options
    assert b.goal == a.goal and b.deadends == a.deadends
    # the missing include is reported, not fatal
    assert any(d.code == "RAI003" and "missing-file.g" in d.message for d in conv.diagnostics)


def test_toolbox_g_simulates_identically_to_toolbox_rules() -> None:
    a = ground(parse_file(ROOT / "domains" / "toolbox.rules"))
    b = ground(parse_text(convert_file(DATA / "toolbox.g").text))
    episodes = 0
    for seed in range(40):
        pick = np.random.default_rng(1000 + seed)
        da, db = R.RngDraws(np.random.default_rng(seed)), R.RngDraws(np.random.default_rng(seed))
        sa, sb = R.reset(a, da), R.reset(b, db)
        for _ in range(60):
            assert R.describe(a, sa) == R.describe(b, sb)
            names_a = [a.decisions[i].name for i in R.applicable(a, sa)]
            names_b = [b.decisions[i].name for i in R.applicable(b, sb)]
            assert names_a == names_b
            name = names_a[int(pick.integers(len(names_a)))]
            step_a = R.step(a, sa, a.decision_index(name), da)
            step_b = R.step(b, sb, b.decision_index(name), db)
            assert (step_a.reward, step_a.duration) == (step_b.reward, step_b.duration)
            assert (step_a.success, step_a.dead_end, step_a.truncated) == (
                step_b.success,
                step_b.dead_end,
                step_b.truncated,
            )
            sa, sb = step_a.state, step_b.state
            if step_a.done:
                episodes += 1
                break
    assert episodes > 10  # the walks really reach dead ends or the goal


# --- the mapping, construct by construct -------------------------------------------------


def test_fol_world_parameters_and_rai_defaults(tmp_path: Path) -> None:
    conv = convert_text(
        tmp_path,
        "FOL_World{ hasWait=false gamma=.9 stepCost=2 timeCost=.5 deadEndCost=7 maxHorizon=30 }\n"
        "START_STATE { (p a) }\nRule { { (p a) } { (QUIT) } }\n"
        "DecisionRule go { X { (p X) } { (q X) } }\n",
    )
    d = parse_text(conv.text)
    opts = {s.name: s.value for s in d.options}
    rew = {s.name: s.value for s in d.rewards}
    assert opts == {"wait": "off", "discount": 0.9, "horizon": 30}
    # without WAIT rai books one time unit per decision, so time cost joins the step cost
    assert rew == {"goal": 100, "step_cost": 2.5, "time_cost": 0.5, "dead_end": 7}
    assert [str(g) for g in d.goal] == ["(p a)"]
    # no FOL_World at all: rai's own defaults
    d2 = parse_text(convert_text(tmp_path, "START_STATE { (p a) }\n", "u.g").text)
    assert {s.name: s.value for s in d2.rewards}["step_cost"] == 2  # stepCost 1 + timeCost 1


def test_reward_tree_becomes_reward_terms_and_goal_reward(tmp_path: Path) -> None:
    conv = convert_text(
        tmp_path,
        "START_STATE { (p a) }\nRule { { (r a) } { (QUIT) } }\n"
        "DecisionRule go { X { (p X) } { (r X) } }\n"
        "REWARD {\n  tree { leaf { X { (r X) } r=5. } weight=2. }\n"
        "  tree { leaf { { (QUIT) } r=10 } leaf { { (p a) } r=1 } weight=1 }\n}\n",
    )
    d = parse_text(conv.text)
    rew = {s.name: s.value for s in d.rewards}
    assert rew["goal"] == 10  # REWARD present: no default 100, only the QUIT leaf
    terms = [(t.value, [str(lit) for lit in t.condition.literals]) for t in d.reward_terms]
    assert terms == [(10.0, ["(r X)"]), (1.0, ["(p a)"])]
    assert "first leaf" in messages(conv)


def test_quit_rule_with_variables_stays_a_rule(tmp_path: Path) -> None:
    d = parse_text(
        convert_text(
            tmp_path,
            "START_STATE { (p a) (p b) }\nRule { X { (p X) (q X) } { (QUIT) } }\n"
            "DecisionRule go { X { (p X) } { (q X) } }\n",
        ).text
    )
    assert [str(g) for g in d.goal] == ["(QUIT)"]
    task = ground(d)
    draws = R.RngDraws(np.random.default_rng(0))
    step = R.step(task, R.reset(task, draws), task.decision_index("go b"), draws)
    assert step.success


def test_types_are_inferred_only_from_nesting_static_facts(tmp_path: Path) -> None:
    conv = convert_text(
        tmp_path,
        "START_STATE { (thing1 a) (thing1 b) (thing1 c) (red a) (red b) (small b) (small c)"
        " (at a b) }\n"
        "DecisionRule mv { X, Y { (red X) (small Y) (at X Y) } { (at X Y)! (at Y X) } }\n",
    )
    d = parse_text(conv.text)
    types = {t.name: t.parent for t in d.types}
    assert "thing1" in types and "red" in types and "small" not in types  # small overlaps red
    rule = d.decision_rules[0]
    assert {v.name: v.type for v in rule.variables} == {"X": "red", "Y": None}
    assert [str(lit) for lit in rule.preconditions] == ["(small Y)", "(at X Y)"]
    assert sorted(str(lit) for lit in d.start) == ["(at a b)", "(small b)", "(small c)"]


def test_annotations_unknown_nodes_and_renames_are_warnings(tmp_path: Path) -> None:
    conv = convert_text(
        tmp_path,
        "67\nframe table { shape:box, size=[1 1 .1] }\nSTART_STATE { (p 67 k) }\n"
        "DecisionRule go {\n X, Y\n { (p X Y) }\n { (q X) tmp(touch X) block(go X) }\n}\n",
    )
    by_code = {d.code: d for d in conv.diagnostics}
    assert by_code["RAI010"].span.line == 2 and "frame table" in by_code["RAI010"].message
    skipped = [d for d in conv.diagnostics if d.code == "RAI021"]
    assert [d.span.line for d in skipped] == [7, 7]
    assert "tmp(touch X)" in skipped[0].message and "block(go X)" in skipped[1].message
    assert "67 -> o67" in by_code["RAI050"].message
    d = parse_text(conv.text)
    assert [str(lit) for lit in d.start] == ["(p o67 k)"]
    assert [str(lit) for lit in d.decision_rules[0].outcomes[0].literals] == ["(q X)"]
    # the notes are repeated as comments at the top of the output
    assert "#   line 2: `frame table" in conv.text


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("START_STATE { (p a) (p a b) }\n", 1, "with 2 argument(s) here and with 1"),
        ("DecisionRule go { X { (p ANY) } { (q X) } }\n", 1, "only in deletes"),
        ("Rule { X { (p X) } { (q X) } { (r X) } }\n", 1, "no `p=[...]`"),
        ("Rule { X { (p X) } { (q X) } { (r X) } p=[.5 .6] }\n", 1, "sum to 1"),
        ('START_STATE {\n (p a)\n (q a)="text" }\n', 3, "kind `string`"),
        ("Rule { { (p a) } }\n", 1, "at least one effect set"),
        ("Term (grasping) { X { (p X) } }\n", 1, "Term block"),
        (
            "DecisionRule go { X { (p X) } { (act X) } }\n"
            "Rule { X { (Terminate act X) } { (p X) } }\n",
            1,
            "without a duration",
        ),
        ("FOL_World { gamma='x' }\n", 1, "must be a number"),
        ("Rule {\n X\n { (p X) }\n", 1, "never closed"),
    ],
)
def test_unmappable_input_is_an_error_naming_the_line(
    tmp_path: Path, text: str, line: int, words: str
) -> None:
    with pytest.raises(RaiImportError) as info:
        convert_text(tmp_path, text)
    errors = info.value.diagnostics
    hits = [d for d in errors if d.is_error and words in d.message]
    assert hits, [d.message for d in errors]
    assert hits[0].span.line == line
    # rendered like a compiler error: file:line:col, the source line and a caret
    rendered = info.value.render()
    assert f"t.g:{line}:" in rendered and "^" in rendered


def test_a_missing_file_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(RaiImportError) as info:
        convert_file(tmp_path / "nope.g")
    assert info.value.diagnostics[0].code == "RAI001"
