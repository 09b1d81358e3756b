"""`thts`: compiled trial-based heuristic tree search (Keller & Helmert, ICAPS 2013).

The THTS framework, as PROST splits it, with each part in its own module:

- :mod:`.tree` — decision and chance nodes in flat pools; a chance node's children keyed
  by the resulting state (hash of facts and timers, compared in full);
- :mod:`.select` — action selection: untried decisions first, then UCB1 with the reward
  scale normalised by the range of returns seen;
- outcome selection — by sampling: the decision is simulated on the node's state
  (:mod:`.step`: the compiled engine's own per-state step, :mod:`relplan.sim.step`, on
  its counter-based streams, so durations, WAIT and draws are the engine's) and the child
  of the resulting state is followed;
- :mod:`.backup` — Monte-Carlo (mean) or MaxUCT (partial Bellman: max over decisions,
  sampled expectation over outcomes), with solved labels for terminal and deterministic
  subtrees;
- :mod:`.init` — initialisation of a new node's decisions from a heuristic, weighted in
  virtual visits (PROST), or uniform (every decision tried first);
- :mod:`.search` — trial length and leaf evaluation (a random rollout to the end, or k
  random decisions plus the heuristic's value), the trial loop, waves;
- :mod:`.planner` — budget (trials or seconds per decision), tree reuse between real
  steps, the Decision.

The hot loop is compiled with numba (``cache=True``); the step and the rollout are the
engine's compiled functions, called rather than inlined, so the search's own code is
small and compiles in seconds. Without numba the same functions run as plain Python (same
results, far slower); see docs/planners.md.
"""

from relplan.plan.thts.options import THTSOptions
from relplan.plan.thts.planner import THTSPlanner

__all__ = ["THTSOptions", "THTSPlanner"]


def warmup() -> float:
    """Compile the search (or load it from numba's cache) on a small task, for every path it
    has (mean and MaxUCT backups, rollout leaves, heuristic leaves and initialisation);
    returns the seconds it took. ``relplan warmup`` calls it. Without numba: 0.0."""
    import time

    import numpy as np

    from relplan.ground import ground
    from relplan.lang.load import load_text
    from relplan.plan.protocol import make_simulator_for
    from relplan.sim.kernel import _WARMUP_RULES, HAVE_NUMBA

    if not HAVE_NUMBA:
        return 0.0
    start = time.perf_counter()
    result = load_text(_WARMUP_RULES, name="<warmup>")
    assert result.domain is not None, [d.headline() for d in result.diagnostics]
    task = ground(result.domain)

    class _Zero:
        name, kind = "zero", "state"

        def state_values(self, bs, applicable):
            return np.zeros(len(bs))

        def action_values(self, bs, applicable):
            raise NotImplementedError

    sim = make_simulator_for(task)
    for opts, h in (
        (THTSOptions(rollouts=8), None),
        (THTSOptions(rollouts=8, backup="maxuct", depth=2), _Zero()),
        (THTSOptions(rollouts=8, backup="maxuct", init="heuristic"), _Zero()),
    ):
        rng = np.random.default_rng(0)
        row = sim.reset(1, rng)
        planner = THTSPlanner(task, opts, h)
        # two real steps: the second finds the state reached in the tree and keeps its
        # subtree (find_reached, compact), code a first decision never runs
        for _ in range(2):
            if row.success[0] or row.dead_end[0] or row.truncated[0]:
                break
            sim.step(row, np.array([planner.plan(row, rng).action]), rng)
    return time.perf_counter() - start
