"""Which outcomes of a task's random rules can be fatal, found on states of random play.

The relaxation behind the search's values (the all-outcomes determinisation) takes the best
outcome of every rule for granted. Where another outcome of the same rule is a dead end, a
relaxed plan through the lucky one counts on luck, and every state that could still take
that gamble is valued as if it had won it: a risky shortcut flattens the estimate of every
safe way around it (a river crossed by a ferry, or by a bridge a car falls through with
0.2: the relaxation sends every car over the bridge, so nothing the ferry does looks like
progress). :func:`relplan.plan.determinise.without_risky_outcomes` drops the lucky outcomes
of such rules from the estimate (falling back on the full one where only risky ways lead).

A *declared* dead end says so in the outcome itself (it adds a fact of a ``deadend``
conjunction). An undeclared one shows only in a state: the outcome leaves the goal
unreachable even ignoring deletes (h_max = inf, on the dead-end tables) where a sibling
outcome, from the same state, does not. :func:`fatal_outcomes` finds those by playing random
decisions from the start on the reference interpreter and, at each state visited, trying
each outcome of the random rules that could fire next: an applicable decision's own
outcomes, and the world rules that the activities ending at the next WAIT trigger (the
other rules of that round drawn as the engine would). An outcome of a rule *schema* (the
rule as written, over all its instances: what is seen of one car on the bridge holds for
the others) counts as fatal when it was fatal in every such state where an instance was
tried and not all of its siblings were (a state where every outcome is fatal was lost
already and tells nothing); each schema is tried in a few states only (:data:`CONTEXTS`),
so the cost stays small and bounded (:data:`STATES` states, :data:`TRIALS` outcome
trials).

Deterministic: the play uses its own fixed seed, so the same task gives the same set
(it describes the task, not an episode). What it cannot see, it leaves alone: a rule that
random play never brings to fire keeps its outcomes (as before this analysis).
"""

from __future__ import annotations

import numpy as np

from relplan.ground.task import GroundRule, GroundTask
from relplan.plan.relaxation import RelaxedTables, h_max_one
from relplan.sim import reference as R
from relplan.sim.outcomes import outcome_probabilities

STATES = 200  # states of random play examined
TRIALS = 2000  # outcome trials in all (one chaining and one h_max each)
CONTEXTS = 6  # states a rule schema is tried in (over its instances)
SEED = 0

# (kind, rule index, outcome index): kind "decision" (task.decisions) or "world"
Outcome = tuple[str, int, int]
_Schema = tuple[str, str, int]  # (kind, rule name as written, outcome index)


def fatal_outcomes(
    task: GroundTask,
    dead: RelaxedTables,
    states: int = STATES,
    trials: int = TRIALS,
    seed: int = SEED,
) -> frozenset[Outcome]:
    """The outcomes of random rules that random play from the start showed to be fatal
    where a sibling outcome was not (module docstring); ``dead``: the dead-end tables
    (h_max with negative preconditions compiled)."""
    random_rules = [
        (kind, r)
        for kind, rules in (("decision", task.decisions), ("world", task.world_rules))
        for r in rules
        if _live_outcomes(r) > 1
    ]
    if not random_rules:
        return frozenset()
    rng = np.random.default_rng(seed)
    draws = R.RngDraws(rng)
    probe = _Probe(task, dead, draws)
    tried: dict[tuple[str, str], int] = {}
    fatal_in: dict[_Schema, int] = {}  # states where the outcome was fatal, a sibling not
    alive_in: dict[_Schema, int] = {}  # states where it was not fatal
    state = R.reset(task, draws)
    for _ in range(states):
        if probe.trials >= trials:
            break
        if R.is_goal(task, state.facts) or probe.dead(set(state.facts), state.timer_dict()):
            state = R.reset(task, draws)  # nothing left to learn here: start again
            continue
        for kind, rule, chosen, facts, timers in _next_firings(task, state, draws):
            key = (kind, rule.rule)
            if tried.get(key, 0) >= CONTEXTS or probe.trials >= trials:
                continue
            tried[key] = tried.get(key, 0) + 1
            live = [k for k, p in enumerate(outcome_probabilities(rule.probabilities)) if p > 0]
            deadly = {k for k in live if probe.outcome_dead(rule, k, chosen, facts, timers)}
            if len(deadly) == len(live):
                continue  # every outcome fatal: the state was lost already, nothing told
            for k in live:
                count = fatal_in if k in deadly else alive_in
                count[(kind, rule.rule, k)] = count.get((kind, rule.rule, k), 0) + 1
        state = _random_step(task, state, rng, draws)
    # fatal wherever it was seen: an outcome fatal in some states only (a truck stuck for
    # good while another can still do the work) is the per-state risk's to weigh
    fatal = {o for o in fatal_in if o not in alive_in}
    return frozenset(
        (kind, r.index, k)
        for kind, r in random_rules
        for k in range(len(r.outcomes))
        if (kind, r.rule, k) in fatal
    )


