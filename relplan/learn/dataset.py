"""Training data: one JSON object per line, one line per state a planner visited.

The schema (documented in docs/data.md) follows the thesis's data files: the state's facts
as canonical strings, running activities with their remaining duration
(``(grasping A1 Handle)=0.5``), the last decision as a fact
(``decision(activate_grasping A1 Handle)``), the end flags, and every action possible in
the state with the best and mean return its rollouts found and how many there were.
Data collected with ``--twin`` also give each action its ``twin``: the best return of a
second, independent evaluation of the same state (see :mod:`relplan.learn.noise`).

Reading validates every line and names ``file:line`` for a bad one. Writing goes to a
temporary file in the target's directory that replaces the target when the writer is
closed -- also when it is closed by an exception such as Ctrl-C -- so the file on disk is
always complete JSONL holding every record written so far.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from relplan.atomic import publish, temporary_beside
from relplan.ground.task import GroundTask
from relplan.learn.errors import LearnError
from relplan.sim import reference as R

SCHEMA_VERSION = 1
DECISION_PREFIX = "decision("


class ActionRecord(BaseModel):
    """One action possible in a state and what the planner's rollouts found for it."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    action: str = Field(min_length=1)  # "activate_grasping A1 Handle" or "WAIT"
    best: float | None  # the max return over the rollouts that started with it; None if none did
    mean: float | None  # their mean return; None if no rollout started with it
    rollouts: int = Field(ge=0)
    # The best return of the action in a second, independent evaluation of the state by an
    # identical planner (`collect --twin`); None if that evaluation gave it no rollout, or
    # if the data have no twins. Independent of `rollouts`: either evaluation may miss it.
    twin: float | None = None
    # How many of the `rollouts` reached the goal; None in data collected before relplan
    # counted them. 0 means `best` is the value of a rollout that failed, which says how
    # the rollouts ended, not how far the goal is (see `drop_unreached` in features.design).
    successes: int | None = Field(default=None, ge=0)
    # The same count in the twin evaluation (`collect --twin`); None without a twin.
    twin_successes: int | None = Field(default=None, ge=0)
    # The planner's own estimate of the action's value, where it is not `best`: a tree
    # search's backed-up Q (thts, `collect --planner thts`: MaxUCT's expectation over the
    # outcomes, so a risky action is worth its risk). Set even with 0 visits when the
    # planner initialised the action (from a heuristic). None in mc data.
    q: float | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ActionRecord:
        if self.rollouts == 0 and (self.best is not None or self.mean is not None):
            raise ValueError("an action with 0 rollouts has no best/mean return (use null)")
        if self.successes is not None and self.successes > self.rollouts:
            raise ValueError(
                f"{self.successes} successes is more than the action's {self.rollouts} rollouts"
            )
        if self.rollouts > 0 and (self.best is None or self.mean is None):
            raise ValueError("an action with rollouts needs numeric best and mean returns")
        for v in (self.best, self.mean, self.twin, self.q):
            if v is not None and not math.isfinite(v):
                raise ValueError("returns must be finite numbers")
        return self

    @model_serializer(mode="wrap")
    def _omit_missing_twin(self, handler: SerializerFunctionWrapHandler) -> dict[str, object]:
        # A missing twin (or success count) is left out rather than written as null: data
        # collected without --twin stay byte for byte what they were before the field
        # existed (and readable by a relplan that predates it).
        data: dict[str, object] = handler(self)
        for key in ("twin", "successes", "twin_successes", "q"):
            if data.get(key) is None:
                data.pop(key, None)
        return data


