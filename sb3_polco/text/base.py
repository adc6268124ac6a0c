"""What every constraint-text source offers: keys, the texts of a key, seeded sampling."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable

import numpy as np

from sb3_polco.constraints import Constraint, Kind, all_keys, parse_key

SPLITS = ("train", "test")


def check_split(split: str) -> str:
    """Return ``split`` if it is ``"train"`` or ``"test"``, else raise ``ValueError`` naming it.

    :param split: the dataset split
    """
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    return split


def select_keys(kind: str, keys: Iterable[str] | None = None) -> list[str]:
    """The keys a source serves: all of ``kind``'s keys, or a checked subset, sorted.

    :param kind: constraint kind
    :param keys: ``None`` for all keys, else a non-empty subset of ``all_keys(kind)``
    """
    known = all_keys(kind)
    if keys is None:
        return sorted(known)
    if isinstance(keys, str):
        keys = [keys]  # a single key is a common slip; a str would otherwise be iterated per letter
    keys = list(keys)
    if not keys:
        raise ValueError(f"keys= must name at least one {kind} key; expected some of {', '.join(known)}")
    for key in keys:
        # Not "in keys=": the message reaches command-line users too (--key); it lists the kind's keys.
        if key not in known:
            raise ValueError(f"unknown {kind} constraint key {key!r}; the {kind} keys are {', '.join(known)}")
    return sorted(set(keys))


class TextSource(ABC):
    """A collection of constraint texts keyed like the dataset (``lava3``, ``agrasslava``, ...).

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test"
    :param keys: restrict to these keys (``None``: all keys of ``kind``)
    """

    def __init__(self, kind: str, split: str = "train", keys: Iterable[str] | None = None) -> None:
        self.kind = Kind(kind)
        self.split = check_split(split)
        #: the served keys, sorted
        self.keys: list[str] = select_keys(kind, keys)

    @abstractmethod
    def texts(self, key: str) -> list[str]:
        """The texts of one key.

        :param key: one of :attr:`keys`
        """

    @abstractmethod
    def sample(self, key: str, rng: np.random.Generator) -> str:
        """One text of ``key``, drawn with ``rng`` (the same generator state gives the same text).

        :param key: one of :attr:`keys`
        :param rng: the random generator (e.g. the env's ``np_random``)
        """

    def sample_key(self, rng: np.random.Generator) -> str:
        """A key drawn uniformly from :attr:`keys`.

        :param rng: the random generator
        """
        return self.keys[int(rng.integers(len(self.keys)))]

    def sample_pair(self, rng: np.random.Generator) -> tuple[str, str]:
        """A uniform key and then one of its texts.

        :param rng: the random generator
        """
        key = self.sample_key(rng)
        return key, self.sample(key, rng)

    def constraint(self, key: str) -> Constraint:
        """The ground truth of a key.

        :param key: one of :attr:`keys`
        """
        self._check_key(key)
        return parse_key(self.kind, key)

    def pairs(self) -> list[tuple[str, str]]:
        """Every ``(key, text)`` of the source, keys in :attr:`keys` order."""
        return [(key, text) for key in self.keys for text in self.texts(key)]

    def __len__(self) -> int:
        return sum(len(self.texts(key)) for key in self.keys)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(kind={self.kind!r}, split={self.split!r}, {len(self.keys)} keys)"

    def _check_key(self, key: str) -> None:
        if key not in self.keys:
            raise ValueError(f"key {key!r} is not served by this {self.kind} source; expected one of {', '.join(self.keys)}")
