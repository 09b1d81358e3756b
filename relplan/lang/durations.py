"""The duration families of the language: what each is called and what it takes.

One table, read by the checker (which names an unknown family and checks parameters),
the docs and the language server; the ground-level distribution with its inverse CDF
is :class:`relplan.ground.durations.Distribution`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Family:
    name: str
    params: tuple[str, ...]  # parameter names, in order; () for discrete (any count)
    example: str
    discrete: bool = False


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("discrete", (), "discrete(1.0 2.0 3.0 p=[.5 .3 .2])", discrete=True),
        Family("uniform", ("low", "high"), "uniform(1.0 3.0)"),
        Family("exponential", ("mean",), "exponential(2.0)"),
    )
}
