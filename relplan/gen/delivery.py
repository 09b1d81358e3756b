"""The delivery family: vans carry parcels between sites, concurrently and durably.

Sites ``S1 .. Sn`` lie on a ring of short roads (both ways, 1.0 time units, safe). Across
the ring run a few highways (both ways, 2.0 time units) that save many hops but break a van
down with probability 0.2: a broken van is lost for good, and a parcel inside it too (a
declared dead end). Loading a parcel takes 1.0 and jams with probability 0.25; a jammed
loader keeps the van busy for another 2.0 while it is cleared. Unloading at the parcel's
destination takes 1.0 and delivers it. Vans act in parallel; WAIT lets time pass.

So the domain tests concurrency (several vans, activities of different lengths), risk (the
highway is the short way, and fatal with a parcel on board), resources that can be lost
(an empty van that breaks down), and a dead end nobody declared (every van broken while
parcels are still to be delivered).

Instances are deterministic functions of (vans, sites, parcels, seed): highways join
``S(i)`` and ``S(i + n/2)`` for every other ``i`` in the first half of the ring; the vans
start evenly spread; each parcel's origin is drawn with ``random.Random(seed)`` and its
destination is the site opposite on the ring (or next to it), so that the highway is
tempting for every parcel.

``python -m relplan.gen.delivery VANS SITES PARCELS [--seed S]`` prints a whole task; the
committed problems ``domains/delivery.rules`` and ``domains/delivery-family/*.rules``
include the shared ``domains/lib/delivery-domain.rules``.
"""

from __future__ import annotations

import argparse
import random
import sys
from dataclasses import dataclass

DOMAIN = """\
# The delivery domain (relplan.gen.delivery): vans drive parcels around a ring of sites.
# Short roads take 1.0 and are safe; highways across the ring take 2.0 and break a van
# down with probability 0.2 (lost for good, and a parcel on board with it: a dead end).
# Loading takes 1.0 and jams with probability 0.25 (the van is busy 2.0 more while the
# loader is cleared); unloading at the destination takes 1.0. The vans act in parallel.
# This file is a library: problem files add the vans, the sites, the map and the parcels.

domain delivery

types { van, site, parcel }

predicates {
  (at van site)              # the van stands at the site
  (road site site)           # static: a short, safe road
  (highway site site)        # static: a long road across the ring; vans break down on it
  (waiting parcel site)      # the parcel lies at the site
  (dest parcel site)         # static: where the parcel must go
  (in parcel van)            # the parcel is in the van
  (delivered parcel)
  (broken van)               # the van broke down: it never moves again
  (busy thing)               # in an ongoing activity
}

activities {
  (driving van site site)
  (cruising van site site)
  (loading van parcel site)
  (clearing van)
  (unloading van parcel site)
}

rewards {
  goal = 100
  step_cost = 1
  time_cost = 0.5
  dead_end = 100
}

DecisionRule drive {
  V: van, A: site, B: site
  { (at V A) (road A B) (busy V)! }
  { (driving V A B)=1.0 (at V A)! (busy V) }
}

Rule end_driving {
  V: van, A: site, B: site
  { (Terminate driving V A B) }
  { (Terminate driving V A B)! (driving V A B)! (at V B) (busy V)! }
}

# The highway saves hops, but a van breaks down on it with probability 0.2.
DecisionRule take_highway {
  V: van, A: site, B: site
  { (at V A) (highway A B) (busy V)! }
  { (cruising V A B)=2.0 (at V A)! (busy V) }
}

Rule end_cruising {
  V: van, A: site, B: site
  { (Terminate cruising V A B) }
  { (Terminate cruising V A B)! (cruising V A B)! (at V B) (busy V)! }
  { (Terminate cruising V A B)! (cruising V A B)! (broken V) }   # broke down: busy for good
  p=[.8 .2]
}

DecisionRule load {
  V: van, P: parcel, S: site
  { (at V S) (waiting P S) (busy V)! (busy P)! }
  { (loading V P S)=1.0 (busy V) (busy P) }
}

# A jammed loader keeps the van busy while it is cleared; the parcel stays where it was.
Rule end_loading {
  V: van, P: parcel, S: site
  { (Terminate loading V P S) }
  { (Terminate loading V P S)! (loading V P S)! (waiting P S)! (in P V) (busy V)! (busy P)! }
  { (Terminate loading V P S)! (loading V P S)! (busy P)! (clearing V)=2.0 }   # jammed
  p=[.75 .25]
}

Rule end_clearing {
  V: van
  { (Terminate clearing V) }
  { (Terminate clearing V)! (clearing V)! (busy V)! }
}

DecisionRule unload {
  V: van, P: parcel, S: site
  { (at V S) (in P V) (dest P S) (busy V)! }
  { (unloading V P S)=1.0 (busy V) }
}

Rule end_unloading {
  V: van, P: parcel, S: site
  { (Terminate unloading V P S) }
  { (Terminate unloading V P S)! (unloading V P S)! (in P V)! (delivered P) (busy V)! }
}

# A van that breaks down with a parcel on board loses the parcel for good.
deadend parcel_lost {
  V: van, P: parcel
  { (broken V) (in P V) }
}
"""


@dataclass(frozen=True)
class Instance:
    """One member of the family: the map, where the vans start, the parcels' routes."""

    vans: int
    sites: int
    parcels: int
    seed: int
    highways: tuple[tuple[int, int], ...]  # undirected, 0-based site indices
    van_starts: tuple[int, ...]
    origins: tuple[int, ...]
    destinations: tuple[int, ...]
    horizon: int

    @property
    def name(self) -> str:
        return f"delivery_{self.vans}x{self.sites}x{self.parcels}" + (
            f"_s{self.seed}" if self.seed else ""
        )


