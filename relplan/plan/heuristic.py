"""The heuristic protocol: value estimates that planners add at the end of truncated rollouts.

A :class:`Heuristic` reads a whole :class:`~relplan.sim.batch.BatchState` at once (the dense
arrays the simulators produce) and returns either state values ``V̂(s)`` (kind ``"state"``)
or action values ``Q̂(s, a)`` (kind ``"action"``). Values are estimates of the *future*
discounted return from the state on (rewards already earned are not included); rows that
are already done (success, dead end or truncated) are worth 0.

Heuristics are built by name through :func:`make_heuristic` from a
:class:`HeuristicRequest`, which carries everything a factory may need (the task, a model
file, a data file, a seed ...). Built-ins are listed in :data:`BUILTIN_HEURISTICS` as
``"module:factory"`` strings and imported only when asked for, so that e.g. the ridge
heuristics' dependencies are not loaded by a planner that does not use them. Third-party
packages add heuristics through the entry-point group ``relplan.heuristics``; each entry
point names a factory with the same signature as the built-ins::

    def make_my_heuristic(name: str, request: HeuristicRequest) -> Heuristic: ...

A factory reports bad input (a missing or stale model file, say) by raising
:class:`HeuristicError`, which the CLI prints as an error message without a traceback.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from relplan.errors import RelplanError
from relplan.ground.task import GroundTask
from relplan.sim.batch import BatchState

ENTRY_POINT_GROUP = "relplan.heuristics"


class HeuristicError(RelplanError):
    """A heuristic could not be built or evaluated; ``hint`` says how to fix it."""

    show_hint = True


@runtime_checkable
class Heuristic(Protocol):
    name: str
    kind: Literal["state", "action"]  # V̂(s) or Q̂(s, a)

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        """(B,) value estimates. Kind "action": max over applicable a of Q̂(s, a). Done rows: 0."""
        ...

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        """(B, D) Q̂(s, a), ``-inf`` where ``a`` is not applicable.

        Heuristics of kind "state" may raise ``NotImplementedError``.
        """
        ...


@dataclass
class HeuristicRequest:
    """Everything a heuristic factory may need."""

    task: GroundTask
    domain_path: Path | None = None
    model: Path | None = None
    data: Path | None = None
    seed: int = 0
    force: bool = False
    quiet: bool = False


HeuristicFactory = Callable[[str, HeuristicRequest], Heuristic]

# name -> "module:factory", imported lazily (only the heuristic asked for is loaded).
BUILTIN_HEURISTICS: dict[str, str] = {
    "none": "relplan.plan.heuristic:make_none_heuristic",
    "exact": "relplan.plan.heuristic:make_exact_heuristic",
    # delete relaxation of the all-outcomes determinisation (relplan.plan.relaxation)
    "goal-count": "relplan.plan.relaxed_heuristic:make_relaxed_heuristic",
    "hmax": "relplan.plan.relaxed_heuristic:make_relaxed_heuristic",
    "hadd": "relplan.plan.relaxed_heuristic:make_relaxed_heuristic",
    "hff": "relplan.plan.relaxed_heuristic:make_relaxed_heuristic",
    "ridge-F": "relplan.learn.heuristic:make_ridge_heuristic",
    "ridge-FF2": "relplan.learn.heuristic:make_ridge_heuristic",
    "ridge-FA": "relplan.learn.heuristic:make_ridge_heuristic",
    "ridge-FF2A": "relplan.learn.heuristic:make_ridge_heuristic",
    "ridge-FxA": "relplan.learn.heuristic:make_ridge_heuristic",
    "ridge-WL": "relplan.learn.lifted_heuristic:make_lifted_heuristic",
    "ridge-PC": "relplan.learn.lifted_heuristic:make_lifted_heuristic",
}


def _entry_point_factories() -> dict[str, object]:
    try:
        return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    except Exception:  # a broken third-party distribution must not break the built-ins
        return {}


def known_heuristics() -> list[str]:
    """Every heuristic name :func:`make_heuristic` accepts (built-ins first)."""
    names = list(BUILTIN_HEURISTICS)
    names += sorted(n for n in _entry_point_factories() if n not in BUILTIN_HEURISTICS)
    return names


def _load_builtin(name: str, target: str) -> HeuristicFactory:
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
        return getattr(module, attr)
    except (ImportError, AttributeError) as exc:
        raise HeuristicError(
            f"heuristic {name!r} is not available: cannot load {target} ({exc})",
            "check that relplan is fully installed; choose another heuristic meanwhile",
        ) from exc


def make_heuristic(name: str, request: HeuristicRequest) -> Heuristic:
    """Build the heuristic called ``name`` (a built-in or an entry point)."""
    if name in BUILTIN_HEURISTICS:
        factory = _load_builtin(name, BUILTIN_HEURISTICS[name])
    else:
        eps = _entry_point_factories()
        if name not in eps:
            raise HeuristicError(
                f"unknown heuristic {name!r}",
                "known heuristics: " + ", ".join(known_heuristics()),
            )
        try:
            factory = eps[name].load()  # type: ignore[attr-defined]
        except Exception as exc:
            raise HeuristicError(
                f"heuristic {name!r} (entry point in group {ENTRY_POINT_GROUP!r}) failed to load: "
                f"{exc}",
                "reinstall the package that provides it, or choose another heuristic",
            ) from exc
    heuristic = factory(name, request)
    if getattr(heuristic, "kind", None) not in ("state", "action"):
        raise HeuristicError(
            f"heuristic {name!r} has kind {getattr(heuristic, 'kind', None)!r}",
            'a heuristic\'s kind must be "state" or "action"',
        )
    return heuristic


def risk_included(heuristic: object) -> bool:
    """The heuristic's values already weigh how the activities running in a state will end
    (its ``risk_included`` attribute; an exact value does): the tree search's risk term
    (:mod:`relplan.plan.thts.risk`) would count that risk twice. Estimates of the state as
    it stands (a relaxation, a learned model) leave it out: False."""
    return bool(getattr(heuristic, "risk_included", False))


def masked_max(values: np.ndarray, applicable: np.ndarray) -> np.ndarray:
    """Row-wise max of ``values`` over applicable columns; 0 for rows with none."""
    masked = np.where(applicable, values, -np.inf)
    best = masked.max(axis=1) if masked.shape[1] else np.full(masked.shape[0], -np.inf)
    return np.where(np.isfinite(best), best, 0.0)


class NoHeuristic:
    """``none``: every state is worth 0 (a truncated rollout keeps only the rewards it saw)."""

    name = "none"
    kind: Literal["state", "action"] = "state"

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        return np.zeros(len(bs), dtype=np.float64)

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        return np.where(applicable, 0.0, -np.inf)


def make_none_heuristic(name: str, request: HeuristicRequest) -> Heuristic:
    return NoHeuristic()


class ExactHeuristic:
    """``exact``: the exact solver's optimal values V*(s) and Q*(s, a) (an oracle).

    The solution is computed once per task (cached by domain hash) and looked up per row
    on reference-interpreter states.
    """

    kind: Literal["state", "action"] = "action"
    # V*(s) is the expectation over how the running activities end: thts adds no risk term
    risk_included = True

    def __init__(self, task: GroundTask, solution: object, name: str = "exact"):
        self.name = name
        self.task = task
        self.solution = solution

    def state_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        sol = self.solution
        try:
            if hasattr(sol, "state_values"):
                return np.asarray(sol.state_values(bs), dtype=np.float64)  # type: ignore[attr-defined]
            out = np.zeros(len(bs), dtype=np.float64)
            done = bs.done
            for b in range(len(bs)):
                if not done[b]:
                    out[b] = float(sol.value(bs.state(b)))  # type: ignore[attr-defined]
            return out
        except KeyError as exc:
            raise _outside(exc) from None

    def action_values(self, bs: BatchState, applicable: np.ndarray) -> np.ndarray:
        sol = self.solution
        try:
            if hasattr(sol, "action_values"):
                q = np.asarray(sol.action_values(bs), dtype=np.float64)  # type: ignore[attr-defined]
                return np.where(applicable & ~np.isnan(q), q, -np.inf)
            out = np.full((len(bs), self.task.n_decisions), -np.inf)
            done = bs.done
            for b in range(len(bs)):
                if not done[b]:
                    out[b] = _q_row(sol.q_values(bs.state(b)), self.task.n_decisions)  # type: ignore[attr-defined]
            return np.where(applicable, out, -np.inf)
        except KeyError as exc:
            raise _outside(exc) from None


def _outside(exc: KeyError) -> HeuristicError:
    return HeuristicError(
        f"the exact heuristic was asked for a state the solver never reached ({exc.args[0]})",
        "the solver expands the task's own reachable states: rollouts on a changed task "
        "(--no-rollout-dead-ends) leave them; use --rollout-dead-ends with --heuristic exact",
    )


def _q_row(q: object, n_decisions: int) -> np.ndarray:
    """The solver's Q values (a mapping decision -> value, or an array) as a dense row."""
    row = np.full(n_decisions, -np.inf)
    if isinstance(q, dict):
        for d, v in q.items():
            row[int(d)] = float(v)
    else:
        arr = np.asarray(q, dtype=np.float64)
        row[: arr.shape[0]] = arr
    return row


_SOLUTIONS: dict[str, object] = {}


def make_exact_heuristic(name: str, request: HeuristicRequest) -> Heuristic:
    try:
        from relplan.plan import exact
    except ImportError as exc:
        raise HeuristicError(
            "the exact heuristic needs the exact solver (relplan.plan.exact), "
            f"which could not be imported ({exc})",
            "choose another heuristic, e.g. --heuristic none",
        ) from exc
    key = request.task.domain_hash
    if key not in _SOLUTIONS:
        try:
            _SOLUTIONS[key] = exact.solve(request.task)
        except HeuristicError:
            raise
        except Exception as exc:  # the solver's own errors say what went wrong
            from relplan.sim.reference import ChainingError

            if isinstance(exc, ChainingError):
                hint = "the domain's world rules loop: fix them (relplan simulate --trace shows it)"
            else:
                hint = getattr(exc, "hint", None) or "the exact heuristic only fits small domains"
            raise HeuristicError(f"the exact solver failed: {exc}", hint) from exc
    return ExactHeuristic(request.task, _SOLUTIONS[key], name)
