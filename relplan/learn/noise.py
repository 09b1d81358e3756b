"""The noise floor of the training targets, measured from twin estimates.

A target is a maximum over random rollouts, so it is itself random: planning the same
state again with other random numbers gives another value. Data collected with
``relplan collect --twin`` hold, next to every action's ``best`` return, its ``twin``: the
best return of a second, independent evaluation of the same state by an identical
planner. Each pair (y, y') is then two i.i.d. draws of the same random target, and

    noise variance = E[(y - y')²] / 2

(the variance of a difference of two i.i.d. values is twice the variance of one). Divided
by σ², it is the χ that even the best possible predictor cannot beat on such targets: for
a predictor f fitted on other data (so independent of the noise of y),

    E[(y - f)²] = E[(y - E y)²] + E[(E y - f)²] >= E[(y - E y)²] = noise variance,

the cross term vanishing because y - E y has mean 0 given the state and is independent of
f. So E[χ] >= noise_var / σ² whatever the features, λ or model, and a χ_test close to that
floor leaves nothing a better model could gain on these targets; only better targets (more
rollouts) can. On the training data themselves a flexible model can fit the noise and go
below the floor, which is why the floor is a statement about test χ.

Which pairs count:

* **Q** (FA, FF2A, FxA): every state-action pair with both a ``best`` and a ``twin``.
* **V** (F, FF2): y = the state's V target (max ``best`` over its actions), y' = max
  ``twin``. The two maxima must range over the same action set, or y and y' are not the
  same random quantity (a maximum over more actions is larger). Used are the states in
  which the two evaluations gave rollouts to exactly the same actions; a state where one
  evaluation tried an action the other never did is left out. The condition is symmetric
  in the two evaluations, so the kept pairs stay exchangeable. With enough rollouts per
  action (toolbox at 1000 rollouts: ~77 per action) no state is left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from relplan.learn.dataset import StateRecord
from relplan.learn.errors import LearnError
from relplan.learn.ridge import sample_variance

Target = Literal["V", "Q"]


@dataclass(frozen=True)
class NoiseFloor:
    """What :func:`noise_floor` measured."""

    target: Target
    rows: int  # states (V) or state-action pairs (Q) with a twin estimate
    noise_var: float  # mean((y - y')²) / 2: the variance of one target around its mean
    sigma2: float  # the σ² it is compared with
    chi: float  # noise_var / sigma2: the lower bound on the expected χ; NaN if σ² is not > 0

    @property
    def unit(self) -> str:
        return "state-action pairs" if self.target == "Q" else "states"


def twin_pairs(
    records: Sequence[StateRecord], target: Target, drop_unreached: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(y, y'): the targets and their twins, one entry per usable row (see the module doc).

    ``drop_unreached`` keeps only the rows that both evaluations reached the goal for (a Q
    pair whose action has successes in both, a V state with successes somewhere in both),
    the rows ``fit --drop-unreached`` keeps; the condition is symmetric in the two
    evaluations. Needs the success counts of both (``successes``, ``twin_successes``)."""
    ys: list[float] = []
    twins: list[float] = []
    if drop_unreached:
        _require_twin_successes(records)
    if target == "Q":
        for r in records:
            for a in r.actions:
                if a.best is not None and a.twin is not None:
                    if drop_unreached and not (a.successes and a.twin_successes):
                        continue
                    ys.append(a.best)
                    twins.append(a.twin)
    elif target == "V":
        for r in records:
            tried = [a for a in r.actions if a.best is not None]
            if not tried or not r.has_twins:
                continue
            # the same action set in both evaluations (else the maxima are not comparable)
            if any((a.best is None) != (a.twin is None) for a in r.actions):
                continue
            if drop_unreached and not (r.reached and any(a.twin_successes for a in tried)):
                continue
            ys.append(max(a.best for a in tried if a.best is not None))
            twins.append(max(a.twin for a in tried if a.twin is not None))
    else:
        raise ValueError(f"target must be 'V' or 'Q' (got {target!r})")
    return np.asarray(ys, dtype=np.float64), np.asarray(twins, dtype=np.float64)


def _require_twin_successes(records: Sequence[StateRecord]) -> None:
    for r in records:
        for a in r.actions:
            if a.twin is not None and (a.successes is None or a.twin_successes is None):
                raise LearnError(
                    f"the twin estimates (episode {r.episode}, step {r.step}) have no success "
                    "counts, so the unreached rows cannot be left out of the noise floor",
                    "collect the data again with this relplan (`relplan collect --twin`)",
                )


def noise_floor(
    records: Sequence[StateRecord],
    target: Target,
    sigma2: float | None = None,
    drop_unreached: bool = False,
) -> NoiseFloor:
    """The noise variance of the ``target`` values of ``records`` and its χ floor.

    ``sigma2`` is the variance χ divides by; ``None`` takes the sample variance of the
    targets themselves (``relplan fit`` passes the training targets' σ², as χ_test uses).
    ``drop_unreached``: over the rows both evaluations reached the goal for (see
    :func:`twin_pairs`). Raises :class:`LearnError` when no row has a twin estimate.
    """
    y, y2 = twin_pairs(records, target, drop_unreached)
    if y.size == 0:
        if not any(r.has_twins for r in records):
            raise LearnError(
                "no record has twin estimates, so the noise of the targets cannot be measured",
                "collect the data with `relplan collect --twin`",
            )
        if drop_unreached:
            raise LearnError(
                "no twinned row was reached by both evaluations, so nothing is left to "
                "measure the noise on",
                "collect with more rollouts",
            )
        raise LearnError(
            "no state has comparable twin estimates: in every twinned state the two "
            "evaluations tried different sets of actions",
            "collect with more rollouts, so that every action gets rollouts in both",
        )
    noise_var = float(np.mean((y - y2) ** 2) / 2.0)
    s2 = sample_variance(y) if sigma2 is None else float(sigma2)
    chi = noise_var / s2 if np.isfinite(s2) and s2 > 0 else float("nan")
    return NoiseFloor(target=target, rows=int(y.size), noise_var=noise_var, sigma2=s2, chi=chi)
