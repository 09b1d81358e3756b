"""Random durations after grounding: a distribution and its inverse CDF.

Every engine turns one uniform ``u`` in [0, 1) into a length the same way, through
:meth:`Distribution.length` (the compiled kernel has a twin over the arrays of
:func:`encode`), so engines that share the draw contract of docs/semantics.md give the same
lengths bit for bit. A discrete distribution picks its lengths with the rule an outcome
is picked with (the first whose cumulative probability, summed in the written order,
exceeds ``u``); a uniform one is ``low + u * (high - low)``; an exponential one is
``-mean * log1p(-u)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the CLI's start-up imports the task types, not the language (pydantic)
    from relplan.lang import ast as A

DISCRETE, UNIFORM, EXPONENTIAL = 0, 1, 2
_CODES = {"discrete": DISCRETE, "uniform": UNIFORM, "exponential": EXPONENTIAL}


@dataclass(frozen=True)
class Distribution:
    """A checked duration distribution (see docs/language.md, "Random durations")."""

    family: str
    args: tuple[float, ...]
    probabilities: tuple[float, ...] = ()  # discrete only: one per length in ``args``

    @classmethod
    def of(cls, d: A.Duration) -> Distribution:
        """The ground form of a checked AST duration (discrete without `p=`: equal odds)."""
        args = tuple(float(a) for a in d.args)
        if d.family != "discrete":
            return cls(d.family, args)
        ps = d.probabilities
        if ps is None:
            ps = tuple(1.0 / len(args) for _ in args)
        return cls(d.family, args, tuple(float(p) for p in ps))

    @property
    def discrete(self) -> bool:
        return self.family == "discrete"

    @property
    def mean(self) -> float:
        if self.family == "discrete":
            return float(sum(p * x for p, x in zip(self.probabilities, self.args, strict=True)))
        if self.family == "uniform":
            return 0.5 * (self.args[0] + self.args[1])
        return self.args[0]

    def length(self, u: float) -> float:
        """The inverse CDF at ``u`` in [0, 1)."""
        if self.family == "discrete":
            acc = 0.0
            for p, x in zip(self.probabilities, self.args, strict=True):
                acc += p
                if u < acc:
                    return x
            return self.args[-1]
        if self.family == "uniform":
            lo, hi = self.args
            return lo + u * (hi - lo)
        return -self.args[0] * math.log1p(-u)

    def breakpoints(self) -> list[float]:
        """Where the discrete inverse CDF jumps, in (0, 1): its cumulative sums."""
        out, acc = [], 0.0
        for p in self.probabilities[:-1]:
            acc += p
            out.append(acc)
        return out

    def __str__(self) -> str:
        from relplan.lang.ast import Duration

        ps = None if not self.discrete else self.probabilities
        return str(Duration(family=self.family, args=self.args, probabilities=ps))


def joint_lengths(dists: Sequence[Distribution], fixed: float = 0.0) -> list[tuple[float, float]]:
    """The exact law of the length an activity gets when several discrete distributions
    start it in the same round: they share one uniform and the longest wins (and no less
    than ``fixed``, the longest fixed start beside them). Returns (probability, length)
    pairs with distinct lengths, in increasing length order."""
    cuts = sorted({0.0, 1.0, *(b for d in dists for b in d.breakpoints())})
    law: dict[float, float] = {}
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        if hi > lo:
            x = max([fixed, *(d.length(lo) for d in dists)])
            law[x] = law.get(x, 0.0) + (hi - lo)
    return sorted(((p, x) for x, p in law.items()), key=lambda px: px[1])


@dataclass(frozen=True)
class Encoded:
    """Distributions as flat arrays for vectorised and compiled code: row k is
    distribution k; ``a``/``b`` its parameters (discrete: its span in ``values``/``cum``)."""

    family: np.ndarray  # (K,) int64: DISCRETE, UNIFORM or EXPONENTIAL
    a: np.ndarray  # (K,) float64: low | mean | first index into values
    b: np.ndarray  # (K,) float64: high | 0 | one past the last index
    values: np.ndarray  # (V,) float64: the discrete lengths
    cum: np.ndarray  # (V,) float64: their cumulative probabilities (the last not used)


def encode(dists: Sequence[Distribution]) -> Encoded:
    fam = np.zeros(len(dists), dtype=np.int64)
    a = np.zeros(len(dists))
    b = np.zeros(len(dists))
    values: list[float] = []
    cum: list[float] = []
    for k, d in enumerate(dists):
        fam[k] = _CODES[d.family]
        if d.discrete:
            a[k], b[k] = len(values), len(values) + len(d.args)
            acc = 0.0
            for p, x in zip(d.probabilities, d.args, strict=True):
                acc += p
                values.append(x)
                cum.append(acc)
        elif d.family == "uniform":
            a[k], b[k] = d.args
        else:
            a[k] = d.args[0]
    return Encoded(fam, a, b, np.array(values, dtype=np.float64), np.array(cum, np.float64))


def lengths(enc: Encoded, k: np.ndarray, u: np.ndarray) -> np.ndarray:
    """:meth:`Distribution.length` of distributions ``k`` at uniforms ``u``, elementwise,
    with the same floating-point operations (so the same bits): the discrete thresholds are
    the cumulative sums in written order, the exponential goes through ``math.log1p``
    (numpy's vectorised log1p may differ from it in the last bit)."""
    k = np.asarray(k, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    out = np.empty(k.size, dtype=np.float64)
    fam = enc.family[k]
    a, b = enc.a[k], enc.b[k]
    uni = fam == UNIFORM
    out[uni] = a[uni] + u[uni] * (b[uni] - a[uni])
    for i in np.flatnonzero(fam == EXPONENTIAL):
        out[i] = -a[i] * math.log1p(-float(u[i]))
    for i in np.flatnonzero(fam == DISCRETE):
        lo, hi = int(a[i]), int(b[i])
        j = lo + int(np.searchsorted(enc.cum[lo : hi - 1], u[i], side="right"))
        out[i] = enc.values[j]
    return out