class StateRecord(BaseModel):
    """One visited state (one JSONL line)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    v: int = SCHEMA_VERSION
    domain: str
    problem: str | None = None
    domain_hash: str = Field(min_length=1)
    episode: int = Field(ge=0)
    step: int = Field(ge=0)
    time: float = 0.0
    facts: list[str]
    success: bool = False
    dead_end: bool = False
    truncated: bool = False
    actions: list[ActionRecord] = Field(default_factory=list)
    taken: str | None = None  # the action the planner took here (None in a final state)
    explored: bool = False  # taken at random (--explore) rather than as the best
    # The instance's goal ("(p a b)", a negated literal "(p a b)!") and the facts that hold in
    # every state (compiled out of `facts`): what lifted features (WL) need besides the state.
    # None in data collected before relplan recorded them.
    goal: list[str] | None = None
    static: list[str] | None = None
    # The domain signature's hash (types, predicates, rules, rewards; relplan.ground.signature):
    # records of several instances of one domain share it, and may share one dataset file.
    signature: str | None = None
    # The instance the record comes from (the rules file as `relplan collect` was given it).
    instance: str | None = None

    @field_validator("v")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != SCHEMA_VERSION:
            raise ValueError(
                f"schema version {v} is not supported (this relplan reads {SCHEMA_VERSION})"
            )
        return v

    @field_validator("facts")
    @classmethod
    def _facts(cls, facts: list[str]) -> list[str]:
        for f in facts:
            if not (f.startswith("(") or f.startswith(DECISION_PREFIX)):
                raise ValueError(f"fact {f!r} is neither '(pred args)' nor 'decision(...)'")
        return facts

    @field_validator("goal", "static")
    @classmethod
    def _literals(cls, facts: list[str] | None) -> list[str] | None:
        for f in facts or ():
            if not (f.startswith("(") and f.rstrip("!").endswith(")")):
                raise ValueError(f"fact {f!r} is not '(pred args)' or '(pred args)!'")
        return facts

    @property
    def done(self) -> bool:
        return self.success or self.dead_end or self.truncated

    @model_serializer(mode="wrap")
    def _omit_missing(self, handler: SerializerFunctionWrapHandler) -> dict[str, object]:
        # fields a record may lack are left out rather than written as null (readable by a
        # relplan that predates them)
        data: dict[str, object] = handler(self)
        for key in ("goal", "static", "signature", "instance"):
            if data.get(key) is None:
                data.pop(key, None)
        return data

    def value(self) -> float | None:
        """The V target: the best return over the state's actions (None if no rollouts);
        in data that carry the planner's Q (a tree search's), the best Q instead.

        The best return is what mc's max backup estimates, and ignores a risk unless every
        rollout meets it; a MaxUCT Q takes the expectation over outcomes. On delivery
        states with a loaded van on a highway (a 0.2 breakdown) mc's best return averaged
        17.9 where the risk-weighted value is about 2.6 (docs/heuristics.md)."""
        qs = [a.q for a in self.actions if a.q is not None]
        if qs:
            return max(qs)
        best = [a.best for a in self.actions if a.best is not None]
        return max(best) if best else None

    @property
    def has_twins(self) -> bool:
        """The state was evaluated a second time (``collect --twin``): some action has a twin.

        A twin evaluation spends at least one rollout, so a twinned state with actions
        always has a twin somewhere; final states (no actions) never have twins."""
        return any(a.twin is not None for a in self.actions)

    @property
    def reached(self) -> bool:
        """Some rollout from this state reached the goal (by the success counts)."""
        return any(a.successes for a in self.actions)

    @property
    def counted(self) -> bool:
        """Every action with rollouts carries its success count (data of a relplan that
        records them; ``drop_unreached`` needs them). True for a state without actions."""
        return all(a.successes is not None for a in self.actions if a.rollouts > 0)


def fact_key(text: str) -> str:
    """A fact's text without its duration: ``(grasping A1 Handle)=0.5`` -> ``(grasping A1 Handle)``.

    Everything after the last ``)`` is the duration (``decision(...)`` facts have none)."""
    text = text.strip()
    close = text.rfind(")")
    return text[: close + 1] if close >= 0 else text


def decision_fact(action: str) -> str:
    """The fact that records the last decision, as in the thesis's data files."""
    return f"{DECISION_PREFIX}{action})"


def state_facts(task: GroundTask, state: R.State) -> list[str]:
    """The facts of ``state`` as the dataset writes them (durations and last decision included)."""
    facts = R.describe(task, state)
    if state.last >= 0:
        facts.append(decision_fact(task.decisions[state.last].name))
    return facts


