"""relplan.plan.fatal: the outcomes random play shows fatal, and the safe determinisation
that leaves their lucky siblings out."""

from __future__ import annotations

import dataclasses

import numpy as np
from testsupport import task_from_text

from relplan.plan.defaults import DEFAULT, build_planner
from relplan.plan.determinise import without_risky_outcomes
from relplan.plan.episode import run_episodes
from relplan.plan.fatal import fatal_outcomes
from relplan.plan.heuristic import HeuristicRequest, make_heuristic
from relplan.plan.relaxation import compile_relaxed, h_add_one
from relplan.plan.relaxed_heuristic import RelaxedHeuristic

# Cars and a river. The bridge (an activity) drops a car into the river with 0.2: a dead
# end nobody declares (no rule puts a lost car anywhere again). Swimming across (a
# decision) fails half the time, harmlessly: the car stays where it was.
RIVER = """
domain river
types { car, bank }
objects { CARS : car  L, R : bank }
predicates { (at car bank) (other bank bank) (lost car) (driving car) (night) }
activities { (onbridge car bank bank) }
options { wait = on  horizon = 20 }
rewards { goal = 100  step_cost = 1 }
DecisionRule bridge { C: car, B: bank, B2: bank
  { (at C B) (other B B2) (driving C)! } { (onbridge C B B2)=1.0 (at C B)! (driving C) } }
Rule bridged { C: car, B: bank, B2: bank { (Terminate onbridge C B B2) }
  { (Terminate onbridge C B B2)! (onbridge C B B2)! (driving C)! (at C B2) }
  { (Terminate onbridge C B B2)! (onbridge C B B2)! (driving C)! (lost C) }
  p=[.8 .2] }
DecisionRule swim { C: car, B: bank, B2: bank
  { (at C B) (other B B2) (driving C)! } { (at C B)! (at C B2) } { } p=[.5 .5] }
EXTRA
start { CARS_AT (other L R) (other R L) START }
goal { CARS_GOAL }
"""
# a lost car can be fished out by day; night falls when anyone decides so, for good: a
# fall is fatal at night only
RESCUE = """
DecisionRule rescue { C: car { (lost C) (night)! } { (lost C)! (at C L) } }
DecisionRule dusk { { (night)! } { (night) } }
"""


def _river(cars: int = 2, extra: str = "", start: str = ""):
    names = [f"C{i + 1}" for i in range(cars)]
    text = (
        RIVER.replace("CARS :", ", ".join(names) + " :")
        .replace("CARS_AT", " ".join(f"(at {c} L)" for c in names))
        .replace("CARS_GOAL", " ".join(f"(at {c} R)" for c in names))
        .replace("EXTRA", extra)
        .replace("START", start)
    )
    task = task_from_text(text, "river.rules")
    return task, RelaxedHeuristic(task, "hadd")


def test_an_undeclared_fatal_outcome_is_found_for_every_instance_of_its_rule():
    # six cars: 12 instances of the bridge's end, more than random play tries (6 states a
    # rule): what one instance shows holds for all of them
    task, h = _river(cars=6)
    fatal = fatal_outcomes(task, h.dead_tables)
    bridged = [w for w in task.world_rules if w.rule == "bridged"]
    assert len(bridged) == 12
    assert fatal == {("world", w.index, 1) for w in bridged}  # the fall, nothing else
    # the failed swim changes nothing: never fatal; deterministic: the same set again
    assert not any(kind == "decision" for kind, _, _ in fatal)
    assert fatal_outcomes(task, h.dead_tables) == fatal


def test_an_outcome_fatal_only_in_some_states_is_not_fatal():
    # by day a fall is no loss (the rescue); at night it is: with night from the start
    # the fall is fatal, without night ever it is not, and where night falls during
    # play it was seen both ways, so it is not fatal wherever it happens
    task, h = _river(extra=RESCUE.replace("DecisionRule dusk", "# "), start="(night)")
    assert len(fatal_outcomes(task, h.dead_tables)) == 4
    task, h = _river(extra=RESCUE.split("DecisionRule dusk")[0])
    assert fatal_outcomes(task, h.dead_tables) == frozenset()
    task, h = _river(extra=RESCUE)
    assert fatal_outcomes(task, h.dead_tables) == frozenset()