class _Probe:
    """The dead-end test of a state after one outcome, counted against the budget."""

    def __init__(self, task: GroundTask, dead: RelaxedTables, draws: R.Draws):
        self.task, self.tables, self.draws = task, dead, draws
        self.trials = 0
        self._facts = np.zeros(task.n_facts, dtype=bool)
        self._timers = np.zeros(task.n_facts, dtype=np.float64)

    def dead(self, facts: set[int], timers: dict[int, float]) -> bool:
        """A declared dead end, or one h_max proves."""
        if R.is_dead_end(self.task, facts):
            return True
        self._facts[:] = False
        self._facts[list(facts)] = True
        self._timers[:] = 0.0
        for f, left in timers.items():
            self._timers[f] = left
        return bool(np.isinf(h_max_one(self.tables, self._facts, self._timers)))

    def outcome_dead(
        self,
        rule: GroundRule,
        k: int,
        others: list,
        facts: set[int],
        timers: dict[int, float],
    ) -> bool:
        """Whether ``rule``'s outcome ``k``, applied with the round's ``others`` to
        ``facts``/``timers`` and chained, ends in a dead end (a goal state is not one)."""
        self.trials += 1
        f, t = set(facts), dict(timers)
        chosen = [rule.outcomes[k], *others]
        try:
            R.apply_effects(f, t, chosen, R.draw_lengths(chosen, self.draws))
            R.chain(self.task, f, t, self.draws)
        except R.ChainingError:
            return False  # not this analysis's business: the run itself will say so
        return not R.is_goal(self.task, f) and self.dead(f, t)


def _next_firings(task: GroundTask, state: R.State, draws: R.Draws):
    """(kind, rule, the round's other outcomes, facts, timers) for each random rule that
    fires next from ``state``: applicable decisions, and the world rules of the first
    chaining round after a WAIT (the other rules of that round with drawn outcomes)."""
    for d in task.decisions:
        if not d.is_wait and _live_outcomes(d) > 1 and R.is_applicable(d, state.facts):
            yield "decision", d, [], set(state.facts), state.timer_dict()
    if not state.timers or task.wait_index is None:
        return
    facts, timers = set(state.facts), state.timer_dict()
    R.wait(task, facts, timers)
    firing = [w for w in task.world_rules if R.is_applicable(w, facts)]
    if not any(_live_outcomes(w) > 1 for w in firing):
        return
    u = draws.round(len(task.world_rules))
    drawn = {w.index: w.outcomes[R.choose_outcome(w.probabilities, u[w.index])] for w in firing}
    for w in firing:
        if _live_outcomes(w) > 1:
            others = [e for i, e in drawn.items() if i != w.index]
            yield "world", w, others, facts, timers


def _random_step(
    task: GroundTask, state: R.State, rng: np.random.Generator, draws: R.Draws
) -> R.State:
    options = R.applicable(task, state)
    step = R.step(task, state, options[int(rng.integers(len(options)))], draws)
    if step.success or step.dead_end or step.truncated:
        return R.reset(task, draws)
    return step.state


def _live_outcomes(rule: GroundRule) -> int:
    return sum(p > 0.0 for p in outcome_probabilities(rule.probabilities))