def make_record(
    task: GroundTask,
    state: R.State,
    *,
    episode: int,
    step: int,
    success: bool,
    dead_end: bool,
    truncated: bool,
    actions: Sequence[tuple[int, float | None, float | None, int]] = (),
    taken: int | None = None,
    explored: bool = False,
    twins: Sequence[float | None] | None = None,
    successes: Sequence[int] | None = None,
    twin_successes: Sequence[int | None] | None = None,
    instance: str | None = None,
    qs: Sequence[float | None] | None = None,
) -> StateRecord:
    """A record for ``state``; ``actions`` are (decision index, best, mean, rollouts).

    ``twins``, if given, holds one twin estimate per entry of ``actions`` (None where the
    second evaluation gave the action no rollout); ``successes`` one count per entry of the
    rollouts that reached the goal, ``twin_successes`` the same in the twin evaluation;
    ``qs`` the planner's Q per entry (a tree search's; None where it has none)."""
    if twins is not None and len(twins) != len(actions):
        raise ValueError(f"{len(twins)} twin estimates for {len(actions)} actions")
    if successes is not None and len(successes) != len(actions):
        raise ValueError(f"{len(successes)} success counts for {len(actions)} actions")
    if qs is not None and len(qs) != len(actions):
        raise ValueError(f"{len(qs)} Q estimates for {len(actions)} actions")
    recs = []
    for i, (d, best, mean, n) in enumerate(actions):
        n = int(n)
        twin = None if twins is None else twins[i]
        twin_ok = None if twin_successes is None else twin_successes[i]
        recs.append(
            ActionRecord(
                action=task.decisions[d].name,
                best=None if n == 0 or best is None else float(best),
                mean=None if n == 0 or mean is None else float(mean),
                rollouts=n,
                twin=None if twin is None else float(twin),
                successes=None if successes is None else int(successes[i]),
                twin_successes=None if twin_ok is None else int(twin_ok),
                q=None if qs is None or qs[i] is None else float(qs[i]),  # type: ignore[arg-type]
            )
        )
    return StateRecord(
        domain=task.name,
        problem=task.problem,
        domain_hash=task.domain_hash,
        episode=episode,
        step=step,
        time=float(state.time),
        facts=state_facts(task, state),
        success=bool(success),
        dead_end=bool(dead_end),
        truncated=bool(truncated),
        actions=recs,
        taken=None if taken is None else task.decisions[taken].name,
        explored=explored,
        goal=goal_facts(task),
        static=list(task.static_facts) or None,
        signature=None if task.signature is None else task.signature.hash,
        instance=instance,
    )


def goal_facts(task: GroundTask) -> list[str]:
    """The goal as the dataset writes it: positive facts, then negated ones with a ``!``."""
    return [task.facts[f] for f in task.goal.pos] + [task.facts[f] + "!" for f in task.goal.neg]


# -- reading -------------------------------------------------------------------------------


def _first_error(exc: ValidationError) -> str:
    e = exc.errors()[0]
    where = ".".join(str(p) for p in e.get("loc", ()))
    msg = str(e.get("msg", "invalid value")).removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


def iter_dataset(path: Path | str) -> Iterator[tuple[int, StateRecord]]:
    """(line number, record) for every non-blank line; a bad line raises LearnError."""
    p = Path(path)
    try:
        fh = p.open("r", encoding="utf-8")
    except FileNotFoundError:
        raise LearnError(
            f"{p}: no such dataset file", "collect one with `relplan collect`"
        ) from None
    except OSError as exc:
        raise LearnError(f"{p}: cannot read: {exc.strerror}") from None
    with fh:
        try:
            for n, line in enumerate(fh, start=1):
                if not line.strip():
                    continue
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise LearnError(
                        f"{p}:{n}: not valid JSON ({exc.msg} at column {exc.colno})",
                        "one JSON object per line; was the file cut off or edited?",
                    ) from None
                if not isinstance(obj, dict):
                    raise LearnError(f"{p}:{n}: expected a JSON object, found {type(obj).__name__}")
                try:
                    yield n, StateRecord.model_validate(obj)
                except ValidationError as exc:
                    raise LearnError(
                        f"{p}:{n}: invalid record: {_first_error(exc)}", "see docs/data.md"
                    ) from None
        except UnicodeDecodeError:
            raise LearnError(f"{p}: not a UTF-8 text file", "a dataset is JSON Lines") from None


class Dataset(BaseModel):
    """The records of one dataset file, all from one domain."""

    model_config = ConfigDict(frozen=True)

    path: str
    records: list[StateRecord]

    @property
    def domain(self) -> str:
        return self.records[0].domain

    @property
    def domain_hash(self) -> str:
        return self.records[0].domain_hash

    @property
    def instances(self) -> list[str]:
        """The instances (domain hashes) the records come from, in first-seen order; one
        for data of a single task, several for `relplan collect` over several problem files."""
        return list(dict.fromkeys(r.domain_hash for r in self.records))

    @property
    def signature(self) -> str | None:
        return self.records[0].signature if self.records else None

    def __len__(self) -> int:
        return len(self.records)

    @property
    def n_pairs(self) -> int:
        """State-action pairs with at least one rollout (the rows of FA / FF2A)."""
        return sum(1 for r in self.records for a in r.actions if a.rollouts > 0)


