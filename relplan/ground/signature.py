"""The domain signature: what a lifted model may depend on, the same for every instance.

Two tasks are *instances of one domain* when they share their types, predicates,
activities, decision and world rules and rewards; their objects, start, goal, dead-end
conditions and options (the horizon grows with the instance) may differ. The
:class:`DomainSignature` lists those shared parts in plain data, and its ``hash`` is a
content hash of their structure (spans, file names and comments aside, like
:func:`relplan.ground.grounder.domain_hash`, which hashes the whole task).

A lifted model (``relplan fit --features WL``) records its training domain's signature and
refuses, with a message naming what differs, an instance of another domain.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from relplan.lang import ast as A


@dataclass(frozen=True)
class DomainSignature:
    name: str
    types: tuple[str, ...]  # "child < parent", or just "name"
    predicates: tuple[str, ...]  # "(name type ...)"
    activities: tuple[str, ...]  # "(name type ...)"
    rules: tuple[str, ...]  # decision rules, then world rules, by name ("rule#K" unnamed)
    hash: str

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name,
            "types": list(self.types),
            "predicates": list(self.predicates),
            "activities": list(self.activities),
            "rules": list(self.rules),
            "hash": self.hash,
        }

    @classmethod
    def from_json(cls, data: dict[str, object]) -> DomainSignature:
        def strings(key: str) -> tuple[str, ...]:
            value = data.get(key, [])
            if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
                raise ValueError(f"signature field {key!r} must be a list of strings")
            return tuple(value)

        name, h = data.get("name"), data.get("hash")
        if not isinstance(name, str) or not isinstance(h, str):
            raise ValueError("a signature needs a 'name' and a 'hash' string")
        return cls(
            name,
            strings("types"),
            strings("predicates"),
            strings("activities"),
            strings("rules"),
            h,
        )

    def differences(self, other: DomainSignature) -> list[str]:
        """What ``other`` has or lacks against this signature, in words (empty when only
        the rules' bodies or rewards differ, which the hash alone tells apart)."""
        out = []
        for what in ("types", "predicates", "activities", "rules"):
            mine, theirs = getattr(self, what), getattr(other, what)
            missing = [x for x in mine if x not in theirs]
            extra = [x for x in theirs if x not in mine]
            if missing:
                out.append(f"{what} {', '.join(missing)} missing")
            if extra:
                out.append(f"{what} {', '.join(extra)} not in the model's domain")
        return out


def _decl(p: A.PredicateDecl) -> str:
    return "(" + " ".join((p.name, *p.arg_types)) + ")"


def _rule_name(r: A.Rule, i: int) -> str:
    # unnamed world rules by position: "rule@LINE" would differ between a domain written
    # inline and the same domain included from a file
    return r.name if r.name else f"rule#{i + 1}"


def domain_signature(domain: A.Domain) -> DomainSignature:
    """The signature of ``domain``'s shared parts (see the module docstring)."""
    types = tuple(f"{t.name} < {t.parent}" if t.parent else t.name for t in domain.types)
    preds = tuple(_decl(p) for p in domain.predicates if not p.activity)
    acts = tuple(_decl(p) for p in domain.predicates if p.activity)
    rules = tuple(
        _rule_name(r, i) for i, r in enumerate((*domain.decision_rules, *domain.world_rules))
    )
    data = {
        "types": A.structure(domain.types),
        "predicates": A.structure(domain.predicates),
        "decision_rules": A.structure(domain.decision_rules),
        "world_rules": A.structure(domain.world_rules),
        "rewards": A.structure(domain.rewards),
        "reward_terms": A.structure(domain.reward_terms),
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    h = hashlib.sha256(text.encode()).hexdigest()[:16]
    return DomainSignature(domain.name, types, preds, acts, rules, h)
