"""`relplan.interop.pddl`: what each construct becomes; the files parse with `pddl`
(classical) or unified-planning (durative)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from relplan.interop.pddl import ExportError, export_pddl
from relplan.interop.rai import convert_file
from relplan.lang.load import parse_file, parse_text

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"
CLASSICAL = [
    ROOT / "domains" / "gripper.rules",
    ROOT / "domains" / "blocks.rules",
    DATA / "relay.rules",
]


def write(tmp_path: Path, exported) -> tuple[Path, Path]:
    (tmp_path / "domain.pddl").write_text(exported.domain)
    (tmp_path / "problem.pddl").write_text(exported.problem)
    return tmp_path / "domain.pddl", tmp_path / "problem.pddl"


def parse_with_pddl(tmp_path: Path, exported) -> None:
    pddl = pytest.importorskip(
        "pddl", reason="the `pddl` package (extra `interop`) is not installed"
    )
    d, p = write(tmp_path, exported)
    domain = pddl.parse_domain(d)
    problem = pddl.parse_problem(p)
    assert domain.name == problem.domain_name


@pytest.mark.parametrize("path", CLASSICAL, ids=lambda p: p.name)
@pytest.mark.parametrize("flavor", ["full", "strips"])
def test_classical_exports_parse_with_the_pddl_package(
    tmp_path: Path, path: Path, flavor: str
) -> None:
    domain = parse_file(path)
    if flavor == "strips" and domain.world_rules:
        with pytest.raises(ExportError, match="world rules"):
            export_pddl(domain, flavor)
        return
    exported = export_pddl(domain, flavor)
    assert not exported.durative
    parse_with_pddl(tmp_path, exported)


def test_strips_compiles_negative_preconditions_and_distinctness() -> None:
    e = export_pddl(parse_file(ROOT / "domains" / "gripper.rules"), "strips")
    assert ":negative-preconditions" not in e.domain and "(not (=" not in e.domain
    assert "(not-at-robby ?to)" in e.domain  # the complement in the precondition ...
    assert "(not-at-robby ?from)" in e.domain and "(not (not-at-robby ?to))" in e.domain  # kept up
    assert "(not-at-robby roomb)" in e.problem and "(not-at-robby rooma)" not in e.problem
    assert "(distinct ?from ?to)" in e.domain and "(distinct rooma roomb)" in e.problem
    full = export_pddl(parse_file(ROOT / "domains" / "gripper.rules"), "full")
    assert "(not (at-robby ?to))" in full.domain and "(not (= ?from ?to))" in full.domain
    # names are lower case (PDDL ignores case); `at` is PDDL syntax in durative actions
    assert "(at_ ball1 rooma)" in full.problem
    assert full.objects["rooma"] == "RoomA" and full.actions["move"].rule == "move"


def test_stochastic_decisions_get_one_action_per_outcome(tmp_path: Path) -> None:
    domain = parse_text(
        "domain coin\ntypes { coin }\nobjects { C : coin }\n"
        "predicates { (heads coin) (tails coin) (flipped coin) }\n"
        "options { wait = off }\n"
        "DecisionRule flip { X: coin { (flipped X)! }\n"
        "  { (heads X) (flipped X) } { (tails X) (flipped X) } { (flipped X) } p=[.5 .5 0] }\n"
        "goal { (heads C) }\n"
    )
    e = export_pddl(domain)
    assert sorted(e.actions) == ["flip__o1", "flip__o2"]  # the outcome with p=0 is dropped
    assert e.actions["flip__o2"].outcome == 1
    assert e.decisions([("flip__o2", ["c"])]) == ["flip C"]
    parse_with_pddl(tmp_path, e)


def test_any_deletes_become_forall_effects(tmp_path: Path) -> None:
    domain = parse_text(
        "domain d\npredicates { (on thing thing) (p thing) }\nobjects { A, B : thing }\n"
        "options { wait = off }\n"
        "DecisionRule clear { X { (p X) } { (on ANY X)! } }\nstart { (p A) (on B A) }\n"
        "goal { (on B A)! }\n"
    )
    e = export_pddl(domain)
    assert "(forall (?any0 - thing) (not (on ?any0 ?x)))" in e.domain
    parse_with_pddl(tmp_path, e)
    with pytest.raises(ExportError, match="ANY"):
        export_pddl(domain, "strips")


def test_world_rules_become_a_forced_settle_phase() -> None:
    e = export_pddl(parse_file(DATA / "relay.rules"))
    assert {"settle", "settled"} <= set(e.actions)
    assert (
        "(increase (total-cost) 1)" in e.domain and "(:metric minimize (total-cost))" in e.problem
    )
    assert (
        "(settling)" in e.problem and "(not (settling))" in e.problem
    )  # at the start, in the goal
    # the phase is dropped when a plan is read back
    assert e.decisions([("switch-on", ["l1"]), ("settle", []), ("settled", [])]) == ["switch-on L1"]


def test_dead_ends_guard_every_decision_in_full_and_are_noted_in_strips() -> None:
    text = (ROOT / "domains" / "blocks.rules").read_text() + (
        "\ndeadend tall { X: block, Y: block { (on X Y) (on Y X) } }\n"
    )
    domain = parse_text(text)
    full = export_pddl(domain)
    assert "(not (exists (?de0_0 - block ?de0_1 - block)" in full.domain
    strips = export_pddl(domain, "strips")
    assert any("dead-end" in n for n in strips.notes) and "exists" not in strips.domain


def test_activities_become_durative_actions() -> None:
    e = export_pddl(parse_file(ROOT / "domains" / "toolbox.rules"))
    assert e.durative and ":durative-actions" in e.domain
    # grasping fails with probability 0.1: two durative actions, one per terminate outcome
    assert {"activate_grasping__e1", "activate_grasping__e2"} <= set(e.actions)
    assert "(:durative-action activate_releasing" in e.domain
    assert "(= ?duration 1)" in e.domain
    assert "(at start (grasping ?x ?y))" in e.domain and "(at end (grasped ?x ?y))" in e.domain
    assert "(Terminate" not in e.domain and "terminate" not in e.domain.lower()
    assert "(:metric minimize (total-time))" in e.problem
    with pytest.raises(ExportError, match="activities"):
        export_pddl(parse_file(ROOT / "domains" / "toolbox.rules"), "strips")


def test_a_random_duration_is_exported_at_its_expected_length() -> None:
    """grasping takes 1, 2 or 3 units (equal odds): PDDL 2.1 gets its mean 2, and a note."""
    e = export_pddl(parse_file(ROOT / "domains" / "toolbox-durations.rules"))
    grasp = e.domain[e.domain.index("(:durative-action activate_grasping__e1") :]
    assert grasp.index("(= ?duration 2)") < grasp.index("(:durative-action", 10)
    assert any("expected length" in n and "discrete(1.0 2.0 3.0)" in n for n in e.notes)
    fixed = export_pddl(parse_file(ROOT / "domains" / "toolbox.rules"))
    assert not any("expected length" in n for n in fixed.notes)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_durative_exports_parse_with_unified_planning(tmp_path: Path) -> None:
    up_io = pytest.importorskip("unified_planning.io", reason="unified-planning is not installed")
    logging.getLogger("unified_planning").setLevel(logging.ERROR)
    exports = [export_pddl(parse_file(ROOT / "domains" / "toolbox.rules"))]
    boxes = ROOT.parent / "shared" / "reference" / "rai-boxes.g"
    if boxes.is_file():
        exports.append(export_pddl(parse_text(convert_file(boxes).text)))
    for i, e in enumerate(exports):
        sub = tmp_path / str(i)
        sub.mkdir()
        d, p = write(sub, e)
        problem = up_io.PDDLReader().parse_problem(str(d), str(p))
        assert len(problem.actions) == len(e.actions)
        assert problem.kind.has_time()


def test_a_domain_without_goal_cannot_be_exported() -> None:
    domain = parse_text("domain d\npredicates { (p) }\nDecisionRule a { { (p)! } { (p) } }\n")
    with pytest.raises(ExportError, match="no goal"):
        export_pddl(domain)


def test_unknown_flavor_is_an_error() -> None:
    with pytest.raises(ExportError, match="unknown flavour"):
        export_pddl(parse_file(ROOT / "domains" / "blocks.rules"), "adl")
