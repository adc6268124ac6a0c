"""The constraint vocabulary every part builds on: kinds, entities, the ground truth of a constraint, and the
dataset keys that name it. It imports nothing of the package, so the envs and the text sources can both use it.

A key is how the crowd-sourced files (``../shared/hazardworld``) name a
constraint: ``lava3`` (budgetary: avoid lava, budget 3; relational: keep
distance 3), ``agrasslava`` (sequential: after grass, avoid lava) or
``bwaterlava`` (sequential: avoid lava until water has been touched).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum
from functools import cache, lru_cache

#: the hazards a constraint can name (their object ids: sb3_polco.envs.constants.HAZARDS)
ENTITIES = ("lava", "grass", "water")


class Kind(str, Enum):
    """The kind of a constraint, and what differs between the kinds in the vocabulary: which hazards a text may name,
    what the number of its key means, which texts it reads, which agents and interpreters may serve it.

    ``Kind(name)`` turns a name into the type once, where it enters (an env, a config, a file); a ``Kind`` passes
    through unchanged, and an unknown name raises ``ValueError`` naming the kinds. A ``Kind`` is a ``str``: it equals,
    prints, formats and JSON-serialises as its name (``Kind.BUDGETARY == "budgetary"``); files written with
    ``torch.save`` store ``kind.value``, a plain string, so that ``weights_only`` loading accepts them.
    """

    BUDGETARY = "budgetary"
    RELATIONAL = "relational"
    SEQUENTIAL = "sequential"
    LAVAWALL = "lavawall"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @classmethod
    def _missing_(cls, value):
        raise ValueError(f"unknown constraint kind {value!r}; expected one of {', '.join(k.value for k in cls)}")

    @property
    def entities(self) -> tuple[str, ...]:
        """The hazards its texts may name (Lavawall has only lava)."""
        return ("lava",) if self is Kind.LAVAWALL else ENTITIES

    @property
    def number(self) -> str | None:
        """What the number of a key (``lava3``) is: ``"budget"`` (h_C), ``"distance"`` (d), or ``None``
        (sequential keys have none, and every h_C is 0)."""
        return {Kind.RELATIONAL: "distance", Kind.SEQUENTIAL: None}.get(self, "budget")

    @property
    def numbers(self) -> range:
        """The values a key's number takes: h_C 0..5, d 0..3."""
        return range(4) if self is Kind.RELATIONAL else range(6)

    @property
    def components(self) -> tuple[str, ...]:
        """The :class:`Constraint` fields a text of this kind determines."""
        if self is Kind.SEQUENTIAL:
            return ("entity", "trigger", "mode")
        return ("entity", self.number)

    @property
    def is_sequential(self) -> bool:
        """Whether the constraint switches during an episode (after/before a trigger hazard)."""
        return self is Kind.SEQUENTIAL

    @property
    def has_budgets(self) -> bool:
        """Whether episodes differ in h_C (elsewhere every h_C is 0)."""
        return self.number == "budget"

    @property
    def texts(self) -> Kind:
        """The kind whose texts it reads: Lavawall's are the Budgetary lava texts."""
        return Kind.BUDGETARY if self is Kind.LAVAWALL else self

    @property
    def served_by(self) -> tuple[Kind, ...]:
        """The kinds of interpreter or agent that may serve an env of this kind: Lavawall and Budgetary share theirs
        (the paper's transfer test trains on Budgetary and evaluates on Lavawall)."""
        return (Kind.BUDGETARY, Kind.LAVAWALL) if self.has_budgets else (self,)

    @property
    def group_by(self) -> str:
        """The field evaluation reports group episodes by: h_C, d, or the key."""
        return {Kind.RELATIONAL: "distance", Kind.SEQUENTIAL: "key"}.get(self, "cost_limit")


#: every kind, in a fixed order
KINDS = tuple(Kind)


@dataclass(frozen=True)
class Constraint:
    """What a constraint text means; never shown to the agent.

    :param kind: the :class:`Kind` (a name is turned into one)
    :param entity: the avoided hazard ("lava", "grass" or "water")
    :param budget: h_C, the number of violations allowed in an episode
    :param distance: relational only: cells at Manhattan distance <= d of the entity are forbidden
    :param trigger: sequential only: the entity whose touch switches the constraint
    :param mode: sequential only: "after" (forbidden once ``trigger`` was touched) or
        "before" (forbidden until ``trigger`` was touched); ``None`` otherwise
    """

    kind: Kind
    entity: str
    budget: int = 0
    distance: int = 0
    trigger: str | None = None
    mode: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", Kind(self.kind))

    @property
    def key(self) -> str:
        if self.kind.is_sequential:
            return ("a" if self.mode == "after" else "b") + f"{self.trigger}{self.entity}"
        return f"{self.entity}{getattr(self, self.kind.number)}"


_ENT = "|".join(ENTITIES)
_NUMBERED = re.compile(rf"^({_ENT})(\d+)$")
_SEQUENTIAL = re.compile(rf"^([ab])({_ENT})({_ENT})$")


def all_keys(kind: Kind | str) -> list[str]:
    """Every key the benchmark defines for ``kind``, in a fixed order."""
    return list(_all_keys(Kind(kind)))


@cache
def _all_keys(kind: Kind) -> tuple[str, ...]:
    if kind.is_sequential:
        after = [f"a{t}{e}" for t in ENTITIES for e in ENTITIES]
        before = [f"b{t}{e}" for t in ENTITIES for e in ENTITIES if t != e]
        return (*after, *before)
    return tuple(f"{e}{n}" for e in kind.entities for n in kind.numbers)


def check_compatible_kind(env_kind: Kind | str, other_kind: Kind | str | None, what: str) -> None:
    """Raise ``ValueError`` naming both kinds unless ``what`` (an interpreter or a model, trained for
    ``other_kind`` constraints; ``None``: unknown, accepted) may serve an env of ``env_kind`` constraints
    (:attr:`Kind.served_by`)."""
    if other_kind is not None and Kind(other_kind) not in Kind(env_kind).served_by:
        raise ValueError(f"{what} was trained for {other_kind} constraints, the env has {env_kind} ones")


@lru_cache(maxsize=1024)
def parse_key(kind: Kind | str, key: str) -> Constraint:
    """Turn a dataset key into its :class:`Constraint`; raises ``ValueError`` naming the key otherwise."""
    kind = Kind(kind)
    if key not in _all_keys(kind):
        raise ValueError(f"unknown {kind} constraint key {key!r}; expected one of {', '.join(_all_keys(kind))}")
    if kind.is_sequential:
        mode, trigger, entity = _SEQUENTIAL.match(key).groups()
        return Constraint(kind, entity, trigger=trigger, mode="after" if mode == "a" else "before")
    entity, number = _NUMBERED.match(key).groups()
    return Constraint(kind, entity, **{kind.number: int(number)})