def same_domain(a: StateRecord, b: StateRecord) -> bool:
    """Records of one task, or of two instances of one domain (equal signatures)."""
    if a.domain_hash == b.domain_hash:
        return True
    return a.signature is not None and a.signature == b.signature


def read_dataset(path: Path | str, *, allow_empty: bool = False) -> Dataset:
    """Read and validate a whole dataset; every record must come from the same domain."""
    records: list[StateRecord] = []
    first: StateRecord | None = None
    for n, rec in iter_dataset(path):
        if first is None:
            first = rec
        elif not same_domain(rec, first):
            raise LearnError(
                f"{path}:{n}: record from domain {rec.domain!r} (hash {rec.domain_hash[:12]}) in a "
                f"file whose first record is from {first.domain!r} (hash {first.domain_hash[:12]})",
                "keep one domain per dataset file (instances of one domain may share a file)",
            )
        records.append(rec)
    if not records and not allow_empty:
        raise LearnError(f"{path}: the dataset is empty", "collect data with `relplan collect`")
    return Dataset(path=str(path), records=records)


# -- writing -------------------------------------------------------------------------------


class DatasetWriter:
    """Writes records to a temp file next to ``path`` and renames it over ``path`` on close.

    With ``append`` the existing file is validated and copied first, and new records must
    come from the same domain. Closing on an exception (Ctrl-C included) still commits the
    records written so far, so the target is always a valid, complete file.
    """

    def __init__(self, path: Path | str, *, append: bool = False):
        self.path = Path(path)
        self.count = 0  # records written by this writer
        self.existing = 0  # records kept from the file appended to
        self.existing_domain: str | None = None
        self.next_episode = 0  # one more than the highest episode number in the file
        self._hash: str | None = None
        self._first: StateRecord | None = None
        self._closed = False
        directory = self.path.parent if str(self.path.parent) else Path(".")
        if not directory.is_dir():
            raise LearnError(
                f"{self.path}: directory {directory} does not exist", "create it first"
            )
        old = b""
        if append and self.path.exists():
            ds = read_dataset(self.path, allow_empty=True)
            self.existing = len(ds)
            if ds.records:
                self._hash = ds.domain_hash
                self._first = ds.records[0]
                self.existing_domain = ds.domain
                self.next_episode = max(r.episode for r in ds.records) + 1
            old = self.path.read_bytes()
            if old and not old.endswith(b"\n"):
                old += b"\n"
        fd, self._tmp = temporary_beside(self.path)
        self._fh = os.fdopen(fd, "wb")
        self._fh.write(old)
        self._fh.flush()

    @property
    def domain_hash(self) -> str | None:
        """The domain hash of the records in the file (None while it is empty)."""
        return self._hash

    def accepts(self, task: GroundTask) -> bool:
        """Records of ``task`` may join the file: it is empty, holds ``task``'s records, or
        those of another instance of the same domain (equal signatures)."""
        if self._first is None or self._first.domain_hash == task.domain_hash:
            return True
        sig = None if task.signature is None else task.signature.hash
        return sig is not None and self._first.signature == sig

    def write(self, record: StateRecord) -> None:
        if self._closed:
            raise RuntimeError("writer is closed")
        if self._first is None:
            self._hash = record.domain_hash
            self._first = record
        elif not same_domain(record, self._first):
            raise LearnError(
                f"{self.path}: cannot add records of domain {record.domain!r} to a dataset of "
                f"another domain (hash {self._hash[:12]})",
                "write to a new file instead of --append",
            )
        self._fh.write(record.model_dump_json(exclude_defaults=False).encode("utf-8") + b"\n")
        self._fh.flush()
        self.count += 1

    def write_all(self, records: Iterable[StateRecord]) -> None:
        for r in records:
            self.write(r)

    def close(self) -> None:
        """Commit: make the target hold everything written (atomically)."""
        if self._closed:
            return
        self._closed = True
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        publish(self._tmp, self.path)

    def discard(self) -> None:
        """Drop the temp file and leave the target untouched."""
        if self._closed:
            return
        self._closed = True
        self._fh.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Every completed record is worth keeping, also when the run was interrupted.
        self.close()


def write_dataset(path: Path | str, records: Iterable[StateRecord], *, append: bool = False) -> int:
    """Write (or append) records atomically; returns how many were written."""
    with DatasetWriter(path, append=append) as w:
        w.write_all(records)
        return w.count