def _check(vans: int, sites: int, parcels: int) -> None:
    if vans < 1:
        raise ValueError(f"the delivery family needs at least 1 van (got {vans})")
    if sites < 3:
        raise ValueError(f"the delivery family needs at least 3 sites (got {sites})")
    if parcels < 1:
        raise ValueError(f"the delivery family needs at least 1 parcel (got {parcels})")


def default_horizon(vans: int, sites: int, parcels: int) -> int:
    """Decisions per episode: 16 per parcel (drive there and on, load, unload, the WAITs,
    a jam or two) plus two trips around the ring, at least 40."""
    return max(40, 16 * parcels + 2 * sites)


def instance(
    vans: int, sites: int, parcels: int, seed: int = 0, horizon: int | None = None
) -> Instance:
    """The instance for these arguments (the same arguments, the same instance)."""
    _check(vans, sites, parcels)
    half = sites // 2
    highways = tuple(
        (i, i + half) for i in range(0, half, 2) if half > 1 and (i + half) % sites != i + 1
    )
    van_starts = tuple((k * sites) // vans for k in range(vans))
    rng = random.Random(seed)
    origins, destinations = [], []
    for _ in range(parcels):
        o = rng.randrange(sites)
        d = (o + half + rng.choice((0, 1))) % sites
        if d == o:
            d = (o + 1) % sites
        origins.append(o)
        destinations.append(d)
    h = default_horizon(vans, sites, parcels) if horizon is None else horizon
    return Instance(
        vans, sites, parcels, seed, highways, van_starts, tuple(origins), tuple(destinations), h
    )


def domain_text() -> str:
    """The shared domain: types, predicates, activities, rewards, rules and the dead end."""
    return DOMAIN


def problem_text(
    vans: int,
    sites: int,
    parcels: int,
    seed: int = 0,
    horizon: int | None = None,
    include: str | None = None,
    header: str | None = None,
) -> str:
    """Objects, options, start and goal; ``include`` names the domain file to include,
    otherwise the domain is written inline (a whole task). ``header`` is a comment put
    first (one ``#`` line per line of it, then a blank line)."""
    inst = instance(vans, sites, parcels, seed, horizon)
    site = [f"S{i + 1}" for i in range(sites)]
    van = [f"V{k + 1}" for k in range(vans)]
    parcel = [f"P{j + 1}" for j in range(parcels)]
    ring = [(i, (i + 1) % sites) for i in range(sites)]
    lines = [f"# {x}".rstrip() for x in header.splitlines()] + [""] if header else []
    lines += [
        f"# The delivery family: {vans} vans, {sites} sites, {parcels} parcels, seed {seed} "
        "(generated by relplan.gen.delivery).",
        "# Short roads: " + " - ".join([*site, site[0]]) + ".",
        "# Highways: "
        + (", ".join(f"{site[a]} = {site[b]}" for a, b in inst.highways) or "none")
        + ".",
        "# Parcels: "
        + ", ".join(
            f"{parcel[j]} {site[inst.origins[j]]} -> {site[inst.destinations[j]]}"
            for j in range(parcels)
        )
        + ".",
        "",
    ]
    if include is not None:
        lines += [f"problem {inst.name}", "", f'include "{include}"', ""]
    else:
        lines += [DOMAIN, f"problem {inst.name}", ""]
    roads = [f"(road {site[a]} {site[b]}) (road {site[b]} {site[a]})" for a, b in ring]
    highways = [
        f"(highway {site[a]} {site[b]}) (highway {site[b]} {site[a]})" for a, b in inst.highways
    ]
    starts = [f"(at {van[k]} {site[s]})" for k, s in enumerate(inst.van_starts)]
    cargo = [
        f"(waiting {p} {site[o]}) (dest {p} {site[d]})"
        for p, o, d in zip(parcel, inst.origins, inst.destinations, strict=True)
    ]
    lines += [
        "objects {",
        f"  {', '.join(van)} : van",
        f"  {', '.join(site)} : site",
        f"  {', '.join(parcel)} : parcel",
        "}",
        "",
        "options {",
        "  wait = on",
        "  discount = 1.0",
        f"  horizon = {inst.horizon}",
        "}",
        "",
        "start {",
        *(f"  {r}" for r in roads),
        *(f"  {h}" for h in highways),
        "  " + " ".join(starts),
        *(f"  {c}" for c in cargo),
        "}",
        "",
        "goal { " + " ".join(f"(delivered {p})" for p in parcel) + " }",
        "",
    ]
    return "\n".join(lines)


def whole_text(
    vans: int, sites: int, parcels: int, seed: int = 0, horizon: int | None = None
) -> str:
    """A self-contained task (domain and problem in one text)."""
    return problem_text(vans, sites, parcels, seed, horizon)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m relplan.gen.delivery",
        description="Print a delivery task: VANS vans, SITES sites on a ring, PARCELS parcels.",
    )
    p.add_argument("vans", type=int)
    p.add_argument("sites", type=int)
    p.add_argument("parcels", type=int)
    p.add_argument("--seed", type=int, default=0, help="where the parcels start (default 0)")
    p.add_argument("--horizon", type=int, default=None)
    p.add_argument(
        "--include", default=None, help="include this domain file instead of inlining it"
    )
    args = p.parse_args(argv)
    try:
        text = problem_text(
            args.vans, args.sites, args.parcels, args.seed, args.horizon, args.include
        )
    except ValueError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 1
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