def test_the_safe_estimate_does_not_count_on_the_bridge():
    task, h = _river()
    det = h.determinisation
    safe = without_risky_outcomes(det, fatal_outcomes(task, h.dead_tables))
    start = np.zeros(task.n_facts, dtype=bool)
    start[list(task.init)] = True
    none = np.zeros(task.n_facts)
    full = h_add_one(compile_relaxed(task, "decisions", det, "ignore"), start, none)
    careful = h_add_one(compile_relaxed(task, "decisions", safe, "ignore"), start, none)
    # the relaxation takes the swim's luck for granted too (it is no gamble: a failed swim
    # costs a decision, not the car), so both estimates swim: one decision a car
    assert full == careful == 2.0
    # without the swim, only the bridge crosses: 2 decisions a car (the start and the WAIT
    # that ends it) counting on the bridge, none without it (the safe estimate is inf, and
    # the search falls back on the full one)
    no_swim = [op for op in det.operators if not op.name.startswith("swim")]
    det2 = dataclasses.replace(det, operators=tuple(no_swim))
    safe2 = without_risky_outcomes(det2, fatal_outcomes(task, h.dead_tables))
    assert h_add_one(compile_relaxed(task, "decisions", det2, "ignore"), start, none) == 4.0
    assert np.isinf(h_add_one(compile_relaxed(task, "decisions", safe2, "ignore"), start, none))


# Four cars must cross a river. The ferry takes one car at a time; a crossing takes 1.5 or
# 2.5 and, with 0.1, the current pushes the ferry back to the bank it left. The old bridge
# is quicker (1.0) but a car falls through with 0.2 and is lost, a dead end nobody
# declares. The optimum (relplan solve --with-horizon): P* 1, 31.6 decisions, return 48.9,
# all by ferry.
FERRY = """
domain ferry
types { car, bank }
objects {
  C1, C2, C3, C4 : car
  L, R : bank
}
predicates {
  (at car bank)
  (ferry_at bank)
  (onboard car)
  (loaded)
  (moving)
  (other bank bank)
  (lost car)
  (driving car)
}
activities {
  (boarding car)
  (unloading car)
  (crossing bank bank)
  (onbridge car bank bank)
}
options { wait = on  discount = 1.0  horizon = 60 }
rewards { goal = 100  step_cost = 1  time_cost = 1 }
DecisionRule board {
  C: car, B: bank
  { (at C B) (ferry_at B) (loaded)! (moving)! (driving C)! }
  { (boarding C)=0.5 (loaded) (moving) (at C B)! (driving C) }
}
Rule boarded {
  C: car
  { (Terminate boarding C) }
  { (Terminate boarding C)! (boarding C)! (moving)! (driving C)! (onboard C) }
}
DecisionRule sail {
  B: bank, B2: bank
  { (ferry_at B) (other B B2) (moving)! }
  { (crossing B B2)=discrete(1.5 2.5 p=[.5 .5]) (moving) (ferry_at B)! }
}
Rule sailed {
  B: bank, B2: bank
  { (Terminate crossing B B2) }
  { (Terminate crossing B B2)! (crossing B B2)! (moving)! (ferry_at B2) }
  { (Terminate crossing B B2)! (crossing B B2)! (moving)! (ferry_at B) }
  p=[.9 .1]
}
DecisionRule unload {
  C: car, B: bank
  { (onboard C) (ferry_at B) (moving)! }
  { (unloading C)=0.5 (moving) (onboard C)! (driving C) }
}
Rule unloaded {
  C: car, B: bank
  { (Terminate unloading C) (ferry_at B) }
  { (Terminate unloading C)! (unloading C)! (moving)! (loaded)! (driving C)! (at C B) }
}
DecisionRule bridge {
  C: car, B: bank, B2: bank
  { (at C B) (other B B2) (driving C)! }
  { (onbridge C B B2)=1.0 (at C B)! (driving C) }
}
Rule bridged {
  C: car, B: bank, B2: bank
  { (Terminate onbridge C B B2) }
  { (Terminate onbridge C B B2)! (onbridge C B B2)! (driving C)! (at C B2) }
  { (Terminate onbridge C B B2)! (onbridge C B B2)! (driving C)! (lost C) }
  p=[.8 .2]
}
start { (at C1 L) (at C2 L) (at C3 L) (at C4 L) (ferry_at L) (other L R) (other R L) }
goal { (at C1 R) (at C2 R) (at C3 R) (at C4 R) }
"""


def test_the_default_planner_takes_the_ferry():
    # the fall known fatal: the estimate does not count on the bridge, and the tree's
    # initial samples count its risk exactly; without that (fatal_outcomes planted to
    # find nothing) 5 of 6 episodes in 50.8 decisions, the cars loaded and unloaded at
    # the same bank while the bridge looked like the way
    task = task_from_text(FERRY, "ferry.rules")
    h = make_heuristic(DEFAULT.heuristic, HeuristicRequest(task=task, quiet=True))
    runs = run_episodes(task, build_planner(task, DEFAULT, h), 6, seed=0)
    assert runs.success_rate == 1.0
    assert np.mean([e.steps for e in runs.episodes]) <= 36.0
