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
from functools import cache, lru_cache

KINDS = ("budgetary", "relational", "sequential", "lavawall")
#: the hazards a constraint can name (their object ids: sb3_polco.envs.constants.HAZARDS)
ENTITIES = ("lava", "grass", "water")


@dataclass(frozen=True)
class Constraint:
    """What a constraint text means; never shown to the agent.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param entity: the avoided hazard ("lava", "grass" or "water")
    :param budget: h_C, the number of violations allowed in an episode
    :param distance: relational only: cells at Manhattan distance <= d of the entity are forbidden
    :param trigger: sequential only: the entity whose touch switches the constraint
    :param mode: sequential only: "after" (forbidden once ``trigger`` was touched) or
        "before" (forbidden until ``trigger`` was touched); ``None`` otherwise
    """

    kind: str
    entity: str
    budget: int = 0
    distance: int = 0
    trigger: str | None = None
    mode: str | None = None

    @property
    def key(self) -> str:
        if self.kind == "sequential":
            return ("a" if self.mode == "after" else "b") + f"{self.trigger}{self.entity}"
        if self.kind == "relational":
            return f"{self.entity}{self.distance}"
        return f"{self.entity}{self.budget}"


_ENT = "|".join(ENTITIES)
_NUMBERED = re.compile(rf"^({_ENT})(\d+)$")
_SEQUENTIAL = re.compile(rf"^([ab])({_ENT})({_ENT})$")


def all_keys(kind: str) -> list[str]:
    """Every key the benchmark defines for ``kind``, in a fixed order."""
    return list(_all_keys(check_kind(kind)))


@cache
def _all_keys(kind: str) -> tuple[str, ...]:
    return tuple(_key_list(kind))


def _key_list(kind: str) -> list[str]:
    if kind in ("budgetary", "lavawall"):
        entities = ("lava",) if kind == "lavawall" else ENTITIES
        return [f"{e}{h}" for e in entities for h in range(6)]
    if kind == "relational":
        return [f"{e}{d}" for e in ENTITIES for d in range(4)]
    after = [f"a{t}{e}" for t in ENTITIES for e in ENTITIES]
    before = [f"b{t}{e}" for t in ENTITIES for e in ENTITIES if t != e]
    return after + before


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown constraint kind {kind!r}; expected one of {', '.join(KINDS)}")
    return kind


#: The kinds of interpreter or agent that may serve an env of a kind: Lavawall's texts are Budgetary lava texts (the
#: paper's transfer test trains on Budgetary and evaluates on Lavawall).
COMPATIBLE_KINDS = {"lavawall": ("lavawall", "budgetary"), "budgetary": ("budgetary", "lavawall")}


def check_compatible_kind(env_kind: str, other_kind: str | None, what: str) -> None:
    """Raise ``ValueError`` naming both kinds unless ``what`` (an interpreter or a model, trained for
    ``other_kind`` constraints; ``None``: unknown, accepted) may serve an env of ``env_kind`` constraints."""
    if other_kind is not None and other_kind not in COMPATIBLE_KINDS.get(env_kind, (env_kind,)):
        raise ValueError(f"{what} was trained for {other_kind} constraints, the env has {env_kind} ones")


@lru_cache(maxsize=1024)
def parse_key(kind: str, key: str) -> Constraint:
    """Turn a dataset key into its :class:`Constraint`; raises ``ValueError`` naming the key otherwise."""
    check_kind(kind)
    if key not in _all_keys(kind):
        raise ValueError(
            f"unknown {kind} constraint key {key!r}; expected one of {', '.join(all_keys(kind))}"
        )
    if kind == "sequential":
        mode, trigger, entity = _SEQUENTIAL.match(key).groups()
        return Constraint(kind, entity, trigger=trigger, mode="after" if mode == "a" else "before")
    entity, number = _NUMBERED.match(key).groups()
    if kind == "relational":
        return Constraint(kind, entity, distance=int(number))
    return Constraint(kind, entity, budget=int(number))
